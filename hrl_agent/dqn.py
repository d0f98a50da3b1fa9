"""Q-learning with a target network (the building block of both agents) and the flat baseline.

The TD target is ``r + gamma * (1 - terminated) * max_a' Q_target(s', a')``: a truncated
episode (time-out) is not terminal, so its last transition still bootstraps.
"""

import concurrent.futures
import copy
import os
import threading

import numpy as np
import torch
from torch import nn

from hrl_agent.config import QLearnerConfig
from hrl_agent.networks import init_network, q_network
from hrl_agent.replay import Batch, ReplayBuffer


class QLearner:
    """One online Q-network, its target copy and its Adam optimiser."""

    def __init__(self, config: QLearnerConfig, obs_size: int, num_actions: int,
                 generator: torch.Generator):
        self.config = config
        self.obs_size = obs_size
        self.num_actions = num_actions
        self.online = q_network(obs_size, config.hidden_sizes, num_actions)
        self.target = q_network(obs_size, config.hidden_sizes, num_actions)
        self.target.requires_grad_(False)
        self.reinitialise(generator)

    def reinitialise(self, generator: torch.Generator):
        """Fresh random weights from ``generator``, target = online, a fresh optimiser."""
        init_network(self.online, generator)
        self.sync_target()
        self.optimizer = _adam(self.online, self.config.learning_rate)
        self.updates = 0

    def replace_online(self, net: nn.Sequential):
        """Swap in a new online network (e.g. grown outputs); target copied, optimiser fresh."""
        self.online = net
        self.num_actions = net[-1].out_features
        self.target = q_network(self.obs_size, self.config.hidden_sizes, self.num_actions)
        self.target.requires_grad_(False)
        self.sync_target()
        self.optimizer = _adam(self.online, self.config.learning_rate)

    @torch.no_grad()
    def sync_target(self):
        """Hard copy of the online weights into the target network."""
        for target, online in zip(self.target.parameters(), self.online.parameters()):
            target.copy_(online)

    def greedy(self, obs: torch.Tensor) -> int:
        """Arg-max action of one float observation tensor of shape (1, obs_size)."""
        with torch.inference_mode():
            return int(self.online(obs).argmax())

    def update(self, batch: Batch) -> float:
        """One minibatch Q-learning step; returns the TD loss."""
        obs = torch.from_numpy(batch.obs).float()
        next_obs = torch.from_numpy(batch.next_obs).float()
        actions = torch.from_numpy(batch.action).long().unsqueeze(1)
        rewards = torch.from_numpy(batch.reward)
        not_done = torch.from_numpy(~batch.terminated).float()
        with torch.no_grad():
            next_q = self.target(next_obs).max(dim=1).values
            target = rewards + self.config.gamma * not_done * next_q
        q = self.online(obs).gather(1, actions).squeeze(1)
        if self.config.loss == 'mse':
            loss = nn.functional.mse_loss(q, target)
        else:
            loss = nn.functional.smooth_l1_loss(q, target)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.updates += 1
        if self.updates % self.config.target_update == 0:
            self.sync_target()
        return loss.item()

    def state_dict(self) -> dict:
        """Online and target weights, optimiser state and update counter."""
        return {'online': self.online.state_dict(), 'target': self.target.state_dict(),
                'optimizer': self.optimizer.state_dict(), 'updates': self.updates}

    def load_state_dict(self, state: dict):
        """Restore from ``state_dict`` output; ValueError on a shape mismatch.

        A state with only ``online`` and ``updates`` loads the weights, copies them into the
        target and starts a fresh optimiser.
        """
        out = state['online'][f'{len(self.config.hidden_sizes) * 2}.weight'].shape[0]
        if out != self.num_actions:
            self.replace_online(q_network(self.obs_size, self.config.hidden_sizes, out))
        _load_weights(self.online, state['online'])
        self.updates = int(state['updates'])
        if 'target' not in state:  # weights only: target copied, optimiser fresh
            self.sync_target()
            self.optimizer = _adam(self.online, self.config.learning_rate)
            return
        _load_weights(self.target, state['target'])
        try:
            # deep copy: Optimizer.load_state_dict keeps the given tensors when dtype and
            # device already match, which would tie two learners' moments together
            self.optimizer.load_state_dict(copy.deepcopy(state['optimizer']))
        except (ValueError, KeyError, RuntimeError) as error:
            raise ValueError(f'optimiser state does not fit: {error}') from None


# updates a worker takes from one learner at a time: small enough to balance the workers
# at the end of a block, large enough that the hand-offs cost nothing against 2 ms updates
UPDATE_CHUNK = 16


def usable_cores() -> int:
    """CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()


class _Lane:
    """One learner's updates of a block, in order, and which of them a worker took."""

    def __init__(self, learner):
        self.learner = learner
        self.jobs = []
        self.next = 0
        self.busy = False

    @property
    def left(self) -> int:
        return len(self.jobs) - self.next


class UpdateRunner:
    """Runs a block of updates of several learners, on one thread or on several.

    A job is ``(learner, buffer, indices, relabel)``: one update of ``learner`` on the
    transitions of ``buffer`` at ``indices`` (with ``relabel`` the stored option is the
    action, as for a master). Every learner's jobs run in the order given and never two at
    once; different learners share nothing, so running them on different threads changes
    no weight: the indices are drawn before the block, and each update is the same
    operations on the same tensors, with the caller's torch thread count, whichever thread
    runs it. Torch releases the GIL inside its operations, so the threads run on separate
    cores.
    """

    def __init__(self, threads: int = 1, flush_denormal: bool = False):
        if threads < 1:
            raise ValueError(f'update threads must be >= 1, got {threads}')
        self.threads = threads
        self.flush_denormal = flush_denormal
        self._executor = None

    def run(self, jobs) -> list:
        """The TD loss of every job, in the order of ``jobs``."""
        losses = [None] * len(jobs)
        lanes = {}
        for slot, (learner, buffer, indices, relabel) in enumerate(jobs):
            lane = lanes.get(id(learner))
            if lane is None:
                lane = lanes[id(learner)] = _Lane(learner)
            lane.jobs.append((slot, buffer, indices, relabel))
        lanes = list(lanes.values())
        workers = min(self.threads, len(lanes))
        if workers <= 1:
            self._set_float_mode()
            for lane in lanes:
                _run_jobs(lane.learner, lane.jobs, losses)
            return losses
        if self._executor is None:
            self._executor = concurrent.futures.ThreadPoolExecutor(
                self.threads - 1, thread_name_prefix='updates')
        lock = threading.Lock()
        # a new thread starts with OpenMP's default team size, not torch's setting, and a
        # different team size changes the rounding of the same update
        torch_threads = torch.get_num_threads()

        def work():
            torch.set_num_threads(torch_threads)
            self._set_float_mode()
            # a worker that finds no free lane with jobs left stops: every such lane is
            # held by another worker, and no lane gains jobs during the block
            while True:
                with lock:
                    free = [lane for lane in lanes if not lane.busy and lane.left]
                    if not free:
                        return
                    lane = max(free, key=lambda candidate: candidate.left)
                    start, stop = lane.next, min(lane.next + UPDATE_CHUNK, len(lane.jobs))
                    lane.next, lane.busy = stop, True
                try:
                    _run_jobs(lane.learner, lane.jobs[start:stop], losses)
                finally:
                    with lock:
                        lane.busy = False

        helpers = [self._executor.submit(work) for _ in range(workers - 1)]
        try:
            work()
        finally:
            for helper in helpers:
                helper.result()
        return losses

    def _set_float_mode(self):
        # the flush-to-zero flag is a per-thread CPU setting, inherited by new threads
        torch.set_flush_denormal(self.flush_denormal)


def _run_jobs(learner, jobs, losses):
    for slot, buffer, indices, relabel in jobs:
        batch = buffer.gather(indices)
        if relabel:
            batch = batch._replace(action=batch.option)
        losses[slot] = learner.update(batch)


class DQNAgent:
    """The flat baseline: one Q-network over primitive actions and one replay buffer."""

    def __init__(self, config: QLearnerConfig, obs_size: int, num_actions: int,
                 generator: torch.Generator):
        self.config = config
        self.q = QLearner(config, obs_size, num_actions, generator)
        self.buffer = ReplayBuffer(config.buffer_size, obs_size)

    def act(self, obs: torch.Tensor, eps: float, rng: np.random.Generator) -> int:
        """Epsilon-greedy action; the network runs only when the draw exploits."""
        if eps > 0 and rng.random() < eps:
            return int(rng.integers(self.q.num_actions))
        return self.q.greedy(obs)

    def store(self, obs, action, reward, next_obs, terminated):
        """Add one transition to the buffer."""
        self.buffer.add(obs, action, reward, next_obs, terminated)

    def update(self, rng: np.random.Generator):
        """One minibatch update once the buffer holds ``learning_starts``; the loss or None."""
        if len(self.buffer) < self.config.learning_starts:
            return None
        return self.q.update(self.buffer.sample(self.config.batch_size, rng))


def _adam(net: nn.Module, learning_rate: float) -> torch.optim.Adam:
    # fused Adam is about 2.4x faster per step on CPU for these MLPs
    return torch.optim.Adam(net.parameters(), lr=learning_rate, fused=True)


def _load_weights(net: nn.Module, state: dict):
    try:
        net.load_state_dict(state)
    except RuntimeError as error:
        raise ValueError(f'network weights do not fit: {error}') from None

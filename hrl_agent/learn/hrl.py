"""The hierarchical agent of thesis section 3.2: per-task master Q-nets over K sub-policies.

Every network sees the full observation and is trained by Q-learning on the environment
reward. A master picks k in 0..K-1 every step; sub-policy k picks the primitive action. The
loops (cycles, remind blocks) live in ``hrl_agent.learn.trainer``; this module holds the networks,
their buffers and the small verbs.
"""

import copy

import numpy as np
import torch

from hrl_agent.learn import fused
from hrl_agent.learn.config import HRLConfig
from hrl_agent.learn.dqn import load_weights, QLearner
from hrl_agent.learn.networks import grow_output
from hrl_agent.learn.replay import TaskReplay


def derived_seed(*words: int) -> int:
    """A torch seed derived from non-negative integers (run seed, purpose, indices)."""
    return int(np.random.SeedSequence(list(words)).generate_state(1)[0])


def master_init_seed(seed: int, task_id: int, cycle: int, retrain: bool = False) -> int:
    """The torch seed of the master (re-)initialised for ``task_id`` at ``cycle``.

    ``retrain`` selects the seeds of ``HRLTrainer.retrain_master``, whose cycles count apart.
    """
    return derived_seed(seed, 4 if retrain else 1, task_id, cycle)


def subpolicy_init_seed(seed: int, index: int) -> int:
    """The torch seed of sub-policy ``index`` created by a run with ``seed``."""
    return derived_seed(seed, 2, index)


def _generator(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


@torch.no_grad()
def _zero_output(learner: QLearner):
    """Zero a learner's output layer (online and target): its outputs start at its prior."""
    learner.online[-1].weight.zero_()
    learner.online[-1].bias.zero_()
    learner.sync_target()


class HierarchicalAgent:
    """K sub-policies, one master per task, and the task-specific replay buffers."""

    def __init__(self, config: HRLConfig, obs_size: int, num_actions: int, seed: int):
        self.config = config
        self.obs_size = obs_size
        self.num_actions = num_actions
        self.seed = seed
        self.subpolicies = [
            QLearner(config.subpolicy, obs_size, num_actions,
                     _generator(subpolicy_init_seed(seed, k)))
            for k in range(config.num_subpolicies)]
        self._share_counts()
        self.masters = {}  # task id -> QLearner over K outputs
        self.remind_teachers = None  # frozen sub-policy networks (remind_target 'snapshot')
        self.master_replay = TaskReplay(config.master.buffer_size, obs_size,
                                        config.master.replay_graph_gamma)
        self.subpolicy_replay = TaskReplay(config.subpolicy.buffer_size, obs_size,
                                           config.subpolicy.replay_graph_gamma)

    @property
    def num_subpolicies(self) -> int:
        """K."""
        return len(self.subpolicies)

    def _share_counts(self):
        """Point every sub-policy at the first one's count tables (``shared_counts``)."""
        if self.config.shared_counts:
            first = self.subpolicies[0]
            for learner in self.subpolicies[1:]:
                learner.counts = first.counts

    # --- masters ----------------------------------------------------------------------
    def master(self, task_id: int, cycle: int = 0) -> QLearner:
        """The master of ``task_id``, created (seeded by task and cycle) on first use."""
        learner = self.masters.get(task_id)
        if learner is None:
            learner = self.masters[task_id] = QLearner(
                self.config.master, self.obs_size, self.num_subpolicies,
                _generator(master_init_seed(self.seed, task_id, cycle)))
            if self.config.master_init == 'subpolicies':
                learner.prior = self.subpolicy_values
                _zero_output(learner)
        return learner

    def reset_master(self, task_id: int, cycle: int, retrain: bool = False) -> QLearner:
        """Fresh master weights, target and optimiser for ``task_id`` (seeded).

        Under ``master_init: subpolicies`` the output layer starts at zero: the fresh
        master ranks the sub-policies by their own values.
        """
        learner = self.master(task_id, cycle)
        learner.reinitialise(_generator(master_init_seed(self.seed, task_id, cycle, retrain)))
        if self.config.master_init == 'subpolicies':
            _zero_output(learner)
        return learner

    def subpolicy_values(self, obs_rows: np.ndarray) -> np.ndarray:
        """(rows, K): each sub-policy's best acting value at each uint8 observation row.

        The sub-policies share one config, so one input encoding, and with ``shared_counts``
        one count table: inputs and masks are computed once for all K.
        """
        first = self.subpolicies[0]
        inputs = first.net_inputs(obs_rows.astype(np.float32))
        masks = first.acting_masks(obs_rows)
        if self.config.fuse_updates and self.config.shared_counts and \
                all(fused.fusable(learner) for learner in self.subpolicies):
            # one batched pass for all K (the same values as K passes, bit for bit)
            values = fused.stacked_values(self.subpolicies, inputs).numpy().astype(np.float64)
            untried, loops = masks
            if untried is not None:
                values[:, untried] = first.config.untried_value
            if loops is not None:
                values[:, loops] = -np.inf
            return np.ascontiguousarray(values.max(axis=2).T)
        return np.stack([learner.acting_values(
            obs_rows, inputs, masks if learner.counts is first.counts else None).max(axis=1)
            for learner in self.subpolicies], axis=1)

    def master_jobs(self, task_id: int, count: int, rng: np.random.Generator) -> list:
        """``count`` update jobs (``UpdateRunner``) of the task's master, indices drawn now.

        Empty while its master buffer holds fewer than ``learning_starts`` transitions. The
        stored k is the master's action (``relabel``).
        """
        buffer = self.master_replay[task_id]
        cfg = self.config.master
        if len(buffer) < cfg.learning_starts:
            return []
        learner = self.masters[task_id]
        return [(learner, buffer, buffer.sample_indices(cfg.batch_size, rng), True)
                for _ in range(count)]

    def subpolicy_job(self, task_id: int, rng: np.random.Generator):
        """One phi update job: k from one master-buffer transition, then a minibatch.

        Returns ``(k, job)``, or None when a buffer is still below ``learning_starts`` (or,
        with ``subpolicy_batch_by_k``, holds nothing collected under k).
        """
        master_buffer = self.master_replay[task_id]
        sub_buffer = self.subpolicy_replay[task_id]
        cfg = self.config.subpolicy
        if len(master_buffer) == 0 or len(sub_buffer) < cfg.learning_starts:
            return None
        k = int(master_buffer.option[master_buffer.sample_indices(1, rng)[0]])
        option = k if self.config.subpolicy_batch_by_k else None
        indices = sub_buffer.sample_indices(cfg.batch_size, rng, option)
        if indices is None:
            return None
        return k, (self.subpolicies[k], sub_buffer, indices, False)

    def every_subpolicy_jobs(self, task_id: int, rng: np.random.Generator) -> list:
        """One update job per sub-policy on the task's buffer.

        With ``subpolicy_batch_by_k`` each on its own steps (no job for a k without any);
        none while the buffer is below ``learning_starts``.
        """
        buffer = self.subpolicy_replay[task_id]
        cfg = self.config.subpolicy
        if len(buffer) < cfg.learning_starts:
            return []
        jobs = []
        for k, learner in enumerate(self.subpolicies):
            option = k if self.config.subpolicy_batch_by_k else None
            indices = buffer.sample_indices(cfg.batch_size, rng, option)
            if indices is not None:
                jobs.append((learner, buffer, indices, False))
        return jobs

    def remind_jobs(self, task_id: int, rng: np.random.Generator):
        """One remind iteration on an old task: a job per sub-policy, on its buffer.

        Each sub-policy gets its own minibatch, or all share one with
        ``remind_shared_batch``. Returns the K jobs, or None below ``learning_starts``.
        """
        buffer = self.subpolicy_replay[task_id]
        cfg = self.config.subpolicy
        if len(buffer) < cfg.learning_starts:
            return None
        shared = buffer.sample_indices(cfg.batch_size, rng) \
            if self.config.remind_shared_batch else None
        teachers = self.remind_teachers or []
        return [(learner, buffer, shared if shared is not None
                 else buffer.sample_indices(cfg.batch_size, rng),
                 teachers[k] if k < len(teachers) else False)
                for k, learner in enumerate(self.subpolicies)]

    def freeze_remind_teachers(self, states=None):
        """Keep frozen copies of the sub-policies' networks as the remind targets.

        :param states: their weights (``state_dict``'s ``remind_teachers``, on a resume);
            None copies the sub-policies as they are now
        """
        learners = self.subpolicies if states is None else self.subpolicies[:len(states)]
        teachers = [copy.deepcopy(learner.online) for learner in learners]
        for index, net in enumerate(teachers):
            if states is not None:
                load_weights(net, states[index])  # ValueError if they do not fit
            net.requires_grad_(False)
        self.remind_teachers = teachers

    def add_subpolicy(self) -> int:
        """Add one freshly initialised sub-policy; returns the new K.

        The existing sub-policies are untouched. Every master's output layer gains one unit:
        its existing rows are copied, so the Q-values of the old sub-policies are unchanged,
        and the new row is drawn like a fresh layer. Masters get a fresh optimiser and a
        target copy (they are re-initialised every cycle anyway).
        """
        k = self.num_subpolicies
        self.subpolicies.append(QLearner(self.config.subpolicy, self.obs_size,
                                         self.num_actions,
                                         _generator(subpolicy_init_seed(self.seed, k))))
        self._share_counts()
        for task_id, learner in sorted(self.masters.items()):
            grown = grow_output(learner.online, 1,
                                _generator(derived_seed(self.seed, 5, task_id, k)))
            learner.replace_online(grown)
        return self.num_subpolicies

    # --- state ------------------------------------------------------------------------
    def state_dict(self, full_masters: bool = True) -> dict:
        """Sub-policies and masters (without the buffers: see ``buffers``).

        :param full_masters: False keeps only each master's online weights and update count;
            enough when masters are re-initialised every cycle (their targets and optimiser
            states are never used again).
        """
        def master_state(learner):
            if full_masters:
                return learner.state_dict()
            return {'online': learner.online.state_dict(), 'updates': learner.updates}
        state = {
            'subpolicies': [learner.state_dict() for learner in self.subpolicies],
            'masters': {str(t): master_state(m) for t, m in sorted(self.masters.items())},
        }
        if self.remind_teachers is not None:
            state['remind_teachers'] = [net.state_dict() for net in self.remind_teachers]
        return state

    def buffers(self) -> dict:
        """(kind, task id) -> buffer, for kinds 'master_replay' and 'subpolicy_replay'."""
        result = {}
        for kind, replay in (('master_replay', self.master_replay),
                             ('subpolicy_replay', self.subpolicy_replay)):
            for task_id in replay.task_ids():
                result[kind, task_id] = replay[task_id]
        return result

    def load_state_dict(self, state: dict):
        """Restore sub-policies and masters from ``state_dict`` output."""
        subpolicies = state['subpolicies']
        while self.num_subpolicies < len(subpolicies):
            self.subpolicies.append(QLearner(self.config.subpolicy, self.obs_size,
                                             self.num_actions, torch.Generator()))
        if self.num_subpolicies != len(subpolicies):
            raise ValueError(f'checkpoint has {len(subpolicies)} sub-policies, the agent '
                             f'{self.num_subpolicies}')
        for learner, sub_state in zip(self.subpolicies, subpolicies):
            learner.load_state_dict(sub_state)
        self._share_counts()
        self.masters = {}
        for task, master_state in state['masters'].items():
            self.master(int(task)).load_state_dict(master_state)

    def load_buffer(self, kind: str, task_id: int, buffer_state: dict):
        """Restore one task's master or sub-policy buffer."""
        replay = {'master_replay': self.master_replay,
                  'subpolicy_replay': self.subpolicy_replay}.get(kind)
        if replay is None:
            raise ValueError(f'unknown buffer kind {kind!r}')
        replay[task_id].load_state_dict(buffer_state)

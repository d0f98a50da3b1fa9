"""Helpers for the node tests: a private ROS context, spinning with timeouts, small policies."""

import threading
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
import torch

from kitchen_sim.vocabulary import NUM_ACTIONS, OBS_SIZE, OBS_TASK_START


class TinyPolicy:
    """A hierarchical policy of tiny random torch nets, like ``hrl_agent.learn.policy``'s.

    One master per task id in ``task_ids``; ``master_action`` raises ValueError for others.
    """

    def __init__(self, num_subpolicies=3, task_ids=(2, 6), seed=0):
        torch.manual_seed(seed)
        self.num_subpolicies = num_subpolicies
        self.task_ids = tuple(task_ids)
        self.masters = {t: torch.nn.Linear(OBS_SIZE, num_subpolicies) for t in task_ids}
        self.subpolicies = [torch.nn.Linear(OBS_SIZE, NUM_ACTIONS)
                            for _ in range(num_subpolicies)]

    def state_dict(self):
        """All weights, keyed for ``torch.save``."""
        state = {f'master.{t}.{n}': v for t, net in self.masters.items()
                 for n, v in net.state_dict().items()}
        state.update({f'sub.{k}.{n}': v for k, net in enumerate(self.subpolicies)
                      for n, v in net.state_dict().items()})
        return state

    def save(self, path):
        """Write the weights (a plain tensor dict, loadable with ``weights_only=True``)."""
        torch.save(self.state_dict(), path)
        return path

    @classmethod
    def load(cls, path):
        """Read weights written by ``save``."""
        state = torch.load(path, weights_only=True)
        task_ids = sorted({int(k.split('.')[1]) for k in state if k.startswith('master.')})
        num_sub = len({k.split('.')[1] for k in state if k.startswith('sub.')})
        policy = cls(num_sub, task_ids)
        for t, net in policy.masters.items():
            net.load_state_dict({n: state[f'master.{t}.{n}'] for n in ('weight', 'bias')})
        for k, net in enumerate(policy.subpolicies):
            net.load_state_dict({n: state[f'sub.{k}.{n}'] for n in ('weight', 'bias')})
        return policy

    def master_action(self, obs, step=None):
        """Greedy sub-policy index for the task named by the observation's task bits."""
        bits = np.asarray(obs[OBS_TASK_START:], dtype=np.int64)
        task_id = int(bits.dot(1 << np.arange(len(bits))[::-1]))
        if task_id not in self.masters:
            raise ValueError(f'no master for task id {task_id}')
        with torch.no_grad():
            return int(self.masters[task_id](torch.as_tensor(obs)).argmax())

    def subpolicy_action(self, k, obs):
        """Greedy primitive action of sub-policy ``k``."""
        with torch.no_grad():
            return int(self.subpolicies[k](torch.as_tensor(obs)).argmax())

    def act(self, obs, step=None):
        """``(k, action)``."""
        k = self.master_action(obs)
        return k, self.subpolicy_action(k, obs)


class RosFixture:
    """A private context and a single-threaded executor spun on a daemon thread on demand."""

    def __init__(self, domain_id=None):
        self.context = rclpy.Context()
        kwargs = {} if domain_id is None else {'domain_id': domain_id}
        rclpy.init(context=self.context, **kwargs)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def add(self, node):
        """Add a node to the executor (and to the teardown list)."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate, timeout=10.0):
        """Spin (on this thread) until ``predicate()`` is true; True if it became true."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def spin_for(self, seconds):
        """Spin for a while (to let messages flow)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, client, request, timeout=10.0):
        """Call a service; spin until it answers (not spin_until_future_complete: slow)."""
        assert self.spin_until(client.service_is_ready, timeout), \
            f'service {client.srv_name} not available'
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f'no answer from {client.srv_name}'
        return future.result()

    def close(self):
        """Shut the executor down, destroy the nodes, shut the context down."""
        self.executor.shutdown(timeout_sec=5.0)
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


class BackgroundSpin:
    """Spin an executor on a daemon thread (for peers of a blocking call under test)."""

    def __init__(self, executor):
        self.executor = executor
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.01)

    def stop(self):
        """Stop spinning and join the thread."""
        self._stop.set()
        self.thread.join(5.0)


def plain_rollout(policy, task, episodes, seed=0, max_episode_steps=1000, random_start=False,
                  extra_tasks=None):
    """Reference trajectories: ``policy.act`` on a plain ``KitchenEnv`` loop (no graph code)."""
    from kitchen_sim.env import KitchenEnv
    env = KitchenEnv(task=task, max_episode_steps=max_episode_steps, random_start=random_start,
                     extra_tasks=extra_tasks)
    runs = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        actions, rewards, total, done = [], [], 0.0, False
        while not done:
            _, action = policy.act(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            actions.append(action)
            rewards.append(reward)
            total += reward
            done = terminated or truncated
        runs.append({'actions': actions, 'rewards': rewards, 'return': total,
                     'success': terminated, 'steps': len(actions)})
    return runs


def domain_id(offset):
    """A ROS domain id for this test process and module, away from other runs' ids."""
    import os
    return 1 + (os.getpid() * 7 + offset) % 200


class Inbox:
    """Messages received on a topic, for assertions (what ``ros2 topic echo`` would show)."""

    def __init__(self, node, msg_type, topic, qos):
        self.messages = []
        node.create_subscription(msg_type, topic, self.messages.append, qos)

    def data(self):
        """The payloads of multi-array messages, as lists."""
        return [list(m.data) for m in self.messages]


_SMOKE = {}


def smoke_checkpoint(tmp_path_factory, task='make_tea'):
    """A real checkpoint from a short ``smoke`` training, made once per test process."""
    if task not in _SMOKE:
        from hrl_agent.ros.rollout_graph import smoke_checkpoint as train
        _SMOKE[task] = train(task, str(tmp_path_factory.mktemp(f'smoke_{task}')))
    return _SMOKE[task]

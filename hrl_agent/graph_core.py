"""The ROS-free logic of the kitchen graph: lockstep bookkeeping and the reference rollout.

The nodes (``*_node.py``) only move messages; what a message means, which ones are stale
and when an action is applied is decided here, where tests can reach it without ROS.
"""

import dataclasses
import os

import numpy as np

from kitchen_sim.env import KitchenEnv
from kitchen_sim.vocabulary import NUM_ACTIONS, OBS_SIZE


@dataclasses.dataclass
class StepResult:
    """What the simulator tells the graph after applying one action."""

    episode: int
    step: int          # actions applied so far in this episode
    obs: np.ndarray
    reward: float
    cell: tuple
    end: dict = None   # the episode end event, when this step ended the episode


class LockstepSim:
    """A ``KitchenEnv`` that applies exactly one action per announced (episode, step).

    :param env: the environment to drive
    :param seed: the seed of the first episode (later episodes continue its random stream)
    """

    def __init__(self, env: KitchenEnv, seed: int = 0):
        self.env = env
        self.task = env.task.name
        self.episode = 0
        self.step = 0
        self.pending = False
        self.obs = None
        self._seed = seed
        self._reseed = True
        self._return = 0.0
        self._actions = []

    def set_task(self, task):
        """Choose the task of the next episode; ValueError if unknown."""
        self.task = self.env.world.recipes.task(task).name

    def set_seed(self, seed: int):
        """Seed the next episode with ``seed``."""
        self._seed = int(seed)
        self._reseed = True

    def start_episode(self) -> dict:
        """Reset the environment and return the episode start event."""
        seed = self._seed if self._reseed else None
        self._reseed = False
        self.obs, info = self.env.reset(seed=seed, options={'task': self.task})
        self.episode += 1
        self.step = 0
        self.pending = True
        self._return = 0.0
        self._actions = []
        return {'event': 'start', 'episode': self.episode, 'task': info['task'],
                'task_id': info['task_id'], 'cell': list(info['cell'])}

    def check_action(self, episode: int, step: int, action: int):
        """Why an action message cannot be applied now, or None if it can.

        :returns: None, or ``('stale', reason)`` for a message of another step (normal
            after a re-publish), or ``('invalid', reason)`` for an action outside 0..28
        """
        if not self.pending or (episode, step) != (self.episode, self.step):
            return 'stale', (f'action for episode {episode} step {step} ignored: waiting for '
                             + (f'episode {self.episode} step {self.step}' if self.pending
                                else 'no action (no episode running)'))
        if not 0 <= action < NUM_ACTIONS:
            return 'invalid', (f'action {action} outside 0..{NUM_ACTIONS - 1} '
                               f'(episode {episode} step {step}): ignored')
        return None

    def apply(self, action: int) -> StepResult:
        """Apply the pending step's action (the caller checked it with ``check_action``)."""
        obs, reward, terminated, truncated, info = self.env.step(int(action))
        self.step += 1
        self._return += reward
        self._actions.append(int(action))
        self.obs = obs
        result = StepResult(self.episode, self.step, obs, float(reward), tuple(info['cell']))
        if terminated or truncated:
            self.pending = False
            result.end = {'event': 'end', 'episode': self.episode, 'task': info['task'],
                          'steps': self.step, 'return': self._return,
                          'success': bool(terminated), 'truncated': bool(truncated),
                          'actions': self._actions, 'final_observation': obs.tolist()}
        return result


class ExecutorCore:
    """Pairs an observation with the master's choice for the same step.

    :param index: the one sub-policy this executor runs, or -1 for all of them
    """

    def __init__(self, index: int = -1):
        self.index = index
        self._obs = None     # (episode, step, obs)
        self._choice = None  # (episode, step, k)

    def hosts(self, k: int) -> bool:
        """Whether this executor runs sub-policy ``k``."""
        return self.index < 0 or k == self.index

    def on_observation(self, episode, step, obs):
        """Store an observation; ``(episode, step, k, obs)`` if its choice is already here."""
        self._obs = (episode, step, obs)
        return self._match()

    def on_choice(self, episode, step, k):
        """Store the master's choice; ``(episode, step, k, obs)`` if its observation is here."""
        if not self.hosts(k):
            return None
        self._choice = (episode, step, k)
        return self._match()

    def _match(self):
        if self._obs is None or self._choice is None \
                or self._obs[:2] != self._choice[:2]:
            return None
        episode, step, k = self._choice
        self._choice = None  # one action per choice; a re-sent choice is answered again
        return episode, step, k, self._obs[2]


def observation_array(values) -> np.ndarray:
    """The observation as the float32 array the policy takes."""
    obs = np.asarray(values, dtype=np.float32)
    if obs.shape != (OBS_SIZE,):
        raise ValueError(f'observation must have {OBS_SIZE} numbers, got shape {obs.shape}')
    return obs


def checked_checkpoint(path: str) -> str:
    """The checkpoint path if the file exists; ValueError naming it otherwise."""
    if not path:
        raise ValueError('no checkpoint set (parameter checkpoint is empty)')
    if not os.path.isfile(path):
        raise ValueError(f'checkpoint {path!r} not found')
    return path


def load_checked(path: str, loader=None):
    """Load a policy checkpoint with ``loader`` (default ``hrl_agent.policy.load_policy``).

    :raises ValueError: missing file, or a file the loader cannot read (reason included)
    """
    if loader is None:
        from hrl_agent.policy import load_policy as loader
    checked_checkpoint(path)
    try:
        return loader(path)
    except ValueError:
        raise
    except Exception as error:  # a corrupt or foreign file: report, do not crash the node
        raise ValueError(f'cannot load checkpoint {path!r}: {type(error).__name__}: '
                         f'{error}') from None


def reference_rollout(policy, task, episodes, seed=0, random_start=False, env=None):
    """The same rollout as the graph's, in-process: ``policy.act`` on a ``KitchenEnv``.

    :returns: one end event per episode (keys as the simulator node's end events)
    """
    env = env or KitchenEnv(task=task, random_start=random_start)
    sim = LockstepSim(env, seed)
    sim.set_task(task)
    ends = []
    for _ in range(episodes):
        sim.start_episode()
        while sim.pending:
            _, action = policy.act(sim.obs)
            result = sim.apply(action)
        ends.append(result.end)
    return ends

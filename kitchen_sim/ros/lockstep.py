"""The simulator's side of the graph, ROS-free.

One action per announced step, and the in-process reference rollout the graph must
reproduce.

The nodes only move messages; what a message means, which ones are stale and when an action
is applied is decided here, where tests can reach it without ROS.
"""

import dataclasses

import numpy as np

from kitchen_sim.env import KitchenEnv
from kitchen_sim.rules import Recipes
from kitchen_sim.vocabulary import NUM_ACTIONS, OBS_SIZE
from kitchen_sim.world import World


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

    def world_with_task_files(self, task_files, next_task=None) -> World:
        """This world with its task registry rebuilt from ``task_files``; nothing changes yet.

        The layout, the rules and the rollout stay. The running task, and the next one
        unless ``next_task`` replaces it (the caller checks that one against the new world),
        must keep their id and goal.

        :raises ValueError: a file that does not load, or one that drops or redefines a task
            in use; the reason names the file or the task
        """
        world = self.env.world
        recipes = Recipes.load(world.recipes.source, extra_tasks=list(task_files))
        in_use = {self.env.task.name} | ({self.task} if next_task is None else set())
        for name in sorted(in_use):
            old = world.recipes.task(name)
            try:
                new = recipes.task(name)
            except ValueError:
                raise ValueError(f'task {name} is in use (running or next) and these task '
                                 'files do not define it') from None
            if (new.id, new.goal_mask, new.goal_value) != (old.id, old.goal_mask,
                                                           old.goal_value):
                raise ValueError(f'task {name} is in use (running or next) and these task '
                                 'files change its id or goal')
        return World(world.layout, recipes)

    def use_world(self, world: World):
        """Switch to a world from :meth:`world_with_task_files` (the episode goes on)."""
        self.env.world = world
        self.env.task = world.recipes.task(self.env.task.name)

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


def observation_array(values) -> np.ndarray:
    """The observation as the float32 array the policy takes."""
    obs = np.asarray(values, dtype=np.float32)
    if obs.shape != (OBS_SIZE,):
        raise ValueError(f'observation must have {OBS_SIZE} numbers, got shape {obs.shape}')
    return obs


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
            _, action = policy.act(sim.obs, sim.step)
            result = sim.apply(action)
        ends.append(result.end)
    return ends

"""The Gymnasium environment over the kitchen world."""

import gymnasium as gym
import numpy as np

from kitchen_sim.vocabulary import MAX_EPISODE_STEPS, NUM_ACTIONS, OBS_SIZE, \
    REWARD_TASK_DONE
from kitchen_sim.world import World


class KitchenEnv(gym.Env):
    """A household robot in a 20 x 20 grid house doing kitchen chores (``KitchenSim-v0``).

    **Actions** ``Discrete(29)``: 0 move_up, 1 move_down, 2 move_left, 3 move_right,
    4 open_door, 5 close_door, 6 open_tap, 7 close_tap, 8 fill, 9 add_and_mix,
    10 turn_on_fire, 11 turn_off_fire, 12 heat_up, 13 drain, 14 scrub, 15 rinse_and_dry,
    16 get_saucepan, 17 get_frying_pan, 18 get_tea, 19 get_soup_jar, 20 get_pasta,
    21 get_sauce, 22 get_cleaning_cloth, 23 get_cleaning_product, 24 get_eggs, 25 get_milk,
    26 get_pancake_mix, 27 whisk, 28 flip. A non-move action uses the appliance it names and
    needs the robot on a floor cell next to it. What each action needs and does is data:
    ``config/recipes.yaml``.

    **Observation** ``Box(0, hi, (29,), float32)``: 0-1 the robot's x, y; 2-23 the 22 flags
    cabinet_door_open, has_tea, has_soup_jar, has_cleaning_cloth, has_cleaning_product,
    has_pasta, has_sauce, has_eggs, has_milk, has_pancake_mix, pasta_drained, whisked,
    rinsed, item_cooked, fire_on, tap_open, saucepan_in_hand, frying_pan_in_hand,
    saucepan_full, heated_up, has_boiling_water, stove_cleaned; 24-28 the intended task's
    id in 5 bits, most significant first (room for 31 tasks without resizing any network).

    **Rewards**: -0.1 a move onto floor; -3 a move into a wall or furniture; -3 an inadequate
    action (preconditions do not hold, or it would change nothing); 0 an adequate action;
    +100 on the step that completes the intended task. Completing another task pays nothing.

    **Episode end**: terminated when the intended task's goal holds; truncated after
    ``max_episode_steps`` (1000) steps. Task 0 (``do_nothing``) has no goal.

    **Info**: ``adequate`` (bool), ``goals_met`` (names of tasks whose goal holds now),
    ``task`` and ``task_id`` (the intended task), ``action_mask`` (29 bools: adequate
    actions in the new state), ``cell`` ((x, y)).

    **Arguments**: ``task`` (name or id, default ``make_pancakes``), ``layout`` (name in
    ``config/layouts`` or a path; default ``compact_kitchen``), ``recipes``, ``extra_tasks``
    (task files merged into the registry), ``random_start`` (uniform start over the
    kitchen's free cells), ``max_episode_steps``, ``render_mode`` (``rgb_array``,
    ``ansi``). ``reset(options={'task': ..., 'random_start': ...})`` switches per episode.

    **Version history**: v0, the reconstruction of ``shared/design/kitchen.md``.
    """

    metadata = {'render_modes': ['rgb_array', 'ansi'], 'render_fps': 8}

    def __init__(self, task='make_pancakes', layout='compact_kitchen', recipes='recipes',
                 extra_tasks=None, random_start=False, max_episode_steps=MAX_EPISODE_STEPS,
                 render_mode=None, world=None):
        if render_mode is not None and render_mode not in self.metadata['render_modes']:
            raise ValueError(f'render_mode {render_mode!r} not in '
                             f'{self.metadata["render_modes"]}')
        if not isinstance(max_episode_steps, int) or max_episode_steps < 1:
            raise ValueError(f'max_episode_steps must be a positive int, got '
                             f'{max_episode_steps!r}')
        self.world = world or World.load(layout, recipes, extra_tasks)
        self.task = self.world.recipes.task(task)
        self.random_start = bool(random_start)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.action_space = gym.spaces.Discrete(NUM_ACTIONS)
        high = np.ones(OBS_SIZE, dtype=np.float32)
        high[0] = self.world.layout.width - 1
        high[1] = self.world.layout.height - 1
        self.observation_space = gym.spaces.Box(np.zeros(OBS_SIZE, np.float32), high,
                                                dtype=np.float32)
        self._kitchen_cells = self.world.layout.kitchen_cells()
        self.state = self.world.initial_state()
        self.elapsed = 0
        self._done = True

    # --- Gymnasium API --------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        """Start an episode; ``options`` may hold ``task`` and ``random_start``."""
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {'task', 'random_start'}
        if unknown:
            raise ValueError(f'unknown reset options {sorted(unknown)}')
        if 'task' in options:
            self.task = self.world.recipes.task(options['task'])
        if 'random_start' in options:
            self.random_start = bool(options['random_start'])
        cell = None
        if self.random_start:
            cell = self._kitchen_cells[self.np_random.integers(len(self._kitchen_cells))]
        self.state = self.world.initial_state(cell)
        self.elapsed = 0
        self._done = False
        return self.world.observe(self.state, self.task.id), self._info(True)

    def step(self, action):
        """Apply one primitive action."""
        action = _action_index(action)
        if self._done:
            raise RuntimeError('episode is over: call reset() before step()')
        self.state, reward, adequate = self.world.step(self.state, action)
        self.elapsed += 1
        terminated = self.task.id != 0 and self.task.holds(self.state & self.world.fact_mask)
        if terminated:
            reward += REWARD_TASK_DONE
        truncated = not terminated and self.elapsed >= self.max_episode_steps
        self._done = terminated or truncated
        obs = self.world.observe(self.state, self.task.id)
        return obs, reward, terminated, truncated, self._info(adequate)

    def render(self):
        """An RGB array or a text grid, as ``render_mode`` says."""
        from kitchen_sim import render
        if self.render_mode == 'rgb_array':
            return render.render_rgb(self.world, self.state)
        if self.render_mode == 'ansi':
            return render.render_ansi(self.world, self.state, self.task.name)
        return None

    # --- helpers --------------------------------------------------------------------
    def set_task(self, task):
        """Switch the intended task (takes effect now; the next reset keeps it)."""
        self.task = self.world.recipes.task(task)

    def _info(self, adequate):
        return {
            'adequate': adequate,
            'goals_met': self.world.goals_met(self.state),
            'task': self.task.name,
            'task_id': self.task.id,
            'action_mask': self.world.adequate_mask(self.state),
            'cell': self.world.cell(self.state),
        }


def _action_index(action) -> int:
    """Validate an action (int or integer numpy scalar/0-d array) and return its index."""
    if type(action) is int and 0 <= action < NUM_ACTIONS:  # the common case, checked first
        return action
    if isinstance(action, np.ndarray) and action.shape == () \
            and np.issubdtype(action.dtype, np.integer):
        action = action.item()
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        raise ValueError(f'action must be an integer in 0..{NUM_ACTIONS - 1}, '
                         f'got {action!r} of type {type(action).__name__}')
    if not 0 <= action < NUM_ACTIONS:
        raise ValueError(f'action {action} outside 0..{NUM_ACTIONS - 1}')
    return int(action)

"""The world: a layout and recipes bound into one fast, memoised transition function.

A world state is one integer: ``(cell_index << num_facts) | fact_bits`` with
``cell_index = y * width + x``. ``World.step`` maps (state, action) to
(next state, reward, adequate) and caches every answer, so after warm-up a step is a
dictionary lookup. Task rewards are added by the caller, which knows the intended task.
"""

import numpy as np

from kitchen_sim.layout import Layout
from kitchen_sim.rules import Recipes
from kitchen_sim.vocabulary import MOVE_DELTAS, NUM_ACTIONS, OBS_FACTS_START, OBS_SIZE, \
    OBS_TASK_START, OBSERVED_FACTS, REWARD_ADEQUATE, REWARD_BUMP, REWARD_INADEQUATE, \
    REWARD_MOVE, TASK_BITS


class World:
    """A validated layout plus recipes, with the memoised transition function."""

    def __init__(self, layout: Layout, recipes: Recipes):
        missing = recipes.appliances_used - layout.reachable_appliances()
        if missing:
            raise ValueError(
                f'layout {layout.name}: unreachable appliances {sorted(missing)}: recipes in '
                f'{recipes.source} need them, but no reachable floor cell is next to them')
        for action, per_action in enumerate(recipes.variants):
            for i, first in enumerate(per_action):
                for second in per_action[i + 1:]:
                    if first.appliance == second.appliance:
                        continue
                    both = [c for c, near in layout.adjacent.items()
                            if {first.appliance, second.appliance} <= near]
                    if both and not first.excludes(second):
                        raise ValueError(
                            f'{recipes.source}: action {action} has variants at '
                            f'{first.appliance} and {second.appliance}, both usable from '
                            f'{both[0]} of layout {layout.name}')
        self.layout = layout
        self.recipes = recipes
        self.num_facts = len(recipes.facts)
        self.fact_mask = (1 << self.num_facts) - 1
        self._width = layout.width
        self._moves = tuple(MOVE_DELTAS.get(a) for a in range(NUM_ACTIONS))
        self._cache = {}
        self._obs_cache = {}
        self._mask_cache = {}
        self._goals_cache = {}

    @classmethod
    def load(cls, layout='compact_kitchen', recipes='recipes', extra_tasks=None) -> 'World':
        """Load a world from config names or paths."""
        return cls(Layout.load(layout), Recipes.load(recipes, extra_tasks))

    # --- state encoding -------------------------------------------------------------
    def encode(self, cell, bits: int = 0) -> int:
        """State integer for the robot at ``cell`` = (x, y) with the given fact bits."""
        return ((cell[1] * self._width + cell[0]) << self.num_facts) | bits

    def cell(self, state: int) -> tuple:
        """(x, y) of the robot."""
        return divmod(state >> self.num_facts, self._width)[::-1]

    def facts(self, state: int) -> int:
        """The fact bits of a state."""
        return state & self.fact_mask

    def initial_state(self, cell=None) -> int:
        """All facts false, robot at ``cell`` (default: the layout's start)."""
        return self.encode(cell or self.layout.start, 0)

    def fact_names(self, state: int) -> list:
        """Names of the true facts, for printing."""
        bits = self.facts(state)
        return [name for i, name in enumerate(self.recipes.facts) if bits >> i & 1]

    # --- dynamics -------------------------------------------------------------------
    def step(self, state: int, action: int):
        """Return ``(next_state, reward, adequate)``; ``action`` must be a valid index."""
        key = state * NUM_ACTIONS + action
        hit = self._cache.get(key)
        if hit is None:
            hit = self._cache[key] = self._compute(state, action)
        return hit

    def _compute(self, state, action):
        x, y = self.cell(state)
        bits = state & self.fact_mask
        delta = self._moves[action]
        if delta is not None:
            nx, ny = x + delta[0], y + delta[1]
            if self.layout.is_floor(nx, ny):
                return self.encode((nx, ny), bits), REWARD_MOVE, True
            return state, REWARD_BUMP, False
        near = self.layout.adjacent[(x, y)]
        for variant in self.recipes.variants[action]:
            if variant.appliance in near and variant.matches(bits):
                new_bits = variant.apply(bits)
                if new_bits != bits:
                    return self.encode((x, y), new_bits), REWARD_ADEQUATE, True
                break
        return state, REWARD_INADEQUATE, False

    def apply_facts(self, cell, bits: int, action: int):
        """Non-move action at ``cell``: the new fact bits, or None if inadequate."""
        next_state, _, adequate = self.step(self.encode(cell, bits), action)
        return (next_state & self.fact_mask) if adequate else None

    def adequate_mask(self, state: int) -> np.ndarray:
        """Boolean mask over the 29 actions: which are adequate in ``state`` (a fresh array)."""
        mask = self._mask_cache.get(state)
        if mask is None:
            mask = np.array([self.step(state, a)[2] for a in range(NUM_ACTIONS)], dtype=bool)
            mask.flags.writeable = False
            self._mask_cache[state] = mask
        return mask.copy()

    # --- observation ----------------------------------------------------------------
    def observe(self, state: int, task_id: int) -> np.ndarray:
        """The 29-number observation (float32); a fresh array the caller may keep."""
        key = (state << TASK_BITS) | task_id
        obs = self._obs_cache.get(key)
        if obs is None:
            obs = np.zeros(OBS_SIZE, dtype=np.float32)
            x, y = self.cell(state)
            obs[0], obs[1] = x, y
            bits = state & self.fact_mask
            for i in range(len(OBSERVED_FACTS)):
                obs[OBS_FACTS_START + i] = bits >> i & 1
            for i in range(TASK_BITS):
                obs[OBS_TASK_START + i] = task_id >> (TASK_BITS - 1 - i) & 1
            obs.flags.writeable = False
            self._obs_cache[key] = obs
        return obs.copy()

    def goals_met(self, state: int) -> list:
        """Names of the tasks whose goal holds in ``state`` (a fresh list)."""
        bits = state & self.fact_mask
        names = self._goals_cache.get(bits)
        if names is None:
            names = self._goals_cache[bits] = tuple(
                t.name for t in self.recipes.tasks if t.holds(bits))
        return list(names)

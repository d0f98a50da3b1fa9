"""Exact shortest plans: uniform-cost search over (work cell, facts), with relevance pruning.

Two facts keep the search small and exact:
- every optimal plan is a sequence of non-move actions separated by shortest walks, and a
  non-move action can only be adequate next to its appliance; so the search runs over
  "work cells" (floor cells next to an appliance some rule uses) and fact bits: a non-move
  action costs 1, walking to another work cell costs its grid distance;
- a rule variant that writes no *useful* literal never appears in an optimal plan. The useful
  literals are the goal's, closed under "a preconditon of a variant that writes a useful
  literal". Because the variants of an action exclude each other (the loader checks it),
  deleting such a variant's step from a plan leaves every later useful step applicable and
  the goal reached, so the plan was not shortest. The test suite checks the planner against
  a plain breadth-first search over primitive actions.
"""

import dataclasses
import functools
import heapq

from kitchen_sim.rules import MOVE_ACTIONS
from kitchen_sim.vocabulary import MOVE_DELTAS, NUM_ACTIONS
from kitchen_sim.world import World

_MOVE_FOR_DELTA = {delta: int(action) for action, delta in MOVE_DELTAS.items()}


@dataclasses.dataclass(frozen=True)
class Plan:
    """A shortest action sequence and the states it passes through."""

    actions: tuple
    states: tuple  # len(actions) + 1 states, from the start state to the goal state

    def __len__(self):
        return len(self.actions)

    @property
    def non_move_actions(self) -> tuple:
        """The plan without its moves."""
        return tuple(a for a in self.actions if a not in MOVE_ACTIONS)


class Planner:
    """Shortest plans for the tasks of one world."""

    def __init__(self, world: World):
        self.world = world
        layout = world.layout
        used = world.recipes.appliances_used
        self.work_cells = tuple(sorted(c for c, near in layout.adjacent.items() if near & used))
        self._actions_at = {}
        for cell in self.work_cells:
            near = layout.adjacent[cell]
            self._actions_at[cell] = tuple(
                a for a in range(NUM_ACTIONS)
                if any(v.appliance in near for v in world.recipes.variants[a]))
        self._walks = {cell: layout.shortest_moves(cell) for cell in self.work_cells}

    def walk(self, source, target) -> list:
        """Move actions of one shortest walk from ``source`` to ``target``."""
        tree = self._walks.get(target) or self.world.layout.shortest_moves(target)
        if source not in tree:
            raise ValueError(f'{target} is not reachable from {source}')
        moves, cell = [], source
        while cell != target:
            nxt = tree[cell][1]  # one step closer to target
            moves.append(_MOVE_FOR_DELTA[(nxt[0] - cell[0], nxt[1] - cell[1])])
            cell = nxt
        return moves

    @functools.lru_cache(maxsize=4096)
    def useful_variants(self, task_id: int, bits: int) -> frozenset:
        """Ids of the rule variants that can appear in a shortest plan from facts ``bits``.

        A precondition literal that already holds and that no chosen variant can undo
        stays true along the pruned plan, so it needs no achiever; that keeps, e.g., the
        frying-pan rules out of a tea plan.
        """
        task = self.world.recipes.task(task_id)
        variants = [v for per_action in self.world.recipes.variants for v in per_action]
        goal = set(_literals(task.goal_mask, task.goal_value))
        chosen = set()
        while True:
            written = set().union(*(v.writes() for v in variants if id(v) in chosen))
            useful = set(goal)
            for variant in variants:
                if id(variant) not in chosen:
                    continue
                needed = set(_literals(variant.require_mask, variant.require_value))
                needed |= {(b, True) for b, _ in _literals(variant.any_mask, variant.any_mask)}
                needed |= {(src, True) for src, dst in variant.transfers}
                # An `unless` that can come to hold must be liftable: falsifying any one of
                # its literals lifts it, so all their negations are useful.
                blocking = list(_literals(variant.unless_mask, variant.unless_value))
                if blocking and all(bool(bits & b) == v or (b, v) in written
                                    for b, v in blocking):
                    needed |= {(b, not v) for b, v in blocking}
                for bit, value in needed:
                    kept = bool(bits & bit) == value and (bit, not value) not in written
                    if not kept:
                        useful.add((bit, value))
            grown = {id(v) for v in variants if v.writes() & useful}
            if grown <= chosen:
                return frozenset(chosen)
            chosen |= grown

    def _useful_step(self, cell, bits, action, useful):
        """New fact bits if ``action`` at ``cell`` applies a useful variant, else None."""
        near = self.world.layout.adjacent[cell]
        for variant in self.world.recipes.variants[action]:
            if variant.appliance in near and variant.matches(bits):
                if id(variant) not in useful:
                    return None
                new_bits = variant.apply(bits)
                return new_bits if new_bits != bits else None
        return None

    def plan(self, state: int, task) -> Plan | None:
        """A shortest plan from ``state`` to ``task``'s goal, or None if there is none.

        :param task: a task name, id or ``Task``.
        """
        task = self.world.recipes.task(task) if not hasattr(task, 'holds') else task
        if task.id == 0:
            raise ValueError('do_nothing has no goal to plan for')
        world = self.world
        start_cell, start_bits = world.cell(state), world.facts(state)
        if task.holds(start_bits):
            return Plan((), (state,))
        useful = self.useful_variants(task.id, start_bits)
        start_walks = self._walks.get(start_cell) or world.layout.shortest_moves(start_cell)
        best = {}
        parent = {}
        frontier = []
        counter = 0
        for cell in self.work_cells:
            if cell in start_walks:
                node = (cell, start_bits)
                cost = start_walks[cell][0]
                if cost < best.get(node, 1 << 30):
                    best[node] = cost
                    parent[node] = None
                    heapq.heappush(frontier, (cost, counter, node))
                    counter += 1
        while frontier:
            cost, _, node = heapq.heappop(frontier)
            if cost > best[node]:
                continue
            cell, bits = node
            if task.holds(bits):
                return self._rebuild(state, node, parent)
            successors = []
            for action in self._actions_at[cell]:
                new_bits = self._useful_step(cell, bits, action, useful)
                if new_bits is not None:
                    successors.append(((cell, new_bits), cost + 1, action))
            walks = self._walks[cell]
            for other in self.work_cells:
                if other != cell:
                    successors.append(((other, bits), cost + walks[other][0], None))
            for nxt, nxt_cost, action in successors:
                if nxt_cost < best.get(nxt, 1 << 30):
                    best[nxt] = nxt_cost
                    parent[nxt] = (node, action)
                    heapq.heappush(frontier, (nxt_cost, counter, nxt))
                    counter += 1
        return None

    def _rebuild(self, state, node, parent):
        steps = []
        while parent[node] is not None:
            previous, action = parent[node]
            steps.append((previous, node, action))
            node = previous
        actions = self.walk(self.world.cell(state), node[0])
        for previous, current, action in reversed(steps):
            actions += [action] if action is not None else self.walk(previous[0], current[0])
        states = [state]
        for action in actions:
            states.append(self.world.step(states[-1], action)[0])
        return Plan(tuple(actions), tuple(states))

    @functools.lru_cache(maxsize=None)
    def distance(self, state: int, task_id: int) -> int | None:
        """Length of a shortest plan (memoised), or None if the goal is unreachable."""
        plan = self.plan(state, task_id)
        return None if plan is None else len(plan)

    def optimal_actions(self, state: int, task_id: int) -> frozenset:
        """Every action that starts some shortest plan from ``state``."""
        here = self.distance(state, task_id)
        if not here:
            return frozenset()
        result = set()
        for action in range(NUM_ACTIONS):
            nxt, _, adequate = self.world.step(state, action)
            if adequate and self.distance(nxt, task_id) == here - 1:
                result.add(action)
        return frozenset(result)


def _literals(mask: int, value: int):
    """(bit, bool) pairs of the bits set in ``mask``."""
    bit = 1
    while bit <= mask:
        if mask & bit:
            yield bit, bool(value & bit)
        bit <<= 1

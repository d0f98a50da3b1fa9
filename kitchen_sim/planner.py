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

A composite goal (``all_of`` several tasks) multiplies the facts the search goes through, one
part's progress times the other's. Its search is an A* whose heuristic stays exact-safe
(admissible and consistent): the walk to the nearest cell where a useful action applies, plus
a sum of pattern databases, one per part, over the facts that part touches, in which each
useful non-move action's cost is split among the parts it is useful to (cost partitioning:
the parts' shares add up to at most the action's cost, so the sum is a lower bound).
"""

import collections
import dataclasses
import functools
import heapq
import math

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
    """Shortest plans for the tasks of one world.

    :param composite_heuristic: search composite goals with A* (off: uniform-cost, as every
        other goal; the same plans' lengths, slower; the tests compare the two)
    """

    def __init__(self, world: World, composite_heuristic: bool = True):
        self.world = world
        self.composite_heuristic = composite_heuristic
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
        self._variants = [v for per_action in world.recipes.variants for v in per_action]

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

    def useful_variants(self, task_id: int, bits: int) -> frozenset:
        """Ids of the rule variants that can appear in a shortest plan from facts ``bits``.

        A precondition literal that already holds and that no chosen variant can undo
        stays true along the pruned plan, so it needs no achiever; that keeps, e.g., the
        frying-pan rules out of a tea plan.
        """
        task = self.world.recipes.task(task_id)
        return self._useful_for_goal(task.goal_mask, task.goal_value, bits)

    @functools.lru_cache(maxsize=4096)
    def _useful_for_goal(self, goal_mask: int, goal_value: int, bits: int) -> frozenset:
        variants = self._variants
        goal = set(_literals(goal_mask, goal_value))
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
        steps_for = _UsefulSteps(self, useful)
        heuristic = _CompositeHeuristic(self, task, start_bits, useful) \
            if self.composite_heuristic and len(task.parts) > 1 else None
        scale = heuristic.scale if heuristic else 1
        start_walks = self._walks.get(start_cell) or world.layout.shortest_moves(start_cell)
        best = {}
        parent = {}
        frontier = []
        counter = 0

        def push(node, cost):
            nonlocal counter
            estimate = heuristic(*node) if heuristic else 0
            if estimate is not None:  # None: the goal cannot be reached from there
                # among equal bounds the deepest first: the last layer is searched least
                heapq.heappush(frontier, (cost * scale + estimate, -cost, counter, node))
                counter += 1

        for cell in steps_for(start_bits):  # a walk only ever ends where something is done
            if cell in start_walks:
                node = (cell, start_bits)
                cost = start_walks[cell][0]
                if cost < best.get(node, 1 << 30):
                    best[node] = cost
                    parent[node] = None
                    push(node, cost)
        while frontier:
            _, negative_cost, _, node = heapq.heappop(frontier)
            cost = -negative_cost
            if cost > best[node]:
                continue
            cell, bits = node
            if task.holds(bits):
                return self._rebuild(state, node, parent)
            steps = steps_for(bits)
            successors = [((cell, new_bits), cost + 1, action)
                          for action, new_bits in steps.get(cell, ())]
            walks = self._walks[cell]
            successors += [((other, bits), cost + walks[other][0], None)
                           for other in steps if other != cell]
            for nxt, nxt_cost, action in successors:
                if nxt_cost < best.get(nxt, 1 << 30):
                    best[nxt] = nxt_cost
                    parent[nxt] = (node, action)
                    push(nxt, nxt_cost)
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


class _UsefulSteps:
    """Facts -> {work cell: [(action, new facts), ...]} of the useful steps, memoised.

    Variants of one action that could both match at one cell exclude each other (the loader
    and ``World`` check it), so a matching useful variant is the one that applies at every
    work cell next to its appliance.
    """

    def __init__(self, planner: 'Planner', useful: frozenset):
        cells_at = collections.defaultdict(list)
        for cell in planner.work_cells:
            for appliance in planner.world.layout.adjacent[cell]:
                cells_at[appliance].append(cell)
        self._steps = [(action, variant, cells_at[variant.appliance])
                       for action, per_action in enumerate(planner.world.recipes.variants)
                       for variant in per_action if id(variant) in useful]
        self._memo = {}

    def __call__(self, bits: int) -> dict:
        steps = self._memo.get(bits)
        if steps is None:
            steps = {}
            for action, variant, cells in self._steps:
                if variant.matches(bits):
                    new_bits = variant.apply(bits)
                    if new_bits != bits:
                        for cell in cells:
                            steps.setdefault(cell, []).append((action, new_bits))
            self._memo[bits] = steps
        return steps


class _CompositeHeuristic:
    """A consistent lower bound on the cost to a composite goal, in units of ``1/scale``.

    ``h(cell, bits)`` = the walk to the nearest work cell where a useful action applies now
    (moves) + the sum over parts of a pattern database (non-move actions, cost-partitioned).
    Each database is the exact cost, with moves free and each action costing its share,
    to reach the goal's literals on the part's facts when only those facts are kept and the
    rest may be anything (preconditions on dropped facts hold, blocks on them do not).
    """

    def __init__(self, planner: 'Planner', task, start_bits: int, useful: frozenset):
        self.planner = planner
        self.task = task
        variants = [v for v in planner._variants if id(v) in useful]
        self._variants = variants
        parts = task.parts
        useful_to = [planner._useful_for_goal(mask, value, start_bits) for mask, value in parts]
        self.scale = math.lcm(*range(1, len(parts) + 1))
        self._move_share = self.scale // len(parts)
        self._cell_index = {cell: i for i, cell in enumerate(planner.work_cells)}
        self._tables = []
        for i, (mask, value) in enumerate(parts):
            shares = {}
            pattern = mask
            for variant in variants:
                owners = [j for j, ids in enumerate(useful_to) if id(variant) in ids] \
                    or [0]
                shares[id(variant)] = self.scale // len(owners) if i in owners else 0
                if i in owners:
                    pattern |= (variant.require_mask | variant.any_mask | variant.set_mask
                                | sum(s | d for s, d in variant.transfers))
            self._tables.append((pattern, self._database(pattern, shares, start_bits)))

    def _database(self, pattern: int, shares: dict, start_bits: int) -> dict:
        """Projected facts -> exact partitioned cost to the goal on ``pattern``, per work cell.

        Moves cost ``move_share`` each, non-move actions their part's share.
        """
        planner = self.planner
        into = collections.defaultdict(list)  # facts -> [(facts before, cost, appliance)]
        start = start_bits & pattern
        seen, queue = {start}, [start]
        while queue:
            bits = queue.pop()
            for variant in self._variants:
                for nxt in _projected_outcomes(variant, bits, pattern):
                    if nxt != bits:
                        into[nxt].append((bits, shares[id(variant)], variant.appliance))
                        if nxt not in seen:
                            seen.add(nxt)
                            queue.append(nxt)
        cells = planner.work_cells
        count = len(cells)
        near = [planner.world.layout.adjacent[cell] for cell in cells]
        walk = [[planner._walks[target][cell][0] * self._move_share for target in cells]
                for cell in cells]  # walk[target][source]
        goal_mask, goal_value = self.task.goal_mask & pattern, self.task.goal_value & pattern
        distance = {b: [math.inf] * count for b in seen}  # facts -> cost per work cell
        frontier = []
        for bits, row in distance.items():
            if bits & goal_mask == goal_value:
                row[:] = [0] * count
                frontier += [(0, c, bits) for c in range(count)]
        while frontier:
            cost, c, bits = heapq.heappop(frontier)
            row = distance[bits]
            if cost > row[c]:
                continue
            for source, step in enumerate(walk[c]):
                if cost + step < row[source]:
                    row[source] = cost + step
                    heapq.heappush(frontier, (cost + step, source, bits))
            for previous, step, appliance in into[bits]:
                before = distance[previous]
                if cost + step < before[c] and appliance in near[c]:
                    before[c] = cost + step
                    heapq.heappush(frontier, (cost + step, c, previous))
        return distance

    def __call__(self, cell, bits: int):
        """The bound for a search node, or None where the goal is out of reach."""
        if self.task.holds(bits):
            return 0
        total, c = 0, self._cell_index[cell]
        for pattern, table in self._tables:
            row = table.get(bits & pattern)
            if row is None or row[c] == math.inf:
                return None
            total += row[c]
        return total


def _projected_outcomes(variant, bits: int, pattern: int) -> tuple:
    """Facts on ``pattern`` after ``variant``, if it may apply when only those are known."""
    required = variant.require_mask & pattern
    if bits & required != variant.require_value & pattern:
        return ()
    if variant.any_mask and variant.any_mask & ~pattern == 0 and not bits & variant.any_mask:
        return ()
    if variant.unless_mask and variant.unless_mask & ~pattern == 0 \
            and bits & variant.unless_mask == variant.unless_value:
        return ()
    outcomes = [bits]
    for src, dst in variant.transfers:
        moved = []
        for b in outcomes:
            if src & pattern:
                moved.append((b & ~src) | (dst & pattern) if b & src else b)
            else:  # the source is unknown: the transfer may or may not happen
                moved += [b, b | (dst & pattern)]
        outcomes = moved
    return tuple({(b & ~(variant.set_mask & pattern)) | (variant.set_value & pattern)
                  for b in outcomes})


def _literals(mask: int, value: int):
    """(bit, bool) pairs of the bits set in ``mask``."""
    bit = 1
    while bit <= mask:
        if mask & bit:
            yield bit, bool(value & bit)
        bit <<= 1

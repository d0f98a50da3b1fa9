"""Shorter ways to a task's goal, found by trying edits of a known way in the world.

The world is deterministic and the observation is its whole state, so a known way (actions
from the fixed start that reach the goal) is a plan: its fact steps (those that changed a
fact), each at the cell it was taken from, joined by moves. The edits: the fact steps
joined by the shortest routes of the learnt move graph (every stored transition that changed
the robot's cell and no fact is an edge, whatever the facts were), each taken from
whichever of the cells its action was seen to work from makes the routes shortest; one
fact step dropped; one moved elsewhere in the order. An edit is only a guess: it is tried
in the world from the start, every step counted, and kept only where it reaches the goal in
fewer steps than the best way so far. On the way a fact step that leaves the state as it
was is passed over (the edit made it needless, or impossible), a move that does ends the
try (the move graph was wrong). With ``near_cells`` an action may also be tried one known
move away from where it was seen working (an appliance is usually reachable from more than
one cell); a guess refuted in the world is not planned again.
"""

import collections

import numpy as np

from kitchen_sim.vocabulary import OBS_FACTS_START, OBS_TASK_START, OBS_X, OBS_Y

FACTS = slice(OBS_FACTS_START, OBS_TASK_START)  # the fact flags of an observation


class StoredModel:
    """What a task's stored rows show: its moves, actions' cells, goal states' flags.

    Where each action changed a fact, and the flags every goal state reached agrees on. The
    moves are taken to hold whatever the facts (the one generalisation).

    :param rows: uint8 (rows, obs) ``obs`` and ``next_obs``, ``action``, ``terminated``
        (the task's end), as a buffer's ``recent`` gives them
    :param world_rows: rows of the same form that the moves and the actions' cells are
        read from instead (every task's, since the world is one); the goal's flags still
        come from ``rows``
    :param near_cells: ``likely_cells`` also names the cells one known move from those an
        action was seen working at
    """

    def __init__(self, rows: dict, world_rows: dict | None = None, near_cells: bool = False):
        self.near_cells = near_cells
        world = rows if world_rows is None else world_rows
        obs, next_obs = np.asarray(world['obs']), np.asarray(world['next_obs'])
        actions = np.asarray(world['action'], np.int64)
        cells = obs[:, [OBS_X, OBS_Y]].astype(np.int64)
        next_cells = next_obs[:, [OBS_X, OBS_Y]].astype(np.int64)
        fact_changed = (obs[:, FACTS] != next_obs[:, FACTS]).any(axis=1)
        moved = (cells != next_cells).any(axis=1) & ~fact_changed
        self.moves = collections.defaultdict(dict)  # cell -> {action: next cell}
        seen_moves = np.unique(np.column_stack([cells, actions, next_cells])[moved], axis=0)
        for x, y, a, nx, ny in seen_moves.tolist():
            self.moves[(x, y)][a] = (nx, ny)
        self.action_cells = collections.defaultdict(set)  # action -> cells it changed facts at
        for x, y, a in np.unique(np.column_stack([cells, actions])[fact_changed], axis=0).tolist():
            self.action_cells[a].add((x, y))
        self.worked = collections.defaultdict(set)  # action -> facts it changed facts from
        for row in np.unique(np.column_stack([actions[fact_changed], obs[fact_changed][:, FACTS]]),
                             axis=0):
            self.worked[int(row[0])].add(row[1:].astype(np.uint8).tobytes())
        # the flags every goal state the rows reached agrees on, as (index, value)
        reached = np.asarray(rows['next_obs'])[np.asarray(rows['terminated'], bool)][:, FACTS]
        self.goal_flags = tuple((int(i), int(reached[0, i])) for i in range(reached.shape[1])
                                if len(reached) and (reached[:, i] == reached[0, i]).all())
        self._neighbours = collections.defaultdict(set)  # cell -> cells one move either way
        for source, moves in self.moves.items():
            for after in moves.values():
                self._neighbours[source].add(after)
                self._neighbours[after].add(source)
        self._trees, self._depths = {}, {}

    def _tree(self, source) -> dict:
        """Breadth-first predecessors from ``source``: cell -> (previous cell, action)."""
        tree = self._trees.get(source)
        if tree is None:
            tree, frontier = {source: None}, collections.deque([source])
            depths = {source: 0}
            while frontier:
                cell = frontier.popleft()
                for action, after in sorted(self.moves.get(cell, {}).items()):
                    if after not in tree:
                        tree[after] = (cell, action)
                        depths[after] = depths[cell] + 1
                        frontier.append(after)
            self._trees[source], self._depths[source] = tree, depths
        return tree

    def distance(self, source, target) -> int | None:
        """The number of moves of a shortest known route, or None if the graph has none."""
        if source not in self._depths:
            self._tree(source)
        return self._depths[source].get(target)

    def neighbours(self, cell) -> set:
        """The cells one known move from ``cell``, either way."""
        return self._neighbours.get(cell, set())

    def likely_cells(self, action) -> set:
        """Cells ``action`` was seen to change a fact at, and those it may.

        Those it may: the cells where any action seen working at one of its cells was seen
        working too (the same appliance's other sides, most likely), and with
        ``near_cells`` those one known move from its own.
        """
        own = self.action_cells.get(action, set())
        likely = own.union(*(cells for cells in self.action_cells.values() if cells & own))
        if self.near_cells:
            likely = likely.union(*(self.neighbours(cell) for cell in own))
        return likely

    def route(self, source, target) -> list | None:
        """The move actions of a shortest known route, or None if the graph has none."""
        tree = self._tree(source)
        if target not in tree:
            return None
        actions = []
        while target != source:
            target, action = tree[target]
            actions.append(action)
        return actions[::-1]


class WayShortener:
    """Edits of one task's known way, tried in the world; the shortest that worked is kept.

    :param model: what the task's stored rows show of the world
    :param step: ``state, action -> (next state, reached the goal)``; every call is an
        environment step
    :param observe: state -> its uint8 observation
    :param budget: the most environment steps ``shorten`` may take
    :param move_pairs: whether the edits also move two consecutive fact steps as one
    :param refuted: (cell, action) pairs known not to work, added to as guesses fail (a
        set the caller keeps across shortenings; a new one if None)
    """

    def __init__(self, model: StoredModel, step, observe, budget: int, move_pairs=False,
                 refuted: set | None = None):
        self.model, self.step, self.observe = model, step, observe
        self.budget, self.move_pairs = budget, move_pairs
        self.used = 0
        # (cell, action): a likely cell where the action did nothing
        self.refuted = set() if refuted is None else refuted
        self._option_cache = {}  # (cell, action) -> plan's options; cleared as the model learns

    def cell_of(self, state) -> tuple:
        obs = self.observe(state)
        return int(obs[OBS_X]), int(obs[OBS_Y])

    def facts_of(self, state) -> bytes:
        return self.observe(state)[FACTS].tobytes()

    def fact_steps(self, states: list, actions: list) -> list:
        """(cell, action, flags set) of every step of a way that changed a fact.

        The flags set are (index, value) of each flag the step changed.
        """
        steps = []
        for before, action, after in zip(states, actions, states[1:]):
            old, new = self.observe(before)[FACTS], self.observe(after)[FACTS]
            changed = np.flatnonzero(old != new)
            if len(changed):
                steps.append((self.cell_of(before), action,
                              tuple((int(i), int(new[i])) for i in changed)))
        return steps

    def looks_failing(self, start, steps) -> bool:
        """Whether ``steps`` would end unlike every goal state the rows show.

        A guess (the try goes last): each step sets the flags it set in the way it came
        from.
        """
        facts = self.observe(start)[FACTS].copy()
        for _, _, flags in steps:
            for i, value in flags:
                facts[i] = value
        return any(facts[i] != value for i, value in self.model.goal_flags)

    def plan(self, start_cell, steps: list) -> tuple:
        """(length, steps at their chosen cells) joining ``steps`` by the shortest routes.

        Each step is taken from whichever cell its action may change a fact from (its own,
        and ``StoredModel.likely_cells`` not refuted) gives the shortest routes in all;
        (inf, None) without a route.
        """
        return self._finish(self._layers({start_cell: (0, ())}, steps)[-1])

    def _layers(self, best: dict, steps: list) -> list:
        """The layers of ``plan``'s search, ``best`` first, one after each step.

        A layer: chosen cell -> (length, steps so far); an empty one ends the list (no
        route).
        """
        distance = self.model.distance
        layers = [best]
        for cell, action, flags in steps:
            layer = {}
            for option in self._options(cell, action):
                winner = None
                for before, (length, chosen) in best.items():
                    moves = distance(before, option)
                    if moves is not None and (winner is None or length + moves < winner[0]):
                        winner = (length + moves, chosen)
                if winner is not None:
                    layer[option] = (winner[0] + 1, winner[1] + ((option, action, flags),))
            layers.append(layer)
            if not layer:
                break
            best = layer
        return layers

    @staticmethod
    def _finish(layer: dict) -> tuple:
        return min(layer.values()) if layer else (np.inf, None)

    def _options(self, cell, action) -> list:
        """The cells ``plan`` may take ``action`` from, in order: its own and the likely."""
        key = (cell, action)
        options = self._option_cache.get(key)
        if options is None:
            options = self._option_cache[key] = sorted(
                {cell} | {option for option in self.model.likely_cells(action)
                          if (option, action) not in self.refuted})
        return options

    def execute(self, start, steps) -> tuple | None:
        """Take ``steps`` in the world: (states, actions) of the way if it reached the goal.

        A fact step that changes nothing is skipped (the edit made it needless or
        impossible; the way leaves it out, as it left the state as it was); a move that
        changes nothing ends the try, as does running out of budget, and so does a likely
        cell refuted, except with ``near_cells``, where the step is then taken from the
        nearest cell its action was seen working at; if it changes nothing there either, the
        guess is not refuted (the facts it was tried from were the reason).
        """
        states, actions = [start], []
        for cell, action, _ in steps:
            outcome = self._walk_and_act(cell, action, states, actions)
            if outcome == 'refuted' and self.model.near_cells:
                here = self.cell_of(states[-1])
                known = [(self.model.distance(here, own), own)
                         for own in self.model.action_cells.get(action, ())]
                known = sorted(pair for pair in known if pair[0] is not None)
                if known:
                    outcome = self._walk_and_act(known[0][1], action, states, actions)
                    if outcome == 'skipped':  # nor there: the facts, not the cell, were wrong
                        self.refuted.discard((cell, action))
                        self._option_cache.clear()
            if outcome == 'done':
                return states, actions
            if outcome not in ('acted', 'skipped'):
                return None
        return None

    def _walk_and_act(self, cell, action, states: list, actions: list) -> str:
        """Walk to ``cell`` and take ``action``, appending to the way's states and actions.

        'done' (the goal reached), 'acted', 'skipped' (the action changed nothing),
        'refuted' (nor will it from this likely cell), 'lost' (a move changed nothing) or
        'spent' (the budget).
        """
        state = states[-1]
        for move in self.model.route(self.cell_of(state), cell) + [action]:
            if self.used >= self.budget:
                return 'spent'
            self.used += 1
            after, done = self.step(state, move)
            if after == state:
                if move != action:
                    return 'lost'
                if cell not in self.model.action_cells.get(action, ()) and (
                        self.model.near_cells or
                        self.facts_of(state) in self.model.worked.get(action, ())):
                    # it worked from these facts (or, guessing near cells, may have)
                    self.refuted.add((cell, action))
                    self._option_cache.clear()
                    return 'refuted'
                return 'skipped'
            if move == action and cell not in self.model.action_cells[action]:
                self.model.action_cells[action].add(cell)
                self._option_cache.clear()
            if move == action:
                self.model.worked[action].add(self.facts_of(state))
            states.append(after)
            actions.append(move)
            state = after
            if done:
                return 'done'
        return 'acted'

    def edits(self, steps: list) -> list:
        """(dropped, fact steps) of every candidate: the way's own, one step dropped or moved.

        With ``move_pairs`` also two consecutive steps moved together: a pair moves as one
        where its second step needs its first (open a door, take what is behind it) and
        either moved alone would fail or cost more. ``dropped`` is the dropped step's action
        and flags, () where none was.
        """
        candidates = [((), list(steps))]
        for size in (1, 2) if self.move_pairs else (1,):
            for i in range(len(steps) - size + 1):
                block, rest = steps[i:i + size], steps[:i] + steps[i + size:]
                if size == 1:
                    candidates.append((block[0][1:], rest))
                candidates += [((), rest[:j] + block + rest[j:])
                               for j in range(len(rest) + 1) if j != i]
        return candidates

    def shorten(self, states: list, actions: list) -> tuple:
        """(states, actions) of the shortest way found from a known one (it, if none).

        First-improvement search: the edits of the best way so far whose planned length is
        below its length are tried, the shortest planned first and those ``looks_failing``
        last, until one reaches the goal in fewer steps; then again from that way, until
        none does or the budget is spent. A step whose drop failed once is not dropped
        again (the goal needed it).
        """
        start, start_cell = states[0], self.cell_of(states[0])
        best, tried = (list(states), list(actions)), set()
        needed = set()  # (action, flags set) of the steps whose drop failed
        while self.used < self.budget:
            planned = []
            steps = self.fact_steps(*best)
            # an edit's search starts from the layer of the longest prefix it shares
            prefix = self._layers({start_cell: (0, ())}, steps)
            for dropped, candidate in self.edits(steps):
                if dropped in needed:
                    continue
                shared = 0
                while shared < min(len(candidate), len(prefix) - 1) and \
                        candidate[shared] == steps[shared]:
                    shared += 1
                length, chosen = self._finish(
                    self._layers(prefix[shared], candidate[shared:])[-1])
                if length < len(best[1]) and chosen not in tried:
                    planned.append((self.looks_failing(start, chosen), length, chosen, dropped))
            for _, _, chosen, dropped in sorted(set(planned)):
                if dropped in needed:
                    continue
                tried.add(chosen)
                refuted = len(self.refuted)
                found = self.execute(start, chosen)
                if found is not None and len(found[1]) < len(best[1]):
                    best = found
                    break
                if len(self.refuted) > refuted:
                    break  # plan again without the cell
                if found is None and dropped:
                    needed.add(dropped)
                if self.used >= self.budget:
                    return best
            else:
                return best
        return best

"""The known transition graph of one replay buffer and the best return it shows from a state.

The world is deterministic and the observation is the whole state (with the task bits), so
every stored transition is an edge of the one true graph and any way to the goal through
stored edges can really be taken: its discounted return is a lower bound of the optimal
value. ``episode_bounds`` gives that bound through one episode's own edges; the graph gives
it through every edge ever stored, so a state that an earlier episode passed through gets the
return of a way to the goal that a later episode found from a state after it (and a detour
gets the return of the shorter way once one is known). It is exact shortest-path bookkeeping,
no approximation: values only rise, to the least fixed point of
``V(s) = max over stored edges (r + gamma V(s'))`` (``r`` for an edge that ends the task).
Every reward short of the goal is at most 0 and every step discounts, so where values are
positive no loop raises one. Far from the goal, where a way is worth less than 0, a cycle of
costless steps (an adequate action and its inverse) raises its states towards 0, looping for
ever costing nothing, until the rise underflows and the propagation ends: still a lower
bound of the optimal value, but not a way to the goal, so ``best_way`` takes the fewest
stored steps to it from there.
"""

import heapq

import numpy as np

COLUMNS = ('obs', 'action', 'reward', 'next_obs', 'terminated')  # a transition, as added


class TransitionGraph:
    """Distinct stored transitions and the best known return from each state.

    :param gamma: the discount of the learner whose targets the bound floors
    """

    def __init__(self, gamma: float):
        self.gamma = float(gamma)
        self.value = {}  # state bytes -> best known discounted return from it
        self._into = {}  # state bytes -> [(predecessor bytes, reward), ...]
        self._out = {}  # state bytes -> {action: (reward, next state bytes, terminated)}
        self._rows = []  # the distinct transitions in the order added (for state_dict)

    def __len__(self):
        return len(self._rows)

    def add(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray,
            terminated: bool):
        """Add a transition (uint8 observations); a known one changes nothing."""
        key = obs.tobytes()
        leaving = self._out.setdefault(key, {})
        if int(action) in leaving:
            return
        reward = float(np.float32(reward))  # as the buffer keeps it
        leaving[int(action)] = (reward, next_obs.tobytes(), bool(terminated))
        self._rows.append((key, int(action), reward, next_obs.tobytes(), bool(terminated)))
        if terminated:
            self._raise(key, reward)
            return
        next_key = next_obs.tobytes()
        self._into.setdefault(next_key, []).append((key, reward))
        next_value = self.value.get(next_key)
        if next_value is not None:
            self._raise(key, reward + self.gamma * next_value)

    def add_rows(self, arrays: dict):
        """Add transitions given as field -> array (a buffer's ``recent`` or state)."""
        for row in zip(*(arrays[name] for name in COLUMNS)):
            self.add(*row)

    def _raise(self, key: bytes, candidate: float):
        """Set V(key) to ``candidate`` if higher, and carry the rise back to its predecessors.

        Highest value first, so a state whose way to the goal is short settles once.
        """
        value, into, gamma = self.value, self._into, self.gamma
        if candidate <= value.get(key, -np.inf):
            return
        value[key] = candidate
        heap = [(-candidate, key)]
        while heap:
            negative, state = heapq.heappop(heap)
            state_value = -negative
            if state_value != value[state]:
                continue  # raised again since it was pushed
            for before, reward in into.get(state, ()):
                raised = reward + gamma * state_value
                if raised > value.get(before, -np.inf):
                    value[before] = raised
                    heapq.heappush(heap, (-raised, before))

    def best_way(self, obs: np.ndarray) -> list | None:
        """The actions of the best known way to the goal from ``obs``, or None if none.

        From each state the stored action whose return is the state's value, until one ends
        the task; where those actions come back to a state (a costless cycle far from the
        goal, module docstring), the way of fewest stored steps instead. ``obs`` of any
        integer or float type (it is keyed as the buffers store it, uint8).
        """
        start = np.asarray(obs).astype(np.uint8).tobytes()
        key, actions, passed = start, [], set()
        while key in self.value:
            if key in passed:  # the values lead round a costless cycle (module docstring)
                return self._fewest_steps(start)
            passed.add(key)
            value = self.value[key]
            for action, (reward, after, end) in self._out[key].items():
                if (reward if end else reward + self.gamma * self.value.get(after, -np.inf)) \
                        == value:
                    break
            else:  # not reached: the value came from one of the state's own edges
                return None
            actions.append(action)
            if end:
                return actions
            key = after
        return None

    def _fewest_steps(self, start: bytes) -> list | None:
        """The actions of a way to the goal from ``start`` in the fewest stored steps."""
        first = {start: None}  # state -> (state before, action) it was first reached by
        layer = [start]
        while layer:
            following = []
            for key in layer:
                for action, (_, after, end) in self._out.get(key, {}).items():
                    if end:
                        actions = [action]
                        while first[key] is not None:
                            key, step = first[key]
                            actions.append(step)
                        return actions[::-1]
                    if after not in first:
                        first[after] = (key, action)
                        following.append(after)
            layer = following
        return None

    def bounds(self, reward: np.ndarray, next_obs: np.ndarray,
               terminated: np.ndarray) -> np.ndarray:
        """float32 (rows,): the best known return of each row's transition, -inf if none.

        ``r`` where the transition ends the task, else ``r + gamma V(s')`` where a way to
        the goal from ``s'`` is known.
        """
        rows = np.ascontiguousarray(next_obs)
        raw = rows.tobytes()
        step = rows.itemsize * rows.shape[-1]
        get = self.value.get
        after = np.array([get(raw[i:i + step], -np.inf) for i in range(0, len(raw), step)],
                         np.float64)
        known = reward.astype(np.float64) + self.gamma * after
        return np.where(terminated, reward, known).astype(np.float32)

    def state_dict(self) -> dict:
        """The distinct transitions as arrays (the values are recomputed on load)."""
        count = len(self._rows)
        keys, actions, rewards, next_keys, ends = zip(*self._rows) if count else ((),) * 5
        obs_size = len(keys[0]) if count else 0

        def rows(raw):
            return np.frombuffer(b''.join(raw), np.uint8).reshape(count, obs_size).copy()
        return {'obs': rows(keys), 'action': np.array(actions, np.int64),
                'reward': np.array(rewards, np.float32), 'next_obs': rows(next_keys),
                'terminated': np.array(ends, np.bool_), 'gamma': self.gamma}

    @classmethod
    def from_state_dict(cls, state: dict) -> 'TransitionGraph':
        """Inverse of ``state_dict``: the same transitions, the same values.

        The values are the least fixed point above, which does not depend on the order the
        edges arrive in, so they come out as they were.
        """
        graph = cls(float(state['gamma']))
        columns = {name: np.asarray(state[name]) for name in COLUMNS}
        if len({len(column) for column in columns.values()}) > 1:
            raise ValueError('transition graph: columns of different lengths')
        graph.add_rows(columns)
        return graph


class KnownMoves:
    """Every world-state transition a run has taken that changed the state, task-free.

    The world is deterministic, so each is an edge of the one true graph; ``first_step``
    finds, by breadth-first search over them, the nearest states that pass a test (for
    ``frontier_walk``: an action left to try there) and the first action of a shortest way;
    ``distances_to`` and ``step_towards`` do the same towards a fixed set of states (for
    ``goal_walk``: where a task's goal holds) from every state at once. With
    ``predict_moves``, ``first_step`` also walks the moves a state's cell saw work in any
    other state: in this world a move reads the cell alone and leaves the facts as they are.
    """

    def __init__(self):
        self._out = {}  # state -> {action: next state}
        self.edges = 0  # how many: a cache of ``distances_to`` is stale once it changes
        self._fact_mask = None  # predict_moves: the facts' bits of a state
        self._move_actions = frozenset()
        self._cell_moves = {}  # predict_moves: cell bits -> {move action: next cell bits}

    def __len__(self):
        return self.edges

    def add(self, state: int, action: int, next_state: int):
        """Record a step; one that left the state as it was is not an edge."""
        if next_state != state:
            moves = self._out.setdefault(state, {})
            self.edges += action not in moves
            moves[action] = next_state
            if action in self._move_actions:
                cell = state & ~self._fact_mask
                self._cell_moves.setdefault(cell, {})[action] = next_state & ~self._fact_mask

    def predict_moves(self, fact_mask: int, move_actions):
        """From now on ``first_step`` walks each cell's known moves from every state there.

        ``fact_mask`` holds a state's fact bits (the rest is its cell), ``move_actions``
        the actions that move; the moves known so far are read at once.
        """
        self._fact_mask = fact_mask
        self._move_actions = frozenset(move_actions)
        self._cell_moves = {}
        for state, action, next_state in list(self.steps()):
            self.add(state, action, next_state)

    def _successors(self, state: int):
        """(action, next state) of every known step from ``state``, predicted moves too."""
        moves = self._out.get(state, {})
        yield from moves.items()
        if self._cell_moves:
            facts = state & self._fact_mask
            for action, cell in self._cell_moves.get(state & ~self._fact_mask, {}).items():
                if action not in moves:
                    yield action, facts | cell

    def steps(self):
        """Every known step as (state, action, next state), in insertion order."""
        return ((state, action, next_state) for state, moves in self._out.items()
                for action, next_state in moves.items())

    def reached(self):
        """Every state some known step leads to (each once)."""
        return {next_state for _, _, next_state in self.steps()}

    def distances_to(self, wanted) -> dict:
        """Known steps from every state with a known way to a wanted one (0 at those).

        ``wanted(state)`` -> bool, asked of every state some known step reaches.
        """
        into = {}
        for state, moves in self._out.items():
            for next_state in moves.values():
                into.setdefault(next_state, []).append(state)
        layer = [state for state in into if wanted(state)]
        distances = dict.fromkeys(layer, 0)
        while layer:
            following = []
            for state in layer:
                for before in into.get(state, ()):
                    if before not in distances:
                        distances[before] = distances[state] + 1
                        following.append(before)
            layer = following
        return distances

    def step_towards(self, state: int, distances: dict, rng: np.random.Generator) -> int | None:
        """The first action of a shortest known way from ``state`` down ``distances``.

        Ties at random from ``rng``; None where no known way leads from ``state`` or it is
        at distance 0 already.
        """
        if distances.get(state, 0) == 0:
            return None
        moves = self._out[state]
        best = distances[state] - 1
        choices = [action for action, next_state in moves.items()
                   if distances.get(next_state) == best]
        return choices[int(rng.integers(len(choices)))]

    def first_step(self, start: int, wanted, rng: np.random.Generator) -> int | None:
        """The first action of a shortest known way from ``start`` to a wanted state.

        ``wanted(states)`` is a boolean array over a list of states; among the nearest
        wanted states one is drawn from ``rng``. None when no known way leads to one.
        """
        found = self._nearest(start, wanted)
        if found is None:
            return None
        first, layer, hits = found
        return first[layer[hits[int(rng.integers(len(hits)))]]]

    def reaches(self, start: int, wanted) -> bool:
        """Whether a known way of one step or more leads from ``start`` to a wanted state."""
        return self._nearest(start, wanted) is not None

    def _nearest(self, start: int, wanted):
        """Breadth first from ``start``, the nearest layer holding a wanted state, or None.

        Returned as (state -> the first action of its way, that layer, the indices of the
        wanted states in it).
        """
        first = {}
        layer = []
        for action, state in self._successors(start):
            if state not in first:
                first[state] = action
                layer.append(state)
        seen = {start, *layer}
        while layer:
            hits = np.flatnonzero(wanted(layer))
            if len(hits):
                return first, layer, hits
            following = []
            for state in layer:
                for _, next_state in self._successors(state):
                    if next_state not in seen:
                        seen.add(next_state)
                        first[next_state] = first[state]
                        following.append(next_state)
            layer = following
        return None

    def state_dict(self) -> dict:
        """The edges as three int64 arrays (state, action, next state), in insertion order."""
        columns = np.array(list(self.steps()), np.int64).reshape(-1, 3)
        return {'state': columns[:, 0].copy(), 'action': columns[:, 1].copy(),
                'next_state': columns[:, 2].copy()}

    @classmethod
    def from_state_dict(cls, state: dict) -> 'KnownMoves':
        """The map ``state_dict`` wrote."""
        moves = cls()
        for row in zip(*(np.asarray(state[name], np.int64).tolist()
                         for name in ('state', 'action', 'next_state'))):
            moves.add(*row)
        return moves


class FactHistory:
    """Per fact: how many distinct known states held it, and whether a step turned it false.

    A fact that held in many states and was never seen turning false is, as far as the
    run knows, permanent (an item taken is not put back).
    """

    def __init__(self, num_facts: int):
        self._fact_mask = (1 << num_facts) - 1
        self._seen = set()
        self.held = [0] * num_facts  # per fact: distinct known states holding it
        self.fell = 0  # facts some known step turned false, as a bit mask

    @classmethod
    def of_moves(cls, moves: 'KnownMoves', num_facts: int) -> 'FactHistory':
        """The history of every step ``moves`` holds."""
        history = cls(num_facts)
        for state, _, next_state in moves.steps():
            history.add(state, next_state)
        return history

    def add(self, state: int, next_state: int):
        """Record a step (its start and end states; facts in the low bits)."""
        self.fell |= state & ~next_state & self._fact_mask
        for known in (state, next_state):
            if known not in self._seen:
                self._seen.add(known)
                facts = known & self._fact_mask
                while facts:
                    low = facts & -facts
                    self.held[low.bit_length() - 1] += 1
                    facts ^= low

    def permanent(self, after: int) -> int:
        """Facts (a bit mask) that held in at least ``after`` states and never fell."""
        mask = 0
        for fact, count in enumerate(self.held):
            if count >= after and not self.fell >> fact & 1:
                mask |= 1 << fact
        return mask

"""Replay buffers: preallocated rings with uniform sampling.

Observations are small integers (grid coordinates below 256 and 0/1 flags), so they are
stored as uint8: a 1e6-transition buffer of 29-number observations takes 58 MB instead of
232 MB. Every transition also records ``option``, the master's choice k under which it was
collected (0 for the flat baseline), and ``bound``, a lower bound of its return when one is
known (the discounted return its episode actually got from it on; -inf otherwise). A buffer
may also keep the ``TransitionGraph`` of everything stored in it (``graph_gamma``); a sampled
row's bound is then the higher of its own and the graph's.
"""

import typing

import numpy as np

from hrl_agent.learn.graph import TransitionGraph

FIELDS = ('obs', 'action', 'option', 'reward', 'next_obs', 'terminated', 'bound')


class Batch(typing.NamedTuple):
    """A sampled minibatch (numpy arrays, one row per transition)."""

    obs: np.ndarray
    action: np.ndarray
    option: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    bound: np.ndarray = None


class ReplayBuffer:
    """A ring of ``capacity`` transitions; ``pos`` is the next slot, ``full`` once wrapped.

    With ``graph_gamma`` set, every transition added also goes into a ``TransitionGraph`` of
    that discount (``graph``), which keeps it after the ring drops it.
    """

    def __init__(self, capacity: int, obs_size: int, graph_gamma: float | None = None):
        if capacity < 1:
            raise ValueError(f'capacity must be >= 1, got {capacity}')
        self.capacity = int(capacity)
        self.obs_size = int(obs_size)
        self.obs = np.zeros((capacity, obs_size), np.uint8)
        self.next_obs = np.zeros((capacity, obs_size), np.uint8)
        self.action = np.zeros(capacity, np.uint8)
        self.option = np.zeros(capacity, np.uint8)
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.bool_)
        self.bound = np.full(capacity, -np.inf, np.float32)
        self.pos = 0
        self.full = False
        self.added = 0  # transitions ever added (monotone; the ring keeps the last capacity)
        self.graph = None if graph_gamma is None else TransitionGraph(graph_gamma)

    def __len__(self):
        return self.capacity if self.full else self.pos

    def add(self, obs, action: int, reward: float, next_obs, terminated: bool, option: int = 0,
            bound: float = -np.inf):
        """Store one transition, overwriting the oldest once full; returns its slot."""
        i = self.pos
        self.obs[i] = obs
        self.next_obs[i] = next_obs
        self.action[i] = action
        self.option[i] = option
        self.reward[i] = reward
        self.terminated[i] = terminated
        self.bound[i] = bound
        if self.graph is not None:
            self.graph.add(self.obs[i], action, reward, self.next_obs[i], terminated)
        self.pos = i + 1
        if self.pos == self.capacity:
            self.pos = 0
            self.full = True
        self.added += 1
        return i

    def sample_indices(self, batch_size: int, rng: np.random.Generator, option=None):
        """Uniform slot indices (with replacement); only slots of ``option`` if given.

        Returns None when there is nothing to sample (empty, or no slot of that option).
        """
        size = len(self)
        if size == 0:
            return None
        if option is None:
            return rng.integers(0, size, batch_size)
        slots = np.flatnonzero(self.option[:size] == option)
        if slots.size == 0:
            return None
        return slots[rng.integers(0, slots.size, batch_size)]

    def sample(self, batch_size: int, rng: np.random.Generator, option=None):
        """A uniform minibatch as a ``Batch``, or None (see ``sample_indices``)."""
        indices = self.sample_indices(batch_size, rng, option)
        return None if indices is None else self.gather(indices)

    def gather(self, indices) -> Batch:
        """The transitions at the given slots (bounds raised to the graph's, if kept)."""
        reward, next_obs, terminated = (self.reward[indices], self.next_obs[indices],
                                        self.terminated[indices])
        bound = self.bound[indices]
        if self.graph is not None:
            bound = np.maximum(bound, self.graph.bounds(reward, next_obs, terminated))
        return Batch(self.obs[indices], self.action[indices], self.option[indices],
                     reward, next_obs, terminated, bound)

    def recent(self, count: int) -> dict:
        """The last ``count`` transitions in insertion order, as field -> array."""
        if not 0 <= count <= len(self):
            raise ValueError(f'only {len(self)} transitions stored, {count} asked for')
        slots = (np.arange(self.pos - count, self.pos)) % self.capacity
        return {name: getattr(self, name)[slots] for name in FIELDS}

    def extend(self, arrays: dict):
        """Append transitions given as field -> array, in order (the inverse of ``recent``)."""
        count = len(arrays['action'])
        if 'bound' not in arrays:  # a chunk written before bounds existed
            arrays = dict(arrays, bound=np.full(count, -np.inf, np.float32))
        for name in FIELDS:
            if len(arrays[name]) != count:
                raise ValueError(f'replay chunk: field {name} has {len(arrays[name])} rows, '
                                 f'expected {count}')
        start = 0
        if count > self.capacity:
            start = count - self.capacity
            self.added += start
        if self.graph is not None:
            self.graph.add_rows(arrays)
        while start < count:
            take = min(count - start, self.capacity - self.pos)
            for name in FIELDS:
                getattr(self, name)[self.pos:self.pos + take] = arrays[name][start:start + take]
            self.pos += take
            self.added += take
            start += take
            if self.pos == self.capacity:
                self.pos = 0
                self.full = True

    def state_dict(self) -> dict:
        """Arrays and ring counters (numpy arrays and ints)."""
        state = {name: getattr(self, name) for name in FIELDS}
        state.update(capacity=self.capacity, obs_size=self.obs_size, pos=self.pos,
                     full=self.full, added=self.added)
        if self.graph is not None:
            state['graph'] = self.graph.state_dict()
        return state

    def load_state_dict(self, state: dict):
        """Restore from ``state_dict`` output; ValueError on a shape or type mismatch."""
        if int(state['capacity']) != self.capacity or int(state['obs_size']) != self.obs_size:
            raise ValueError(
                f'replay buffer mismatch: stored capacity {state["capacity"]} x obs '
                f'{state["obs_size"]}, expected {self.capacity} x {self.obs_size}')
        for name in FIELDS:
            if name == 'bound' and name not in state:  # written before bounds existed
                self.bound[...] = -np.inf
                continue
            array = np.asarray(state[name])
            mine = getattr(self, name)
            if array.shape != mine.shape or array.dtype != mine.dtype:
                raise ValueError(f'replay buffer field {name}: stored {array.dtype}'
                                 f'{array.shape}, expected {mine.dtype}{mine.shape}')
            mine[...] = array
        pos = int(state['pos'])
        if not 0 <= pos < self.capacity:
            raise ValueError(f'replay buffer pos {pos} outside 0..{self.capacity - 1}')
        self.pos, self.full, self.added = pos, bool(state['full']), int(state['added'])
        if self.graph is not None:
            self._load_graph(state.get('graph'))

    def _load_graph(self, graph_state):
        """The stored graph, or (a state written without one) the graph of what is held."""
        gamma = self.graph.gamma
        if graph_state is not None and float(graph_state['gamma']) == gamma:
            self.graph = TransitionGraph.from_state_dict(graph_state)
            return
        self.graph = TransitionGraph(gamma)
        self.graph.add_rows(self.recent(len(self)))


class TaskReplay:
    """One buffer per task id, created on first use (task-specific experience replay)."""

    def __init__(self, capacity: int, obs_size: int, graph_gamma: float | None = None):
        self.capacity = capacity
        self.obs_size = obs_size
        self.graph_gamma = graph_gamma
        self.buffers = {}

    def __getitem__(self, task_id: int) -> ReplayBuffer:
        buffer = self.buffers.get(task_id)
        if buffer is None:
            buffer = self.buffers[task_id] = ReplayBuffer(self.capacity, self.obs_size,
                                                          self.graph_gamma)
        return buffer

    def __contains__(self, task_id):
        return task_id in self.buffers

    def task_ids(self) -> list:
        """Ids of the tasks that have a buffer, sorted."""
        return sorted(self.buffers)


def path_buffer(steps) -> ReplayBuffer:
    """A recorded way, (obs, option, action) per step, as a buffer for margin steps.

    Rewards, next observations and ends are not kept (a margin step reads only the
    observation and the wanted output).
    """
    steps = list(steps)
    path = ReplayBuffer(len(steps), len(steps[0][0]))
    for obs, option, action in steps:
        path.add(obs, action, 0.0, obs, False, option=option)
    return path

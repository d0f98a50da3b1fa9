"""Action-value tables over the discrete observation, and the task-specific transition ring.

The observation is 29 small integers that determine the world state, so a table indexed by
the observation's bytes is exact: no generalisation, no interference between tasks (the task
bits are part of the key). With optimistic initial values an untried action looks better
than any tried one, so a greedy learner tries everything it has not tried where it stands;
that is what makes it the sample-efficiency reference of the project.
"""

import numpy as np
import torch

from kitchen_sim.vocabulary import OBS_SIZE


class QTable:
    """Observation bytes -> one value per choice, every unseen entry at ``initial_value``.

    Rows are Python lists of floats (``rows``): the learners read and write single entries
    several times per step, where a numpy element access costs more than the arithmetic.
    Each row's largest value is kept beside it (``row_max``); a max is exact, so the kept
    one equals ``max(rows[row])``; every write goes through ``row``, ``update`` or
    ``from_state_dict``. ``values`` is the whole table as an array (a copy).

    :param num_choices: actions (a sub-policy, the flat agent) or K (a master)
    :param initial_value: Q0 of unseen entries
    """

    def __init__(self, num_choices: int, initial_value: float, prior=None):
        self.num_choices = int(num_choices)
        self.initial_value = float(initial_value)
        self.prior = prior  # key -> values of an unseen entry (default: all initial_value)
        self.index = {}
        self._keys = []
        self.rows = []  # row -> list of num_choices floats
        self.row_max = []  # row -> max of rows[row]

    def __len__(self):
        return len(self._keys)

    @property
    def values(self) -> np.ndarray:
        """Every row's values, as a (rows, choices) float64 array (a copy)."""
        return np.array(self.rows, np.float64).reshape(len(self.rows), self.num_choices)

    def row(self, key: bytes) -> int:
        """The row of ``key``, added (at ``initial_value``) if new."""
        row = self.index.get(key)
        if row is None:
            row = self.index[key] = len(self._keys)
            self._keys.append(key)
            if self.prior is not None:
                values = [float(value) for value in self.prior(key)]
                self.rows.append(values)
                self.row_max.append(max(values))
            else:
                self.rows.append([self.initial_value] * self.num_choices)
                self.row_max.append(self.initial_value)
        return row

    def _values(self, key: bytes):
        row = self.index.get(key)
        if row is not None:
            return self.rows[row]
        return None if self.prior is None else self.prior(key)

    def max_value(self, key: bytes) -> float:
        """The largest value of the entry of ``key`` (its prior, or Q0, if unseen)."""
        row = self.index.get(key)
        if row is not None:
            return self.row_max[row]
        return self.initial_value if self.prior is None else float(max(self.prior(key)))

    def choose(self, key: bytes, rng) -> int:
        """A greedy choice, ties broken uniformly at random."""
        row = self.index.get(key)
        if row is not None:
            values, best_value = self.rows[row], self.row_max[row]
            if values.count(best_value) == 1:
                return values.index(best_value)
            best = [i for i, value in enumerate(values) if value == best_value]
            return best[rng.integers(len(best))]
        if self.prior is None:
            return int(rng.integers(self.num_choices))
        values = self.prior(key)
        best_value = max(values)
        best = [i for i, value in enumerate(values) if value == best_value]
        return best[0] if len(best) == 1 else best[rng.integers(len(best))]

    def greedy(self, key: bytes) -> int:
        """The first best choice (deterministic; an unseen key without a prior gives 0)."""
        values = self._values(key)
        return 0 if values is None else int(np.argmax(values))

    def update(self, key: bytes, choice: int, target: float, learning_rate: float):
        """Move the entry toward ``target``."""
        row = self.index.get(key)
        if row is None:
            row = self.row(key)
        values = self.rows[row]
        value = values[choice]
        new = value + learning_rate * (target - value)
        values[choice] = new
        row_max = self.row_max
        if new >= row_max[row]:
            row_max[row] = new
        elif value == row_max[row]:  # the largest value went down
            row_max[row] = max(values)

    def state_dict(self) -> dict:
        """Tensors only (checkpoint-safe): keys as uint8 rows, values as float64."""
        key_size = len(self._keys[0]) if self._keys else OBS_SIZE
        keys = np.frombuffer(b''.join(self._keys), np.uint8).reshape(len(self), key_size)
        return {'keys': torch.from_numpy(keys.copy()),
                'values': torch.from_numpy(self.values),
                'initial_value': self.initial_value, 'num_choices': self.num_choices}

    @classmethod
    def from_state_dict(cls, state: dict) -> 'QTable':
        """Inverse of ``state_dict``."""
        table = cls(int(state['num_choices']), float(state['initial_value']))
        keys = state['keys'].numpy()
        values = state['values'].numpy()
        if keys.ndim != 2 or len(keys) != len(values) or values.shape[1:] != (table.num_choices,):
            raise ValueError(f'table of {keys.shape} keys and {values.shape} values does not fit '
                             f'{table.num_choices} choices')
        table._keys = [key.tobytes() for key in keys]
        table.index = {key: row for row, key in enumerate(table._keys)}
        if len(table.index) != len(keys):
            raise ValueError('table holds the same observation twice')
        table.rows = values.astype(np.float64).tolist()
        table.row_max = [max(row) for row in table.rows]
        return table


def observation_key(obs) -> bytes:
    """The table key of an observation (its 29 numbers as bytes)."""
    return np.asarray(obs).astype(np.uint8).tobytes()


def subpolicy_prior(subpolicies, initial_value: float):
    """``key -> values`` of a master that starts from what its sub-policies know.

    The prior is a list of floats, one per k: the best value sub-policy k has at ``key``;
    where k has never acted, just under ``initial_value``, so that a tie goes to a
    sub-policy that has acted there (one sub-policy explores a new state instead of all K
    in turn).

    :param subpolicies: tables, or anything with a ``table`` attribute holding one
    """
    tables = [getattr(s, 'table', s) for s in subpolicies]
    unknown = float(np.nextafter(initial_value, -np.inf))

    def prior(key):
        values = [unknown] * len(tables)
        for k, table in enumerate(tables):
            row = table.index.get(key)
            if row is not None:
                values[k] = table.row_max[row]
        return values
    return prior


class TransitionRing:
    """The last ``capacity`` transitions of one task, as world states (any task's view).

    Columns: state, action, option (sub-policy k), base reward (without any task's +100),
    next state.
    """

    FIELDS = ('state', 'action', 'option', 'reward', 'next_state')

    def __init__(self, capacity: int):
        self.capacity = int(capacity)
        self.data = {'state': np.zeros(capacity, np.int64), 'action': np.zeros(capacity, np.int64),
                     'option': np.zeros(capacity, np.int64),
                     'reward': np.zeros(capacity, np.float64),
                     'next_state': np.zeros(capacity, np.int64)}
        self.pos = 0
        self.added = 0

    def __len__(self):
        return min(self.added, self.capacity)

    def add(self, state, action, option, reward, next_state):
        """Append one transition (the oldest is dropped when full)."""
        i = self.pos
        data = self.data
        data['state'][i], data['action'][i], data['option'][i] = state, action, option
        data['reward'][i], data['next_state'][i] = reward, next_state
        self.pos = (i + 1) % self.capacity
        self.added += 1

    def newest_first(self, limit: int):
        """Up to ``limit`` transitions as tuples, the newest first."""
        count = min(limit, len(self))
        order = (self.pos - 1 - np.arange(count)) % self.capacity
        columns = [self.data[name][order].tolist() for name in self.FIELDS]
        return zip(*columns)

    def state_dict(self) -> dict:
        """Tensors and counters, oldest first."""
        order = (self.pos - len(self) + np.arange(len(self))) % self.capacity
        return {'capacity': self.capacity, 'added': self.added,
                **{name: torch.from_numpy(self.data[name][order].copy())
                   for name in self.FIELDS}}

    @classmethod
    def from_state_dict(cls, state: dict, capacity: int | None = None) -> 'TransitionRing':
        """Inverse of ``state_dict`` (into a ring of ``capacity``, default the stored one)."""
        ring = cls(capacity or int(state['capacity']))
        columns = [state[name].numpy() for name in cls.FIELDS]
        for row in zip(*(column[-ring.capacity:] for column in columns)):
            ring.add(*row)
        ring.added = int(state['added'])
        return ring


class TableFunction:
    """A stored table as a function ``obs -> values`` (``NumpyQNetwork``'s interface).

    What the ROS nodes act with when a checkpoint holds tables; an unseen observation gets
    ``initial_value`` for every choice (its greedy choice is then 0, as ``QTable.greedy``).
    """

    def __init__(self, state_dict: dict, prior=None):
        self.table = QTable.from_state_dict(state_dict)
        self.table.prior = prior

    @property
    def out_size(self) -> int:
        """Number of choices."""
        return self.table.num_choices

    def __call__(self, obs) -> np.ndarray:
        values = self.table._values(observation_key(obs))
        if values is None:
            return np.full(self.table.num_choices, self.table.initial_value)
        return np.array(values)

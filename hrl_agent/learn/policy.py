"""Greedy inference from a checkpoint, for the ROS nodes: numpy forward passes, no torch state.

``load_policy(path)`` reads a hierarchical or a DQN checkpoint, neural or tabular. A flat
(DQN) checkpoint is viewed as a hierarchy with one sub-policy and a master that always
answers 0, so ``act`` returns ``(0, a)`` and ``num_subpolicies`` is 1.
"""

import pathlib

import numpy as np

from hrl_agent.learn import checkpoint
from hrl_agent.learn.networks import encode, NumpyQNetwork
from hrl_agent.learn.tabular import subpolicy_prior, TableFunction
from kitchen_sim.vocabulary import OBS_SIZE, OBS_TASK_START, OBS_X, OBS_Y, TASK_BITS

_BIT_WEIGHTS = 2 ** np.arange(TASK_BITS - 1, -1, -1)


def task_ids(rows) -> np.ndarray:
    """The intended task id of every row of a (rows, obs) array (last 5 numbers, MSB first)."""
    bits = np.asarray(rows)[:, OBS_TASK_START:OBS_TASK_START + TASK_BITS]
    return np.rint(bits).astype(np.int64) @ _BIT_WEIGHTS


def task_id_of(obs) -> int:
    """``task_ids`` of one observation."""
    return int(task_ids(np.asarray(obs)[None])[0])


class MasterCommitment:
    """The master's choice held for ``steps`` steps of an episode (MLSH-style commitment).

    A new choice is made at steps 0, N, 2N, ... of an episode (``step`` counts the episode's
    actions so far); in between, the held one is returned. Without a held choice for the
    current span (a node restarted mid-span), it chooses anew and holds that. ``steps`` 1,
    or no ``step``, re-chooses every step (the thesis's master).
    """

    def __init__(self, steps: int = 1):
        self.steps = int(steps)
        self._held = None  # (first step of the span, task id, k)

    def choice(self, step, task_id: int, choose) -> int:
        """The k for this step; ``choose()`` makes a new choice."""
        if self.steps <= 1 or step is None:
            return choose()
        start = step - step % self.steps
        if step != start and self._held is not None and self._held[:2] == (start, task_id):
            return self._held[2]
        k = choose()
        self._held = (start, task_id, k)
        return k


class HierarchicalPolicy:
    """Per-task masters and K sub-policies, all greedy.

    :param commit_steps: the master re-chooses every this many steps (needs ``step``)
    """

    def __init__(self, agent: str, masters: dict, subpolicies: list, task_registry: dict,
                 task_definitions=None, commit_steps: int = 1):
        self.agent = agent
        self.commitment = MasterCommitment(commit_steps)
        self.masters = masters          # task id -> NumpyQNetwork over K outputs
        self.subpolicies = subpolicies  # k -> NumpyQNetwork over the primitive actions
        self.task_registry = dict(task_registry)
        # name -> {id, goal, ...} as trained (Recipes.task_definitions); None: older files
        self.task_definitions = task_definitions

    @property
    def num_subpolicies(self) -> int:
        """K (1 for a DQN checkpoint)."""
        return len(self.subpolicies)

    @property
    def task_ids(self) -> list:
        """Ids of the tasks this policy can drive (those with a master; DQN: trained ones)."""
        return sorted(self.masters)

    def master_action(self, obs, step=None) -> int:
        """Greedy k of the master of the task encoded in ``obs``.

        :param step: the episode's actions so far; with ``commit_steps`` > 1 the master
            keeps its choice between its choice points
        :raises ValueError: the checkpoint has no master for that task.
        """
        obs = _check(obs)
        task_id = task_id_of(obs)
        return self.commitment.choice(step, task_id, lambda: self._choose(obs, task_id))

    def _choose(self, obs, task_id: int) -> int:
        master = self.masters.get(task_id)
        if master is None:
            names = {v: k for k, v in self.task_registry.items()}
            raise ValueError(f'no master for task id {task_id} '
                             f'({names.get(task_id, "unknown")}); this policy has masters for '
                             f'{self.task_ids}')
        if master is _DQN_MASTER:
            return 0
        return int(np.argmax(master(obs)))

    def subpolicy_action(self, k: int, obs) -> int:
        """Greedy primitive action of sub-policy ``k``."""
        if not 0 <= int(k) < self.num_subpolicies:
            raise ValueError(f'sub-policy {k} outside 0..{self.num_subpolicies - 1}')
        return int(np.argmax(self.subpolicies[int(k)](_check(obs))))

    def act(self, obs, step=None) -> tuple:
        """(k, a): the master's choice and that sub-policy's action."""
        k = self.master_action(obs, step)
        return k, self.subpolicy_action(k, obs)


_DQN_MASTER = object()


class MaskedQFunction:
    """A neural learner's greedy values as its trainer's ``greedy`` ranks them.

    The network runs on the encoded observation (``input_encoding``); with ``mask_untried``
    the untried actions of an observation where some were tried, and with
    ``mask_self_loops`` the costly no-ops seen (with ``mask_foreign_cells`` also those its
    cells' flags imply), are worth -inf (a row where nothing is left keeps every value), from
    the tables the checkpoint holds. ``prior`` (a master's sub-policy values) is added to the
    network's outputs.
    """

    def __init__(self, q_state: dict, q_config: dict, prior=None):
        self.net = NumpyQNetwork(q_state['online'])
        self.config = q_config
        self.encoding = q_config.get('input_encoding', 'raw')
        self.prior = prior
        self.tables = {name: {key.tobytes(): actions for key, actions in
                              zip(np.asarray(q_state[name]['keys']),
                                  np.asarray(q_state[name]['actions']))}
                       for name in ('tried', 'self_loops') if name in q_state}
        self.cell_no_ops = {}  # (x, y) -> actions mask_foreign_cells counts as no-ops there
        if q_config.get('mask_self_loops') and q_config.get('mask_foreign_cells') \
                and 'cells' in q_state:
            cells = q_state['cells']
            worked, failed = np.asarray(cells['worked']), np.asarray(cells['failed'])
            somewhere = worked.any(axis=0)
            self.cell_no_ops = {(int(x), int(y)): failed[i] & ~worked[i] & somewhere
                                for i, (x, y) in enumerate(np.asarray(cells['cells']))}

    @property
    def out_size(self) -> int:
        """Number of outputs."""
        return self.net.out_size

    def _values(self, obs):
        row = np.asarray(obs, np.float32).reshape(1, -1)
        inputs = row if self.encoding == 'raw' else encode(row, self.encoding).numpy()
        values = self.net(inputs)[0].astype(np.float64)
        if self.prior is not None:
            values += self.prior(obs)
        return values, row.astype(np.uint8).tobytes()

    def _flags(self, name, key):
        return self.tables.get(name, {}).get(key)

    def _no_ops(self, obs, key):
        """The costly no-ops known at ``obs`` (``mask_self_loops``), or None."""
        loops = self._flags('self_loops', key)
        at_cell = self.cell_no_ops.get((int(obs[OBS_X]), int(obs[OBS_Y])))
        if at_cell is None:
            return loops
        return at_cell if loops is None else loops | at_cell

    def acting_values(self, obs) -> np.ndarray:
        """The values the trainer's optimistic greedy ranks (``QLearner.acting_values``)."""
        values, key = self._values(obs)
        if self.config.get('count_optimism'):
            tried = self._flags('tried', key)
            untried = np.ones(len(values), np.bool_) if tried is None else ~tried
            values[untried] = float(self.config.get('untried_value', 1.0))
        loops = self._no_ops(obs, key) if self.config.get('mask_self_loops') else None
        if loops is not None and not loops.all():
            values[loops] = -np.inf
        return values

    def __call__(self, obs) -> np.ndarray:
        """Q-values of one observation (1-D), masked."""
        values, key = self._values(obs)
        allowed = np.ones(len(values), np.bool_)
        tried = self._flags('tried', key) if self.config.get('mask_untried') else None
        if tried is not None:
            allowed &= tried
        loops = self._no_ops(obs, key) if self.config.get('mask_self_loops') else None
        if loops is not None:
            allowed &= ~loops
        if allowed.any():
            values[~allowed] = -np.inf
        return values


def _table_like(q_config: dict) -> bool:
    """Whether a neural learner needs ``MaskedQFunction`` (an encoding or masks)."""
    return q_config.get('input_encoding', 'raw') != 'raw' or \
        bool(q_config.get('mask_untried') or q_config.get('mask_self_loops'))


def _neural_hierarchy(state: dict):
    """(masters, sub-policies) of a neural HRL checkpoint, as its trainer's greedy ranks."""
    config = state['config']
    sub_config, master_config = config.get('subpolicy', {}), config.get('master', {})
    subpolicies = [MaskedQFunction(s, sub_config) if _table_like(sub_config)
                   else NumpyQNetwork(s['online']) for s in state['subpolicies']]

    def subpolicy_values(obs):  # HierarchicalAgent.subpolicy_values of one observation
        return np.array([sub.acting_values(obs).max() for sub in subpolicies])

    prior = subpolicy_values if config.get('master_init') == 'subpolicies' else None
    masters = {int(t): MaskedQFunction(m, master_config, prior)
               if prior is not None or _table_like(master_config) else NumpyQNetwork(m['online'])
               for t, m in state['masters'].items()}
    return masters, subpolicies


def load_policy(path) -> HierarchicalPolicy:
    """Load the greedy policy of a checkpoint file (or of a run folder's checkpoint.pt)."""
    path = pathlib.Path(path)
    if path.is_dir():
        path = path / 'checkpoint.pt'
    state = checkpoint.load(path)
    checkpoint.require(state, 'agent', 'obs_size', 'task_registry', where=f'checkpoint {path}')
    if state['obs_size'] != OBS_SIZE:
        raise ValueError(f'checkpoint {path}: observation size {state["obs_size"]}, '
                         f'expected {OBS_SIZE}')
    try:
        if state['agent'] in ('hrl', 'hrl_table'):
            if state['agent'] == 'hrl':
                masters, subpolicies = _neural_hierarchy(state)
            else:
                subpolicies = [TableFunction(s) for s in state['subpolicies']]
                prior = None
                if state['config'].get('master_init') == 'subpolicies':
                    prior = subpolicy_prior(subpolicies,
                                            float(state['config']['master']['initial_value']))
                masters = {int(t): TableFunction(m, prior) for t, m in state['masters'].items()}
            for task_id, master in masters.items():
                if master.out_size != len(subpolicies):
                    raise ValueError(f'master of task {task_id} has {master.out_size} outputs '
                                     f'for {len(subpolicies)} sub-policies')
        elif state['agent'] in ('dqn', 'dqn_table'):
            if state['agent'] == 'dqn_table':
                subpolicies = [TableFunction(state['q'])]
            else:
                q_config = state.get('config', {}).get('q', {})
                subpolicies = [MaskedQFunction(state['q'], q_config) if _table_like(q_config)
                               else NumpyQNetwork(state['q']['online'])]
            registry = state['task_registry']
            names = state['old_tasks'] + ([state['new_task']] if state['new_task'] else [])
            masters = {registry[name]: _DQN_MASTER for name in names}
        else:
            raise ValueError(f'unknown agent kind {state["agent"]!r}')
    except KeyError as error:
        raise ValueError(f'checkpoint {path}: missing key {error}') from None
    return HierarchicalPolicy(state['agent'], masters, subpolicies, state['task_registry'],
                              state.get('task_definitions'),
                              int(state['config'].get('master_commit_steps', 1)))


def _check(obs) -> np.ndarray:
    obs = np.asarray(obs, dtype=np.float32)
    if obs.shape != (OBS_SIZE,):
        raise ValueError(f'observation must have shape ({OBS_SIZE},), got {obs.shape}')
    return obs

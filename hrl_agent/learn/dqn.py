"""Q-learning with a target network (the building block of both agents) and the flat baseline.

The TD target is ``r + gamma * (1 - terminated) * max_a' Q_target(s', a')``: a truncated
episode (time-out) is not terminal, so its last transition still bootstraps.

Between two target syncs the target network is fixed, and the world is small and
deterministic, so the same next observations come back in batch after batch: each learner
keeps ``max_a' Q_target(s', a')`` per distinct next observation (``TargetMaxCache``) and runs
the target network only on observations it has not seen since the last sync. The online
network's forward and backward passes are written out (``MLPBackprop``): the same operations
autograd runs, into buffers kept between updates.
"""

import concurrent.futures
import copy
import os
import threading
import typing

import numpy as np
import torch
from torch import nn

from hrl_agent.learn import fused
from hrl_agent.learn.adam import FusedAdamStep
from hrl_agent.learn.config import QLearnerConfig
from hrl_agent.learn.float_mode import set_flush_denormal
from hrl_agent.learn.networks import encode, encode_cells, encoded_size, init_network, \
    MLPBackprop, q_network, run_network
from hrl_agent.learn.replay import Batch, ReplayBuffer
from kitchen_sim.vocabulary import MOVE_DELTAS, OBS_X, OBS_Y

MOVE_ACTIONS = np.array(sorted(int(action) for action in MOVE_DELTAS), np.intp)


class TargetMaxCache:
    """``max_a Q_target(s', a)`` per distinct next observation, valid until the next sync.

    Observations are keyed by their uint8 bytes. ``lookup`` runs the target network once on
    the observations of a batch that are not stored yet (each distinct one once) and serves
    the others from the store. The store is part of the learner's state: a value computed in
    a pass over m rows may differ in the last bits from the same row in a pass over 32 (the
    matrix kernels depend on the shape), so a resumed run needs the stored values themselves
    to continue bit for bit. With ``sparse`` a 'one_hot_cell' input runs as a ``CellInput``.
    """

    def __init__(self, obs_size: int, encoding: str = 'raw', sparse: bool = False):
        self.obs_size = obs_size
        self.encoding = encoding
        self.sparse = sparse and encoding == 'one_hot_cell'
        self.lookups = 0  # rows looked up (counters of this process, not saved)
        self.computed = 0  # rows that went through the target network
        self.passes = 0  # target network passes (lookups with at least one new row)
        self.clear()

    def __len__(self):
        return len(self._slots)

    def clear(self):
        """Forget every value (the target network changed)."""
        self._slots = {}
        self._values = np.empty(1024, np.float32)

    def lookup(self, target: nn.Module, next_obs: np.ndarray) -> torch.Tensor:
        """``max_a target(s', a)`` of every row of a uint8 batch (rows, obs_size)."""
        size = self.obs_size
        raw = np.ascontiguousarray(next_obs, np.uint8).tobytes()
        keys = [raw[i:i + size] for i in range(0, len(raw), size)]
        slots = self._slots
        rows = [slots.get(key, -1) for key in keys]
        self.lookups += len(rows)
        if -1 in rows:
            new = {}
            for key, row in zip(keys, rows):
                if row < 0 and key not in new:
                    new[key] = len(slots) + len(new)
            obs = np.frombuffer(bytearray(b''.join(new)), np.uint8).reshape(len(new), size)
            with torch.no_grad():
                if self.sparse:
                    inputs = encode_cells(obs)
                elif self.encoding == 'raw':
                    inputs = torch.from_numpy(obs).float()
                else:
                    inputs = encode(obs, self.encoding)
                values = run_network(target, inputs).max(dim=1).values.numpy()
            self._store(new, values)
            rows = [slots[key] for key in keys]
            self.computed += len(new)
            self.passes += 1
        return torch.from_numpy(self._values[rows])

    def _store(self, new: dict, values: np.ndarray):
        start = len(self._slots)
        stop = start + len(values)
        if stop > len(self._values):
            grown = np.empty(max(stop, 2 * len(self._values)), np.float32)
            grown[:start] = self._values[:start]
            self._values = grown
        self._values[start:stop] = values
        self._slots.update(new)

    def state_dict(self) -> dict:
        """The stored observations (uint8, insertion order) and their values."""
        obs = np.frombuffer(bytearray(b''.join(self._slots)), np.uint8)
        return {'obs': obs.reshape(len(self._slots), self.obs_size),
                'max_q': self._values[:len(self._slots)].copy()}

    def load_state_dict(self, state: dict):
        """Restore from ``state_dict`` output; ValueError on a shape mismatch."""
        obs = np.asarray(state['obs'])
        values = np.asarray(state['max_q'])
        if obs.dtype != np.uint8 or obs.ndim != 2 or obs.shape[1] != self.obs_size or \
                values.dtype != np.float32 or values.shape != (obs.shape[0],):
            raise ValueError(f'target cache: stored obs {obs.dtype}{obs.shape} and values '
                             f'{values.dtype}{values.shape}, expected uint8 (n, '
                             f'{self.obs_size}) and float32 (n,)')
        self.clear()
        raw = np.ascontiguousarray(obs).tobytes()
        size = self.obs_size
        keys = {raw[i * size:(i + 1) * size]: i for i in range(obs.shape[0])}
        if len(keys) != obs.shape[0]:
            raise ValueError('target cache: observations repeat')
        self._store(keys, values)


CELL_RANGE = 256  # x and y of a uint8 observation row


class CountTables:
    """Exact tables over the discrete observation: actions tried, costly no-ops seen.

    ``tried`` (``count_optimism``, ``mask_untried``) and ``loops`` (``mask_self_loops``) are
    (observations + 1, actions) flags; ``rows`` maps an observation's bytes to its row, and
    row 0, never marked, stands for every observation not seen. Learners may share one
    (``HRLConfig.shared_counts``). With ``cells`` (``mask_foreign_cells``) they also keep,
    per cell (x, y) and action, whether it ever worked there and whether it was a costly
    no-op there; ``no_ops`` adds the cells' verdict to the exact ``loops``.
    """

    def __init__(self, num_actions: int, cells: bool = False):
        self.rows = {}
        self.tried = np.zeros((64, num_actions), np.bool_)
        self.loops = np.zeros((64, num_actions), np.bool_)
        # (x, y, action) flags over every cell a uint8 observation can name; None when off
        self.cell_worked = self.cell_failed = self.worked_somewhere = None
        if cells:
            self.cell_worked = np.zeros((CELL_RANGE, CELL_RANGE, num_actions), np.bool_)
            self.cell_failed = np.zeros_like(self.cell_worked)
            self.worked_somewhere = np.zeros(num_actions, np.bool_)

    def resize(self, num_actions: int):
        """Cut the tables to ``num_actions`` columns or pad them with False."""
        self.tried, self.loops = (_resized(table, num_actions)
                                  for table in (self.tried, self.loops))
        if self.cell_worked is not None:
            self.cell_worked, self.cell_failed = (
                _resized(table.reshape(-1, table.shape[2]), num_actions).reshape(
                    CELL_RANGE, CELL_RANGE, num_actions)
                for table in (self.cell_worked, self.cell_failed))
            self.worked_somewhere = self.cell_worked.any(axis=(0, 1))

    def mark_cell(self, obs: np.ndarray, action: int, worked: bool):
        """Record at the cell of ``obs`` that ``action`` worked or was a costly no-op."""
        table = self.cell_worked if worked else self.cell_failed
        table[int(obs[OBS_X]), int(obs[OBS_Y]), action] = True
        if worked:
            self.worked_somewhere[action] = True

    def no_ops(self, obs_rows: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(rows, actions): the known costly no-ops of uint8 ``obs_rows`` (table ``rows``).

        The exact ``loops``, and with ``cells`` every action that worked at some cell and at
        this row's cell only failed.
        """
        loops = self.loops[rows]
        if self.cell_worked is not None:
            x, y = obs_rows[:, OBS_X], obs_rows[:, OBS_Y]
            loops |= self.cell_failed[x, y] & ~self.cell_worked[x, y] & self.worked_somewhere
        return loops

    def cell_moves_seen(self, obs_rows: np.ndarray) -> np.ndarray:
        """(rows, moves): the moves seen at each uint8 row's cell, worked or bumped."""
        x, y = obs_rows[:, OBS_X], obs_rows[:, OBS_Y]
        return (self.cell_worked[x, y] | self.cell_failed[x, y])[:, MOVE_ACTIONS]

    def row(self, key: bytes) -> int:
        """The tables' row of an observation's bytes (a row of False made when new)."""
        row = self.rows.get(key)
        if row is None:
            row = self.rows[key] = len(self.rows) + 1
            if row == len(self.tried):
                self.tried, self.loops = (np.concatenate([table, np.zeros_like(table)])
                                          for table in (self.tried, self.loops))
        return row

    def row_indices(self, obs_rows: np.ndarray) -> np.ndarray:
        """The tables' row of every observation of a batch (0 where never marked)."""
        obs_rows = np.ascontiguousarray(obs_rows)
        raw = obs_rows.tobytes()
        step = obs_rows.itemsize * obs_rows.shape[-1]
        get = self.rows.get
        return np.array([get(raw[i:i + step], 0) for i in range(0, len(raw), step)], np.intp)


class PathMargin(typing.NamedTuple):
    """An ``UpdateRunner`` job's target asking for a large-margin step (``fit_margin``).

    The wanted output of each row is its ``action`` (a sub-policy's primitive action) or, with
    ``on_option``, its ``option`` (a master's choice of sub-policy).
    """

    margin: float
    on_option: bool = False
    weight: float = 1.0  # fit_margin's weight


class QLearner:
    """One online Q-network, its target copy and its Adam optimiser."""

    def __init__(self, config: QLearnerConfig, obs_size: int, num_actions: int,
                 generator: torch.Generator):
        self.config = config
        self.obs_size = obs_size
        self.num_actions = num_actions
        self.in_size = encoded_size(config.input_encoding, obs_size)
        self.online = q_network(self.in_size, config.hidden_sizes, num_actions)
        self.target = q_network(self.in_size, config.hidden_sizes, num_actions)
        self.target.requires_grad_(False)
        self.target_cache = TargetMaxCache(obs_size, config.input_encoding,
                                           config.sparse_first_layer)
        self.backprop = MLPBackprop(self.online)
        self.adam_step = FusedAdamStep()
        self._clear_tables()
        # uint8 rows -> (rows, outputs) added to every output of both networks (a master's
        # prior from its sub-policies); None: the networks alone
        self.prior = None
        self.fused_stack = None  # the fused._Stack its parameters are views of, once fused
        self.reinitialise(generator)

    def _clear_tables(self):
        """Forget every tried action and costly no-op (a fresh ``CountTables``)."""
        self.counts = CountTables(self.num_actions, self.config.mask_foreign_cells)

    def reinitialise(self, generator: torch.Generator):
        """Fresh random weights from ``generator``, target = online, a fresh optimiser.

        With ``output_bias`` set, the output layer's biases start at that value (optimistic
        initialisation, the network's Q0).
        """
        init_network(self.online, generator)
        if self.config.output_bias is not None:
            with torch.no_grad():
                self.online[-1].bias.fill_(self.config.output_bias)
        self.sync_target()
        self.optimizer = _adam(self.online, self.config.learning_rate)
        self.updates = 0

    def replace_online(self, net: nn.Sequential):
        """Swap in a new online network (e.g. grown outputs); target copied, optimiser fresh."""
        self.online = net
        self.num_actions = net[-1].out_features
        self.counts.resize(self.num_actions)
        self.target = q_network(self.in_size, self.config.hidden_sizes, self.num_actions)
        self.target.requires_grad_(False)
        self.backprop = MLPBackprop(self.online)
        self.sync_target()
        self.optimizer = _adam(self.online, self.config.learning_rate)

    @torch.no_grad()
    def sync_target(self):
        """Hard copy of the online weights into the target network (the cache is emptied)."""
        for target, online in zip(self.target.parameters(), self.online.parameters()):
            target.copy_(online)
        self.target_cache.clear()

    def inputs(self, obs) -> torch.Tensor:
        """The network input of observations (``input_encoding``; 'raw' passes them on)."""
        return encode(obs, self.config.input_encoding)

    def net_inputs(self, obs):
        """``inputs``, or a ``CellInput`` where ``sparse_first_layer`` applies."""
        cfg = self.config
        if cfg.sparse_first_layer and cfg.input_encoding == 'one_hot_cell':
            return encode_cells(obs)
        return self.inputs(obs)

    def values_one(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values (1-D) of one observation tensor of shape (1, obs_size)."""
        values = self.backprop.forward_one(obs if self.config.input_encoding == 'raw'
                                           else self.net_inputs(obs))
        if self.prior is not None:
            values = values + torch.from_numpy(self.prior(_uint8_rows(obs))[0])
        return values

    def acting_masks(self, obs_rows: np.ndarray) -> tuple:
        """(untried, loops): where ``acting_values`` puts ``untried_value`` and -inf.

        Each a (rows, outputs) mask, or None where its switch (``count_optimism``,
        ``mask_self_loops``) is off; a row where every action is a known no-op keeps its
        values.
        """
        cfg = self.config
        if not (cfg.count_optimism or cfg.mask_self_loops):
            return None, None
        rows = self.counts.row_indices(obs_rows)
        untried = ~self.counts.tried[rows] if cfg.count_optimism else None
        if untried is not None and cfg.moves_by_cell:
            untried[:, MOVE_ACTIONS] &= ~self.counts.cell_moves_seen(obs_rows)
        loops = None
        if cfg.mask_self_loops:
            loops = self.counts.no_ops(obs_rows, rows)
            loops &= ~loops.all(axis=1, keepdims=True)
        return untried, loops

    def acting_values(self, obs_rows: np.ndarray, inputs=None, masks=None) -> np.ndarray:
        """(rows, outputs) float64: the values the optimistic greedy policy ranks.

        Untried actions at ``untried_value`` (``count_optimism``), known costly no-ops at
        -inf (``mask_self_loops``): ``acting_masks``. ``inputs`` (``net_inputs`` of the
        rows) and ``masks`` may be given by a caller that asks several learners of one
        config and one count table about the same rows.
        """
        if inputs is None:
            inputs = self.net_inputs(obs_rows.astype(np.float32))
        with torch.no_grad():
            values = run_network(self.online, inputs)
        values = values.numpy().astype(np.float64)
        if self.prior is not None:
            values += self.prior(obs_rows)
        untried, loops = self.acting_masks(obs_rows) if masks is None else masks
        if untried is not None:
            values[untried] = self.config.untried_value
        if loops is not None:
            values[loops] = -np.inf
        return values

    def greedy(self, obs: torch.Tensor) -> int:
        """Arg-max action of one float observation tensor of shape (1, obs_size).

        With ``mask_untried`` or ``mask_self_loops`` the arg-max is over the actions
        ``allowed`` keeps.
        """
        values = self.values_one(obs)
        if not (self.config.mask_untried or self.config.mask_self_loops):
            return int(values.argmax())
        values = values.numpy().reshape(-1).astype(np.float64)
        allowed = self.allowed(np.asarray(obs, np.float32).reshape(1, -1).astype(np.uint8))[0]
        values[~allowed] = -np.inf
        return int(values.argmax())

    def allowed(self, obs_rows: np.ndarray) -> np.ndarray:
        """(rows, actions): the actions the greedy policy may take.

        With ``mask_self_loops`` an action known to leave the observation unchanged with a
        negative reward (a bump, an inadequate action) is left out; with ``mask_untried``,
        where any action has been tried, an untried one (its output was never trained). A
        row where nothing is allowed allows everything.
        """
        cfg = self.config
        rows = self.counts.row_indices(obs_rows)
        mask = np.ones((len(rows), self.num_actions), np.bool_)
        if cfg.mask_untried:
            tried = self.counts.tried[rows]
            mask = tried | ~tried.any(axis=1, keepdims=True)
        if cfg.mask_self_loops:
            mask &= ~self.counts.no_ops(obs_rows, rows)
        mask[~mask.any(axis=1)] = True
        return mask

    def loops(self, obs_rows: np.ndarray) -> np.ndarray:
        """(rows, actions) mask of the actions known to change nothing at a negative cost."""
        return self.counts.no_ops(obs_rows, self.counts.row_indices(obs_rows))

    def mark(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray):
        """Count a taken step in the tables its switches keep (tried, costly no-op)."""
        cfg = self.config
        if cfg.count_optimism or cfg.mask_untried:
            self.mark_tried(obs, action)
        if cfg.mask_self_loops and reward < 0 and np.array_equal(obs, next_obs):
            self.mark_self_loop(obs, action)
        if cfg.mask_foreign_cells:
            self.counts.mark_cell(obs, action, not np.array_equal(obs, next_obs))

    def mark_self_loop(self, obs: np.ndarray, action: int):
        """Record that ``action`` at ``obs`` changed nothing and cost (``mask_self_loops``)."""
        row = self.counts.row(obs.tobytes())  # before the table: it may grow
        self.counts.loops[row, action] = True

    def mark_tried(self, obs: np.ndarray, action: int):
        """Count ``action`` as tried at ``obs`` (uint8 observation), for ``count_optimism``."""
        row = self.counts.row(obs.tobytes())  # before the table: it may grow
        self.counts.tried[row, action] = True

    def untried(self, obs_rows: np.ndarray) -> np.ndarray:
        """(rows, actions) mask of the (observation, action) pairs never tried."""
        return ~self.counts.tried[self.counts.row_indices(obs_rows)]

    def optimistic_greedy(self, obs: np.ndarray, obs_t: torch.Tensor, rng,
                          exclude: np.ndarray | None = None, floor: bool = False,
                          cap: float | None = None) -> int:
        """The greedy action with untried actions at ``untried_value`` (random among ties).

        ``exclude``: actions not to take while another action is left (one not excluded
        and, with ``mask_self_loops``, not a known costly no-op). With ``floor`` an untried
        action is worth the higher of its network value and ``untried_value``. ``cap``: no
        value above it (before the untried actions get theirs).
        """
        values = self.values_one(obs_t).numpy().reshape(-1).copy()
        if cap is not None:
            np.minimum(values, cap, out=values)
        row = self.counts.row_indices(obs[None])[0]
        if self.config.count_optimism:
            untried = ~self.counts.tried[row]
            values[untried] = np.maximum(values[untried], self.config.untried_value) if floor \
                else self.config.untried_value
        if self.config.mask_self_loops:
            values[self.counts.no_ops(obs[None], np.array([row]))[0]] = -np.inf
        if exclude is not None:
            left = ~exclude & (values > -np.inf)
            if left.any():
                values[~left] = -np.inf
        return tie_break(values, rng)

    def deviation(self, obs: np.ndarray, exclude: np.ndarray | None, rng) -> int | None:
        """An untried action at ``obs`` drawn uniformly, or None where all were tried.

        None of ``exclude`` while another untried action is left (a costly no-op is known
        only once tried, so none is untried).
        """
        row = self.counts.row_indices(obs[None])
        untried = ~self.counts.tried[row[0]]
        if self.config.mask_foreign_cells:
            untried &= ~self.counts.no_ops(obs[None], row)[0]
        if not untried.any():
            return None
        if exclude is not None and (untried & ~exclude).any():
            untried &= ~exclude
        choices = np.flatnonzero(untried)
        return int(choices[rng.integers(len(choices))])

    def values_rows(self, obs_rows: np.ndarray) -> np.ndarray:
        """Q-values (rows, outputs) float32 of uint8 observation rows: one forward pass.

        Row i is ``values_one`` of row i up to float rounding (a batch product rounds
        differently from a matrix-vector one, in the last bits).
        """
        with torch.no_grad():
            values = run_network(self.online, self.net_inputs(obs_rows.astype(np.float32)))
        values = values.numpy()
        if self.prior is not None:
            values = values + self.prior(obs_rows).astype(np.float32)
        return values

    def optimistic_values_rows(self, obs_rows: np.ndarray,
                               exclude: np.ndarray | None = None) -> np.ndarray:
        """(rows, actions) float32: the values ``optimistic_greedy`` ranks, for every row.

        The same optimism, masks and exclusion (``exclude``: (rows, actions) or None) as the
        one-row version, on ``values_rows``'s one forward pass.
        """
        values = self.values_rows(obs_rows)
        rows = self.counts.row_indices(obs_rows)
        if self.config.count_optimism:
            values[~self.counts.tried[rows]] = self.config.untried_value
        if self.config.mask_self_loops:
            values[self.counts.no_ops(obs_rows, rows)] = -np.inf
        if exclude is not None:
            left = ~exclude & (values > -np.inf)
            values[left.any(axis=1, keepdims=True) & ~left] = -np.inf
        return values

    def optimistic_greedy_rows(self, obs_rows: np.ndarray, rng,
                               exclude: np.ndarray | None = None) -> np.ndarray:
        """``optimistic_greedy`` of every row of a uint8 batch, with one forward pass.

        Ties are broken from ``rng`` row by row in order: the draws the one-row calls make.
        """
        values = self.optimistic_values_rows(obs_rows, exclude)
        return np.array([tie_break(row, rng) for row in values], np.int64)

    def greedy_rows(self, obs_rows: np.ndarray) -> np.ndarray:
        """``greedy`` of every row of a uint8 batch (first arg-max), with one forward pass."""
        values = self.values_rows(obs_rows)
        if self.config.mask_untried or self.config.mask_self_loops:
            values = values.astype(np.float64)
            values[~self.allowed(obs_rows)] = -np.inf
        return values.argmax(axis=1)

    def td_target(self, batch: Batch, next_prior: np.ndarray | None = None) -> torch.Tensor:
        """``r + gamma * (1 - terminated) * max_a' Q_target(s', a')`` of every row.

        With ``double_q`` the online network picks a'; with ``count_optimism`` untried
        (s', a') are worth ``untried_value``; with ``mask_self_loops`` known self-loops are not
        picked; with ``return_bound`` the target is at least the row's known return.
        ``next_prior``: the prior at the next observations, where the caller has it.
        """
        cfg = self.config
        if cfg.double_q or cfg.count_optimism or cfg.mask_self_loops or self.prior is not None:
            next_obs = self.net_inputs(batch.next_obs.astype(np.float32))
            with torch.no_grad():
                values = run_network(self.target, next_obs).numpy()
                choice = run_network(self.online, next_obs).numpy() if cfg.double_q else values
            if self.prior is not None:
                prior = (self.prior(batch.next_obs) if next_prior is None
                         else next_prior).astype(np.float32)
                values = values + prior
                choice = choice + prior if cfg.double_q else values
            rows = self.counts.row_indices(batch.next_obs)
            if cfg.count_optimism:
                untried = ~self.counts.tried[rows]
                values = np.where(untried, np.float32(cfg.untried_value), values)
                choice = np.where(untried, np.float32(cfg.untried_value), choice) \
                    if cfg.double_q else values
            if cfg.mask_self_loops:  # a known self-loop is never the arg-max of the true Q
                loops = self.counts.no_ops(batch.next_obs, rows)
                loops &= ~loops.all(axis=1, keepdims=True)
                choice = np.where(loops, -np.inf, choice)
            next_q = values[np.arange(len(values)), choice.argmax(axis=1)]
        else:
            next_q = self.target_cache.lookup(self.target, batch.next_obs).numpy()
        target = batch.reward + np.float32(cfg.gamma) * ~batch.terminated * next_q
        if cfg.return_bound and batch.bound is not None:
            target = np.maximum(target, batch.bound)
        return torch.from_numpy(target.astype(np.float32))

    # The loss and its gradient with respect to Q are 32 numbers: numpy computes them in a
    # fraction of the time a torch operation takes to dispatch on a small tensor.
    def forward(self, batch: Batch, target: torch.Tensor, prior: np.ndarray | None = None):
        """Q of the taken actions, the actions (int64) and the TD loss (a float); no graph.

        ``prior``: the prior at the batch's observations, where the caller has it.
        """
        q_all = self.backprop.forward(self.net_inputs(batch.obs)).numpy()
        if self.prior is not None:
            q_all = q_all + (self.prior(batch.obs) if prior is None
                             else prior).astype(np.float32)
        actions = batch.action.astype(np.int64)
        q = q_all[np.arange(len(actions)), actions]
        diff = q - target.numpy()
        if self.config.loss == 'mse':
            loss = float(np.dot(diff, diff)) / len(diff)
        else:  # smooth L1 (Huber) with beta 1
            size = np.abs(diff)
            loss = float(np.where(size < 1.0, 0.5 * diff * diff, size - 0.5).mean())
        return q, actions, loss

    def backward(self, q: np.ndarray, actions: np.ndarray, target: torch.Tensor):
        """The loss gradient of every online parameter, written into its ``.grad``.

        d loss / dq (the derivative of the mean squared or smooth L1 loss) flows only into
        the outputs of the taken actions; the rest is ``MLPBackprop.backward``.
        """
        diff = q - target.numpy()
        if self.config.loss == 'mse':
            grad_q = diff * np.float32(2.0 / len(diff))
        else:
            grad_q = np.clip(diff, -1.0, 1.0) * np.float32(1.0 / len(diff))
        grad_out = np.zeros((len(diff), self.num_actions), np.float32)
        grad_out[np.arange(len(diff)), actions] = grad_q
        self.backprop.backward(torch.from_numpy(grad_out))

    def update(self, batch: Batch) -> float:
        """One minibatch Q-learning step; returns the TD loss.

        With a prior, its values at the observations and at the next ones come from one
        call on both (the prior's networks do not change within the step).
        """
        prior = next_prior = None
        if self.prior is not None:
            rows = len(batch.obs)
            both = self.prior(np.concatenate([batch.obs, batch.next_obs]))
            prior, next_prior = both[:rows], both[rows:]
        target = self.td_target(batch, next_prior)
        q, actions, loss = self.forward(batch, target, prior)
        self.backward(q, actions, target)
        self.adam_step.step(self.optimizer)
        self.count_update()
        return loss

    def fit_to(self, batch: Batch, teacher: nn.Module) -> float:
        """One minibatch step pulling every action's value toward ``teacher``'s there.

        The loss is the squared difference summed over the actions and averaged over the
        rows (each output gets the gradient a TD update gives its taken action); returns it.
        """
        inputs = self.net_inputs(batch.obs.astype(np.float32))
        with torch.no_grad():
            wanted = run_network(teacher, inputs).numpy()
        diff = self.backprop.forward(inputs).numpy() - wanted
        loss = float(np.einsum('ij,ij->', diff, diff)) / len(diff)
        self.backprop.backward(torch.from_numpy(diff * np.float32(2.0 / len(diff))))
        self.adam_step.step(self.optimizer)
        self.count_update()
        return loss

    def fit_margin(self, batch: Batch, wanted: np.ndarray, margin: float,
                   weight: float = 1.0) -> float:
        """One large-margin step: each row's ``wanted`` output above the others by ``margin``.

        The loss is the mean over rows of max_a (Q(s, a) + margin [a != wanted]) - Q(s,
        wanted), the max over the outputs the greedy policy may choose (``allowed``, where
        masks apply), its gradient times ``weight``; a row already ahead by the margin adds
        nothing. No step is taken (and 0 is returned) when every row is.
        """
        inputs = self.net_inputs(batch.obs.astype(np.float32))
        q = self.backprop.forward(inputs).numpy()
        if self.prior is not None:
            q = q + self.prior(batch.obs).astype(np.float32)
        rows = np.arange(len(wanted))
        scored = q + np.float32(margin)
        scored[rows, wanted] = q[rows, wanted]
        if self.config.mask_untried or self.config.mask_self_loops:
            scored[~self.allowed(batch.obs)] = -np.inf
        best = scored.argmax(axis=1)
        behind = best != wanted
        if not behind.any():
            return 0.0
        grad = np.zeros_like(q)
        weight = np.float32(weight / len(wanted))
        grad[rows[behind], best[behind]] = weight
        grad[rows[behind], wanted[behind]] = -weight
        self.backprop.backward(torch.from_numpy(grad))
        self.adam_step.step(self.optimizer)
        self.count_update()
        return float((scored[rows, best] - q[rows, wanted]).mean())

    def count_update(self):
        """Count one update; every ``target_update``-th syncs the target network."""
        self.updates += 1
        if self.updates % self.config.target_update == 0:
            self.sync_target()

    def _table_state(self, table: np.ndarray) -> dict:
        """The observations with a flag in ``table`` (uint8, by their bytes) and their flags."""
        marked = sorted((key, row) for key, row in self.counts.rows.items() if table[row].any())
        keys = np.frombuffer(b''.join(key for key, _ in marked), np.uint8).copy()
        return {'keys': keys.reshape(len(marked), self.obs_size),
                'actions': table[[row for _, row in marked]].reshape(len(marked),
                                                                     self.num_actions)}

    def state_dict(self) -> dict:
        """Online and target weights, optimiser state and update counter."""
        state = {'online': self.online.state_dict(), 'target': self.target.state_dict(),
                 'optimizer': self.optimizer.state_dict(), 'updates': self.updates,
                 'target_cache': self.target_cache.state_dict()}
        if self.config.mask_self_loops:
            state['self_loops'] = self._table_state(self.counts.loops)
        if self.config.count_optimism or self.config.mask_untried:
            state['tried'] = self._table_state(self.counts.tried)
        if self.config.mask_foreign_cells:
            state['cells'] = self._cells_state()
        return state

    def _cells_state(self) -> dict:
        """``mask_foreign_cells``'s flags: the cells (x, y) with any, and their flags."""
        counts = self.counts
        cells = np.argwhere((counts.cell_worked | counts.cell_failed).any(axis=2))
        x, y = cells[:, 0], cells[:, 1]
        return {'cells': cells.astype(np.uint8), 'worked': counts.cell_worked[x, y],
                'failed': counts.cell_failed[x, y]}

    def load_state_dict(self, state: dict):
        """Restore from ``state_dict`` output; ValueError on a shape mismatch.

        A state with only ``online`` and ``updates`` loads the weights, copies them into the
        target and starts a fresh optimiser. A state without ``target_cache`` (written before
        the cache existed) starts with an empty one.
        """
        out = state['online'][f'{len(self.config.hidden_sizes) * 2}.weight'].shape[0]
        if out != self.num_actions:
            self.replace_online(q_network(self.in_size, self.config.hidden_sizes, out))
        load_weights(self.online, state['online'])
        self.updates = int(state['updates'])
        self._clear_tables()
        for name in ('self_loops', 'tried'):
            if name in state:
                actions = np.asarray(state[name]['actions'])
                rows = [self.counts.row(key.tobytes()) for key in np.asarray(state[name]['keys'])]
                # looked up after the rows were made: making rows may grow the tables
                table = self.counts.loops if name == 'self_loops' else self.counts.tried
                table[rows, :actions.shape[1]] = actions
        if 'cells' in state and self.counts.cell_worked is not None:
            cells = np.asarray(state['cells']['cells'], np.intp).reshape(-1, 2)
            for name, table in (('worked', self.counts.cell_worked),
                                ('failed', self.counts.cell_failed)):
                flags = np.asarray(state['cells'][name], np.bool_)
                table[cells[:, 0], cells[:, 1], :flags.shape[1]] = flags
            self.counts.worked_somewhere = self.counts.cell_worked.any(axis=(0, 1))
        if 'target' not in state:  # weights only: target copied, optimiser fresh
            self.sync_target()
            self.optimizer = _adam(self.online, self.config.learning_rate)
            return
        load_weights(self.target, state['target'])
        self.target_cache.clear()
        if 'target_cache' in state:
            self.target_cache.load_state_dict(state['target_cache'])
        try:
            # deep copy: Optimizer.load_state_dict keeps the given tensors when dtype and
            # device already match, which would tie two learners' moments together
            self.optimizer.load_state_dict(copy.deepcopy(state['optimizer']))
            self.adam_step.reset()
        except (ValueError, KeyError, RuntimeError) as error:
            raise ValueError(f'optimiser state does not fit: {error}') from None


# updates a worker takes from one learner at a time: small enough to balance the workers
# at the end of a block, large enough that the hand-offs cost nothing against 2 ms updates
UPDATE_CHUNK = 16


def usable_cores() -> int:
    """CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()


class _Lane:
    """One learner's updates of a block, in order, and which of them a worker took."""

    def __init__(self, learner):
        self.learner = learner
        self.jobs = []
        self.next = 0
        self.busy = False

    @property
    def left(self) -> int:
        return len(self.jobs) - self.next


class UpdateRunner:
    """Runs a block of updates of several learners, on one thread or on several.

    A job is ``(learner, buffer, indices, target)``: one update of ``learner`` on the
    transitions of ``buffer`` at ``indices``: a Q-learning update (``target`` True: the
    stored option is the action, as for a master), or, with a network as ``target``, a fit
    of every action's value to that network's (``QLearner.fit_to``), or, with a
    ``PathMargin``, a large-margin step (``QLearner.fit_margin``). Every learner's jobs
    run in the order given and never two at once; different learners share nothing, so
    running them on different threads changes no weight: the indices are drawn before the
    block, and each update is the same operations on the same tensors, with the caller's
    torch thread count, whichever thread runs it. Torch releases the GIL inside its
    operations, so the threads run on separate cores.

    With ``fuse`` (one thread) the Q-learning updates of learners of one shape run as
    batched passes (``fused.fused_update``): the r-th jobs of consecutive fusable lanes
    together, lane order kept around every learner that is not fusable (a master reads the
    sub-policies through its prior). The same weights, bit for bit.
    """

    def __init__(self, threads: int = 1, flush_denormal: bool = False, fuse: bool = False):
        if threads < 1:
            raise ValueError(f'update threads must be >= 1, got {threads}')
        self.threads = threads
        self.flush_denormal = flush_denormal
        self.fuse = fuse
        self._executor = None

    def run(self, jobs) -> list:
        """The loss of every job (TD, or the fit's), in the order of ``jobs``."""
        losses = [None] * len(jobs)
        lanes = {}
        for slot, (learner, buffer, indices, target) in enumerate(jobs):
            lane = lanes.get(id(learner))
            if lane is None:
                lane = lanes[id(learner)] = _Lane(learner)
            lane.jobs.append((slot, buffer, indices, target))
        lanes = list(lanes.values())
        workers = min(self.threads, len(lanes))
        if workers <= 1:
            self._set_float_mode()
            if self.fuse:
                _run_lanes_fused(lanes, losses)
                return losses
            for lane in lanes:
                _run_jobs(lane.learner, lane.jobs, losses)
            return losses
        if self._executor is None:
            self._executor = concurrent.futures.ThreadPoolExecutor(
                self.threads - 1, thread_name_prefix='updates')
        lock = threading.Lock()
        # a new thread starts with OpenMP's default team size, not torch's setting, and a
        # different team size changes the rounding of the same update
        torch_threads = torch.get_num_threads()

        def work():
            torch.set_num_threads(torch_threads)
            self._set_float_mode()
            # a worker that finds no free lane with jobs left stops: every such lane is
            # held by another worker, and no lane gains jobs during the block
            while True:
                with lock:
                    free = [lane for lane in lanes if not lane.busy and lane.left]
                    if not free:
                        return
                    lane = max(free, key=lambda candidate: candidate.left)
                    start, stop = lane.next, min(lane.next + UPDATE_CHUNK, len(lane.jobs))
                    lane.next, lane.busy = stop, True
                try:
                    _run_jobs(lane.learner, lane.jobs[start:stop], losses)
                finally:
                    with lock:
                        lane.busy = False

        helpers = [self._executor.submit(work) for _ in range(workers - 1)]
        try:
            work()
        finally:
            for helper in helpers:
                helper.result()
        return losses

    def _set_float_mode(self):
        # flush-to-zero is per thread: this thread and its own OpenMP workers
        set_flush_denormal(self.flush_denormal)


def _run_lanes_fused(lanes, losses):
    """The serial runner's work with the updates of consecutive fusable lanes fused."""
    segment = []
    for lane in lanes:
        if fused.fusable(lane.learner):
            segment.append(lane)
            continue
        _run_segment(segment, losses)
        segment = []
        _run_jobs(lane.learner, lane.jobs, losses)
    _run_segment(segment, losses)


def _run_segment(lanes, losses):
    """Lanes of independent learners, round by round: each round's Q updates fused.

    Round r holds the r-th job of every lane; each lane's jobs stay in order, and learners
    of different lanes share nothing an update writes, so the rounds compute what running
    the lanes one after the other computes.
    """
    if len(lanes) < 2:
        for lane in lanes:
            _run_jobs(lane.learner, lane.jobs, losses)
        return
    for r in range(max(len(lane.jobs) for lane in lanes)):
        groups = {}  # fusion key -> [(learner, slot, batch)]
        for lane in lanes:
            if r >= len(lane.jobs):
                continue
            slot, buffer, indices, target = lane.jobs[r]
            if not isinstance(target, bool):
                _run_jobs(lane.learner, [lane.jobs[r]], losses)
                continue
            batch = buffer.gather(indices)
            if target:
                batch = batch._replace(action=batch.option)
            key = fused.fusion_key(lane.learner, len(indices))
            groups.setdefault(key, []).append((lane.learner, slot, batch))
        for group in groups.values():
            if len(group) == 1:
                learner, slot, batch = group[0]
                losses[slot] = learner.update(batch)
                continue
            learners, slots, batches = zip(*group)
            for slot, loss in zip(slots, fused.fused_update(learners, batches)):
                losses[slot] = loss


def _run_jobs(learner, jobs, losses):
    for slot, buffer, indices, target in jobs:
        batch = buffer.gather(indices)
        if isinstance(target, nn.Module):
            losses[slot] = learner.fit_to(batch, target)
            continue
        if isinstance(target, PathMargin):
            wanted = batch.option if target.on_option else batch.action
            losses[slot] = learner.fit_margin(batch, wanted.astype(np.int64), target.margin,
                                              target.weight)
            continue
        if target:
            batch = batch._replace(action=batch.option)
        losses[slot] = learner.update(batch)


class DQNAgent:
    """The flat baseline: one Q-network over primitive actions and one replay buffer."""

    def __init__(self, config: QLearnerConfig, obs_size: int, num_actions: int,
                 generator: torch.Generator):
        self.config = config
        self.q = QLearner(config, obs_size, num_actions, generator)
        self.buffer = ReplayBuffer(config.buffer_size, obs_size, config.replay_graph_gamma)
        self.slots = {}  # (observation, action) bytes -> buffer slot (unique_replay)

    def act(self, obs: torch.Tensor, eps: float, rng: np.random.Generator,
            obs_uint8: np.ndarray | None = None, exclude: np.ndarray | None = None,
            cap: float | None = None) -> int:
        """Epsilon-greedy action; the network runs only when the draw exploits.

        With ``count_optimism`` (``obs_uint8`` given) the greedy choice is optimistic, takes
        none of ``exclude`` while another action is left and ranks no value above ``cap``.
        """
        if eps > 0 and rng.random() < eps:
            return int(rng.integers(self.q.num_actions))
        if self.config.count_optimism:
            return self.q.optimistic_greedy(obs_uint8, obs, rng, exclude, cap=cap)
        return self.q.greedy(obs)

    def act_rows(self, obs_rows: np.ndarray, eps: float, rng: np.random.Generator,
                 exclude: np.ndarray | None = None) -> np.ndarray:
        """``act`` of every row of a uint8 batch, with one forward pass for all of them.

        Row by row in order, the draws ``act`` makes (the epsilon draw and random action,
        else the optimistic choice's tie break), so each row gets what ``act`` would give
        it, up to the float rounding of ``QLearner.values_rows``. ``exclude``: (rows,
        actions) or None.
        """
        learner = self.q
        optimistic = self.config.count_optimism
        values = learner.optimistic_values_rows(obs_rows, exclude) if optimistic \
            else learner.greedy_rows(obs_rows)
        choices = np.empty(len(obs_rows), np.int64)
        for i in range(len(obs_rows)):
            if eps > 0 and rng.random() < eps:
                choices[i] = rng.integers(learner.num_actions)
            else:
                choices[i] = tie_break(values[i], rng) if optimistic else values[i]
        return choices

    def store(self, obs, action, reward, next_obs, terminated, bound=-np.inf):
        """Add one transition to the buffer (and count it as tried).

        With ``unique_replay`` an (observation, action) already stored is not stored again
        (the world is deterministic: the same transition), only its bound raised.
        """
        cfg = self.config
        self.q.mark(obs, action, reward, next_obs)
        if not cfg.unique_replay:
            self.buffer.add(obs, action, reward, next_obs, terminated, bound=bound)
            return
        buffer = self.buffer
        key = obs.tobytes() + bytes([action])
        slot = self.slots.get(key)
        if slot is not None:
            buffer.bound[slot] = max(buffer.bound[slot], bound)
            return
        if buffer.full:  # the slot about to be overwritten leaves the index
            old = buffer.pos
            self.slots.pop(buffer.obs[old].tobytes() + bytes([int(buffer.action[old])]), None)
        self.slots[key] = buffer.add(obs, action, reward, next_obs, terminated, bound=bound)

    def index_buffer(self):
        """Rebuild the ``unique_replay`` index from the buffer (after a restore)."""
        buffer = self.buffer
        self.slots = {buffer.obs[i].tobytes() + bytes([int(buffer.action[i])]): i
                      for i in range(len(buffer))} if self.config.unique_replay else {}

    def update(self, rng: np.random.Generator):
        """One minibatch update once the buffer holds ``learning_starts``; the loss or None."""
        if len(self.buffer) < self.config.learning_starts:
            return None
        size = self.config.batch_size
        share = self.config.known_return_share
        if share > 0:
            known = np.flatnonzero(np.isfinite(self.buffer.bound[:len(self.buffer)]))
            if known.size:
                count = int(round(share * size))
                indices = np.concatenate([known[rng.integers(0, known.size, count)],
                                          rng.integers(0, len(self.buffer), size - count)])
                return self.q.update(self.buffer.gather(indices))
        return self.q.update(self.buffer.sample(size, rng))


def tie_break(values: np.ndarray, rng: np.random.Generator) -> int:
    """The arg-max of a 1-D array of values, drawn from ``rng`` among ties (no draw if none)."""
    best = np.flatnonzero(values == values.max())
    return int(best[0]) if len(best) == 1 else int(best[rng.integers(len(best))])


def _resized(table: np.ndarray, width: int) -> np.ndarray:
    """``table`` with ``width`` columns: cut, or padded with False."""
    resized = np.zeros((len(table), width), np.bool_)
    resized[:, :min(width, table.shape[1])] = table[:, :width]
    return resized


def _uint8_rows(obs) -> np.ndarray:
    """A float observation tensor or array as uint8 rows (rows, obs_size)."""
    rows = obs.numpy() if isinstance(obs, torch.Tensor) else np.asarray(obs)
    return rows.reshape(-1, rows.shape[-1]).astype(np.uint8)


def _adam(net: nn.Module, learning_rate: float) -> torch.optim.Adam:
    # fused Adam is about 2.4x faster per step on CPU for these MLPs
    return torch.optim.Adam(net.parameters(), lr=learning_rate, fused=True)


def load_weights(net: nn.Module, state: dict):
    """Load ``state`` into ``net``: ValueError, not torch's RuntimeError, if it does not fit."""
    try:
        net.load_state_dict(state)
    except RuntimeError as error:
        raise ValueError(f'network weights do not fit: {error}') from None

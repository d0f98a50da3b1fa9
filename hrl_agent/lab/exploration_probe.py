"""``hrl_exploration_probe``: how much of exploration goes to actions that do nothing.

A small optimistic Q-table explores one task from the fixed start: every (state, action)
never tried is worth ``UNTRIED_VALUE`` (exact counts: the world is discrete), an action
seen to leave the state as it was is never taken again there, ties break at random, and a
backward sweep follows every episode. Three modes of knowing what does nothing:

- ``exact``: only the exact (state, action) pairs seen to change nothing;
- ``cells``: also, as the learners' ``mask_foreign_cells`` does, an action that worked at
  some cell and at this cell only failed, in every state (learnt from the run's own steps);
- ``oracle``: never an action the world's rules make inadequate in a state
  (``World.adequate_mask``): privileged knowledge no learner here has, the measure of what a
  perfect model of "this does nothing here" would save.

The record per run: steps to the first success, steps to the threshold (75 of the last 100
episodes), the share of steps that were bumps or inadequate actions, and the states seen.

Example::

    hrl_exploration_probe --tasks make_tea make_pasta --seeds 0 1 2 --max-steps 4e5 --out F
"""

import argparse
import json
import pathlib
import sys
import time

import numpy as np

from kitchen_sim.vocabulary import NUM_ACTIONS, REWARD_TASK_DONE
from kitchen_sim.world import World

GAMMA = 0.95
UNTRIED_VALUE = 1.0
EPISODE_STEPS = 1000
WINDOW, THRESHOLD = 100, 75
MODES = ('exact', 'cells', 'oracle')


class OptimisticTable:
    """Q-values, tried flags and known no-ops per state; untried actions are optimistic."""

    def __init__(self, world: World, mode: str):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        self.world = world
        self.mode = mode
        self.q, self.tried, self.blocked = {}, {}, {}
        # mode 'cells': per cell, the actions that worked there and those that failed there
        self.cell_worked, self.cell_failed = {}, {}
        self.worked_somewhere = np.zeros(NUM_ACTIONS, np.bool_)

    def _row(self, state: int):
        if state not in self.q:
            self.q[state] = np.zeros(NUM_ACTIONS)
            self.tried[state] = np.zeros(NUM_ACTIONS, np.bool_)
            self.blocked[state] = ~self.world.adequate_mask(state) if self.mode == 'oracle' \
                else np.zeros(NUM_ACTIONS, np.bool_)

    def _cell(self, state: int):
        cell = self.world.cell(state)
        if cell not in self.cell_worked:
            self.cell_worked[cell] = np.zeros(NUM_ACTIONS, np.bool_)
            self.cell_failed[cell] = np.zeros(NUM_ACTIONS, np.bool_)
        return cell

    def values(self, state: int) -> np.ndarray:
        """Acting values: Q where tried, ``UNTRIED_VALUE`` elsewhere, -inf for no-ops."""
        self._row(state)
        values = np.where(self.tried[state], self.q[state], UNTRIED_VALUE)
        values[self.blocked[state]] = -np.inf
        if self.mode == 'cells':
            cell = self._cell(state)
            values[self.cell_failed[cell] & ~self.cell_worked[cell]
                   & self.worked_somewhere] = -np.inf
        return values

    def update(self, state, action, reward, next_state, done):
        """One Q-learning step (learning rate 1: the world is deterministic)."""
        target = reward if done else reward + GAMMA * self.values(next_state).max()
        self.q[state][action] = target
        self.tried[state][action] = True

    def observe(self, state, action, adequate: bool):
        """Record the outcome of ``action``: a no-op is never taken in ``state`` again."""
        self._row(state)
        if not adequate:
            self.blocked[state][action] = True
        if self.mode == 'cells':
            cell = self._cell(state)
            (self.cell_worked if adequate else self.cell_failed)[cell][action] = True
            self.worked_somewhere[action] |= adequate


def probe(world: World, task_name: str, seed: int, max_steps: int, mode: str) -> dict:
    """Explore ``task_name`` until the threshold or ``max_steps``; the run's record."""
    task = world.recipes.task(task_name)
    table = OptimisticTable(world, mode)
    rng = np.random.default_rng(seed)
    start = world.initial_state()
    steps = no_ops = 0
    first_success = threshold_steps = None
    outcomes = []
    began = time.perf_counter()
    while steps < max_steps and threshold_steps is None:
        state, episode, done = start, [], False
        while len(episode) < EPISODE_STEPS and not done and steps < max_steps:
            values = table.values(state)
            best = np.flatnonzero(values == values.max())
            action = int(best[rng.integers(len(best))])
            next_state, reward, adequate = world.step(state, action)
            steps += 1
            no_ops += not adequate
            table.observe(state, action, adequate)
            done = task.holds(world.facts(next_state))
            if done:
                reward += REWARD_TASK_DONE
            table.update(state, action, reward, next_state, done)
            episode.append((state, action, reward, next_state, done))
            state = next_state
        for transition in reversed(episode):  # the backward sweep
            table.update(*transition)
        outcomes.append(done)
        if done and first_success is None:
            first_success = steps
        if len(outcomes) >= WINDOW and sum(outcomes[-WINDOW:]) >= THRESHOLD:
            threshold_steps = steps
    return {'task': task_name, 'seed': seed, 'mode': mode, 'steps': steps,
            'first_success_steps': first_success, 'threshold_steps': threshold_steps,
            'episodes': len(outcomes), 'no_op_share': no_ops / steps if steps else 0.0,
            'states_seen': len(table.q), 'wall_s': time.perf_counter() - began}


def _positive_int(text: str) -> int:
    value = float(text)
    if value != int(value) or value < 1:
        raise argparse.ArgumentTypeError(f'expected a positive whole number, got {text!r}')
    return int(value)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='hrl_exploration_probe', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--tasks', nargs='+', required=True, metavar='TASK')
    parser.add_argument('--seeds', nargs='+', type=int, default=[0], metavar='SEED')
    parser.add_argument('--max-steps', type=_positive_int, default=400000, metavar='N',
                        help='environment steps per run (accepts 4e5)')
    parser.add_argument('--modes', nargs='+', choices=MODES, default=list(MODES),
                        help='ways of knowing what does nothing (default: all three)')
    parser.add_argument('--layout', default='compact_kitchen', metavar='NAME_OR_PATH')
    parser.add_argument('--out', required=True, metavar='FILE', help='JSON records')
    return parser


def main(argv=None) -> int:
    """Entry point of ``hrl_exploration_probe``: every mode per task and seed."""
    args = build_parser().parse_args(argv)
    try:
        world = World.load(args.layout)
        for name in args.tasks:
            world.recipes.task(name)
    except (OSError, ValueError) as error:
        print(f'hrl_exploration_probe: error: {error}', file=sys.stderr)
        return 2
    records = []
    for name in args.tasks:
        for seed in args.seeds:
            for mode in args.modes:
                record = probe(world, name, seed, args.max_steps, mode)
                records.append(record)
                print(f'[{name} seed{seed} {mode}] first success '
                      f'{record["first_success_steps"]}, threshold {record["threshold_steps"]},'
                      f' no-ops {100 * record["no_op_share"]:.0f}% of {record["steps"]} steps',
                      flush=True)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    command = 'hrl_exploration_probe ' + ' '.join(argv if argv is not None else sys.argv[1:])
    out.write_text(json.dumps({'command': command, 'layout': args.layout,
                               'records': records}, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""``hrl_detours``: where a greedy episode's steps beyond the planner's optimum go.

A step from state s to s' wastes ``1 - (d(s) - d(s'))`` steps, with ``d`` the planner's
distance to the task's goal: 0 for a step on some shortest plan, more for a step that leads
away. Over a solved episode the waste adds up to exactly its length minus the optimum, so
the optimality gap splits by the kind of the wasting step: a move, a fact change (an
adequate action the goal did not need then, such as fetching an item no recipe step uses),
or a no-op (an inadequate action or a bump, which leaves the state as it was).

For a neural run, whose checkpoint keeps its replay buffers, the record also holds
``known_length``: the steps of the best way to the goal through the transitions the run has
stored (``TransitionGraph``, the learner's discount). Where it equals the greedy length the
policy takes the best way its experience holds, and the rest of the gap is ways it never
tried.

Example::

    hrl_detours runs/experiments/main/*/seed0/4.1.6/train --out results/optimality/main_job.json
"""

import argparse
import collections
import pathlib
import sys

from hrl_agent.lab.records import write_runs
from hrl_agent.learn.metrics import greedy_episode
from kitchen_sim.rules import MOVE_ACTIONS
from kitchen_sim.vocabulary import ACTION_NAMES

KINDS = ('move', 'fact_change', 'no_op')


def step_kind(state: int, action: int, next_state: int) -> str:
    """'move', 'fact_change' or 'no_op' (the state did not change)."""
    if next_state == state:
        return 'no_op'
    return 'move' if action in MOVE_ACTIONS else 'fact_change'


def greedy_detours(world, policy, task, planner, max_steps: int = 1000, graph=None) -> dict:
    """The greedy episode from the layout's start and its waste per kind of step.

    The episode is the evaluation's (``metrics.greedy_episode``), its states replayed from
    the actions it took.

    :param policy: anything with ``act(obs, step) -> (k, a)``
    :param graph: the run's ``TransitionGraph`` (adds ``known_length``), or None
    """
    taken = []

    def act(obs, step):
        k, action = policy.act(obs, step)
        taken.append(action)
        return k, action

    start = world.initial_state()
    optimal = planner.distance(start, task.id)
    solved, _, _, _ = greedy_episode(world, task, act, start, max_steps)
    states = [start]
    for action in taken:
        states.append(world.step(states[-1], action)[0])
    path = list(zip(states, taken, states[1:]))
    record = {'task': task.name, 'solved': solved, 'length': len(path), 'optimal': optimal}
    if graph is not None:
        way = graph.best_way(world.observe(start, task.id))
        record['known_length'] = None if way is None else len(way)
    if not solved:
        return record
    waste = dict.fromkeys(KINDS, 0)
    wasted_fact_changes = collections.Counter()
    for before, action, after in path:
        extra = 1 - (planner.distance(before, task.id) - planner.distance(after, task.id))
        if extra:
            kind = step_kind(before, action, after)
            waste[kind] += extra
            if kind == 'fact_change':
                wasted_fact_changes[ACTION_NAMES[action]] += 1
    record.update(gap=len(path) - optimal, waste=waste,
                  wasted_fact_changes=dict(sorted(wasted_fact_changes.items())))
    return record


def stored_graph(run):
    """The ``TransitionGraph`` of every transition a neural run's checkpoint keeps, or None.

    The hierarchy's buffers (every task's master and sub-policy buffer) or the flat DQN's
    (its snapshot and chunks), at the discount of the learner they train; None for a table
    run or a checkpoint with no buffer.
    """
    from hrl_agent.learn import checkpoint
    from hrl_agent.learn.graph import COLUMNS, TransitionGraph
    path = pathlib.Path(run)
    path = path / 'checkpoint.pt' if path.is_dir() else path
    state = checkpoint.load(path)
    folder = path.parent / 'replay'
    config = state.get('config') or {}
    if 'buffer_files' in state:  # the hierarchy
        gamma = config['subpolicy']['gamma']
        chunks = [checkpoint.load(folder / name, 'replay')['replay']
                  for per_task in state['buffer_files'].values() for name in per_task.values()]
    elif 'replay_files' in state:  # the flat DQN
        gamma = config['q']['gamma']
        refs = state['replay_files']
        chunks = [checkpoint.load(folder / refs['snapshot'], 'replay')['replay']]
        chunks += [checkpoint.load(folder / name, 'replay')['chunk'] for name in refs['chunks']]
    else:
        return None
    graph = TransitionGraph(gamma)
    for chunk in chunks:
        held = int(chunk['capacity']) if chunk.get('full') else int(chunk.get('pos', len(
            chunk['action'])))
        graph.add_rows({name: chunk[name][:held] for name in COLUMNS})
    return graph


def run_detours(run, tasks=None, max_steps: int = 1000) -> list:
    """``greedy_detours`` of every task of one run folder or checkpoint."""
    from hrl_agent.lab.stages import load_run, policy_tasks
    from kitchen_sim.planner import Planner
    policy, world, _ = load_run(run)
    planner = Planner(world)
    graph = stored_graph(run)
    return [greedy_detours(world, policy, task, planner, max_steps, graph)
            for task in policy_tasks(policy, world, tasks)]


def main(argv=None) -> int:
    """Write the detours of every run given as one JSON file (and print a line per task)."""
    parser = argparse.ArgumentParser(prog='hrl_detours', description=__doc__.split('\n\n')[0])
    parser.add_argument('runs', nargs='+', help='checkpoint files or run folders')
    parser.add_argument('--tasks', nargs='+', help='default: every task with a master')
    parser.add_argument('--max-steps', type=int, default=1000)
    parser.add_argument('--out', required=True, help='JSON file to write')
    args = parser.parse_args(argv)
    if args.max_steps < 1:
        print('hrl_detours: --max-steps must be at least 1', file=sys.stderr)
        return 2
    runs = {}
    try:
        for run in args.runs:
            runs[str(run)] = run_detours(run, args.tasks, args.max_steps)
    except (OSError, ValueError, KeyError) as error:
        print(f'hrl_detours: {run}: {error}', file=sys.stderr)
        return 2
    for run, records in runs.items():
        for record in records:
            split = ', '.join(f'{kind} {record["waste"][kind]}' for kind in KINDS) \
                if record['solved'] else 'not solved'
            known = f', best stored way {record["known_length"]}' \
                if 'known_length' in record else ''
            print(f'{run} {record["task"]}: {record["length"]} steps, optimum '
                  f'{record["optimal"]}{known} ({split})')
    write_runs(args.out, 'hrl_detours', argv, runs)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""``hrl_known_goals``: which tasks' goals the steps a run has taken already reached.

A run with ``frontier_walk`` keeps every state-changing step it took (``KnownMoves``, in its
checkpoint as ``known_moves``, carried into later stages). With ``goal_from_known_moves`` a
task whose goal holds in a state those steps reached is walked there before it has a
success of its own. Per checkpoint and task: how many known states hold the goal, and the
steps of the shortest known way from the layout's start to one (None where none is known),
beside the planner's optimum. With ``--permanent-after N``, per checkpoint too: the facts
that held in at least N distinct known states without a known step turning them false
(``FactHistory``, what ``lost_goals_after`` N counts as permanent), with their counts.

Example::

    hrl_known_goals runs/experiments/main/hrl/seed0/4.1.2/train --out results/known_goals/f.json
"""

import argparse
import pathlib
import sys

from hrl_agent.lab.records import write_runs


def known_goals(run, permanent_after: int = 0) -> dict:
    """Per task of the run's world: known goal states, known way, optimum (``tasks``).

    With ``permanent_after`` also ``permanent``: fact name -> distinct known states held.
    """
    import yaml

    from hrl_agent.learn import checkpoint
    from hrl_agent.learn.graph import FactHistory, KnownMoves
    from kitchen_sim.planner import Planner
    from kitchen_sim.world import World
    path = pathlib.Path(run)
    path = path / 'checkpoint.pt' if path.is_dir() else path
    state = checkpoint.load(path)
    if 'known_moves' not in state:
        raise ValueError('no known_moves in the checkpoint (a run without frontier_walk)')
    env = yaml.safe_load((path.parent / 'hparams.yaml').read_text(encoding='utf-8'))['env']
    world = World.load(env['layout'], extra_tasks=env.get('extra_tasks') or None)
    moves = KnownMoves.from_state_dict(state['known_moves'])
    planner = Planner(world)
    start = world.initial_state()
    reached = moves.reached()
    records = []
    for task in world.recipes.tasks:
        def holds(known, task=task):
            return task.holds(world.facts(known))
        distances = moves.distances_to(holds)
        records.append({'task': task.name, 'goal_states': sum(map(holds, reached)),
                        'known_way': distances.get(start),
                        'optimal': planner.distance(start, task.id)})
    found = {'tasks': records}
    if permanent_after:
        history = FactHistory.of_moves(moves, world.num_facts)
        permanent = history.permanent(permanent_after)
        found['permanent'] = {name: history.held[i] for i, name in
                              enumerate(world.recipes.facts) if permanent >> i & 1}
    return found


def main(argv=None) -> int:
    """Write the records of every run given as one JSON file (and print a line per task)."""
    parser = argparse.ArgumentParser(prog='hrl_known_goals',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('runs', nargs='+', help='checkpoint files or run folders')
    parser.add_argument('--permanent-after', type=int, default=0, metavar='N',
                        help='also list the facts held in N known states and never undone')
    parser.add_argument('--out', required=True, help='JSON file to write')
    args = parser.parse_args(argv)
    if args.permanent_after < 0:
        print('hrl_known_goals: --permanent-after must be at least 0', file=sys.stderr)
        return 2
    runs = {}
    try:
        for run in args.runs:
            runs[str(run)] = known_goals(run, args.permanent_after)
    except (OSError, ValueError, KeyError) as error:
        print(f'hrl_known_goals: {run}: {error}', file=sys.stderr)
        return 2
    for run, found in runs.items():
        if 'permanent' in found:
            print(f'{run} permanent after {args.permanent_after}: {found["permanent"]}')
        for record in found['tasks']:
            way = 'no known way' if record['known_way'] is None else \
                f'known way {record["known_way"]} steps'
            print(f'{run} {record["task"]}: {record["goal_states"]} known goal states, {way}, '
                  f'optimum {record["optimal"]}')
    write_runs(args.out, 'hrl_known_goals', argv, runs)
    return 0


if __name__ == '__main__':
    sys.exit(main())

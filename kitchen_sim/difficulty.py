"""The difficulty table of the kitchen tasks, and a picture of the house.

For every task: the length of a shortest plan from the layout's start, how many of its
actions are not moves, the share of episodes (1000 steps each) in which a uniform random
policy completes it, and the hidden facts its success depends on (none: fully observable).
Run ``kitchen_difficulty`` or ``python -m kitchen_sim.difficulty``.
"""

import argparse
import pathlib
import sys
import time

import numpy as np

from kitchen_sim.planner import Planner
from kitchen_sim.vocabulary import MAX_EPISODE_STEPS, NUM_ACTIONS
from kitchen_sim.world import World

_CHUNK = 500  # episodes whose actions are drawn at once


def random_successes(world: World, task, episodes: int, seed: int,
                     max_steps: int = MAX_EPISODE_STEPS, progress=None) -> int:
    """Count the episodes in which uniformly random actions complete ``task``.

    Runs directly on the memoised ``World.step`` from the layout's start, with actions drawn
    in advance by numpy; the draw depends only on ``seed`` and the task id.

    :param progress: optional callable taking the number of episodes done so far.
    """
    rng = np.random.default_rng([seed, task.id])
    step, holds, fact_mask = world.step, task.holds, world.fact_mask
    start = world.initial_state()
    successes = done = 0
    while done < episodes:
        chunk = min(_CHUNK, episodes - done)
        for actions in rng.integers(0, NUM_ACTIONS, size=(chunk, max_steps)).tolist():
            state = start
            for action in actions:
                state = step(state, action)[0]
                if holds(state & fact_mask):
                    successes += 1
                    break
        done += chunk
        if progress is not None:
            progress(done)
    return successes


def difficulty_rows(world: World, episodes: int, seed: int, progress=None) -> list:
    """One dict per task: id, task, plan_length, non_moves, successes, episodes, rate, hidden."""
    planner = Planner(world)
    rows = []
    for task in world.recipes.tasks:
        plan = planner.plan(world.initial_state(), task)
        report = None if progress is None else (lambda n, name=task.name: progress(name, n))
        wins = random_successes(world, task, episodes, seed, progress=report) if episodes else 0
        rows.append({
            'id': task.id, 'task': task.name,
            'plan_length': None if plan is None else len(plan),
            'non_moves': None if plan is None else len(plan.non_move_actions),
            'successes': wins, 'episodes': episodes,
            'rate': wins / episodes if episodes else float('nan'),
            'hidden': world.recipes.hidden_dependencies(task),
        })
    return rows


def format_table(rows: list, markdown: bool = False) -> str:
    """The rows as an aligned text table or as a Markdown table."""
    header = ['id', 'task', 'optimal plan', 'non-move actions', 'random successes',
              'random success rate', 'hidden facts it depends on']
    body = [[str(r['id']), r['task'], _text(r['plan_length']), _text(r['non_moves']),
             f"{r['successes']} / {r['episodes']}", f"{100 * r['rate']:.2f}%",
             ', '.join(r['hidden']) or 'none'] for r in rows]
    if markdown:
        lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
        lines += ['| ' + ' | '.join(cells) + ' |' for cells in body]
        return '\n'.join(lines)
    widths = [max(len(row[i]) for row in [header] + body) for i in range(len(header))]
    return '\n'.join('  '.join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip()
                     for row in [header] + body)


def save_house_png(world: World, path) -> pathlib.Path:
    """Write ``render_rgb`` of the start state to ``path`` as a PNG."""
    from PIL import Image

    from kitchen_sim.render import render_rgb
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(render_rgb(world, world.initial_state())).save(path)
    return path


def _text(value):
    return 'none' if value is None else str(value)


def main(argv=None) -> int:
    """Command line entry point."""
    parser = argparse.ArgumentParser(prog='kitchen_difficulty', description=__doc__.split('\n')[0])
    parser.add_argument('--layout', default='compact_kitchen',
                        help='layout name in config/layouts or a path (default %(default)s)')
    parser.add_argument('--episodes', type=int, default=10000,
                        help='random-policy episodes per task (default %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default %(default)s)')
    parser.add_argument('--png', default='docs/house.png',
                        help="where to write the house picture; '' for none (default %(default)s)")
    parser.add_argument('--markdown', action='store_true', help='print a Markdown table')
    parser.add_argument('--task-file', action='append', default=[], metavar='FILE',
                        help='a file of new chores (YAML with `tasks`) measured with the '
                             'others; repeatable')
    args = parser.parse_args(argv)
    if args.episodes < 0:
        parser.error('--episodes must be >= 0')
    try:
        world = World.load(args.layout, extra_tasks=args.task_file or None)
    except (ValueError, FileNotFoundError) as error:
        print(f'kitchen_difficulty: {error}', file=sys.stderr)
        return 2
    started = time.perf_counter()

    def progress(name, done):
        end = '\n' if done == args.episodes else ''
        print(f'\r{name}: {done}/{args.episodes} episodes', end=end, file=sys.stderr, flush=True)

    rows = difficulty_rows(world, args.episodes, args.seed, progress)
    print(f'layout {world.layout.name}, {args.episodes} random episodes of '
          f'{MAX_EPISODE_STEPS} steps per task, seed {args.seed}, '
          f'{time.perf_counter() - started:.0f} s')
    print(format_table(rows, args.markdown))
    if args.png:
        print(f'wrote {save_house_png(world, args.png)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

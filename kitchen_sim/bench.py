"""Speed of the kitchen world: bare engine, environment, Gymnasium wrappers, planner.

Run ``kitchen_bench`` or ``python -m kitchen_sim.bench``. Every loop runs on one core with
actions drawn in advance; the engine loop also checks the task goal after each step, as an
agent's episode loop must. ``--composites`` times the planner on every goal that combines
two shipped tasks (``all_of``) instead.
"""

import argparse
import itertools
import json
import pathlib
import platform
import sys
import time

import gymnasium
import numpy as np

from kitchen_sim.env import KitchenEnv
from kitchen_sim.layout import Layout
from kitchen_sim.planner import Planner
from kitchen_sim.rules import Recipes
from kitchen_sim.vocabulary import MAX_EPISODE_STEPS, NUM_ACTIONS
from kitchen_sim.world import World


def engine_steps_per_second(world: World, task, actions: list) -> float:
    """``World.step`` plus the goal check, restarting on completion or after 1000 steps."""
    step, holds, fact_mask = world.step, task.holds, world.fact_mask
    start = state = world.initial_state()
    elapsed = 0
    began = time.perf_counter()
    for action in actions:
        state = step(state, action)[0]
        elapsed += 1
        if holds(state & fact_mask) or elapsed == MAX_EPISODE_STEPS:
            state, elapsed = start, 0
    return len(actions) / (time.perf_counter() - began)


def env_steps_per_second(env, actions: list) -> float:
    """``env.step`` in a loop, resetting when an episode ends."""
    env.reset(seed=0)
    began = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - began)


def planner_seconds(world: World) -> dict:
    """Seconds a fresh planner takes for one plan from the start, per task name."""
    times = {}
    for task in world.recipes.tasks:
        planner = Planner(world)
        began = time.perf_counter()
        planner.plan(world.initial_state(), task)
        times[task.name] = time.perf_counter() - began
    return times


def composite_planning(layout: str, repeats: int = 3) -> list:
    """Per pair of shipped tasks, the plan of ``all_of: [a, b]`` from the start, timed.

    :returns: records with the pair, the plan's length and non-move actions and the
        fastest of ``repeats`` plans by a fresh planner in ms; a pair whose goals contradict
        each other records the loader's reason instead; length None: no plan exists
    """
    shipped = [task.name for task in Recipes.load().tasks]
    house = Layout.load(layout)  # a bad layout is the caller's error, not a refused goal
    records = []
    for first, second in itertools.combinations(shipped, 2):
        name = f'{first}_and_{second}'
        definitions = {'tasks': {name: {'id': 31, 'goal': {'all_of': [first, second]}}}}
        try:
            world = World(house, Recipes.load(extra_tasks=[definitions]))
        except ValueError as error:
            records.append({'goal': [first, second], 'refused': str(error).split(': ', 3)[-1]})
            continue
        times, plan = [], None
        for _ in range(repeats):
            planner = Planner(world)
            began = time.perf_counter()
            plan = planner.plan(world.initial_state(), name)
            times.append(time.perf_counter() - began)
        records.append({'goal': [first, second], 'length': plan and len(plan),
                        'non_move_actions': plan and len(plan.non_move_actions),
                        'ms': round(1000 * min(times), 1)})
    return records


def run(layout: str, task: str, steps: int, seed: int) -> list:
    """(what, figure, unit) rows of the whole benchmark."""
    world = World.load(layout)
    task = world.recipes.task(task)
    actions = np.random.default_rng(seed).integers(0, NUM_ACTIONS, steps).tolist()
    engine_steps_per_second(world, task, actions)  # warm the transition cache
    rows = [('engine: World.step + goal check', engine_steps_per_second(world, task, actions),
             'steps/s')]
    env = KitchenEnv(task=task.name, world=world)
    env_steps_per_second(env, actions)
    rows.append(('KitchenEnv.step', env_steps_per_second(env, actions), 'steps/s'))
    wrapped = gymnasium.make('KitchenSim-v0', task=task.name, world=world)
    rows.append(("gymnasium.make('KitchenSim-v0').step",
                 env_steps_per_second(wrapped, actions), 'steps/s'))
    for name, seconds in planner_seconds(world).items():
        rows.append((f'planner, {name} from the start', 1000 * seconds, 'ms'))
    return rows


def format_rows(rows: list, markdown: bool = False) -> str:
    """The rows as text or as a Markdown table."""
    cells = [(what, f'{value:,.0f}' if unit == 'steps/s' else f'{value:.1f}', unit)
             for what, value, unit in rows]
    if markdown:
        return '\n'.join(['| measurement | figure | unit |', '|---|---|---|']
                         + [f'| {a} | {b} | {c} |' for a, b, c in cells])
    width = max(len(a) for a, _, _ in cells)
    return '\n'.join(f'{a.ljust(width)}  {b:>12}  {c}' for a, b, c in cells)


def main(argv=None) -> int:
    """Command line entry point."""
    parser = argparse.ArgumentParser(prog='kitchen_bench', description=__doc__.split('\n')[0])
    parser.add_argument('--layout', default='compact_kitchen')
    parser.add_argument('--task', default='make_pancakes')
    parser.add_argument('--steps', type=int, default=1_000_000,
                        help='random actions per loop (default %(default)s)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--markdown', action='store_true', help='print a Markdown table')
    parser.add_argument('--composites', action='store_true',
                        help='time the planner on every two-task all_of goal instead')
    parser.add_argument('--out', help='with --composites: write the records to this JSON file')
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error('--steps must be >= 1')
    if args.composites:
        try:
            records = composite_planning(args.layout)
        except (ValueError, FileNotFoundError) as error:
            print(f'kitchen_bench: {error}', file=sys.stderr)
            return 2
        for record in records:
            goal = ' + '.join(record['goal'])
            if 'refused' in record:
                print(f'{goal:32} refused: {record["refused"]}')
            elif record['length'] is None:
                print(f'{goal:32} unreachable (searched in {record["ms"]:.1f} ms)')
            else:
                print(f'{goal:32} {record["length"]:3} steps, {record["non_move_actions"]:2} '
                      f'non-move, {record["ms"]:7.1f} ms')
        if args.out:
            pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            pathlib.Path(args.out).write_text(json.dumps({
                'command': 'kitchen_bench --composites --layout ' + args.layout,
                'layout': args.layout, 'python': platform.python_version(),
                'machine': platform.machine(), 'records': records}, indent=1) + '\n')
        return 0
    try:
        rows = run(args.layout, args.task, args.steps, args.seed)
    except (ValueError, FileNotFoundError) as error:
        print(f'kitchen_bench: {error}', file=sys.stderr)
        return 2
    print(f'layout {args.layout}, task {args.task}, {args.steps} random actions per loop, '
          f'python {platform.python_version()}, {platform.machine()}')
    print(format_rows(rows, args.markdown))
    return 0


if __name__ == '__main__':
    sys.exit(main())

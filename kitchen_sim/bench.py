"""Speed of the kitchen world: bare engine, environment, Gymnasium wrappers, planner.

Run ``kitchen_bench`` or ``python -m kitchen_sim.bench``. Every loop runs on one core with
actions drawn in advance; the engine loop also checks the task goal after each step, as an
agent's episode loop must.
"""

import argparse
import platform
import sys
import time

import gymnasium
import numpy as np

from kitchen_sim.env import KitchenEnv
from kitchen_sim.planner import Planner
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
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error('--steps must be >= 1')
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

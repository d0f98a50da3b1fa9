"""Vectorised collection of the flat DQN against one environment at a time, in one run.

``dqn_main`` (one episode at a time) and ``dqn_main_vec`` (``num_envs`` episodes in lockstep,
one forward pass per step, its own replay ratio) train from scratch on make_pancakes in the
compact kitchen for each seed. Each run is ``competence.measure``: the step (and training
seconds) at which the 75-of-100 threshold was met and at which greedy accuracy first reached
100% (evaluated every ``--eval-every`` steps), within ``--max-steps``. Environment steps per
second are a run's steps over its training seconds (evaluations not counted). Runs go to
``--workers`` processes in the order seed by seed, the sets alternated, so that with two
workers the two sets of a seed run side by side and share the machine's load. ``--out``
writes the report as JSON (``stages.write_json``) with the command that made it.
"""

import argparse
import concurrent.futures
import os
import statistics
import sys

from hrl_agent.lab.competence import measure
from hrl_agent.lab.stages import write_json

SETS = ('dqn_main', 'dqn_main_vec')
TASK = 'make_pancakes'
LAYOUT = 'compact_kitchen'
SWITCHES = ('num_envs', 'updates_per_step', 'update_every', 'tried_at_step')


def run_one(name: str, seed: int, max_steps: int, eval_every: int, eval_episodes: int) -> dict:
    """One set on one seed: ``measure``'s record with its steps per second."""
    record = measure('dqn', name, TASK, seed, LAYOUT, max_steps, eval_every, eval_episodes)
    record.pop('success_curve')
    record['steps_per_s'] = record['steps'] / record['train_s']
    return record


def _job(args):
    return run_one(*args)


def summarize(records: list, sets=SETS) -> dict:
    """Per set: mean steps per second, medians over the seeds that got there, and counts."""
    summary = {}
    for name in sets:
        runs = [r for r in records if r['hparams'] == name]

        def median(key, runs=runs):
            values = [r[key] for r in runs if r[key] is not None]
            return statistics.median(values) if values else None
        summary[name] = {
            'seeds': len(runs),
            'mean_steps_per_s': statistics.fmean(r['steps_per_s'] for r in runs),
            'threshold_reached': sum(r['threshold_steps'] is not None for r in runs),
            'greedy_reached': sum(r['greedy_steps'] is not None for r in runs),
            'median_threshold_steps': median('threshold_steps'),
            'median_threshold_time_s': median('threshold_time_s'),
            'median_greedy_steps': median('greedy_steps'),
            'median_greedy_time_s': median('greedy_time_s')}
    base, vec = (summary[name]['mean_steps_per_s'] for name in sets)
    summary['vec_over_main_steps_per_s'] = vec / base
    return summary


def run(seeds, max_steps: int, eval_every: int, eval_episodes: int, workers: int) -> list:
    """Every (seed, set) record, in job order."""
    jobs = [(name, seed, max_steps, eval_every, eval_episodes)
            for seed in seeds for name in SETS]
    with concurrent.futures.ProcessPoolExecutor(workers) as pool:
        records = []
        for record in pool.map(_job, jobs):
            records.append(record)
            print(f"[{record['hparams']} seed {record['seed']}] {record['steps_per_s']:.0f} "
                  f"steps/s, threshold {record['threshold_steps']}, 100% greedy "
                  f"{record['greedy_steps']} ({record['wall_s']:.0f} s)", flush=True)
    return records


def main(argv=None) -> int:
    """Entry point: ``python -m hrl_agent.lab.vector_bench``."""
    from hrl_agent.lab.bench import machine
    from hrl_agent.learn.config import load_hparams
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(prog='python -m hrl_agent.lab.vector_bench',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', nargs='+', type=int, default=[0, 1])
    parser.add_argument('--max-steps', type=int, default=60000,
                        help='step budget of a run (default 60000)')
    parser.add_argument('--eval-every', type=int, default=2000,
                        help='steps between greedy evaluations (default 2000)')
    parser.add_argument('--eval-episodes', type=int, default=10)
    parser.add_argument('--workers', type=int, default=2,
                        help='processes (default 2: the two sets of a seed side by side)')
    parser.add_argument('--out', metavar='PATH', help='write the report as JSON here')
    args = parser.parse_args(argv)
    for name in ('max_steps', 'eval_every', 'eval_episodes', 'workers'):
        if getattr(args, name) < 1:
            parser.error(f'--{name.replace("_", "-")} must be at least 1')
    import torch
    torch.set_num_threads(1)  # what ``measure`` sets in every run, so ``machine`` says so
    sets = {name: {key: getattr(load_hparams(name, 'dqn'), key) for key in SWITCHES}
            for name in SETS}
    report = {'command': ' '.join(['python -m hrl_agent.lab.vector_bench', *argv]),
              'task': TASK, 'layout': LAYOUT, 'sets': sets, 'seeds': args.seeds,
              'max_steps': args.max_steps, 'eval_every': args.eval_every,
              'eval_episodes': args.eval_episodes, 'workers': args.workers,
              'machine': machine()}
    records = run(args.seeds, args.max_steps, args.eval_every, args.eval_episodes,
                  args.workers)
    report.update(records=records, summary=summarize(records),
                  load_after=list(os.getloadavg()))
    for name in SETS:
        print(name, report['summary'][name])
    print('vectorised / one environment, steps per second:',
          f"{report['summary']['vec_over_main_steps_per_s']:.2f}")
    if args.out:
        write_json(args.out, report)
    return 0


if __name__ == '__main__':
    sys.exit(main())

r"""Time to competence: steps and seconds per learner and task, to the threshold and to 100%.

"100%" is a greedy policy that solves every evaluation episode.

``hrl_competence`` trains every (learner, task, seed) from scratch on one task, evaluates the
greedy policy every ``--eval-every`` steps, and records the first step (and training seconds)
at which the 75-of-100 threshold was met and at which greedy accuracy reached 100%, with the
greedy length over the planner's optimum there, and the training success curve (the success
rate over the task's last 100 training episodes at every evaluation) that ``hrl_transfer``
integrates for the normalised-AUC forward transfer. With ``--near-optimal R`` a run also
trains on until a greedy policy solves every evaluation episode within R times the optimum
(or ``--max-steps``), and records the first step (and seconds) it did. Records are appended
to ``--out`` (JSON) as they finish, so an interrupted run continues where it stopped;
``--markdown`` prints the summary table. Runs go to ``--workers`` processes, one torch thread each.

Example::

    hrl_competence --learners dqn_table hrl_table --seeds 0 1 2 \\
        --out results/competence/compact_kitchen.json --markdown
"""

import argparse
import concurrent.futures
import json
import os
import pathlib
import platform
import statistics
import sys
import time

from hrl_agent.lab.stages import write_json

ALL_TASKS = ('clean_stove', 'make_tea', 'make_soup', 'make_pasta', 'make_omelette',
             'make_pancakes')
DEFAULT_HPARAMS = {'hrl': 'thesis_hrl', 'dqn': 'thesis_dqn', 'hrl_table': 'hrl_table',
                   'dqn_table': 'dqn_table'}


def measure(learner: str, hparams, task: str, seed: int, layout: str | None, max_steps: int,
            eval_every: int, eval_episodes: int, near_optimal: float | None = None) -> dict:
    """Train one learner on one task from scratch; the record of its competence."""
    import torch

    from hrl_agent.learn.trainers import build_trainer
    torch.set_num_threads(1)
    config = set_on_layout(learner, hparams, layout)
    trainer = build_trainer(learner, config, [task], seed=seed)
    record = {'learner': learner, 'hparams': str(hparams), 'task': task, 'seed': seed,
              'layout': config.env.layout}
    started = time.perf_counter()
    record.update(train_to_competence(trainer, task, max_steps, eval_every, eval_episodes,
                                      near_optimal))
    status = trainer.status()
    record.update(threshold_steps=status['threshold_steps'],
                  threshold_time_s=status['threshold_time_s'], steps=trainer.steps,
                  train_s=trainer.elapsed_s, wall_s=time.perf_counter() - started)
    return record


def set_on_layout(learner: str, hparams, layout: str | None):
    """The learner's hyperparameter set, on ``layout`` when one is given."""
    import dataclasses

    from hrl_agent.learn.config import load_hparams
    config = load_hparams(hparams, learner)
    if layout is None:
        return config
    return dataclasses.replace(config, env=dataclasses.replace(config.env, layout=layout))


def train_to_competence(trainer, task: str, max_steps: int, eval_every: int,
                        eval_episodes: int, near_optimal: float | None = None) -> dict:
    """Train until ``task`` is at the threshold and greedy-solved, or ``max_steps``.

    Evaluates the greedy policy on ``task`` every ``eval_every`` steps; returns the first
    step (and training seconds) of 100% greedy accuracy, the greedy length over the optimum
    there, the evaluations and the training success curve (steps, rate of the last 100).
    With ``near_optimal`` (a ratio) it also waits for, and returns, the first evaluation
    solving every episode at a length ratio of at most ``near_optimal``.
    """
    result = {'greedy_steps': None, 'greedy_time_s': None, 'greedy_length_ratio': None,
              'evaluations': [], 'success_curve': []}
    if near_optimal is not None:
        result.update(near_optimal=near_optimal, near_optimal_steps=None,
                      near_optimal_time_s=None, near_optimal_length_ratio=None)
    task_id = trainer.world.recipes.task(task).id
    while trainer.steps < max_steps:
        trainer.run(max_steps=min(max_steps, trainer.steps + eval_every))
        evaluation = trainer.evaluate(tasks=[task], episodes=eval_episodes)
        accuracy = evaluation['accuracy'][task]
        result['evaluations'].append([trainer.steps, accuracy])
        result['success_curve'].append([trainer.steps, trainer.tracker.success_rate(task_id)])
        ratio = evaluation['length_ratio'][task]
        if accuracy >= 1.0 and result['greedy_steps'] is None:
            result.update(greedy_steps=trainer.steps, greedy_time_s=trainer.elapsed_s,
                          greedy_length_ratio=ratio)
        if near_optimal is not None and result['near_optimal_steps'] is None and \
                accuracy >= 1.0 and ratio <= near_optimal:
            result.update(near_optimal_steps=trainer.steps, near_optimal_time_s=trainer.elapsed_s,
                          near_optimal_length_ratio=ratio)
        if result['greedy_steps'] is not None and trainer.tracker.reached and (
                near_optimal is None or result['near_optimal_steps'] is not None):
            break
    return result


def _job(args):
    return measure(*args)


def median_of_all(runs: list, name: str):
    """The median of ``name`` over ``runs``; None unless every run has a value."""
    values = [run[name] for run in runs if run[name] is not None]
    return statistics.median(values) if len(values) == len(runs) else None


def reached_counts(runs: list) -> dict:
    """How many runs met the threshold and how many were greedy-solved."""
    return {'threshold_reached': sum(run['threshold_steps'] is not None for run in runs),
            'greedy_reached': sum(run['greedy_steps'] is not None for run in runs)}


def summarize(records: list) -> list:
    """One row per (learner, set, layout, task): medians over seeds, and how many got there."""
    groups = {}
    for record in records:
        key = (record['learner'], record.get('hparams', ''), record['layout'], record['task'])
        groups.setdefault(key, []).append(record)
    rows = []
    for (learner, hparams, layout, task), group in sorted(groups.items()):
        rows.append({
            'learner': learner, 'hparams': hparams, 'layout': layout, 'task': task,
            'seeds': len(group), **reached_counts(group),
            **{f'median_{name}': median_of_all(group, name) for name in (
                'threshold_steps', 'threshold_time_s', 'greedy_steps', 'greedy_time_s',
                'greedy_length_ratio')},
            'max_steps': max(r['steps'] for r in group),
        })
        ratios = {r['near_optimal'] for r in group if 'near_optimal' in r}
        if ratios:  # runs with --near-optimal (older files have none: their rows as they were)
            rows[-1].update(
                near_optimal=max(ratios),
                near_optimal_reached=sum(r.get('near_optimal_steps') is not None
                                         for r in group),
                **{f'median_{name}': median_of_all(
                    [{name: r.get(name)} for r in group], name)
                   for name in ('near_optimal_steps', 'near_optimal_time_s')})
    return rows


def markdown(rows: list) -> str:
    """The summary as a Markdown table."""
    def cell(value, fmt):
        return '-' if value is None else format(value, fmt)
    near = [row['near_optimal'] for row in rows if 'near_optimal' in row]
    extra = f' greedy within {max(near):g}x: seeds, median steps, s |' if near else ''
    lines = ['| learner | layout | task | threshold: seeds, median steps, s | 100% greedy: '
             'seeds, median steps, s | greedy length / optimal |' + extra,
             '|---|---|---|---|---|---|' + ('---|' if near else '')]
    for row in rows:
        line = (
            f"| {row['learner']} | {row['layout']} | {row['task']} | "
            f"{row['threshold_reached']}/{row['seeds']}, "
            f"{cell(row['median_threshold_steps'], ',.0f')}, "
            f"{cell(row['median_threshold_time_s'], '.1f')} | "
            f"{row['greedy_reached']}/{row['seeds']}, {cell(row['median_greedy_steps'], ',.0f')}, "
            f"{cell(row['median_greedy_time_s'], '.1f')} | "
            f"{cell(row['median_greedy_length_ratio'], '.2f')} |")
        if near:
            line += (f" {row.get('near_optimal_reached', 0)}/{row['seeds']}, "
                     f"{cell(row.get('median_near_optimal_steps'), ',.0f')}, "
                     f"{cell(row.get('median_near_optimal_time_s'), '.1f')} |")
        lines.append(line)
    return '\n'.join(lines)


def parse_args(argv=None):
    """The ``hrl_competence`` arguments."""
    parser = argparse.ArgumentParser(prog='hrl_competence', description=__doc__.split('\n\n')[0])
    parser.add_argument('--learners', nargs='+', default=['dqn_table', 'hrl_table'],
                        choices=sorted(DEFAULT_HPARAMS))
    parser.add_argument('--hparams', nargs='*', default=[], metavar='LEARNER=SET[,SET...]',
                        help='hyperparameter set(s) per learner, each run on every task and '
                             'seed (default: thesis_hrl, thesis_dqn, hrl_table, dqn_table)')
    parser.add_argument('--tasks', nargs='+', default=list(ALL_TASKS))
    parser.add_argument('--seeds', nargs='+', type=int, default=[0, 1, 2])
    parser.add_argument('--layout', help="house layout (default: each set's own)")
    parser.add_argument('--max-steps', type=float, default=2e6)
    parser.add_argument('--eval-every', type=float, default=5000)
    parser.add_argument('--eval-episodes', type=int, default=10)
    parser.add_argument('--near-optimal', type=float, metavar='RATIO',
                        help='also train on until the greedy episodes are at most RATIO times '
                             'the optimum (e.g. 1.1), and record when')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--out', required=True, help='JSON file of the records (resumed)')
    parser.add_argument('--markdown', action='store_true', help='print the summary table')
    return parser.parse_args(argv)


def parse_hparams(items, prog: str) -> dict:
    """Learner -> its set names, from ``LEARNER=SET[,SET...]`` items over the defaults."""
    hparams = {learner: [name] for learner, name in DEFAULT_HPARAMS.items()}
    for item in items:
        learner, _, names = item.partition('=')
        if learner not in hparams or not names or '' in names.split(','):
            raise SystemExit(f'{prog}: --hparams wants LEARNER=SET[,SET...], got {item!r}')
        hparams[learner] = names.split(',')
    return hparams


def run_jobs(job, jobs: list, out: pathlib.Path, data: dict, summarize_records, workers: int,
             describe):
    """Run ``job`` over ``jobs`` in ``workers`` processes, appending each record to ``out``.

    The file (records, their summary, the machine) is rewritten after every record, so an
    interrupted run keeps what finished; ``describe(record)`` is the progress line.
    """
    with concurrent.futures.ProcessPoolExecutor(max(1, workers)) as pool:
        for record in pool.map(job, jobs):
            data['records'].append(record)
            data['summary'] = summarize_records(data['records'])
            data['machine'] = {'node': platform.node(), 'processor': platform.processor(),
                               'cpus': os.cpu_count()}
            write_json(out, data)
            print(describe(record), flush=True)


def check_inputs(tasks, learners, hparams: dict, layout: str | None):
    """Raise ValueError or OSError for an unknown task, set or layout, before any run."""
    from hrl_agent.learn.config import load_hparams
    from kitchen_sim.world import World
    recipes = World.load().recipes
    for task in tasks:
        recipes.task(task)
    for learner in learners:
        for name in hparams[learner]:
            load_hparams(name, learner)
    if layout is not None:
        World.load(layout)


def read_records(out: pathlib.Path) -> dict:
    """The records (and summary) already in ``out``, or none: what a resumed run skips."""
    return json.loads(out.read_text(encoding='utf-8')) if out.is_file() else {'records': []}


def main(argv=None) -> int:
    """Run every missing (learner, task, seed) and write the records and their summary."""
    args = parse_args(argv)
    hparams = parse_hparams(args.hparams, 'hrl_competence')
    from hrl_agent.learn.config import load_hparams
    try:
        check_inputs(args.tasks, args.learners, hparams, args.layout)
    except (OSError, ValueError) as error:
        print(f'hrl_competence: {error}', file=sys.stderr)
        return 2
    if args.near_optimal is not None and args.near_optimal < 1:
        print(f'hrl_competence: --near-optimal must be at least 1 (a length over the '
              f'optimum), got {args.near_optimal}', file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    data = read_records(out)
    done = {(r['learner'], r['hparams'], r['task'], r['seed'], r['layout'])
            for r in data['records']}
    jobs = []
    for learner in args.learners:
        for name in hparams[learner]:
            layout = args.layout or load_hparams(name, learner).env.layout
            for task in args.tasks:
                for seed in args.seeds:
                    if (learner, name, task, seed, layout) not in done:
                        jobs.append((learner, name, task, seed, args.layout,
                                     int(args.max_steps), int(args.eval_every),
                                     args.eval_episodes, args.near_optimal))
    print(f'hrl_competence: {len(jobs)} runs to do, {len(done)} already in {out}', flush=True)
    run_jobs(_job, jobs, out, data, summarize, args.workers, lambda record: (
        f"[{record['learner']} {record['task']} seed{record['seed']}] threshold "
        f"{record['threshold_steps']} steps, 100% greedy {record['greedy_steps']} "
        f"steps ({record['wall_s']:.0f} s)"))
    if args.markdown:
        print(markdown(summarize(data['records'])))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

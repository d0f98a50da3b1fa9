r"""``hrl_specialisation``: do the sub-policies specialise? Measured on trained checkpoints.

Each ``--group LABEL=RUN[,RUN...]`` names run folders (or checkpoint files) trained the same
way with different seeds; every run's greedy policy is measured on ``--tasks`` (default: the
tasks it has masters for) with ``hrl_agent.learn.specialisation``, and the group's mean and
spread go into the summary. Writes ``--out`` (JSON); ``--markdown`` prints the table.

Example::

    hrl_specialisation --group by_k=runs/spec/byk0,runs/spec/byk1 \
        --group shared=runs/spec/shared0,runs/spec/shared1 --out results/x.json --markdown
"""

import argparse
import sys

import numpy as np

from hrl_agent.lab.stages import load_run, policy_tasks, write_json

MEASURES = ('normalised_mi', 'shuffled_normalised_mi', 'switch_rate', 'agreement')


def measure_run(path, tasks=None, episodes=20, random_start=False, seed=0) -> dict:
    """{task: measures} of one run's greedy policy."""
    from hrl_agent.learn.specialisation import specialisation
    policy, world, env = load_run(path)
    return specialisation(world, policy, policy_tasks(policy, world, tasks), episodes,
                          env['max_episode_steps'], random_start, seed)


def summarize(groups: dict) -> list:
    """One row per (group, task): mean and standard deviation of each measure over runs."""
    rows = []
    for label, runs in groups.items():
        tasks = sorted({task for result in runs.values() for task in result})
        for task in tasks:
            found = [result[task] for result in runs.values() if task in result]
            row = {'group': label, 'task': task, 'runs': len(found),
                   'solved': sum(r['solved'] for r in found),
                   'episodes': sum(r['episodes'] for r in found)}
            for name in MEASURES:
                values = [r[name] for r in found if r[name] is not None]
                row[name] = [float(np.mean(values)), float(np.std(values))] if values else None
            rows.append(row)
    return rows


def markdown(rows: list) -> str:
    """The summary as a Markdown table."""
    def cell(pair):
        return '-' if pair is None else f'{pair[0]:.2f} ± {pair[1]:.2f}'
    lines = ['| group | task | runs | greedy solved | I(k; phase) / H(k) | the same, ks shuffled '
             '| switch rate in a phase | sub-policies agree |', '|---' * 8 + '|']
    for row in rows:
        lines.append(f"| {row['group']} | {row['task']} | {row['runs']} | "
                     f"{row['solved']}/{row['episodes']} | {cell(row['normalised_mi'])} | "
                     f"{cell(row['shuffled_normalised_mi'])} | {cell(row['switch_rate'])} | "
                     f"{cell(row['agreement'])} |")
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Measure every run of every group; write the JSON (and print the table)."""
    parser = argparse.ArgumentParser(prog='hrl_specialisation',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--group', action='append', required=True, metavar='LABEL=RUN,...')
    parser.add_argument('--tasks', nargs='+', help='default: every task with a master')
    parser.add_argument('--episodes', type=int, default=20)
    parser.add_argument('--random-start', action='store_true',
                        help='start each episode on a random kitchen cell (default: the '
                             'layout start, where the policies were trained)')
    parser.add_argument('--out', required=True)
    parser.add_argument('--markdown', action='store_true')
    args = parser.parse_args(argv)
    groups = {}
    for item in args.group:
        label, _, runs = item.partition('=')
        if not label or not runs:
            parser.error(f'--group wants LABEL=RUN[,RUN...], got {item!r}')
        try:
            groups[label] = {run: measure_run(run, args.tasks, args.episodes, args.random_start)
                             for run in runs.split(',')}
        except (OSError, ValueError) as error:
            print(f'hrl_specialisation: {error}', file=sys.stderr)
            return 2
    data = {'groups': groups, 'summary': summarize(groups), 'episodes': args.episodes,
            'random_start': args.random_start}
    write_json(args.out, data)
    if args.markdown:
        print(markdown(data['summary']))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

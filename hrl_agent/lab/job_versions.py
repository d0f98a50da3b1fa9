"""``hrl_job_versions``: one row per committed run of an experiment job, oldest first.

Reads every ``*summary.json`` an experiment runner wrote (``hrl_experiments``, kept under a
dated name when a later run replaced it) and tabulates what changed between them: the
neural agents' sets and step caps, the thresholds met, the tasks each neural agent ends the
last stage with at 100% greedy, and the wall time (from the launch of the job's script,
where the runner recorded it, and the runner's own).

With ``--update PAGE`` the Markdown table replaces the one that follows the page's
``<!-- job versions: ... -->`` line (docs/main_job.md keeps the main job's).

Example::

    hrl_job_versions results/main_job --markdown
    hrl_job_versions results/main_job --update docs/main_job.md
"""

import argparse
import json
import pathlib
import sys

MARKER = '<!-- job versions:'
NEURAL_AGENTS = ('hrl', 'dqn')
COLUMNS = ('finished', 'summary', 'hierarchy set, cap', 'flat set, cap', 'thresholds met',
           'hierarchy at 100% greedy at the end', 'flat at 100% greedy at the end',
           'from launch', 'runner')


def version_row(path: pathlib.Path) -> dict:
    """The table's cells for one summary file (``'-'`` where the run has no such figure)."""
    summary = json.loads(path.read_text())
    profile, run_time = summary['profile'], summary['run_time']
    results = [found for by_agent in summary['stages'].values() for found in by_agent.values()]
    row = {'finished': run_time['finished'], 'summary': path.name,
           'thresholds met': f"{sum(found['reached'] for found in results)}/"
                             f"{sum(found['seeds'] for found in results)}"}
    last_stage = profile['stages'][-1]
    for agent, label in zip(NEURAL_AGENTS, ('hierarchy', 'flat')):
        if agent not in profile['agents']:
            row[f'{label} set, cap'] = row[f'{label} at 100% greedy at the end'] = '-'
            continue
        row[f'{label} set, cap'] = f"`{profile['hparams'][agent]}`, " \
                                   f"{profile['max_steps'][agent]:,.0f}"
        accuracies = summary['metrics'][agent]['evaluation_matrix'].get(last_stage, {})
        solved = sum(all(value == 100.0 for value in values) for values in accuracies.values())
        row[f'{label} at 100% greedy at the end'] = f'{solved}/{len(accuracies)}'
    since_launch = run_time.get('since_launch_s')
    row['from launch'] = '-' if since_launch is None else \
        f'{since_launch:.0f} s ({since_launch / 600:.2f}x)'
    row['runner'] = f"{run_time['wall_s']:.0f} s"
    return row


def version_rows(folder: pathlib.Path) -> list:
    """Every summary in ``folder`` as a row, in the order the runs finished."""
    rows = [version_row(path) for path in folder.glob('*summary.json')]
    return sorted(rows, key=lambda row: (row['finished'], row['summary']))


def markdown(rows: list) -> str:
    """The rows as a Markdown table."""
    lines = ['| ' + ' | '.join(COLUMNS) + ' |', '|' + '---|' * len(COLUMNS)]
    lines += ['| ' + ' | '.join(row[column] for column in COLUMNS) + ' |' for row in rows]
    return '\n'.join(lines) + '\n'


def with_table(page: str, table: str) -> str:
    """``page`` with the table after its ``MARKER`` line replaced by ``table``."""
    start = page.find(MARKER)
    if start < 0:
        raise ValueError(f'no line starting {MARKER!r} to put the table after')
    newline = page.find('\n', start)
    if newline < 0:  # the marker is the page's last line
        return page + '\n' + table.rstrip('\n') + '\n'
    begin = newline + 1
    end = page.find('\n\n', begin)
    end = len(page.rstrip('\n')) if end < 0 else end
    return page[:begin] + table.rstrip('\n') + page[end:]


def main(argv=None) -> int:
    """Print the versions table of a folder of job summaries (Markdown, or one JSON list)."""
    parser = argparse.ArgumentParser(prog='hrl_job_versions',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('folder', type=pathlib.Path, help='a folder of *summary.json files')
    parser.add_argument('--markdown', action='store_true', help='a Markdown table (default JSON)')
    parser.add_argument('--update', type=pathlib.Path, metavar='PAGE',
                        help='write the Markdown table into PAGE, after its marker line')
    args = parser.parse_args(argv)
    if not args.folder.is_dir():
        parser.error(f'{args.folder} is not a folder')
    rows = version_rows(args.folder)
    if not rows:
        parser.error(f'{args.folder} holds no *summary.json')
    if args.update is None:
        sys.stdout.write(markdown(rows) if args.markdown else json.dumps(rows, indent=1) + '\n')
        return 0
    try:
        page = with_table(args.update.read_text(encoding='utf-8'), markdown(rows))
    except (OSError, ValueError) as error:
        parser.error(f'{args.update}: {error}')
    args.update.write_text(page, encoding='utf-8')
    print(f'{len(rows)} rows written to {args.update}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

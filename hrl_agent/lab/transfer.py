r"""``hrl_transfer``: forward transfer and retention of the lifelong stages, from run data.

For every agent and seed of an experiment run folder, each new-task stage (4.1.4-4.1.6)
gives the new task's steps to the threshold after the old tasks; a competence file
(``hrl_competence``) gives the same learner's steps on that task alone from scratch, same
seed and hyperparameter set. Their ratio is the forward transfer (below 1: the old tasks
helped). The Continual World forward transfer compares the areas under the two runs' success
curves (the new task's success over its last 100 training episodes against steps, from the
stage's progress records and the competence record's ``success_curve``), each normalised by
a common horizon, the longer run's steps (a curve keeps its last value after it stops at
the threshold): ``(AUC_after - AUC_alone) / (1 - AUC_alone)``, 0 for no transfer, up to 1,
negative when the old tasks hindered. Retention is the old tasks still at or above the
threshold's greedy accuracy at the end of the stage, with the masters each old task kept, and
(``--retrain-master-cycles``, tabular hierarchy) with a master re-trained on the final
sub-policies for each old task, as thesis section 5.3 proposes. Writes ``--out`` (JSON);
``--markdown`` prints the table.

Example::

    hrl_transfer --run runs/experiments/reference \
        --competence results/competence/compact_kitchen.json \
        --out results/transfer/reference.json --markdown
"""

import argparse
import json
import pathlib
import statistics
import sys

from hrl_agent.lab.stages import CURRICULUM, read_progress, read_result, stage_dir, write_json


def normalised_auc(curve, horizon: float) -> float:
    """Area under a success curve over [0, horizon], over ``horizon``.

    The curve is [[steps, rate], ...]: it starts at (0, 0), is linear between its points and
    keeps its last rate after its last point.
    """
    points = [(0, 0.0)] + [(steps, rate) for steps, rate in curve if steps <= horizon]
    if points[-1][0] < horizon:
        points.append((horizon, points[-1][1]))
    area = sum((t1 - t0) * (p0 + p1) / 2 for (t0, p0), (t1, p1) in zip(points, points[1:]))
    return area / horizon


def auc_forward_transfer(after, alone):
    """(AUC after the old tasks, AUC alone, normalised forward transfer); None if unknown."""
    if not after or not alone:
        return None, None, None
    horizon = max(after[-1][0], alone[-1][0])
    with_old, scratch = normalised_auc(after, horizon), normalised_auc(alone, horizon)
    transfer = (with_old - scratch) / (1 - scratch) if scratch < 1 else None
    return with_old, scratch, transfer


def stage_success_curve(folder, task: str) -> list:
    """[[steps, success rate of ``task`` over its last 100 training episodes], ...]."""
    return [[record['steps'], record['success_rate'][task]]
            for record in read_progress(folder) if task in (record.get('success_rate') or {})]


def retained_with_new_masters(run_dir, agent, seed, stage, result, cycles) -> list:
    """[kept, old] at the end of a stage, each old task with a master re-trained on it.

    The stage's final sub-policies stay frozen (tabular hierarchy only).
    """
    from hrl_agent.lab.stages import old_tasks
    from hrl_agent.learn.trainers import build_trainer
    folder = stage_dir(run_dir, agent, seed, stage.name)
    old = list(old_tasks(stage))
    trainer = build_trainer(agent, str(folder / 'train' / 'hparams.yaml'), old,
                            new_task=stage.new_task, seed=seed,
                            init_checkpoint=folder / result['checkpoint'])
    for task in old:
        trainer.retrain_master(task, cycles)
    accuracy = trainer.evaluate(old, episodes=1)['accuracy']
    threshold = trainer.config.success_threshold
    return [sum(accuracy[t] >= threshold - 1e-9 for t in old), len(old)]


def transfer_rows(run_dir, competence: dict, retrain_cycles: int = 0) -> list:
    """One row per (agent, stage, seed) of a lifelong stage."""
    alone = {(r['learner'], r['task'], r['seed']): r['threshold_steps']
             for r in competence['records']}
    alone_curves = {(r['learner'], r['task'], r['seed']): r.get('success_curve')
                    for r in competence['records']}
    profile = json.loads((pathlib.Path(run_dir) / 'profile.json').read_text(encoding='utf-8'))
    rows = []
    for agent in profile['agents']:
        for seed in profile['seeds']:
            for stage in CURRICULUM:
                if not stage.lifelong or stage.name not in profile['stages']:
                    continue
                folder = stage_dir(run_dir, agent, seed, stage.name)
                result = read_result(folder)
                if result is None:
                    continue
                auc_after, auc_alone, auc_transfer = auc_forward_transfer(
                    stage_success_curve(folder, stage.new_task),
                    alone_curves.get((agent, stage.new_task, seed)))
                after = result['steps_to_threshold'] if result['reached_threshold'] else None
                scratch = alone.get((agent, stage.new_task, seed))
                retrained = None
                if retrain_cycles and agent == 'hrl_table':
                    retrained = retained_with_new_masters(run_dir, agent, seed, stage, result,
                                                          retrain_cycles)
                rows.append({
                    'agent': agent, 'stage': stage.name, 'task': stage.new_task, 'seed': seed,
                    'steps_after_old_tasks': after, 'steps_alone': scratch,
                    'ratio': after / scratch if after and scratch else None,
                    'auc_after_old_tasks': auc_after, 'auc_alone': auc_alone,
                    'auc_forward_transfer': auc_transfer,
                    'retention': result['retention'], 'retention_retrained': retrained,
                    'new_task_accuracy': result['accuracy']})
    return rows


def summarize(rows: list) -> list:
    """Per (agent, stage): median ratio over seeds and retention totals."""
    groups = {}
    for row in rows:
        groups.setdefault((row['agent'], row['stage']), []).append(row)
    out = []
    for (agent, stage), group in groups.items():
        ratios = [r['ratio'] for r in group if r['ratio'] is not None]
        transfers = [r['auc_forward_transfer'] for r in group
                     if r['auc_forward_transfer'] is not None]
        kept = sum(r['retention'][0] for r in group if r['retention'])
        old = sum(r['retention'][1] for r in group if r['retention'])
        out.append({'agent': agent, 'stage': stage, 'task': group[0]['task'],
                    'seeds': len(group), 'ratios': ratios,
                    'median_ratio': statistics.median(ratios) if ratios else None,
                    'auc_forward_transfers': transfers,
                    'median_auc_forward_transfer': _median(transfers),
                    'median_steps_after': _median(r['steps_after_old_tasks'] for r in group),
                    'median_steps_alone': _median(r['steps_alone'] for r in group),
                    'retained': [kept, old],
                    'retained_with_new_masters': _sum_pairs(
                        r['retention_retrained'] for r in group)})
    return out


def _sum_pairs(pairs):
    pairs = [p for p in pairs if p is not None]
    return [sum(p[0] for p in pairs), sum(p[1] for p in pairs)] if pairs else None


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def markdown(summary: list) -> str:
    """The summary as a Markdown table."""
    def steps(value):
        return '-' if value is None else f'{value:,.0f}'

    def pair(value):
        return '-' if value is None else f'{value[0]}/{value[1]}'
    lines = ['| agent | stage | new task | seeds | median steps after the old tasks | '
             'median steps alone | steps ratio per seed | normalised-AUC forward transfer per '
             'seed | old tasks retained | the same, masters re-trained |', '|---' * 10 + '|']
    for row in summary:
        ratios = ', '.join(f'{r:.3f}' for r in row['ratios']) or '-'
        transfers = ', '.join(f'{t:.2f}' for t in row.get('auc_forward_transfers') or []) or '-'
        lines.append(f"| {row['agent']} | {row['stage']} | {row['task']} | {row['seeds']} | "
                     f"{steps(row['median_steps_after'])} | {steps(row['median_steps_alone'])} | "
                     f"{ratios} | {transfers} | {pair(row['retained'])} | "
                     f"{pair(row.get('retained_with_new_masters'))} |")
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Compute the rows and the summary; write the JSON (and print the table)."""
    parser = argparse.ArgumentParser(prog='hrl_transfer', description=__doc__.split('\n\n')[0])
    parser.add_argument('--run', required=True, help='experiment run folder')
    parser.add_argument('--competence', required=True, help='hrl_competence JSON file')
    parser.add_argument('--out', required=True)
    parser.add_argument('--retrain-master-cycles', type=int, default=0, metavar='N',
                        help='also count old tasks kept when each gets a master re-trained '
                             'for N cycles on the final sub-policies (hrl_table; 0: no)')
    parser.add_argument('--markdown', action='store_true')
    args = parser.parse_args(argv)
    try:
        competence = json.loads(pathlib.Path(args.competence).read_text(encoding='utf-8'))
        rows = transfer_rows(args.run, competence, args.retrain_master_cycles)
    except (OSError, KeyError, ValueError) as error:  # a missing or foreign file
        print(f'hrl_transfer: cannot read {args.run} / {args.competence}: {error}',
              file=sys.stderr)
        return 2
    data = {'run': str(args.run), 'competence': str(args.competence), 'rows': rows,
            'summary': summarize(rows)}
    write_json(args.out, data)
    if args.markdown:
        print(markdown(data['summary']))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

r"""``hrl_transfer``: forward transfer and retention of the lifelong stages, from run data.

For every agent and seed of an experiment run folder, each new-task stage (4.1.4-4.1.6)
gives the new task's steps to the threshold after the old tasks; a competence file
(``hrl_competence``) gives the same learner's steps on that task alone from scratch, same
seed and hyperparameter set. Their ratio is the forward transfer (below 1: the old tasks
helped). Retention is the old tasks still at or above the threshold's greedy accuracy at
the end of the stage, with the masters each old task kept, and (``--retrain-master-cycles``,
tabular hierarchy) with a master re-trained on the final sub-policies for each old task, as
thesis section 5.3 proposes. Writes ``--out`` (JSON);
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

from hrl_agent.lab.stages import CURRICULUM, read_result, stage_dir, write_json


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
    profile = json.loads((pathlib.Path(run_dir) / 'profile.json').read_text(encoding='utf-8'))
    rows = []
    for agent in profile['agents']:
        for seed in profile['seeds']:
            for stage in CURRICULUM:
                if not stage.lifelong or stage.name not in profile['stages']:
                    continue
                result = read_result(stage_dir(run_dir, agent, seed, stage.name))
                if result is None:
                    continue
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
        kept = sum(r['retention'][0] for r in group if r['retention'])
        old = sum(r['retention'][1] for r in group if r['retention'])
        out.append({'agent': agent, 'stage': stage, 'task': group[0]['task'],
                    'seeds': len(group), 'ratios': ratios,
                    'median_ratio': statistics.median(ratios) if ratios else None,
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
             'median steps alone | steps ratio per seed | old tasks retained | the same, '
             'masters re-trained |', '|---' * 9 + '|']
    for row in summary:
        ratios = ', '.join(f'{r:.3f}' for r in row['ratios']) or '-'
        lines.append(f"| {row['agent']} | {row['stage']} | {row['task']} | {row['seeds']} | "
                     f"{steps(row['median_steps_after'])} | {steps(row['median_steps_alone'])} | "
                     f"{ratios} | {pair(row['retained'])} | "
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

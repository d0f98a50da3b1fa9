r"""Lifelong chains: learn tasks one after another and measure what the old ones keep.

``hrl_lifelong`` trains every (learner, set, seed) on a chain of tasks: the first from
scratch (algorithm 2 for the HRL), each later one as the new task on top of the model the
stage before left (algorithm 3 for the HRL, with its remind block; the flat agent trains on
the old and the new tasks from the loaded model, as in the curriculum). A stage trains until
its new task is at the 75-of-100 threshold and greedy-solved, or ``--max-steps``; then the
greedy policy runs ``--final-episodes`` episodes of every task seen so far: their accuracy,
the retention (old tasks still at >= 75% greedy) and the forgetting (each old task's
accuracy when it was learnt minus now). Records (one per chain) are appended to ``--out``
as they finish, so an interrupted run continues with the chains still missing.

Example::

    hrl_lifelong --learners hrl hrl_table --hparams hrl=hrl_fast \\
        --chain make_pancakes make_soup clean_stove --seeds 0 1 2 \\
        --out results/lifelong/chain.json --markdown
"""

import argparse
import os
import pathlib
import sys
import tempfile
import time

from hrl_agent.lab.competence import check_inputs, DEFAULT_HPARAMS, median_of_all, \
    parse_hparams, reached_counts, read_records, run_jobs, set_on_layout, train_to_competence


def run_chain(learner: str, hparams, chain: tuple, seed: int, layout: str | None,
              max_steps: int, eval_every: int, eval_episodes: int,
              final_episodes: int) -> dict:
    """Train one learner along ``chain``; the record of every stage."""
    import torch

    from hrl_agent.learn.metrics import retention
    from hrl_agent.learn.trainers import build_trainer
    torch.set_num_threads(1)
    config = set_on_layout(learner, hparams, layout)
    record = {'learner': learner, 'hparams': str(hparams), 'chain': list(chain), 'seed': seed,
              'layout': config.env.layout, 'stages': []}
    learnt = {}  # task -> greedy accuracy at the end of the stage that learnt it
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='hrl_lifelong-') as folder:
        previous = None
        for index, task in enumerate(chain):
            old = list(chain[:index])
            if previous is None:
                trainer = build_trainer(learner, config, [task], seed=seed)
            else:
                trainer = build_trainer(learner, config, old, new_task=task, seed=seed,
                                        init_checkpoint=previous)
            stage = {'task': task, 'old_tasks': old}
            stage.update(train_to_competence(trainer, task, max_steps, eval_every,
                                             eval_episodes))
            status = trainer.status()
            accuracy = trainer.evaluate(tasks=chain[:index + 1],
                                        episodes=final_episodes)['accuracy']
            learnt[task] = accuracy[task]
            stage.update(threshold_steps=status['threshold_steps'],
                         threshold_time_s=status['threshold_time_s'], steps=trainer.steps,
                         train_s=trainer.elapsed_s, accuracy=accuracy,
                         retention=list(retention(accuracy, old,
                                                  trainer.config.success_threshold)),
                         forgetting={name: learnt[name] - accuracy[name] for name in old})
            record['stages'].append(stage)
            print(f'[{learner} {hparams} seed{seed}] stage {index + 1}/{len(chain)} {task}: '
                  f"threshold {stage['threshold_steps']}, 100% greedy {stage['greedy_steps']}, "
                  f"old tasks retained {stage['retention'][0]}/{len(old)}", flush=True)
            previous = pathlib.Path(folder) / f'stage-{index}.pt'
            trainer.save(previous)
    record['wall_s'] = time.perf_counter() - started
    return record


def _job(args):
    return run_chain(*args)


def summarize(records: list) -> list:
    """One row per (learner, set, layout, chain, stage): counts and medians over seeds."""
    groups = {}
    for record in records:
        for index, stage in enumerate(record['stages']):
            key = (record['learner'], record['hparams'], record['layout'],
                   tuple(record['chain']), index)
            groups.setdefault(key, []).append(stage)
    rows = []
    for (learner, hparams, layout, chain, index), stages in sorted(groups.items()):
        old = stages[0]['old_tasks']
        rows.append({
            'learner': learner, 'hparams': hparams, 'layout': layout, 'chain': list(chain),
            'stage': index, 'task': stages[0]['task'], 'old_tasks': old,
            'seeds': len(stages), **reached_counts(stages),
            'median_threshold_steps': median_of_all(stages, 'threshold_steps'),
            'median_greedy_steps': median_of_all(stages, 'greedy_steps'),
            'new_task_accuracy': [s['accuracy'][s['task']] for s in stages],
            'retained': [s['retention'][0] for s in stages],
            'min_old_accuracy': [min((s['accuracy'][t] for t in old), default=None)
                                 for s in stages],
        })
    return rows


def markdown(rows: list) -> str:
    """The summary as a Markdown table (per seed lists where seeds differ)."""
    def cell(value, fmt):
        return '-' if value is None else format(value, fmt)

    def each(values, fmt):
        return ' / '.join(cell(v, fmt) for v in values)
    lines = ['| learner | set | stage: new task | threshold: seeds, median steps | 100% '
             'greedy: seeds, median steps | new task greedy | old tasks retained | lowest '
             'old task greedy |', '|---|---|---|---|---|---|---|---|']
    for row in rows:
        lines.append(
            f"| {row['learner']} | {row['hparams']} | {row['stage'] + 1}: {row['task']} | "
            f"{row['threshold_reached']}/{row['seeds']}, "
            f"{cell(row['median_threshold_steps'], ',.0f')} | "
            f"{row['greedy_reached']}/{row['seeds']}, "
            f"{cell(row['median_greedy_steps'], ',.0f')} | "
            f"{each([100 * a for a in row['new_task_accuracy']], '.0f')}% | "
            f"{each(row['retained'], 'd')} of {len(row['old_tasks'])} | "
            f"{each([None if a is None else 100 * a for a in row['min_old_accuracy']], '.0f')}"
            f"{'' if not row['old_tasks'] else '%'} |")
    return '\n'.join(lines)


def parse_args(argv=None):
    """The ``hrl_lifelong`` arguments."""
    parser = argparse.ArgumentParser(prog='hrl_lifelong', description=__doc__.split('\n\n')[0])
    parser.add_argument('--learners', nargs='+', default=['hrl_table'],
                        choices=sorted(DEFAULT_HPARAMS))
    parser.add_argument('--hparams', nargs='*', default=[], metavar='LEARNER=SET[,SET...]',
                        help='hyperparameter set(s) per learner (default: thesis_hrl, '
                             'thesis_dqn, hrl_table, dqn_table)')
    parser.add_argument('--chain', nargs='+', required=True, help='tasks in the order learnt')
    parser.add_argument('--seeds', nargs='+', type=int, default=[0, 1, 2])
    parser.add_argument('--layout', help="house layout (default: each set's own)")
    parser.add_argument('--max-steps', type=float, default=1e5, help='per stage')
    parser.add_argument('--eval-every', type=float, default=2000)
    parser.add_argument('--eval-episodes', type=int, default=5,
                        help='greedy episodes of the new task at each evaluation')
    parser.add_argument('--final-episodes', type=int, default=20,
                        help="greedy episodes of every task seen at each stage's end")
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--out', required=True, help='JSON file of the records (resumed)')
    parser.add_argument('--markdown', action='store_true', help='print the summary table')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    """Run every missing (learner, set, seed) chain and write the records and summary."""
    args = parse_args(argv)
    hparams = parse_hparams(args.hparams, 'hrl_lifelong')
    chain = tuple(args.chain)
    from hrl_agent.learn.config import load_hparams
    try:
        if len(set(chain)) != len(chain):
            raise ValueError(f'the chain repeats a task: {list(chain)}')
        check_inputs(chain, args.learners, hparams, args.layout)
    except (OSError, ValueError) as error:
        print(f'hrl_lifelong: {error}', file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    data = read_records(out)
    done = {(r['learner'], r['hparams'], tuple(r['chain']), r['seed'], r['layout'])
            for r in data['records']}
    jobs = []
    for learner in args.learners:
        for name in hparams[learner]:
            layout = args.layout or load_hparams(name, learner).env.layout
            for seed in args.seeds:
                if (learner, name, chain, seed, layout) not in done:
                    jobs.append((learner, name, chain, seed, args.layout, int(args.max_steps),
                                 int(args.eval_every), args.eval_episodes,
                                 args.final_episodes))
    print(f'hrl_lifelong: {len(jobs)} chains to do, {len(done)} already in {out}', flush=True)
    run_jobs(_job, jobs, out, data, summarize, args.workers, lambda record: (
        f"[{record['learner']} {record['hparams']} seed{record['seed']}] " + ', '.join(
            f"{s['task']}: greedy {s['greedy_steps']}, retained {s['retention'][0]}/"
            f"{s['retention'][1]}" for s in record['stages']) + f" ({record['wall_s']:.0f} s)"))
    if args.markdown:
        print(markdown(summarize(data['records'])))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

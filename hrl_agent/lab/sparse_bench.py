"""The dense and the sparse first layer of a 'one_hot_cell' DQN, timed in one run.

Two measurements on make_pancakes with the ``dqn_fast`` set, each alternating the dense
(``sparse_first_layer: false``) and the sparse path for ``--rounds`` rounds, so that both
share the machine's load: ``training``, environment steps per second and milliseconds per
update over a window of ``--window`` steps once updates run (the two runs' paths part after
the first updates, as the rounding differs, but every update has the same shapes); and
``updates``, ``learner_breakdown``'s pieces of ``--repeats`` updates of two learners that start
from the same trained state and draw the same batches. ``--out`` writes the report as JSON,
with the command that made it.
"""

import argparse
import dataclasses
import json
import os
import sys

import numpy as np
import torch

from hrl_agent.lab.bench import bench_agent, BENCH_TASK, learner_breakdown, machine

HPARAMS = 'dqn_fast'


def variant(sparse: bool) -> str:
    """The name of a path in the report."""
    return 'sparse' if sparse else 'dense'


def trained_learner(steps: int, seed: int):
    """A dense ``dqn_fast`` trainer after ``steps`` steps on make_pancakes."""
    from hrl_agent.learn.config import load_hparams
    from hrl_agent.learn.trainers import build_trainer
    hp = dataclasses.replace(load_hparams(HPARAMS, agent='dqn'),
                             torch_threads=torch.get_num_threads())
    trainer = build_trainer(agent='dqn', hparams=hp, tasks=[BENCH_TASK], seed=seed)
    trainer.run(max_steps=steps)
    return trainer


def update_comparison(trainer, repeats: int, rounds: int, seed: int) -> dict:
    """``learner_breakdown`` of the trainer's learner copied onto each path, alternated."""
    from hrl_agent.learn.dqn import QLearner
    source = trainer.agent.q
    state = source.state_dict()
    times = {variant(False): [], variant(True): []}
    for _ in range(rounds):
        for sparse in (False, True):
            config = dataclasses.replace(source.config, sparse_first_layer=sparse)
            learner = QLearner(config, source.obs_size, source.num_actions,
                               torch.Generator().manual_seed(seed))
            learner.load_state_dict(state)
            times[variant(sparse)].append(learner_breakdown(
                learner, trainer.agent.buffer, config.batch_size, repeats, seed))
    return times


def run(window: int, warm: int, repeats: int, rounds: int, seed: int) -> dict:
    """Both measurements and their sparse / dense ratios (means over the rounds)."""
    training = {variant(False): [], variant(True): []}
    for _ in range(rounds):
        for sparse in (False, True):
            result = bench_agent('dqn', HPARAMS, window_steps=window, seed=seed,
                                 warm_steps=warm, q_changes={'sparse_first_layer': sparse})
            training[variant(sparse)].append({key: result[key] for key in (
                'steps_per_s', 'updates_per_s', 'ms_per_update', 'update_share',
                'window_steps', 'window_s', 'cpu_share')})
    updates = update_comparison(trained_learner(warm + window, seed), repeats, rounds, seed)

    def mean(runs, key):
        return float(np.mean([r[key] for r in runs]))

    ratios = {
        'training_steps_per_s': mean(training['sparse'], 'steps_per_s') /
        mean(training['dense'], 'steps_per_s'),
        'training_ms_per_update': mean(training['sparse'], 'ms_per_update') /
        mean(training['dense'], 'ms_per_update')}
    for piece in ('update', 'target', 'forward', 'backward', 'act'):
        ratios[f'updates_{piece}_ms'] = mean(updates['sparse'], piece) / \
            mean(updates['dense'], piece)
    return {'training': training, 'updates': updates, 'sparse_over_dense': ratios}


def main(argv=None) -> int:
    """Entry point: ``python -m hrl_agent.lab.sparse_bench``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(prog='python -m hrl_agent.lab.sparse_bench',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--window', type=int, default=3000,
                        help='training steps measured per run (default 3000)')
    parser.add_argument('--warm', type=int, default=1500,
                        help='training steps before the window: the first updates run after '
                             'the first episode (default 1500)')
    parser.add_argument('--repeats', type=int, default=500,
                        help='updates per breakdown (default 500)')
    parser.add_argument('--rounds', type=int, default=2,
                        help='dense, sparse alternations of each measurement (default 2)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--torch-threads', type=int, default=1,
                        help="torch threads (default 1, dqn_fast's torch_threads)")
    parser.add_argument('--out', metavar='PATH', help='write the report as JSON here')
    args = parser.parse_args(argv)
    for name in ('window', 'warm', 'repeats', 'rounds', 'torch_threads'):
        if getattr(args, name) < 1:
            parser.error(f'--{name.replace("_", "-")} must be at least 1')
    torch.set_num_threads(args.torch_threads)
    report = {'command': ' '.join(['python -m hrl_agent.lab.sparse_bench', *argv]),
              'hparams': HPARAMS, 'task': BENCH_TASK, 'seed': args.seed,
              'torch_threads': args.torch_threads, 'machine': machine()}
    report.update(run(args.window, args.warm, args.repeats, args.rounds, args.seed))
    report['load_after'] = list(os.getloadavg())
    print(json.dumps(report['sparse_over_dense'], indent=2))
    if args.out:
        with open(args.out, 'w') as handle:
            json.dump(report, handle, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())

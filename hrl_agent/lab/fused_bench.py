"""The update block of a lifelong hierarchy step, serial and fused (``fuse_updates``), timed.

A hierarchy trained for ``--warm`` steps on two tasks (``--hparams``, default the main job's
``hrl_fast_remind_paths``, its ``fuse_updates`` off) is saved; each measurement loads it
afresh and runs ``--blocks`` blocks of the updates one step of algorithm 3 runs with the
set's per-step counts: the new task's master, every sub-policy on the new task, then each
remind (every sub-policy on the old task), with the same drawn minibatches for both paths.
The serial and the fused runner alternate for ``--rounds`` rounds, so that both share the
machine's load; the report gives milliseconds per block and whether both paths ended with the
same weights, bit for bit. ``--out`` writes the report as JSON, with the command that made it.
"""

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import tempfile
import time

import numpy as np
import torch

from hrl_agent.lab.bench import machine

TASKS = ('make_soup', 'make_tea')  # the first the block's new task, the second its old one


def trained_checkpoint(hparams, folder, warm: int, seed: int) -> str:
    """A ``warm``-step run of ``hparams`` on both tasks, saved in ``folder``."""
    from hrl_agent.learn.trainers import build_trainer
    trainer = build_trainer('hrl', hparams, list(TASKS), seed=seed, out_dir=folder)
    trainer.run(max_steps=warm)
    trainer.save()
    return folder


def step_blocks(trainer, blocks: int, seed: int) -> list:
    """``blocks`` job lists of one algorithm-3 step (no path margins: serial either way)."""
    cfg = trainer.config
    agent = trainer.agent
    new, old = (trainer.world.recipes.task(name).id for name in TASKS)
    rng = np.random.default_rng(seed)
    result = []
    for _ in range(blocks):
        jobs = agent.master_jobs(new, cfg.master_updates_per_step, rng)
        for _ in range(cfg.subpolicy_updates_per_step):
            jobs += agent.every_subpolicy_jobs(new, rng)
        for _ in range(cfg.remind_updates_per_step):
            jobs += agent.remind_jobs(old, rng) or []
        result.append(jobs)
    return result


def weights_digest(trainer) -> str:
    """SHA-256 over every sub-policy's and master's online and target weights."""
    digest = hashlib.sha256()
    learners = list(trainer.agent.subpolicies) + [
        trainer.agent.masters[t] for t in sorted(trainer.agent.masters)]
    for learner in learners:
        for net in (learner.online, learner.target):
            for param in net.parameters():
                digest.update(param.detach().numpy().tobytes())
    return digest.hexdigest()


def measure(hparams, folder, fuse: bool, blocks: int, seed: int) -> dict:
    """Milliseconds per block, and the weights' digest after the blocks, on one path."""
    from hrl_agent.learn.dqn import UpdateRunner
    from hrl_agent.learn.trainers import build_trainer
    config = dataclasses.replace(hparams, fuse_updates=fuse)
    trainer = build_trainer('hrl', config, list(TASKS), seed=seed, init_checkpoint=folder)
    runner = UpdateRunner(1, config.flush_denormal, fuse)
    work = step_blocks(trainer, blocks, seed)
    runner.run(work[0])  # the first fused call moves the parameters into their stacks
    start = time.perf_counter()
    for jobs in work[1:]:
        runner.run(jobs)
    seconds = time.perf_counter() - start
    return {'ms_per_block': 1000 * seconds / (blocks - 1), 'updates_per_block': len(work[1]),
            'weights': weights_digest(trainer)}


def run(hparams_name: str, warm: int, blocks: int, rounds: int, seed: int) -> dict:
    """Both paths, alternated, and the fused / serial ratio of the mean block time."""
    from hrl_agent.learn.config import load_hparams
    hparams = dataclasses.replace(load_hparams(hparams_name, 'hrl'), fuse_updates=False,
                                  torch_threads=torch.get_num_threads())
    with tempfile.TemporaryDirectory() as folder:
        trained_checkpoint(hparams, folder, warm, seed)
        paths = {'serial': [], 'fused': []}
        for _ in range(rounds):
            for name, fuse in (('serial', False), ('fused', True)):
                paths[name].append(measure(hparams, folder, fuse, blocks, seed))
    mean = {name: float(np.mean([m['ms_per_block'] for m in runs]))
            for name, runs in paths.items()}
    digests = {m['weights'] for runs in paths.values() for m in runs}
    return {'paths': paths, 'mean_ms_per_block': mean,
            'fused_over_serial': mean['fused'] / mean['serial'],
            'same_weights': len(digests) == 1}


def main(argv=None) -> int:
    """Entry point: ``python -m hrl_agent.lab.fused_bench``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(prog='python -m hrl_agent.lab.fused_bench',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--hparams', default='hrl_fast_remind_paths',
                        help='an HRL set with sub-policies the fused pass covers (default '
                             'hrl_fast_remind_paths)')
    parser.add_argument('--warm', type=int, default=3000,
                        help='training steps before the measurement (default 3000)')
    parser.add_argument('--blocks', type=int, default=500,
                        help='update blocks per measurement (default 500)')
    parser.add_argument('--rounds', type=int, default=3,
                        help='serial, fused alternations (default 3)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--torch-threads', type=int, default=1,
                        help="torch threads (default 1, the sets' torch_threads)")
    parser.add_argument('--out', metavar='PATH', help='write the report as JSON here')
    args = parser.parse_args(argv)
    for name in ('warm', 'rounds', 'torch_threads'):
        if getattr(args, name) < 1:
            parser.error(f'--{name.replace("_", "-")} must be at least 1')
    if args.blocks < 2:
        parser.error('--blocks must be at least 2 (the first is not timed)')
    torch.set_num_threads(args.torch_threads)
    report = {'command': ' '.join(['python -m hrl_agent.lab.fused_bench', *argv]),
              'hparams': args.hparams, 'tasks': list(TASKS), 'seed': args.seed,
              'torch_threads': args.torch_threads, 'machine': machine(),
              'load_before': list(os.getloadavg())}
    report.update(run(args.hparams, args.warm, args.blocks, args.rounds, args.seed))
    report['load_after'] = list(os.getloadavg())
    print(json.dumps({key: report[key] for key in (
        'mean_ms_per_block', 'fused_over_serial', 'same_weights')}, indent=2))
    if args.out:
        with open(args.out, 'w') as handle:
            json.dump(report, handle, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())

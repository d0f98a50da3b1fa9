"""Parallel update blocks: the same weights as one thread, each learner's updates in order."""

import dataclasses
import threading
import time

import numpy as np
import pytest
import torch

from hrl_agent.learn.config import load_hparams
from hrl_agent.learn.dqn import QLearner, UpdateRunner
from hrl_agent.learn.replay import ReplayBuffer
from hrl_agent.learn.trainers import build_trainer

pytestmark = pytest.mark.timeout(240)


def smoke(**changes):
    """The smoke HRL set, 4 cycles, with ``changes``."""
    return dataclasses.replace(load_hparams('smoke', 'hrl'), **{'cycles': 4, **changes})


def weights(trainer) -> list:
    """Every network parameter (online and target) of the trainer, in a fixed order."""
    learners = list(trainer.agent.subpolicies) + [
        trainer.agent.masters[t] for t in sorted(trainer.agent.masters)]
    return [p.detach().clone() for learner in learners
            for net in (learner.online, learner.target) for p in net.parameters()]


def assert_same(first, second):
    assert len(first) == len(second)
    for a, b in zip(first, second):
        assert torch.equal(a, b)


@pytest.fixture(scope='module')
def serial_and_parallel(world):
    results = {}
    for parallel in (False, True):
        trainer = build_trainer('hrl', smoke(parallel_updates=parallel),
                                ['make_tea', 'make_pancakes'], world=world, seed=5)
        trainer.run()
        results[parallel] = trainer
    return results


def test_parallel_cycles_give_the_serial_weights(serial_and_parallel):
    serial, parallel = serial_and_parallel[False], serial_and_parallel[True]
    assert serial._updates.threads == 1
    assert_same(weights(serial), weights(parallel))
    # the RNG after the blocks is where the serial run left it: collection saw the same draws
    assert serial.rng.bit_generator.state == parallel.rng.bit_generator.state
    assert serial.steps == parallel.steps


@pytest.fixture
def one_torch_thread():
    """One torch thread, as the trainers of these tests use (torch_threads: 1)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_runner_keeps_each_learners_order_and_uses_threads(one_torch_thread):
    buffer = ReplayBuffer(64, 29)
    rng = np.random.default_rng(0)
    for i in range(64):
        buffer.add(rng.integers(0, 9, 29), i % 3, float(i % 5), rng.integers(0, 9, 29),
                   i % 7 == 0)
    # thesis-sized networks: large enough for torch's kernels to use its thread setting,
    # which a new thread does not inherit
    config = load_hparams('thesis_hrl', 'hrl').subpolicy

    def learners():
        return [QLearner(config, 29, 3, torch.Generator().manual_seed(s)) for s in range(3)]

    jobs_rng = np.random.default_rng(1)
    plan = [(i % 3, jobs_rng.integers(0, 64, 8)) for i in range(60)]
    results = {}
    for threads in (1, 2):
        nets = learners()
        seen, active = [], set()
        lock = threading.Lock()
        originals = [net.update for net in nets]

        def tracking(index):
            def update(batch):
                with lock:
                    assert index not in active  # never two updates of one learner at once
                    active.add(index)
                    seen.append((index, threading.get_ident()))
                try:
                    return originals[index](batch)
                finally:
                    with lock:
                        active.discard(index)
            return update

        for index, net in enumerate(nets):
            net.update = tracking(index)
        losses = UpdateRunner(threads).run(
            [(nets[k], buffer, indices, k == 0) for k, indices in plan])
        results[threads] = (losses, [p.detach().clone() for net in nets
                                     for p in net.online.parameters()], seen)
    assert results[1][0] == results[2][0]  # every job's loss, in job order
    assert_same(results[1][1], results[2][1])
    assert len({ident for _, ident in results[1][2]}) == 1
    assert len({ident for _, ident in results[2][2]}) == 2


def test_remind_block_parallel_equals_serial(world, tmp_path):
    stage = tmp_path / 'stage.pt'
    first = build_trainer('hrl', smoke(cycles=6), ['make_tea', 'clean_stove'], world=world)
    first.run()
    first.save(stage)
    results = []
    for parallel in (False, True):
        trainer = build_trainer('hrl', smoke(cycles=2, parallel_updates=parallel),
                                ['make_tea', 'clean_stove'], new_task='make_pancakes',
                                init_checkpoint=stage, world=world, seed=1)
        progress = []
        trainer.run(on_progress=progress.append)
        assert 'remind' in progress[0]
        results.append((weights(trainer), progress[0]['remind']))
    assert_same(results[0][0], results[1][0])
    assert results[0][1] == results[1][1]


def test_resume_after_kill_is_bit_identical(world, tmp_path, serial_and_parallel):
    # 2 cycles with threads, "killed" (the trainer dropped), resumed for 2 more on one
    # thread: the weights of the uninterrupted 4-cycle runs
    killed = build_trainer('hrl', smoke(cycles=2), ['make_tea', 'make_pancakes'], world=world,
                           seed=5, out_dir=tmp_path)
    killed.run()
    del killed
    resumed = build_trainer('hrl', smoke(parallel_updates=False), ['make_tea', 'make_pancakes'],
                            world=world, seed=5, out_dir=tmp_path, resume=True)
    assert resumed.resumed and resumed.cycle == 2
    resumed.run()
    assert_same(weights(resumed), weights(serial_and_parallel[True]))


class _SubnormalProbe:
    """A stand-in learner whose 'loss' is a subnormal float times one, computed in-thread."""

    def __init__(self, threads: set):
        self.threads = threads

    def update(self, batch):
        self.threads.add(threading.get_ident())
        time.sleep(0.002)  # long enough for the second worker to take the other lane
        return float(torch.full((1,), 1e-39) * 1.0)


@pytest.mark.parametrize('flush', [False, True])
def test_flush_denormal_reaches_every_update_thread(flush):
    buffer = ReplayBuffer(4, 2)
    buffer.add(np.zeros(2), 0, 0.0, np.zeros(2), False)
    threads = set()
    probes = [_SubnormalProbe(threads), _SubnormalProbe(threads)]
    try:
        losses = UpdateRunner(2, flush_denormal=flush).run(
            [(probes[i % 2], buffer, np.array([0]), False) for i in range(40)])
    finally:
        torch.set_flush_denormal(False)
    assert len(threads) == 2
    assert all((loss == 0.0) == flush for loss in losses)


@pytest.mark.slow
def test_thesis_sized_cycles_parallel_equal_serial(world):
    results = []
    for parallel in (False, True):
        config = dataclasses.replace(load_hparams('thesis_hrl', 'hrl'), cycles=2,
                                     torch_threads=1, parallel_updates=parallel)
        trainer = build_trainer('hrl', config, ['make_pancakes'], world=world, seed=3)
        trainer.run()
        results.append(weights(trainer))
    assert_same(*results)

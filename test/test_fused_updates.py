"""Fused sub-policy updates: one batched pass, bit for bit each learner's own update."""

import dataclasses

from config_helpers import changed_set
import numpy as np
import pytest
from test_hrl_fast import planned_path
import torch

from hrl_agent.learn import checkpoint, fused
from hrl_agent.learn.config import HRLConfig, load_hparams
from hrl_agent.learn.dqn import PathMargin, QLearner, UpdateRunner
from hrl_agent.learn.replay import ReplayBuffer
from hrl_agent.learn.trainers import build_trainer

torch.set_num_threads(1)  # the sets' torch_threads: the kernels the bit-for-bit claim is about

OBS_SIZE = 29
NUM_ACTIONS = 29


def random_rows(rng, count) -> np.ndarray:
    """uint8 observations: a cell of the 20 x 20 grid, then 0/1 flags and task bits."""
    rows = rng.integers(0, 2, (count, OBS_SIZE)).astype(np.uint8)
    rows[:, :2] = rng.integers(0, 20, (count, 2))
    return rows


def filled_buffer(rng, size=300, bounds=True) -> ReplayBuffer:
    buffer = ReplayBuffer(size, OBS_SIZE)
    obs, next_obs = random_rows(rng, size), random_rows(rng, size)
    next_obs[::7] = obs[::7]  # some self-loops
    for i in range(size):
        buffer.add(obs[i], int(rng.integers(NUM_ACTIONS)), float(rng.choice([-0.1, 0.0, 1.0])),
                   next_obs[i], bool(rng.random() < 0.1),
                   bound=float(rng.normal()) if bounds and rng.random() < 0.5 else -np.inf)
    return buffer


def learners(config, count, shared, buffer) -> list:
    """``count`` learners seeded 0, 1, ..., their tables marked from ``buffer``."""
    made = [QLearner(config, OBS_SIZE, NUM_ACTIONS, torch.Generator().manual_seed(k))
            for k in range(count)]
    if shared:
        for learner in made[1:]:
            learner.counts = made[0].counts
    for learner in made:  # tried actions and costly no-ops from the buffer's own steps
        for i in range(0, len(buffer), 2):
            learner.mark(buffer.obs[i], int(buffer.action[i]), float(buffer.reward[i]),
                         buffer.next_obs[i])
    return made


def subpolicy_config(**changes):
    config = load_hparams('hrl_fast_remind_paths', 'hrl').subpolicy
    return dataclasses.replace(config, target_update=3, **changes)  # syncs between updates


def assert_same_learner(a: QLearner, b: QLearner):
    assert a.updates == b.updates
    for net in ('online', 'target'):
        for (name, x), y in zip(getattr(a, net).state_dict().items(),
                                getattr(b, net).state_dict().values()):
            assert torch.equal(x, y), (net, name)
    for x, y in zip(a.optimizer.state.values(), b.optimizer.state.values()):
        for key in ('exp_avg', 'exp_avg_sq', 'step'):
            assert torch.equal(x[key], y[key]), key


@pytest.mark.parametrize('loss, shared, bounds', [
    ('mse', True, True), ('huber', True, False), ('mse', False, True)])
def test_fused_updates_are_each_learners_own_updates_bit_for_bit(loss, shared, bounds):
    rng = np.random.default_rng(0)
    buffer = filled_buffer(rng, bounds=bounds)
    config = subpolicy_config(loss=loss)
    together, alone = (learners(config, 3, shared, buffer) for _ in range(2))
    if shared:
        assert all(learner.counts is alone[0].counts for learner in alone)
    for _ in range(7):
        batches = [buffer.gather(rng.integers(0, len(buffer), config.batch_size))
                   for _ in together]
        fused_losses = fused.fused_update(together, batches)
        assert fused_losses == [learner.update(batch) for learner, batch in zip(alone, batches)]
    for a, b in zip(together, alone):
        assert_same_learner(a, b)


def test_only_learners_whose_update_the_fused_pass_computes_are_fusable():
    config = subpolicy_config()
    assert fused.fusable(QLearner(config, OBS_SIZE, NUM_ACTIONS, torch.Generator()))
    for changes in ({'double_q': True}, {'sparse_first_layer': False},
                    {'count_optimism': False, 'mask_self_loops': False, 'mask_untried': False}):
        learner = QLearner(dataclasses.replace(config, **changes), OBS_SIZE, NUM_ACTIONS,
                           torch.Generator())
        assert not fused.fusable(learner), changes
    with_prior = QLearner(config, OBS_SIZE, 3, torch.Generator())
    with_prior.prior = lambda rows: np.zeros((len(rows), 3))
    assert not fused.fusable(with_prior)


def test_the_fused_runner_keeps_every_jobs_loss_and_each_learners_order():
    """Sub-policy lanes fused around a master lane that reads them, margins left serial."""
    rng = np.random.default_rng(1)
    buffer = filled_buffer(rng)
    config = subpolicy_config()

    def jobs_for(subs, master):
        draw = np.random.default_rng(2)
        batch = config.batch_size
        jobs = [(master, buffer, draw.integers(0, len(buffer), batch), False)]
        for _ in range(3):
            jobs += [(sub, buffer, draw.integers(0, len(buffer), batch), False) for sub in subs]
            jobs.append((subs[1], buffer, np.arange(10), PathMargin(1.0)))
        jobs.append((subs[2], buffer, draw.integers(0, len(buffer), 16), False))  # odd size
        return jobs + [(master, buffer, np.arange(5), PathMargin(1.0))]

    runs = []
    for fuse in (False, True):
        subs = learners(config, 3, True, buffer)
        master = QLearner(config, OBS_SIZE, NUM_ACTIONS, torch.Generator().manual_seed(9))
        master.counts = subs[0].counts
        master.prior = lambda rows, subs=subs: np.stack(
            [sub.values_rows(rows) for sub in subs]).sum(axis=0)
        losses = UpdateRunner(1, fuse=fuse).run(jobs_for(subs, master))
        runs.append((losses, subs + [master]))
    (serial_losses, serial), (fused_losses, fused_learners) = runs
    assert fused_losses == serial_losses
    for a, b in zip(fused_learners, serial):
        assert_same_learner(a, b)


def fast_lifelong(fuse: bool) -> dict:
    small = {'collect_steps': 100, 'master_updates': 5, 'subpolicy_updates': 5,
             'env': {'max_episode_steps': 100},
             'subpolicy': {'hidden_sizes': [32, 32], 'buffer_size': 5000},
             'master': {'hidden_sizes': [16, 16], 'buffer_size': 2000}}
    return changed_set('hrl_fast_remind_paths', 'hrl', small, fuse_updates=fuse)


def test_a_fused_lifelong_stage_trains_the_serial_weights(tmp_path):
    first = build_trainer('hrl', fast_lifelong(False), ['make_soup'], seed=1,
                          out_dir=tmp_path / 'first')
    first.run(max_steps=400)
    saved = {}
    for fuse in (False, True):
        trainer = build_trainer('hrl', fast_lifelong(fuse), ['make_soup'], new_task='make_tea',
                                seed=1, init_checkpoint=tmp_path / 'first',
                                out_dir=tmp_path / str(fuse))
        assert trainer._updates.fuse is fuse
        soup = trainer.old_tasks[0]
        trainer.old_paths[soup.id] = planned_path(trainer, soup)  # margin jobs every step
        trainer.run(max_steps=300)
        saved[fuse] = checkpoint.load(trainer.save(tmp_path / f'{fuse}.pt'))
        saved[fuse]['rng'] = trainer.rng.bit_generator.state
    serial, fused_run = saved[False], saved[True]
    assert serial['steps'] == fused_run['steps'] and serial['rng'] == fused_run['rng']
    nets = [(a, b) for x, y in zip(serial['subpolicies'], fused_run['subpolicies'])
            for a, b in ((x['online'], y['online']), (x['target'], y['target']))]
    nets += [(serial['masters'][t]['online'], fused_run['masters'][t]['online'])
             for t in serial['masters']]
    for a, b in nets:
        for name, tensor in a.items():
            assert torch.equal(tensor, b[name]), name


def test_fused_updates_need_the_serial_runner():
    with pytest.raises(ValueError, match='fuse_updates'):
        HRLConfig(fuse_updates=True, parallel_updates=True, master_init='random')


def test_a_fused_run_resumes_bit_identically(tmp_path):
    """A resume loads into fresh parameters, which the first fused call stacks again."""
    config = fast_lifelong(True)
    whole = build_trainer('hrl', config, ['make_tea'], seed=2, out_dir=tmp_path / 'w')
    whole.run(max_steps=600)
    part = build_trainer('hrl', config, ['make_tea'], seed=2, out_dir=tmp_path / 'p')
    part.run(max_steps=300)
    part.save()
    resumed = build_trainer('hrl', config, ['make_tea'], seed=2, out_dir=tmp_path / 'p',
                            resume=True)
    assert all(learner.fused_stack is None for learner in resumed.agent.subpolicies)
    resumed.run(max_steps=600)
    assert resumed.agent.subpolicies[0].fused_stack is not None
    a = checkpoint.load(whole.save(tmp_path / 'a.pt'))
    b = checkpoint.load(resumed.save(tmp_path / 'b.pt'))
    assert a['steps'] == b['steps']
    for sub_a, sub_b in zip(a['subpolicies'], b['subpolicies']):
        for net in ('online', 'target'):
            for name, tensor in sub_a[net].items():
                assert torch.equal(tensor, sub_b[net][name]), (net, name)

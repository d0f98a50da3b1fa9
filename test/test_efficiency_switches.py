"""The neural learners' efficiency switches: what each does to the target, acting, storing."""

import dataclasses

import numpy as np
import pytest
import torch

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import load_hparams, QLearnerConfig
from hrl_agent.learn.dqn import QLearner
from hrl_agent.learn.replay import Batch
from hrl_agent.learn.trainers import build_trainer

torch.set_num_threads(1)
BASE = QLearnerConfig(hidden_sizes=(16,), learning_rate=1e-2, gamma=0.5, batch_size=4,
                      target_update=3, buffer_size=50, learning_starts=8)


def learner(**switches):
    return QLearner(dataclasses.replace(BASE, **switches), 4, 3,
                    torch.Generator().manual_seed(0))


def batch(bound=None):
    obs = np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1], [1, 1, 0, 0]], np.uint8)
    return Batch(obs, np.array([0, 1, 2, 0], np.uint8), np.zeros(4, np.uint8),
                 np.array([1.0, -1.0, 0.5, 2.0], np.float32), obs[::-1].copy(),
                 np.zeros(4, np.bool_), bound)


def target_values(q, next_obs):
    with torch.no_grad():
        return q.target(torch.from_numpy(next_obs).float()).numpy()


def test_untried_next_actions_are_worth_the_untried_value():
    q = learner(count_optimism=True, untried_value=7.0)
    data = batch()
    target = q.td_target(data).numpy()
    np.testing.assert_allclose(target, data.reward + 0.5 * 7.0)  # nothing tried yet
    for action in range(3):
        q.mark_tried(data.next_obs[0], action)  # first row: every action tried
    expected = data.reward[0] + 0.5 * target_values(q, data.next_obs)[0].max()
    assert q.td_target(data).numpy()[0] == pytest.approx(expected)


def test_double_q_values_the_online_choice_with_the_target():
    q = learner(double_q=True)
    with torch.no_grad():  # make the two networks differ
        for p in q.online.parameters():
            p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(1)))
    data = batch()
    with torch.no_grad():
        choice = q.online(torch.from_numpy(data.next_obs).float()).numpy().argmax(1)
    expected = data.reward + 0.5 * target_values(q, data.next_obs)[np.arange(4), choice]
    np.testing.assert_allclose(q.td_target(data).numpy(), expected, rtol=1e-6)


def test_return_bound_is_a_floor_of_the_target():
    q = learner(return_bound=True)
    bound = np.array([100.0, -np.inf, -50.0, 100.0], np.float32)
    plain = learner().td_target(batch()).numpy()
    np.testing.assert_allclose(q.td_target(batch(bound)).numpy(), np.maximum(plain, bound))


def test_optimistic_acting_tries_every_action_first():
    q = learner(count_optimism=True, untried_value=1e6)
    obs = np.array([1, 0, 0, 1], np.uint8)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(3):
        action = q.optimistic_greedy(obs, torch.from_numpy(obs).float().unsqueeze(0), rng)
        seen.add(action)
        q.mark_tried(obs, action)
    assert seen == {0, 1, 2}


def efficient_dqn(**switches):
    config = load_hparams('quick', 'dqn')
    return dataclasses.replace(config, relabel=True, novelty_bonus=True,
                               q=dataclasses.replace(config.q, count_optimism=True,
                                                     return_bound=True, double_q=True,
                                                     untried_value=0.0, eps_start=0.0,
                                                     eps_end=0.0, learning_starts=64),
                               **switches)


def test_relabelled_episode_stores_every_task_with_its_return():
    trainer = build_trainer('dqn', efficient_dqn(), ['clean_stove', 'make_soup'], seed=0)
    trainer.run(max_steps=3000)
    buffer = trainer.agent.buffer
    assert buffer.added > trainer.steps  # copies for the other task
    size = len(buffer)
    known = np.isfinite(buffer.bound[:size])
    ended = buffer.terminated[:size]
    # every stored goal step has a known return equal to its reward (+100 and the step's)
    np.testing.assert_allclose(buffer.bound[:size][ended], buffer.reward[:size][ended])
    assert known.sum() >= ended.sum()
    assert len(trainer.novelty) > 0


def test_switched_on_dqn_resumes_bit_identically(tmp_path):
    config = efficient_dqn()
    whole = build_trainer('dqn', config, ['clean_stove'], seed=2, out_dir=tmp_path / 'w')
    whole.run(max_steps=2500)
    part = build_trainer('dqn', config, ['clean_stove'], seed=2, out_dir=tmp_path / 'p')
    part.run(max_steps=1200)
    part.save()
    resumed = build_trainer('dqn', config, ['clean_stove'], seed=2, out_dir=tmp_path / 'p',
                            resume=True)
    resumed.run(max_steps=2500)
    a = checkpoint.load(whole.save(tmp_path / 'a.pt'))
    b = checkpoint.load(resumed.save(tmp_path / 'b.pt'))
    assert a['steps'] == b['steps']
    for name, tensor in a['q']['online'].items():
        assert torch.equal(tensor, b['q']['online'][name]), name
    assert torch.equal(a['novelty']['values'], b['novelty']['values'])


def test_episode_bounds_cut_the_loops_an_episode_wandered_through():
    from hrl_agent.learn.dqn_trainer import episode_bounds
    # 0 -> 1 -> 0 (a loop) -> 1 -> 2 (goal): from 0 the episode shows a 2-step way
    rows = [(0, 0, -1.0, 1, False), (1, 1, -1.0, 0, False), (0, 0, -1.0, 1, False),
            (1, 2, 10.0, 2, True)]
    bounds = episode_bounds(rows, 0.5)
    assert bounds[3] == 10.0
    assert bounds[0] == bounds[2] == pytest.approx(-1.0 + 0.5 * 10.0)
    assert bounds[1] == pytest.approx(-1.0 + 0.5 * (-1.0 + 0.5 * 10.0))
    assert episode_bounds(rows[:3], 0.5) == [-np.inf] * 3  # no goal: nothing known


def test_known_return_share_fills_the_batch_from_successful_episodes():
    config = efficient_dqn()
    config = dataclasses.replace(config, q=dataclasses.replace(config.q, known_return_share=1.0))
    trainer = build_trainer('dqn', config, ['clean_stove'], seed=0)
    trainer.run(max_steps=3000)
    buffer = trainer.agent.buffer
    assert np.isfinite(buffer.bound[:len(buffer)]).any()
    seen = []
    trainer.agent.q.update = lambda batch: seen.append(batch) or 0.0
    trainer.agent.update(np.random.default_rng(0))
    assert np.isfinite(seen[0].bound).all()


def test_table_behaviour_collects_and_the_network_learns_from_it(tmp_path):
    config = dataclasses.replace(efficient_dqn(), novelty_bonus=False, table_behaviour=True,
                                 relabel=False)
    trainer = build_trainer('dqn', config, ['make_pancakes'], seed=0, out_dir=tmp_path)
    status = trainer.run(max_steps=30000, stop_at_threshold=True)
    assert status['threshold_reached']  # the table's behaviour, as dqn_table's
    assert trainer.agent.q.updates > 0 and len(trainer.agent.buffer) == trainer.steps
    state = checkpoint.load(trainer.save())
    assert len(state['novelty']['values']) == len(trainer.novelty)

"""Vectorised collection of the flat DQN: environments in lockstep, one forward pass a step."""

import dataclasses

from config_helpers import changed_set
import numpy as np
import pytest
import torch

from hrl_agent.learn.config import load_hparams, QLearnerConfig
from hrl_agent.learn.dqn import DQNAgent
from hrl_agent.learn.trainers import build_trainer

torch.set_num_threads(1)
TASKS = ['make_tea', 'clean_stove']
# dqn_main's switches, small: 4 environments, a fractional replay ratio, random starts
SMALL = {'episodes': 12, 'num_envs': 4, 'updates_per_step': 1, 'update_every': 2,
         'tried_at_step': True,
         'q': {'hidden_sizes': [16], 'batch_size': 8, 'learning_starts': 16,
               'buffer_size': 500, 'target_update': 10},
         'env': {'max_episode_steps': 40, 'random_start': True},
         'checkpoint': {'save_every': 1, 'full_replay_every': 2}}


def small(**changes):
    return changed_set('dqn_main', 'dqn', base=SMALL, **changes)


def weights(trainer):
    learner = trainer.agent.q
    return [p.detach().clone() for net in (learner.online, learner.target)
            for p in net.parameters()]


def same(a, b):
    return len(a) == len(b) and all(torch.equal(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize('value', [0, -1])
def test_num_envs_below_one_is_refused_naming_the_key(value):
    with pytest.raises(ValueError, match='num_envs'):
        load_hparams(changed_set('dqn_main', 'dqn', num_envs=value), 'dqn')
    with pytest.raises(ValueError, match='update_every'):
        load_hparams(changed_set('dqn_main', 'dqn', update_every=value), 'dqn')


def test_num_envs_with_a_step_by_step_explorer_is_refused():
    with pytest.raises(ValueError, match='num_envs'):
        load_hparams(changed_set('dqn_main', 'dqn', num_envs=2, novelty_bonus=True), 'dqn')


def test_store_at_step_needs_unique_replay():
    with pytest.raises(ValueError, match='store_at_step'):
        load_hparams(changed_set('dqn_main', 'dqn', store_at_step=True,
                                 q={'unique_replay': False}), 'dqn')


def stored(trainer):
    """(observation, action) bytes -> (reward, next observation, terminated, bound)."""
    buffer = trainer.agent.buffer
    return {buffer.obs[i].tobytes() + bytes([int(buffer.action[i])]): (
        float(buffer.reward[i]), buffer.next_obs[i].tobytes(), bool(buffer.terminated[i]),
        float(buffer.bound[i])) for i in range(len(buffer))}


@pytest.mark.parametrize('num_envs, length', [(1, 200), (4, 150)])  # one episode solved
def test_store_at_step_ends_with_the_episode_end_store(world, num_envs, length):
    """Stored at the step, then raised at the episode's end: the same entries and bounds.

    Without updates and with the tried flags kept at step time, the runs act alike.
    """
    runs = []
    for store in (False, True):
        config = small(num_envs=num_envs, updates_per_step=0, store_at_step=store,
                       episodes=8, env={'max_episode_steps': length},
                       q={'buffer_size': 5000})
        trainer = build_trainer('dqn', config, TASKS, world=world, seed=3)
        trainer.run()
        runs.append(trainer)
    assert runs[0].steps == runs[1].steps
    assert stored(runs[0]) == stored(runs[1])
    assert any(np.isfinite(runs[1].agent.buffer.bound[:len(runs[1].agent.buffer)]))


def test_vectorised_set_is_dqn_main_with_lockstep_environments():
    main = load_hparams('dqn_main', 'dqn')
    vec = load_hparams('dqn_main_vec', 'dqn')
    assert main.num_envs == 1 and main.update_every == 1 and not main.tried_at_step
    assert vec.num_envs > 1
    assert dataclasses.replace(vec, num_envs=1, updates_per_step=main.updates_per_step,
                               update_every=1, tried_at_step=False,
                               store_at_step=False) == main


def trained_agent(**switches):
    """A small agent with some tried actions and self-loops marked, and a few stored."""
    config = QLearnerConfig(hidden_sizes=(16,), batch_size=4, learning_starts=4,
                            buffer_size=50, **switches)
    agent = DQNAgent(config, 6, 5, torch.Generator().manual_seed(2))
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 3, (40, 6)).astype(np.uint8)
    obs[:, 0] = rng.integers(0, 20, 40)
    obs[:, 1] = rng.integers(0, 20, 40)
    for row in obs[:30]:
        for action in rng.choice(5, rng.integers(0, 6), replace=False):
            agent.q.mark_tried(row, int(action))
        if rng.random() < 0.4:
            agent.q.mark_self_loop(row, int(rng.integers(5)))
    obs[30:35] = obs[:5]  # repeats
    for _ in range(20):
        agent.store(obs[0], 1, -1.0, obs[1], False)
        agent.update(rng)
    return agent, obs


@pytest.mark.parametrize('switches', [
    {'count_optimism': True, 'mask_self_loops': True, 'mask_untried': True},
    {'count_optimism': True, 'untried_value': 0.0},
    {'count_optimism': True, 'input_encoding': 'one_hot_cell', 'sparse_first_layer': True,
     'mask_self_loops': True},
    {'mask_untried': True, 'mask_self_loops': True},
    {}])
@pytest.mark.parametrize('eps', [0.0, 0.3])
def test_batched_choice_is_the_one_row_choice(switches, eps):
    agent, obs = trained_agent(**switches)
    exclude = np.random.default_rng(1).random((len(obs), 5)) < 0.5
    exclude[::7] = True  # every action excluded: the exclusion is ignored there
    exclude[1::7] = False
    one_rng, batch_rng = np.random.default_rng(3), np.random.default_rng(3)
    one = [agent.act(torch.from_numpy(row.astype(np.float32)).unsqueeze(0), eps, one_rng,
                     row, ex) for row, ex in zip(obs, exclude)]
    batched = agent.act_rows(obs, eps, batch_rng, exclude)
    assert batched.tolist() == one
    # the same draws in the same order: the generators are left in the same state
    assert one_rng.bit_generator.state == batch_rng.bit_generator.state
    if switches.get('count_optimism'):
        learner = agent.q
        rows_rng, row_rng = np.random.default_rng(4), np.random.default_rng(4)
        expected = [learner.optimistic_greedy(row, torch.from_numpy(row.astype(
            np.float32)).unsqueeze(0), row_rng, None) for row in obs]
        assert learner.optimistic_greedy_rows(obs, rows_rng).tolist() == expected
        assert rows_rng.bit_generator.state == row_rng.bit_generator.state


def test_lockstep_run_counts_every_episode_and_is_deterministic(world):
    progress = []
    runs = []
    for record in (progress.append, None):
        trainer = build_trainer('dqn', small(), TASKS, world=world, seed=4)
        trainer.run(on_progress=record)
        runs.append(trainer)
    first, second = runs
    assert first.episodes == second.episodes == 12 and len(progress) == 3
    assert [p['episodes'] for p in progress] == [4, 8, 12]
    assert first.steps == second.steps == sum(sum(p['episode_lengths']) for p in progress)
    assert all(len(p['episode_rewards']) == len(p['episode_tasks']) == 4 for p in progress)
    assert set(sum((p['episode_tasks'] for p in progress), [])) <= set(TASKS)
    history = first.tracker.state_dict()['history']
    tasks = sum((p['episode_tasks'] for p in progress), [])
    for name in TASKS:  # each finished episode recorded once, under its own task
        assert len(history.get(str(world.recipes.task(name).id), [])) == tasks.count(name)
    assert first.agent.q.updates == second.agent.q.updates > 0
    # update_every 2, one update each: one update per two steps once the buffer has enough
    assert first.agent.q.updates <= first.steps // 2
    assert same(weights(first), weights(second))
    assert first.tracker.state_dict() == second.tracker.state_dict()
    other = build_trainer('dqn', small(), TASKS, world=world, seed=5)
    other.run()
    assert not same(weights(first), weights(other))


def test_lockstep_run_resumes_bit_for_bit(world, tmp_path):
    reference = build_trainer('dqn', small(), TASKS, world=world, seed=6)
    reference.run()
    stopped = build_trainer('dqn', small(), TASKS, world=world, seed=6, out_dir=tmp_path)
    stopped.run(max_steps=80)  # a unit or two, saved after each
    assert 0 < stopped.episodes < reference.episodes and stopped.episodes % 4 == 0
    del stopped
    resumed = build_trainer('dqn', small(), TASKS, world=world, seed=6, out_dir=tmp_path,
                            resume=True)
    assert resumed.resumed
    resumed.run()
    assert (resumed.steps, resumed.episodes) == (reference.steps, reference.episodes)
    assert same(weights(resumed), weights(reference))
    assert resumed.tracker.state_dict() == reference.tracker.state_dict()
    assert np.array_equal(resumed.agent.buffer.obs, reference.agent.buffer.obs)
    assert resumed.rng.bit_generator.state == reference.rng.bit_generator.state


def test_last_unit_runs_only_the_episodes_left(world):
    trainer = build_trainer('dqn', small(episodes=6), TASKS, world=world, seed=1)
    progress = []
    trainer.run(on_progress=progress.append)
    assert [len(p['episode_rewards']) for p in progress] == [4, 2]
    assert trainer.episodes == 6


def test_one_environment_takes_the_one_episode_path(world, monkeypatch):
    """num_envs 1 never enters the lockstep loop (its numbers are pinned elsewhere)."""
    def refuse(self):
        raise AssertionError('lockstep loop entered')

    monkeypatch.setattr('hrl_agent.learn.dqn_trainer.DQNTrainer._run_lockstep', refuse)
    config = small(num_envs=1, update_every=1, tried_at_step=False, episodes=2)
    trainer = build_trainer('dqn', config, TASKS, world=world, seed=4)
    trainer.run()
    assert trainer.episodes == 2


def test_bench_summary_and_flags(capsys):
    from hrl_agent.lab import vector_bench
    records = [{'hparams': name, 'seed': seed, 'steps_per_s': rate, 'threshold_steps': steps,
                'threshold_time_s': 1.0, 'greedy_steps': None if seed else steps,
                'greedy_time_s': None if seed else 2.0}
               for name, rate, steps in (('dqn_main', 100.0, 10), ('dqn_main_vec', 300.0, 20))
               for seed in (0, 1)]
    summary = vector_bench.summarize(records)
    assert summary['vec_over_main_steps_per_s'] == pytest.approx(3.0)
    assert summary['dqn_main_vec']['greedy_reached'] == 1
    assert summary['dqn_main_vec']['median_threshold_steps'] == 20
    with pytest.raises(SystemExit):
        vector_bench.main(['--workers', '0'])
    assert '--workers must be at least 1' in capsys.readouterr().err


def test_a_new_task_update_period_below_zero_is_refused_naming_the_key():
    with pytest.raises(ValueError, match='new_task_update_every'):
        load_hparams(changed_set('dqn_main', 'dqn', new_task_update_every=-1), 'dqn')


def test_the_new_task_update_period_leaves_joint_training_alone(world):
    runs = [build_trainer('dqn', small(num_envs=1, update_every=1, new_task_update_every=period),
                          TASKS, world=world, seed=3) for period in (0, 4)]
    for trainer in runs:
        trainer.run()
    assert runs[0].agent.q.updates == runs[1].agent.q.updates > 0
    assert same(weights(runs[0]), weights(runs[1]))


@pytest.mark.parametrize('num_envs', [1, 4])
def test_a_lifelong_stage_updates_after_every_new_task_period(world, tmp_path, num_envs):
    first = build_trainer('dqn', small(num_envs=num_envs, update_every=1), ['make_tea'],
                          world=world, seed=4, out_dir=tmp_path / 'tea')
    first.run()
    first.save()
    config = small(num_envs=num_envs, update_every=1, new_task_update_every=3, episodes=24)
    trainer = build_trainer('dqn', config, ['make_tea'], new_task='clean_stove', world=world,
                            seed=4, init_checkpoint=tmp_path / 'tea')
    start_steps, start_updates = trainer.steps, trainer.agent.q.updates
    trainer.run()
    rounds = trainer.steps // 3 - start_steps // 3  # one update a round (updates_per_step 1)
    assert trainer.agent.q.updates - start_updates == rounds > 10

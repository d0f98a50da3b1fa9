"""Tabular reference learners: tables, rings, both trainers learning, checkpoints, resume."""

import numpy as np
import pytest

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import load_hparams, TableConfig
from hrl_agent.learn.tabular import observation_key, QTable, TransitionRing
from hrl_agent.learn.trainers import build_trainer
from kitchen_sim import World
from kitchen_sim.vocabulary import NUM_ACTIONS, OBS_SIZE


def test_table_is_optimistic_and_grows():
    table = QTable(3, 10.0)
    keys = [bytes([i % 256, i // 256]) + bytes(OBS_SIZE - 2) for i in range(600)]
    assert table.max_value(keys[0]) == 10.0 and len(table) == 0  # reading adds nothing
    for i, key in enumerate(keys):
        table.update(key, i % 3, -1.0, 1.0)
    assert len(table) == 600
    assert table.values[table.index[keys[4]]].tolist() == [10.0, -1.0, 10.0]
    assert table.greedy(keys[4]) == 0 and table.greedy(b'unseen') == 0


def test_table_choice_breaks_ties_at_random():
    table = QTable(4, 10.0)
    key = bytes(OBS_SIZE)
    table.update(key, 1, 0.0, 1.0)
    picks = {table.choose(key, np.random.default_rng(seed)) for seed in range(40)}
    assert picks == {0, 2, 3}  # never the tried action, every untried one


def test_table_state_dict_round_trip():
    table = QTable(NUM_ACTIONS, 5.0)
    world = World.load()
    for state in (world.initial_state(), world.step(world.initial_state(), 3)[0]):
        table.update(observation_key(world.observe(state, 2)), 7, 1.5, 0.5)
    copy = QTable.from_state_dict(table.state_dict())
    assert copy.index == table.index
    np.testing.assert_array_equal(copy.values[:len(copy)], table.values[:len(table)])


@pytest.mark.parametrize('with_prior', [False, True])
def test_kept_row_max_is_the_rows_max_after_any_updates(with_prior):
    """Raises, lowerings of the max (ties included) and rows made from a prior."""
    rng = np.random.default_rng(3)
    prior = (lambda key: np.linspace(-1.0, 2.0, 5) * key[0]) if with_prior else None
    table = QTable(5, 1.0, prior)
    keys = [bytes([i]) + bytes(OBS_SIZE - 1) for i in range(12)]
    for _ in range(3000):
        key = keys[int(rng.integers(len(keys)))]
        target = float(rng.choice([-2.0, 0.0, 1.0, 3.0, rng.normal()]))
        table.update(key, int(rng.integers(5)), target, float(rng.choice([1.0, 0.5])))
        for k in keys:
            expected = (table.values[table.index[k]].max() if k in table.index else
                        (prior(k).max() if with_prior else 1.0))
            assert table.max_value(k) == expected
    restored = QTable.from_state_dict(table.state_dict())
    assert restored.row_max == table.row_max


def test_observation_key_is_exact():
    world = World.load()
    obs = world.observe(world.initial_state(), 6)
    assert np.array_equal(np.frombuffer(observation_key(obs), np.uint8), obs)


def test_ring_keeps_the_newest_and_round_trips():
    ring = TransitionRing(4)
    for i in range(6):
        ring.add(i, i + 1, i % 3, -0.1 * i, i + 10)
    assert len(ring) == 4 and ring.added == 6
    assert [t[0] for t in ring.newest_first(10)] == [5, 4, 3, 2]
    copy = TransitionRing.from_state_dict(ring.state_dict())
    assert list(copy.newest_first(10)) == list(ring.newest_first(10))
    assert copy.added == 6


def test_config_refuses_bad_values():
    with pytest.raises(ValueError, match='learning_rate'):
        TableConfig(learning_rate=0)
    with pytest.raises(ValueError, match='unknown key'):
        load_hparams({'agent': 'hrl_table', 'subpolicy': {'hidden_sizes': [4]}})
    assert load_hparams('hrl_table', 'hrl_table').num_subpolicies == 3
    assert load_hparams('dqn_table', 'dqn_table').episodes == 100000


@pytest.mark.parametrize('agent', ['dqn_table', 'hrl_table'])
def test_learns_make_pancakes_to_full_greedy_accuracy(agent):
    trainer = build_trainer(agent, agent, ['make_pancakes'], seed=0)
    status = trainer.run(max_steps=200000, stop_at_threshold=True)
    assert status['threshold_reached'], status
    accuracy = trainer.evaluate(episodes=5)['accuracy']['make_pancakes']
    assert accuracy == 1.0


@pytest.mark.parametrize('end_cycle', [False, True])
def test_a_table_hierarchy_cycle_can_end_at_the_episode_meeting_the_threshold(end_cycle):
    trainer = build_trainer('hrl_table', 'hrl_table', ['make_pancakes'], seed=0)
    progress = []
    status = trainer.run(max_steps=200000, stop_at_threshold=True, on_progress=progress.append,
                         end_cycle_at_threshold=end_cycle)
    assert status['threshold_reached']
    per_cycle = trainer.config.collect_steps
    collected = [sum(p['episode_lengths']) for p in progress]
    if end_cycle:  # the same steps up to it, and none after
        assert status['steps'] == status['threshold_steps'] < trainer.cycle * per_cycle
        assert collected[-1] < per_cycle
    else:
        assert status['steps'] == trainer.cycle * per_cycle > status['threshold_steps']
    assert not trainer.end_cycle_at_threshold  # for this run only
    assert trainer.evaluate(episodes=1)['accuracy']['make_pancakes'] == 1.0


def test_zero_initial_values_do_not_learn():
    """The loop of adequate actions is worth 0: without optimism nothing explores."""
    hparams = {'agent': 'dqn_table', 'q': {'initial_value': 0.0}}
    trainer = build_trainer('dqn_table', hparams, ['make_pasta'], seed=0)
    assert not trainer.run(max_steps=20000, stop_at_threshold=True)['threshold_reached']


def test_relabelling_trains_the_other_tasks():
    on = build_trainer('dqn_table', 'dqn_table', ['make_pancakes', 'make_soup'], seed=1)
    off = build_trainer('dqn_table', {'agent': 'dqn_table', 'relabel': False},
                        ['make_pancakes', 'make_soup'], seed=1)
    for trainer in (on, off):
        trainer.run(max_steps=3000)
    assert len(on.table) > 1.5 * len(off.table)  # every state seen under both tasks' bits


def test_hrl_lifelong_stage_remind_and_retention(tmp_path):
    first = build_trainer('hrl_table', 'hrl_table', ['make_pancakes'], seed=0,
                          out_dir=tmp_path / 'a')
    first.run(max_steps=200000, stop_at_threshold=True)
    second = build_trainer('hrl_table', 'hrl_table', ['make_pancakes'], new_task='make_soup',
                           init_checkpoint=tmp_path / 'a', seed=0, out_dir=tmp_path / 'b')
    progress = []
    status = second.run(max_steps=200000, stop_at_threshold=True, on_progress=progress.append)
    assert status['threshold_reached']
    assert progress[0]['remind']['replayed']['make_pancakes'] > 0
    evaluation = second.evaluate(episodes=5)
    assert evaluation['retention'] == (1, 1)
    assert evaluation['accuracy']['make_soup'] == 1.0


@pytest.mark.parametrize('agent', ['dqn_table', 'hrl_table'])
def test_resume_is_bit_identical(agent, tmp_path):
    whole = build_trainer(agent, agent, ['make_tea'], seed=3, out_dir=tmp_path / 'whole')
    whole.run(max_steps=12000)
    part = build_trainer(agent, agent, ['make_tea'], seed=3, out_dir=tmp_path / 'part')
    part.run(max_steps=6000)
    part.save()
    resumed = build_trainer(agent, agent, ['make_tea'], seed=3, out_dir=tmp_path / 'part',
                            resume=True)
    resumed.run(max_steps=12000)
    assert resumed.status()['steps'] == whole.status()['steps']
    a = checkpoint.load(whole.save(tmp_path / 'w.pt'))
    b = checkpoint.load(resumed.save(tmp_path / 'r.pt'))
    tables = ('q',) if agent == 'dqn_table' else ('subpolicies',)
    for name in tables:
        for x, y in zip(np.atleast_1d(a[name]), np.atleast_1d(b[name])):
            assert x['keys'].equal(y['keys']) and x['values'].equal(y['values'])


@pytest.mark.parametrize('agent', ['dqn_table', 'hrl_table'])
def test_the_nodes_policy_acts_as_the_trainer(agent, tmp_path):
    from hrl_agent.learn.policy import load_policy
    from kitchen_sim.ros.lockstep import reference_rollout
    trainer = build_trainer(agent, agent, ['make_pancakes'], seed=0, out_dir=tmp_path)
    trainer.run(max_steps=200000, stop_at_threshold=True)
    policy = load_policy(trainer.save())
    greedy = trainer.greedy_act()
    world = trainer.world
    obs = world.observe(world.initial_state(), policy.task_registry['make_pancakes'])
    assert policy.act(obs) == greedy(obs)
    (end,) = reference_rollout(policy, 'make_pancakes', 1)
    assert end['success']


def test_a_checkpoint_refuses_a_task_whose_goal_changed(tmp_path):
    first = tmp_path / 'a.yaml'
    first.write_text('tasks:\n  chore:\n    id: 9\n    goal: {tap_open: true}\n'
                     '    canonical: [[sink, [open_tap]]]\n')
    second = tmp_path / 'b.yaml'
    second.write_text('tasks:\n  chore:\n    id: 9\n    goal: {fire_on: true}\n'
                      '    canonical: [[stove, [turn_on_fire]]]\n')
    config = {'agent': 'dqn_table', 'env': {'extra_tasks': [str(first)]}}
    trainer = build_trainer('dqn_table', config, ['chore'], seed=0, out_dir=tmp_path / 'run')
    trainer.run(max_steps=2000)
    trainer.save()
    assert checkpoint.load(trainer.checkpoint_path)['task_goals']['chore'][1] > 0
    changed = {'agent': 'dqn_table', 'env': {'extra_tasks': [str(second)]}}
    with pytest.raises(ValueError, match="task 'chore' meant another goal"):
        build_trainer('dqn_table', changed, ['make_tea'], new_task='chore', seed=0,
                      init_checkpoint=tmp_path / 'run')


def test_a_retrained_master_on_frozen_subpolicies_solves_the_task():
    trainer = build_trainer('hrl_table', 'hrl_table', ['make_pancakes'], seed=0)
    trainer.run(max_steps=200000, stop_at_threshold=True)
    before = [t.state_dict()['values'].clone() for t in trainer.subpolicies]
    old_master = trainer.masters[trainer.old_tasks[0].id]
    report = trainer.retrain_master('make_pancakes', cycles=1)
    assert report['cycles'] == 1 and trainer.masters[trainer.old_tasks[0].id] is not old_master
    assert all(t.state_dict()['values'].equal(b) for t, b in zip(trainer.subpolicies, before))
    assert trainer.evaluate(episodes=1)['accuracy']['make_pancakes'] == 1.0


def test_master_commitment_holds_a_choice_for_its_span():
    from hrl_agent.learn.policy import MasterCommitment
    fresh = iter(range(100))
    commitment = MasterCommitment(3)
    ks = [commitment.choice(step, 2, lambda: next(fresh)) for step in range(7)]
    assert ks == [0, 0, 0, 1, 1, 1, 2]                     # new choices at 0, 3, 6
    assert commitment.choice(0, 2, lambda: next(fresh)) == 3  # a new episode
    assert commitment.choice(4, 2, lambda: next(fresh)) == 4  # mid-span, nothing held
    assert commitment.choice(5, 2, lambda: next(fresh)) == 4
    assert commitment.choice(5, 6, lambda: next(fresh)) == 5  # another task's span
    every_step = MasterCommitment(1)
    assert [every_step.choice(s, 2, lambda: next(fresh)) for s in range(2)] == [6, 7]


@pytest.mark.timeout(120)
def test_a_committing_master_learns_and_its_checkpoint_keeps_the_commitment(tmp_path):
    from hrl_agent.learn.metrics import greedy_episode
    from hrl_agent.learn.policy import load_policy
    trainer = build_trainer('hrl_table', 'hrl_table_commit', ['make_pancakes'],
                            out_dir=tmp_path, seed=0)
    trainer.run(max_steps=400000, stop_at_threshold=True)
    assert trainer.status()['threshold_reached']
    world, task = trainer.world, trainer.world.recipes.task('make_pancakes')
    solved, length, ks, _ = greedy_episode(world, task, trainer.greedy_act(),
                                           world.initial_state(), 1000)
    assert all(k == ks[i - i % 5] for i, k in enumerate(ks))  # k changes only at 0, 5, 10...
    # two observations whose masters prefer different sub-policies: held within a span
    first, second = (world.observe(world.initial_state(cell), task.id)
                     for cell in world.layout.kitchen_cells()[:2])
    master = trainer.masters[task.id]
    for obs, k in ((first, 0), (second, 2)):
        for choice in range(3):
            master.update(observation_key(obs), choice, 50.0 if choice == k else -50.0, 1.0)
    act = trainer.greedy_act()
    assert [act(first, 0)[0], act(second, 1)[0], act(second, 5)[0]] == [0, 0, 2]
    policy = load_policy(trainer.save())
    assert policy.commitment.steps == 5
    again = greedy_episode(world, task, policy.act, world.initial_state(), 1000)
    assert again[:3] == (solved, length, ks)

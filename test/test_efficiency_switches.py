"""The neural learners' efficiency switches: what each does to the target, acting, storing."""

import dataclasses

import numpy as np
import pytest
from shortening_helpers import record_stored_models
import torch

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import load_hparams, QLearnerConfig
from hrl_agent.learn.dqn import QLearner
from hrl_agent.learn.policy import task_id_of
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


def whole_part_and_resumed(config, task, seed, tmp_path):
    """A run of 2,500 steps; one stopped at 1,200 and saved; its resumed trainer (not run)."""
    whole = build_trainer('dqn', config, [task], seed=seed, out_dir=tmp_path / 'w')
    whole.run(max_steps=2500)
    part = build_trainer('dqn', config, [task], seed=seed, out_dir=tmp_path / 'p')
    part.run(max_steps=1200)
    part.save()
    resumed = build_trainer('dqn', config, [task], seed=seed, out_dir=tmp_path / 'p',
                            resume=True)
    return whole, part, resumed


def same_steps_and_weights(whole, resumed, tmp_path):
    """Both trainers' checkpoints, after checking their steps and online weights agree."""
    a = checkpoint.load(whole.save(tmp_path / 'a.pt'))
    b = checkpoint.load(resumed.save(tmp_path / 'b.pt'))
    assert a['steps'] == b['steps']
    for name, tensor in a['q']['online'].items():
        assert torch.equal(tensor, b['q']['online'][name]), name
    return a, b


def test_switched_on_dqn_resumes_bit_identically(tmp_path):
    whole, _, resumed = whole_part_and_resumed(efficient_dqn(), 'clean_stove', 2, tmp_path)
    resumed.run(max_steps=2500)
    a, b = same_steps_and_weights(whole, resumed, tmp_path)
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


def test_one_hot_encodings_give_each_column_row_or_cell_its_input():
    from hrl_agent.learn.networks import encode, encoded_size
    obs = np.zeros((2, 29), np.uint8)
    obs[0, :3] = [3, 5, 1]
    obs[1, :3] = [19, 0, 0]
    assert torch.equal(encode(obs, 'raw'), torch.from_numpy(obs))
    xy = encode(obs, 'one_hot_xy').numpy()
    assert xy.shape == (2, encoded_size('one_hot_xy', 29)) == (2, 67)
    assert np.flatnonzero(xy[0]).tolist() == [3, 20 + 5, 40]
    cell = encode(obs, 'one_hot_cell').numpy()
    assert cell.shape == (2, encoded_size('one_hot_cell', 29)) == (2, 427)
    assert np.flatnonzero(cell[0]).tolist() == [5 * 20 + 3, 400]
    assert np.flatnonzero(cell[1]).tolist() == [19]
    np.testing.assert_array_equal(cell[:, 400:], obs[:, 2:])


def test_an_encoded_learner_runs_its_network_on_the_encoding():
    config = dataclasses.replace(BASE, input_encoding='one_hot_cell')
    q = QLearner(config, 29, 3, torch.Generator().manual_seed(0))
    assert q.online[0].in_features == 427
    obs = np.zeros((4, 29), np.uint8)
    obs[:, 0] = [1, 2, 3, 4]
    data = Batch(obs, np.array([0, 1, 2, 0], np.uint8), np.zeros(4, np.uint8),
                 np.ones(4, np.float32), obs[::-1].copy(), np.zeros(4, np.bool_))
    with torch.no_grad():
        next_max = q.target(q.inputs(data.next_obs)).max(dim=1).values.numpy()
    np.testing.assert_allclose(q.td_target(data).numpy(), 1.0 + 0.5 * next_max, rtol=1e-6)
    one = torch.from_numpy(obs[:1].astype(np.float32))
    with torch.no_grad():
        assert q.greedy(one) == int(q.online(q.inputs(obs[:1])).argmax())
    q.update(data)  # the written-out backward pass takes the encoded width


def test_output_bias_starts_every_q_at_the_optimistic_value():
    q = learner(output_bias=5.0)
    assert torch.equal(q.online[-1].bias, torch.full((3,), 5.0))
    assert torch.equal(q.target[-1].bias, torch.full((3,), 5.0))
    assert not torch.equal(learner().online[-1].bias, torch.full((3,), 5.0))
    config = load_hparams({'agent': 'dqn', 'q': {'output_bias': None}})
    assert config.q.output_bias is None
    with pytest.raises(ValueError, match='input_encoding'):
        QLearnerConfig(input_encoding='one_hot')


def favour(q, action):
    with torch.no_grad():  # the untrained output of `action` is far above the others
        q.online[-1].bias[action] = 1e3


def test_mask_untried_greedy_takes_only_tried_actions():
    obs = np.array([1, 0, 0, 1], np.uint8)
    obs_t = torch.from_numpy(obs).float().unsqueeze(0)
    for mask in (False, True):
        q = learner(mask_untried=mask)
        favour(q, 2)
        q.mark_tried(obs, 0)
        q.mark_tried(obs, 1)
        tried_best = int(q.values_one(obs_t)[:2].argmax())
        assert q.greedy(obs_t) == (tried_best if mask else 2)
        # where nothing was tried, everything may be taken
        assert q.greedy(torch.tensor([[0.0, 1.0, 1.0, 0.0]])) == 2


def test_mask_self_loops_drops_costly_no_ops_from_acting_and_the_target():
    from hrl_agent.learn.dqn import DQNAgent
    config = dataclasses.replace(BASE, mask_self_loops=True, count_optimism=True,
                                 untried_value=-1e6)
    agent = DQNAgent(config, 4, 3, torch.Generator().manual_seed(0))
    favour(agent.q, 2)
    obs = np.array([1, 0, 0, 1], np.uint8)
    moved = np.array([0, 1, 0, 1], np.uint8)
    agent.store(obs, 2, -3.0, obs.copy(), False)  # a bump: nothing changed
    agent.store(obs, 1, -0.1, moved, False)
    agent.store(obs, 0, 0.0, obs.copy(), False)  # free: not a costly no-op
    assert agent.q.loops(obs[None]).tolist() == [[False, False, True]]
    rng = np.random.default_rng(0)
    obs_t = torch.from_numpy(obs).float().unsqueeze(0)
    assert agent.act(obs_t, 0.0, rng, obs) != 2
    assert agent.q.greedy(obs_t) != 2
    rows = np.stack([obs, obs, moved, obs])
    data = Batch(rows, np.zeros(4, np.uint8), np.zeros(4, np.uint8), np.zeros(4, np.float32),
                 rows, np.zeros(4, np.bool_))
    with torch.no_grad():
        values = agent.q.target(torch.from_numpy(rows).float()).numpy()
    target = agent.q.td_target(data).numpy()
    assert target[0] == pytest.approx(0.5 * values[0, :2].max())  # the bump is not the max
    assert target[2] == pytest.approx(0.5 * -1e6)  # nothing tried at `moved`
    restored = DQNAgent(config, 4, 3, torch.Generator().manual_seed(1))
    restored.q.load_state_dict(agent.q.state_dict())
    assert restored.q.loops(obs[None]).tolist() == [[False, False, True]]


def test_mask_foreign_cells_carries_a_no_op_over_the_observations_of_its_cell(tmp_path):
    from hrl_agent.learn.dqn import DQNAgent
    from hrl_agent.learn.policy import MaskedQFunction
    with pytest.raises(ValueError, match='mask_foreign_cells'):
        dataclasses.replace(BASE, mask_foreign_cells=True)
    config = dataclasses.replace(BASE, mask_self_loops=True, mask_foreign_cells=True,
                                 count_optimism=True, mask_untried=True)
    agent = DQNAgent(config, 4, 3, torch.Generator().manual_seed(0))
    # observation rows: x, y, one fact, one task bit
    here, there = np.array([1, 2, 0, 1], np.uint8), np.array([3, 2, 0, 1], np.uint8)
    agent.store(there, 0, 0.0, np.array([3, 2, 1, 1], np.uint8), False)  # action 0 works
    agent.store(here, 0, -3.0, here.copy(), False)  # and fails at (1, 2)
    agent.store(here, 1, -3.0, here.copy(), False)  # action 1 never worked anywhere
    other_facts = np.array([[1, 2, 1, 0]], np.uint8)  # the same cell, never seen
    expected = [[True, False, False]]
    assert agent.q.loops(other_facts).tolist() == expected
    assert agent.q.loops(np.array([[3, 2, 1, 0]], np.uint8)).tolist() == [[False] * 3]
    assert np.isneginf(agent.q.acting_values(other_facts)[0, 0])
    assert agent.q.allowed(other_facts).tolist() == [[False, True, True]]
    assert agent.q.deviation(other_facts[0], None, np.random.default_rng(0)) in (1, 2)
    restored = DQNAgent(config, 4, 3, torch.Generator().manual_seed(1))
    restored.q.load_state_dict(agent.q.state_dict())
    assert restored.q.loops(other_facts).tolist() == expected
    path = tmp_path / 'q.ckpt'
    checkpoint.save(path, 'dqn', agent.q.state_dict())
    greedy = MaskedQFunction(checkpoint.load(path), dataclasses.asdict(config))
    assert np.isneginf(greedy(other_facts[0])[0]) and np.isfinite(greedy(other_facts[0])[1:]).all()
    plain = DQNAgent(dataclasses.replace(config, mask_foreign_cells=False), 4, 3,
                     torch.Generator().manual_seed(0))
    plain.q.load_state_dict(agent.q.state_dict())
    assert plain.q.loops(other_facts).tolist() == [[False] * 3]


def test_unique_replay_stores_each_observation_action_once():
    from hrl_agent.learn.dqn import DQNAgent
    config = dataclasses.replace(BASE, unique_replay=True, batch_size=1, buffer_size=3,
                                 learning_starts=1)
    agent = DQNAgent(config, 4, 3, torch.Generator().manual_seed(0))
    a, b, c, d = (np.array(row, np.uint8) for row in
                  ([1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]))
    agent.store(a, 0, -0.1, b, False)
    agent.store(a, 0, -0.1, b, False, bound=7.0)  # the same transition: its bound raised
    agent.store(a, 1, -0.1, c, False)
    assert len(agent.buffer) == 2 and agent.buffer.bound[0] == 7.0
    agent.store(b, 0, -0.1, c, False)
    agent.store(c, 0, -0.1, d, False)  # full: overwrites (a, 0), which leaves the index
    assert len(agent.buffer) == 3 and agent.buffer.added == 4
    agent.store(a, 0, -0.1, b, False)  # so it is stored anew
    assert agent.buffer.added == 5
    slots = dict(agent.slots)
    agent.index_buffer()
    assert agent.slots == slots
    plain = DQNAgent(BASE, 4, 3, torch.Generator().manual_seed(0))
    plain.store(a, 0, -0.1, b, False)
    plain.store(a, 0, -0.1, b, False)
    assert len(plain.buffer) == 2


def table_like_dqn():
    config = dataclasses.replace(efficient_dqn(), novelty_bonus=False)
    return dataclasses.replace(config, q=dataclasses.replace(
        config.q, double_q=False, input_encoding='one_hot_xy', mask_untried=True,
        mask_self_loops=True, unique_replay=True, output_bias=0.5))


def test_table_like_dqn_resumes_bit_identically(tmp_path):
    whole, part, resumed = whole_part_and_resumed(table_like_dqn(), 'make_tea', 1, tmp_path)
    assert resumed.agent.slots == part.agent.slots  # the unique index, rebuilt
    resumed.run(max_steps=2500)
    assert len(whole.agent.buffer) < whole.agent.buffer.added + 1 <= whole.steps + 1
    a, b = same_steps_and_weights(whole, resumed, tmp_path)
    np.testing.assert_array_equal(a['q']['self_loops']['keys'], b['q']['self_loops']['keys'])
    assert len(a['q']['self_loops']['keys']) > 0


def test_dqn_fast_learns_make_pancakes():
    # what hrl_competence measured (seed 0): the threshold at 9234 steps and a greedy
    # policy that solves the task at the evaluation after 10000
    trainer = build_trainer('dqn', load_hparams('dqn_fast', 'dqn'), ['make_pancakes'], seed=0)
    trainer.run(max_steps=5000)
    assert trainer.evaluate(episodes=1)['accuracy']['make_pancakes'] == 0.0
    trainer.run(max_steps=10000)
    assert trainer.tracker.reached
    assert trainer.evaluate(episodes=1)['accuracy']['make_pancakes'] == 1.0


def test_a_table_like_checkpoint_acts_in_load_policy_as_its_trainer(tmp_path):
    from hrl_agent.learn.policy import load_policy
    trainer = build_trainer('dqn', table_like_dqn(), ['make_tea'], seed=0, out_dir=tmp_path)
    trainer.run(max_steps=1500)
    policy = load_policy(trainer.save())
    act = trainer.greedy_act()
    seen = np.unique(trainer.agent.buffer.obs[:len(trainer.agent.buffer)], axis=0)
    assert len(seen) > 10
    for obs in seen:
        assert policy.act(obs.astype(np.float32)) == act(obs.astype(np.float32))


def test_explore_until_goal_acts_on_novelty_alone_until_the_first_success(tmp_path):
    config = dataclasses.replace(table_like_dqn(), explore_until_goal=True,
                                 env=dataclasses.replace(load_hparams('quick', 'dqn').env,
                                                         max_episode_steps=300))
    trainer = build_trainer('dqn', config, ['make_tea'], seed=0, out_dir=tmp_path)
    task = trainer.train_tasks[0]
    network_acts = []
    act = trainer.agent.act
    trainer.agent.act = lambda *args: network_acts.append(1) or act(*args)
    trainer.run(max_steps=600)
    assert not trainer.goals_seen and not network_acts  # the novelty table chose
    assert len(trainer.novelty) > 10
    trainer.goals_seen.add(task.id)
    trainer.run(max_steps=900)
    assert len(network_acts) == 300
    state = checkpoint.load(trainer.save())
    assert state['goals_seen'] == [task.id]


def test_sparse_cell_dqn_resumes_bit_identically(tmp_path):
    config = table_like_dqn()
    config = dataclasses.replace(config, q=dataclasses.replace(
        config.q, input_encoding='one_hot_cell', sparse_first_layer=True))
    whole, _, resumed = whole_part_and_resumed(config, 'make_tea', 1, tmp_path)
    resumed.run(max_steps=2500)
    a, b = same_steps_and_weights(whole, resumed, tmp_path)
    np.testing.assert_array_equal(a['q']['tried']['actions'], b['q']['tried']['actions'])


def test_dqn_avoid_repeats_takes_no_action_twice_from_an_observation_in_an_episode():
    def repeats(avoid):
        config = load_hparams('dqn_main', 'dqn')
        config = dataclasses.replace(config, avoid_repeats=avoid, q=dataclasses.replace(
            config.q, hidden_sizes=(32, 32), unique_replay=False))
        trainer = build_trainer('dqn', config, ['make_pancakes'], seed=0)
        trainer.run(max_steps=1)  # one episode of up to 1000 steps
        buffer = trainer.agent.buffer
        loops = trainer.agent.q.loops(buffer.obs[:len(buffer)])
        count, taken = 0, {}
        for i in range(len(buffer)):
            actions = taken.setdefault(buffer.obs[i].tobytes(), np.zeros(29, np.bool_))
            action = int(buffer.action[i])
            count += bool(actions[action] and not (actions | loops[i]).all())
            actions[action] = True
        return count
    assert repeats(True) == 0
    assert repeats(False) > 0


def imprinting_dqn(**changes):
    """dqn_main with imprint_way, every 300 steps (so short runs record several times)."""
    config = load_hparams('dqn_main', 'dqn')
    return dataclasses.replace(config, imprint_way=True, imprint_every=300, **changes)


def store_the_plan(trainer, task_name):
    """Store the planner's episode of ``task_name`` in the trainer's buffer; its actions."""
    from kitchen_sim import Planner
    world = trainer.world
    task = world.recipes.task(task_name)
    plan = Planner(world).plan(world.initial_state(), task_name)
    for state, action in zip(plan.states, plan.actions):
        next_state, reward, done = trainer._env_step(state, action, task)
        trainer.agent.store(trainer._observe(state, task.id)[1], action, reward,
                            trainer._observe(next_state, task.id)[1], done)
    return list(plan.actions)


def test_imprint_way_records_the_buffers_best_way_and_steps_on_it(monkeypatch):
    trainer = build_trainer('dqn', imprinting_dqn(), ['make_soup'], seed=0)
    plan = store_the_plan(trainer, 'make_soup')
    margins = []
    original = QLearner.fit_margin

    def counting(self, batch, wanted, margin):
        margins.append((len(wanted), margin))
        return original(self, batch, wanted, margin)
    monkeypatch.setattr(QLearner, 'fit_margin', counting)
    trainer.run(max_steps=200)
    (way,) = trainer.ways.values()
    assert way.action[:len(way)].tolist() == plan  # the optimum: nothing shorter exists
    assert margins and set(margins) == {(len(plan), 1.0)}
    assert len(margins) == trainer.steps  # after every step's updates
    assert trainer.ways_recorded == 0


def test_an_imprinting_dqn_resumes_bit_identically(tmp_path):
    config = imprinting_dqn()

    def trainer(name, resume=False):
        made = build_trainer('dqn', config, ['clean_stove'], seed=0, out_dir=tmp_path / name,
                             resume=resume)
        if not resume:
            store_the_plan(made, 'clean_stove')
        return made
    whole = trainer('w')
    whole.run(max_steps=1500)
    part = trainer('p')
    part.run(max_steps=700)
    part.save()
    resumed = trainer('p', resume=True)
    assert part.ways and resumed.ways.keys() == part.ways.keys()
    assert resumed.ways_recorded == part.ways_recorded
    resumed.run(max_steps=1500)
    assert whole.ways_recorded > part.ways_recorded  # recorded again after the resume point
    same_steps_and_weights(whole, resumed, tmp_path)


def store_padded_plan(trainer, task_name) -> int:
    """Store the planner's episode of ``task_name`` with two needless fetches; its length."""
    from kitchen_sim import Planner
    from kitchen_sim.vocabulary import Action
    world = trainer.world
    task = world.recipes.task(task_name)
    actions = list(Planner(world).plan(world.initial_state(), task_name).actions)
    door = actions.index(Action.OPEN_DOOR)
    actions[door + 1:door + 1] = [Action.GET_TEA, Action.GET_SOUP_JAR]
    state = world.initial_state()
    for action in actions:
        next_state, reward, done = trainer._env_step(state, action, task)
        trainer.agent.store(trainer._observe(state, task.id)[1], action, reward,
                            trainer._observe(next_state, task.id)[1], done)
        state = next_state
    return len(actions)


def test_shorten_ways_imprints_a_shorter_way_and_counts_its_steps(tmp_path):
    from kitchen_sim import Planner
    config = imprinting_dqn(shorten_ways=True)
    trainer = build_trainer('dqn', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run')
    padded = store_padded_plan(trainer, 'clean_stove')
    trainer._record_ways()
    stove = trainer.train_tasks[0]
    way = trainer.ways[stove.id]
    optimal = Planner(trainer.world).distance(trainer.world.initial_state(), stove.id)
    assert optimal <= len(way) < padded
    assert trainer.steps == trainer.shortening_steps > 0
    assert trainer.shortened == {stove.id: len(way)}
    trainer._record_ways()  # the shorter way was stored: it is the buffer's best now
    assert len(trainer.ways[stove.id]) == len(way)
    assert trainer.steps == trainer.shortening_steps  # not shortened again
    trainer.save()
    resumed = build_trainer('dqn', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run',
                            resume=True)
    assert (resumed.shortened, resumed.shortening_steps) == \
        (trainer.shortened, trainer.shortening_steps)


@pytest.mark.parametrize('all_tasks', [False, True])
def test_shorten_all_tasks_reads_the_model_from_the_whole_buffer(monkeypatch, all_tasks):
    seen = record_stored_models(monkeypatch)
    config = imprinting_dqn(shorten_ways=True, shorten_all_tasks=all_tasks)
    trainer = build_trainer('dqn', config, ['clean_stove', 'make_soup'], seed=0)
    lengths = [store_padded_plan(trainer, name) for name in ('clean_stove', 'make_soup')]
    trainer._record_ways()
    assert all(len(trainer.ways[task.id]) < length
               for task, length in zip(trainer.train_tasks, lengths))
    whole = sum(lengths) if all_tasks else None
    assert seen == [(lengths[0], whole), (lengths[1], whole)]


@pytest.mark.parametrize('near_cells', [False, True])
def test_shorten_near_cells_reaches_the_shorteners_model(monkeypatch, near_cells):
    seen = record_stored_models(monkeypatch, near_cells=True)
    config = imprinting_dqn(shorten_ways=True, shorten_near_cells=near_cells)
    trainer = build_trainer('dqn', config, ['clean_stove'], seed=0)
    length = store_padded_plan(trainer, 'clean_stove')
    trainer._record_ways()
    assert len(trainer.ways[trainer.train_tasks[0].id]) < length
    assert [entry[-1] for entry in seen] == [near_cells]


def test_a_flat_agents_near_guesses_wait_then_one_pass_makes_its_ways_lead(monkeypatch):
    seen = record_stored_models(monkeypatch, near_cells=True)
    config = imprinting_dqn(shorten_ways=True, shorten_near_cells=True,
                            near_cells_once_met=True)
    trainer = build_trainer('dqn', config, ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    length = store_padded_plan(trainer, 'clean_stove')
    trainer._record_ways()
    assert len(trainer.ways[stove.id]) < length and [e[-1] for e in seen] == [False]
    assert not trainer._finishing_due()
    for _ in range(100):
        trainer.tracker.record(stove.id, True, trainer.steps, 0.0)
    progress = []
    trainer.run(max_steps=10 ** 6, on_progress=progress.append, stop_at_threshold=True)
    assert [p.get('finishing_pass') for p in progress] == [True]  # then stopped
    assert [e[-1] for e in seen] == [False, True]  # recorded again, with the guesses
    way = trainer.ways[stove.id]
    assert progress[0]['way_lengths'] == {stove.name: len(way)}
    assert trainer.ways_finished_at == trainer.steps and trainer.episodes == 0


@pytest.mark.parametrize('cap', [2, 500])
def test_the_flat_agents_finishing_pass_steps_on_its_ways_until_they_lead(monkeypatch, cap):
    behind = iter([1.0, 1.0, 1.0])  # three rounds with a way behind, then none

    def fit_margin(self, batch, wanted, margin):
        return next(behind, 0.0)
    monkeypatch.setattr(QLearner, 'fit_margin', fit_margin)
    config = imprinting_dqn(shorten_ways=True, shorten_near_cells=True,
                            near_cells_once_met=True, settle_max_updates=cap)
    trainer = build_trainer('dqn', config, ['clean_stove'], seed=0)
    store_padded_plan(trainer, 'clean_stove')
    for _ in range(100):
        trainer.tracker.record(trainer.train_tasks[0].id, True, trainer.steps, 0.0)
    assert trainer._finish_ways()['settle_rounds'] == min(cap, 3)


def test_the_flat_agents_finishing_pass_needs_near_cells_and_a_round_count():
    with pytest.raises(ValueError, match='near_cells_once_met'):
        dataclasses.replace(load_hparams('dqn_main_short_ways', 'dqn'),
                            near_cells_once_met=True)
    with pytest.raises(ValueError, match='settle_max_updates'):
        dataclasses.replace(load_hparams('dqn_main_near_once_met', 'dqn'),
                            settle_max_updates=-1)


def test_shorten_ways_without_imprint_way_is_refused():
    with pytest.raises(ValueError, match='shorten_ways'):
        dataclasses.replace(load_hparams('dqn_main', 'dqn'), shorten_ways=True)


@pytest.mark.parametrize('key', ['shorten_pairs', 'shorten_all_tasks',
                                 'shorten_near_cells'])
def test_a_shortening_switch_without_shorten_ways_is_refused(key):
    with pytest.raises(ValueError, match=key):
        dataclasses.replace(load_hparams('dqn_main_short_ways', 'dqn'), shorten_ways=False,
                            **{key: True})


def test_imprint_way_is_refused_with_lockstep_environments():
    with pytest.raises(ValueError, match='imprint_way'):
        imprinting_dqn(num_envs=4)


def capped_dqn(**changes):
    """dqn_main with cap_unsolved and a small network."""
    config = load_hparams('dqn_main', 'dqn')
    return dataclasses.replace(config, cap_unsolved=True, q=dataclasses.replace(
        config.q, hidden_sizes=(32, 32)), **changes)


def test_cap_unsolved_caps_the_flat_agents_tasks_until_their_goal_is_reached(monkeypatch):
    from hrl_agent.learn.dqn import DQNAgent
    config = capped_dqn()
    config = dataclasses.replace(config, env=dataclasses.replace(config.env,
                                                                 max_episode_steps=100))
    trainer = build_trainer('dqn', config, ['clean_stove', 'make_soup'], seed=0)
    calls = []
    original = DQNAgent.act

    def recording(self, obs, eps, rng, obs_uint8=None, exclude=None, cap=None):
        calls.append((task_id_of(obs_uint8), cap, set(trainer.goals_seen)))
        return original(self, obs, eps, rng, obs_uint8, exclude, cap)
    monkeypatch.setattr(DQNAgent, 'act', recording)
    trainer.run(max_steps=300)
    stove, soup = trainer.train_tasks
    trainer.goals_seen.add(stove.id)  # as if a clean_stove episode had reached its goal
    trainer.run(max_steps=800)
    capped = trainer.config.q.gamma * trainer.config.q.untried_value
    for task_id, cap, seen in calls:
        assert cap == (None if task_id in seen else capped)
    assert {cap for _, cap, _ in calls} == {None, capped}


def test_the_flat_agents_reached_goals_survive_a_checkpoint_or_come_from_its_buffer(tmp_path):
    config = capped_dqn()
    trainer = build_trainer('dqn', config, ['clean_stove', 'make_soup'], seed=0,
                            out_dir=tmp_path / 'run')
    store_the_plan(trainer, 'clean_stove')
    stove = trainer.train_tasks[0]
    trainer.goals_seen = {stove.id}
    trainer.save()
    resumed = build_trainer('dqn', config, ['clean_stove', 'make_soup'], seed=0,
                            out_dir=tmp_path / 'run', resume=True)
    assert resumed.goals_seen == {stove.id}
    state = checkpoint.load(trainer.save(tmp_path / 'older.pt'))
    del state['goals_seen']  # a checkpoint from before the switch
    fresh = build_trainer('dqn', config, ['clean_stove', 'make_soup'], seed=0)
    fresh._restore_agent(state, tmp_path / 'older.pt', resume=False)
    assert fresh.goals_seen == {stove.id}


@pytest.mark.parametrize('changes', [{'num_envs': 4}, {'q': {'count_optimism': False}}])
def test_cap_unsolved_is_refused_without_one_optimistic_environment(changes):
    config = load_hparams('dqn_main', 'dqn')
    if 'q' in changes:
        changes = {'q': dataclasses.replace(config.q, count_optimism=False)}
    with pytest.raises(ValueError, match='cap_unsolved'):
        dataclasses.replace(config, cap_unsolved=True, **changes)

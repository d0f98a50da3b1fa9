"""The neural hierarchy's efficiency switches (the hrl_fast set).

The prior master, shared counts, relabelled episodes with return bounds, per-step
updates, and a bit-identical resume.
"""

from config_helpers import changed_set
import numpy as np
import pytest
from shortening_helpers import record_stored_models
import torch

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import load_hparams
from hrl_agent.learn.dqn import QLearner
from hrl_agent.learn.policy import task_id_of
from hrl_agent.learn.replay import ReplayBuffer
from hrl_agent.learn.trainers import build_trainer
from kitchen_sim import Planner
from kitchen_sim.vocabulary import Action

torch.set_num_threads(1)


def fast(**changes):
    """hrl_fast with small networks and short cycles (the switches as the set has them)."""
    small = {'collect_steps': 200, 'master_updates': 5, 'subpolicy_updates': 5,
             'subpolicy': {'hidden_sizes': [32, 32], 'buffer_size': 5000},
             'master': {'hidden_sizes': [16, 16], 'buffer_size': 2000}}
    return changed_set('hrl_fast', 'hrl', small, **changes)


def test_a_fresh_master_ranks_the_subpolicies_by_their_own_values():
    trainer = build_trainer('hrl', fast(), ['make_tea'], seed=0)
    trainer.run(max_steps=600)
    agent = trainer.agent
    master = agent.reset_master(trainer.old_tasks[0].id, cycle=99)
    _, obs, obs_t = trainer._observe(trainer._start_state(), trainer.old_tasks[0].id)
    expected = agent.subpolicy_values(obs[None])[0]
    np.testing.assert_allclose(master.values_one(obs_t).numpy(), expected, rtol=1e-6)
    # the prior is each sub-policy's best acting value: untried actions at untried_value
    for k, learner in enumerate(agent.subpolicies):
        assert expected[k] == learner.acting_values(obs[None]).max()
    assert expected.max() >= trainer.config.subpolicy.untried_value or \
        not learner.untried(obs[None]).any()


@pytest.mark.parametrize('shared', [True, False])
def test_the_prior_over_many_rows_is_each_subpolicys_own_acting_values(shared):
    """The K sub-policies' values computed with one encoding and one set of masks."""
    trainer = build_trainer('hrl', fast(shared_counts=shared), ['make_tea'], seed=0)
    trainer.run(max_steps=600)
    agent = trainer.agent
    obs_rows = np.stack(agent.subpolicy_replay[trainer.old_tasks[0].id].gather(
        np.arange(200)).obs)
    for action in range(1, 29):  # sub-policy 1 knows every action but 0 there as a no-op
        agent.subpolicies[1].mark_self_loop(obs_rows[0], action)
    agent.subpolicies[2].mark_tried(obs_rows[1], 7)
    expected = np.stack([learner.acting_values(obs_rows).max(axis=1)
                         for learner in agent.subpolicies], axis=1)
    np.testing.assert_array_equal(agent.subpolicy_values(obs_rows), expected)


def test_the_master_learns_a_correction_on_top_of_the_prior():
    trainer = build_trainer('hrl', fast(), ['make_tea'], seed=0)
    trainer.run(max_steps=2500)  # steps are stored when their (1000-step) episode ends
    master = trainer.agent.masters[trainer.old_tasks[0].id]
    assert master.updates > 0
    assert master.online[-1].weight.abs().sum() > 0  # moved off the zero start


def test_shared_counts_are_one_table_and_survive_a_checkpoint(tmp_path):
    trainer = build_trainer('hrl', fast(shared_counts=True, subpolicy_batch_by_k=False),
                            ['make_tea'], seed=0, out_dir=tmp_path / 'run')
    trainer.run(max_steps=400)
    subs = trainer.agent.subpolicies
    assert all(learner.counts is subs[0].counts for learner in subs)
    obs = np.full(29, 7, np.uint8)
    subs[2].mark_tried(obs, 3)
    assert not subs[0].untried(obs[None])[0, 3]
    trainer.save()
    resumed = build_trainer('hrl', fast(shared_counts=True, subpolicy_batch_by_k=False),
                            ['make_tea'], seed=0, out_dir=tmp_path / 'run', resume=True)
    again = resumed.agent.subpolicies
    assert all(learner.counts is again[0].counts for learner in again)
    assert not again[1].untried(obs[None])[0, 3]


def test_per_k_counts_stay_apart_without_shared_counts():
    trainer = build_trainer('hrl', fast(shared_counts=False), ['make_tea'], seed=0)
    subs = trainer.agent.subpolicies
    obs = np.full(29, 7, np.uint8)
    subs[0].mark_tried(obs, 3)
    assert subs[1].untried(obs[None])[0, 3]


def test_relabelled_episodes_fill_every_task_buffer_with_its_own_reward_and_bound():
    trainer = build_trainer('hrl', fast(), ['clean_stove', 'make_soup'], seed=0)
    trainer.run(max_steps=3000)
    replay = trainer.agent.subpolicy_replay
    ids = [task.id for task in trainer.old_tasks]
    assert all(len(replay[task_id]) > 0 for task_id in ids)
    # each task's buffer holds the steps of the other task's cycles too
    assert sum(replay[task_id].added for task_id in ids) > trainer.steps
    for task_id in ids:
        buffer = replay[task_id]
        size = len(buffer)
        ended = buffer.terminated[:size]
        # a goal step's known return is its own reward (+100 and the step's)
        np.testing.assert_allclose(buffer.bound[:size][ended], buffer.reward[:size][ended])
        assert np.isfinite(buffer.bound[:size]).sum() >= ended.sum()


def test_per_step_updates_train_every_subpolicy_while_collecting():
    trainer = build_trainer('hrl', fast(master_updates=0, subpolicy_updates=0),
                            ['make_tea'], seed=0)
    trainer.run(max_steps=2500)
    # blocks are empty (I = 0): every update came after a step
    assert all(learner.updates > 0 for learner in trainer.agent.subpolicies)


@pytest.mark.parametrize('reminds, every, new_task_every', [
    (0, 1, 0), (2, 1, 0), (2, 3, 0), (2, 1, 3), (2, 5, 3)])
def test_per_step_reminds_train_every_subpolicy_on_the_old_tasks(tmp_path, reminds, every,
                                                                 new_task_every):
    first = build_trainer('hrl', fast(), ['make_tea'], seed=0, out_dir=tmp_path / 'tea')
    first.run(max_steps=1200)
    first.save()
    # no blocks, no per-step updates on the new task: only the per-step reminds update,
    # after every step whose count is a multiple of the new task's period (when set)
    config = fast(master_updates=0, subpolicy_updates=0, subpolicy_updates_per_step=0,
                  remind_updates_per_step=reminds, step_update_every=every,
                  new_task_step_update_every=new_task_every)
    every = new_task_every or every
    trainer = build_trainer('hrl', config, ['make_tea'], new_task='make_soup', seed=0,
                            init_checkpoint=tmp_path / 'tea')
    before = [learner.updates for learner in trainer.agent.subpolicies]
    trainer.run(max_steps=trainer.steps + 300)
    done = [learner.updates - start for learner, start in zip(trainer.agent.subpolicies, before)]
    assert trainer.steps > 3 * every
    assert done == [reminds * (trainer.steps // every)] * len(done)


def test_retraining_a_master_leaves_the_subpolicies_and_their_counts_alone():
    trainer = build_trainer('hrl', fast(), ['make_tea'], seed=0)
    trainer.run(max_steps=600)
    subs = trainer.agent.subpolicies
    before = [[p.detach().clone() for p in learner.online.parameters()] for learner in subs]
    tried = [learner.counts.tried.copy() for learner in subs]
    added = trainer.agent.subpolicy_replay[trainer.old_tasks[0].id].added
    trainer.retrain_master('make_tea', cycles=1)
    for learner, weights, flags in zip(subs, before, tried):
        assert all(torch.equal(a, b) for a, b in zip(weights, learner.online.parameters()))
        np.testing.assert_array_equal(flags, learner.counts.tried[:len(flags)])
    assert trainer.agent.subpolicy_replay[trainer.old_tasks[0].id].added == added


def test_hrl_fast_resumes_bit_identically(tmp_path):
    config = fast()
    whole = build_trainer('hrl', config, ['make_tea'], seed=1, out_dir=tmp_path / 'w')
    whole.run(max_steps=1000)
    part = build_trainer('hrl', config, ['make_tea'], seed=1, out_dir=tmp_path / 'p')
    part.run(max_steps=400)
    part.save()
    resumed = build_trainer('hrl', config, ['make_tea'], seed=1, out_dir=tmp_path / 'p',
                            resume=True)
    resumed.run(max_steps=1000)
    a = checkpoint.load(whole.save(tmp_path / 'a.pt'))
    b = checkpoint.load(resumed.save(tmp_path / 'b.pt'))
    assert a['steps'] == b['steps']
    for sub_a, sub_b in zip(a['subpolicies'], b['subpolicies']):
        for name, tensor in sub_a['online'].items():
            assert torch.equal(tensor, sub_b['online'][name]), name


def planned_path(trainer, task) -> ReplayBuffer:
    """The planner's episode for ``task`` from the start as a remembered path (k cycling)."""
    world = trainer.world
    plan = Planner(world).plan(world.initial_state(), task)
    path = ReplayBuffer(len(plan), world.observe(0, 0).size)
    for i, (state, action) in enumerate(zip(plan.states, plan.actions)):
        obs = world.observe(state, task.id)
        path.add(obs, action, 0.0, obs, False, option=i % trainer.agent.num_subpolicies)
    return path


@pytest.mark.parametrize('changes', [
    {'remind_masters': True}, {'remind_masters': False},  # the paths train old masters
    {'settle_ways': True, 'path_margin_weight': 10.0}])
def test_a_lifelong_stage_with_remembered_paths_resumes_bit_identically(tmp_path, changes):
    short = {'collect_steps': 100, 'env': {'max_episode_steps': 100}}  # cycles end on time
    first = build_trainer('hrl', fast(**short), ['make_soup'], seed=1,
                          out_dir=tmp_path / 'first')
    first.run(max_steps=400)
    config = fast(remind_paths=True, **changes, **short)

    def stage(name, resume=False):
        trainer = build_trainer('hrl', config, ['make_soup'], new_task='make_tea', seed=1,
                                init_checkpoint=tmp_path / 'first', out_dir=tmp_path / name,
                                resume=resume)
        soup = trainer.old_tasks[0]
        if not resume:  # so short a first stage leaves make_soup unsolved: give it a path
            assert soup.id not in trainer.old_paths
            trainer.old_paths[soup.id] = planned_path(trainer, soup)
        return trainer
    whole = stage('whole')
    progress = []
    whole.run(max_steps=300, on_progress=progress.append)
    if config['settle_ways']:  # the planned path's choices had to be settled
        assert any(p['settle_rounds'] for p in progress)
    part = stage('part')
    part.run(max_steps=100)
    part.save()
    resumed = stage('part', resume=True)
    assert resumed.old_paths.keys() == whole.old_paths.keys()
    resumed.run(max_steps=300)
    a = checkpoint.load(whole.save(tmp_path / 'a.pt'))
    b = checkpoint.load(resumed.save(tmp_path / 'b.pt'))
    assert a['steps'] == b['steps']
    soup = str(whole.old_tasks[0].id)
    for net_a, net_b in [(x['online'], y['online']) for x, y in
                         zip(a['subpolicies'], b['subpolicies'])] + \
            [(a['masters'][soup]['online'], b['masters'][soup]['online'])]:
        for name, tensor in net_a.items():
            assert torch.equal(tensor, net_b[name]), name


def repeats_while_others_were_left(trainer) -> int:
    """Steps that repeated an action from an observation within an episode.

    Only repeats while some action was neither taken there in that episode nor a known
    costly no-op count.
    """
    buffer = trainer.agent.master_replay[trainer.old_tasks[0].id]
    assert len(buffer) == trainer.steps
    loops = trainer.agent.subpolicies[0].loops(buffer.obs[:len(buffer)])
    repeats, length, taken = 0, 0, {}
    for i in range(len(buffer)):
        actions = taken.setdefault(buffer.obs[i].tobytes(), np.zeros(29, np.bool_))
        action = int(buffer.action[i])
        repeats += bool(actions[action] and not (actions | loops[i]).all())
        actions[action] = True
        length += 1
        if buffer.terminated[i] or length == trainer.config.env.max_episode_steps:
            length, taken = 0, {}
    return repeats


@pytest.mark.parametrize('avoid', [True, False])
def test_avoid_repeats_takes_no_action_twice_from_an_observation_in_an_episode(avoid):
    trainer = build_trainer('hrl', fast(avoid_repeats=avoid, collect_steps=1,
                                        master={'buffer_size': 10000}),
                            ['make_pancakes'], seed=0)
    trainer.run(max_steps=4000)  # cycles of one whole episode each (finish_episode)
    assert (repeats_while_others_were_left(trainer) == 0) == avoid


def test_load_policy_acts_as_the_trainer_greedy_policy(tmp_path):
    from hrl_agent.learn.policy import load_policy
    trainer = build_trainer('hrl', fast(), ['make_tea', 'make_pancakes'], seed=0,
                            out_dir=tmp_path / 'run')
    trainer.run(max_steps=3000)
    path = trainer.save()
    policy = load_policy(path)
    act = trainer.greedy_act()
    rng = np.random.default_rng(0)
    states = [trainer._start_state()]
    for _ in range(300):  # states along a random walk, each seen by both tasks
        states.append(trainer.world.step(states[-1], int(rng.integers(29)))[0])
    checked = 0
    for state in states:
        for task in trainer.old_tasks:
            if task.id not in trainer.agent.masters:
                continue
            obs = trainer.world.observe(state, task.id).astype(np.float32)
            master = trainer.agent.masters[task.id]
            expected = master.values_one(torch.from_numpy(obs)[None]).numpy()
            np.testing.assert_allclose(policy.masters[task.id](obs), expected, rtol=1e-4,
                                       atol=1e-4)
            k, action = act(obs)
            if np.sort(expected)[-1] - np.sort(expected)[-2] > 1e-3:
                assert policy.master_action(obs) == k
            assert policy.subpolicy_action(k, obs) == action or np.isclose(
                *np.sort(policy.subpolicies[k](obs))[-2:], atol=1e-4)
            checked += 1
    assert checked >= 300


def test_negative_per_step_reminds_are_refused_naming_the_key():
    with pytest.raises(ValueError, match='remind_updates_per_step'):
        load_hparams(fast(remind_updates_per_step=-1), 'hrl')


def test_a_step_update_period_below_one_is_refused_naming_the_key():
    with pytest.raises(ValueError, match='step_update_every'):
        load_hparams(fast(step_update_every=0), 'hrl')
    with pytest.raises(ValueError, match='new_task_step_update_every'):
        load_hparams(fast(new_task_step_update_every=-1), 'hrl')


def test_the_new_tasks_period_leaves_joint_training_alone():
    runs = []
    for period in (0, 4):  # algorithm 2 trains as without the switch, update for update
        trainer = build_trainer('hrl', fast(new_task_step_update_every=period), ['make_tea'],
                                seed=0)
        trainer.run(max_steps=2500)  # steps are stored when their (1000-step) episode ends
        runs.append([(learner.updates, [p.detach().clone() for p in learner.online.parameters()])
                     for learner in trainer.agent.subpolicies])
    for (updates, weights), (again, same) in zip(*runs):
        assert updates == again > 0
        assert all(torch.equal(a, b) for a, b in zip(weights, same))


def test_polishing_deviates_to_untried_actions_only_once_the_threshold_is_met(monkeypatch):
    trainer = build_trainer('hrl', fast(polish_deviation=1.0), ['make_tea'], seed=0)
    calls = []
    original = QLearner.deviation

    def recording(self, obs, exclude, rng):
        choice = original(self, obs, exclude, rng)
        calls.append(choice)
        return choice
    monkeypatch.setattr(QLearner, 'deviation', recording)
    trainer.run(max_steps=150)
    assert not trainer.tracker.reached and calls == []
    trainer.tracker.threshold_steps = trainer.steps  # as if make_tea had met it
    before = trainer.steps
    trainer.run(max_steps=before + 150)
    assert len(calls) == trainer.steps - before  # every step, with probability 1
    assert any(choice is not None for choice in calls)


def test_a_deviation_is_an_untried_allowed_action_and_none_once_all_were_tried():
    trainer = build_trainer('hrl', fast(), ['make_tea'], seed=0)
    learner = trainer.agent.subpolicies[0]
    obs = trainer._observe(trainer.world.initial_state(), trainer.train_tasks[0].id)[1]
    rng = np.random.default_rng(0)
    for action in range(5):
        learner.mark_tried(obs, action)
    exclude = np.zeros(learner.num_actions, np.bool_)
    exclude[8] = True
    seen = {learner.deviation(obs, exclude, rng) for _ in range(300)}
    assert seen == set(range(5, learner.num_actions)) - {8}
    exclude[5:] = True  # every untried action excluded: any of them
    assert {learner.deviation(obs, exclude, rng) for _ in range(300)} == \
        set(range(5, learner.num_actions))
    for action in range(learner.num_actions):
        learner.mark_tried(obs, action)
    assert learner.deviation(obs, None, rng) is None


def subpolicy_rating_action_3_at_50():
    """A sub-policy whose network gives action 3 the value 50 and every other 0, at the start."""
    trainer = build_trainer('hrl', fast(), ['make_tea'], seed=0)
    learner = trainer.agent.subpolicies[0]
    _, obs, obs_t = trainer._observe(trainer.world.initial_state(), trainer.train_tasks[0].id)
    with torch.no_grad():
        learner.online[-1].bias.zero_()
        learner.online[-1].weight.zero_()
        learner.online[-1].bias[3] = 50.0
    return learner, obs, obs_t


def test_the_floor_keeps_an_untried_actions_network_value_where_it_is_higher():
    learner, obs, obs_t = subpolicy_rating_action_3_at_50()  # untried action 3 at 50
    rng = np.random.default_rng(0)
    picks = {learner.optimistic_greedy(obs, obs_t, rng) for _ in range(50)}
    assert len(picks) > 1  # every untried action at untried_value: a tie
    assert {learner.optimistic_greedy(obs, obs_t, rng, floor=True) for _ in range(20)} == {3}


@pytest.mark.parametrize('deviation', [-0.1, 1.5])
def test_a_polish_deviation_outside_zero_to_one_is_refused(deviation):
    with pytest.raises(ValueError, match='polish_deviation'):
        load_hparams(fast(polish_deviation=deviation), 'hrl')


def test_polishing_resumes_bit_identically(tmp_path):
    config = fast(polish_deviation=0.5)
    whole = build_trainer('hrl', config, ['clean_stove'], seed=1, out_dir=tmp_path / 'w')
    part = build_trainer('hrl', config, ['clean_stove'], seed=1, out_dir=tmp_path / 'p')
    for trainer in (whole, part):  # polishing from the start (the tracker is checkpointed)
        trainer.tracker.threshold_steps = 0
    whole.run(max_steps=1200)
    part.run(max_steps=600)
    part.save()
    resumed = build_trainer('hrl', config, ['clean_stove'], seed=1, out_dir=tmp_path / 'p',
                            resume=True)
    resumed.run(max_steps=1200)
    assert resumed.tracker.reached
    a = checkpoint.load(whole.save(tmp_path / 'a.pt'))
    b = checkpoint.load(resumed.save(tmp_path / 'b.pt'))
    assert a['steps'] == b['steps'] and a['polish_rng'] == b['polish_rng']
    for sub_a, sub_b in zip(a['subpolicies'], b['subpolicies']):
        for name, tensor in sub_a['online'].items():
            assert torch.equal(tensor, sub_b['online'][name]), name


def test_a_cap_ranks_every_tried_action_below_the_untried_ones():
    learner, obs, obs_t = subpolicy_rating_action_3_at_50()  # tried, far above untried's 1
    for action in range(6):
        learner.mark_tried(obs, action)
    rng = np.random.default_rng(0)
    assert {learner.optimistic_greedy(obs, obs_t, rng) for _ in range(20)} == {3}
    cap = 0.95 * learner.config.untried_value
    assert {learner.optimistic_greedy(obs, obs_t, rng, cap=cap) for _ in range(200)} == \
        set(range(6, learner.num_actions))
    for action in range(learner.num_actions):  # all tried: the cap ties them, 3 among them
        learner.mark_tried(obs, action)
    assert 3 in {learner.optimistic_greedy(obs, obs_t, rng, cap=cap) for _ in range(200)}


def test_cap_unsolved_needs_count_optimism():
    with pytest.raises(ValueError, match='cap_unsolved'):
        load_hparams(fast(cap_unsolved=True, subpolicy={'count_optimism': False}), 'hrl')


def store_planned_episode(trainer, task):
    """Store the planner's episode for ``task`` as if collected (relabelled as the run does)."""
    world = trainer.world
    plan = Planner(world).plan(world.initial_state(), task)
    trainer._store_episode(task, [(state, 0, action, world.step(state, action)[0], False)
                                  for state, action in zip(plan.states, plan.actions)])


def test_cap_unsolved_caps_a_task_until_its_goal_is_stored(monkeypatch):
    """Capped steps until an episode (own or relabelled) reaches the goal, none after."""
    short = {'collect_steps': 100, 'env': {'max_episode_steps': 100}}  # many cycles
    trainer = build_trainer('hrl', fast(cap_unsolved=True, **short),
                            ['clean_stove', 'make_soup'], seed=0)
    caps = []
    original = QLearner.optimistic_greedy

    def recording(self, obs, obs_t, rng, exclude=None, floor=False, cap=None):
        if self.num_actions == 29:
            caps.append((task_id_of(obs), cap))
        return original(self, obs, obs_t, rng, exclude, floor, cap)
    monkeypatch.setattr(QLearner, 'optimistic_greedy', recording)
    stove, soup = trainer.train_tasks
    trainer.run(max_steps=400)
    assert not trainer.goal_known
    capped = trainer.config.subpolicy.gamma * trainer.config.subpolicy.untried_value
    assert {cap for _, cap in caps} == {capped}
    store_planned_episode(trainer, stove)  # clean_stove's way; make_soup's goal not on it
    assert trainer.goal_known == {stove.id}
    caps.clear()
    trainer.run(max_steps=2000)
    assert {(task, cap) for task, cap in caps} == {(stove.id, None), (soup.id, capped)}


def test_the_goals_known_survive_a_checkpoint_and_come_from_the_buffers_without_one(tmp_path):
    config = fast(cap_unsolved=True)
    trainer = build_trainer('hrl', config, ['clean_stove', 'make_soup'], seed=0,
                            out_dir=tmp_path / 'run')
    trainer.run(max_steps=200)
    store_planned_episode(trainer, trainer.train_tasks[1])  # make_soup
    trainer.save()
    assert trainer.goal_known == {trainer.train_tasks[1].id}
    resumed = build_trainer('hrl', config, ['clean_stove', 'make_soup'], seed=0,
                            out_dir=tmp_path / 'run', resume=True)
    assert resumed.goal_known == trainer.goal_known
    state = checkpoint.load(trainer.save(tmp_path / 'older.pt'))
    del state['goal_known']  # a checkpoint from before the switch
    fresh = build_trainer('hrl', config, ['clean_stove', 'make_soup'], seed=0)
    fresh._restore_agent(state, tmp_path / 'older.pt', resume=False)
    assert fresh.goal_known == trainer.goal_known


def store_padded_episode(trainer, task) -> int:
    """Store the planner's episode for ``task`` with two needless fetches; returns its length.

    (A fetch cannot be undone, so no stored way skips them as it would skip a loop.)
    """
    world = trainer.world
    plan = Planner(world).plan(world.initial_state(), task)
    actions = list(plan.actions)
    door = actions.index(Action.OPEN_DOOR)
    actions[door + 1:door + 1] = [Action.GET_TEA, Action.GET_SOUP_JAR]
    episode, state = [], world.initial_state()
    for action in actions:
        after = world.step(state, action)[0]
        episode.append((state, 0, action, after, False))
        state = after
    trainer._store_episode(task, episode)
    return len(actions)


def test_shorten_ways_stores_a_shorter_way_counts_its_steps_and_keeps_it(tmp_path):
    config = fast(imprint_new_way=True, shorten_ways=True)
    trainer = build_trainer('hrl', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run')
    stove = trainer.train_tasks[0]
    padded = store_padded_episode(trainer, stove)  # the buffer's only way, and moves
    start = trainer.world.initial_state()
    assert len(trainer._best_stored_way(stove, start)) == padded
    steps = trainer.steps
    way = trainer._known_way(stove, start)
    optimal = Planner(trainer.world).distance(start, stove.id)
    assert optimal <= len(way) < padded
    assert trainer.steps - steps == trainer.shortening_steps > 0
    assert trainer.shortened == {stove.id: len(way)}
    assert len(trainer._best_stored_way(stove, start)) == len(way)  # stored as an episode
    assert trainer._known_way(stove, start) == way
    assert trainer.steps - steps == trainer.shortening_steps  # not shortened again
    trainer.save()
    resumed = build_trainer('hrl', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run',
                            resume=True)
    assert (resumed.shortened, resumed.shortening_steps) == \
        (trainer.shortened, trainer.shortening_steps)
    later = build_trainer('hrl', config, ['clean_stove'], new_task='make_soup', seed=0,
                          init_checkpoint=tmp_path / 'run', out_dir=tmp_path / 'later')
    assert (later.shortened, later.shortening_steps) == (trainer.shortened, 0)


def test_near_cell_guesses_refuted_are_kept_across_shortenings_resumes_and_stages(tmp_path):
    config = fast(imprint_new_way=True, shorten_ways=True, shorten_near_cells=True)
    trainer = build_trainer('hrl', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run')
    stove = trainer.train_tasks[0]
    padded = store_padded_episode(trainer, stove)
    start = trainer.world.initial_state()
    assert len(trainer._known_way(stove, start)) < padded
    refuted = set(trainer.refuted_cells)
    assert refuted  # guesses near the cabinet and the stove that failed
    trainer.save()
    resumed = build_trainer('hrl', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run',
                            resume=True)
    later = build_trainer('hrl', config, ['clean_stove'], new_task='make_soup', seed=0,
                          init_checkpoint=tmp_path / 'run', out_dir=tmp_path / 'later')
    assert resumed.refuted_cells == later.refuted_cells == refuted
    from hrl_agent.learn import checkpoint
    path = tmp_path / 'run' / 'checkpoint.pt'
    state = checkpoint.load(path, 'hrl')
    state['refuted_cells'] = [[1, 2]]  # a row without its action
    checkpoint.save(path, 'hrl', state)
    with pytest.raises(ValueError, match='refuted_cells'):
        build_trainer('hrl', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run',
                      resume=True)
    plain = build_trainer('hrl', fast(imprint_new_way=True, shorten_ways=True),
                          ['clean_stove'], seed=0)
    store_padded_episode(plain, plain.train_tasks[0])
    plain._known_way(plain.train_tasks[0], start)
    assert plain.refuted_cells == set()  # without near cells each shortening has its own


@pytest.mark.parametrize('pairs', [False, True])
def test_shorten_pairs_lets_the_shortener_move_pairs_of_steps(monkeypatch, pairs):
    from hrl_agent.learn import trainer as trainer_module
    made = []

    class Recorded(trainer_module.WayShortener):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self.move_pairs)
    monkeypatch.setattr(trainer_module, 'WayShortener', Recorded)
    config = fast(imprint_new_way=True, shorten_ways=True, shorten_pairs=pairs)
    trainer = build_trainer('hrl', config, ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    padded = store_padded_episode(trainer, stove)
    assert len(trainer._known_way(stove, trainer.world.initial_state())) < padded
    assert made == [pairs]


@pytest.mark.parametrize('all_tasks', [False, True])
def test_shorten_all_tasks_reads_the_model_from_every_tasks_buffer(monkeypatch, all_tasks):
    seen = record_stored_models(monkeypatch)
    config = fast(imprint_new_way=True, shorten_ways=True, shorten_all_tasks=all_tasks)
    trainer = build_trainer('hrl', config, ['clean_stove', 'make_soup'], seed=0)
    stove, soup = trainer.train_tasks
    padded = store_padded_episode(trainer, stove)
    store_padded_episode(trainer, soup)
    sizes = {task.id: len(trainer.agent.subpolicy_replay[task.id]) for task in (stove, soup)}
    assert len(trainer._known_way(stove, trainer.world.initial_state())) < padded
    assert seen == [(sizes[stove.id], sum(sizes.values()) if all_tasks else None)]


@pytest.mark.parametrize('near_cells', [False, True])
def test_shorten_near_cells_reaches_the_shorteners_model(monkeypatch, near_cells):
    seen = record_stored_models(monkeypatch, near_cells=True)
    config = fast(imprint_new_way=True, shorten_ways=True, shorten_near_cells=near_cells)
    trainer = build_trainer('hrl', config, ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    padded = store_padded_episode(trainer, stove)
    assert len(trainer._known_way(stove, trainer.world.initial_state())) < padded
    assert [entry[-1] for entry in seen] == [near_cells]


@pytest.mark.parametrize('key', ['shorten_pairs', 'shorten_all_tasks',
                                 'shorten_near_cells'])
def test_a_shortening_switch_without_shorten_ways_is_refused(key):
    with pytest.raises(ValueError, match=key):
        load_hparams(fast(**{key: True}), 'hrl')


def test_without_shorten_ways_the_stored_way_is_recorded_as_it_is():
    trainer = build_trainer('hrl', fast(imprint_new_way=True), ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    padded = store_padded_episode(trainer, stove)
    steps = trainer.steps
    assert len(trainer._known_way(stove, trainer.world.initial_state())) == padded
    assert trainer.steps == steps and trainer.shortening_steps == 0


@pytest.mark.parametrize('changes', [{'shorten_ways': True}, {'imprint_on_success': True},
                                     {'imprint_new_way': True, 'shorten_budget': 0},
                                     {'guard_stage_ways': True}])
def test_shorten_ways_or_imprint_on_success_without_a_recorded_way_is_refused(changes):
    key = 'shorten_budget' if 'shorten_budget' in changes else next(iter(changes))
    with pytest.raises(ValueError, match=key):
        load_hparams(fast(**changes), 'hrl')


def test_a_shortening_cut_by_its_budget_while_it_gained_is_taken_up_again():
    trainer = build_trainer('hrl', fast(imprint_new_way=True, shorten_ways=True,
                                        shorten_budget=72), ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    padded = store_padded_episode(trainer, stove)
    start = trainer.world.initial_state()
    first = trainer._known_way(stove, start)
    assert len(first) < padded and trainer.shortening_steps == 72
    assert stove.id not in trainer.shortened  # cut while it gained
    second = trainer._known_way(stove, start)
    assert len(second) < len(first) and 72 < trainer.shortening_steps < 2 * 72
    assert trainer.shortened == {stove.id: len(second)}
    spent = trainer.shortening_steps
    assert trainer._known_way(stove, start) == second and trainer.shortening_steps == spent


def test_a_tasks_first_way_is_imprinted_when_its_first_success_is_stored(monkeypatch):
    trainer = build_trainer('hrl', fast(imprint_cycle_way=True, imprint_on_success=True,
                                        collect_steps=3000), ['clean_stove'], seed=0)
    seen = []
    original = trainer._finish_episode

    def finishing(task, solved):
        seen.append((trainer.cycle, solved, trainer.imprinted_way is not None))
        original(task, solved)
    monkeypatch.setattr(trainer, '_finish_episode', finishing)
    trainer.run(max_steps=3000)  # one cycle
    first = next(i for i, (_, solved, _) in enumerate(seen) if solved)
    assert not any(imprinted for _, _, imprinted in seen[:first])
    assert all(cycle == 0 and imprinted for cycle, _, imprinted in seen[first:])


def near_once_met(**changes):
    return fast(imprint_new_way=True, shorten_ways=True, shorten_near_cells=True,
                near_cells_once_met=True, **changes)


def meet_threshold(trainer, task):
    for _ in range(100):
        trainer.tracker.record(task.id, True, trainer.steps, 0.0)
    assert trainer.tracker.reached


def test_near_cell_guesses_wait_for_the_threshold_then_one_pass_shortens_with_them(
        monkeypatch):
    seen = record_stored_models(monkeypatch, near_cells=True)
    trainer = build_trainer('hrl', near_once_met(settle_ways=True), ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    trainer.agent.reset_master(stove.id, 0)
    padded = store_padded_episode(trainer, stove)
    start = trainer.world.initial_state()
    before = trainer._known_way(stove, start)
    assert len(before) < padded and [entry[-1] for entry in seen] == [False]
    assert not trainer._finishing_due() and trainer.refuted_cells == set()
    meet_threshold(trainer, stove)
    trainer.greedy_solved_steps = trainer._greedy_checked_at = trainer.steps
    assert trainer._finishing_due()
    progress = trainer._finish_ways()
    assert [entry[-1] for entry in seen] == [False, True]  # shortened again, with guesses
    assert progress['finishing_pass'] and progress['way_lengths'] == {
        stove.name: trainer.shortened[stove.id]}
    assert trainer.shortened[stove.id] <= len(before)
    assert trainer.ways_finished_at == trainer.steps and not trainer._finishing_due()
    assert trainer.greedy_solved_steps is None and trainer._greedy_checked_at is None
    optimal = Planner(trainer.world).distance(start, stove.id)
    assert len(trainer._best_stored_way(stove, start)) >= optimal


@pytest.mark.parametrize('finish_cap, rounds', [(0, 2), (4, 4), (50, 7)])
def test_the_finishing_pass_settles_up_to_its_own_cap_and_the_cycles_up_to_theirs(
        finish_cap, rounds):
    trainer = build_trainer('hrl', near_once_met(settle_ways=True, settle_max_updates=2,
                                                 finish_settle_max_updates=finish_cap),
                            ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    trainer.agent.reset_master(stove.id, 0)
    store_padded_episode(trainer, stove)
    meet_threshold(trainer, stove)
    behind = []

    def run(jobs):  # a way stays behind for seven rounds, then every one leads
        behind.append(len(jobs))
        return [1.0 if len(behind) <= 7 else 0.0] * len(jobs)
    trainer._updates.run = run
    assert trainer._finish_ways()['settle_rounds'] == rounds
    assert len(behind) == rounds + (rounds == 7) and all(behind)
    trainer._imprint(stove)
    behind.clear()
    assert trainer._settle_ways(stove) == 2  # a cycle's settling keeps settle_max_updates


def test_a_negative_finishing_cap_is_refused_by_name():
    with pytest.raises(ValueError, match='finish_settle_max_updates'):
        load_hparams(near_once_met(settle_ways=True, finish_settle_max_updates=-1), 'hrl')


@pytest.mark.parametrize('once_met', [False, True])
def test_a_run_stopped_at_the_threshold_waits_for_the_finishing_pass(once_met):
    config = near_once_met() if once_met else fast(
        imprint_new_way=True, shorten_ways=True, shorten_near_cells=True)
    trainer = build_trainer('hrl', config, ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    meet_threshold(trainer, stove)
    progress = []
    trainer.run(max_steps=10 ** 6, on_progress=progress.append, stop_at_threshold=True)
    assert [p.get('finishing_pass', False) for p in progress] == ([True] if once_met else [])
    assert trainer.cycle == 0  # stopped at the threshold, after the pass where one is due


@pytest.mark.parametrize('end_cycle', [False, True])
def test_a_cycle_can_end_its_collection_at_the_episode_meeting_the_threshold(monkeypatch,
                                                                             end_cycle):
    trainer = build_trainer('hrl', fast(env={'max_episode_steps': 50}), ['clean_stove'], seed=0)
    stove = trainer.train_tasks[0]
    tracker = trainer.tracker
    for _ in range(74):  # one success short of the threshold
        tracker.record(stove.id, True, 0, 0.0)
    record = tracker.record
    monkeypatch.setattr(tracker, 'record', lambda task_id, solved, steps, elapsed_s: record(
        task_id, True, steps, elapsed_s))  # the next episode meets it, whatever its end
    progress = []
    status = trainer.run(max_steps=1, on_progress=progress.append, stop_at_threshold=True,
                         end_cycle_at_threshold=end_cycle)
    assert status['threshold_steps'] == 50 and trainer.cycle == 1
    lengths = progress[0]['episode_lengths']
    assert lengths == ([50] if end_cycle else [50] * 4) and status['steps'] == sum(lengths)
    # a cycle that starts with the threshold met (awaiting greedy episodes) runs in full
    trainer.run(max_steps=status['steps'] + 1, on_progress=progress.append,
                stop_at_threshold=False, end_cycle_at_threshold=end_cycle)
    assert progress[-1]['episode_lengths'] == [50] * 4


def test_the_finishing_pass_is_kept_on_resume_and_not_carried_to_a_later_stage(tmp_path):
    config = near_once_met()
    trainer = build_trainer('hrl', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run')
    meet_threshold(trainer, trainer.train_tasks[0])
    trainer.run(max_steps=10 ** 6, stop_at_threshold=True)
    assert trainer.ways_finished_at == trainer.steps
    resumed = build_trainer('hrl', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run',
                            resume=True)
    assert resumed.ways_finished_at == trainer.ways_finished_at
    assert not resumed._finishing_due()
    later = build_trainer('hrl', config, [], new_task='make_soup', seed=0,
                          init_checkpoint=tmp_path / 'run')
    assert later.ways_finished_at is None
    path = tmp_path / 'run' / 'checkpoint.pt'
    state = checkpoint.load(path, 'hrl')
    state['ways_finished_at'] = 'soon'
    checkpoint.save(path, 'hrl', state)
    with pytest.raises(ValueError, match='ways_finished_at'):
        build_trainer('hrl', config, ['clean_stove'], seed=0, out_dir=tmp_path / 'run',
                      resume=True)


def test_near_cells_once_met_without_near_cells_is_refused():
    with pytest.raises(ValueError, match='near_cells_once_met'):
        load_hparams(fast(imprint_new_way=True, shorten_ways=True, near_cells_once_met=True),
                     'hrl')

"""The hierarchical agent: buffers filter, master reset, remind, growth."""

import dataclasses

from config_helpers import changed_set
import numpy as np
import pytest
import torch

from hrl_agent.learn.config import load_hparams
from hrl_agent.learn.hrl import HierarchicalAgent, master_init_seed
from hrl_agent.learn.hrl_trainer import HRLTrainer
from hrl_agent.learn.networks import init_network, q_network
from hrl_agent.learn.schedules import epsilon
from hrl_agent.learn.trainers import build_trainer
from kitchen_sim import Planner


def smoke(**changes):
    return changed_set('smoke', 'hrl', **changes)


def weights(learner):
    return [p.detach().clone() for p in learner.online.parameters()]


class RecordingRng:
    """A numpy Generator that records the uniform draws (the eps-greedy coin flips)."""

    def __init__(self, rng):
        self.rng = rng
        self.draws = []

    def random(self):
        value = self.rng.random()
        self.draws.append(value)
        return value

    def __getattr__(self, name):
        return getattr(self.rng, name)


def test_exploratory_master_steps_stay_out_of_the_subpolicy_buffer(world):
    trainer = build_trainer('hrl', smoke(cycles=1, master={'eps_decay': 100}),
                            ['clean_stove'], world=world)
    trainer.rng = RecordingRng(trainer.rng)
    trainer.run()
    # each step draws the master's coin, then the sub-policy's
    master_draws = trainer.rng.draws[0::2]
    explored = [draw < epsilon(step, 1.0, 0.1, 100) for step, draw in enumerate(master_draws)]
    assert len(explored) == 100 and 0 < sum(explored) < 100
    master_buffer = trainer.agent.master_replay[1]
    sub_buffer = trainer.agent.subpolicy_replay[1]
    assert len(master_buffer) == 100
    kept = [i for i, e in enumerate(explored) if not e]
    assert len(sub_buffer) == len(kept)
    for field in ('obs', 'reward', 'next_obs', 'option', 'terminated'):
        assert np.array_equal(getattr(sub_buffer, field)[:len(kept)],
                              getattr(master_buffer, field)[kept])


@pytest.mark.parametrize('eps, expected', [(1.0, 0), (0.0, 100)])
def test_filter_extremes(world, eps, expected):
    trainer = build_trainer('hrl', smoke(cycles=1, master={'eps_start': eps, 'eps_end': eps}),
                            ['make_tea'], world=world)
    trainer.run()
    assert len(trainer.agent.master_replay[2]) == 100
    assert len(trainer.agent.subpolicy_replay[2]) == expected


def test_master_is_reset_to_a_fresh_seeded_init_every_cycle(world):
    trainer = build_trainer('hrl', smoke(master_updates=0), ['make_tea'], world=world, seed=4)
    seen = []
    for cycle in range(3):
        trainer.run(max_steps=100 * (cycle + 1))
        assert trainer.status()['cycles'] == cycle + 1
        current = weights(trainer.agent.masters[2])
        fresh = q_network(29, (16,), 2)
        init_network(fresh, torch.Generator().manual_seed(master_init_seed(4, 2, cycle)))
        assert all(torch.equal(a, b) for a, b in zip(current, fresh.parameters()))
        seen.append(current)
    assert not torch.equal(seen[0][0], seen[1][0])
    assert not torch.equal(seen[1][0], seen[2][0])


def test_remind_trains_every_subpolicy_on_old_task_data(world, tmp_path):
    first = build_trainer('hrl', smoke(cycles=8), ['make_tea', 'clean_stove'], world=world,
                          out_dir=tmp_path)
    first.run()
    trainer = build_trainer('hrl', smoke(cycles=1), ['make_tea', 'clean_stove'],
                            new_task='make_soup', init_checkpoint=tmp_path, world=world)
    trainer.run()
    sampled = []
    for task_id in (1, 2, 3):
        buffer = trainer.agent.subpolicy_replay[task_id]
        original = buffer.sample_indices
        buffer.sample_indices = (
            lambda orig, t: lambda *a, **k: sampled.append(t) or orig(*a, **k))(original, task_id)
    before = [weights(s) for s in trainer.agent.subpolicies]
    result = trainer.remind()
    after = [weights(s) for s in trainer.agent.subpolicies]
    assert set(result['losses']) == {'make_tea', 'clean_stove'}
    for old, new in zip(before, after):
        assert not torch.equal(old[0], new[0])
    k = trainer.agent.num_subpolicies
    assert sorted(set(sampled)) == [1, 2]
    assert len(sampled) == 2 * 20 * k  # tasks x I_phi x one minibatch per sub-policy


def test_snapshot_reminds_pull_the_old_values_back_to_the_stages_start(world, tmp_path):
    first = build_trainer('hrl', smoke(cycles=8), ['make_tea'], world=world,
                          out_dir=tmp_path / 'first')
    first.run()

    def drifted_then_reminded(target):
        """The mean gap to the stage's start on make_tea's buffer: drifted, then reminded."""
        config = smoke(cycles=2, remind_target=target)
        trainer = build_trainer('hrl', config, ['make_tea'], new_task='make_soup',
                                world=world, init_checkpoint=tmp_path / 'first',
                                out_dir=tmp_path / target)
        learner = trainer.agent.subpolicies[0]
        start = [p.detach().clone() for p in learner.online.parameters()]
        buffer = trainer.agent.subpolicy_replay[trainer.old_tasks[0].id]
        obs = buffer.gather(np.arange(len(buffer))).obs.astype(np.float32)
        with torch.no_grad():
            wanted = learner.online(torch.from_numpy(obs)).numpy()

        def gap():
            with torch.no_grad():
                return float(np.abs(learner.online(torch.from_numpy(obs)).numpy()
                                    - wanted).mean())
        generator = torch.Generator().manual_seed(3)
        with torch.no_grad():
            for parameter in learner.online.parameters():
                parameter.add_(0.05 * torch.randn(parameter.shape, generator=generator))
        drifted = gap()
        trainer.remind()
        return trainer, start, drifted, gap()
    trainer, start, drifted, snapshot_gap = drifted_then_reminded('snapshot')
    _, _, td_drifted, td_gap = drifted_then_reminded('td')
    assert td_drifted == drifted
    assert snapshot_gap < 0.7 * drifted and snapshot_gap < 0.7 * td_gap
    teachers = trainer.agent.remind_teachers
    assert len(teachers) == trainer.agent.num_subpolicies
    assert all(torch.equal(a, b) for a, b in zip(teachers[0].parameters(), start))
    assert all(not p.requires_grad for p in teachers[0].parameters())
    trainer.save()
    resumed = build_trainer('hrl', smoke(cycles=2, remind_target='snapshot'), ['make_tea'],
                            new_task='make_soup', world=world, resume=True,
                            init_checkpoint=tmp_path / 'first', out_dir=tmp_path / 'snapshot')
    assert all(torch.equal(a, b) for a, b in zip(resumed.agent.remind_teachers[0].parameters(),
                                                 start))


@pytest.mark.parametrize('reset', [False, True])
def test_reset_old_masters_hands_old_tasks_to_the_current_subpolicies(world, tmp_path, reset):
    changes = {'master_init': 'subpolicies', 'parallel_updates': False}
    first = build_trainer('hrl', smoke(cycles=8, **changes), ['make_tea'], world=world,
                          out_dir=tmp_path / 'first')
    first.run()
    tea = first.old_tasks[0].id
    trained = weights(first.agent.masters[tea])
    config = smoke(cycles=2, reset_old_masters=reset, **changes)
    trainer = build_trainer('hrl', config, ['make_tea'], new_task='make_soup', world=world,
                            init_checkpoint=tmp_path / 'first', out_dir=tmp_path / str(reset))
    master = trainer.agent.masters[tea]
    buffer = trainer.agent.master_replay[tea]
    obs = buffer.gather(np.arange(len(buffer))).obs
    correction = master.values_rows(obs) - trainer.agent.subpolicy_values(obs)
    if reset:
        assert np.abs(correction).max() < 1e-5
    else:
        assert all(torch.equal(a, b) for a, b in zip(weights(master), trained))
        assert np.abs(correction).max() > 1e-3


def test_remind_masters_trains_the_old_masters_and_leaves_the_rest_as_it_was(world, tmp_path):
    changes = {'master_init': 'subpolicies', 'parallel_updates': False,
               'remind_updates_per_step': 1}
    first = build_trainer('hrl', smoke(cycles=8, **changes), ['make_tea'], world=world,
                          out_dir=tmp_path / 'first')
    first.run()
    tea = first.old_tasks[0].id
    trained = weights(first.agent.masters[tea])

    def stage(remind_masters):
        config = smoke(cycles=3, remind_masters=remind_masters, **changes)
        trainer = build_trainer('hrl', config, ['make_tea'], new_task='make_soup',
                                world=world, init_checkpoint=tmp_path / 'first',
                                out_dir=tmp_path / str(remind_masters))
        progress = []
        trainer.run(on_progress=progress.append)
        return trainer, progress
    plain, _ = stage(False)
    reminded, progress = stage(True)
    assert plain.steps == reminded.steps
    for a, b in zip(plain.agent.subpolicies, reminded.agent.subpolicies):
        assert all(torch.equal(x, y) for x, y in zip(weights(a), weights(b)))
    assert all(torch.equal(a, b) for a, b in zip(weights(plain.agent.masters[tea]), trained))
    assert not all(torch.equal(a, b)
                   for a, b in zip(weights(reminded.agent.masters[tea]), trained))
    assert progress[-1]['remind']['master_losses']['make_tea'] is not None
    resumed = build_trainer('hrl', smoke(cycles=3, remind_masters=True, **changes),
                            ['make_tea'], new_task='make_soup', world=world, resume=True,
                            init_checkpoint=tmp_path / 'first', out_dir=tmp_path / 'True')
    assert resumed.master_remind_rng.bit_generator.state == \
        reminded.master_remind_rng.bit_generator.state


def test_remind_paths_records_the_old_greedy_episode_and_keeps_its_choices(
        world, tmp_path, monkeypatch):
    # cell inputs, as in hrl_fast: a path's neighbouring steps are far apart to the network
    changes = {'master_init': 'subpolicies', 'parallel_updates': False,
               'master': {'input_encoding': 'one_hot_cell'},
               'subpolicy': {'input_encoding': 'one_hot_cell'}}
    first = build_trainer('hrl', smoke(cycles=4, **changes), ['make_tea'], world=world,
                          out_dir=tmp_path / 'first')
    first.run()
    plan = Planner(world).plan(world.initial_state(), 'make_tea')
    moves = dict(zip(plan.states, plan.actions))

    def planned_greedy_act(trainer):  # a greedy policy that solves make_tea: the plan's
        def act(obs, step=None):
            return step % 2, moves[trainer.recorded_state(obs)]
        return act
    states = {}
    original_observe = world.observe

    def observe(state, task_id):
        obs = original_observe(state, task_id)
        states[obs.tobytes()] = state
        return obs
    monkeypatch.setattr(world, 'observe', observe)
    monkeypatch.setattr(HRLTrainer, 'recorded_state',
                        lambda self, obs: states[obs.tobytes()], raising=False)
    monkeypatch.setattr(HRLTrainer, 'greedy_act', planned_greedy_act)
    config = smoke(cycles=2, remind_paths=True, path_margin=0.5, **changes)
    trainer = build_trainer('hrl', config, ['make_tea'], new_task='make_soup', world=world,
                            init_checkpoint=tmp_path / 'first', out_dir=tmp_path / 'paths')
    tea = trainer.old_tasks[0].id
    path = trainer.old_paths[tea]
    assert len(path) == len(plan)
    assert path.action[:len(path)].tolist() == list(plan.actions)
    assert path.option[:len(path)].tolist() == [i % 2 for i in range(len(plan))]
    obs, ks, actions = path.obs[:len(path)], path.option[:len(path)], path.action[:len(path)]

    def lead(values, wanted):
        others = values.copy()
        others[np.arange(len(wanted)), wanted] = -np.inf
        return (values[np.arange(len(wanted)), wanted] - others.max(axis=1)).min()
    blocks = [trainer.remind()['path_losses']['make_tea'] for _ in range(40)]
    assert blocks[-1] < blocks[0]
    # the greedy episode's choices lead: the master's sub-policy, each sub-policy's action
    assert lead(trainer.agent.masters[tea].values_rows(obs), ks) > 0
    for k in (0, 1):
        assert lead(trainer.agent.subpolicies[k].values_rows(obs[ks == k]), actions[ks == k]) > 0
    trainer.save()
    resumed = build_trainer('hrl', config, ['make_tea'], new_task='make_soup', world=world,
                            resume=True, init_checkpoint=tmp_path / 'first',
                            out_dir=tmp_path / 'paths')
    assert resumed.old_paths[tea].action.tolist() == path.action.tolist()


def test_reset_old_masters_needs_masters_that_start_at_the_subpolicies():
    with pytest.raises(ValueError, match='reset_old_masters'):
        load_hparams(smoke(reset_old_masters=True, master_init='random'), 'hrl')


def test_remind_teachers_that_do_not_fit_are_refused(world):
    agent = HierarchicalAgent(load_hparams(smoke(), 'hrl'), 29, 29, seed=0)
    wrong = q_network(29, [8], 29).state_dict()
    with pytest.raises(ValueError, match='do not fit'):
        agent.freeze_remind_teachers([wrong] * agent.num_subpolicies)


def test_remind_shared_batch_samples_once_per_iteration(world):
    config = load_hparams(smoke(remind_shared_batch=True), 'hrl')
    agent = HierarchicalAgent(config, 29, 29, seed=0)
    rng = np.random.default_rng(0)
    buffer = agent.subpolicy_replay[1]
    for i in range(20):
        buffer.add(np.zeros(29), i % 29, 0.0, np.ones(29), False, option=i % 2)
    calls = []
    original = buffer.sample_indices
    buffer.sample_indices = lambda *a, **k: calls.append(1) or original(*a, **k)
    jobs = agent.remind_jobs(1, rng)
    assert len(jobs) == 2 and len(calls) == 1
    assert [job[0] for job in jobs] == agent.subpolicies and jobs[0][2] is jobs[1][2]


def test_subpolicy_batch_by_k(world):
    config = load_hparams(smoke(subpolicy_batch_by_k=True), 'hrl')
    agent = HierarchicalAgent(config, 29, 29, seed=0)
    rng = np.random.default_rng(0)
    for i in range(40):
        agent.master_replay[1].add(np.zeros(29), 0, 0.0, np.ones(29), False, option=1)
        agent.subpolicy_replay[1].add(np.zeros(29), 3, 0.0, np.ones(29), False, option=i % 2)
    agent.master(1)
    k, (learner, buffer, indices, relabel) = agent.subpolicy_job(1, rng)
    assert k == 1 and learner is agent.subpolicies[1] and not relabel
    assert (buffer.option[indices] == 1).all()


def test_add_subpolicy_keeps_weights_and_grows_masters(world):
    trainer = build_trainer('hrl', smoke(cycles=2), ['make_tea'], world=world)
    trainer.run()
    old_sub = [weights(s) for s in trainer.agent.subpolicies]
    master = trainer.agent.masters[2]
    obs = torch.rand(3, 29)
    with torch.no_grad():
        before = master.online(obs)
    assert trainer.add_subpolicy() == 3
    with torch.no_grad():
        after = trainer.agent.masters[2].online(obs)
    assert after.shape == (3, 3) and torch.allclose(after[:, :2], before)
    for old, sub in zip(old_sub, trainer.agent.subpolicies):
        assert all(torch.equal(a, b) for a, b in zip(old, weights(sub)))
    trainer.run(max_steps=10 ** 6)
    assert trainer.status()['num_subpolicies'] == 3


def test_config_num_subpolicies():
    config = dataclasses.replace(load_hparams('smoke', 'hrl'), num_subpolicies=4)
    agent = HierarchicalAgent(config, 29, 29, seed=1)
    assert agent.num_subpolicies == 4 and agent.master(2).num_actions == 4


def test_finish_episode_ends_cycles_at_episode_ends(world):
    progress = []
    for finish in (False, True):
        trainer = build_trainer('hrl', smoke(cycles=3, finish_episode=finish), ['make_tea'],
                                world=world)
        records = []
        trainer.run(on_progress=records.append)
        progress.append(records)
    cut, finished = progress
    assert [p['steps'] for p in cut] == [100, 200, 300]
    previous = 0
    for record in finished:
        collected = record['steps'] - previous
        assert collected >= 100 and sum(record['episode_lengths']) == collected
        previous = record['steps']


@pytest.mark.parametrize('since_reset', [True, False])
def test_master_epsilon_clock(world, since_reset):
    trainer = build_trainer('hrl', smoke(cycles=2, master_eps_since_reset=since_reset),
                            ['make_tea'], world=world)
    records = []
    trainer.run(on_progress=records.append)
    step_in_run = records[-1]['steps'] - 1  # the last step's epsilon
    clock = step_in_run - 100 if since_reset else step_in_run
    assert records[-1]['epsilons']['master'] == pytest.approx(epsilon(clock, 1.0, 0.1, 50))


def test_best_stored_paths_take_the_buffers_best_way_where_the_greedy_one_is_longer_or_fails(
        world, tmp_path):
    changes = {'master_init': 'subpolicies', 'parallel_updates': False}
    first = build_trainer('hrl', smoke(cycles=2, **changes), ['make_tea'], world=world,
                          out_dir=tmp_path / 'first')
    first.run()
    tea = world.recipes.task('make_tea')
    plan = Planner(world).plan(world.initial_state(), 'make_tea')
    buffer = first.agent.subpolicy_replay[tea.id]
    for state, action in zip(plan.states, plan.actions):  # an episode that took the plan
        next_state, reward, done = first._env_step(state, action, tea)
        buffer.add(first._observe(state, tea.id)[1], action, reward,
                   first._observe(next_state, tea.id)[1], done)
    first.save()
    greedy_length = first.evaluate(tasks=['make_tea'], episodes=1)['mean_length']['make_tea']
    assert greedy_length > len(plan)  # two smoke cycles: the greedy episode is longer or fails
    paths = {}
    for source in ('greedy', 'best_stored'):
        config = smoke(cycles=2, remind_paths=True, path_source=source, **changes)
        trainer = build_trainer('hrl', config, ['make_tea'], new_task='make_soup', world=world,
                                init_checkpoint=tmp_path / 'first', out_dir=tmp_path / source)
        paths[source] = trainer.old_paths.get(tea.id)
    if greedy_length >= 1000:
        assert paths['greedy'] is None  # not solved: nothing to keep
    path = paths['best_stored']
    assert len(path) == len(plan)  # the plan is a shortest way, so the best stored one is too
    state = world.initial_state()
    for i, action in enumerate(path.action[:len(path)]):
        assert np.array_equal(path.obs[i], first._observe(state, tea.id)[1])
        state = world.step(state, int(action))[0]
    assert tea.holds(state & world.fact_mask)
    assert set(path.option[:len(path)].tolist()) <= set(range(trainer.agent.num_subpolicies))


def store_soup_plan_and_count_imprints(trainer, world, monkeypatch):
    """Store the planner's make_soup episode in its sub-policy buffer; count imprint jobs.

    Returns the plan and the list that collects (task name, path length) of every
    ``_path_jobs`` call given an explicit path (an imprinted way, not an old task's path).
    """
    soup = world.recipes.task('make_soup')
    plan = Planner(world).plan(world.initial_state(), 'make_soup')
    buffer = trainer.agent.subpolicy_replay[soup.id]
    for state, action in zip(plan.states, plan.actions):
        next_state, reward, done = trainer._env_step(state, action, soup)
        buffer.add(trainer._observe(state, soup.id)[1], action, reward,
                   trainer._observe(next_state, soup.id)[1], done)
    imprinted = []
    original = HRLTrainer._path_jobs

    def counting(self, task, path=None):
        if path is not None:
            imprinted.append((task.name, len(path)))
        return original(self, task, path)
    monkeypatch.setattr(HRLTrainer, '_path_jobs', counting)
    return plan, imprinted


@pytest.mark.parametrize('cycle_way', [False, True])
def test_imprint_cycle_way_imprints_algorithm_2s_cycle_task_too(world, monkeypatch, cycle_way):
    config = smoke(cycles=2, collect_steps=50, master_init='subpolicies',
                   parallel_updates=False, subpolicy_updates_per_step=1, imprint_new_way=True,
                   imprint_cycle_way=cycle_way)
    trainer = build_trainer('hrl', config, ['make_soup'], world=world)
    plan, imprinted = store_soup_plan_and_count_imprints(trainer, world, monkeypatch)
    trainer.run(max_steps=60)
    if not cycle_way:  # imprint_new_way alone is algorithm 3's
        assert trainer.imprinted_way is None and not imprinted
        return
    assert len(trainer.imprinted_way) <= len(plan)  # the best stored way: the plan or shorter
    assert imprinted and {name for name, _ in imprinted} == {'make_soup'}
    assert len(imprinted) == trainer.steps


@pytest.mark.parametrize('guard', [False, True])
def test_guard_stage_ways_steps_on_the_other_tasks_way_in_every_cycle(world, monkeypatch,
                                                                      guard):
    config = smoke(cycles=6, collect_steps=50, master_init='subpolicies',
                   parallel_updates=False, subpolicy_updates_per_step=1,
                   imprint_cycle_way=True, guard_stage_ways=guard)
    trainer = build_trainer('hrl', config, ['make_soup', 'make_tea'], world=world)
    plan, imprinted = store_soup_plan_and_count_imprints(trainer, world, monkeypatch)
    cycles = []

    def on_progress(progress):
        cycles.append((progress['task'], [name for name, _ in imprinted]))
        imprinted.clear()
    trainer.run(on_progress=on_progress)
    # make_tea's cycles once make_soup has a master (its first cycle made it)
    first_soup = [task for task, _ in cycles].index('make_soup')
    tea = [names for task, names in cycles[first_soup:] if task == 'make_tea']
    assert tea, cycles
    if guard:  # one margin step on make_soup's way after each of the cycle's 50 steps
        assert all(names.count('make_soup') == 50 for names in tea)
        assert set(trainer.guarded_ways) <= {world.recipes.task('make_soup').id,
                                             world.recipes.task('make_tea').id}
    else:
        assert not any('make_soup' in names for names in tea) and not trainer.guarded_ways


def test_an_unknown_path_source_is_refused():
    with pytest.raises(ValueError, match='path_source'):
        load_hparams(smoke(path_source='shortest'), 'hrl')


def test_imprint_new_way_records_the_new_tasks_stored_way_each_cycle_and_steps_on_it(
        world, tmp_path, monkeypatch):
    changes = {'master_init': 'subpolicies', 'parallel_updates': False,
               'subpolicy_updates_per_step': 1}
    first = build_trainer('hrl', smoke(cycles=1, **changes), ['make_tea'], world=world,
                          out_dir=tmp_path / 'first')
    first.run()
    first.save()
    config = smoke(cycles=2, remind_paths=True, path_source='best_stored',
                   imprint_new_way=True, collect_steps=50, **changes)
    trainer = build_trainer('hrl', config, ['make_tea'], new_task='make_soup', world=world,
                            init_checkpoint=tmp_path / 'first', out_dir=tmp_path / 'new')
    plan, imprinted = store_soup_plan_and_count_imprints(trainer, world, monkeypatch)
    trainer.run(max_steps=trainer.steps + 60)
    assert trainer.imprinted_way is not None and len(trainer.imprinted_way) == len(plan)
    assert imprinted and set(imprinted) == {('make_soup', len(plan))}
    assert len(imprinted) == trainer.steps  # one margin step on it after every step


def test_count_optimism_counts_the_tried_actions_without_stored_episodes(world):
    # neither relabel nor a return bound: steps go to the buffers as they are collected
    config = smoke(cycles=1, subpolicy={'count_optimism': True}, shared_counts=True)
    assert not load_hparams(config, 'hrl').relabel
    trainer = build_trainer('hrl', config, ['make_tea'], world=world)
    trainer.run()
    assert trainer.agent.subpolicies[0].counts.tried.sum() > 0

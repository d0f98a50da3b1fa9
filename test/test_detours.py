"""Where a greedy episode's extra steps go (hrl_detours): the split adds up to the gap."""

import json

import pytest

from hrl_agent.lab import detours
from hrl_agent.learn.trainers import build_trainer
from kitchen_sim.planner import Planner
from kitchen_sim.vocabulary import ACTION_NAMES
from kitchen_sim.world import World


class Scripted:
    """A policy that plays a fixed action list, one action per step."""

    def __init__(self, actions):
        self.actions = [ACTION_NAMES.index(a) if isinstance(a, str) else a for a in actions]

    def act(self, obs, step):
        return 0, self.actions[min(step, len(self.actions) - 1)]


@pytest.fixture(scope='module')
def kitchen():
    world = World.load()
    return world, Planner(world), world.recipes.task('make_pancakes')


def test_a_shortest_plan_wastes_nothing(kitchen):
    world, planner, task = kitchen
    plan = planner.plan(world.initial_state(), task)
    record = detours.greedy_detours(world, Scripted(plan.actions), task, planner)
    assert record['solved'] and record['length'] == record['optimal'] == len(plan)
    assert record['gap'] == 0 and record['waste'] == dict.fromkeys(detours.KINDS, 0)


def test_each_kind_of_detour_is_counted_and_they_add_up_to_the_gap(kitchen):
    world, planner, task = kitchen
    plan = [ACTION_NAMES[a] for a in planner.plan(world.initial_state(), task).actions]
    at_cabinet = plan.index('open_door') + 1
    # an item no pancake needs, an inadequate action (flip with nothing in the pan) and a
    # step away and back
    detoured = plan[:at_cabinet] + ['get_tea', 'flip', 'move_right', 'move_left'] + \
        plan[at_cabinet:]
    record = detours.greedy_detours(world, Scripted(detoured), task, planner)
    assert record['solved'] and record['length'] == len(plan) + 4
    assert record['waste'] == {'move': 2, 'fact_change': 1, 'no_op': 1}
    assert sum(record['waste'].values()) == record['gap'] == 4
    assert record['wasted_fact_changes'] == {'get_tea': 1}


def test_an_unsolved_episode_has_no_split(kitchen):
    world, planner, task = kitchen
    record = detours.greedy_detours(world, Scripted(['flip']), task, planner, max_steps=50)
    assert not record['solved'] and record['length'] == 50 and 'waste' not in record


@pytest.mark.timeout(120)
def test_the_command_writes_every_task_of_a_trained_run(tmp_path, capsys):
    trainer = build_trainer('dqn_table', 'dqn_table', ['clean_stove', 'make_tea'], seed=0,
                            out_dir=tmp_path / 'run')
    trainer.run(max_steps=200000, stop_at_threshold=True)
    trainer.save()
    out = tmp_path / 'detours.json'
    assert detours.main([str(tmp_path / 'run'), '--out', str(out)]) == 0
    records = json.loads(out.read_text())['runs'][str(tmp_path / 'run')]
    evaluation = trainer.evaluate(episodes=1)
    assert {r['task'] for r in records} == {'clean_stove', 'make_tea'}
    for record in records:
        assert record['length'] == evaluation['mean_length'][record['task']]
        assert record['optimal'] == evaluation['optimal_length'][record['task']]
        if record['solved']:
            assert sum(record['waste'].values()) == record['gap']
    assert 'clean_stove:' in capsys.readouterr().out
    assert detours.main([str(tmp_path / 'none'), '--out', str(out)]) == 2
    assert detours.main([str(tmp_path / 'run'), '--max-steps', '0', '--out', str(out)]) == 2


@pytest.mark.timeout(180)
def test_a_neural_run_gets_the_best_way_its_stored_transitions_hold(tmp_path):
    trainer = build_trainer('dqn', 'dqn_main', ['clean_stove'], seed=1, out_dir=tmp_path / 'run')
    trainer.run(max_steps=3000)
    trainer.save()
    graph = detours.stored_graph(tmp_path / 'run')
    assert len(graph) > 0
    world, task = trainer.world, trainer.world.recipes.task('clean_stove')
    start = world.initial_state()
    way = graph.best_way(world.observe(start, task.id))
    assert way is not None  # 3,000 steps find clean_stove's goal on this seed
    state = start
    for action in way[:-1]:  # the stored way really is a way to the goal in the world
        state = world.step(state, action)[0]
        assert not task.holds(state & world.fact_mask)
    assert task.holds(world.step(state, way[-1])[0] & world.fact_mask)
    (record,) = detours.run_detours(tmp_path / 'run')
    assert record['known_length'] == len(way) >= record['optimal']
    table = build_trainer('dqn_table', 'dqn_table', ['clean_stove'], seed=0,
                          out_dir=tmp_path / 'table')
    table.run(max_steps=500)
    table.save()
    assert detours.stored_graph(tmp_path / 'table') is None

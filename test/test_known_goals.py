"""Which tasks' goals a run's known moves reached (hrl_known_goals)."""

import json

from test_frontier_walk import frontier_set

from hrl_agent.lab import known_goals
from hrl_agent.learn.trainers import build_trainer
from kitchen_sim.planner import Planner
from kitchen_sim.world import World


def test_a_goal_on_the_known_moves_is_counted_with_its_way_from_the_start(tmp_path, capsys):
    world = World.load()
    planner = Planner(world)
    trainer = build_trainer('hrl', frontier_set(), ['make_tea'], world=world,
                            out_dir=tmp_path / 'run')
    soup = world.recipes.task('make_soup')
    state = world.initial_state()
    plan = planner.plan(state, soup).actions
    for action in plan:
        next_state = world.step(state, action)[0]
        trainer.known_moves.add(state, action, next_state)
        state = next_state
    trainer.save()
    out = tmp_path / 'known.json'
    assert known_goals.main([str(tmp_path / 'run'), '--out', str(out)]) == 0
    found = json.loads(out.read_text())['runs'][str(tmp_path / 'run')]
    assert 'permanent' not in found
    records = {r['task']: r for r in found['tasks']}
    assert set(records) == {task.name for task in world.recipes.tasks}
    assert records['make_soup'] == {'task': 'make_soup', 'goal_states': 1,
                                    'known_way': len(plan), 'optimal': len(plan)}
    assert records['make_pasta']['goal_states'] == 0
    assert records['make_pasta']['known_way'] is None
    assert 'make_soup: 1 known goal states' in capsys.readouterr().out


def test_a_run_without_known_moves_is_refused(tmp_path, capsys):
    build_trainer('hrl', 'smoke', ['make_tea'], out_dir=tmp_path / 'run').save()
    assert known_goals.main([str(tmp_path / 'run'), '--out', str(tmp_path / 'f.json')]) == 2
    assert 'no known_moves' in capsys.readouterr().err
    assert known_goals.main([str(tmp_path / 'none'), '--out', str(tmp_path / 'f.json')]) == 2


def test_the_facts_never_undone_are_listed_with_their_counts(tmp_path, capsys):
    world = World.load()
    trainer = build_trainer('hrl', frontier_set(), ['make_tea'], world=world,
                            out_dir=tmp_path / 'run')
    milk = 1 << world.recipes.facts.index('has_milk')
    door = 1 << world.recipes.facts.index('cabinet_door_open')
    start = world.initial_state()
    states = [start | milk | door, start | milk, (start | milk) + (1 << world.num_facts)]
    for action, (state, next_state) in enumerate(zip([start] + states, states)):
        trainer.known_moves.add(state, action, next_state)  # the door closes, the milk stays
    trainer.save()
    out = tmp_path / 'known.json'
    assert known_goals.main([str(tmp_path / 'run'), '--permanent-after', '3',
                             '--out', str(out)]) == 0
    found = json.loads(out.read_text())['runs'][str(tmp_path / 'run')]
    assert found['permanent'] == {'has_milk': 3}
    assert 'permanent after 3' in capsys.readouterr().out
    assert known_goals.main([str(tmp_path / 'run'), '--permanent-after', '-1',
                             '--out', str(out)]) == 2

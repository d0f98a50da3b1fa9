"""``goal_walk`` (the known way to a known goal) and ``cycle_unmet_tasks``."""

from config_helpers import changed_set
import numpy as np
import pytest
from test_frontier_walk import dqn_frontier_set, frontier_set

from hrl_agent.learn.config import load_hparams
from hrl_agent.learn.graph import KnownMoves
from hrl_agent.learn.trainers import build_trainer
from kitchen_sim.vocabulary import Action


def test_distances_to_count_known_steps_back_from_the_wanted_states():
    moves = KnownMoves()
    for state, action, next_state in ((1, 0, 2), (2, 0, 3), (1, 1, 4), (4, 2, 3), (3, 1, 5),
                                      (6, 0, 1)):
        moves.add(state, action, next_state)
    moves.add(2, 0, 3)  # known already: no new edge
    assert len(moves) == moves.edges == 6
    distances = moves.distances_to(lambda state: state == 3)
    assert distances == {3: 0, 2: 1, 4: 1, 1: 2, 6: 3}  # 5 leads nowhere wanted
    rng = np.random.default_rng(0)
    assert {moves.step_towards(1, distances, np.random.default_rng(s))
            for s in range(20)} == {0, 1}  # two ways of two steps: ties drawn
    assert moves.step_towards(6, distances, rng) == 0
    assert moves.step_towards(3, distances, rng) is None  # there already
    assert moves.step_towards(5, distances, rng) is None  # no known way on
    assert moves.step_towards(7, distances, rng) is None  # never seen


def goal_set(**changes):
    return frontier_set(goal_walk=True, **changes)


def test_goal_walk_needs_the_frontier_walks_moves():
    with pytest.raises(ValueError, match='goal_walk'):
        load_hparams(goal_set(frontier_walk=False), 'hrl')
    with pytest.raises(ValueError, match='goal_walk'):
        load_hparams(dqn_frontier_set(goal_walk=True, frontier_walk=False), 'dqn')


def know_the_way(trainer, planner, task) -> tuple:
    """Record the planner's shortest way from the start as moves the run took; its actions."""
    world = trainer.world
    actions = planner.plan(world.initial_state(), task).actions
    state = world.initial_state()
    for action in actions:
        next_state = world.step(state, action)[0]
        trainer.known_moves.add(state, action, next_state)
        state = next_state
    assert task.holds(world.facts(state))
    return actions


def test_the_goal_step_follows_the_known_way_and_sees_new_moves(world, planner):
    trainer = build_trainer('hrl', goal_set(), ['make_tea'], world=world)
    task = world.recipes.task('make_tea')
    start = world.initial_state()
    way = know_the_way(trainer, planner, task)
    state = start
    for action in way:
        assert trainer._goal_step(state, task) == action
        state = world.step(state, action)[0]
    assert trainer._goal_step(state, task) is None  # at the goal
    detour = world.step(start, Action.MOVE_LEFT)[0]
    assert detour != start and trainer._goal_step(detour, task) is None  # no known way yet
    trainer.known_moves.add(detour, Action.MOVE_RIGHT, start)  # the cache must see it
    assert trainer._goal_step(detour, task) == Action.MOVE_RIGHT


def record_goal_steps(trainer, monkeypatch) -> list:
    """(step, the goal walk's answer) per call, filled as the run goes."""
    answers = []
    goal_step = trainer._goal_step
    monkeypatch.setattr(trainer, '_goal_step', lambda state, task: answers.append(
        (trainer.steps, goal_step(state, task))) or answers[-1][1])
    return answers


@pytest.mark.parametrize('walks', [True, False])
def test_collection_walks_to_a_known_goal_only_with_the_switch(world, planner, monkeypatch,
                                                               walks):
    config = goal_set(cycles=6, collect_steps=500) if walks else \
        frontier_set(cycles=6, collect_steps=500)
    trainer = build_trainer('hrl', config, ['make_tea'], world=world)
    task = world.recipes.task('make_tea')
    answers = record_goal_steps(trainer, monkeypatch)
    trainer.run(max_steps=500)
    know_the_way(trainer, planner, task)  # the goal becomes known, with a way from the start
    trainer.goal_known.add(task.id)
    solved = []
    finish = trainer._finish_episode
    monkeypatch.setattr(trainer, '_finish_episode', lambda task, done: solved.append(
        done) or finish(task, done))
    trainer.run()
    if walks:
        assert answers and all(action is not None for _, action in answers)
        assert solved and all(solved)  # every episode goes the way
    else:
        assert not answers


def test_the_flat_agent_walks_to_a_known_goal(world, planner, monkeypatch):
    trainer = build_trainer('dqn', dqn_frontier_set(goal_walk=True, episodes=4),
                            ['make_tea'], world=world)
    task = world.recipes.task('make_tea')
    answers = record_goal_steps(trainer, monkeypatch)
    know_the_way(trainer, planner, task)
    trainer.goals_seen.add(task.id)
    trainer.run()
    assert answers and all(action is not None for _, action in answers)
    assert trainer.tracker.success_rate(task.id) == 1.0


@pytest.mark.parametrize('unmet', [True, False])
def test_cycles_go_to_the_tasks_below_the_threshold(world, monkeypatch, unmet):
    trainer = build_trainer('hrl', changed_set('smoke', 'hrl', cycle_unmet_tasks=unmet),
                            ['make_tea', 'make_soup'], world=world)
    tea, soup = (world.recipes.task(name) for name in ('make_tea', 'make_soup'))
    for _ in range(100):
        trainer.tracker.record(tea.id, True, 0, 0.0)
    drawn = {trainer._draw_cycle_task().name for _ in range(30)}
    assert drawn == ({'make_soup'} if unmet else {'make_tea', 'make_soup'})
    for _ in range(100):
        trainer.tracker.record(soup.id, True, 0, 0.0)
    assert {trainer._draw_cycle_task().name for _ in range(30)} == {'make_tea', 'make_soup'}

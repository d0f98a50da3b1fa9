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


def known_goal_set(**changes):
    return goal_set(goal_from_known_moves=True, **changes)


def test_goals_from_known_moves_need_the_goal_walk():
    with pytest.raises(ValueError, match='goal_from_known_moves'):
        load_hparams(frontier_set(goal_from_known_moves=True), 'hrl')
    with pytest.raises(ValueError, match='goal_from_known_moves'):
        load_hparams(dqn_frontier_set(goal_from_known_moves=True), 'dqn')


def test_a_goal_is_seen_in_the_moves_known_before_and_in_each_step_recorded(world, planner):
    trainer = build_trainer('hrl', known_goal_set(), ['make_tea'], world=world)
    tea, soup = (world.recipes.task(name) for name in ('make_tea', 'make_soup'))
    start = world.initial_state()
    assert not trainer._goal_in_known_moves(soup)
    assert trainer._walk_step(start, soup, False) == trainer._frontier_step(start, soup)
    know_the_way(trainer, planner, tea)  # known before the task is first asked about
    state = start
    for action in planner.plan(start, soup).actions:  # steps the run takes from now on
        next_state = world.step(state, action)[0]
        trainer._record_move(state, action, next_state)
        state = next_state
    assert trainer._goal_in_known_moves(tea) and trainer._goal_in_known_moves(soup)
    way = planner.plan(start, soup).actions
    assert trainer._walk_step(start, soup, False) == way[0]
    off_the_moves = world.step(start, Action.MOVE_LEFT)[0]  # no known way from here
    assert trainer._walk_step(off_the_moves, soup, False) == \
        trainer._frontier_step(off_the_moves, soup)


@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
@pytest.mark.parametrize('from_moves', [True, False])
def test_a_new_task_whose_goal_the_last_stage_reached_is_walked_there_first(
        world, planner, tmp_path, monkeypatch, agent, from_moves):
    """The 4.1.4 case: an earlier stage's moves passed through make_soup's goal."""
    switches = {'goal_from_known_moves': from_moves}
    config = goal_set(**switches) if agent == 'hrl' else \
        dqn_frontier_set(goal_walk=True, episodes=1, **switches)
    first = build_trainer(agent, config, ['make_tea'], world=world, out_dir=tmp_path / 'first')
    first.run(max_steps=50)  # its buffers
    soup = world.recipes.task('make_soup')
    way = know_the_way(first, planner, soup)
    first.save()
    trainer = build_trainer(agent, config, ['make_tea'], new_task='make_soup', world=world,
                            init_checkpoint=tmp_path / 'first')
    ends = []
    finish = trainer._finish_episode
    monkeypatch.setattr(trainer, '_finish_episode', lambda task, done: ends.append(
        (task.name, done, trainer.steps)) or finish(task, done))
    trainer.run(max_steps=len(way))
    soup_ends = [end for end in ends if end[0] == 'make_soup']
    if from_moves:
        assert soup_ends[0] == ('make_soup', True, len(way))  # the first episode, the way
    else:
        assert not any(done for _, done, _ in soup_ends)

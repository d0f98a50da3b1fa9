"""The planner is exact: checked against a plain breadth-first search over primitive actions."""

import numpy as np
import pytest

from kitchen_sim import Planner, World
from kitchen_sim.rules import MOVE_ACTIONS
from kitchen_sim.vocabulary import Action, NUM_ACTIONS


def breadth_first(world, state, task, limit):
    """(distance, set of first actions of all shortest plans), or (None, None) past ``limit``.

    Independent of the planner: layer by layer over every primitive action of ``World.step``;
    each state carries the first actions of the shortest paths that reach it.
    """
    if task.holds(world.facts(state)):
        return 0, frozenset()
    layer, seen = {state: frozenset()}, {state}
    for depth in range(1, limit + 1):
        following = {}
        for current, firsts in layer.items():
            for action in range(NUM_ACTIONS):
                nxt, _, adequate = world.step(current, action)
                if not adequate or (nxt in seen and nxt not in following):
                    continue
                following[nxt] = following.get(nxt, frozenset()) | (firsts or {action})
        seen.update(following)
        goals = [firsts for s, firsts in following.items() if task.holds(world.facts(s))]
        if goals:
            return depth, frozenset().union(*goals)
        layer = following
    return None, None


def test_plans_are_valid_and_never_longer_than_canonical_with_walks(world, planner, canonical):
    for task in world.recipes.tasks:
        for cell in world.layout.kitchen_cells():
            state = world.initial_state(cell)
            plan = planner.plan(state, task)
            assert plan.states[0] == state and task.holds(world.facts(plan.states[-1]))
            for before, action, after in zip(plan.states, plan.actions, plan.states[1:]):
                assert world.step(before, action)[:3:2] == (after, True)
            assert len(plan) <= len(canonical(world, planner, task, cell))
            assert planner.distance(state, task.id) == len(plan)


@pytest.mark.timeout(120)
@pytest.mark.parametrize('task_name', ['clean_stove', 'make_soup'])
def test_no_shorter_plan_from_the_start(world, planner, task_name):
    task = world.recipes.task(task_name)
    state = world.initial_state()
    distance, firsts = breadth_first(world, state, task, 12)
    assert distance == planner.distance(state, task.id)
    assert firsts == planner.optimal_actions(state, task.id)


@pytest.mark.timeout(300)
def test_no_shorter_plan_from_mid_plan_states(world, planner):
    """From states 4..8 steps before the goal on a plan, for every task."""
    rng = np.random.default_rng(0)
    for task in world.recipes.tasks:
        cells = world.layout.kitchen_cells()
        cell = cells[rng.integers(len(cells))]
        plan = planner.plan(world.initial_state(cell), task)
        for remaining in (4, 8):
            state = plan.states[len(plan) - remaining]
            distance, firsts = breadth_first(world, state, task, remaining + 1)
            assert distance == remaining == planner.distance(state, task.id), task.name
            assert firsts == planner.optimal_actions(state, task.id), (task.name, remaining)


@pytest.mark.timeout(120)
def test_optimal_actions_off_the_plan(world, planner):
    """States one non-optimal step away from a plan still get the right distance and actions."""
    rng = np.random.default_rng(1)
    for task in world.recipes.tasks:
        plan = planner.plan(world.initial_state(), task)
        state = plan.states[len(plan) - 5]
        detours = [world.step(state, a)[0] for a in range(NUM_ACTIONS)
                   if world.step(state, a)[2] and a not in planner.optimal_actions(state, task.id)]
        detour = detours[rng.integers(len(detours))]
        distance, firsts = breadth_first(world, detour, task, 7)
        assert distance == planner.distance(detour, task.id), task.name
        assert firsts == planner.optimal_actions(detour, task.id), task.name


def test_goal_state_has_an_empty_plan(world, planner):
    plan = planner.plan(world.initial_state(), 'clean_stove')
    done = planner.plan(plan.states[-1], 'clean_stove')
    assert len(done) == 0 and done.states == (plan.states[-1],)
    assert planner.optimal_actions(plan.states[-1], 1) == frozenset()


def test_dead_end_has_no_plan(world, planner):
    """Milk whisked into the bowl and the batter poured: no omelette any more.

    Pancakes stay possible: the eggs and the mix fetched later go into the batter.
    """
    names = [Action.OPEN_DOOR, Action.GET_MILK, Action.CLOSE_DOOR, Action.MOVE_RIGHT,
             Action.GET_FRYING_PAN, Action.WHISK, Action.MOVE_DOWN, Action.ADD_AND_MIX]
    state = world.initial_state((2, 2))
    for action in names:
        state, _, adequate = world.step(state, int(action))
        assert adequate, action.name
    assert planner.plan(state, 'make_omelette') is None
    assert planner.plan(state, 'make_pancakes') is not None
    assert planner.distance(state, 5) is None
    assert planner.optimal_actions(state, 5) == frozenset()
    assert planner.plan(state, 'clean_stove') is not None  # the stove can still be cleaned


def test_do_nothing_cannot_be_planned(world, planner):
    with pytest.raises(ValueError, match='do_nothing'):
        planner.plan(world.initial_state(), 0)


def test_walk_is_a_shortest_move_sequence(world, planner):
    for source in world.layout.reachable:
        for target in world.layout.reachable:
            moves = planner.walk(source, target)
            assert set(moves) <= MOVE_ACTIONS
            state = world.initial_state(source)
            for move in moves:
                state = world.step(state, move)[0]
            assert world.cell(state) == target
            assert len(moves) == world.layout.shortest_moves(source)[target][0]


def test_a_blocking_unless_is_lifted_by_the_plan():
    """Batter on the stove is heated first, so boiling the water needs two heat_up."""
    world = World.load(extra_tasks=['make_boiled_water'])
    planner = Planner(world)
    facts = sum(world.recipes.fact_mask(f) for f in (
        'whisked', 'has_eggs', 'fire_on', 'saucepan_in_hand', 'saucepan_full'))
    state = world.encode((3, 3), facts)  # next to the stove
    task = world.recipes.task('make_boiled_water')
    distance, firsts = breadth_first(world, state, task, 5)
    assert distance == 3 == planner.distance(state, task.id)
    assert firsts == planner.optimal_actions(state, task.id) == {int(Action.HEAT_UP)}


COMPOSITES = {'tea_and_stove': ['make_tea', 'clean_stove'],
              'soup_and_stove': ['make_soup', 'clean_stove'],
              'omelette_and_stove': ['make_omelette', 'clean_stove'],
              'soup_and_omelette': ['make_soup', 'make_omelette'],
              'pancakes_and_stove': ['make_pancakes', 'clean_stove'],
              'soup_and_pasta': ['make_soup', 'make_pasta']}  # consistent, but no plan


@pytest.fixture(scope='module')
def composite_world():
    definitions = {'tasks': {name: {'id': 20 + i, 'goal': {'all_of': parts}}
                             for i, (name, parts) in enumerate(COMPOSITES.items())}}
    return World.load(extra_tasks=[definitions])


@pytest.mark.timeout(300)
def test_composite_goals_a_star_finds_the_uniform_cost_plans_length(composite_world):
    world = composite_world
    fast, plain = Planner(world), Planner(world, composite_heuristic=False)
    cells = world.layout.kitchen_cells()
    for name in COMPOSITES:
        for cell in (cells[0], cells[len(cells) // 2], cells[-1]):
            state = world.initial_state(cell)
            plan = fast.plan(state, name)
            expected = plain.plan(state, name)
            assert (plan is None) == (expected is None) == (name == 'soup_and_pasta'), name
            if plan is not None:
                assert len(plan) == len(expected), (name, cell)
                assert world.recipes.task(name).holds(world.facts(plan.states[-1]))


@pytest.mark.timeout(300)
def test_composite_goals_no_shorter_plan_from_mid_plan_states(composite_world):
    world = composite_world
    planner = Planner(world)
    for name in ['tea_and_stove', 'soup_and_omelette', 'pancakes_and_stove']:
        task = world.recipes.task(name)
        plan = planner.plan(world.initial_state(), task)
        for remaining in (4, 8):
            state = plan.states[len(plan) - remaining]
            distance, firsts = breadth_first(world, state, task, remaining + 1)
            assert distance == remaining == planner.distance(state, task.id), name
            assert firsts == planner.optimal_actions(state, task.id), (name, remaining)

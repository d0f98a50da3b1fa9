"""The observation is enough along good play (kitchen.md, rule engine item 4)."""

import collections

import pytest


def states_on_optimal_play(world, planner, task, cells):
    """States on the planner's plans from ``cells``, plus one optimal step off each of them."""
    on_plans = set()
    for cell in cells:
        on_plans.update(planner.plan(world.initial_state(cell), task).states)
    states = set(on_plans)
    for state in on_plans:
        for action in planner.optimal_actions(state, task.id):
            states.add(world.step(state, action)[0])
    return states


def aliased_without_common_action(world, planner, task, states):
    """Groups of states that look the same but share no optimal action."""
    groups = collections.defaultdict(list)
    for state in states:
        groups[world.observe(state, task.id).tobytes()].append(state)
    bad = []
    for group in groups.values():
        actions = [planner.optimal_actions(s, task.id) for s in group]
        if len(group) > 1 and not frozenset.intersection(*actions):
            bad.append([(world.cell(s), world.fact_names(s), sorted(a))
                        for s, a in zip(group, actions)])
    return bad


def check(world, planner, cells):
    for task in world.recipes.tasks:
        states = states_on_optimal_play(world, planner, task, cells)
        assert len(states) > 2 * len(cells)
        assert aliased_without_common_action(world, planner, task, states) == [], task.name


@pytest.mark.timeout(300)
def test_observation_is_enough_from_the_start(world, planner):
    check(world, planner, [world.layout.start])


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_observation_is_enough_from_every_kitchen_cell(world, planner):
    check(world, planner, world.layout.kitchen_cells())


def test_the_check_detects_aliasing(world, planner):
    """Hiding the observed flags makes distinct needs look alike: the check must say so."""
    task = world.recipes.task('make_tea')
    states = states_on_optimal_play(world, planner, task, [world.layout.start])

    class Blind:
        def observe(self, state, task_id):
            return world.observe(state, task_id)[:2]

        def __getattr__(self, name):
            return getattr(world, name)

    assert aliased_without_common_action(Blind(), planner, task, states)

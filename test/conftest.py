"""Shared fixtures of the kitchen world tests: one loaded world and planner per session."""

import pytest

from kitchen_sim import Planner, World
from kitchen_sim.vocabulary import ACTION_NAMES


@pytest.fixture(scope='session')
def world():
    """The default world: compact kitchen and the shipped recipes."""
    return World.load()


@pytest.fixture(scope='session')
def planner(world):
    """A planner over the default world (its distance cache is shared by the tests)."""
    return Planner(world)


def canonical_actions(world, planner, task, cell=None):
    """The task's canonical non-move sequence with the planner's shortest walks in between.

    Each appliance step walks to the nearest floor cell next to that appliance (ties broken
    by row, then column), then does its actions.
    """
    cell = cell or world.layout.start
    actions = []
    for appliance, names in task.canonical:
        targets = [c for c, near in world.layout.adjacent.items() if appliance in near]
        walks = world.layout.shortest_moves(cell)
        target = min((c for c in targets if c in walks),
                     key=lambda c: (walks[c][0], c[1], c[0]))
        actions += planner.walk(cell, target)
        actions += [ACTION_NAMES.index(name) for name in names]
        cell = target
    return actions


@pytest.fixture(scope='session')
def canonical():
    """Give the tests :func:`canonical_actions`."""
    return canonical_actions

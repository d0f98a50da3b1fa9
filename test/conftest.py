"""Shared fixtures of the kitchen world tests: one loaded world and planner per session."""

import pytest

from kitchen_sim import Planner, World


@pytest.fixture(scope='session')
def world():
    """The default world: compact kitchen and the shipped recipes."""
    return World.load()


@pytest.fixture(scope='session')
def planner(world):
    """A planner over the default world (its distance cache is shared by the tests)."""
    return Planner(world)

"""The epsilon schedule of eq. 2.16."""

import math

import pytest

from hrl_agent.learn.schedules import epsilon


def test_values():
    assert epsilon(0, 1.0, 0.1, 450) == pytest.approx(1.0)
    assert epsilon(450, 1.0, 0.1, 450) == pytest.approx(0.1 + 0.9 / math.e)
    assert epsilon(10 ** 9, 1.0, 0.1, 450) == pytest.approx(0.1)
    assert epsilon(5e5, 1.0, 0.1, 5e5) == pytest.approx(0.1 + 0.9 * math.exp(-1))


def test_monotone_decreasing():
    values = [epsilon(s, 1.0, 0.1, 1000) for s in range(0, 10000, 500)]
    assert all(a > b for a, b in zip(values, values[1:]))


@pytest.mark.parametrize('steps, decay', [(-1, 10), (0, 0), (5, -3)])
def test_refuses_bad_arguments(steps, decay):
    with pytest.raises(ValueError):
        epsilon(steps, 1.0, 0.1, decay)

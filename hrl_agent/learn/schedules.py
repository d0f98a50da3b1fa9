"""Exploration schedules."""

import math


def epsilon(steps: int, start: float, end: float, decay: float) -> float:
    """Exploration rate after ``steps`` steps, thesis eq. 2.16.

    ``eps = end + (start - end) * exp(-steps / decay)``.

    :param steps: steps taken so far (>= 0).
    :param decay: the decay constant eta (> 0).
    """
    if steps < 0:
        raise ValueError(f'steps must be >= 0, got {steps}')
    if decay <= 0:
        raise ValueError(f'decay must be > 0, got {decay}')
    return end + (start - end) * math.exp(-steps / decay)

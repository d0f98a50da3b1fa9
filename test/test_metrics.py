"""Metrics: threshold tracking, greedy evaluation against the planner, retention."""

import numpy as np
import pytest

from hrl_agent.learn.metrics import evaluate_policy, retention, successes_needed, SuccessTracker


def test_threshold_needs_75_of_the_last_100():
    tracker = SuccessTracker([1, 2], 0.75)
    assert successes_needed(0.75) == 75
    step = 0
    for _ in range(74):
        step += 10
        assert not tracker.record(1, True, step, step / 10)
    tracker.record(1, True, 760, 76.0)
    assert tracker.task_threshold_steps[1] == 760 and not tracker.reached
    for i in range(75):
        met = tracker.record(2, True, 1000 + i, 100.0 + i)
    assert met and tracker.threshold_steps == 1074 and tracker.threshold_time_s == 174.0
    assert tracker.success_rate(1) == 1.0


def test_window_forgets_old_episodes():
    tracker = SuccessTracker([1], 0.75)
    for _ in range(74):
        tracker.record(1, True, 0, 0)
    for _ in range(100):
        tracker.record(1, False, 0, 0)
    assert tracker.success_rate(1) == 0.0
    restored = SuccessTracker([1], 0.75)
    restored.load_state_dict(tracker.state_dict())
    assert restored.state_dict() == tracker.state_dict()


def test_optimal_policy_scores_accuracy_one_and_ratio_one(world, planner):
    tea = world.recipes.task('make_tea')

    plan = planner.plan(world.initial_state(), tea)
    steps = iter(plan.actions)
    result = evaluate_policy(world, lambda obs, step: (0, next(steps)), [tea], episodes=100,
                             planner=planner)
    assert result['accuracy']['make_tea'] == 1.0
    assert result['length_ratio']['make_tea'] == pytest.approx(1.0)
    assert result['mean_length']['make_tea'] == result['optimal_length']['make_tea']
    assert result['subpolicy_usage']['make_tea'] == [100 * len(plan)]


def test_failing_policy_and_random_starts(world, planner):
    tea = world.recipes.task('make_tea')
    result = evaluate_policy(world, lambda obs, step: (1, 0), [tea], episodes=4, max_steps=30,
                             random_start=True, rng=np.random.default_rng(0),
                             num_subpolicies=2, optimality=False)
    assert result['accuracy']['make_tea'] == 0.0 and result['length_ratio']['make_tea'] is None
    assert result['optimal_length']['make_tea'] is None
    assert result['distinct_episodes'] == 4 and result['subpolicy_usage']['make_tea'] == [0, 120]
    with pytest.raises(ValueError):
        evaluate_policy(world, lambda obs, step: (0, 0), [tea], episodes=0, planner=planner)


def test_retention():
    accuracy = {'a': 1.0, 'b': 0.74, 'c': 0.75}
    assert retention(accuracy, ['a', 'b', 'c']) == (2, 3)
    assert retention(accuracy, []) == (0, 0)

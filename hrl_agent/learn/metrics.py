"""The thesis's metrics (chapter 4): Time, Steps, Accuracy, Retention, and the optimality gap.

- Time and Steps: wall-clock seconds and environment steps from the start of training until
  every target task solved at least ``rho`` of its last 100 training episodes (tracked by
  ``SuccessTracker`` during training).
- Accuracy: the fraction of 100 greedy (epsilon 0) episodes per task that solve it.
- Retention: the old tasks whose greedy accuracy is still at least ``rho``, as k of n.
- Length ratio: mean greedy length of the solved episodes over the planner's optimal length.
"""

import collections
import math

import numpy as np

from kitchen_sim.vocabulary import REWARD_TASK_DONE

WINDOW = 100


def successes_needed(rho: float, window: int = WINDOW) -> int:
    """Successes out of ``window`` that meet the threshold (rho 0.75 -> 75)."""
    return math.ceil(rho * window - 1e-9)


class SuccessTracker:
    """Per-task outcomes of the last 100 training episodes, and when the threshold was met."""

    def __init__(self, target_tasks, rho: float):
        self.targets = [int(t) for t in target_tasks]
        self.rho = rho
        self.history = collections.defaultdict(lambda: collections.deque(maxlen=WINDOW))
        self.task_threshold_steps = {}  # task id -> first step its own threshold held
        self.threshold_steps = None     # first step all targets held at once
        self.threshold_time_s = None

    def record(self, task_id: int, solved: bool, steps: int, elapsed_s: float) -> bool:
        """Add one finished episode; True the first time every target meets the threshold."""
        self.history[task_id].append(bool(solved))
        needed = successes_needed(self.rho)
        if task_id not in self.task_threshold_steps and sum(self.history[task_id]) >= needed:
            self.task_threshold_steps[task_id] = steps
        if self.threshold_steps is None and all(
                sum(self.history[t]) >= needed for t in self.targets):
            self.threshold_steps, self.threshold_time_s = steps, elapsed_s
            return True
        return False

    def meets(self, task_id: int) -> bool:
        """Whether the task's last (up to) 100 episodes meet the threshold now."""
        return sum(self.history.get(task_id, ())) >= successes_needed(self.rho)

    @property
    def reached(self) -> bool:
        """Whether every target has met the threshold at some point."""
        return self.threshold_steps is not None

    def success_rate(self, task_id: int) -> float:
        """Fraction solved over the last (up to) 100 episodes; 0 before any."""
        history = self.history.get(task_id)
        return sum(history) / len(history) if history else 0.0

    def state_dict(self) -> dict:
        """JSON-able state."""
        return {'history': {str(t): [int(x) for x in h] for t, h in self.history.items()},
                'task_threshold_steps': {str(t): s for t, s in
                                         self.task_threshold_steps.items()},
                'threshold_steps': self.threshold_steps,
                'threshold_time_s': self.threshold_time_s}

    def load_state_dict(self, state: dict):
        """Restore from ``state_dict`` output."""
        self.history.clear()
        for task, outcomes in state['history'].items():
            self.history[int(task)].extend(bool(x) for x in outcomes)
        self.task_threshold_steps = {int(t): s for t, s in state['task_threshold_steps'].items()}
        self.threshold_steps = state['threshold_steps']
        self.threshold_time_s = state['threshold_time_s']


def greedy_episode(world, task, act, start_state: int, max_steps: int):
    """Run one episode with ``act(obs, step) -> (k, a)``; returns (solved, length, ks, reward).

    ``step`` is the number of actions taken so far (a committing master needs it).
    """
    state = start_state
    ks = []
    total = 0.0
    for length in range(1, max_steps + 1):
        k, action = act(world.observe(state, task.id), length - 1)
        ks.append(k)
        state, reward, _ = world.step(state, action)
        total += reward
        if task.holds(world.facts(state)):
            return True, length, ks, total + REWARD_TASK_DONE
    return False, max_steps, ks, total


def evaluate_policy(world, act, tasks, episodes: int = 100, max_steps: int = 1000,
                    random_start: bool = False, rng=None, num_subpolicies: int = 1,
                    planner=None, optimality: bool = True) -> dict:
    """Accuracy, lengths, optimality gap and sub-policy usage of a greedy policy.

    With a fixed start state the world and a greedy policy are deterministic, so every one
    of the ``episodes`` episodes is the same: it is run once and counted ``episodes`` times
    (``distinct_episodes`` says how many ran).

    :param act: ``act(obs, step) -> (k, a)``.
    :param tasks: ``Task`` objects.
    :param planner: a ``kitchen_sim.Planner`` for the optimal lengths (built if None).
    :param optimality: False skips the planner (``optimal_length``, ``length_ratio`` None).
    """
    if episodes < 1:
        raise ValueError(f'episodes must be >= 1, got {episodes}')
    if planner is None and optimality:
        from kitchen_sim.planner import Planner
        planner = Planner(world)
    rng = rng if rng is not None else np.random.default_rng(0)
    cells = world.layout.kitchen_cells()
    result = {key: {} for key in ('accuracy', 'mean_length', 'optimal_length', 'length_ratio',
                                  'mean_reward', 'subpolicy_usage', 'usage_by_step')}
    result['episodes'] = episodes
    result['distinct_episodes'] = episodes if random_start else 1
    for task in tasks:
        runs = []
        for _ in range(result['distinct_episodes']):
            cell = cells[rng.integers(len(cells))] if random_start else None
            start = world.initial_state(cell)
            runs.append((start,) + greedy_episode(world, task, act, start, max_steps))
        weight = episodes // len(runs)
        solved_ratios = []
        usage = np.zeros(num_subpolicies, np.int64)
        by_step = np.zeros((max(len(r[3]) for r in runs), num_subpolicies), np.int64)
        for start, solved, length, ks, _ in runs:
            np.add.at(usage, ks, weight)
            np.add.at(by_step, (np.arange(len(ks)), ks), weight)
            if solved and optimality:
                optimal = planner.distance(start, task.id)
                solved_ratios.append(length / optimal if optimal else 1.0)
        name = task.name
        result['accuracy'][name] = sum(r[1] for r in runs) / len(runs)
        result['mean_length'][name] = float(np.mean([r[2] for r in runs]))
        optimal = [planner.distance(r[0], task.id) for r in runs] if optimality else [None]
        result['optimal_length'][name] = (float(np.mean(optimal))
                                          if all(o is not None for o in optimal) else None)
        result['length_ratio'][name] = float(np.mean(solved_ratios)) if solved_ratios else None
        result['mean_reward'][name] = float(np.mean([r[4] for r in runs]))
        result['subpolicy_usage'][name] = usage.tolist()
        result['usage_by_step'][name] = (by_step / by_step.sum(axis=1, keepdims=True)).tolist()
    return result


def retention(accuracy: dict, old_tasks, rho: float = 0.75) -> tuple:
    """(k, n): how many of the n old tasks still have greedy accuracy >= rho."""
    old = list(old_tasks)
    kept = sum(1 for name in old if accuracy.get(name, 0.0) >= rho - 1e-9)
    return kept, len(old)


def subpolicy_usage(world, act, num_subpolicies, task, episodes, retrained=False,
                    random_start=True, seed=0, max_steps=1000) -> dict:
    """Share of greedy episodes choosing each sub-policy k at each timestep (figs 4.7, 4.8).

    :param world: the world the policy acts in.
    :param act: the greedy policy, ``act(obs, step) -> (k, action)``.
    :param num_subpolicies: K.
    :param task: the task name the episodes run.
    :param episodes: number of greedy (epsilon 0) episodes.
    :param retrained: whether the master was re-trained from scratch (figure 4.8b); recorded.
    :param random_start: start each episode on a random kitchen cell (from the fixed start
        every greedy episode is the same one).
    :param seed: seed of the start cells.
    :param max_steps: episode length cap.
    """
    result = evaluate_policy(world, act, [world.recipes.task(task)], episodes,
                             max_steps=max_steps, random_start=random_start,
                             rng=np.random.default_rng(seed),
                             num_subpolicies=num_subpolicies)
    return {'task': task, 'episodes': episodes, 'retrained_master': retrained,
            'random_start': random_start,
            'solved': int(round(result['accuracy'][task] * episodes)),
            'fraction': result['usage_by_step'][task]}

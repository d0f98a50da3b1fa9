"""The run folder's logs: a CSV file and a TensorBoard event file, fed by ``on_progress``.

The trainer calls ``on_progress(metrics)`` after every HRL cycle or DQN episode.
:class:`RunLogger` is that callable: it flattens the metrics into namespaced scalar keys
(``train/td_loss/q``, ``train/success_rate/make_pancakes``, ``hrl/subpolicy_usage/1``), writes
one CSV row and one TensorBoard step per call, logs every finished episode's reward and the
cumulative reward on an episode axis, and notes the step at which the trainer first reports
the success threshold reached. A resumed run appends to the same files and continues the
episode and cumulative-reward counters from their last rows.
"""

import csv
import math
import numbers
import os

CSV_NAME = 'progress.csv'
EPISODE_CSV_NAME = 'episodes.csv'
TENSORBOARD_DIR = 'tensorboard'

# Top-level metric names of the trainer and the namespace each goes under.
NAMESPACES = {
    'steps': 'time/steps',
    'episodes': 'time/episodes',
    'cycles': 'time/cycles',
    'elapsed_s': 'time/wall_s',
    'success_rate': 'train/success_rate',
    'threshold_reached': 'train/threshold_reached',
    'losses': 'train/td_loss',
    'epsilons': 'train/epsilon',
    'subpolicy_usage': 'hrl/subpolicy_usage',
    'subpolicy_updates': 'hrl/subpolicy_updates',
    'remind': 'hrl/remind',
    'algorithm': 'hrl/algorithm',
}
# Metrics that are per-episode lists: logged on the episode axis, not as scalars.
EPISODE_LISTS = ('episode_rewards', 'episode_lengths', 'episode_tasks')


def flatten(metrics: dict, namespaces: dict = None) -> dict:
    """Flatten nested metrics into ``{'a/b/c': float}``; non-numeric leaves are dropped.

    Lists become one key per index; ``subpolicy_usage`` (steps per sub-policy) becomes the
    fraction of the unit's steps under each sub-policy.

    :param metrics: the trainer's metrics dict (nested dicts and lists allowed).
    :param namespaces: top-level renames, default :data:`NAMESPACES`.
    """
    namespaces = NAMESPACES if namespaces is None else namespaces
    flat = {}

    def visit(prefix, value):
        if isinstance(value, dict):
            for key, sub in value.items():
                visit(f'{prefix}/{key}' if prefix else str(key), sub)
        elif isinstance(value, (list, tuple)):
            for index, sub in enumerate(value):
                visit(f'{prefix}/{index}', sub)
        elif isinstance(value, numbers.Number) and not isinstance(value, complex):
            flat[prefix] = float(value)
        elif hasattr(value, 'item') and getattr(value, 'ndim', None) == 0:
            flat[prefix] = float(value.item())

    for key, value in metrics.items():
        if key in EPISODE_LISTS:
            continue
        if key == 'subpolicy_usage' and sum(value):
            value = [count / sum(value) for count in value]
        visit(namespaces.get(key, key), value)
    return flat


class _GrowingCsv:
    """A CSV file whose header grows when a new column appears (the file is rewritten then)."""

    def __init__(self, path: str, first_columns: tuple):
        self.path = path
        self.columns = list(first_columns)
        if os.path.exists(path) and os.path.getsize(path) > 0:
            with open(path, newline='') as handle:
                header = next(csv.reader(handle), [])
            self.columns += [c for c in header if c not in self.columns]

    def last_row(self) -> dict:
        """The file's last row as a dict of strings ({} when empty or missing)."""
        if not os.path.exists(self.path):
            return {}
        last = {}
        with open(self.path, newline='') as handle:
            for last in csv.DictReader(handle):
                pass
        return dict(last)

    def append(self, row: dict):
        """Append one row; grow and rewrite the header if the row brings new columns."""
        new = [key for key in row if key not in self.columns]
        exists = os.path.exists(self.path) and os.path.getsize(self.path) > 0
        if new and exists:
            with open(self.path, newline='') as handle:
                old_rows = list(csv.DictReader(handle))
            self.columns += new
            with open(self.path, 'w', newline='') as handle:
                writer = csv.DictWriter(handle, self.columns)
                writer.writeheader()
                writer.writerows(old_rows)
        elif new:
            self.columns += new
        with open(self.path, 'a', newline='') as handle:
            writer = csv.DictWriter(handle, self.columns)
            if not exists:
                writer.writeheader()
            writer.writerow(row)


class RunLogger:
    """CSV and TensorBoard logging of one run folder; call it with each metrics dict.

    :param run_dir: the run folder (created if missing).
    :param tensorboard: write a TensorBoard event file under ``run_dir/tensorboard``.
    """

    def __init__(self, run_dir: str, tensorboard: bool = True):
        os.makedirs(run_dir, exist_ok=True)
        self.run_dir = run_dir
        self.progress = _GrowingCsv(os.path.join(run_dir, CSV_NAME),
                                    ('time/steps', 'time/wall_s'))
        self.episodes = _GrowingCsv(os.path.join(run_dir, EPISODE_CSV_NAME),
                                    ('episode', 'step', 'task', 'reward', 'cumulative_reward',
                                     'length'))
        last = self.progress.last_row()
        self.steps_to_threshold = _maybe_int(last.get('time/steps_to_threshold'))
        self.time_to_threshold = _maybe_float(last.get('time/time_to_threshold_s'))
        last_episode = self.episodes.last_row()
        self.episode_count = int(last_episode.get('episode') or 0)
        self.cumulative_reward = float(last_episode.get('cumulative_reward') or 0.0)
        self.latest = {}
        self._writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter
            self._writer = SummaryWriter(os.path.join(run_dir, TENSORBOARD_DIR))

    def __call__(self, metrics: dict):
        """Log one ``on_progress`` metrics dict."""
        step = int(metrics.get('steps', 0))
        self._log_episodes(metrics, step)
        scalars = flatten(metrics)
        if self.steps_to_threshold is None and metrics.get('threshold_reached'):
            self.steps_to_threshold = step
            self.time_to_threshold = float(metrics.get('elapsed_s', 0.0))
        scalars['time/steps'] = step
        scalars['train/cumulative_reward'] = self.cumulative_reward
        if self.steps_to_threshold is not None:
            scalars['time/steps_to_threshold'] = self.steps_to_threshold
            scalars['time/time_to_threshold_s'] = self.time_to_threshold
        self.latest = scalars
        self.progress.append(_format_row(scalars))
        if self._writer is not None:
            for key, value in scalars.items():
                if key not in ('time/steps',) and math.isfinite(value):
                    self._writer.add_scalar(key, value, step)

    def _log_episodes(self, metrics, step):
        rewards = list(metrics.get('episode_rewards') or [])
        lengths = list(metrics.get('episode_lengths') or [None] * len(rewards))
        # a unit of several tasks' episodes (num_envs) names each episode's task
        tasks = list(metrics.get('episode_tasks') or [metrics.get('task')] * len(rewards))
        for reward, length, task in zip(rewards, lengths, tasks):
            self.episode_count += 1
            self.cumulative_reward += float(reward)
            self.episodes.append({
                'episode': self.episode_count, 'step': step, 'task': task,
                'reward': float(reward), 'cumulative_reward': self.cumulative_reward,
                'length': length,
            })
            if self._writer is not None:
                self._writer.add_scalar('train/episode_reward', float(reward),
                                        self.episode_count)
                self._writer.add_scalar('train/cumulative_reward_per_episode',
                                        self.cumulative_reward, self.episode_count)

    def log_scalars(self, scalars: dict, step: int):
        """Write extra scalars (e.g. ``eval/accuracy/<task>``) to TensorBoard only."""
        if self._writer is not None:
            for key, value in scalars.items():
                self._writer.add_scalar(key, float(value), step)

    def close(self):
        """Flush and close the TensorBoard writer."""
        if self._writer is not None:
            self._writer.flush()
            self._writer.close()
            self._writer = None


def _format_row(scalars: dict) -> dict:
    return {k: (int(v) if float(v).is_integer() and abs(v) < 2 ** 53 else repr(v))
            for k, v in scalars.items()}


def _maybe_int(text):
    return None if text in (None, '') else int(float(text))


def _maybe_float(text):
    return None if text in (None, '') else float(text)


def summarize(run_dir: str, points: int = 20) -> dict:
    """Where a run folder stands, from its CSV: steps, wall time, success rates and a curve.

    :param points: how many (steps, success rates) points of the curve to keep, evenly spaced.
    """
    path = os.path.join(run_dir, CSV_NAME)
    if not os.path.isfile(path):
        raise ValueError(f'{run_dir}: no {CSV_NAME} (not a run folder, or nothing logged yet)')
    with open(path, newline='') as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        raise ValueError(f'{path}: no rows yet')
    prefix = 'train/success_rate/'
    tasks = [key[len(prefix):] for key in rows[0] if key.startswith(prefix)]

    def rates(row):
        return {task: _maybe_float(row.get(prefix + task)) for task in tasks}

    picks = sorted({round(i * (len(rows) - 1) / max(1, points - 1)) for i in range(points)})
    last = rows[-1]
    return {
        'run_dir': os.path.abspath(run_dir),
        'steps': _maybe_int(last['time/steps']),
        'episodes': _maybe_int(last.get('time/episodes')),
        'wall_s': _maybe_float(last.get('time/wall_s')),
        'success_rate_last_100': rates(last),
        'steps_to_threshold': _maybe_int(last.get('time/steps_to_threshold')),
        'time_to_threshold_s': _maybe_float(last.get('time/time_to_threshold_s')),
        'curve': [{'steps': _maybe_int(rows[i]['time/steps']), **rates(rows[i])}
                  for i in picks],
    }


def main(argv=None) -> int:
    """``python -m hrl_agent.lab.run_logging RUN_DIR``: print :func:`summarize` as JSON."""
    import argparse
    import json
    import sys
    parser = argparse.ArgumentParser(prog='python -m hrl_agent.lab.run_logging',
                                     description='Summarise a run folder from its CSV log.')
    parser.add_argument('run_dir')
    parser.add_argument('--points', type=int, default=20, help='points of the success curve')
    args = parser.parse_args(argv)
    try:
        print(json.dumps(summarize(args.run_dir, args.points), indent=2))
    except ValueError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

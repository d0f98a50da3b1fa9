"""Run logging: flattening into namespaced keys, the CSV files, TensorBoard, resuming."""

import csv
import os

import numpy as np
import pytest

from hrl_agent.lab.run_logging import CSV_NAME, EPISODE_CSV_NAME, flatten, RunLogger, \
    TENSORBOARD_DIR


def _rows(path):
    with open(path, newline='') as handle:
        return list(csv.DictReader(handle))


def test_flatten_namespaces_nested_metrics():
    metrics = {'steps': 10, 'success_rate': {'make_tea': 0.5}, 'losses': {'master': 1.5,
               'subpolicy': None}, 'subpolicy_usage': [10, 30], 'subpolicy_updates': [4, 0],
               'epsilons': {'master': np.float32(0.5)}, 'threshold_reached': True,
               'episode_rewards': [1.0, 2.0], 'task': 'make_tea', 'custom/key': 3}
    flat = flatten(metrics)
    assert flat == {'time/steps': 10.0, 'train/success_rate/make_tea': 0.5,
                    'train/td_loss/master': 1.5, 'hrl/subpolicy_usage/0': 0.25,
                    'hrl/subpolicy_usage/1': 0.75, 'hrl/subpolicy_updates/0': 4.0,
                    'hrl/subpolicy_updates/1': 0.0, 'train/epsilon/master': 0.5,
                    'train/threshold_reached': 1.0, 'custom/key': 3.0}


def test_logger_writes_csv_episodes_and_tensorboard(tmp_path):
    logger = RunLogger(str(tmp_path))
    logger({'steps': 100, 'success_rate': {'make_tea': 0.5}, 'episode_rewards': [-10.0, 90.0],
            'task': 'make_tea', 'threshold_reached': False, 'elapsed_s': 1.0})
    logger({'steps': 200, 'success_rate': {'make_tea': 0.8}, 'losses': {'q': 0.1},
            'episode_rewards': [95.0], 'threshold_reached': True, 'elapsed_s': 2.5})
    logger.close()
    rows = _rows(tmp_path / CSV_NAME)
    assert [int(r['time/steps']) for r in rows] == [100, 200]
    # the column that appeared in the second row was added to the header, first row blank
    assert rows[0]['train/td_loss/q'] == '' and float(rows[1]['train/td_loss/q']) == 0.1
    assert float(rows[1]['train/cumulative_reward']) == pytest.approx(175.0)
    assert logger.steps_to_threshold == 200 and logger.time_to_threshold == 2.5
    episodes = _rows(tmp_path / EPISODE_CSV_NAME)
    assert [float(e['cumulative_reward']) for e in episodes] == [-10.0, 80.0, 175.0]
    assert [e['task'] for e in episodes] == ['make_tea', 'make_tea', '']
    events = os.listdir(tmp_path / TENSORBOARD_DIR)
    assert any(name.startswith('events.out.tfevents') for name in events)


def test_logger_resumes_counters_from_its_files(tmp_path):
    first = RunLogger(str(tmp_path), tensorboard=False)
    first({'steps': 50, 'threshold_reached': True, 'elapsed_s': 3.0, 'episode_rewards': [5.0]})
    first.close()
    second = RunLogger(str(tmp_path), tensorboard=False)
    assert second.episode_count == 1 and second.cumulative_reward == 5.0
    assert (second.steps_to_threshold, second.time_to_threshold) == (50, 3.0)
    second({'steps': 60, 'threshold_reached': True, 'elapsed_s': 4.0, 'episode_rewards': [1.0]})
    assert [int(e['episode']) for e in _rows(tmp_path / EPISODE_CSV_NAME)] == [1, 2]
    assert second.steps_to_threshold == 50
    assert float(_rows(tmp_path / CSV_NAME)[-1]['train/cumulative_reward']) == 6.0


def test_summarize_reads_the_run_folder(tmp_path, capsys):
    from hrl_agent.lab import run_logging
    with pytest.raises(ValueError, match='no progress.csv'):
        run_logging.summarize(str(tmp_path))
    logger = RunLogger(str(tmp_path), tensorboard=False)
    for step, rate in ((100, 0.0), (200, 0.5), (300, 0.8)):
        logger({'steps': step, 'episodes': step // 100, 'elapsed_s': step / 100,
                'success_rate': {'make_tea': rate}, 'threshold_reached': rate >= 0.75})
    summary = run_logging.summarize(str(tmp_path), points=2)
    assert (summary['steps'], summary['episodes'], summary['wall_s']) == (300, 3, 3.0)
    assert summary['success_rate_last_100'] == {'make_tea': 0.8}
    assert summary['steps_to_threshold'] == 300
    assert summary['curve'] == [{'steps': 100, 'make_tea': 0.0}, {'steps': 300, 'make_tea': 0.8}]
    assert run_logging.main([str(tmp_path / 'missing')]) == 2
    assert 'no progress.csv' in capsys.readouterr().err

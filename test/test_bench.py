"""The throughput benchmark: thesis figures, the window arithmetic, the breakdown, --quick."""

import json
import sys

import numpy as np
import pytest
import torch

from hrl_agent.lab import bench


def test_thesis_rates_follow_table_4_1():
    # 4.98e5 steps in 34 min; 4.88e6 steps in 3 h 32 min
    assert bench.thesis_steps_per_second('dqn') == pytest.approx(4.98e5 / 2040)
    assert bench.thesis_steps_per_second('hrl') == pytest.approx(4.88e6 / 12720)


def test_window_rate_starts_after_warm_up():
    # (time, steps, updates, cycles, seconds in updates) marks: warm-up ends at step 100
    marks = [(0.0, 50, 0, 0, 0.0), (1.0, 100, 60, 0, 0.5), (2.0, 300, 260, 0, 1.0),
             (3.0, 500, 460, 0, 2.1)]
    rate = bench._window_rate(marks, warm_steps=100, window_steps=300)
    assert rate['steps_per_s'] == pytest.approx(400 / 2.0)
    assert rate['updates_per_s'] == pytest.approx(400 / 2.0)
    assert rate['update_share'] == pytest.approx(1.6 / 2.0)
    assert rate['ms_per_update'] == pytest.approx(1e3 * 1.6 / 400)
    assert rate['ms_per_step_besides_updates'] == pytest.approx(1e3 * 0.4 / 400)
    cycles = [(0.0, 10, 5, 1, 0.0), (4.0, 20, 10, 2, 1.0), (6.0, 30, 15, 3, 2.0)]
    rate = bench._window_rate(cycles, 0, 0, warm_cycles=1, window_cycles=2)
    assert rate['steps_per_s'] == pytest.approx(20 / 6.0)
    with pytest.raises(RuntimeError, match='window'):
        bench._window_rate(marks, warm_steps=100, window_steps=10_000)


def test_update_breakdown_times_every_piece():
    times = bench.update_breakdown(hidden=(16,), capacity=256, repeats=5, optimizer='fused')
    pieces = ('sample', 'target', 'forward', 'backward', 'optimizer')
    assert all(times[name] > 0 for name in pieces + ('act',))
    assert times['update'] == pytest.approx(sum(times[name] for name in pieces))
    assert times['parameters'] == 29 * 16 + 16 + 16 * 29 + 29
    with pytest.raises(ValueError, match='optimizer'):
        bench.update_breakdown(hidden=(4,), capacity=64, repeats=1, optimizer='sgd')


def test_window_rate_reports_cpu_share_and_target_cache():
    # marks with process CPU seconds and cache counters (lookups, computed rows, passes)
    marks = [(0.0, 100, 0, 0, 0.0, 10.0, (0, 0, 0)),
             (2.0, 300, 200, 0, 1.0, 11.5, (6400, 64, 20))]
    rate = bench._window_rate(marks, warm_steps=100, window_steps=200)
    assert rate['cpu_share'] == pytest.approx(0.75)
    cache = rate['target_cache']
    assert cache['hit_rate'] == pytest.approx(0.99)
    assert cache['updates_with_target_pass'] == pytest.approx(0.1)
    assert cache['rows_per_target_pass'] == pytest.approx(3.2)


def test_learner_breakdown_times_the_agents_own_update():
    from hrl_agent.learn.config import QLearnerConfig
    from hrl_agent.learn.dqn import DQNAgent
    config = QLearnerConfig(hidden_sizes=(16,), batch_size=8, buffer_size=64, target_update=7)
    agent = DQNAgent(config, 5, 3, torch.Generator().manual_seed(0))
    rng = np.random.default_rng(0)
    for _ in range(64):
        agent.store(rng.integers(0, 2, 5), int(rng.integers(3)), 1.0, rng.integers(0, 2, 5),
                    False)
    times = bench.learner_breakdown(agent.q, agent.buffer, 8, repeats=10)
    pieces = ('sample', 'target', 'forward', 'backward', 'optimizer')
    assert all(times[name] > 0 for name in pieces + ('act',))
    assert times['update'] == pytest.approx(sum(times[name] for name in pieces))
    assert 0 <= times['hit_rate'] <= 1 and agent.q.updates == 30


def test_missing_sb3_is_skipped_with_a_message(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'stable_baselines3', None)
    assert bench.load_sb3() is None
    assert 'stable-baselines3 is not installed' in capsys.readouterr().err


@pytest.mark.timeout(240)
def test_quick_bench_runs_both_agents_without_sb3(tmp_path, capsys):
    out = tmp_path / 'bench.json'
    assert bench.main(['--quick', '--no-sb3', '--json', str(out)]) == 0
    report = json.loads(out.read_text())
    assert set(report['agents']) == {'dqn', 'hrl'}
    for row in report['agents'].values():
        assert row['steps_per_s'] > 0 and row['updates_per_s'] > 0
    # the DQN updates once per step; the smoke HRL 40 times per 100-step cycle
    dqn, hrl = report['agents']['dqn'], report['agents']['hrl']
    assert dqn['updates_per_s'] == pytest.approx(dqn['steps_per_s'], rel=0.05)
    assert hrl['updates_per_s'] == pytest.approx(0.4 * hrl['steps_per_s'], rel=0.05)
    assert 'sb3_dqn' not in report
    assert set(report['breakdown']['per_optimizer']) == {'foreach', 'fused', 'single'}
    # the HRL runs its master and sub-policy updates on two threads where two cores are free
    for row, threads in ((dqn, 1), (hrl, 2)):
        assert 0 < row['cpu_share'] <= 1.05 * threads
        assert 0 <= row['target_cache']['hit_rate'] <= 1
    assert dqn['breakdown']['update'] > 0
    out = capsys.readouterr().out
    assert 'env steps/s' in out and "dqn agent's own update" in out


def test_bad_flags_exit_non_zero(capsys):
    with pytest.raises(SystemExit) as exit_info:
        bench.main(['--dqn-window', '0'])
    assert exit_info.value.code != 0
    assert '--dqn-window' in capsys.readouterr().err


def test_sparse_bench_times_both_paths_from_one_state():
    from hrl_agent.lab import sparse_bench
    trainer = sparse_bench.trained_learner(1100, seed=0)  # the first updates have run
    assert trainer.agent.q.updates > 0
    times = sparse_bench.update_comparison(trainer, repeats=3, rounds=1, seed=0)
    assert sorted(times) == ['dense', 'sparse']
    for runs in times.values():
        assert len(runs) == 1 and runs[0]['update'] > 0


def test_sparse_bench_refuses_bad_flags(capsys):
    from hrl_agent.lab import sparse_bench
    with pytest.raises(SystemExit) as exit_info:
        sparse_bench.main(['--rounds', '0'])
    assert exit_info.value.code == 2
    assert '--rounds must be at least 1' in capsys.readouterr().err


def test_fused_bench_times_both_paths_to_the_same_weights(tmp_path):
    from hrl_agent.lab import fused_bench
    out = tmp_path / 'fused.json'
    assert fused_bench.main(['--warm', '600', '--blocks', '3', '--rounds', '1',
                             '--out', str(out)]) == 0
    report = json.loads(out.read_text())
    assert report['same_weights'] is True
    for name in ('serial', 'fused'):
        (measured,) = report['paths'][name]
        assert measured['ms_per_block'] > 0
        # 3 sub-policies on the new task, 2 reminds of 3, and the new task's master once its
        # buffer holds a batch (600 steps may all have been the other task's)
        assert measured['updates_per_block'] in (9, 10)


def test_fused_bench_refuses_bad_flags(capsys):
    from hrl_agent.lab import fused_bench
    with pytest.raises(SystemExit) as exit_info:
        fused_bench.main(['--blocks', '1'])
    assert exit_info.value.code == 2
    assert '--blocks must be at least 2' in capsys.readouterr().err

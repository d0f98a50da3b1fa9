"""The Ray backend of hrl_experiments: arguments, CPU needs, retries; a grid on a local cluster."""

import dataclasses
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import threading
import time
import types

import pytest
from run_helpers import run_files
import yaml

from hrl_agent.lab import experiments, ray_backend
from hrl_agent.lab import stages as curriculum
from hrl_agent.lab.experiments import Profile
from hrl_agent.learn.config import load_hparams

# Stages long enough that a worker is killed mid-stage, a few checkpoints into it.
SMOKE_CYCLES = 30
SMOKE_EPISODES = 30
KILL_AFTER_CYCLES = 3
REPO = pathlib.Path(__file__).resolve().parents[1]


def smoke_grid() -> Profile:
    """Both agents on the smoke sets, 2 seeds, stages 4.1.2 and 4.1.4 (from 4.1.2)."""
    hparams = {'hrl': dataclasses.replace(load_hparams('smoke', 'hrl'), cycles=SMOKE_CYCLES),
               'dqn': dataclasses.replace(load_hparams('smoke', 'dqn'),
                                          episodes=SMOKE_EPISODES)}
    return Profile.from_dict({'name': 'ray_smoke', 'seeds': [0, 1], 'agents': ['hrl', 'dqn'],
                              'stages': ['4.1.2', '4.1.4'], 'hparams': hparams,
                              'eval_episodes': 2, 'usage_episodes': 2})


def test_the_lab_imports_without_ray():
    code = ('import sys\nsys.modules["ray"] = None\n'
            'import hrl_agent.lab.experiments, hrl_agent.lab.ray_backend\n'
            'assert hrl_agent.lab.ray_backend.ray_missing()\n')
    subprocess.run([sys.executable, '-c', code], cwd=REPO, check=True)


def test_backend_arguments_are_checked_before_anything_runs(tmp_path, capsys, monkeypatch):
    assert experiments.parse_args([]).backend == 'local'
    out = tmp_path / 'run'
    assert experiments.main(['--ray-address', 'auto', '--out', str(out)]) == 2
    assert '--ray-address needs --backend ray' in capsys.readouterr().err
    assert experiments.main(['--backend', 'ray', '--workers', '2', '--out', str(out)]) == 2
    assert '--workers is for the local backend' in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, 'ray', None)  # as if Ray were not installed
    assert experiments.main(['--backend', 'ray', '--out', str(out)]) == 2
    assert 'pip install .[ray]' in capsys.readouterr().err
    assert not out.exists()


def test_an_unreachable_cluster_is_a_clear_error(tmp_path, capsys, monkeypatch):
    def init(address):
        raise ConnectionError('Could not find any running Ray instance.')

    monkeypatch.setitem(sys.modules, 'ray', types.SimpleNamespace(
        is_initialized=lambda: False, init=init))
    assert experiments.main(['--backend', 'ray', '--ray-address', 'auto', '--agents', 'dqn',
                             '--out', str(tmp_path)]) == 2
    assert 'cannot join the Ray cluster at auto: Could not find' in capsys.readouterr().err


def test_chain_cpus_are_the_threads_a_chain_keeps_busy():
    hrl = load_hparams('smoke', 'hrl')  # K = 2: the master's and two sub-policies' threads
    assert ray_backend.chain_cpus(hrl, node_cpus=16) == 3
    assert ray_backend.chain_cpus(hrl, node_cpus=2) == 2
    assert ray_backend.chain_cpus(dataclasses.replace(hrl, parallel_updates=False), 16) == 1
    dqn = load_hparams('smoke', 'dqn')
    assert ray_backend.chain_cpus(dqn, 16) == 1
    assert ray_backend.chain_cpus(dataclasses.replace(dqn, torch_threads=4), 16) == 4
    assert ray_backend.chain_cpus(dataclasses.replace(dqn, torch_threads=0), 16) == 16
    assert ray_backend.chain_cpus(load_hparams({'agent': 'dqn_table'}), 16) == 1


def test_a_retry_continues_the_first_unfinished_stage(tmp_path):
    profile = smoke_grid()
    assert ray_backend.interrupted_stage(profile, 'dqn', 0, tmp_path) == '4.1.2'
    curriculum.write_json(tmp_path / 'dqn' / 'seed0' / '4.1.2' / curriculum.RESULT_FILE, {})
    assert ray_backend.interrupted_stage(profile, 'dqn', 0, tmp_path) == '4.1.4'
    (tmp_path / 'dqn' / 'seed0' / '4.1.4').mkdir()
    (tmp_path / 'dqn' / 'seed0' / '4.1.4' / curriculum.RESULT_FILE).write_text('{')
    assert ray_backend.interrupted_stage(profile, 'dqn', 0, tmp_path) == '4.1.4'
    curriculum.write_json(tmp_path / 'dqn' / 'seed0' / '4.1.4' / curriculum.RESULT_FILE, {})
    assert ray_backend.interrupted_stage(profile, 'dqn', 0, tmp_path) is None


def test_a_node_that_does_not_see_the_run_folder_refuses_the_chain(tmp_path):
    curriculum.write_json(tmp_path / ray_backend.GRID_FILE, {'token': 'a', 'stop': False})
    error = ray_backend.run_chain_task(experiments.run_chain, smoke_grid(), 'dqn', 0,
                                       str(tmp_path), False, (), None, 'b')
    assert 'does not see the run folder' in error
    assert 'same path' in error
    assert not (tmp_path / 'dqn').exists()


class WorkerKiller:
    """Kills the worker of one chain once, in the given stage after a few checkpoints."""

    def __init__(self, out, agent, seed, stage):
        self.tag = f'[{agent} seed{seed}]'
        self.folder = curriculum.stage_dir(out, agent, seed, stage)
        self.pid = None
        self.killed_at_cycle = None
        self.lines = []
        self.done = threading.Event()
        threading.Thread(target=self._watch, daemon=True).start()

    def log(self, line):
        self.lines.append(line)
        found = re.match(re.escape(self.tag) + r' on \S+, pid (\d+)$', line)
        if found and self.pid is None:
            self.pid = int(found[1])

    def _watch(self):
        checkpoint = self.folder / 'train' / 'checkpoint.pt'
        while self.killed_at_cycle is None and not self.done.is_set():
            cycles = len(curriculum.read_progress(self.folder))
            if self.pid and cycles >= KILL_AFTER_CYCLES and checkpoint.is_file() and not (
                    self.folder / curriculum.RESULT_FILE).is_file():
                os.kill(self.pid, signal.SIGKILL)
                self.killed_at_cycle = cycles
            self.done.wait(0.05)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_grid_on_a_local_ray_cluster_equals_the_local_backend(tmp_path):
    ray = pytest.importorskip('ray', reason='the Ray backend needs ray (pip install .[ray])')
    profile = smoke_grid()
    begin = time.monotonic()
    assert experiments.run_profile(profile, tmp_path / 'local', workers=2,
                                   log=lambda line: None) == []
    local_s = time.monotonic() - begin
    ray.init(address='local', num_cpus=2, include_dashboard=False, log_to_driver=False)
    killer = WorkerKiller(tmp_path / 'ray', 'hrl', 0, '4.1.4')
    try:
        begin = time.monotonic()
        assert experiments.run_profile(profile, tmp_path / 'ray', log=killer.log,
                                       backend='ray') == []
        ray_s = time.monotonic() - begin
    finally:
        killer.done.set()
        ray.shutdown()
    assert killer.killed_at_cycle is not None and killer.killed_at_cycle < SMOKE_CYCLES
    lines = killer.lines
    assert 'hrl_experiments: Ray cluster of 2 CPUs; CPUs per chain: hrl 2, dqn 1' in lines
    assert '[hrl seed0] worker lost in stage 4.1.4 (WorkerCrashedError); retrying from ' \
        'its last checkpoint (attempt 2 of 3)' in lines
    resumed = [line for line in lines if line.startswith('[hrl seed0 4.1.4] resumed at step')]
    assert len(resumed) == 1, lines
    step = int(re.search(r'resumed at step (\d+) ', resumed[0])[1])
    assert step >= KILL_AFTER_CYCLES * profile.agent_hparams('hrl').collect_steps
    assert '[hrl seed0 4.1.2] already finished, kept' in lines
    assert sum(' worker lost ' in line for line in lines) == 1
    local, on_ray = run_files(tmp_path / 'local'), run_files(tmp_path / 'ray')
    assert on_ray == local
    results = {name: record for name, record in local.items() if record and name.endswith(
        curriculum.RESULT_FILE)}
    assert len(results) == 2 * 2 * 2
    print(json.dumps({'local_s': round(local_s, 1), 'ray_s': round(ray_s, 1),
                      'killed_at_cycle': killer.killed_at_cycle, 'resumed': resumed[0],
                      'results': len(results)}))


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_cli_on_ray_stops_on_sigint_and_resumes(tmp_path):
    pytest.importorskip('ray', reason='the Ray backend needs ray (pip install .[ray])')
    profile = yaml.safe_load((REPO / 'config/experiments/quick.yaml').read_text())
    profile.update(name='ray_cli', max_steps={'hrl': None, 'dqn': 6000})
    (tmp_path / 'profile.yaml').write_text(yaml.safe_dump(profile))
    out = tmp_path / 'run'
    command = [sys.executable, '-m', 'hrl_agent.lab.experiments', '--backend', 'ray',
               '--ray-address', 'local', '--profile', str(tmp_path / 'profile.yaml'),
               '--agents', 'dqn', '--seeds', '0', '--stages', '4.1.1', '--out', str(out),
               '--no-report']
    log = tmp_path / 'first.log'
    with open(log, 'w', encoding='utf-8') as stream:
        # its own session, so that the SIGINT reaches the whole group, as Ctrl-C would
        process = subprocess.Popen(command, cwd=REPO, stdout=stream, stderr=subprocess.STDOUT,
                                   start_new_session=True)
        try:
            deadline = time.monotonic() + 120
            while '[dqn seed0 4.1.1] start' not in log.read_text() and \
                    time.monotonic() < deadline:
                time.sleep(0.2)
            time.sleep(1.0)
            os.killpg(process.pid, signal.SIGINT)
            assert process.wait(timeout=120) == 130, log.read_text()
        finally:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
    first = log.read_text()
    assert re.search(r'\[dqn seed0 4\.1\.1\] stopped at step \d+; checkpoint ', first), first
    assert f'hrl_experiments: stopped; continue with --resume --out {out}' in first
    assert curriculum.read_result(out / 'dqn' / 'seed0' / '4.1.1') is None
    again = subprocess.run(command + ['--resume'], cwd=REPO, capture_output=True, text=True,
                           timeout=240)
    assert again.returncode == 0, again.stdout + again.stderr
    assert re.search(r'\[dqn seed0 4\.1\.1\] resumed at step [1-9]', again.stdout)
    assert curriculum.read_result(out / 'dqn' / 'seed0' / '4.1.1')['total_steps'] >= 6000

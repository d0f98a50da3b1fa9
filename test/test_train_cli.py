"""hrl_train end to end on the smoke set: run folder contents, --resume, SIGINT, bad input."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from hrl_agent.lab import train
from hrl_agent.lab.run_logging import CSV_NAME, EPISODE_CSV_NAME, TENSORBOARD_DIR

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _train(*args):
    return train.main(['--hparams', 'smoke', '--progress', 'off', '--eval-episodes', '2',
                       '--torch-threads', '1', *args])


def _steps(run_dir):
    with open(os.path.join(run_dir, CSV_NAME), newline='') as handle:
        return [int(row['time/steps']) for row in csv.DictReader(handle)]


def _checkpoints(run_dir):
    return [name for name in os.listdir(run_dir) if name.endswith('.pt')]


@pytest.mark.timeout(180)
@pytest.mark.parametrize('agent', ['dqn', 'hrl'])
def test_smoke_run_writes_the_whole_run_folder(tmp_path, agent, capsys):
    run_dir = str(tmp_path / 'run')
    # the smoke sets end after 6 DQN episodes of at most 60 steps, or 4 HRL cycles of 100
    assert _train('--agent', agent, '--tasks', 'make_tea', '--out', run_dir) == 0
    steps = _steps(run_dir)
    assert steps and steps == sorted(steps) and steps[-1] >= 300
    with open(os.path.join(run_dir, EPISODE_CSV_NAME), newline='') as handle:
        assert len(list(csv.DictReader(handle))) >= 1
    events = os.listdir(os.path.join(run_dir, TENSORBOARD_DIR))
    assert any(name.startswith('events.out.tfevents') for name in events)
    with open(os.path.join(run_dir, 'config.yaml')) as handle:
        resolved = yaml.safe_load(handle)
    assert resolved['args']['agent'] == agent and resolved['hparams']['agent'] == agent
    with open(os.path.join(run_dir, 'summary.json')) as handle:
        summary = json.load(handle)
    assert summary['steps'] == steps[-1]
    assert set(summary['accuracy']) == {'make_tea'}
    assert 0 <= summary['accuracy']['make_tea'] <= 1
    assert set(summary) >= {'steps_to_threshold', 'time_to_threshold_s', 'optimality_ratio'}
    assert _checkpoints(run_dir)
    assert json.loads(capsys.readouterr().out)['steps'] == steps[-1]


@pytest.mark.timeout(120)
def test_layout_flag_overrides_the_set_and_is_kept_on_resume(tmp_path):
    run_dir = str(tmp_path / 'run')
    assert _train('--agent', 'dqn', '--layout', 'open_house', '--max-steps', '100',
                  '--eval-episodes', '0', '--out', run_dir) == 0
    with open(os.path.join(run_dir, 'config.yaml')) as handle:
        resolved = yaml.safe_load(handle)
    assert resolved['hparams']['env']['layout'] == 'open_house'
    assert train.main(['--resume', '--out', run_dir, '--max-steps', '200', '--progress', 'off',
                       '--eval-episodes', '0']) == 0
    assert _steps(run_dir)[-1] >= 200


@pytest.mark.timeout(180)
def test_resume_continues_the_run(tmp_path):
    run_dir = str(tmp_path / 'run')
    assert _train('--agent', 'hrl', '--tasks', 'make_tea', '--out', run_dir,
                  '--max-steps', '150', '--eval-episodes', '0') == 0
    first = _steps(run_dir)
    assert first == [100, 200]
    assert _train('--resume', '--out', run_dir) == 0
    steps = _steps(run_dir)
    assert steps == [100, 200, 300, 400]
    with open(os.path.join(run_dir, 'summary.json')) as handle:
        assert json.load(handle)['steps'] == steps[-1]


@pytest.mark.timeout(120)
def test_sigint_saves_a_checkpoint_and_exits_cleanly(tmp_path):
    run_dir = str(tmp_path / 'run')
    long_run = tmp_path / 'long.yaml'
    long_run.write_text('agent: dqn\nepisodes: 1e5\nq: {hidden_sizes: [16], batch_size: 8, '
                        'buffer_size: 1000, learning_starts: 8}\nenv: {max_episode_steps: 60}\n')
    command = [sys.executable, '-m', 'hrl_agent.lab.train', '--agent', 'dqn', '--hparams',
               str(long_run), '--tasks', 'make_tea', '--out', run_dir, '--progress', 'off',
               '--torch-threads', '1']
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not os.path.exists(os.path.join(run_dir, CSV_NAME)):
        assert process.poll() is None and time.monotonic() < deadline, process.stderr.read()
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == train.INTERRUPTED_EXIT, err
    assert 'interrupted' in err and 'Traceback' not in err
    assert _checkpoints(run_dir)
    assert not os.path.exists(os.path.join(run_dir, 'summary.json'))


def _write(path, text):
    path.write_text(text)
    return str(path)


BAD_INPUTS = {
    'unknown agent': (['--agent', 'ppo'], 'invalid choice'),
    'zero steps': (['--max-steps', '0'], 'positive whole number'),
    'steps not a number': (['--max-steps', 'many'], 'not a number'),
    'negative eval': (['--eval-episodes', '-1'], '>= 0'),
    'unknown task': (['--tasks', 'make_coffee'], 'unknown task'),
    'unknown new task': (['--new-task', 'fly', '--init-checkpoint', '{ckpt}'], 'unknown task'),
    'new task already known': (['--tasks', 'make_tea', '--new-task', 'make_tea'],
                               'already in --tasks'),
    'new task alone': (['--new-task', 'make_soup'], 'needs --init-checkpoint'),
    'missing checkpoint': (['--init-checkpoint', '{tmp}/nothing.pt'], 'checkpoint not found'),
    'run folder without checkpoint': (['--init-checkpoint', '{tmp}'], 'checkpoint not found'),
    'corrupt checkpoint': (['--init-checkpoint', '{ckpt}'], 'cannot start'),
    'unknown hparams set': (['--hparams', 'no_such_set'], 'bad hyperparameter set'),
    'malformed hparams': (['--hparams', '{malformed}'], 'bad hyperparameter set'),
    'unknown hparams key': (['--hparams', '{unknown_key}'], 'unknown key'),
    'wrong agent in hparams': (['--agent', 'hrl', '--hparams', 'thesis_dqn'],
                               'bad hyperparameter set'),
    'unknown layout': (['--layout', 'castle'], 'bad layout'),
    'resume without out': (['--resume'], 'needs --out'),
    'resume empty folder': (['--resume', '--out', '{tmp}'], 'no run to continue'),
    'missing task file': (['--task-file', '{tmp}/none.yaml'], 'bad task file'),
    'broken task file': (['--tasks', '{malformed}'], 'bad task file'),
    'greedy stop alone': (['--stop-at-greedy'], 'needs --stop-at-threshold'),
    'cycle end alone': (['--end-cycle-at-threshold'],
                        '--end-cycle-at-threshold needs --stop-at-threshold'),
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize('case', sorted(BAD_INPUTS))
def test_bad_input_exits_non_zero_with_a_message(case, tmp_path, capsys):
    args, message = BAD_INPUTS[case]
    files = {
        'tmp': str(tmp_path),
        'ckpt': _write(tmp_path / 'corrupt.pt', 'not a checkpoint'),
        'malformed': _write(tmp_path / 'malformed.yaml', 'agent: dqn\nq: [unclosed\n'),
        'unknown_key': _write(tmp_path / 'unknown.yaml', 'agent: dqn\nlearning_rat: 0.1\n'),
    }
    args = [a.format(**files) for a in args]
    base = ['--progress', 'off']
    if '--out' not in args and '--resume' not in args:
        base += ['--out', str(tmp_path / 'run')]
    if '--hparams' not in args:
        base += ['--hparams', 'smoke']
    if '--agent' not in args:
        base += ['--agent', 'dqn']
    try:
        status = train.main(base + args)
    except SystemExit as exit_info:
        status = exit_info.code
    assert status not in (0, None)
    err = capsys.readouterr().err
    assert message in err
    assert not os.path.exists(tmp_path / 'run' / 'config.yaml')


def test_existing_run_is_not_overwritten(tmp_path, capsys):
    run_dir = tmp_path / 'run'
    run_dir.mkdir()
    (run_dir / 'config.yaml').write_text('args: {}\nhparams: {}\n')
    assert _train('--agent', 'dqn', '--out', str(run_dir)) == 2
    assert 'already holds a run' in capsys.readouterr().err


def test_console_entry_point_reports_errors_on_stderr(tmp_path):
    result = subprocess.run(
        [sys.executable, '-m', 'hrl_agent.lab.train', '--tasks', 'make_coffee', '--hparams',
         'smoke', '--out', str(tmp_path / 'run')],
        cwd=REPO, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'hrl_train: error: unknown task' in result.stderr


@pytest.mark.timeout(180)
@pytest.mark.parametrize('agent', ['dqn', 'hrl'])
def test_new_task_starts_from_the_previous_stage(tmp_path, agent):
    first, second = str(tmp_path / 'first'), str(tmp_path / 'second')
    assert _train('--agent', agent, '--tasks', 'make_tea', '--out', first,
                  '--eval-episodes', '0') == 0
    # a run folder or its checkpoint file
    start = first if agent == 'hrl' else os.path.join(first, 'checkpoint.pt')
    assert _train('--agent', agent, '--tasks', 'make_tea', '--new-task', 'make_soup',
                  '--init-checkpoint', start, '--out', second) == 0
    with open(os.path.join(second, 'summary.json')) as handle:
        summary = json.load(handle)
    assert summary['new_task'] == 'make_soup'
    assert set(summary['accuracy']) == {'make_tea', 'make_soup'}
    assert summary['retention'] is not None


CHORE = """tasks:
  boil_water_again:
    id: 9
    goal: {has_boiling_water: true, saucepan_in_hand: true, item_cooked: false,
           cabinet_door_open: false, tap_open: false, fire_on: false}
    canonical:
      - [pan_shelf, [get_saucepan]]
      - [sink, [open_tap, fill, close_tap]]
      - [stove, [turn_on_fire, heat_up, turn_off_fire]]
"""


@pytest.mark.timeout(120)
def test_a_new_chore_as_a_file_trains_and_resumes(tmp_path):
    chore = _write(tmp_path / 'chore.yaml', CHORE)
    run_dir = str(tmp_path / 'run')
    assert train.main(['--agent', 'dqn_table', '--tasks', chore, 'make_boiled_water',
                       '--task-file', 'make_boiled_water', '--stop-at-threshold',
                       '--stop-at-greedy',
                       '--max-steps', '2e5', '--progress', 'off', '--eval-episodes', '2',
                       '--out', run_dir]) == 0
    with open(os.path.join(run_dir, 'summary.json')) as handle:
        summary = json.load(handle)
    assert summary['tasks'] == ['boil_water_again', 'make_boiled_water']
    assert summary['accuracy'] == {'boil_water_again': 1.0, 'make_boiled_water': 1.0}
    assert summary['steps_to_threshold'] <= summary['greedy_solved_steps'] == summary['steps']
    with open(os.path.join(run_dir, 'hparams.yaml')) as handle:
        assert yaml.safe_load(handle)['env']['extra_tasks'] == ['make_boiled_water', chore]
    assert train.main(['--resume', '--out', run_dir, '--max-steps', '3e5', '--progress',
                       'off', '--eval-episodes', '0']) == 0


@pytest.mark.timeout(120)
def test_a_new_chore_as_a_file_is_learnt_on_top_of_a_checkpoint(tmp_path):
    chore = _write(tmp_path / 'chore.yaml', CHORE)
    first, second = str(tmp_path / 'stove'), str(tmp_path / 'chore')
    common = ['--agent', 'hrl_table', '--stop-at-threshold', '--max-steps', '3e5',
              '--progress', 'off', '--eval-episodes', '2']
    assert train.main(common + ['--tasks', 'clean_stove', '--out', first]) == 0
    assert train.main(common + ['--tasks', 'clean_stove', '--new-task', 'boil_water_again',
                                '--task-file', chore, '--init-checkpoint', first,
                                '--out', second]) == 0  # algorithm 3: remind, then the chore
    with open(os.path.join(second, 'summary.json')) as handle:
        summary = json.load(handle)
    assert summary['new_task'] == 'boil_water_again' and summary['threshold_reached']
    assert summary['accuracy'] == {'clean_stove': 1.0, 'boil_water_again': 1.0}

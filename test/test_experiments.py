"""The chapter-4 experiment runner: curriculum, profiles, a whole run, resume, bad checkpoints."""

import dataclasses
import json
import time

import pytest
import yaml

from hrl_agent.lab import experiments
from hrl_agent.lab import stages as curriculum
from hrl_agent.lab.experiments import Profile, run_chain, StageError, StageRunner, STAGES, \
    with_parents
from hrl_agent.learn.config import load_hparams


# Six cycles: with four, seed 0 never samples make_tea in 4.1.2, and 4.1.4 cannot remind it.
HRL_CYCLES = 6


def tiny_profile(agents=('hrl', 'dqn'), stages=('4.1.1',), **extra) -> Profile:
    """The smoke hyperparameters (HRL: six cycles), one seed, the given stages."""
    hrl = dataclasses.replace(load_hparams('smoke', 'hrl'), cycles=HRL_CYCLES)
    data = {'name': 'tiny', 'seeds': [0], 'agents': list(agents), 'stages': list(stages),
            'hparams': {'hrl': hrl, 'dqn': 'smoke'}, 'eval_episodes': 2,
            'usage_episodes': 2}
    data.update(extra)
    return Profile.from_dict(data)


def test_curriculum_is_chapter_4():
    assert [s.name for s in curriculum.CURRICULUM] == [
        '4.1.1', '4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6']
    assert STAGES['4.1.1'].tasks == ('make_pancakes',)
    assert STAGES['4.1.3'].tasks == ('make_tea', 'make_pasta', 'make_omelette')
    assert curriculum.seen_tasks(STAGES['4.1.6']) == (
        'make_tea', 'make_pasta', 'make_soup', 'clean_stove', 'make_pancakes')
    assert curriculum.old_tasks(STAGES['4.1.5']) == ('make_tea', 'make_pasta', 'make_soup')
    assert curriculum.proposed_tasks(STAGES['4.1.4']) == ('make_soup',)
    assert with_parents(['4.1.6', '4.1.1']) == ['4.1.1', '4.1.2', '4.1.4', '4.1.5', '4.1.6']
    with pytest.raises(ValueError, match='unknown stage'):
        with_parents(['4.1.7'])


def test_profiles_as_files():
    thesis = Profile.load('thesis')
    assert thesis.seeds == [0, 1, 2] and thesis.threshold == 75
    assert thesis.hparams == {'hrl': 'thesis_hrl', 'dqn': 'thesis_dqn'}
    assert thesis.layout == 'open_house'
    assert thesis.agent_hparams('dqn').env.layout == 'open_house'
    assert load_hparams(thesis.hparams['hrl'], 'hrl').cycles == 10000
    assert load_hparams(thesis.hparams['dqn'], 'dqn').episodes == 10000
    quick = Profile.load('quick')
    assert quick.layout is None
    assert quick.agent_hparams('hrl').env.layout == 'compact_kitchen'
    assert quick.stages == with_parents(['4.1.6', '4.1.3', '4.1.1'])
    assert load_hparams(quick.hparams['hrl'], 'hrl').cycles < 100
    with pytest.raises(ValueError, match='unknown profile fields'):
        tiny_profile(budget=3)
    with pytest.raises(ValueError, match='unknown agent'):
        tiny_profile(agents=['ppo'])
    with pytest.raises(ValueError, match='not found|unknown'):
        Profile.load('no_such_profile')
    with pytest.raises(ValueError, match='seeds must be an integer'):
        tiny_profile(seeds=['one'])
    with pytest.raises(ValueError, match='stop_at_threshold must be true or false'):
        tiny_profile(stop_at_threshold='no')
    with pytest.raises(ValueError, match='stop_at_greedy must be true or false'):
        tiny_profile(stop_at_greedy=1)
    with pytest.raises(ValueError, match='stop_at_greedy needs stop_at_threshold'):
        tiny_profile(stop_at_greedy=True, stop_at_threshold=False)
    assert tiny_profile(stop_at_greedy=True).stop_at_greedy
    assert not tiny_profile().stop_at_greedy
    with pytest.raises(ValueError, match='end_cycle_at_threshold must be true or false'):
        tiny_profile(end_cycle_at_threshold='yes')
    with pytest.raises(ValueError, match='end_cycle_at_threshold needs stop_at_threshold'):
        tiny_profile(end_cycle_at_threshold=True, stop_at_threshold=False)
    assert tiny_profile(end_cycle_at_threshold=True).end_cycle_at_threshold
    assert not tiny_profile().end_cycle_at_threshold
    assert Profile.load('main').end_cycle_at_threshold
    with pytest.raises(ValueError, match='threshold 80 disagrees'):
        tiny_profile(threshold=80)
    with pytest.raises(ValueError, match='no hparams for agent'):
        tiny_profile(hparams={'hrl': 'smoke'})
    with pytest.raises(ValueError, match="bad layout 'no_such_layout'"):
        tiny_profile(layout='no_such_layout')


@pytest.mark.timeout(120)
def test_profile_layout_reaches_every_stage(tmp_path):
    profile = tiny_profile(agents=['dqn'], stages=['4.1.1'], layout='open_house')
    assert load_hparams(profile.hparams['dqn'], 'dqn').env.layout == 'compact_kitchen'
    assert profile.agent_hparams('dqn').env.layout == 'open_house'
    result = StageRunner(profile, 'dqn', 0, STAGES['4.1.1'], tmp_path).run()
    train_dir = tmp_path / 'dqn' / 'seed0' / '4.1.1' / 'train'
    saved = load_hparams(str(train_dir / 'hparams.yaml'), 'dqn')
    assert saved.env.layout == 'open_house'
    # the open house's plan is longer than the compact kitchen's 16 steps
    assert result['evaluation']['make_pancakes']['optimal_length'] == 29


@pytest.mark.timeout(400)
@pytest.mark.parametrize('which', [
    pytest.param('tiny', id='smoke-4.1.2-4.1.4'),
    pytest.param('quick', id='quick-profile-curriculum', marks=pytest.mark.slow)])
def test_run_and_report(tmp_path, which):
    from hrl_agent.lab.report import write_report
    if which == 'tiny':
        profile = tiny_profile(stages=('4.1.2', '4.1.4'))
    else:
        profile = Profile.load('quick')
        profile.seeds = [0]
    stages = profile.stages
    assert experiments.run_profile(profile, tmp_path, workers=1, log=lambda line: None) == []
    results = {}
    for agent in profile.agents:
        for stage in profile.stages:
            result = curriculum.read_result(tmp_path / agent / 'seed0' / stage)
            assert result is not None, (agent, stage)
            assert set(result['evaluation']) == set(curriculum.seen_tasks(STAGES[stage]))
            assert result['total_steps'] > 0
            assert result['stage_wall_s'] > result['train_s'] > 0  # evaluation on top
            results[agent, stage] = result
    assert results['hrl', '4.1.4']['retention'][1] == 2
    assert set(results['hrl', '4.1.4']['usage']) == {'4.7b'}
    report = write_report(tmp_path)
    text = report.read_text(encoding='utf-8')
    folder = report.parent
    for stage in curriculum.CURRICULUM:
        table = '4.' + stage.name[-1]
        assert f'## Table {table}' in text
        png = folder / f'fig{table}_{stage.name}_curves.png'
        assert png.is_file() == (stage.name in stages)
        if stage.name in stages:
            assert png.stat().st_size > 1000
    assert (folder / 'fig4.7b_usage.png').stat().st_size > 1000
    for (agent, stage), result in results.items():
        # the measured accuracy of every (agent, stage) appears in its table row
        label = curriculum.AGENT_LABELS[agent]
        section = text.split(f'## Table 4.{stage[-1]}')[1].split('## ')[0]
        row = next(line for line in section.splitlines() if line.startswith(f'| {label} |'))
        assert f'{result["accuracy"]:.0f}%' in row
        if not result['reached_threshold']:
            assert row.split('|')[2].strip() == '-'
    summary = json.loads((folder / 'summary.json').read_text(encoding='utf-8'))
    matrix = summary['metrics']['hrl']['evaluation_matrix']
    assert set(matrix) == set(stages)
    assert matrix['4.1.4']['make_soup'] == [results['hrl', '4.1.4']['evaluation']['make_soup'][
        'accuracy']]


@pytest.mark.timeout(180)
@pytest.mark.parametrize('continued', [
    pytest.param({'resume': True}, id='resume'),
    pytest.param({'resume_stages': ('4.1.4',)}, id='retry-of-the-interrupted-stage')])
def test_resume_after_interruption(tmp_path, monkeypatch, continued):
    profile = tiny_profile(agents=['hrl'], stages=['4.1.2', '4.1.4'])
    finished = StageRunner(profile, 'hrl', 0, STAGES['4.1.2'], tmp_path).run()
    marker = tmp_path / 'hrl' / 'seed0' / '4.1.2' / curriculum.RESULT_FILE
    mtime = marker.stat().st_mtime_ns
    # interrupt 4.1.4 after its second cycle, as a kill signal would
    import threading
    stop = threading.Event()
    lines = []

    def log(line):
        lines.append(line)
        if 'steps=' in line and len(lines) >= 3:
            stop.set()

    monkeypatch.setattr(experiments, 'PROGRESS_LINE_S', 0.0)
    run_chain(profile, 'hrl', 0, tmp_path, stop_event=stop, log=log)
    folder = tmp_path / 'hrl' / 'seed0' / '4.1.4'
    assert curriculum.read_result(folder) is None
    interrupted = curriculum.read_progress(folder)
    assert 0 < len(interrupted) < HRL_CYCLES
    with pytest.raises(StageError, match='--resume'):
        run_chain(profile, 'hrl', 0, tmp_path, log=lambda line: None)
    lines.clear()
    results = run_chain(profile, 'hrl', 0, tmp_path, log=lines.append, **continued)
    assert marker.stat().st_mtime_ns == mtime
    assert results['4.1.2'] == finished
    assert any('4.1.2] already finished' in line for line in lines)
    assert any(f'resumed at step {interrupted[-1]["steps"]}' in line for line in lines)
    assert results['4.1.4']['cycles'] == HRL_CYCLES
    progress = curriculum.read_progress(folder)
    assert [r['cycles'] for r in progress] == list(range(1, HRL_CYCLES + 1))


def test_the_schedule_takes_the_longest_path_of_stages_first():
    profile = tiny_profile(stages=list(STAGES))
    assert experiments.downstream_depth(profile.stage_list()) == {
        '4.1.1': 1, '4.1.2': 4, '4.1.3': 1, '4.1.4': 3, '4.1.5': 2, '4.1.6': 1}
    schedule = experiments.stage_schedule(profile)
    assert schedule[:4] == [('hrl', 0, '4.1.2'), ('dqn', 0, '4.1.2'), ('hrl', 0, '4.1.4'),
                            ('dqn', 0, '4.1.4')]
    assert sorted(schedule) == sorted((agent, 0, stage) for agent in ('hrl', 'dqn')
                                      for stage in STAGES)
    # the leaves: the three tasks from scratch first, then one, then the lifelong stage
    assert schedule[-6:] == [(agent, 0, stage) for stage in ('4.1.3', '4.1.1', '4.1.6')
                             for agent in ('hrl', 'dqn')]
    chores = dataclasses.replace(profile, task_files=['tea_and_clean_stove'])
    depth = experiments.downstream_depth(chores.stage_list())
    assert depth['4.1.2'] == 4 + len(chores.chores()) > 4


@pytest.mark.timeout(300)
def test_parallel_stages_equal_the_chains_and_wait_for_their_parents(tmp_path, capfd):
    from run_helpers import run_files
    profile = tiny_profile(stages=['4.1.1', '4.1.2', '4.1.4'])
    assert experiments.run_profile(profile, tmp_path / 'chains', workers=1,
                                   log=lambda line: None) == []
    capfd.readouterr()
    assert experiments.run_profile(profile, tmp_path / 'stages', workers=3,
                                   log=lambda line: None) == []
    lines = capfd.readouterr().out.splitlines()
    assert run_files(tmp_path / 'stages') == run_files(tmp_path / 'chains')
    for agent in profile.agents:
        done = next(i for i, line in enumerate(lines)
                    if line.startswith(f'[{agent} seed0 4.1.2] done'))
        start = next(i for i, line in enumerate(lines)
                     if line.startswith(f'[{agent} seed0 4.1.4] start'))
        assert done < start, lines


@pytest.mark.timeout(300)
def test_a_failed_stage_stops_only_its_own_chain(tmp_path):
    profile = tiny_profile(stages=['4.1.1', '4.1.2', '4.1.4'])
    interrupted = tmp_path / 'hrl' / 'seed0' / '4.1.2' / 'train' / 'checkpoint.pt'
    interrupted.parent.mkdir(parents=True)
    interrupted.write_bytes(b'an interrupted run')
    errors = experiments.run_profile(profile, tmp_path, workers=2, log=lambda line: None)
    assert len(errors) == 1 and 'stage 4.1.2' in errors[0] and '--resume' in errors[0]
    assert not (tmp_path / 'hrl' / 'seed0' / '4.1.4').exists()
    assert curriculum.read_result(tmp_path / 'hrl' / 'seed0' / '4.1.1') is not None
    for stage in profile.stages:
        assert curriculum.read_result(tmp_path / 'dqn' / 'seed0' / stage) is not None


@pytest.mark.timeout(120)
def test_missing_or_corrupt_stage_checkpoint_is_a_clear_error(tmp_path):
    profile = tiny_profile(agents=['dqn'], stages=['4.1.4'])
    with pytest.raises(StageError, match='4.1.2.*has not finished'):
        StageRunner(profile, 'dqn', 0, STAGES['4.1.4'], tmp_path).run()
    StageRunner(profile, 'dqn', 0, STAGES['4.1.2'], tmp_path).run()
    parent = tmp_path / 'dqn' / 'seed0' / '4.1.2'
    checkpoint = parent / curriculum.read_result(parent)['checkpoint']
    data = checkpoint.read_bytes()
    checkpoint.write_bytes(data[:len(data) // 2])
    with pytest.raises(StageError, match=r'stage 4\.1\.2: checkpoint .*checkpoint\.pt is corrupt'):
        StageRunner(profile, 'dqn', 0, STAGES['4.1.4'], tmp_path).run()
    checkpoint.unlink()
    with pytest.raises(StageError, match=r'stage 4\.1\.2: checkpoint .*checkpoint\.pt is missing'):
        StageRunner(profile, 'dqn', 0, STAGES['4.1.4'], tmp_path).run()
    assert experiments.main(['--profile', 'quick', '--stages', '4.1.4', '--agents', 'dqn',
                             '--seeds', '0', '--workers', '1', '--no-report',
                             '--out', str(tmp_path)]) == 1


@pytest.mark.timeout(120)
def test_a_malformed_launch_time_is_ignored_with_a_warning(tmp_path, monkeypatch, capsys):
    profile = tmp_path / 'profile.yaml'
    profile.write_text(yaml.safe_dump({
        'name': 'launch', 'seeds': [0], 'agents': ['dqn_table'], 'stages': ['4.1.1'],
        'hparams': {'dqn_table': 'dqn_table'}, 'eval_episodes': 1, 'usage_episodes': 1}))
    monkeypatch.setenv(experiments.LAUNCHED_AT_VARIABLE, 'yesterday')
    out = tmp_path / 'run'
    assert experiments.main(['--profile', str(profile), '--out', str(out), '--workers', '1',
                             '--no-report']) == 0
    assert "ignoring HRL_MAIN_LAUNCHED_AT='yesterday'" in capsys.readouterr().err
    run_time = json.loads((out / curriculum.RUN_TIME_FILE).read_text(encoding='utf-8'))
    assert run_time['complete'] and 'since_launch_s' not in run_time


def test_cli_rejects_bad_input(capsys):
    assert experiments.main(['--profile', 'nope']) == 2
    assert 'nope' in capsys.readouterr().err
    assert experiments.main(['--stages', '4.2']) == 2
    assert experiments.main(['--agents', 'ppo']) == 2
    assert experiments.main(['--layout', 'no_such_layout']) == 2
    assert 'no_such_layout' in capsys.readouterr().err


def test_a_finished_stage_with_other_hyperparameters_is_not_reused(tmp_path):
    profile = tiny_profile(agents=['dqn_table'], stages=['4.1.1'],
                           hparams={'dqn_table': {'agent': 'dqn_table', 'episodes': 30}})
    first = StageRunner(profile, 'dqn_table', 0, STAGES['4.1.1'], tmp_path).run()
    profile.hparams['dqn_table'] = {'agent': 'dqn_table', 'episodes': 60}  # a budget: kept
    assert StageRunner(profile, 'dqn_table', 0, STAGES['4.1.1'], tmp_path).run() == first
    profile.hparams['dqn_table'] = {'agent': 'dqn_table', 'episodes': 30,
                                    'q': {'gamma': 0.5}}
    with pytest.raises(StageError, match=r'finished with other hyperparameters \(q\)'):
        StageRunner(profile, 'dqn_table', 0, STAGES['4.1.1'], tmp_path).run()


CHORE = """tasks:
  fetch_tea:
    id: 12
    goal: {all_of: [safe_kitchen], has_tea: true}
    canonical: [[cabinet, [open_door, get_tea, close_door]]]
"""


@pytest.mark.timeout(300)
def test_a_task_file_adds_a_chore_stage_after_the_curriculum(tmp_path, capsys, monkeypatch):
    from hrl_agent.lab.report import write_report
    chore = tmp_path / 'chore.yaml'
    chore.write_text(CHORE)
    profile = tmp_path / 'profile.yaml'
    profile.write_text(yaml.safe_dump({
        'name': 'chores', 'seeds': [0], 'agents': ['hrl_table', 'dqn_table'],
        'stages': ['4.1.1'], 'hparams': {'hrl_table': 'hrl_table', 'dqn_table': 'dqn_table'},
        'max_steps': {'hrl_table': 200000, 'dqn_table': 200000}, 'eval_episodes': 2,
        'usage_episodes': 2}))
    out = tmp_path / 'run'
    monkeypatch.setenv(experiments.LAUNCHED_AT_VARIABLE, str(time.time() - 3600))
    assert experiments.main(['--profile', str(profile), '--task-file', str(chore),
                             '--out', str(out), '--workers', '1']) == 0
    assert 'stages 4.1.1,new.fetch_tea' in capsys.readouterr().out
    for agent in ('hrl_table', 'dqn_table'):
        result = curriculum.read_result(out / agent / 'seed0' / 'new.fetch_tea')
        assert result['reached_threshold'] and result['accuracy'] == 100, agent
        assert set(result['evaluation']) == {'make_pancakes', 'fetch_tea'}
        assert result['retention'] == [1, 1], agent  # make_pancakes kept
    hparams = yaml.safe_load((out / 'hrl_table' / 'seed0' / '4.1.1' / 'train' / 'hparams.yaml')
                             .read_text())
    assert hparams['env']['extra_tasks'] == []  # the curriculum's stages stay as they were
    run_time = json.loads((out / curriculum.RUN_TIME_FILE).read_text(encoding='utf-8'))
    assert run_time['complete'] and run_time['workers'] == 1 and run_time['wall_s'] > 0
    assert run_time['since_launch_s'] >= 3600 + run_time['wall_s']
    text = write_report(out).read_text(encoding='utf-8')
    assert f'took {run_time["wall_s"]:.0f} s wall for its stages' in text
    assert f'{run_time["since_launch_s"]:.0f} s from the start of the job script' in text
    assert json.loads((out / 'report' / 'summary.json').read_text())['run_time'] == run_time
    section = text.split('## New chores from task files')[1].split('## ')[0]
    assert '| fetch_tea | 4.1.1 | HRL (tables) |' in section
    with pytest.raises(ValueError, match='bad task_files: task file .*broken.yaml'):
        broken = tmp_path / 'broken.yaml'
        broken.write_text('tasks: {brew: {id: 13, goal: {has_coffee: true}}}\n')
        Profile.from_dict(dict(yaml.safe_load(profile.read_text()), task_files=[str(broken)]))

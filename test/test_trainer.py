"""Trainers: smoke runs, determinism, resume after a kill, lifelong stages, refusals."""

import dataclasses
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

from config_helpers import changed_set
import numpy as np
import pytest
import torch

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import load_hparams
from hrl_agent.learn.trainer import GREEDY_CHECK_STEPS
from hrl_agent.learn.trainers import build_trainer


def smoke(agent, **changes):
    return changed_set('smoke', agent, **changes)


def all_weights(trainer):
    if trainer.kind == 'dqn':
        learners = [trainer.agent.q]
    else:
        learners = trainer.agent.subpolicies + [m for _, m in sorted(
            trainer.agent.masters.items())]
    return [p.detach().clone() for learner in learners
            for net in (learner.online, learner.target) for p in net.parameters()]


def same(a, b):
    return len(a) == len(b) and all(torch.equal(x, y) for x, y in zip(a, b))


@pytest.mark.timeout(120)
@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
def test_smoke_training_reports_progress(world, agent):
    progress = []
    trainer = build_trainer(agent, smoke(agent), ['make_tea', 'clean_stove'], world=world)
    status = trainer.run(on_progress=progress.append)
    assert status['steps'] > 300 and status['episodes'] >= 4
    assert len(progress) == (4 if agent == 'hrl' else 6)
    last = progress[-1]
    for key in ('steps', 'episodes', 'success_rate', 'episode_rewards', 'losses', 'epsilons',
                'subpolicy_usage', 'elapsed_s'):
        assert key in last
    assert sum(last['subpolicy_usage']) > 0
    assert set(last['success_rate']) == {'make_tea', 'clean_stove'}
    assert any(v is not None for v in last['losses'].values())
    evaluation = trainer.evaluate(episodes=10)
    assert set(evaluation['accuracy']) == {'make_tea', 'clean_stove'}


@pytest.mark.timeout(120)
@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
def test_same_seed_same_weights_and_actions(world, agent):
    runs = []
    for _ in range(2):
        trainer = build_trainer(agent, smoke(agent), ['make_tea'], world=world, seed=11)
        trainer.run()
        runs.append(trainer)
    assert same(all_weights(runs[0]), all_weights(runs[1]))
    obs = world.observe(world.initial_state(), 2)
    assert runs[0].greedy_act()(obs) == runs[1].greedy_act()(obs)
    other = build_trainer(agent, smoke(agent), ['make_tea'], world=world, seed=12)
    other.run()
    assert not same(all_weights(runs[0]), all_weights(other))


@pytest.mark.timeout(120)
def test_two_torch_threads_are_deterministic(world):
    """Thesis-sized DQN on two torch threads (the products split over both): same weights."""
    hp = load_hparams('thesis_dqn', 'dqn')
    hp = dataclasses.replace(hp, torch_threads=2, q=dataclasses.replace(
        hp.q, learning_starts=100, buffer_size=5000))
    threads = torch.get_num_threads()
    try:
        runs = []
        for _ in range(2):
            trainer = build_trainer('dqn', hp, ['make_pancakes'], world=world, seed=3)
            trainer.run(max_steps=400)
            runs.append(trainer)
    finally:
        torch.set_num_threads(threads)
    assert runs[0].agent.q.updates >= 300
    assert same(all_weights(runs[0]), all_weights(runs[1]))


@pytest.mark.timeout(180)
@pytest.mark.parametrize('agent, stop', [('hrl', 200), ('dqn', 150)])
def test_resume_after_kill_matches_an_uninterrupted_run(world, tmp_path, agent, stop):
    tasks = ['make_tea', 'clean_stove']
    reference = build_trainer(agent, smoke(agent), tasks, world=world, seed=5)
    reference.run()
    killed = build_trainer(agent, smoke(agent), tasks, world=world, seed=5, out_dir=tmp_path)
    killed.run(max_steps=stop)  # saved after every cycle/episode, then "killed"
    assert 0 < killed.steps < reference.steps
    del killed
    resumed = build_trainer(agent, smoke(agent), tasks, world=world, seed=5,
                            out_dir=tmp_path, resume=True)
    assert resumed.status()['resumed']
    resumed.run()
    assert resumed.status()['steps'] == reference.status()['steps']
    assert same(all_weights(resumed), all_weights(reference))
    assert resumed.tracker.state_dict() == reference.tracker.state_dict()
    if agent == 'dqn':
        assert np.array_equal(resumed.agent.buffer.obs, reference.agent.buffer.obs)
        assert resumed.agent.buffer.pos == reference.agent.buffer.pos
        assert sorted(p.name for p in (tmp_path / 'replay').iterdir())  # snapshot + chunks


def test_dqn_replay_files_are_snapshot_plus_chunks(world, tmp_path):
    trainer = build_trainer('dqn', smoke('dqn', episodes=5), ['make_tea'], world=world,
                            out_dir=tmp_path)
    trainer.run()
    names = sorted(p.name for p in (tmp_path / 'replay').iterdir())
    # full_replay_every 3: snapshot at save 1, chunks at saves 2-3, snapshot at 4, chunk at 5
    assert len([n for n in names if n.startswith('snapshot')]) == 1
    assert len([n for n in names if n.startswith('chunk')]) == 1


def test_resume_without_checkpoint_starts_fresh_and_refuses_changes(world, tmp_path):
    trainer = build_trainer('hrl', smoke('hrl'), ['make_tea'], world=world, out_dir=tmp_path,
                            resume=True)
    assert not trainer.status()['resumed']
    trainer.run(max_steps=100)
    with pytest.raises(ValueError, match='hyperparameters'):
        build_trainer('hrl', smoke('hrl', collect_steps=50), ['make_tea'], world=world,
                      out_dir=tmp_path, resume=True)
    with pytest.raises(ValueError, match='tasks or seed'):
        build_trainer('hrl', smoke('hrl'), ['clean_stove'], world=world, out_dir=tmp_path,
                      resume=True)
    longer = build_trainer('hrl', smoke('hrl', cycles=6), ['make_tea'], world=world,
                           out_dir=tmp_path, resume=True)
    assert longer.run()['cycles'] == 6


@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
def test_resume_of_a_checkpoint_without_the_newer_switches(world, tmp_path, agent):
    tasks = ['make_tea']
    build_trainer(agent, smoke(agent), tasks, world=world, out_dir=tmp_path).run(max_steps=100)
    path = tmp_path / 'checkpoint.pt'
    state = checkpoint.load(path, agent)
    for key in ('flush_denormal', 'parallel_updates'):  # fields added later
        state['config'].pop(key, None)
    checkpoint.save(path, agent, state)
    assert build_trainer(agent, smoke(agent), tasks, world=world, out_dir=tmp_path,
                         resume=True).resumed
    # flush_denormal is a numerics switch a resumed run may turn on
    switched = build_trainer(agent, smoke(agent, flush_denormal=True), tasks, world=world,
                             out_dir=tmp_path, resume=True)
    assert switched.resumed and switched.config.flush_denormal
    torch.set_flush_denormal(False)


@pytest.mark.timeout(120)
def test_algorithm_3_keeps_old_masters_and_buffers(world, tmp_path):
    first = build_trainer('hrl', smoke('hrl', cycles=8), ['make_tea', 'clean_stove'],
                          world=world, out_dir=tmp_path / 'stage1')
    first.run()
    stage = build_trainer('hrl', smoke('hrl'), ['make_tea', 'clean_stove'],
                          new_task='make_soup', init_checkpoint=tmp_path / 'stage1',
                          world=world, out_dir=tmp_path / 'stage2')
    old_masters = {t: [p.clone() for p in m.online.parameters()]
                   for t, m in stage.agent.masters.items()}
    progress = []
    status = stage.run(on_progress=progress.append)
    assert status['algorithm'] == 3 and status['steps'] == 400
    assert {p['task'] for p in progress} == {'make_soup'}
    assert [('remind' in p) for p in progress] == [True, False, True, False]
    assert status['masters'] == ['clean_stove', 'make_soup', 'make_tea']
    for task_id, params in old_masters.items():
        assert all(torch.equal(a, b) for a, b in
                   zip(params, stage.agent.masters[task_id].online.parameters()))
    # sub-policy epsilon of algorithm 3 follows its own decay (1e3 in smoke)
    assert progress[-1]['epsilons']['subpolicy'] < 0.8
    retrained = stage.retrain_master('make_tea')
    assert 0.0 <= retrained['success_rate'] <= 1.0
    assert stage.status()['steps'] == 400
    evaluation = stage.evaluate(episodes=5)
    assert evaluation['retention'][1] == 2


def test_dqn_lifelong_trains_on_old_and_new(world, tmp_path):
    first = build_trainer('dqn', smoke('dqn'), ['make_tea'], world=world, out_dir=tmp_path)
    first.run()
    second = build_trainer('dqn', smoke('dqn', episodes=12), ['make_tea'],
                           new_task='clean_stove', init_checkpoint=tmp_path, world=world)
    assert same(all_weights(second), all_weights(first))
    assert np.array_equal(second.agent.buffer.obs, first.agent.buffer.obs)
    tasks = []
    second.run(on_progress=lambda p: tasks.append(p['task']))
    assert set(tasks) == {'make_tea', 'clean_stove'}
    assert second.target_tasks[0].name == 'clean_stove'


def test_stop_event_and_max_steps(world):
    trainer = build_trainer('hrl', smoke('hrl', cycles=50), ['make_tea'], world=world)
    stop = threading.Event()

    def on_progress(progress):
        if progress['cycles'] == 2:
            stop.set()
    assert trainer.run(stop_event=stop, on_progress=on_progress)['cycles'] == 2
    assert trainer.run(max_steps=350)['steps'] == 400


def test_end_cycle_at_threshold_holds_for_one_run_even_when_it_raises(world, monkeypatch):
    trainer = build_trainer('hrl', smoke('hrl', cycles=5), ['make_tea'], world=world)
    seen = []

    def failing_unit():
        seen.append(trainer.end_cycle_at_threshold)
        raise RuntimeError('unit failed')
    monkeypatch.setattr(trainer, '_run_unit', failing_unit)
    with pytest.raises(RuntimeError, match='unit failed'):
        trainer.run(stop_at_threshold=True, end_cycle_at_threshold=True)
    assert seen == [True] and not trainer.end_cycle_at_threshold


def test_stop_at_threshold(world):
    # a threshold of 1% with every episode truncated at 60 steps is met only by a success;
    # so check the bookkeeping on a forced success instead
    trainer = build_trainer('dqn', smoke('dqn', success_threshold=0.01), ['clean_stove'],
                            world=world)
    trainer.tracker.record(1, True, 5, 0.1)
    assert trainer.run(stop_at_threshold=True)['episodes'] == 0
    assert trainer.status()['threshold_steps'] == 5


def test_stop_at_greedy_waits_for_greedy_episodes_to_solve(world, monkeypatch):
    trainer = build_trainer('dqn', smoke('dqn', success_threshold=0.01, episodes=100),
                            ['clean_stove'], world=world)
    trainer.tracker.record(1, True, 5, 0.1)
    checks = []

    def evaluate(tasks, episodes):
        checks.append((trainer.steps, tasks, episodes))
        return {'accuracy': {'clean_stove': 1.0 if len(checks) == 3 else 0.0}}
    monkeypatch.setattr(trainer, 'evaluate', evaluate)
    progress = []
    status = trainer.run(max_steps=10000, stop_at_threshold=True, stop_at_greedy=True,
                         on_progress=progress.append)
    assert progress and all(p['awaiting_greedy'] for p in progress)
    unmet = build_trainer('dqn', smoke('dqn', episodes=1), ['clean_stove'], world=world)
    unmet.run(stop_at_threshold=True, stop_at_greedy=True, on_progress=progress.append)
    assert progress[-1]['awaiting_greedy'] is False
    # the threshold's stop waits: greedy checked at once, then every 1,000 steps or more
    assert [tasks for _, tasks, _ in checks] == [['clean_stove']] * 3
    assert {episodes for _, _, episodes in checks} == {1}
    steps = [steps for steps, _, _ in checks]
    assert steps[0] == 0 and all(b - a >= GREEDY_CHECK_STEPS for a, b in zip(steps, steps[1:]))
    assert status['greedy_solved_steps'] == steps[2] == status['steps']
    assert status['threshold_steps'] == 5
    # once solved it stays solved: no further check
    assert trainer.run(max_steps=20000, stop_at_threshold=True, stop_at_greedy=True)[
        'steps'] == steps[2]
    assert len(checks) == 3


@pytest.mark.parametrize('kwargs, match', [
    ({'agent': 'ppo'}, 'agent'),
    ({'tasks': []}, 'no tasks'),
    ({'tasks': ['make_tea', 'make_tea']}, 'repeat'),
    ({'tasks': ['brew_coffee']}, 'unknown task'),
    ({'tasks': ['do_nothing']}, 'do_nothing'),
    ({'new_task': 'make_soup'}, 'init_checkpoint'),
])
def test_bad_arguments(world, kwargs, match):
    args = {'agent': 'hrl', 'tasks': ['make_tea']}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        build_trainer(args['agent'], smoke('hrl') if args['agent'] != 'ppo' else {},
                      args['tasks'], new_task=args.get('new_task'), world=world)


def test_wrong_kind_and_k_mismatch_refused(world, tmp_path):
    hrl = build_trainer('hrl', smoke('hrl', cycles=1), ['make_tea'], world=world)
    hrl.run()
    path = hrl.save(tmp_path / 'hrl.pt')
    with pytest.raises(ValueError, match="'hrl'"):
        build_trainer('dqn', smoke('dqn'), ['make_tea'], new_task='make_soup',
                      init_checkpoint=path, world=world)
    with pytest.raises(ValueError, match='K='):
        build_trainer('hrl', smoke('hrl', num_subpolicies=3), ['make_tea'],
                      new_task='make_soup', init_checkpoint=path, world=world)
    with pytest.raises(ValueError, match='old task'):
        build_trainer('hrl', smoke('hrl'), ['clean_stove'], new_task='make_soup',
                      init_checkpoint=path, world=world)


KILL_SCRIPT = """
import sys
from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import load_hparams, to_dict
from hrl_agent.learn.trainers import build_trainer
config = to_dict(load_hparams('smoke', sys.argv[1]))
config[sys.argv[3]] = 40
build_trainer(sys.argv[1], config, ['make_tea'], out_dir=sys.argv[2], seed=9,
              resume=True).run()
"""


@pytest.mark.timeout(240)
@pytest.mark.parametrize('agent, budget', [('hrl', 'cycles'), ('dqn', 'episodes')])
def test_resume_after_sigkill(world, tmp_path, agent, budget):
    repo = pathlib.Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONPATH=str(repo))
    script = tmp_path / 'train.py'
    script.write_text(KILL_SCRIPT)
    out = tmp_path / 'run'
    process = subprocess.Popen([sys.executable, str(script), agent, str(out), budget], env=env)
    try:
        deadline = time.monotonic() + 120
        while not (out / 'checkpoint.pt').exists() and process.poll() is None:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(0.3)
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait(timeout=30)
    config = smoke(agent, **{budget: 40})
    resumed = build_trainer(agent, config, ['make_tea'], world=world, out_dir=out, seed=9,
                            resume=True)
    done = resumed.status()['cycles' if agent == 'hrl' else 'episodes']
    assert resumed.status()['resumed'] and 0 < done < 40
    resumed.run()
    reference = build_trainer(agent, config, ['make_tea'], world=world, seed=9)
    reference.run()
    assert same(all_weights(resumed), all_weights(reference))


def test_new_task_resume_without_any_checkpoint_refused(world, tmp_path):
    with pytest.raises(ValueError, match='init_checkpoint'):
        build_trainer('hrl', smoke('hrl'), ['make_tea'], new_task='make_soup', world=world,
                      out_dir=tmp_path, resume=True)


@pytest.mark.timeout(120)
def test_save_and_status_from_another_thread_while_training(world, tmp_path):
    trainer = build_trainer('hrl', smoke('hrl', cycles=30), ['make_tea'], world=world)
    worker = threading.Thread(target=trainer.run)
    worker.start()
    paths = []
    while worker.is_alive() and len(paths) < 3:
        trainer.status()
        paths.append(trainer.save(tmp_path / f'{len(paths)}.pt'))
        time.sleep(0.05)
    worker.join(timeout=100)
    assert not worker.is_alive() and paths
    for path in paths:
        assert checkpoint.load(path, 'hrl')['cycle'] <= 30


def test_hrl_saves_rewrite_only_changed_buffers(world, tmp_path):
    tasks = []
    trainer = build_trainer('hrl', smoke('hrl', cycles=6), ['make_tea', 'clean_stove'],
                            world=world, out_dir=tmp_path)
    folder = tmp_path / 'replay'
    files = []

    def on_progress(progress):
        tasks.append(world.recipes.task(progress['task']).id)
        files.append({p.name: p.stat().st_mtime_ns for p in folder.iterdir()})
    trainer.run(on_progress=on_progress)
    assert len(set(tasks)) == 2
    for cycle in range(1, 6):
        changed = {name for name, mtime in files[cycle].items()
                   if files[cycle - 1].get(name) != mtime}
        # exactly the sampled task's two buffers were written
        assert {int(name.split('-')[1]) for name in changed} == {tasks[cycle]}
        assert len(changed) == 2
    trainer.save()
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == files[-1]


def test_resume_without_master_resets_is_exact(world, tmp_path):
    config = smoke('hrl', reset_master_each_cycle=False)
    reference = build_trainer('hrl', config, ['make_tea'], world=world, seed=2)
    reference.run()
    killed = build_trainer('hrl', config, ['make_tea'], world=world, seed=2, out_dir=tmp_path)
    killed.run(max_steps=200)
    resumed = build_trainer('hrl', config, ['make_tea'], world=world, seed=2,
                            out_dir=tmp_path, resume=True)
    resumed.run()
    assert same(all_weights(resumed), all_weights(reference))
    assert resumed.agent.masters[2].updates == reference.agent.masters[2].updates > 0

"""The experiments of thesis chapter 4: the six-stage curriculum for both agents, resumable.

Stages (section 4.1), each for the HRL agent and the multi-task DQN baseline:

- 4.1.1 make_pancakes; 4.1.2 make_tea + make_pasta; 4.1.3 make_tea + make_pasta +
  make_omelette (HRL: algorithm 2; DQN: algorithm 4, from scratch);
- 4.1.4 make_soup after 4.1.2; 4.1.5 clean_stove after 4.1.4; 4.1.6 make_pancakes after
  4.1.5 (HRL: algorithm 3 from the previous stage's checkpoint, reminded of the old tasks;
  DQN: algorithm 4 in lifelong mode, the previous model trained on old plus new tasks).

A chain is the stages of one (agent, seed); a stage starts from its parent's checkpoint. The
local backend's ``--workers`` processes each take the next stage whose parent has finished, of
any chain, the longest remaining path of stages first; on a cluster (``--backend ray``,
:mod:`hrl_agent.lab.ray_backend`) each chain is one Ray task.
Every stage lives in ``<out>/<agent>/seed<N>/<stage>/``: the trainer's own folder
(``train/``, its checkpoints), ``progress.jsonl`` (one line per cycle or episode) and, once
the stage is finished, ``result.json`` (the stage-done marker). A finished stage is never
rerun; ``--resume`` continues an interrupted stage from its trainer's checkpoint.
"""

import argparse
import concurrent.futures
import dataclasses
import functools
import json
import math
import multiprocessing
import os
import pathlib
import signal
import sys
import threading
import time

import numpy as np
import yaml

from hrl_agent.lab.stages import AGENTS, chore_stages, old_tasks, PROGRESS_FILE, \
    proposed_tasks, read_progress, read_result, RESULT_FILE, RUN_TIME_FILE, seen_tasks, Stage, \
    stage_dir, StageError, STAGES, to_plain, USAGE_FIGURES, with_parents, write_json
from kitchen_sim.paths import resolve_config_file
from kitchen_sim.yaml_files import read_yaml

LAUNCHED_AT_VARIABLE = 'HRL_MAIN_LAUNCHED_AT'  # epoch seconds when a job script started
PROGRESS_LINE_S = 10.0  # at most one progress line per stage this often


@dataclasses.dataclass
class Profile:
    """What a run trains: seeds, agents, stages, hyperparameters and budgets (a YAML file)."""

    name: str
    seeds: list
    agents: list
    stages: list
    hparams: dict                  # agent -> name in config/hparams, path or mapping
    max_steps: dict = dataclasses.field(default_factory=dict)  # agent -> step cap per stage
    stop_at_threshold: bool = True
    stop_at_greedy: bool = False   # with stop_at_threshold: also wait for greedy to solve
    # with stop_at_threshold: a hierarchy's cycle ends at the episode meeting the threshold
    end_cycle_at_threshold: bool = False
    threshold: int = 75            # successes out of the last 100 episodes (rho)
    eval_episodes: int = 100
    usage_episodes: int = 100
    usage_random_start: bool = True
    retrain_master_cycles: int = 1  # figure 4.8b: cycles of re-training the master
    layout: str | None = None      # house layout for every stage; None: each set's env.layout
    task_files: list = dataclasses.field(default_factory=list)  # a stage per chore in them
    description: str = ''

    @classmethod
    def load(cls, name_or_path) -> 'Profile':
        """Read ``config/experiments/<name>.yaml`` or a YAML file path."""
        path = resolve_config_file(name_or_path, 'experiments')
        data = read_yaml(path)
        if not isinstance(data, dict):
            raise ValueError(f'{path}: an experiment profile must be a mapping')
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: dict, source='<profile>') -> 'Profile':
        """Validate and cast a profile mapping (hyperparameter sets are loaded to check them)."""
        unknown = set(data) - {field.name for field in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f'{source}: unknown profile fields {sorted(unknown)}')
        missing = [name for name in ('name', 'seeds', 'agents', 'stages', 'hparams')
                   if name not in data]
        if missing:
            raise ValueError(f'{source}: missing profile fields {missing}')
        agents = [str(agent) for agent in data['agents']]
        for agent in agents:
            if agent not in AGENTS:
                raise ValueError(f'{source}: unknown agent {agent!r}; agents are {AGENTS}')
        values = dict(data, agents=agents, hparams=dict(data['hparams']),
                      seeds=[_integer(source, 'seeds', seed) for seed in data['seeds']],
                      stages=with_parents([str(stage) for stage in data['stages']]),
                      max_steps={agent: None if value is None
                                 else _integer(source, f'max_steps.{agent}', value)
                                 for agent, value in (data.get('max_steps') or {}).items()})
        for name in ('threshold', 'eval_episodes', 'usage_episodes', 'retrain_master_cycles'):
            if name in values:
                values[name] = _integer(source, name, values[name])
        for name in ('stop_at_threshold', 'stop_at_greedy', 'end_cycle_at_threshold',
                     'usage_random_start'):
            if name in values and not isinstance(values[name], bool):
                raise ValueError(f'{source}: {name} must be true or false, got '
                                 f'{values[name]!r}')
        files = values.get('task_files') or []
        if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
            raise ValueError(f'{source}: task_files must be a list of task file names or '
                             f'paths, got {files!r}')
        values['task_files'] = files
        if files:
            from kitchen_sim.rules import Recipes
            try:
                Recipes.load(extra_tasks=files)
            except (OSError, ValueError) as error:
                raise ValueError(f'{source}: bad task_files: {error}') from None
        if values.get('layout') is not None:
            from kitchen_sim.world import World
            values['layout'] = str(values['layout'])
            try:
                World.load(values['layout'])
            except (OSError, ValueError) as error:
                raise ValueError(f'{source}: bad layout {values["layout"]!r}: {error}') from None
        for name in ('stop_at_greedy', 'end_cycle_at_threshold'):
            if values.get(name) and not values.get('stop_at_threshold', True):
                raise ValueError(f'{source}: {name} needs stop_at_threshold: true (it only '
                                 'changes how the threshold stops a stage)')
        profile = cls(**values)
        if not 0 < profile.threshold <= 100:
            raise ValueError(f'{source}: threshold must be in 1..100, got {profile.threshold}')
        for agent in agents:
            if agent not in profile.hparams:
                raise ValueError(f'{source}: no hparams for agent {agent!r}')
            config = profile.agent_hparams(agent)
            if round(100 * config.success_threshold) != profile.threshold:
                raise ValueError(f'{source}: threshold {profile.threshold} disagrees with the '
                                 f"{agent} hyperparameters' success_threshold "
                                 f'{config.success_threshold}')
        return profile

    def agent_hparams(self, agent: str, stage: Stage | None = None):
        """The agent's hyperparameter set, on the profile's layout when it names one.

        A chore stage's set also knows the profile's task files (the curriculum's stages
        stay as they were, so adding a chore to a finished run reruns nothing).
        """
        from hrl_agent.learn.config import load_hparams, with_extra_tasks
        config = load_hparams(self.hparams[agent], agent)
        if stage is not None and stage.known is not None:
            config = with_extra_tasks(config, self.task_files)
        if self.layout is None:
            return config
        return dataclasses.replace(config, env=dataclasses.replace(config.env,
                                                                   layout=self.layout))

    def chores(self) -> list:
        """The tasks the task files define, in file order (each gets a stage)."""
        if not self.task_files:
            return []
        from kitchen_sim.rules import Recipes
        shipped = {task.name for task in Recipes.load().tasks}
        return [task.name for task in Recipes.load(extra_tasks=self.task_files).tasks
                if task.name not in shipped]

    def stage_list(self) -> list:
        """The stages to run in order: the curriculum's, then one per chore."""
        stages = [STAGES[name] for name in self.stages]
        return stages + list(chore_stages(self.stages[-1], self.chores()))


def _integer(source, name, value) -> int:
    """``value`` as an int (YAML may hold ``1e4`` as a string), or a ValueError naming it."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number) or number != int(number) or isinstance(value, bool):
        raise ValueError(f'{source}: {name} must be an integer, got {value!r}')
    return int(number)


def success_percent(record: dict, task: str):
    """Successes over the last 100 training episodes of ``task`` in a progress record, in %."""
    value = (record.get('success_rate') or {}).get(task)
    return None if value is None else 100.0 * float(value)


def per_task_evaluation(evaluation: dict, tasks) -> dict:
    """{task: accuracy %, mean and optimal greedy length, optimality ratio} of an evaluation.

    The optimality ratio is the mean greedy episode length (failed episodes at their full
    length) over the optimal plan length from the same starts. An HRL task whose master was
    never trained (never sampled for a cycle) has accuracy 0 and ``no_master`` set.
    """
    out = {}
    no_master = set(evaluation.get('no_master') or ())
    for task in tasks:
        mean_length = (evaluation.get('mean_length') or {}).get(task)
        optimal = (evaluation.get('optimal_length') or {}).get(task)
        out[task] = {
            'accuracy': 100.0 * float(evaluation['accuracy'][task]),
            'no_master': task in no_master,
            'mean_length': None if mean_length is None else float(mean_length),
            'optimal_length': None if optimal is None else float(optimal),
            'optimality_ratio': (float(mean_length) / float(optimal)
                                 if optimal and mean_length is not None else None),
            'solved_length_ratio': (evaluation.get('length_ratio') or {}).get(task),
        }
    return out


def threshold_reached(record: dict, tasks, threshold: int) -> bool:
    """Whether every task in ``tasks`` is at or over the threshold in a progress record."""
    values = [success_percent(record, task) for task in tasks]
    return all(value is not None and value >= threshold for value in values)


def checkpoint_error(stage: str, path) -> str | None:
    """Why the checkpoint of ``stage`` at ``path`` cannot be used, or None when it can."""
    from hrl_agent.learn import checkpoint
    path = pathlib.Path(path)
    if not path.is_file():
        return f'stage {stage}: checkpoint {path} is missing'
    try:
        checkpoint.load(path)
    except ValueError as error:
        return f'stage {stage}: checkpoint {path} is corrupt ({error})'
    return None


class StageRunner:
    """Runs one stage of one (agent, seed) chain to its end, or until stopped."""

    def __init__(self, profile: Profile, agent: str, seed: int, stage: Stage, out,
                 resume=False, stop_event=None, log=print):
        self.profile = profile
        self.agent = agent
        self.seed = seed
        self.stage = stage
        self.out = pathlib.Path(out)
        self.folder = stage_dir(out, agent, seed, stage.name)
        self.resume = resume
        self.stop_event = stop_event
        self.log = log
        self.tag = f'[{agent} seed{seed} {stage.name}]'

    def parent_checkpoint(self):
        """The checkpoint the stage starts from (None for 4.1.1-4.1.3); checked."""
        if self.stage.parent is None:
            return None
        parent_folder = stage_dir(self.out, self.agent, self.seed, self.stage.parent)
        result = read_result(parent_folder)
        if result is None:
            raise StageError(f'stage {self.stage.name} starts from stage {self.stage.parent}, '
                             f'which has not finished ({parent_folder / RESULT_FILE} missing)')
        path = parent_folder / result['checkpoint']
        problem = checkpoint_error(self.stage.parent, path)
        if problem:
            raise StageError(f'{problem}; stage {self.stage.name} cannot start from it')
        return path

    def _changed_hparams(self) -> list:
        """The fields (budgets aside) in which the finished stage's set differs from now."""
        from hrl_agent.learn.config import to_dict
        from hrl_agent.learn.trainer import RESUMABLE_CHANGES
        path = self.folder / 'train' / 'hparams.yaml'
        if not path.is_file():
            return []
        stored = yaml.safe_load(path.read_text(encoding='utf-8')) or {}
        wanted = to_dict(self.profile.agent_hparams(self.agent, self.stage))
        return sorted(k for k in wanted if k not in RESUMABLE_CHANGES
                      and k in stored and stored[k] != wanted[k])

    def run(self) -> dict | None:
        """Train, checkpoint and evaluate the stage; None when stopped before its end."""
        done = read_result(self.folder)
        if done is not None:
            changed = self._changed_hparams()
            if changed:
                raise StageError(f'stage {self.stage.name} finished with other hyperparameters '
                                 f'({", ".join(changed)}); delete {self.folder} to rerun it')
            self.log(f'{self.tag} already finished, kept')
            return done
        started = time.perf_counter()
        from hrl_agent.learn.trainer import CHECKPOINT_NAME
        from hrl_agent.learn.trainers import build_trainer
        init = self.parent_checkpoint()
        train_dir = self.folder / 'train'
        own = train_dir / CHECKPOINT_NAME
        if own.exists() and not self.resume:
            raise StageError(f'stage {self.stage.name}: {own} holds an interrupted run; pass '
                             f'--resume to continue it, or delete {self.folder} to restart')
        if own.exists():
            problem = checkpoint_error(self.stage.name, own)
            if problem:
                raise StageError(f'{problem}; delete {self.folder} to restart the stage')
        self.folder.mkdir(parents=True, exist_ok=True)
        stage = self.stage
        tasks = list(old_tasks(stage) if stage.lifelong else stage.tasks)
        try:
            trainer = build_trainer(
                agent=self.agent, hparams=self.profile.agent_hparams(self.agent, stage),
                tasks=tasks,
                new_task=stage.new_task, out_dir=str(train_dir), seed=self.seed,
                init_checkpoint=None if init is None else str(init), resume=self.resume)
        except ValueError as error:
            raise StageError(f'stage {stage.name}: cannot build its trainer: {error}') from None
        records = [r for r in read_progress(self.folder) if r.get('steps', 0) <= trainer.steps] \
            if trainer.resumed else []
        self._rewrite_progress(records)
        self.log(f'{self.tag} {"resumed at step " + str(trainer.steps) if trainer.resumed else "start"}'  # noqa: E501
                 f' tasks={",".join(tasks)} new={stage.new_task or "-"} '
                 f'from={stage.parent or "scratch"}')
        last_line = time.monotonic()

        def on_progress(info):
            nonlocal last_line
            record = dict(to_plain(info), elapsed_s=trainer.elapsed_s)
            with open(self.folder / PROGRESS_FILE, 'a', encoding='utf-8') as stream:
                stream.write(json.dumps(record) + '\n')
            if time.monotonic() - last_line >= PROGRESS_LINE_S:
                last_line = time.monotonic()
                self.log(self._progress_line(record))

        trainer.run(max_steps=self.profile.max_steps.get(self.agent),
                    stop_event=self.stop_event, on_progress=on_progress,
                    stop_at_threshold=self.profile.stop_at_threshold,
                    stop_at_greedy=self.profile.stop_at_greedy,
                    end_cycle_at_threshold=self.profile.end_cycle_at_threshold)
        checkpoint = pathlib.Path(trainer.save())
        if self.stop_event is not None and self.stop_event.is_set():
            self.log(f'{self.tag} stopped at step {trainer.steps}; checkpoint {checkpoint}')
            return None
        result = self._finish(trainer, checkpoint, tasks)
        # beside train_s: building, checkpoints, evaluation and usage, none of which it counts
        result['stage_wall_s'] = time.perf_counter() - started
        write_json(self.folder / RESULT_FILE, result)
        reached = f'reached at step {result["steps_to_threshold"]}' \
            if result['reached_threshold'] else 'not reached'
        self.log(f'{self.tag} done: threshold {reached}, accuracy {result["accuracy"]:.0f}%, '
                 f'{result["total_steps"]} steps, {result["train_s"]:.0f} s')
        return result

    def _rewrite_progress(self, records):
        path = self.folder / PROGRESS_FILE
        tmp = path.with_suffix('.tmp')
        with open(tmp, 'w', encoding='utf-8') as stream:
            for record in records:
                stream.write(json.dumps(record) + '\n')
        os.replace(tmp, path)

    def _progress_line(self, record) -> str:
        success = ' '.join(f'{task}={success_percent(record, task) or 0:.0f}%'
                           for task in seen_tasks(self.stage))
        return (f'{self.tag} steps={record.get("steps", 0)} episodes={record.get("episodes", 0)}'
                f' train={record["elapsed_s"]:.0f}s success(last100): {success}')

    def _finish(self, trainer, checkpoint, tasks) -> dict:
        stage = self.stage
        status = trainer.status()
        seen = list(seen_tasks(stage))
        per_task = per_task_evaluation(
            trainer.evaluate(tasks=seen, episodes=self.profile.eval_episodes), seen)
        proposed = proposed_tasks(stage)
        old = old_tasks(stage)
        retained = sum(1 for task in old if per_task[task]['accuracy'] >= self.profile.threshold)
        result = {
            'stage': stage.name, 'agent': self.agent, 'seed': self.seed,
            'profile': self.profile.name, 'tasks': tasks, 'new_task': stage.new_task,
            'parent': stage.parent, 'proposed_tasks': list(proposed),
            'reached_threshold': bool(status['threshold_reached']),
            'steps_to_threshold': status['threshold_steps'],
            'time_to_threshold_s': status['threshold_time_s'],
            'greedy_solved_steps': status['greedy_solved_steps'],
            'total_steps': status['steps'], 'shortening_steps': status['shortening_steps'],
            'episodes': status['episodes'],
            'cycles': status.get('cycles'), 'train_s': status['elapsed_s'],
            'evaluation': per_task,
            'accuracy': float(np.mean([per_task[task]['accuracy'] for task in proposed])),
            'retention': [retained, len(old)] if old else None,
            'checkpoint': os.path.relpath(checkpoint, self.folder),
            'finished': time.strftime('%Y-%m-%d %H:%M:%S'),
        }
        if self.agent == 'hrl':
            result['usage'] = self._usage(trainer)
        return result

    def _usage(self, trainer) -> dict:
        """Sub-policy usage per timestep for the figures 4.7/4.8 tested on this stage.

        Runs after the stage's checkpoint and evaluation: re-training a master (figure 4.8b)
        replaces the trainer's stored master, which is not saved again.
        """
        from hrl_agent.learn.metrics import subpolicy_usage
        usage = {}
        for figure, stage, task, retrained in USAGE_FIGURES:
            if stage != self.stage.name:
                continue
            if task not in trainer.status()['masters']:
                usage[figure] = {'task': task, 'no_master': True}
                continue
            if retrained:
                trainer.retrain_master(task, cycles=self.profile.retrain_master_cycles)
            usage[figure] = subpolicy_usage(
                trainer.world, trainer.greedy_act(), trainer.agent.num_subpolicies, task,
                self.profile.usage_episodes, retrained, self.profile.usage_random_start,
                self.seed, trainer.config.env.max_episode_steps)
        return usage


def run_chain(profile: Profile, agent: str, seed: int, out, resume=False, stop_event=None,
              log=print, resume_stages=()) -> dict:
    """Run the profile's stages for one (agent, seed) in curriculum order.

    ``resume_stages`` continue from their checkpoints even without ``resume`` (the stage a
    retried chain was in when its worker died).
    """
    results = {}
    for stage in profile.stage_list():
        if stop_event is not None and stop_event.is_set():
            break
        runner = StageRunner(profile, agent, seed, stage, out,
                             resume or stage.name in resume_stages, stop_event, log)
        result = runner.run()
        if result is None:
            break
        results[stage.name] = result
    return results


def chains(profile: Profile) -> list:
    """The (agent, seed) chains of a profile, in the order they are started."""
    return [(agent, seed) for seed in profile.seeds for agent in profile.agents]


_STOP = None


def _init_worker(stop_event):
    global _STOP
    _STOP = stop_event
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda *_: stop_event.set())
    import torch
    torch.set_num_threads(1)


def _stage_job(job):
    profile, agent, seed, stage_name, out, resume = job
    stage = next(stage for stage in profile.stage_list() if stage.name == stage_name)
    try:
        result = StageRunner(profile, agent, seed, stage, out, resume, _STOP,
                             log=lambda line: print(line, flush=True)).run()
    except StageError as error:
        return False, str(error)
    return result is not None, None


def downstream_depth(stages) -> dict:
    """{stage: stages on the longest path from it through the stages that start from it}."""
    depth = {}
    for stage in reversed(stages):
        children = [depth[other.name] for other in stages if other.parent == stage.name]
        depth[stage.name] = 1 + max(children, default=0)
    return depth


def stage_schedule(profile: Profile) -> list:
    """Every (agent, seed, stage) job, in the order a free worker takes the ready ones.

    The longest remaining path of dependent stages first (the critical path: 4.1.2 ->
    4.1.4 -> 4.1.5 -> 4.1.6 before the leaves 4.1.1 and 4.1.3); among stages as deep, the
    one learning more tasks from scratch first (it takes longer: the leaves' 4.1.3 before
    their 4.1.1, so that the short stages fill the end), then chain order.
    """
    stages = profile.stage_list()
    depth = downstream_depth(stages)
    from_scratch = {stage.name: len(stage.tasks) for stage in stages}
    order = chains(profile)
    jobs = [(agent, seed, stage.name) for agent, seed in order for stage in stages]
    return sorted(jobs, key=lambda job: (-depth[job[2]], -from_scratch[job[2]],
                                         order.index(job[:2])))


def _run_stages_in_parallel(profile, jobs, out, workers, resume, stop_event, log) -> list:
    """The ``stage_schedule`` jobs on ``workers`` processes, each once its parent is done.

    A stage that fails or is stopped takes the stages after it in its chain with it.
    """
    parents = {stage.name: stage.parent for stage in profile.stage_list()}
    waiting = list(jobs)
    done, errors, running = set(), [], {}

    def ready(job):
        parent = parents[job[2]]
        return parent not in parents or (job[0], job[1], parent) in done

    def drop_descendants(agent, seed, stage):
        below = {stage}
        for name in parents:  # stage_list is in dependency order
            if parents[name] in below:
                below.add(name)
        waiting[:] = [job for job in waiting if job[:2] != (agent, seed) or job[2] not in below]

    context = multiprocessing.get_context('spawn')
    event = context.Event()
    if stop_event is not None:
        threading.Thread(target=lambda: (stop_event.wait(), event.set()), daemon=True).start()
    with concurrent.futures.ProcessPoolExecutor(workers, context, _init_worker,
                                                (event,)) as pool:
        while waiting or running:
            for job in [job for job in waiting if ready(job)][:workers - len(running)]:
                if event.is_set():
                    break
                waiting.remove(job)
                running[pool.submit(_stage_job, (profile, *job, str(out), resume))] = job
            if not running:
                break
            finished, _ = concurrent.futures.wait(
                running, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in finished:
                agent, seed, stage = running.pop(future)
                try:
                    completed, error = future.result()
                except concurrent.futures.process.BrokenProcessPool as broken:
                    completed, error = False, f'a worker process died ({broken})'
                    waiting.clear()  # the pool takes no more jobs
                if completed:
                    done.add((agent, seed, stage))
                    continue
                drop_descendants(agent, seed, stage)
                if error:
                    errors.append(error)
                    log(f'[{agent} seed{seed}] error: {error}')
    return errors


def run_profile(profile: Profile, out, workers=None, resume=False, stop_event=None,
                log=print, backend='local', ray_address=None) -> list:
    """Run every (agent, seed) chain; returns the errors (empty when all went well).

    ``backend`` ``local``: ``workers`` processes on this machine, each taking the next ready
    stage of any chain (one worker: the chains one after another); ``ray``: a Ray task per
    chain on the cluster at ``ray_address`` (see :mod:`hrl_agent.lab.ray_backend`).
    """
    if backend == 'ray':
        from hrl_agent.lab import ray_backend
        return ray_backend.run_grid(run_chain, chains(profile), profile, out, ray_address,
                                    resume, stop_event, log)
    jobs = stage_schedule(profile)
    workers = max(1, min(len(jobs), workers or os.cpu_count() or 1))
    if workers > 1:
        return _run_stages_in_parallel(profile, jobs, out, workers, resume, stop_event, log)
    errors = []
    for agent, seed in chains(profile):
        try:
            run_chain(profile, agent, seed, out, resume, stop_event, log)
        except StageError as error:
            errors.append(str(error))
            log(f'[{agent} seed{seed}] error: {error}')
    return errors


def parse_args(argv=None):
    parser = argparse.ArgumentParser(
        prog='hrl_experiments', description='Run the chapter-4 curriculum (HRL and DQN) and '
        'write its report: tables 4.1-4.6, training curves, sub-policy usage, continual-'
        'learning metrics.')
    parser.add_argument('--profile', default='quick',
                        help='quick, thesis, or a profile YAML path (default quick)')
    parser.add_argument('--seeds', help="comma-separated seeds (default: the profile's)")
    parser.add_argument('--agents', help=f"comma-separated agents among {','.join(AGENTS)}")
    parser.add_argument('--stages', help='comma-separated stages, e.g. 4.1.2,4.1.4 '
                        '(the stages they start from are added)')
    parser.add_argument('--layout', help='house layout for every stage: a name in '
                        "config/layouts or a YAML file (default: the profile's)")
    parser.add_argument('--task-file', action='append', default=[], metavar='FILE',
                        help='a task file (name in config/tasks or path) added to the '
                        "profile's task_files: each chore in it gets a lifelong stage after "
                        'the curriculum; repeatable')
    parser.add_argument('--out', help='run folder (default runs/experiments/<profile>)')
    parser.add_argument('--workers', type=int, help='worker processes, each running the '
                        'next stage whose parent has finished (default: the number of cores)')
    parser.add_argument('--backend', choices=('local', 'ray'), default='local',
                        help='local: parallel processes on this machine (default); ray: '
                        'one Ray task per chain (pip install .[ray])')
    parser.add_argument('--ray-address', help='the Ray cluster to join with --backend ray: '
                        'HOST:PORT, auto (the one started on this machine) or local (a '
                        'private Ray instance); default $RAY_ADDRESS, else the cluster '
                        'started here with ray start, else a private instance')
    parser.add_argument('--resume', action='store_true',
                        help='continue interrupted stages from their checkpoints')
    parser.add_argument('--no-report', action='store_true', help='train only')
    return parser.parse_args(argv)


def _csv(text, cast=str):
    return [cast(item.strip()) for item in text.split(',') if item.strip()]


def main(argv=None) -> int:
    """Console entry point ``hrl_experiments``."""
    args = parse_args(argv)
    try:
        profile = Profile.load(args.profile)
        if args.seeds:
            profile.seeds = _csv(args.seeds, int)
        if args.agents or args.layout or args.task_file:
            profile = Profile.from_dict(dict(
                dataclasses.asdict(profile),
                agents=_csv(args.agents) if args.agents else profile.agents,
                layout=args.layout or profile.layout,
                task_files=list(dict.fromkeys(profile.task_files + args.task_file))))
        if args.stages:
            profile.stages = with_parents(_csv(args.stages))
        if args.workers is not None and args.workers < 1:
            raise ValueError('--workers must be at least 1')
        if args.backend == 'ray':
            from hrl_agent.lab import ray_backend
            if args.workers is not None:
                raise ValueError('--workers is for the local backend; on Ray the chains run '
                                 "as the cluster's CPUs allow")
            missing = ray_backend.ray_missing()
            if missing:
                raise ValueError(missing)
        elif args.ray_address:
            raise ValueError('--ray-address needs --backend ray')
    except ValueError as error:
        print(f'hrl_experiments: {error}', file=sys.stderr)
        return 2
    out = pathlib.Path(args.out or pathlib.Path('runs') / 'experiments' / profile.name)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'profile.json', 'w', encoding='utf-8') as stream:
        json.dump(to_plain(dict(dataclasses.asdict(profile), chores=profile.chores())), stream,
                  indent=1)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    stages = ','.join(stage.name for stage in profile.stage_list())
    print(f'hrl_experiments: profile {profile.name}, agents {",".join(profile.agents)}, seeds '
          f'{",".join(map(str, profile.seeds))}, stages {stages} -> {out}', flush=True)
    begin = time.monotonic()
    try:
        errors = run_profile(profile, out, args.workers, args.resume, stop,
                             functools.partial(print, flush=True), args.backend,
                             args.ray_address)
    except ConnectionError as error:  # the Ray backend cannot reach its cluster
        print(f'hrl_experiments: {error}', file=sys.stderr)
        return 2
    run_time = {'wall_s': time.monotonic() - begin, 'backend': args.backend,
                'workers': args.workers or os.cpu_count(), 'cores': os.cpu_count(),
                'resumed': args.resume, 'complete': not errors and not stop.is_set(),
                'finished': time.strftime('%Y-%m-%d %H:%M:%S')}
    launched = os.environ.get(LAUNCHED_AT_VARIABLE)
    if launched:  # set by scripts/main
        try:
            run_time['since_launch_s'] = time.time() - float(launched)
        except ValueError:
            print(f'hrl_experiments: ignoring {LAUNCHED_AT_VARIABLE}={launched!r} (not a '
                  'time in seconds)', file=sys.stderr)
    write_json(out / RUN_TIME_FILE, run_time)
    if not args.no_report:
        from hrl_agent.lab.report import write_report
        report = write_report(out)
        print(f'hrl_experiments: report {report.resolve()}', flush=True)
    if errors:
        for error in errors:
            print(f'hrl_experiments: error: {error}', file=sys.stderr)
        return 1
    if stop.is_set():
        print(f'hrl_experiments: stopped; continue with --resume --out {out}', flush=True)
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())

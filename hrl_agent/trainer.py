"""Training loops: algorithms 2 and 3 (hierarchical) and algorithm 4 (flat baseline).

``build_trainer`` is the one entry point the command line, the ROS trainer node and the
experiment runner use. A trainer runs cycles (HRL) or episodes (DQN), reports progress after
each, saves checkpoints into its output folder, and resumes from them bit for bit: the
weights, optimisers, buffers, counters and RNG states are all in the checkpoint.
"""

import functools
import json
import pathlib
import threading
import time

import numpy as np
import torch
import yaml

from hrl_agent import checkpoint
from hrl_agent.config import load_hparams, to_dict
from hrl_agent.dqn import DQNAgent, UpdateRunner, usable_cores
from hrl_agent.float_mode import set_flush_denormal
from hrl_agent.hrl import HierarchicalAgent
from hrl_agent.metrics import evaluate_policy, retention, SuccessTracker
from hrl_agent.policy import task_id_of
from hrl_agent.schedules import epsilon
from kitchen_sim.planner import Planner
from kitchen_sim.vocabulary import NUM_ACTIONS, OBS_SIZE, REWARD_TASK_DONE
from kitchen_sim.world import World

CHECKPOINT_NAME = 'checkpoint.pt'
REPLAY_DIR = 'replay'
# config fields a resumed run may change: budgets, bookkeeping and numerics switches that
# leave the learning rule as it is (flush_denormal only rounds values below 1.2e-38 to 0;
# a run resumed with it changed is a valid continuation, not a bit-identical one)
RESUMABLE_CHANGES = {'cycles', 'episodes', 'checkpoint', 'torch_threads', 'parallel_updates',
                     'flush_denormal'}


def build_trainer(agent: str, hparams, tasks, new_task: str | None = None, out_dir=None,
                  seed: int = 0, init_checkpoint=None, world: World | None = None,
                  resume: bool = False):
    """Build a trainer.

    :param agent: 'hrl' (algorithms 2/3) or 'dqn' (algorithm 4).
    :param hparams: a config name (``thesis_hrl``), YAML path, mapping or config object.
    :param tasks: task names or ids trained on; with ``new_task``, the old tasks.
    :param new_task: the new task of a lifelong stage (HRL: algorithm 3; DQN: trains on
        ``tasks + [new_task]`` from the loaded model). Needs ``init_checkpoint``.
    :param out_dir: folder for checkpoints and the resolved config; None keeps nothing.
    :param seed: seeds every RNG of the run.
    :param init_checkpoint: checkpoint of the previous stage (sub-policies, masters and
        buffers for HRL; model and buffer for DQN).
    :param world: the world to train in (default: loaded from the config's layout).
    :param resume: continue from ``out_dir``'s checkpoint if there is one.
    """
    if agent not in ('hrl', 'dqn'):
        raise ValueError(f"agent must be 'hrl' or 'dqn', got {agent!r}")
    config = load_hparams(hparams, agent)
    cls = HRLTrainer if agent == 'hrl' else DQNTrainer
    return cls(config, tasks, new_task=new_task, out_dir=out_dir, seed=seed,
               init_checkpoint=init_checkpoint, world=world, resume=resume)


def _locked(method):
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self.lock:
            self._set_float_mode()
            return method(self, *args, **kwargs)
    return wrapper


class Trainer:
    """What both agents share: tasks, RNG, observation cache, success tracking, checkpoints."""

    kind = ''

    def __init__(self, config, tasks, new_task=None, out_dir=None, seed=0,
                 init_checkpoint=None, world=None, resume=False):
        self.config = config
        self.seed = int(seed)
        self.world = world or World.load(config.env.layout)
        recipes = self.world.recipes
        if isinstance(tasks, (str, int)):
            tasks = [tasks]
        self.old_tasks = [recipes.task(t) for t in (tasks or ())]
        self.new_task = recipes.task(new_task) if new_task is not None else None
        if any(t.id == 0 for t in self.old_tasks) or (self.new_task and self.new_task.id == 0):
            raise ValueError('do_nothing has no goal and cannot be trained on')
        if not self.old_tasks and self.new_task is None:
            raise ValueError('no tasks to train on')
        ids = [t.id for t in self.old_tasks] + ([self.new_task.id] if self.new_task else [])
        if len(set(ids)) != len(ids):
            raise ValueError(f'tasks repeat: {[recipes.task(i).name for i in ids]}')
        self.out_dir = pathlib.Path(out_dir) if out_dir is not None else None
        self.rng = np.random.default_rng(self.seed)
        self.tracker = SuccessTracker([t.id for t in self.target_tasks],
                                      config.success_threshold)
        self.steps = 0
        self.episodes = 0
        self.elapsed_s = 0.0
        self.resumed = False
        self._obs_cache = {}
        self._planner = None
        self._kitchen_cells = self.world.layout.kitchen_cells()
        self._fact_mask = self.world.fact_mask
        self._unit_started = time.perf_counter()
        # run() holds it per cycle/episode; save, evaluate and the HRL verbs take it, so a
        # node may call them from another thread while training runs
        self.lock = threading.RLock()
        if config.torch_threads:
            torch.set_num_threads(config.torch_threads)
        self._build_agent()
        latest = self.checkpoint_path
        if resume and latest is not None and latest.is_file():
            self._restore(checkpoint.load(latest, self.kind), latest, resume=True)
            self.resumed = True
        elif init_checkpoint is not None:
            path = _checkpoint_file(init_checkpoint)
            self._restore(checkpoint.load(path, self.kind), path, resume=False)
        elif self.new_task is not None:
            raise ValueError('a new task (lifelong stage) needs init_checkpoint, the model of '
                             'the previous stage')
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            (self.out_dir / 'hparams.yaml').write_text(
                yaml.safe_dump(to_dict(self.config), sort_keys=False), encoding='utf-8')

    def _set_float_mode(self):
        # flush-to-zero is a per-thread CPU flag: set it either way in whichever thread
        # trains, and in that thread's OpenMP workers
        set_flush_denormal(self.config.flush_denormal)

    # --- tasks ------------------------------------------------------------------------
    @property
    def train_tasks(self) -> list:
        """Every task this run touches: old tasks, then the new one."""
        return self.old_tasks + ([self.new_task] if self.new_task else [])

    @property
    def target_tasks(self) -> list:
        """The tasks the threshold (Time, Steps) is measured on: the new one, else all."""
        return [self.new_task] if self.new_task else list(self.old_tasks)

    @property
    def checkpoint_path(self):
        """``out_dir/checkpoint.pt`` or None without an output folder."""
        return self.out_dir / CHECKPOINT_NAME if self.out_dir is not None else None

    def task_registry(self) -> dict:
        """Task name -> id of the world."""
        return {t.name: t.id for t in self.world.recipes.tasks}

    # --- environment helpers ----------------------------------------------------------
    def _observe(self, state: int, task_id: int):
        """(key, uint8 observation, float32 tensor of shape (1, obs)) for a state, cached."""
        key = (state << 5) | task_id
        hit = self._obs_cache.get(key)
        if hit is None:
            obs = self.world.observe(state, task_id)
            hit = self._obs_cache[key] = (key, obs.astype(np.uint8),
                                          torch.from_numpy(obs).unsqueeze(0))
        return hit

    def _start_state(self) -> int:
        if self.config.env.random_start:
            cells = self._kitchen_cells
            return self.world.initial_state(cells[self.rng.integers(len(cells))])
        return self.world.initial_state()

    def _env_step(self, state, action, task):
        """(next state, reward, terminated) with the intended task's +100."""
        next_state, reward, _ = self.world.step(state, action)
        if task.holds(next_state & self._fact_mask):
            return next_state, reward + REWARD_TASK_DONE, True
        return next_state, reward, False

    def _finish_episode(self, task, solved):
        self.episodes += 1
        elapsed = self.elapsed_s + time.perf_counter() - self._unit_started
        self.tracker.record(task.id, solved, self.steps, elapsed)

    # --- running ----------------------------------------------------------------------
    def run(self, max_steps: int | None = None, stop_event=None, on_progress=None,
            stop_at_threshold: bool = False) -> dict:
        """Train until the budget (C), ``max_steps``, the stop event or the threshold.

        Stops are checked between cycles (HRL) or episodes (DQN), so ``max_steps`` (total
        environment steps of the run, resumes included) may be overshot by one of them.
        ``on_progress`` gets a metrics dict after every cycle or episode. Saves a
        checkpoint every ``checkpoint.save_every`` units and at the end (with ``out_dir``).
        Returns ``status()``.
        """
        unsaved = False
        while self._units_done() < self._units_total():
            if max_steps is not None and self.steps >= max_steps:
                break
            if stop_event is not None and stop_event.is_set():
                break
            if stop_at_threshold and self.tracker.reached:
                break
            with self.lock:
                self._set_float_mode()
                self._unit_started = time.perf_counter()
                progress = self._run_unit()
                self.elapsed_s += time.perf_counter() - self._unit_started
                progress['elapsed_s'] = self.elapsed_s
                unsaved = True
                if self.out_dir is not None and \
                        self._units_done() % self.config.checkpoint.save_every == 0:
                    self.save()
                    unsaved = False
            if on_progress is not None:
                on_progress(progress)
        if unsaved and self.out_dir is not None:
            self.save()
        return self.status()

    def status(self) -> dict:
        """Counters, threshold results and per-task success rates."""
        tracker = self.tracker
        return {
            'agent': self.kind,
            'steps': self.steps,
            'episodes': self.episodes,
            'elapsed_s': self.elapsed_s,
            'tasks': [t.name for t in self.train_tasks],
            'new_task': self.new_task.name if self.new_task else None,
            'success_rate': {t.name: tracker.success_rate(t.id) for t in self.train_tasks},
            'threshold_reached': tracker.reached,
            'threshold_steps': tracker.threshold_steps,
            'threshold_time_s': tracker.threshold_time_s,
            'task_threshold_steps': {self.world.recipes.task(t).name: s
                                     for t, s in tracker.task_threshold_steps.items()},
            'resumed': self.resumed,
        }

    @_locked
    def evaluate(self, tasks=None, episodes: int = 100) -> dict:
        """Greedy (epsilon 0) episodes per task: accuracy, lengths, optimality, usage.

        Uses its own RNG (for random starts), so evaluating never changes training. With old
        tasks, ``retention`` is (k, n) over them. HRL tasks without a master (never sampled
        for a cycle) score accuracy 0 and are listed under ``no_master``.
        """
        if tasks is None:
            tasks = self.train_tasks
        else:
            tasks = [self.world.recipes.task(t) for t in tasks]
        if self._planner is None:
            self._planner = Planner(self.world)
        untrained = [t for t in tasks if not self._can_act(t.id)]
        result = evaluate_policy(
            self.world, self.greedy_act(), [t for t in tasks if t not in untrained],
            episodes, self.config.env.max_episode_steps, self.config.env.random_start,
            np.random.default_rng([self.seed, 7]), self._num_subpolicies(), self._planner)
        # a task whose master was never trained cannot be solved
        result['no_master'] = [t.name for t in untrained]
        for task in untrained:
            result['accuracy'][task.name] = 0.0
        if self.new_task is not None:
            old = [t.name for t in self.old_tasks]
            if all(name in result['accuracy'] for name in old):
                result['retention'] = retention(result['accuracy'], old,
                                                self.config.success_threshold)
        return result

    # --- checkpoints ------------------------------------------------------------------
    @_locked
    def save(self, path=None) -> pathlib.Path:
        """Write a checkpoint (default ``out_dir/checkpoint.pt``); returns its path."""
        if path is None:
            if self.out_dir is None:
                raise ValueError('save() needs a path when the trainer has no out_dir')
            return self._save_to_out_dir()
        return checkpoint.save(path, self.kind, self._payload(inline_replay=True))

    def _save_to_out_dir(self):
        return checkpoint.save(self.checkpoint_path, self.kind, self._payload(True))

    def _common_state(self) -> dict:
        return {
            'agent': self.kind,
            'config': to_dict(self.config),
            'obs_size': OBS_SIZE,
            'num_actions': NUM_ACTIONS,
            'task_registry': self.task_registry(),
            'old_tasks': [t.name for t in self.old_tasks],
            'new_task': self.new_task.name if self.new_task else None,
            'seed': self.seed,
            'steps': self.steps,
            'episodes': self.episodes,
            'elapsed_s': self.elapsed_s,
            'tracker': self.tracker.state_dict(),
            'numpy_rng': json.dumps(self.rng.bit_generator.state),
            'torch_rng': torch.get_rng_state(),
        }

    def _check_compatible(self, state: dict, where, resume: bool):
        checkpoint.require(state, 'agent', 'config', 'obs_size', 'num_actions',
                           'task_registry', where=where)
        if state['agent'] != self.kind:
            raise ValueError(f'{where}: holds a {state["agent"]!r} agent, not {self.kind!r}')
        if state['obs_size'] != OBS_SIZE or state['num_actions'] != NUM_ACTIONS:
            raise ValueError(f'{where}: observation/action sizes {state["obs_size"]}/'
                             f'{state["num_actions"]}, this world has {OBS_SIZE}/{NUM_ACTIONS}')
        registry = self.task_registry()
        for name, task_id in state['task_registry'].items():
            if registry.get(name, task_id) != task_id:
                raise ValueError(f'{where}: task {name!r} had id {task_id}, this world gives '
                                 f'it {registry[name]}')
        if resume:
            mine = to_dict(self.config)
            # a field added since the checkpoint was written counts with its default
            stored = {**to_dict(type(self.config)()), **state['config']}
            changed = sorted(k for k in mine if k not in RESUMABLE_CHANGES
                             and mine[k] != stored.get(k))
            if changed:
                raise ValueError(f'{where}: resumed with different hyperparameters {changed}')
            if state['old_tasks'] != [t.name for t in self.old_tasks] or state['new_task'] != (
                    self.new_task.name if self.new_task else None) or state['seed'] != self.seed:
                raise ValueError(f'{where}: resumed with different tasks or seed (stored: '
                                 f'{state["old_tasks"]}, new {state["new_task"]}, seed '
                                 f'{state["seed"]})')

    def _restore_common(self, state: dict):
        self.steps = int(state['steps'])
        self.episodes = int(state['episodes'])
        self.elapsed_s = float(state['elapsed_s'])
        self.tracker.load_state_dict(state['tracker'])
        self.rng.bit_generator.state = json.loads(state['numpy_rng'])
        torch.set_rng_state(state['torch_rng'])

    def _restore(self, state, path, resume):
        where = f'checkpoint {path}'
        self._check_compatible(state, where, resume)
        try:
            self._restore_agent(state, path, resume)
            if resume:
                self._restore_common(state)
        except KeyError as error:
            raise ValueError(f'{where}: missing key {error}') from None


class HRLTrainer(Trainer):
    """Algorithm 2 (tasks only) or algorithm 3 (``new_task`` after ``init_checkpoint``)."""

    kind = 'hrl'

    def _build_agent(self):
        self.agent = HierarchicalAgent(self.config, OBS_SIZE, NUM_ACTIONS, self.seed)
        self._updates = UpdateRunner(usable_cores() if self.config.parallel_updates else 1,
                                     self.config.flush_denormal)
        self.cycle = 0
        self.added_subpolicies = 0
        self.master_reset_step = {}  # task id -> env step of its master's last reset
        self._buffer_files = {}  # (kind, task id) -> file in out_dir/replay holding it

    @property
    def algorithm(self) -> int:
        """2 (joint training) or 3 (a new task)."""
        return 3 if self.new_task is not None else 2

    def _units_done(self):
        return self.cycle

    def _units_total(self):
        return self.config.cycles

    def _num_subpolicies(self):
        return self.agent.num_subpolicies

    def _subpolicy_eps_decay(self):
        if self.algorithm == 3:
            return self.config.new_task_subpolicy_eps_decay
        return self.config.subpolicy.eps_decay

    def _run_unit(self) -> dict:
        """One cycle: task, master reset, I_theta + I_phi updates, N steps, remind."""
        cfg = self.config
        rng = self.rng
        cycle = self.cycle
        task = self.new_task if self.algorithm == 3 else \
            self.old_tasks[int(rng.integers(len(self.old_tasks)))]
        if cfg.reset_master_each_cycle or task.id not in self.agent.masters:
            self.agent.reset_master(task.id, cycle)
            self.master_reset_step[task.id] = self.steps
        # every index is drawn here, in the order of the serial algorithm; the runner may
        # then run the master and each sub-policy on its own thread
        master_jobs = self.agent.master_jobs(task.id, cfg.master_updates, rng)
        sub_jobs = [self.agent.subpolicy_job(task.id, rng) for _ in range(cfg.subpolicy_updates)]
        sub_jobs = [job for job in sub_jobs if job is not None]
        losses = self._updates.run(master_jobs + [job for _, job in sub_jobs])
        collected = self._collect(task)
        progress = {
            'cycles': cycle + 1,
            'algorithm': self.algorithm,
            'task': task.name,
            'losses': {'master': _mean(losses[:len(master_jobs)]),
                       'subpolicy': _mean(losses[len(master_jobs):])},
            'subpolicy_updates': np.bincount([k for k, _ in sub_jobs],
                                             minlength=self.agent.num_subpolicies).tolist(),
        }
        progress.update(collected)
        self.cycle += 1
        if self.algorithm == 3 and self.old_tasks and cycle % cfg.remind_every == 0:
            progress['remind'] = self.remind()
        progress.update(self._progress_common())
        return progress

    def _collect(self, task) -> dict:
        """N eps-greedy steps; all transitions to ER_theta, non-exploratory ones to ER_phi."""
        cfg = self.config
        rng = self.rng
        master = self.agent.masters[task.id]
        subpolicies = self.agent.subpolicies
        master_buffer = self.agent.master_replay[task.id]
        sub_buffer = self.agent.subpolicy_replay[task.id]
        num_k = self.agent.num_subpolicies
        m_cfg, s_cfg = cfg.master, cfg.subpolicy
        s_decay = self._subpolicy_eps_decay()
        master_base = self.master_reset_step[task.id] if cfg.master_eps_since_reset else 0
        max_len = cfg.env.max_episode_steps
        usage = [0] * num_k
        rewards, lengths = [], []
        # no update happens while collecting, so each network's greedy answer per
        # observation is fixed for the whole collection: memoise it
        master_greedy = {}
        sub_greedy = [{} for _ in range(num_k)]
        state = self._start_state()
        key, obs, obs_t = self._observe(state, task.id)
        length, total = 0, 0.0
        collected = 0
        while collected < cfg.collect_steps or (cfg.finish_episode and length > 0):
            eps_master = epsilon(self.steps - master_base, m_cfg.eps_start, m_cfg.eps_end,
                                 m_cfg.eps_decay)
            eps_sub = epsilon(self.steps, s_cfg.eps_start, s_cfg.eps_end, s_decay)
            explored = rng.random() < eps_master
            if explored:
                k = int(rng.integers(num_k))
            else:
                k = master_greedy.get(key)
                if k is None:
                    k = master_greedy[key] = master.greedy(obs_t)
            if rng.random() < eps_sub:
                action = int(rng.integers(NUM_ACTIONS))
            else:
                action = sub_greedy[k].get(key)
                if action is None:
                    action = sub_greedy[k][key] = subpolicies[k].greedy(obs_t)
            next_state, reward, terminated = self._env_step(state, action, task)
            next_key, next_obs, next_obs_t = self._observe(next_state, task.id)
            master_buffer.add(obs, k, reward, next_obs, terminated, option=k)
            if not explored:
                sub_buffer.add(obs, action, reward, next_obs, terminated, option=k)
            usage[k] += 1
            self.steps += 1
            collected += 1
            length += 1
            total += reward
            if terminated or length >= max_len:
                self._finish_episode(task, terminated)
                rewards.append(total)
                lengths.append(length)
                state = self._start_state()
                key, obs, obs_t = self._observe(state, task.id)
                length, total = 0, 0.0
            else:
                state, key, obs, obs_t = next_state, next_key, next_obs, next_obs_t
        return {'episode_rewards': rewards, 'episode_lengths': lengths,
                'subpolicy_usage': usage,
                'epsilons': {'master': eps_master, 'subpolicy': eps_sub}}

    @_locked
    def remind(self) -> dict:
        """The remind block: for every old task, I_phi iterations updating all sub-policies."""
        for task in self.old_tasks:
            if task.id not in self.agent.subpolicy_replay:
                raise ValueError(f'no sub-policy buffer for old task {task.name!r} to remind')
        jobs = {task.name: [job for _ in range(self.config.subpolicy_updates)
                            for job in self.agent.remind_jobs(task.id, self.rng) or ()]
                for task in self.old_tasks}
        # one block over all old tasks: each sub-policy's updates stay in task order
        losses = iter(self._updates.run([job for block in jobs.values() for job in block]))
        return {'losses': {name: _mean([next(losses) for _ in block])
                           for name, block in jobs.items()}}

    @_locked
    def add_subpolicy(self) -> int:
        """Add a sub-policy (existing weights untouched, masters grown); returns the new K."""
        self.added_subpolicies += 1
        return self.agent.add_subpolicy()

    @_locked
    def retrain_master(self, task, cycles: int = 1) -> dict:
        """Re-train ``task``'s master from scratch with the sub-policies frozen (fig. 4.8).

        Each cycle resets the master, runs I_theta updates from the task's master buffer
        and collects N steps into that buffer only; the sub-policies and their buffers are
        not touched. The resulting master replaces the stored one.
        """
        task = self.world.recipes.task(task)
        if task.id not in self.agent.master_replay:
            raise ValueError(f'no master buffer for {task.name!r}: it was never trained')
        cfg = self.config
        saved_sub = self.agent.subpolicy_replay.buffers.pop(task.id, None)
        steps, episodes, tracker = self.steps, self.episodes, self.tracker
        self.tracker = SuccessTracker([task.id], cfg.success_threshold)
        try:
            for i in range(cycles):
                self.agent.reset_master(task.id, i, retrain=True)
                self.master_reset_step[task.id] = self.steps
                self._updates.run(self.agent.master_jobs(task.id, cfg.master_updates, self.rng))
                self._collect(task)
            return {'success_rate': self.tracker.success_rate(task.id)}
        finally:
            self.agent.subpolicy_replay.buffers.pop(task.id, None)
            if saved_sub is not None:
                self.agent.subpolicy_replay.buffers[task.id] = saved_sub
            self.steps, self.episodes, self.tracker = steps, episodes, tracker

    def _progress_common(self) -> dict:
        return {'steps': self.steps, 'episodes': self.episodes,
                'success_rate': {t.name: self.tracker.success_rate(t.id)
                                 for t in self.train_tasks},
                'threshold_reached': self.tracker.reached}

    def status(self) -> dict:
        """``Trainer.status`` plus cycle, algorithm and K."""
        status = super().status()
        status.update(cycles=self.cycle, algorithm=self.algorithm,
                      num_subpolicies=self.agent.num_subpolicies,
                      masters=sorted(self.world.recipes.task(t).name
                                     for t in self.agent.masters))
        return status

    def _can_act(self, task_id):
        return task_id in self.agent.masters

    def greedy_act(self):
        """The current greedy policy as ``act(obs) -> (k, a)`` (ValueError for untrained tasks)."""
        masters = self.agent.masters
        subpolicies = self.agent.subpolicies

        def act(obs):
            task_id = task_id_of(obs)
            master = masters.get(task_id)
            if master is None:
                raise ValueError(f'no master trained for task id {task_id}')
            obs_t = torch.from_numpy(obs).unsqueeze(0)
            k = master.greedy(obs_t)
            return k, subpolicies[k].greedy(obs_t)
        return act

    def _payload(self, inline_replay=True) -> dict:
        state = self._common_state()
        state.update(self.agent.state_dict(full_masters=not self.config.reset_master_each_cycle))
        state.update(cycle=self.cycle, num_subpolicies=self.agent.num_subpolicies,
                     added_subpolicies=self.added_subpolicies,
                     master_reset_step={str(t): s for t, s in self.master_reset_step.items()})
        if inline_replay:
            buffers = {}
            for (kind, task_id), buffer in self.agent.buffers().items():
                buffers.setdefault(kind, {})[str(task_id)] = buffer.state_dict()
            state['buffers'] = buffers
        return state

    def _save_to_out_dir(self):
        """Main file plus one file per buffer, rewritten only when that buffer changed.

        A cycle adds to one task's two buffers, so a save writes those two and leaves the
        other tasks' buffer files as they are.
        """
        folder = self.out_dir / REPLAY_DIR
        refs = {}
        for (kind, task_id), buffer in self.agent.buffers().items():
            name = f'{kind}-{task_id:02d}-{buffer.added:012d}.pt'
            if self._buffer_files.get((kind, task_id)) != name:
                checkpoint.save(folder / name, 'replay', {'replay': buffer.state_dict()})
                self._buffer_files[kind, task_id] = name
            refs.setdefault(kind, {})[str(task_id)] = name
        state = self._payload(inline_replay=False)
        state['buffer_files'] = refs
        path = checkpoint.save(self.checkpoint_path, self.kind, state)
        _remove_unlisted(folder, set(self._buffer_files.values()))
        return path

    def _restore_agent(self, state, path, resume):
        where = f'checkpoint {path}'
        checkpoint.require(state, 'subpolicies', 'masters', 'num_subpolicies',
                           'added_subpolicies', where=where)
        stored_k = int(state['num_subpolicies'])
        added = int(state['added_subpolicies'])
        if stored_k != self.config.num_subpolicies + added:
            raise ValueError(f'{where}: has K={stored_k} sub-policies ({added} added), the '
                             f'config asks for K={self.config.num_subpolicies}')
        if len(state['subpolicies']) != stored_k:
            raise ValueError(f'{where}: lists {len(state["subpolicies"])} sub-policies, '
                             f'expected {stored_k}')
        self.agent.load_state_dict(state)
        if 'buffers' in state:
            for kind, per_task in state['buffers'].items():
                for task, buffer_state in per_task.items():
                    self.agent.load_buffer(kind, int(task), buffer_state)
        else:
            checkpoint.require(state, 'buffer_files', where=where)
            folder = pathlib.Path(path).parent / REPLAY_DIR
            own = resume and pathlib.Path(path).parent == self.out_dir
            for kind, per_task in state['buffer_files'].items():
                for task, name in per_task.items():
                    stored = checkpoint.load(folder / name, 'replay')
                    self.agent.load_buffer(kind, int(task), stored['replay'])
                    if own:
                        self._buffer_files[kind, int(task)] = name
        self.added_subpolicies = added
        if resume:
            self.cycle = int(state['cycle'])
            self.master_reset_step = {int(t): s for t, s in state['master_reset_step'].items()}
        else:
            missing = [t.name for t in self.old_tasks if t.id not in self.agent.subpolicy_replay]
            if missing:
                raise ValueError(f'{where}: no sub-policy buffer for old task(s) {missing}')


class DQNTrainer(Trainer):
    """Algorithm 4: one Q-network, one buffer, one sampled task per episode.

    Checkpoints in ``out_dir`` keep the large replay buffer out of the main file: it lives in
    ``replay/`` as one full snapshot plus append-only chunks holding the transitions added
    since, one chunk per save. Every ``checkpoint.full_replay_every`` saves (or when the
    pending transitions exceed the capacity) a new snapshot replaces the snapshot and
    chunks. ``save(path)`` to an explicit path writes one self-contained file instead.
    """

    kind = 'dqn'

    def _build_agent(self):
        generator = torch.Generator().manual_seed(
            int(np.random.SeedSequence([self.seed, 3]).generate_state(1)[0]))
        self.agent = DQNAgent(self.config.q, OBS_SIZE, NUM_ACTIONS, generator)
        self._replay_files = {'snapshot': None, 'chunks': [], 'saved_added': 0, 'saves': 0}

    def _units_done(self):
        return self.episodes

    def _units_total(self):
        return self.config.episodes

    def _num_subpolicies(self):
        return 1

    def _run_unit(self) -> dict:
        """One episode of a uniformly sampled task, one update per step."""
        cfg = self.config
        q_cfg = cfg.q
        rng = self.rng
        agent = self.agent
        tasks = self.train_tasks
        task = tasks[int(rng.integers(len(tasks)))]
        state = self._start_state()
        _, obs, obs_t = self._observe(state, task.id)
        losses = []
        total = 0.0
        terminated = False
        length = 0
        while True:
            eps = epsilon(self.steps, q_cfg.eps_start, q_cfg.eps_end, q_cfg.eps_decay)
            action = agent.act(obs_t, eps, rng)
            next_state, reward, terminated = self._env_step(state, action, task)
            _, next_obs, next_obs_t = self._observe(next_state, task.id)
            agent.store(obs, action, reward, next_obs, terminated)
            self.steps += 1
            length += 1
            total += reward
            for _ in range(cfg.updates_per_step):
                loss = agent.update(rng)
                if loss is not None:
                    losses.append(loss)
            if terminated or length >= cfg.env.max_episode_steps:
                break
            state, obs, obs_t = next_state, next_obs, next_obs_t
        self._finish_episode(task, terminated)
        return {'episodes': self.episodes, 'steps': self.steps, 'task': task.name,
                'episode_rewards': [total], 'episode_lengths': [length],
                'losses': {'q': _mean(losses)}, 'epsilons': {'q': eps},
                'subpolicy_usage': [length],
                'success_rate': {t.name: self.tracker.success_rate(t.id) for t in tasks},
                'threshold_reached': self.tracker.reached}

    def status(self) -> dict:
        """``Trainer.status`` plus K = 1."""
        status = super().status()
        status.update(num_subpolicies=1, buffer_size=len(self.agent.buffer))
        return status

    def _can_act(self, task_id):
        return True

    def greedy_act(self):
        """The current greedy policy as ``act(obs) -> (0, a)``."""
        learner = self.agent.q
        return lambda obs: (0, learner.greedy(torch.from_numpy(obs).unsqueeze(0)))

    def _payload(self, inline_replay=True) -> dict:
        state = self._common_state()
        state['q'] = self.agent.q.state_dict()
        if inline_replay:
            state['replay'] = self.agent.buffer.state_dict()
        return state

    def _save_to_out_dir(self):
        buffer = self.agent.buffer
        files = self._replay_files
        folder = self.out_dir / REPLAY_DIR
        pending = buffer.added - files['saved_added']
        every = self.config.checkpoint.full_replay_every
        if files['snapshot'] is None or files['saves'] >= every or pending > len(buffer):
            name = f'snapshot-{buffer.added:012d}.pt'
            checkpoint.save(folder / name, 'replay', {'replay': buffer.state_dict()})
            files.update(snapshot=name, chunks=[], saves=0)
        elif pending > 0:
            name = f'chunk-{files["saved_added"]:012d}-{buffer.added:012d}.pt'
            checkpoint.save(folder / name, 'replay', {'chunk': buffer.recent(pending)})
            files['chunks'].append(name)
        files['saved_added'] = buffer.added
        files['saves'] += 1
        state = self._payload(inline_replay=False)
        state['replay_files'] = {'snapshot': files['snapshot'], 'chunks': list(files['chunks']),
                                 'added': buffer.added, 'saves': files['saves']}
        path = checkpoint.save(self.checkpoint_path, self.kind, state)
        _remove_unlisted(folder, {files['snapshot'], *files['chunks']})
        return path

    def _restore_agent(self, state, path, resume):
        where = f'checkpoint {path}'
        checkpoint.require(state, 'q', where=where)
        self.agent.q.load_state_dict(state['q'])
        buffer = self.agent.buffer
        if 'replay' in state:
            buffer.load_state_dict(state['replay'])
            return
        checkpoint.require(state, 'replay_files', where=where)
        refs = state['replay_files']
        folder = pathlib.Path(path).parent / REPLAY_DIR
        snapshot = checkpoint.load(folder / refs['snapshot'], 'replay')
        buffer.load_state_dict(snapshot['replay'])
        for name in refs['chunks']:
            buffer.extend(checkpoint.load(folder / name, 'replay')['chunk'])
        if buffer.added != refs['added']:
            raise ValueError(f'{where}: replay files hold {buffer.added} transitions, the '
                             f'checkpoint expects {refs["added"]}')
        if resume and pathlib.Path(path).parent == self.out_dir:
            self._replay_files = {'snapshot': refs['snapshot'], 'chunks': list(refs['chunks']),
                                  'saved_added': refs['added'], 'saves': refs['saves']}


def _remove_unlisted(folder, keep):
    """Delete the replay files the latest checkpoint no longer names."""
    for stale in folder.glob('*.pt'):
        if stale.name not in keep:
            stale.unlink()


def _checkpoint_file(path) -> pathlib.Path:
    path = pathlib.Path(path)
    return path / CHECKPOINT_NAME if path.is_dir() else path


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None

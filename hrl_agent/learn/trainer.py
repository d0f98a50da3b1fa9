"""The training loop both agents share: tasks, RNG, success tracking, checkpoints, resume.

A trainer (``hrl_trainer.HRLTrainer``, ``dqn_trainer.DQNTrainer``; built by
``trainers.build_trainer``) runs cycles (HRL) or episodes (DQN), reports progress after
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

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import to_dict
from hrl_agent.learn.float_mode import set_flush_denormal
from hrl_agent.learn.graph import FactHistory, KnownMoves
from hrl_agent.learn.metrics import evaluate_policy, retention, SuccessTracker
from hrl_agent.learn.shortcuts import StoredModel, WayShortener
from kitchen_sim.planner import Planner
from kitchen_sim.vocabulary import MOVE_DELTAS, NUM_ACTIONS, OBS_SIZE, REWARD_TASK_DONE
from kitchen_sim.world import World

CHECKPOINT_NAME = 'checkpoint.pt'
REPLAY_DIR = 'replay'
GREEDY_CHECK_STEPS = 1000  # stop_at_greedy: training steps between two greedy checks
GREEDY_CHECK_EPISODES = 10  # stop_at_greedy with random starts: greedy episodes per task
# config fields a resumed run may change: budgets, bookkeeping and numerics switches that
# leave the learning rule as it is (flush_denormal only rounds values below 1.2e-38 to 0;
# a run resumed with it changed is a valid continuation, not a bit-identical one)
RESUMABLE_CHANGES = {'cycles', 'episodes', 'checkpoint', 'torch_threads', 'parallel_updates',
                     'flush_denormal', 'fuse_updates'}


def locked(method):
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
        self.world = world or World.load(config.env.layout,
                                         extra_tasks=config.env.extra_tasks or None)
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
        self.shortened = {}  # shorten_ways: task id -> length of its last shortened way
        self.shortening_steps = 0  # of self.steps, those shorten_ways took
        # shorten_near_cells: (cell, action) guesses that failed, kept across shortenings
        self.refuted_cells = set()
        self.ways_finished_at = None  # near_cells_once_met: steps when the finishing pass ran
        self.greedy_solved_steps = None  # stop_at_greedy: steps when greedy first solved all
        self._greedy_checked_at = None
        # run(end_cycle_at_threshold): a hierarchy's cycle ends at the episode meeting it
        self.end_cycle_at_threshold = False
        self.known_moves = KnownMoves()  # frontier_walk: every state-changing step taken
        self._goal_distances = {}  # goal_walk: task id -> (known edges, distances_to)
        # goal_from_known_moves: task id -> (task, whether a known step reached its goal)
        self._goals_in_moves = {}
        self.at_dead_end = False  # end_at_dead_end: what the last walk step found
        self._fact_history = None  # lost_goals_after: FactHistory of the known moves
        self.lost_grace_left = 0  # lost_goals_grace: the episode's steps left in lost states
        # lost_goals_last: task id -> the lost facts under which its kept frontier ran out
        self._lost_exhausted = {}
        self.resumed = False
        self._obs_cache = {}
        self._planner = None
        self._kitchen_cells = self.world.layout.kitchen_cells()
        self._fact_mask = self.world.fact_mask
        self._unit_started = time.perf_counter()
        # run() holds it per cycle/episode; save, evaluate and the HRL verbs take it, so a
        # node may call them from another thread while training runs
        self.lock = threading.RLock()
        if getattr(config, 'torch_threads', 0):  # the tabular agents have none
            torch.set_num_threads(config.torch_threads)
        self._build_agent()
        self._predict_cell_moves()
        latest = self.checkpoint_path
        if resume and latest is not None and latest.is_file():
            self._restore(checkpoint.load(latest, self.kind), latest, resume=True)
            self.resumed = True
        elif init_checkpoint is not None:
            path = checkpoint_file(init_checkpoint)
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

    def task_goals(self) -> dict:
        """Task name -> [goal mask, goal value]: what each task means, kept in checkpoints."""
        return {t.name: [t.goal_mask, t.goal_value] for t in self.world.recipes.tasks}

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

    def _frontier_learner(self):
        """The Q-learner whose tables of tried actions and no-ops ``frontier_walk`` reads."""
        raise NotImplementedError

    def _predict_cell_moves(self):
        """With ``frontier_walk`` and the learner's ``moves_by_cell``, the walk's moves.

        ``KnownMoves.predict_moves``: each cell's known moves from every state there, the
        moves that learner counts as tried there.
        """
        if getattr(self.config, 'frontier_walk', False) and \
                self._frontier_learner().config.moves_by_cell:
            self.known_moves.predict_moves(self.world.fact_mask, MOVE_DELTAS)

    def _has_untried(self, states, task) -> np.ndarray:
        """Per state: whether its observation of ``task`` has an untried action left.

        One not a known no-op, read off ``_frontier_learner``'s tables.
        """
        rows = np.stack([self._observe(state, task.id)[1] for state in states])
        untried, loops = self._frontier_learner().acting_masks(rows)
        if loops is not None:
            untried &= ~loops
        found = untried.any(axis=1)
        if getattr(self.config, 'lost_goals_after', 0):
            found &= ~self._goal_lost(states, task)
        return found

    def _goal_lost(self, states, task) -> np.ndarray:
        """``lost_goals_after``: per state, whether it holds a permanent fact the goal bars.

        Permanent by ``FactHistory``, rebuilt from the known moves where none is kept yet.
        """
        if self._fact_history is None:
            self._fact_history = FactHistory.of_moves(self.known_moves, self.world.num_facts)
        lost = self._lost_facts(task)
        if self._lost_exhausted.get(task.id) == lost or self.lost_grace_left > 0:
            lost = 0
        return np.array([bool(state & lost) for state in states], np.bool_)

    def _spend_lost_grace(self, state, task):
        """``lost_goals_grace``: count a step taken in a lost state against the episode's."""
        if self.lost_grace_left > 0 and self._fact_history is not None and \
                state & self._lost_facts(task):
            self.lost_grace_left -= 1

    def _lost_facts(self, task) -> int:
        """``lost_goals_after``: the permanent facts (a bit mask) the task's goal needs false."""
        return self._fact_history.permanent(self.config.lost_goals_after) & \
            task.goal_mask & ~task.goal_value

    def _kept_frontier_ran_out(self, task) -> bool:
        """``lost_goals_last``: whether the start's frontier without lost facts ran out.

        True once no known way from the start leads any more to a state with something
        left to try that holds no lost fact.

        Noted per task with its lost facts: until another fact counts as lost, the lost
        states count like any other, explored instead of ending the episode.
        """
        if not getattr(self.config, 'lost_goals_last', False) or self._fact_history is None:
            return False
        lost = self._lost_facts(task)
        if not lost or self._lost_exhausted.get(task.id) == lost:
            return False
        start = self.world.initial_state()
        wanted = functools.partial(self._has_untried, task=task)
        if wanted([start])[0] or self.known_moves.reaches(start, wanted):
            return False
        self._lost_exhausted[task.id] = lost
        return True

    def _frontier_step(self, state, task) -> int | None:
        """``frontier_walk``: the first step to the nearest state with an action left to try.

        None where this state has one, or where no known way leads to one.
        """
        wanted = functools.partial(self._has_untried, task=task)
        if wanted([state])[0]:
            return None
        step = self.known_moves.first_step(state, wanted, self.rng)
        if step is None and self._kept_frontier_ran_out(task):
            if wanted([state])[0]:  # a lost state, counted like any other now
                return None
            step = self.known_moves.first_step(state, wanted, self.rng)
        self.at_dead_end = step is None
        return step

    def _walk_step(self, state, task, goal_known: bool) -> int | None:
        """``frontier_walk``'s step while the goal is unknown, ``goal_walk``'s once known.

        With ``goal_from_known_moves`` a goal some known step reached counts as known where
        a known way leads there. None where the learner's own action stands;
        ``at_dead_end`` then tells whether that is because nothing is left to try along any
        known way from here (``end_at_dead_end``).
        """
        self.at_dead_end = False
        if not goal_known:
            if self.config.goal_from_known_moves and self._goal_in_known_moves(task):
                step = self._goal_step(state, task)
                if step is not None:
                    return step
            return self._frontier_step(state, task)
        return self._goal_step(state, task) if self.config.goal_walk else None

    def _goal_in_known_moves(self, task) -> bool:
        """``goal_from_known_moves``: whether a known step reached a state where it holds.

        The known states are read once per task; ``_record_move`` keeps the answer after.
        """
        if task.id not in self._goals_in_moves:
            found = any(task.holds(state & self._fact_mask)
                        for state in self.known_moves.reached())
            self._goals_in_moves[task.id] = (task, found)
        return self._goals_in_moves[task.id][1]

    def _record_move(self, state, action, next_state):
        """A step taken, into ``known_moves`` (and the goals it reached, for the walk)."""
        self.known_moves.add(state, action, next_state)
        if self._fact_history is not None and next_state != state:
            self._fact_history.add(state, next_state)
        for task_id, (task, found) in self._goals_in_moves.items():
            if not found and task.holds(next_state & self._fact_mask):
                self._goals_in_moves[task_id] = (task, True)

    def _goal_step(self, state, task) -> int | None:
        """``goal_walk``: the first step of a shortest known way to the task's goal.

        None where no known way leads from this state to it.
        """
        edges, distances = self._goal_distances.get(task.id, (None, None))
        if edges != self.known_moves.edges:
            edges, distances = self._goal_distances[task.id] = (
                self.known_moves.edges, self.known_moves.distances_to(
                    lambda reached: task.holds(reached & self._fact_mask)))
        return self.known_moves.step_towards(state, distances, self.rng)

    def _env_step(self, state, action, task):
        """(next state, reward, terminated) with the intended task's +100."""
        next_state, reward, _ = self.world.step(state, action)
        if task.holds(next_state & self._fact_mask):
            return next_state, reward + REWARD_TASK_DONE, True
        return next_state, reward, False

    def _shorter_way(self, task, start, actions, stored_rows, all_rows) -> tuple | None:
        """``shorten_ways``: (states, actions) of a shorter way to the task's goal, or None.

        ``actions`` from ``start`` reach the goal; ``WayShortener`` tries edits of them in
        the world, every step counted as the run's, with the moves the task's stored
        transitions show (``stored_rows()``; with ``shorten_all_tasks`` the moves and
        action cells of every task's, ``all_rows()``; each called only when it shortens).
        None where the way is no longer than the task's last shortened one or no edit was
        shorter. A search the budget cut while it still gained is not recorded as done, so
        the next recording takes it up again.
        """
        if len(actions) <= self.shortened.get(task.id, 0):
            return None
        states = [start]
        for action in actions:
            states.append(self.world.step(states[-1], action)[0])

        def step(state, action):
            next_state, _, done = self._env_step(state, action, task)
            if self.config.goal_walk:  # a step taken like any other: a known move to walk
                self._record_move(state, action, next_state)
            return next_state, done
        budget = self.config.shorten_budget
        world_rows = all_rows() if self.config.shorten_all_tasks else None
        near = self._near_cells_now()
        model = StoredModel(stored_rows(), world_rows, near_cells=near)
        shortener = WayShortener(
            model, step, lambda state: self._observe(state, task.id)[1], budget,
            move_pairs=self.config.shorten_pairs, refuted=self.refuted_cells if near else None)
        states, shorter = shortener.shorten(states, list(actions))
        self.steps += shortener.used
        self.shortening_steps += shortener.used
        if len(shorter) == len(actions) or shortener.used < budget:
            self.shortened[task.id] = len(shorter)
        return None if len(shorter) == len(actions) else (states, shorter)

    def _near_cells_now(self) -> bool:
        """Whether the shortener guesses near cells now.

        With ``shorten_near_cells``; with ``near_cells_once_met`` too, only once every task
        of the run has met the threshold.
        """
        cfg = self.config
        return cfg.shorten_near_cells and (not cfg.near_cells_once_met or self.tracker.reached)

    def _finishing_due(self) -> bool:
        """Whether the next unit is ``near_cells_once_met``'s finishing pass.

        The trainer's ``_finish_ways`` then runs instead of ``_run_unit``, once a run's
        tasks have met the threshold; a run stopped at the threshold waits for it.
        """
        return getattr(self.config, 'near_cells_once_met', False) and self.tracker.reached \
            and self.ways_finished_at is None

    def _after_finishing_pass(self, ways, rounds) -> dict:
        """Mark the pass done, have greedy episodes checked again; its progress fields."""
        self.ways_finished_at = self.steps
        self.greedy_solved_steps = self._greedy_checked_at = None
        return {'finishing_pass': True, 'settle_rounds': rounds,
                'way_lengths': {task.name: len(way) for task, way in ways}}

    def _finish_episode(self, task, solved):
        self.episodes += 1
        elapsed = self.elapsed_s + time.perf_counter() - self._unit_started
        self.tracker.record(task.id, solved, self.steps, elapsed)

    # --- running ----------------------------------------------------------------------
    def run(self, max_steps: int | None = None, stop_event=None, on_progress=None,
            stop_at_threshold: bool = False, stop_at_greedy: bool = False,
            end_cycle_at_threshold: bool = False) -> dict:
        """Train until the budget (C), ``max_steps``, the stop event or the threshold.

        Stops are checked between cycles (HRL) or episodes (DQN), so ``max_steps`` (total
        environment steps of the run, resumes included) may be overshot by one of them.
        With ``stop_at_greedy`` as well, the threshold stops the run only once greedy
        episodes also solve every task it counts (``greedy_solves``): the training episodes'
        successes may come from the exploring policy alone. A finishing pass that is due
        (``_finishing_due``) runs before the threshold may stop the run. With
        ``end_cycle_at_threshold`` as well, a hierarchy's cycle that meets the threshold ends
        its collection with the episode that met it (its remind and settling still run)
        instead of collecting its N steps first; a cycle that starts with the threshold met
        (awaiting greedy episodes) runs in full.
        ``on_progress`` gets a metrics dict after every cycle or episode (with
        ``stop_at_greedy``, ``awaiting_greedy``: met in training, not yet greedily). Saves a
        checkpoint every ``checkpoint.save_every`` units and at the end (with ``out_dir``).
        Returns ``status()``.
        """
        self.end_cycle_at_threshold = stop_at_threshold and end_cycle_at_threshold
        try:  # the flag holds for this call only, whatever ends it
            unsaved = self._train_units(max_steps, stop_event, on_progress, stop_at_threshold,
                                        stop_at_greedy)
        finally:
            self.end_cycle_at_threshold = False
        if unsaved and self.out_dir is not None:
            self.save()
        return self.status()

    def _train_units(self, max_steps, stop_event, on_progress, stop_at_threshold,
                     stop_at_greedy) -> bool:
        """``run``'s loop over cycles or episodes; whether one ran after the last save."""
        unsaved = False
        while self._units_done() < self._units_total():
            if max_steps is not None and self.steps >= max_steps:
                break
            if stop_event is not None and stop_event.is_set():
                break
            finishing = self._finishing_due()
            if stop_at_threshold and self.tracker.reached and not finishing and (
                    not stop_at_greedy or self.greedy_solves()):
                break
            with self.lock:
                self._set_float_mode()
                self._unit_started = time.perf_counter()
                done = self._units_done()
                progress = self._finish_ways() if finishing else self._run_unit()
                self.elapsed_s += time.perf_counter() - self._unit_started
                progress['elapsed_s'] = self.elapsed_s
                if stop_at_threshold and stop_at_greedy:
                    # met in training but not yet by greedy episodes: the run goes on for them
                    progress['awaiting_greedy'] = self.tracker.reached and \
                        self.greedy_solved_steps is None
                unsaved = True
                every = self.config.checkpoint.save_every
                # a unit may count several episodes (num_envs): save when it passes a multiple
                if self.out_dir is not None and self._units_done() // every != done // every:
                    self.save()
                    unsaved = False
            if on_progress is not None:
                on_progress(progress)
        return unsaved

    def greedy_solves(self) -> bool:
        """Whether greedy episodes solve every task the threshold counts (``stop_at_greedy``).

        One episode per task from the fixed start (ten from random starts). Checked at most
        once every ``GREEDY_CHECK_STEPS`` training steps; true from the first pass on, whose
        step count is ``greedy_solved_steps``.
        """
        if self.greedy_solved_steps is not None:
            return True
        if self._greedy_checked_at is not None and \
                self.steps - self._greedy_checked_at < GREEDY_CHECK_STEPS:
            return False
        self._greedy_checked_at = self.steps
        episodes = GREEDY_CHECK_EPISODES if self.config.env.random_start else 1
        accuracy = self.evaluate([t.name for t in self.target_tasks], episodes)['accuracy']
        if all(accuracy[t.name] >= 1.0 for t in self.target_tasks):
            self.greedy_solved_steps = self.steps
        return self.greedy_solved_steps is not None

    def step_budget(self) -> int | None:
        """The environment steps the set's own budget allows in all, or None.

        Fixed in steps for the hierarchies (cycles x N); None for the episode budgets.
        """
        cycles, per_cycle = getattr(self.config, 'cycles', None), \
            getattr(self.config, 'collect_steps', None)
        return cycles * per_cycle if cycles and per_cycle else None

    def status(self) -> dict:
        """Counters, threshold results and per-task success rates."""
        tracker = self.tracker
        return {
            'agent': self.kind,
            'steps': self.steps,
            'shortening_steps': self.shortening_steps,
            'episodes': self.episodes,
            'elapsed_s': self.elapsed_s,
            'tasks': [t.name for t in self.train_tasks],
            'new_task': self.new_task.name if self.new_task else None,
            'success_rate': {t.name: tracker.success_rate(t.id) for t in self.train_tasks},
            'threshold_reached': tracker.reached,
            'threshold_steps': tracker.threshold_steps,
            'threshold_time_s': tracker.threshold_time_s,
            'greedy_solved_steps': self.greedy_solved_steps,
            'task_threshold_steps': {self.world.recipes.task(t).name: s
                                     for t, s in tracker.task_threshold_steps.items()},
            'resumed': self.resumed,
        }

    @locked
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
    @locked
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
            'task_goals': self.task_goals(),
            'task_definitions': self.world.recipes.task_definitions()['tasks'],
            'old_tasks': [t.name for t in self.old_tasks],
            'new_task': self.new_task.name if self.new_task else None,
            'seed': self.seed,
            'steps': self.steps,
            'episodes': self.episodes,
            'elapsed_s': self.elapsed_s,
            'tracker': self.tracker.state_dict(),
            'shortened': {str(t): n for t, n in self.shortened.items()},
            'shortening_steps': self.shortening_steps,
            'refuted_cells': sorted([x, y, action] for (x, y), action in self.refuted_cells),
            'ways_finished_at': self.ways_finished_at,
            'numpy_rng': json.dumps(self.rng.bit_generator.state),
            'torch_rng': torch.get_rng_state(),
            **({'known_moves': self.known_moves.state_dict()}
               if getattr(self.config, 'frontier_walk', False) else {}),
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
        goals = self.task_goals()
        for name, goal in (state.get('task_goals') or {}).items():  # older checkpoints: none
            if name in goals and list(goal) != goals[name]:
                raise ValueError(f'{where}: task {name!r} meant another goal when the '
                                 f'checkpoint was written; a policy is not reused for it')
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
        self.shortening_steps = int(state.get('shortening_steps', 0))  # older: none
        self.rng.bit_generator.state = json.loads(state['numpy_rng'])
        torch.set_rng_state(state['torch_rng'])

    def _restore(self, state, path, resume):
        where = f'checkpoint {path}'
        self._check_compatible(state, where, resume)
        try:
            # the tasks' ways stay shortened into later stages (older checkpoints: none)
            self.shortened = {int(t): int(n) for t, n in (state.get('shortened') or {}).items()}
            self.refuted_cells = _refuted_cells(state.get('refuted_cells'), where)
            if resume:  # a finishing pass belongs to its run, not to later stages
                self.ways_finished_at = _ways_finished_at(state.get('ways_finished_at'), where)
            if 'known_moves' in state:  # the world is one: the moves carry into later stages
                self.known_moves = KnownMoves.from_state_dict(state['known_moves'])
                self._predict_cell_moves()
                self._goals_in_moves = {}
                self._fact_history = None
            self._restore_agent(state, path, resume)
            if resume:
                self._restore_common(state)
        except KeyError as error:
            raise ValueError(f'{where}: missing key {error}') from None


def _refuted_cells(rows, where) -> set:
    """A checkpoint's ``refuted_cells`` ([x, y, action] rows) as a set (older ones: none)."""
    try:
        return {((int(x), int(y)), int(action)) for x, y, action in rows or ()}
    except (TypeError, ValueError):
        raise ValueError(f'{where}: refuted_cells must be [x, y, action] rows') from None


def _ways_finished_at(finished, where):
    """A checkpoint's ``ways_finished_at``: a step count, or None (older ones: none)."""
    if finished is not None and (isinstance(finished, bool) or not isinstance(finished, int)):
        raise ValueError(f'{where}: ways_finished_at must be a step count or null, got '
                         f'{finished!r}')
    return finished


def asked_once(choose):
    """``act(obs, step)`` giving ``choose(obs)``, asked once per observation it meets.

    For a greedy policy whose networks and count tables stay as they are while it is used
    (a greedy episode that loops meets the same observations again and again).
    """
    choices = {}  # observation bytes -> choose's answer

    def act(obs, step=None):
        key = obs.tobytes()
        choice = choices.get(key)
        if choice is None:
            choice = choices[key] = choose(obs)
        return choice
    return act


def remove_unlisted(folder, keep):
    """Delete the replay files the latest checkpoint no longer names."""
    for stale in folder.glob('*.pt'):
        if stale.name not in keep:
            stale.unlink()


def checkpoint_file(path) -> pathlib.Path:
    path = pathlib.Path(path)
    return path / CHECKPOINT_NAME if path.is_dir() else path


def mean_or_none(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None

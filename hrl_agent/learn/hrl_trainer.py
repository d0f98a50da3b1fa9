"""Training loop of the hierarchical agent: thesis algorithm 2 (cycles) and 3 (remind block)."""

import json
import pathlib

import numpy as np
import torch

from hrl_agent.learn import checkpoint
from hrl_agent.learn.dqn import PathMargin, UpdateRunner, usable_cores
from hrl_agent.learn.dqn_trainer import episode_bounds
from hrl_agent.learn.graph import TransitionGraph
from hrl_agent.learn.hrl import derived_seed, HierarchicalAgent
from hrl_agent.learn.metrics import greedy_episode, SuccessTracker
from hrl_agent.learn.policy import task_id_of
from hrl_agent.learn.replay import path_buffer, ReplayBuffer
from hrl_agent.learn.schedules import epsilon
from hrl_agent.learn.trainer import asked_once, locked, mean_or_none, remove_unlisted, \
    REPLAY_DIR, Trainer
from kitchen_sim.vocabulary import NUM_ACTIONS, OBS_SIZE


def _bounds(rows, q_config) -> list:
    """The return bounds of an episode's stored rows under one learner's discount."""
    if not q_config.return_bound:
        return [-np.inf] * len(rows)
    return episode_bounds([row[:5] for row in rows], q_config.gamma)


class HRLTrainer(Trainer):
    """Algorithm 2 (tasks only) or algorithm 3 (``new_task`` after ``init_checkpoint``)."""

    kind = 'hrl'

    def _build_agent(self):
        self.agent = HierarchicalAgent(self.config, OBS_SIZE, NUM_ACTIONS, self.seed)
        self._updates = UpdateRunner(usable_cores() if self.config.parallel_updates else 1,
                                     self.config.flush_denormal, self.config.fuse_updates)
        self.cycle = 0
        self.added_subpolicies = 0
        self.master_reset_step = {}  # task id -> env step of its master's last reset
        self._retraining = False  # retrain_master runs: the sub-policies stay as they are
        self._buffer_files = {}  # (kind, task id) -> file in out_dir/replay holding it
        # remind_masters' minibatches: apart from self.rng, which drives everything else
        self.master_remind_rng = np.random.default_rng(derived_seed(self.seed, 6))
        self.polish_rng = np.random.default_rng(derived_seed(self.seed, 7))  # its deviations
        self.old_paths = {}  # remind_paths: old task id -> its greedy episode (a buffer)
        # imprint_new_way, imprint_cycle_way: the cycle's task's best stored way, recorded at
        # every cycle's start (so a resume, which starts at a cycle, records it again)
        self.imprinted_way = None
        self.guarded_ways = {}  # guard_stage_ways: other task id -> (task, its best stored way)
        self.goal_known = set()  # task ids whose buffers got a transition reaching the goal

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
        task = self.new_task if self.algorithm == 3 else self._draw_cycle_task()
        if cfg.reset_master_each_cycle or task.id not in self.agent.masters:
            self.agent.reset_master(task.id, cycle)
            self.master_reset_step[task.id] = self.steps
        if self._imprints(task):
            self._imprint(task)
        if cfg.guard_stage_ways and self.algorithm == 2:
            self._record_guarded_ways(task)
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
            'losses': {'master': mean_or_none(losses[:len(master_jobs)]),
                       'subpolicy': mean_or_none(losses[len(master_jobs):])},
            'subpolicy_updates': np.bincount([k for k, _ in sub_jobs],
                                             minlength=self.agent.num_subpolicies).tolist(),
        }
        progress.update(collected)
        self.cycle += 1
        if self.algorithm == 3 and self.old_tasks and cycle % cfg.remind_every == 0:
            progress['remind'] = self.remind()
        if cfg.settle_ways and not self._retraining:
            progress['settle_rounds'] = self._settle_ways(task)
        progress.update(self._progress_common())
        return progress

    def _draw_cycle_task(self):
        """A joint stage's cycle task: drawn among all, or among those below the threshold.

        With ``cycle_unmet_tasks`` a task whose last 100 episodes meet the threshold gets no
        cycle while another is below it (its episodes, and so its record, wait).
        """
        tasks = self.old_tasks
        if self.config.cycle_unmet_tasks:
            tasks = [t for t in tasks if not self.tracker.meets(t.id)] or tasks
        return tasks[int(self.rng.integers(len(tasks)))]

    def _imprints(self, task) -> bool:
        """Whether ``task``'s cycles imprint its way (the new task's, or every task's)."""
        cfg = self.config
        return cfg.imprint_cycle_way or (cfg.imprint_new_way and task is self.new_task)

    def _imprint(self, task):
        """Record the task's best stored way (shortened first) as the one to imprint."""
        way = self._known_way(task, self.world.initial_state())
        self.imprinted_way = None if way is None else path_buffer(way)

    def _record_guarded_ways(self, task):
        """``guard_stage_ways``: the best stored way of every other task with a master."""
        start = self.world.initial_state()
        self.guarded_ways = {}
        for other in self.old_tasks:
            if other is not task and other.id in self.agent.masters:
                way = self._known_way(other, start)
                if way is not None:
                    self.guarded_ways[other.id] = (other, path_buffer(way))

    def _kept_ways(self, task) -> list:
        """(task, way) of each way the cycle's margin steps keep on ``task``'s cycle.

        The cycle task's imprinted way, the guarded ways of a joint stage, and in algorithm
        3 with ``remind_paths`` every old task's recorded path.
        """
        ways = [] if self.imprinted_way is None else [(task, self.imprinted_way)]
        ways += self.guarded_ways.values()
        if self.algorithm == 3 and self.config.remind_paths:
            ways += [(old, self.old_paths[old.id]) for old in self.old_tasks
                     if old.id in self.old_paths]
        return ways

    def _settle_ways(self, task) -> int:
        """``settle_ways``: margin rounds until every kept way leads; returns the rounds run."""
        return self._settle(self._kept_ways(task), self.config.settle_max_updates)

    def _settle(self, ways, max_rounds: int) -> int:
        """Margin rounds on (task, way) pairs until every way leads; returns the rounds run."""
        jobs = [job for other, way in ways for job in self._path_jobs(other, way)]
        rounds = 0
        while jobs and rounds < max_rounds:
            if not any(self._updates.run(jobs)):
                break  # a margin job that takes no step returns 0: every way leads
            rounds += 1
        return rounds

    @property
    def _stores_episodes(self) -> bool:
        """Whether steps are stored when their episode ends (relabelling, return bounds)."""
        cfg = self.config
        return cfg.relabel or cfg.subpolicy.return_bound or cfg.master.return_bound

    def _collect(self, task) -> dict:
        """N eps-greedy steps; all transitions to ER_theta, non-exploratory ones to ER_phi.

        With ``_stores_episodes`` an episode's steps are stored when it ends (cut or not),
        relabelled and with their return bounds (``_store_episode``); with the per-step
        update counts set, updates run after every step.
        """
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
        by_episode = self._stores_episodes
        step_updates = cfg.subpolicy_updates_per_step or cfg.master_updates_per_step or (
            self.algorithm == 3 and cfg.remind_updates_per_step)
        update_every = cfg.new_task_step_update_every if self.algorithm == 3 and \
            cfg.new_task_step_update_every else cfg.step_update_every
        optimistic = m_cfg.count_optimism or s_cfg.count_optimism or \
            cfg.master_init == 'subpolicies'
        unsolved_cap = s_cfg.gamma * s_cfg.untried_value if cfg.cap_unsolved else None
        usage = [0] * num_k
        rewards, lengths = [], []
        # without updates or exact counts during the collection each network's greedy
        # answer per observation is fixed for the whole collection: memoise it
        memo = not (step_updates or optimistic)
        master_greedy = {}
        sub_greedy = [{} for _ in range(num_k)]
        episode = []
        episode_taken = {}  # observation key -> actions taken from it in this episode
        state = self._start_state()
        self.lost_grace_left = cfg.lost_goals_grace
        key, obs, obs_t = self._observe(state, task.id)
        length, total = 0, 0.0
        collected = 0
        end_at_threshold = self.end_cycle_at_threshold and not self.tracker.reached
        while collected < cfg.collect_steps or (cfg.finish_episode and length > 0):
            eps_master = epsilon(self.steps - master_base, m_cfg.eps_start, m_cfg.eps_end,
                                 m_cfg.eps_decay)
            eps_sub = epsilon(self.steps, s_cfg.eps_start, s_cfg.eps_end, s_decay)
            polishing = cfg.polish_deviation > 0 and self.tracker.reached
            cap = None if task.id in self.goal_known else unsolved_cap
            explored = rng.random() < eps_master
            if explored:
                k = int(rng.integers(num_k))
            elif not memo:
                k = master.optimistic_greedy(obs, obs_t, rng, floor=polishing, cap=cap)
            else:
                k = master_greedy.get(key)
                if k is None:
                    k = master_greedy[key] = master.greedy(obs_t)
            if rng.random() < eps_sub:
                action = int(rng.integers(NUM_ACTIONS))
            elif not memo:
                taken = episode_taken.get(key) if cfg.avoid_repeats else None
                action = subpolicies[k].optimistic_greedy(obs, obs_t, rng, taken,
                                                          floor=polishing, cap=cap)
                if polishing and self.polish_rng.random() < cfg.polish_deviation:
                    deviation = subpolicies[k].deviation(obs, taken, self.polish_rng)
                    action = action if deviation is None else deviation
            else:
                action = sub_greedy[k].get(key)
                if action is None:
                    action = sub_greedy[k][key] = subpolicies[k].greedy(obs_t)
            dead_end = False
            if cfg.frontier_walk and not explored:
                step = self._walk_step(state, task, task.id in self.goal_known)
                action = action if step is None else step
                dead_end = cfg.end_at_dead_end and self.at_dead_end
            if cfg.avoid_repeats:
                if key not in episode_taken:
                    episode_taken[key] = np.zeros(NUM_ACTIONS, np.bool_)
                episode_taken[key][action] = True
            next_state, reward, terminated = self._env_step(state, action, task)
            if cfg.frontier_walk:
                self._record_move(state, action, next_state)
            if cfg.lost_goals_grace:
                self._spend_lost_grace(state, task)
            next_key, next_obs, next_obs_t = self._observe(next_state, task.id)
            if not self._retraining:
                subpolicies[k].mark(obs, action, reward, next_obs)
            master.mark(obs, k, reward, next_obs)
            if by_episode:
                episode.append((state, k, action, next_state, explored))
            else:
                master_buffer.add(obs, k, reward, next_obs, terminated, option=k)
                if terminated:
                    self.goal_known.add(task.id)
                if not explored:
                    sub_buffer.add(obs, action, reward, next_obs, terminated, option=k)
            usage[k] += 1
            self.steps += 1
            collected += 1
            length += 1
            total += reward
            if step_updates and self.steps % update_every == 0:
                self._step_updates(task)
            if terminated or length >= max_len or dead_end:
                if by_episode:
                    self._store_episode(task, episode)
                    episode = []
                if terminated and cfg.imprint_on_success and self.imprinted_way is None \
                        and self._imprints(task):
                    self._imprint(task)  # its first way: imprinted from now on, not next cycle
                self._finish_episode(task, terminated)
                rewards.append(total)
                lengths.append(length)
                state = self._start_state()
                self.lost_grace_left = cfg.lost_goals_grace
                key, obs, obs_t = self._observe(state, task.id)
                length, total = 0, 0.0
                episode_taken = {}
                if end_at_threshold and self.tracker.reached:
                    break
            else:
                state, key, obs, obs_t = next_state, next_key, next_obs, next_obs_t
        if episode:  # cut by the cycle's end: stored as it stands (not terminal)
            self._store_episode(task, episode)
        return {'episode_rewards': rewards, 'episode_lengths': lengths,
                'subpolicy_usage': usage,
                'epsilons': {'master': eps_master, 'subpolicy': eps_sub}}

    def _frontier_learner(self):
        return self.agent.subpolicies[0]  # frontier_walk needs shared_counts: one table

    def _step_updates(self, task):
        """The per-step updates: the cycle's master's, the sub-policies', then the reminds."""
        cfg = self.config
        rng = self.rng
        jobs = self.agent.master_jobs(task.id, cfg.master_updates_per_step, rng)
        if not self._retraining:
            for _ in range(cfg.subpolicy_updates_per_step):
                jobs += self.agent.every_subpolicy_jobs(task.id, rng)
            if self.algorithm == 3 and self.old_tasks:
                for _ in range(cfg.remind_updates_per_step):
                    old = self.old_tasks[int(rng.integers(len(self.old_tasks)))]
                    jobs += self.agent.remind_jobs(old.id, rng) or []
                    jobs += self._old_master_jobs(old, 1)
                    jobs += self._path_jobs(old)
            if self.imprinted_way is not None:
                jobs += self._path_jobs(task, self.imprinted_way)
            for other, way in self.guarded_ways.values():
                jobs += self._path_jobs(other, way)
        self._updates.run(jobs)

    def _store_episode(self, task, episode):
        """Store an episode: the master buffer of its task, the sub-policy buffer of each task.

        Relabelled (``relabel``) for every task of the run still unsolved at a step, with
        that task's reward and end; exploratory master steps stay out of the sub-policy
        buffers. With ``return_bound`` each stored step carries the best return the
        episode's own steps show from it (``episode_bounds``).
        """
        cfg = self.config
        subpolicies = self.agent.subpolicies
        for other in (self.train_tasks if cfg.relabel else [task]):
            if self._retraining and other is not task:
                continue
            rows = []
            for state, k, action, next_state, explored in episode:
                if other.holds(state & self._fact_mask):
                    break  # that task's episode would have ended before this step
                next_state, reward, done = self._env_step(state, action, other)
                rows.append((state, action, reward, next_state, done, k, explored))
                if done:
                    self.goal_known.add(other.id)
                    break
            sub_bounds = _bounds(rows, cfg.subpolicy)
            buffer = self.agent.subpolicy_replay[other.id]
            for (state, action, reward, next_state, done, k, explored), bound in \
                    zip(rows, sub_bounds):
                if explored or self._retraining:
                    continue
                obs = self._observe(state, other.id)[1]
                next_obs = self._observe(next_state, other.id)[1]
                buffer.add(obs, action, reward, next_obs, done, option=k, bound=bound)
                subpolicies[k].mark(obs, action, reward, next_obs)
            if other is task:
                master_buffer = self.agent.master_replay[task.id]
                for (state, action, reward, next_state, done, k, _), bound in \
                        zip(rows, _bounds(rows, cfg.master)):
                    master_buffer.add(self._observe(state, task.id)[1], action, reward,
                                      self._observe(next_state, task.id)[1], done, option=k,
                                      bound=bound)

    @locked
    def remind_problem(self) -> str | None:
        """Why the remind block cannot run now (no old task, or one without a buffer)."""
        if not self.old_tasks:
            return 'no old tasks to remind (train first, or set tasks)'
        for task in self.old_tasks:
            if task.id not in self.agent.subpolicy_replay:
                return (f'no sub-policy buffer for old task {task.name!r} to remind (train '
                        f'it first, or start from a checkpoint that holds it)')
        return None

    def remind(self) -> dict:
        """The remind block: for every old task, I_phi iterations updating all sub-policies.

        With ``remind_masters`` each old task's iterations are followed by as many updates
        of its master, with ``remind_paths`` by as many large-margin steps on its path.
        """
        problem = self.remind_problem()
        if problem is not None:
            raise ValueError(problem)
        count = self.config.subpolicy_updates
        jobs = {task.name: [job for _ in range(count)
                            for job in self.agent.remind_jobs(task.id, self.rng) or ()]
                for task in self.old_tasks}
        extra = {}  # loss name -> old task -> its jobs after the block's iterations
        if self.config.remind_masters:
            extra['master_losses'] = {task.name: self._old_master_jobs(task, count)
                                      for task in self.old_tasks}
        if self.config.remind_paths:
            extra['path_losses'] = {task.name: [job for _ in range(count)
                                                for job in self._path_jobs(task)]
                                    for task in self.old_tasks}
        # one block over all old tasks: each sub-policy's updates stay in task order
        losses = iter(self._updates.run([
            job for name, block in jobs.items()
            for job in block + [j for per_task in extra.values() for j in per_task[name]]]))
        result = {'losses': {}, **{kind: {} for kind in extra}}
        for name, block in jobs.items():
            result['losses'][name] = mean_or_none([next(losses) for _ in block])
            for kind, per_task in extra.items():
                result[kind][name] = mean_or_none([next(losses) for _ in per_task[name]])
        return result

    def _path_jobs(self, task, path=None) -> list:
        """One large-margin step on a task's path (default its ``remind_paths`` path).

        A job for each sub-policy acting on the path (its own steps) and one for the
        task's master; none for a task without a recorded path.
        """
        path = self.old_paths.get(task.id) if path is None else path
        if path is None:
            return []
        margin, weight = self.config.path_margin, self.config.path_margin_weight
        options = path.option[:len(path)]
        jobs = [(self.agent.subpolicies[k], path, np.flatnonzero(options == k),
                 PathMargin(margin, weight=weight)) for k in np.unique(options)]
        jobs.append((self.agent.masters[task.id], path, np.arange(len(path)),
                     PathMargin(margin, on_option=True, weight=weight)))
        return jobs

    def _record_old_paths(self):
        """``remind_paths``: a way to the goal from the fixed start for each old task.

        Its greedy episode if it solves the task; with ``path_source: best_stored`` the best
        way the task's sub-policy buffer holds instead where that is shorter, or where the
        greedy episode does not solve the task.
        """
        start = self.world.initial_state()
        for task in self.old_tasks:
            if task.id not in self.agent.masters:
                continue
            act = self.greedy_act()  # a new one: storing the last task's way marks counts
            steps = []

            def recording(obs, step=None):
                choice = act(obs, step)
                steps.append((obs, *choice))
                return choice
            solved, length, _, _ = greedy_episode(self.world, task, recording, start,
                                                  self.config.env.max_episode_steps)
            if self.config.path_source == 'best_stored':
                stored = self._known_way(task, start)
                if stored is not None and (not solved or len(stored) < length):
                    solved, steps = True, stored
            if solved:
                self.old_paths[task.id] = path_buffer(steps)

    def _best_stored_way(self, task, start) -> list | None:
        """(obs, k, action) of each step of the best way the task's sub-policy buffer holds.

        k is the sub-policy whose allowed values rank the step's action best (the smallest
        gap to its best value there; the lowest k on a tie). None without a stored way.
        """
        buffer = self.agent.subpolicy_replay[task.id]
        graph = buffer.graph  # graph_bound's, if kept (it also holds what the ring dropped)
        if graph is None:
            graph = TransitionGraph(self.config.subpolicy.gamma)
            graph.add_rows(buffer.recent(len(buffer)))
        way = graph.best_way(self._observe(start, task.id)[1])
        return None if way is None else self._with_options(task, start, way)

    def _with_options(self, task, start, way) -> list:
        """(obs, k, action) of each step of a way from ``start`` (k as ``_best_stored_way``)."""
        observations, state = [], start
        for action in way:
            observations.append(self._observe(state, task.id)[1])
            state = self.world.step(state, action)[0]
        rows = np.stack(observations)
        actions = np.array(way)
        gaps = []
        for learner in self.agent.subpolicies:
            values = learner.values_rows(rows).astype(np.float64)
            values[~learner.allowed(rows)] = -np.inf
            gaps.append(values.max(axis=1) - values[np.arange(len(way)), actions])
        options = np.argmin(np.stack(gaps, axis=1), axis=1)
        return [(obs, int(k), int(a)) for obs, k, a in zip(observations, options, way)]

    def _known_way(self, task, start) -> list | None:
        """``_best_stored_way``, with ``shorten_ways`` first shortened in the world.

        The shorter way found (``_shorter_way``) is stored as an episode of the task
        (relabelled as any other), so it is the best stored way.
        """
        way = self._best_stored_way(task, start)
        if way is None or not self.config.shorten_ways:
            return way
        buffer = self.agent.subpolicy_replay[task.id]
        shorter = self._shorter_way(task, start, [action for _, _, action in way],
                                    lambda: buffer.recent(len(buffer)), self._every_tasks_rows)
        if shorter is None:
            return way
        states, actions = shorter
        options = [k for _, k, _ in self._with_options(task, start, actions)]
        self._store_episode(task, [(state, k, action, after, False) for state, k, action, after
                                   in zip(states, options, actions, states[1:])])
        return self._best_stored_way(task, start)

    def _finish_ways(self) -> dict:
        """``near_cells_once_met``'s finishing pass, once every task has met the threshold.

        The best stored way of every task the run trains (algorithm 2) or of the new task
        (algorithm 3, whose old tasks' paths are recorded again with ``remind_paths``) is
        shortened again, now with near-cell guesses (the last lengths forgotten, so that
        every way is tried again), then with ``settle_ways`` settled; greedy episodes are
        checked again after it (``greedy_solves``), its steps counted as the run's.
        """
        self.shortened.clear()
        start = self.world.initial_state()
        ways = []
        if self.algorithm == 3 and self.config.remind_paths:
            self._record_old_paths()
            ways = [(old, self.old_paths[old.id]) for old in self.old_tasks
                    if old.id in self.old_paths]
        for task in self.old_tasks if self.algorithm == 2 else [self.new_task]:
            way = self._known_way(task, start) if task.id in self.agent.masters else None
            if way is not None:
                ways.append((task, path_buffer(way)))
        cfg = self.config
        cap = cfg.finish_settle_max_updates or cfg.settle_max_updates
        rounds = self._settle(ways, cap) if cfg.settle_ways else 0
        return {'cycles': self.cycle, 'algorithm': self.algorithm,
                **self._after_finishing_pass(ways, rounds), **self._progress_common()}

    def _every_tasks_rows(self) -> dict:
        """Every task's sub-policy buffer, concatenated as ``recent`` gives one."""
        replay = self.agent.subpolicy_replay
        parts = [replay[task_id].recent(len(replay[task_id])) for task_id in replay.task_ids()]
        return {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}

    def _old_master_jobs(self, task, count: int) -> list:
        """``remind_masters``: ``count`` updates of an old task's master (none without one)."""
        if not self.config.remind_masters or task.id not in self.agent.masters:
            return []
        return self.agent.master_jobs(task.id, count, self.master_remind_rng)

    @locked
    def add_subpolicy(self) -> int:
        """Add a sub-policy (existing weights untouched, masters grown); returns the new K."""
        self.added_subpolicies += 1
        return self.agent.add_subpolicy()

    @locked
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
        self._retraining = True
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
            self._retraining = False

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
        """The greedy policy as ``act(obs, step) -> (k, a)`` (ValueError for untrained tasks).

        Its answers are kept per observation (a greedy episode that loops asks again and
        again): ask for a new one after the networks or their count tables change.
        """
        masters = self.agent.masters
        subpolicies = self.agent.subpolicies

        def choose(obs):  # the neural master chooses every step
            task_id = task_id_of(obs)
            master = masters.get(task_id)
            if master is None:
                raise ValueError(f'no master trained for task id {task_id}')
            obs_t = torch.from_numpy(obs).unsqueeze(0)
            k = master.greedy(obs_t)
            return k, subpolicies[k].greedy(obs_t)
        return asked_once(choose)

    def _payload(self, inline_replay=True) -> dict:
        state = self._common_state()
        cfg = self.config
        # masters trained outside their own cycles (reminded, or kept on their paths and
        # guarded ways by margin steps) carry their targets and optimisers across cycles
        state.update(self.agent.state_dict(
            full_masters=not cfg.reset_master_each_cycle or cfg.remind_masters
            or cfg.remind_paths or cfg.guard_stage_ways))
        state.update(master_remind_rng=json.dumps(self.master_remind_rng.bit_generator.state),
                     polish_rng=json.dumps(self.polish_rng.bit_generator.state),
                     old_paths={str(t): path.state_dict() for t, path in self.old_paths.items()},
                     goal_known=sorted(self.goal_known))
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
        remove_unlisted(folder, set(self._buffer_files.values()))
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
        # older checkpoints: every task with a stored transition reaching its goal
        self.goal_known = set(state['goal_known']) if 'goal_known' in state else {
            task_id for (_, task_id), buffer in self.agent.buffers().items()
            if buffer.terminated[:len(buffer)].any()}
        if self.config.remind_target == 'snapshot' and self.new_task is not None:
            self.agent.freeze_remind_teachers(state.get('remind_teachers') if resume else None)
        if resume:
            for name in ('master_remind_rng', 'polish_rng'):  # older checkpoints: none
                if name in state:
                    getattr(self, name).bit_generator.state = json.loads(state[name])
            for task, path_state in (state.get('old_paths') or {}).items():
                path = self.old_paths[int(task)] = ReplayBuffer(int(path_state['capacity']),
                                                                OBS_SIZE)
                path.load_state_dict(path_state)
            self.cycle = int(state['cycle'])
            self.master_reset_step = {int(t): s for t, s in state['master_reset_step'].items()}
        else:
            missing = [t.name for t in self.old_tasks if t.id not in self.agent.subpolicy_replay]
            if missing:
                raise ValueError(f'{where}: no sub-policy buffer for old task(s) {missing}')
            if self.config.reset_old_masters and self.new_task is not None:
                for task in self.old_tasks:
                    if task.id in self.agent.masters:
                        self.agent.reset_master(task.id, 0)
            if self.config.remind_paths and self.new_task is not None:
                self._record_old_paths()

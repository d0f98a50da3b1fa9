"""Tabular reference learners in the shape of algorithms 2-4: the flat agent and the hierarchy.

Same trainer protocol, checkpoints, thresholds and evaluation as the neural agents; what
differs is the learner: optimistic tables (``tabular.QTable``), greedy with random
tie-breaks, a Q-learning update per step and a backward sweep over each finished episode,
and cross-task relabelling (every transition also trains the run's other tasks, with their
reward and end computed by the rules).
"""

import time

from hrl_agent.learn import checkpoint
from hrl_agent.learn.policy import MasterCommitment
from hrl_agent.learn.tabular import observation_key, QTable, subpolicy_prior, TransitionRing
from hrl_agent.learn.trainer import locked, Trainer
from kitchen_sim.vocabulary import NUM_ACTIONS, REWARD_TASK_DONE


class TableTrainer(Trainer):
    """What both tabular agents share: observation keys, relabelled targets, sweeps."""

    def _set_float_mode(self):
        pass  # no torch arithmetic

    def _build_agent(self):
        self._keys = {}
        self._build_tables()

    def _key(self, state: int, task_id: int) -> bytes:
        cache_key = (state << 5) | task_id
        key = self._keys.get(cache_key)
        if key is None:
            key = self._keys[cache_key] = observation_key(self.world.observe(state, task_id))
        return key

    def _learning_tasks(self, task) -> list:
        """The tasks a transition of ``task`` trains: it alone, or every task of the run."""
        return self.train_tasks if self.config.relabel else [task]

    def _relabelled(self, tasks, state, base_reward, next_state):
        """(task, key, reward, next key, terminal) for each task still unsolved at ``state``."""
        facts, next_facts = state & self._fact_mask, next_state & self._fact_mask
        keys = self._keys  # _key's cache, read inline: this runs for every step and task
        out = []
        for task in tasks:
            if task.holds(facts):
                continue  # that task's episode would have ended before this step
            done = task.holds(next_facts)
            reward = base_reward + REWARD_TASK_DONE if done else base_reward
            task_id = task.id
            key = keys.get((state << 5) | task_id) or self._key(state, task_id)
            next_key = keys.get((next_state << 5) | task_id) or self._key(next_state, task_id)
            out.append((task, key, reward, next_key, done))
        return out

    @staticmethod
    def _learn(table: QTable, cfg, key, choice, reward, next_key, terminal):
        target = reward if terminal else reward + cfg.gamma * table.max_value(next_key)
        table.update(key, choice, target, cfg.learning_rate)

    def _run_episode(self, task, step_budget, choose, on_step, learn, end=None):
        """Act from the start until the goal, the length cap or ``step_budget`` steps.

        :param choose: ``(state, step) -> (k, action)``, ``step`` the episode's steps so far
        :param on_step: ``(state, action, k, base reward, next state, step)``, after each
            step (``step``: its index in the episode)
        :param learn: the same signature, called over the whole episode from the last step
            back when the episode ends (the backward sweep; a cut episode is swept too)
        :param end: ``(steps)`` with the episode's list of those tuples, at its end
        :returns: (solved, length, total reward, finished: False if cut by the budget)
        """
        state = self._start_state()
        episode = []
        total = 0.0
        solved = False
        while len(episode) < self.config.env.max_episode_steps and len(episode) < step_budget:
            k, action = choose(state, len(episode))
            next_state, base_reward, _ = self.world.step(state, action)
            step = (state, action, k, base_reward, next_state)
            episode.append(step)
            on_step(*step, len(episode) - 1)
            self.steps += 1
            solved = task.holds(next_state & self._fact_mask)
            total += base_reward + (REWARD_TASK_DONE if solved else 0.0)
            if solved:
                break
            state = next_state
        if self._sweeps():
            for index in range(len(episode) - 1, -1, -1):
                learn(*episode[index], index)
        if end is not None:
            end(episode)
        finished = solved or len(episode) >= self.config.env.max_episode_steps
        return solved, len(episode), total, finished

    def _progress_common(self) -> dict:
        return {'success_rate': {t.name: self.tracker.success_rate(t.id)
                                 for t in self.train_tasks},
                'threshold_reached': self.tracker.reached}


class TableDQNTrainer(TableTrainer):
    """The flat agent (algorithm 4's loop) with one optimistic table over (observation)."""

    kind = 'dqn_table'

    def _build_tables(self):
        self.table = QTable(NUM_ACTIONS, self.config.q.initial_value)

    def _sweeps(self):
        return self.config.q.backward_sweep

    def _units_done(self):
        return self.episodes

    def _units_total(self):
        return self.config.episodes

    def _num_subpolicies(self):
        return 1

    def _can_act(self, task_id):
        return True

    def _run_unit(self) -> dict:
        """One episode of a uniformly sampled task."""
        cfg = self.config.q
        rng = self.rng
        tasks = self.train_tasks
        task = tasks[int(rng.integers(len(tasks)))]
        table = self.table
        learning = self._learning_tasks(task)

        def choose(state, step):
            if cfg.eps and rng.random() < cfg.eps:
                return 0, int(rng.integers(NUM_ACTIONS))
            return 0, table.choose(self._key(state, task.id), rng)

        labels_by_step = []  # the episode's relabelled targets, again for its sweep

        def learn(labels, action):
            for _, key, reward, next_key, done in labels:
                self._learn(table, cfg, key, action, reward, next_key, done)

        def learn_online(state, action, k, base_reward, next_state, step):
            if step == 0:
                labels_by_step.clear()
            labels_by_step.append(self._relabelled(learning, state, base_reward, next_state))
            learn(labels_by_step[step], action)

        def learn_sweep(state, action, k, base_reward, next_state, step):
            learn(labels_by_step[step], action)

        solved, length, total, _ = self._run_episode(task, float('inf'), choose, learn_online,
                                                     learn_sweep)
        self._finish_episode(task, solved)
        return {'episodes': self.episodes, 'steps': self.steps, 'task': task.name,
                'episode_rewards': [total], 'episode_lengths': [length],
                'subpolicy_usage': [length], 'table_size': len(table),
                **self._progress_common()}

    def status(self) -> dict:
        """``Trainer.status`` plus K = 1 and the table's size."""
        status = super().status()
        status.update(num_subpolicies=1, table_size=len(self.table))
        return status

    def greedy_act(self):
        """The greedy policy as ``act(obs, step) -> (0, a)``."""
        table = self.table
        return lambda obs, step=None: (0, table.greedy(observation_key(obs)))

    def _payload(self, inline_replay=True) -> dict:
        state = self._common_state()
        state['q'] = self.table.state_dict()
        return state

    def _restore_agent(self, state, path, resume):
        checkpoint.require(state, 'q', where=f'checkpoint {path}')
        self.table = QTable.from_state_dict(state['q'])


class TableHRLTrainer(TableTrainer):
    """Algorithms 2 and 3 with tables: per-task masters (reset each cycle) over K sub-policies.

    A cycle samples a task (algorithm 3: the new task), resets its master, and collects N
    steps: the master picks k, sub-policy k picks the action. The master learns from its own
    task's steps; sub-policy k from the steps it took (``subpolicy_batch_by_k``), relabelled
    for every task of the run. Every step also goes to its task's buffer; in algorithm 3 the
    remind block (every R cycles) replays each old task's buffer, newest first, into the
    sub-policies, relabelled for every task, the new one included.
    """

    kind = 'hrl_table'

    def _build_tables(self):
        cfg = self.config
        self.subpolicies = [QTable(NUM_ACTIONS, cfg.subpolicy.initial_value)
                            for _ in range(cfg.num_subpolicies)]
        self.masters = {}
        self.replay = {}
        self.cycle = 0

    @property
    def algorithm(self) -> int:
        """2 (joint training) or 3 (a new task)."""
        return 3 if self.new_task is not None else 2

    @property
    def num_subpolicies(self) -> int:
        """K."""
        return len(self.subpolicies)

    def _sweeps(self):
        return self.config.subpolicy.backward_sweep

    def _units_done(self):
        return self.cycle

    def _units_total(self):
        return self.config.cycles

    def _num_subpolicies(self):
        return self.num_subpolicies

    def _can_act(self, task_id):
        return task_id in self.masters

    def _ring(self, task_id) -> TransitionRing:
        if task_id not in self.replay:
            self.replay[task_id] = TransitionRing(self.config.replay_size)
        return self.replay[task_id]

    def _master_prior(self):
        """The unseen-entry values of a master under ``master_init: subpolicies`` (or None)."""
        if self.config.master_init != 'subpolicies':
            return None
        return subpolicy_prior(self.subpolicies, self.config.master.initial_value)

    def _new_master(self) -> QTable:
        return QTable(self.num_subpolicies, self.config.master.initial_value,
                      self._master_prior())

    def continuation_value(self, key: bytes) -> float:
        """What the hierarchy expects from ``key`` on: the best value of its sub-policies.

        Only sub-policies that have acted at ``key`` count (Q0 if none has). A sub-policy
        bootstraps from this, not from its own table: after its step the master may hand
        over to another sub-policy, and its own entries there may never be visited (their Q0
        would then make it expect forever a value nothing delivers).
        """
        return self._continuation(self._row_lookups(), key)

    def _row_lookups(self) -> list:
        """(row of a key, rows' maxima) of each sub-policy, for ``_continuation``."""
        return [(table.index.get, table.row_max) for table in self.subpolicies]

    def _continuation(self, lookups, key: bytes) -> float:
        """``continuation_value`` over ``_row_lookups`` (the callers read them once a cycle)."""
        best = None
        for row_of, row_max in lookups:
            row = row_of(key)
            if row is not None:
                value = row_max[row]
                if best is None or value > best:
                    best = value
        return self.config.subpolicy.initial_value if best is None else best

    def _learn_master(self, master, task, state, k, base_reward, next_state, labels=None):
        """The master's Q-learning update for its own task's step.

        :param labels: the step's relabelled targets for a list of tasks holding ``task``,
            where the caller has them (the same entries ``_relabelled([task], ...)`` gives)
        """
        if labels is None:
            labels = self._relabelled([task], state, base_reward, next_state)
        cfg = self.config.master
        for label_task, key, reward, next_key, done in labels:
            if label_task is task:  # _learn, inline: this runs for every step, twice
                target = reward if done else reward + cfg.gamma * master.max_value(next_key)
                master.update(key, k, target, cfg.learning_rate)

    def _learn_master_span(self, master, task, steps):
        """The semi-Markov update of a committing master for one span.

        A span is the steps one choice held; its target is the discounted sum of its rewards
        plus gamma^length times the best value after it (nothing after the goal).
        """
        cfg = self.config.master
        ret, discount, done = 0.0, 1.0, False
        for _, _, _, base_reward, next_state in steps:
            done = task.holds(next_state & self._fact_mask)
            ret += discount * (base_reward + (REWARD_TASK_DONE if done else 0.0))
            discount *= cfg.gamma
        target = ret if done else \
            ret + discount * master.max_value(self._key(steps[-1][4], task.id))
        master.update(self._key(steps[0][0], task.id), steps[0][2], target, cfg.learning_rate)

    def _master_learning(self, master, task) -> tuple:
        """A master's (online update, backward-sweep update, end-of-episode update).

        The first two take a step's (state, action, k, base reward, next state, step
        index) and, as ``labels``, its relabelled targets where known; the last the
        episode's list of steps. A committing master learns each span
        online as it closes, and every span again, the last first, when the episode ends.
        """
        span = self.config.master_commit_steps
        if span <= 1:
            def each_step(state, action, k, base_reward, next_state, step, labels=None):
                self._learn_master(master, task, state, k, base_reward, next_state, labels)
            return each_step, each_step, None
        current = []

        def online(*step, labels=None):
            current.append(step[:5])
            if (step[5] + 1) % span == 0 or task.holds(step[4] & self._fact_mask):
                self._learn_master_span(master, task, current)
                current.clear()

        def at_end(episode):
            current.clear()
            for start in reversed(range(0, len(episode), span)):
                self._learn_master_span(master, task, episode[start:start + span])
        return online, (lambda *step, labels=None: None), at_end

    def _held_after(self, step: int) -> bool:
        """Whether a committing master keeps its choice for the step after ``step``."""
        span = self.config.master_commit_steps
        return span > 1 and (step + 1) % span != 0

    def _learn_subpolicies(self, labels, action, k, held=False, lookups=None):
        """Sub-policy updates of one step, bootstrapped from what follows it.

        :param labels: the step's relabelled targets (``_relabelled``)
        :param held: the master keeps k for the next step (commitment), so the value after
            it is k's own; otherwise the best of the sub-policies (the master may switch)
        :param lookups: ``_row_lookups()``, where the caller keeps it across steps
        """
        cfg = self.config.subpolicy
        gamma, learning_rate = cfg.gamma, cfg.learning_rate
        own = self.subpolicies[k]
        tables = [own] if self.config.subpolicy_batch_by_k else self.subpolicies
        if lookups is None and not held:
            lookups = self._row_lookups()
        for _, key, reward, next_key, done in labels:
            if done:
                target = reward
            elif held:
                target = reward + gamma * own.max_value(next_key)
            else:
                target = reward + gamma * self._continuation(lookups, next_key)
            for table in tables:
                table.update(key, action, target, learning_rate)

    def _run_unit(self) -> dict:
        """One cycle: task, master reset, N steps with updates, remind (algorithm 3)."""
        cfg = self.config
        rng = self.rng
        task = self.new_task if self.algorithm == 3 else \
            self.old_tasks[int(rng.integers(len(self.old_tasks)))]
        if cfg.reset_master_each_cycle or task.id not in self.masters:
            self.masters[task.id] = self._new_master()
        master = self.masters[task.id]
        ring = self._ring(task.id)
        learning = self._learning_tasks(task)
        usage = [0] * self.num_subpolicies
        remind = None
        if self.algorithm == 3 and self.old_tasks and self.cycle % cfg.remind_every == 0:
            remind = self.remind()  # first, so that cycle 0 starts from the old experience
        commitment = MasterCommitment(cfg.master_commit_steps)
        committing = cfg.master_commit_steps > 1
        master_online, master_sweep, master_at_end = self._master_learning(master, task)
        lookups = self._row_lookups()  # the same tables (and row lists) for the whole cycle

        def choose_k(key):
            if cfg.master.eps and rng.random() < cfg.master.eps:
                return int(rng.integers(self.num_subpolicies))
            return master.choose(key, rng)

        def choose(state, step):
            key = self._key(state, task.id)
            k = commitment.choice(step, task.id, lambda: choose_k(key)) if committing \
                else choose_k(key)
            if cfg.subpolicy.eps and rng.random() < cfg.subpolicy.eps:
                return k, int(rng.integers(NUM_ACTIONS))
            return k, self.subpolicies[k].choose(key, rng)

        labels_by_step = []  # the episode's relabelled targets, again for its sweep

        def learn(state, action, k, base_reward, next_state, step):
            labels = labels_by_step[step]
            master_sweep(state, action, k, base_reward, next_state, step, labels=labels)
            self._learn_subpolicies(labels, action, k, committing and self._held_after(step),
                                    lookups)

        def learn_and_store(state, action, k, base_reward, next_state, step):
            if step == 0:
                labels_by_step.clear()
            labels = self._relabelled(learning, state, base_reward, next_state)
            labels_by_step.append(labels)
            master_online(state, action, k, base_reward, next_state, step, labels=labels)
            self._learn_subpolicies(labels, action, k, committing and self._held_after(step),
                                    lookups)
            ring.add(state, action, k, base_reward, next_state)
            usage[k] += 1

        rewards, lengths = [], []
        collected = 0
        end_at_threshold = self.end_cycle_at_threshold and not self.tracker.reached
        while collected < cfg.collect_steps:
            solved, length, total, finished = self._run_episode(
                task, cfg.collect_steps - collected, choose, learn_and_store, learn,
                master_at_end)
            collected += length
            if finished:
                self._finish_episode(task, solved)
                rewards.append(total)
                lengths.append(length)
                if end_at_threshold and self.tracker.reached:
                    break
        self.cycle += 1
        progress = {'cycles': self.cycle, 'algorithm': self.algorithm, 'task': task.name,
                    'episode_rewards': rewards, 'episode_lengths': lengths,
                    'subpolicy_usage': usage, 'steps': self.steps, 'episodes': self.episodes,
                    'table_size': [len(t) for t in self.subpolicies]}
        if remind is not None:
            progress['remind'] = remind
        progress.update(self._progress_common())
        return progress

    @locked
    def retrain_master(self, task, cycles: int = 1) -> dict:
        """Train ``task`` a new master with the sub-policies frozen (thesis 5.3).

        ``cycles`` cycles of N steps, only the master learning; it replaces the stored one.
        """
        task = self.world.recipes.task(task)
        cfg, rng = self.config, self.rng
        master = self._new_master()
        commitment = MasterCommitment(cfg.master_commit_steps)
        online, sweep, at_end = self._master_learning(master, task)

        def choose(state, step):
            key = self._key(state, task.id)
            k = commitment.choice(step, task.id, lambda: master.choose(key, rng))
            return k, self.subpolicies[k].choose(key, rng)

        solved_episodes = 0
        for _ in range(cycles):
            collected = 0
            while collected < cfg.collect_steps:
                solved, length, _, _ = self._run_episode(task, cfg.collect_steps - collected,
                                                         choose, online, sweep, at_end)
                collected += length
                solved_episodes += solved
        self.masters[task.id] = master
        return {'task': task.name, 'cycles': cycles, 'solved_episodes': solved_episodes}

    def remind(self) -> dict:
        """Replay each old task's buffer (newest first) into the sub-policies.

        A replayed step bootstraps as at a master's choice point (the buffer keeps no step
        index, so a committing master's spans are not known here).
        """
        started = time.perf_counter()
        replayed = {}
        lookups = self._row_lookups()
        for task in self.old_tasks:
            ring = self.replay.get(task.id)
            if ring is None:
                continue
            learning = self._learning_tasks(task)
            count = 0
            for state, action, k, base_reward, next_state in ring.newest_first(len(ring)):
                self._learn_subpolicies(
                    self._relabelled(learning, state, base_reward, next_state), action, k,
                    lookups=lookups)
                count += 1
            replayed[task.name] = count
        return {'replayed': replayed, 'seconds': time.perf_counter() - started}

    def status(self) -> dict:
        """``Trainer.status`` plus K, the cycle and the table sizes."""
        status = super().status()
        status.update(num_subpolicies=self.num_subpolicies, cycle=self.cycle,
                      table_size=[len(t) for t in self.subpolicies])
        return status

    def greedy_act(self):
        """The greedy policy as ``act(obs, step) -> (k, a)`` (the task is read from the bits).

        The master keeps its choice between its choice points when it commits
        (``master_commit_steps``); ``step`` counts the episode's actions so far.
        """
        from hrl_agent.learn.policy import task_id_of
        masters, subpolicies = self.masters, self.subpolicies
        commitment = MasterCommitment(self.config.master_commit_steps)

        def act(obs, step=None):
            key, task_id = observation_key(obs), task_id_of(obs)
            k = commitment.choice(step, task_id, lambda: masters[task_id].greedy(key))
            return k, subpolicies[k].greedy(key)
        return act

    def _payload(self, inline_replay=True) -> dict:
        state = self._common_state()
        state['cycle'] = self.cycle
        state['subpolicies'] = [t.state_dict() for t in self.subpolicies]
        state['masters'] = {str(t): m.state_dict() for t, m in self.masters.items()}
        state['replay'] = {str(t): r.state_dict() for t, r in self.replay.items()}
        return state

    def _restore_agent(self, state, path, resume):
        checkpoint.require(state, 'subpolicies', 'masters', 'replay', where=f'checkpoint {path}')
        if len(state['subpolicies']) != self.config.num_subpolicies:
            raise ValueError(f'checkpoint {path}: {len(state["subpolicies"])} sub-policies, the '
                             f'config asks for {self.config.num_subpolicies}')
        self.subpolicies = [QTable.from_state_dict(s) for s in state['subpolicies']]
        self.masters = {int(t): QTable.from_state_dict(m) for t, m in state['masters'].items()}
        for master in self.masters.values():
            master.prior = self._master_prior()
        self.replay = {int(t): TransitionRing.from_state_dict(r, self.config.replay_size)
                       for t, r in state['replay'].items()}
        if resume:
            self.cycle = int(state['cycle'])

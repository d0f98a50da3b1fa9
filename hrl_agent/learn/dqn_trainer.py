"""Training loop of the flat multi-task DQN baseline: thesis algorithm 4."""

import pathlib

import numpy as np
import torch

from hrl_agent.learn import checkpoint
from hrl_agent.learn.dqn import DQNAgent
from hrl_agent.learn.graph import TransitionGraph
from hrl_agent.learn.policy import task_ids
from hrl_agent.learn.replay import path_buffer, ReplayBuffer
from hrl_agent.learn.schedules import epsilon
from hrl_agent.learn.tabular import QTable
from hrl_agent.learn.trainer import asked_once, mean_or_none, remove_unlisted, REPLAY_DIR, \
    Trainer
from kitchen_sim.vocabulary import NUM_ACTIONS, OBS_SIZE, OBS_TASK_START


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
        self.novelty = QTable(NUM_ACTIONS, self.config.novelty_value)
        self.goals_seen = set()  # ids of the tasks an episode has solved (explore_until_goal)
        self._replay_files = {'snapshot': None, 'chunks': [], 'saved_added': 0, 'saves': 0}
        self.ways = {}  # imprint_way: task id -> its best stored way from the start (a buffer)
        self.ways_recorded = None  # imprint_way: steps // imprint_every when last recorded

    def _units_done(self):
        return self.episodes

    def _units_total(self):
        return self.config.episodes

    def _num_subpolicies(self):
        return 1

    def _run_unit(self) -> dict:
        """One episode of a uniformly sampled task, one update per step.

        With ``num_envs`` > 1, that many episodes in lockstep (``_run_lockstep``).
        """
        cfg = self.config
        if cfg.num_envs > 1:
            return self._run_lockstep()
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
        at_episode_end = cfg.relabel or q_cfg.return_bound
        episode = []
        episode_taken = {}  # observation bytes -> actions taken from it (avoid_repeats)
        novelty_alone = cfg.explore_until_goal and task.id not in self.goals_seen
        cap = q_cfg.gamma * q_cfg.untried_value \
            if cfg.cap_unsolved and task.id not in self.goals_seen else None
        explore = cfg.novelty_bonus or cfg.table_behaviour or novelty_alone
        if cfg.imprint_way and self.steps // cfg.imprint_every != self.ways_recorded:
            self._record_ways()
        update_period = self._update_period()
        while True:
            eps = epsilon(self.steps, q_cfg.eps_start, q_cfg.eps_end, q_cfg.eps_decay)
            dead_end = False
            if explore and not (eps > 0 and rng.random() < eps):
                action = self._explorer_choice(obs, obs_t, rng, novelty_alone)
            else:
                taken = episode_taken.get(obs.tobytes()) if cfg.avoid_repeats else None
                action = agent.act(obs_t, eps, rng, obs, taken, cap)
                if cfg.frontier_walk:
                    step = self._walk_step(state, task, task.id in self.goals_seen)
                    action = action if step is None else step
                    dead_end = cfg.end_at_dead_end and self.at_dead_end
            if cfg.avoid_repeats:
                episode_taken.setdefault(obs.tobytes(), np.zeros(NUM_ACTIONS, np.bool_))[
                    action] = True
            next_state, reward, terminated = self._env_step(state, action, task)
            if cfg.frontier_walk:
                self._record_move(state, action, next_state)
            _, next_obs, next_obs_t = self._observe(next_state, task.id)
            if cfg.tried_at_step:
                agent.q.mark(obs, action, reward, next_obs)
            if explore:
                self._learn_explorer(obs, action, reward, next_obs, terminated)
            if at_episode_end or explore:
                episode.append((state, action, next_state))
            if not at_episode_end or cfg.store_at_step:
                agent.store(obs, action, reward, next_obs, terminated)
            self.steps += 1
            length += 1
            total += reward
            if self.steps % update_period == 0:
                self._update(cfg.updates_per_step, losses)
                if task.id in self.ways:
                    way = self.ways[task.id]
                    agent.q.fit_margin(way.gather(np.arange(len(way))),
                                       way.action[:len(way)].astype(np.int64), cfg.path_margin)
            if terminated or length >= cfg.env.max_episode_steps or dead_end:
                break
            state, obs, obs_t = next_state, next_obs, next_obs_t
        if explore:
            for state, action, next_state in reversed(episode):
                _, reward, done = self._env_step(state, action, task)
                self._learn_explorer(self._observe(state, task.id)[1], action, reward,
                                     self._observe(next_state, task.id)[1], done)
        if at_episode_end:
            self._store_episode(task, episode)
        if terminated:
            self.goals_seen.add(task.id)
        self._finish_episode(task, terminated)
        return {'episodes': self.episodes, 'steps': self.steps, 'task': task.name,
                'episode_rewards': [total], 'episode_lengths': [length],
                'losses': {'q': mean_or_none(losses)}, 'epsilons': {'q': eps},
                'subpolicy_usage': [length],
                'success_rate': {t.name: self.tracker.success_rate(t.id) for t in tasks},
                'threshold_reached': self.tracker.reached}

    def _frontier_learner(self):
        return self.agent.q

    def _finish_ways(self) -> dict:
        """``near_cells_once_met``'s finishing pass, once every task has met the threshold.

        Every training task's way is recorded again (``_record_ways``), shortened now with
        near-cell guesses (the last lengths forgotten), then large-margin steps on all the
        ways, round after round, until each leads (at most ``settle_max_updates`` rounds);
        greedy episodes are checked again after it, its steps counted as the run's.
        """
        cfg = self.config
        self.shortened.clear()
        self._record_ways()
        margins = [(way.gather(np.arange(len(way))), way.action[:len(way)].astype(np.int64))
                   for way in self.ways.values()]
        rounds = 0
        while margins and rounds < cfg.settle_max_updates:
            behind = [self.agent.q.fit_margin(batch, wanted, cfg.path_margin)
                      for batch, wanted in margins]  # a step on every way, each round
            if not any(behind):
                break  # every way leads by the margin
            rounds += 1
        ways = [(self.world.recipes.task(task_id), way) for task_id, way in self.ways.items()]
        return {'episodes': self.episodes, 'steps': self.steps,
                **self._after_finishing_pass(ways, rounds),
                'success_rate': {t.name: self.tracker.success_rate(t.id)
                                 for t in self.train_tasks},
                'threshold_reached': self.tracker.reached}

    def _record_ways(self):
        """``imprint_way``: each training task's best way from the start the buffer holds.

        With ``shorten_ways`` it is first shortened in the world (``_shorter_way``) and the
        shorter way stored as an episode.
        """
        graph = TransitionGraph(self.config.q.gamma)
        buffer = self.agent.buffer
        rows = buffer.recent(len(buffer))
        graph.add_rows(rows)
        self.ways = {}
        start = self.world.initial_state()
        for task in self.train_tasks:
            way = graph.best_way(self._observe(start, task.id)[1])
            if way is None:
                continue
            shorter = self._shorter_way(task, start, way, lambda: self._rows_of(rows, task),
                                        lambda: rows) if self.config.shorten_ways else None
            if shorter is not None:
                states, way = shorter
                self._store_episode(task, list(zip(states, way, states[1:])))
            steps, state = [], start
            for action in way:
                steps.append((self._observe(state, task.id)[1], 0, action))
                state = self.world.step(state, action)[0]
            self.ways[task.id] = path_buffer(steps)
        self.ways_recorded = self.steps // self.config.imprint_every

    @staticmethod
    def _rows_of(rows: dict, task) -> dict:
        """The rows of a buffer's ``recent`` whose observations are ``task``'s."""
        mine = task_ids(rows['obs']) == task.id
        return {name: column[mine] for name, column in rows.items()}

    def _update_period(self) -> int:
        """Steps between update rounds: ``new_task_update_every`` in a lifelong stage."""
        cfg = self.config
        return cfg.new_task_update_every if self.new_task is not None and \
            cfg.new_task_update_every else cfg.update_every

    def _update(self, count: int, losses: list):
        """``count`` minibatch updates; their losses appended to ``losses``."""
        for _ in range(count):
            loss = self.agent.update(self.rng)
            if loss is not None:
                losses.append(loss)

    def _run_lockstep(self) -> dict:
        """``num_envs`` episodes stepped as one batch (fewer if the budget has fewer left).

        Each environment draws its task, then its start, in order. Every step acts for all
        live environments with one forward pass (``DQNAgent.act_rows``, epsilon at the
        step counter before the step), steps each in order, runs the updates the step
        counter passed (``update_every``), then stores and records the episodes that ended,
        in order. A unit is where stops and checkpoints happen, as for one episode.
        """
        cfg = self.config
        q_cfg = cfg.q
        rng = self.rng
        agent = self.agent
        tasks = self.train_tasks
        at_episode_end = cfg.relabel or q_cfg.return_bound
        envs = []
        for _ in range(min(cfg.num_envs, self._units_total() - self._units_done())):
            task = tasks[int(rng.integers(len(tasks)))]
            envs.append(_Episode(task, self._start_state()))
            envs[-1].obs = self._observe(envs[-1].state, task.id)[1]
        live = envs
        finished = []
        losses = []
        no_exclusion = np.zeros(NUM_ACTIONS, np.bool_)
        while live:
            eps = epsilon(self.steps, q_cfg.eps_start, q_cfg.eps_end, q_cfg.eps_decay)
            exclude = np.stack([env.taken.get(env.obs.tobytes(), no_exclusion)
                                for env in live]) if cfg.avoid_repeats else None
            actions = agent.act_rows(np.stack([env.obs for env in live]), eps, rng, exclude)
            before = self.steps
            for env, action in zip(live, actions.tolist()):
                if cfg.avoid_repeats:
                    env.taken.setdefault(env.obs.tobytes(), np.zeros(NUM_ACTIONS, np.bool_))[
                        action] = True
                next_state, reward, env.terminated = self._env_step(env.state, action, env.task)
                next_obs = self._observe(next_state, env.task.id)[1]
                if cfg.tried_at_step:
                    agent.q.mark(env.obs, action, reward, next_obs)
                if at_episode_end:
                    env.steps.append((env.state, action, next_state))
                if not at_episode_end or cfg.store_at_step:
                    agent.store(env.obs, action, reward, next_obs, env.terminated)
                self.steps += 1
                env.length += 1
                env.total += reward
                env.state, env.obs = next_state, next_obs
            every = self._update_period()
            self._update(cfg.updates_per_step * (self.steps // every - before // every), losses)
            ended = [env for env in live
                     if env.terminated or env.length >= cfg.env.max_episode_steps]
            for env in ended:
                if at_episode_end:
                    self._store_episode(env.task, env.steps)
                if env.terminated:
                    self.goals_seen.add(env.task.id)
                self._finish_episode(env.task, env.terminated)
            finished += ended
            live = [env for env in live if env not in ended]
        return {'episodes': self.episodes, 'steps': self.steps, 'task': envs[0].task.name,
                'episode_tasks': [env.task.name for env in finished],
                'episode_rewards': [env.total for env in finished],
                'episode_lengths': [env.length for env in finished],
                'losses': {'q': mean_or_none(losses)}, 'epsilons': {'q': eps},
                'subpolicy_usage': [sum(env.length for env in finished)],
                'success_rate': {t.name: self.tracker.success_rate(t.id) for t in tasks},
                'threshold_reached': self.tracker.reached}

    def _explorer_key(self, obs) -> bytes:
        """The explorer's key of an observation.

        Novelty drops the task bits (novelty is the world's); the behaviour table keeps the
        whole observation (its values are the task's).
        """
        return obs.tobytes() if self.config.table_behaviour else obs[:OBS_TASK_START].tobytes()

    def _learn_explorer(self, obs, action, reward, next_obs, done):
        cfg = self.config
        key, next_key = self._explorer_key(obs), self._explorer_key(next_obs)
        if cfg.table_behaviour:  # the optimistic table of the task: its real rewards
            target = reward if done else reward + cfg.novelty_gamma * \
                self.novelty.max_value(next_key)
        else:  # novelty: reward 0, never terminal
            target = cfg.novelty_gamma * self.novelty.max_value(next_key)
        self.novelty.update(key, action, target, 1.0)

    def _explorer_choice(self, obs, obs_t, rng, novelty_alone=False) -> int:
        """The behaviour table's greedy action, or the network's plus the novelty values.

        With ``novelty_alone`` the novelty values' greedy action. Ties are broken at random.
        """
        if self.config.table_behaviour or novelty_alone:
            return self.novelty.choose(self._explorer_key(obs), rng)
        learner = self.agent.q
        values = learner.values_one(obs_t).numpy().reshape(-1).astype(np.float64)
        if learner.config.count_optimism:  # untried outputs were never trained: not trusted
            values[learner.untried(obs[None])[0]] = learner.config.untried_value
        row = self.novelty.index.get(self._explorer_key(obs))
        values += self.config.novelty_value if row is None else self.novelty.rows[row]
        best = np.flatnonzero(values == values.max())
        return int(best[0]) if len(best) == 1 else int(best[rng.integers(len(best))])

    def _store_episode(self, task, episode):
        """Store an episode's transitions for its task and, relabelled, every other task.

        With ``return_bound`` each transition carries ``episode_bounds``'s lower bound.
        """
        cfg = self.config
        gamma = np.float32(cfg.q.gamma)
        for other in (self.train_tasks if cfg.relabel else [task]):
            rows = []
            for state, action, next_state in episode:
                if other.holds(state & self._fact_mask):
                    break  # that task's episode ended before this step
                next_state, reward, done = self._env_step(state, action, other)
                rows.append((state, action, reward, next_state, done))
                if done:
                    break
            bounds = episode_bounds(rows, float(gamma)) if cfg.q.return_bound \
                else [-np.inf] * len(rows)
            for (state, action, reward, next_state, done), bound in zip(rows, bounds):
                self.agent.store(self._observe(state, other.id)[1], action, reward,
                                 self._observe(next_state, other.id)[1], done, bound)

    def status(self) -> dict:
        """``Trainer.status`` plus K = 1."""
        status = super().status()
        status.update(num_subpolicies=1, buffer_size=len(self.agent.buffer))
        return status

    def _can_act(self, task_id):
        return True

    def greedy_act(self):
        """The current greedy policy as ``act(obs, step) -> (0, a)``.

        Its answers are kept per observation (a greedy episode that loops asks again and
        again): ask for a new one after the network or its count tables change.
        """
        learner = self.agent.q
        return asked_once(lambda obs: (0, learner.greedy(torch.from_numpy(obs).unsqueeze(0))))

    def _payload(self, inline_replay=True) -> dict:
        state = self._common_state()
        state['q'] = self.agent.q.state_dict()
        cfg = self.config
        if cfg.novelty_bonus or cfg.table_behaviour or cfg.explore_until_goal:
            state['novelty'] = self.novelty.state_dict()
        if cfg.explore_until_goal or cfg.cap_unsolved or cfg.frontier_walk:
            state['goals_seen'] = sorted(self.goals_seen)
        if cfg.imprint_way:
            state['ways'] = {str(t): way.state_dict() for t, way in self.ways.items()}
            state['ways_recorded'] = -1 if self.ways_recorded is None else self.ways_recorded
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
        remove_unlisted(folder, {files['snapshot'], *files['chunks']})
        return path

    def _restore_agent(self, state, path, resume):
        where = f'checkpoint {path}'
        checkpoint.require(state, 'q', where=where)
        self.agent.q.load_state_dict(state['q'])
        if 'novelty' in state:
            self.novelty = QTable.from_state_dict(state['novelty'])
        if resume and self.config.imprint_way and 'ways' in state:
            self.ways = {}
            for task, way_state in state['ways'].items():
                way = self.ways[int(task)] = ReplayBuffer(int(way_state['capacity']), OBS_SIZE)
                way.load_state_dict(way_state)
            recorded = int(state['ways_recorded'])
            self.ways_recorded = None if recorded < 0 else recorded
        self._load_buffer(state, path, resume)
        self.agent.index_buffer()
        if 'goals_seen' in state:
            self.goals_seen = {int(t) for t in state['goals_seen']}
        elif self.config.cap_unsolved:  # an older checkpoint: the goals its buffer reached
            buffer = self.agent.buffer
            reached = buffer.terminated[:len(buffer)]
            self.goals_seen = set(task_ids(buffer.obs[:len(buffer)][reached]).tolist())
        else:
            self.goals_seen = set()

    def _load_buffer(self, state, path, resume):
        """The checkpoint's replay buffer, inline or from its replay files."""
        where = f'checkpoint {path}'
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


class _Episode:
    """One environment's running episode in ``DQNTrainer._run_lockstep``."""

    def __init__(self, task, state: int):
        self.task = task
        self.state = state
        self.obs = None  # uint8 observation of ``state``
        self.steps = []  # (state, action, next state), stored when the episode ends
        self.taken = {}  # observation bytes -> actions taken from it (avoid_repeats)
        self.total = 0.0
        self.length = 0
        self.terminated = False


def episode_bounds(rows, gamma: float, max_sweeps: int = 100) -> list:
    """The best return from each row's (state, action) through the episode's own transitions.

    ``rows`` are (state, action, reward, next state, done). A state visited twice joins the
    two visits, so a loop the episode wandered through is cut out: the value is that of the
    shortest way to the goal the episode's transitions contain (-inf for rows from which
    they contain none). In a deterministic world that way exists, so the value is a lower
    bound of Q(state, action). Backward sweeps until nothing changes (a loop never raises a
    value: its rewards are at most 0 and every step discounts).
    """
    value = {}
    bounds = [-np.inf] * len(rows)
    for _ in range(max_sweeps):
        changed = False
        for i in range(len(rows) - 1, -1, -1):
            state, _, reward, next_state, done = rows[i]
            q = reward if done else reward + gamma * value.get(next_state, -np.inf)
            if q > bounds[i]:
                bounds[i] = q
            if q > value.get(state, -np.inf):
                value[state] = q
                changed = True
        if not changed:
            break
    return bounds

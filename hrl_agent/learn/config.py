"""Hyperparameters: one frozen dataclass per component, loaded from YAML.

YAML keys equal the field names; nested components are nested mappings. Numbers are cast by
the field's type (PyYAML reads ``1e6`` as a string), so ``buffer_size: 1e6`` is the integer
1000000 and ``learning_rate: 1e-2`` the float 0.01. Unknown keys and bad values raise a
``ValueError`` that names the key.
"""

import dataclasses
import math
import typing

from kitchen_sim import paths
from kitchen_sim.yaml_files import read_yaml

ENCODINGS = ('raw', 'one_hot_xy', 'one_hot_cell')  # QLearnerConfig.input_encoding


def _require(condition, name, value, expected):
    if not condition:
        raise ValueError(f'{name} must be {expected}, got {value!r}')


def _require_walk_switches(config):
    """The switches built on ``frontier_walk``, alike in both agents' configs."""
    _require(not config.goal_walk or config.frontier_walk, 'goal_walk', config.goal_walk,
             'false without frontier_walk (it walks the moves that one records)')
    _require(not config.goal_from_known_moves or config.goal_walk, 'goal_from_known_moves',
             config.goal_from_known_moves, 'false without goal_walk (it takes that walk)')
    _require(not config.end_at_dead_end or config.frontier_walk, 'end_at_dead_end',
             config.end_at_dead_end, 'false without frontier_walk (it reads that walk)')
    _require(config.lost_goals_after >= 0 and (
        not config.lost_goals_after or config.end_at_dead_end), 'lost_goals_after',
        config.lost_goals_after, '>= 0, and 0 without end_at_dead_end (it ends the episodes '
        'that reach such a state)')
    _require(not config.lost_goals_last or config.lost_goals_after, 'lost_goals_last',
             config.lost_goals_last, 'false without lost_goals_after (it orders those states)')


@dataclasses.dataclass(frozen=True)
class QLearnerConfig:
    """One Q-network trained by Q-learning from a replay buffer."""

    hidden_sizes: tuple = (1000, 500)
    """Widths of the hidden ReLU layers of the MLP (thesis: 2 layers, 1000/500)."""
    learning_rate: float = 2.5e-4
    """Adam step size alpha."""
    gamma: float = 0.9
    """Discount rate of the TD target."""
    batch_size: int = 32
    """Transitions per minibatch update."""
    target_update: int = 1000
    """Copy the online weights into the target network every this many updates."""
    buffer_size: int = 100000
    """Capacity of each replay buffer this learner samples from."""
    eps_start: float = 1.0
    """Exploration rate at step 0 (eq. 2.16)."""
    eps_end: float = 0.1
    """Exploration rate the schedule tends to."""
    eps_decay: float = 5e5
    """Decay constant eta of eq. 2.16, in environment steps."""
    learning_starts: int = 32
    """Updates are skipped while the sampled buffer holds fewer transitions (not in the thesis;
    at least the batch size)."""
    loss: str = 'mse'
    """TD loss: 'mse' (eq. 2.19, the thesis's) or 'huber' (smooth L1, delta 1)."""
    optimizer: str = 'adam'
    """Optimiser: only 'adam' (the thesis names none; Adam is the DQN default)."""
    double_q: bool = False
    """Double Q-learning: the online network picks the next action, the target values it."""
    count_optimism: bool = False
    """Directed exploration: an (observation, action) never tried (exact counts; the
    observation is discrete) is worth ``untried_value`` when acting and in the TD target's
    max, whatever the network says, so the greedy policy tries what it has not tried."""
    untried_value: float = 1.0
    """The value of an untried (observation, action) under ``count_optimism``."""
    known_return_share: float = 0.0
    """Share of each minibatch drawn from transitions whose return is known (their episode
    reached its goal), so that the few successful episodes are fitted early."""
    return_bound: bool = False
    """The TD target is at least the best return the transition's own episode shows from it
    (loops the episode wandered through cut out; a lower bound of Q in a deterministic
    world): the goal's reward reaches the whole episode at once, the neural backward sweep."""
    graph_bound: bool = False
    """With ``return_bound``: the bound is the best return through every transition the
    buffer has stored (``TransitionGraph``: the known graph's shortest way to the goal), not
    only through the transition's own episode, and it rises as later episodes find ways."""
    input_encoding: str = 'raw'
    """Network input: 'raw' (the 29 numbers), 'one_hot_xy' (x and y each one-hot over the
    20 columns / rows, flags and task bits as they are) or 'one_hot_cell' (one one-hot over
    the 400 cells): a one-hot position gives each cell its own first-layer weights."""
    sparse_first_layer: bool = False
    """With 'one_hot_cell', the first layer takes each row's weight column of its cell and
    multiplies only the other inputs, never the 400-wide one-hot: the same values up to float
    rounding, in less time, but the rounding sends a run down another path, so off keeps the
    measured runs as they were."""
    output_bias: float = None
    """If set, the output layer's biases start at this value (optimistic initialisation of
    every Q, the network's Q0); unset keeps the layer's random range."""
    mask_untried: bool = False
    """The greedy policy (evaluation, the ROS-free ``greedy``) takes no action never tried
    at an observation where some were tried: those outputs were never trained, so their
    arg-max means nothing (an exact table of tried pairs, kept with the learner)."""
    mask_self_loops: bool = False
    """Acting, evaluation and the TD target's max never take an action seen to leave the
    observation unchanged at a negative reward (a bump or an inadequate action): in a
    deterministic world such an action is never optimal, as r + gamma V(s) < V(s) whenever
    V(s) > r / (1 - gamma). An exact table over the discrete observation, kept with the
    learner."""
    mask_foreign_cells: bool = False
    """With ``mask_self_loops``, a costly no-op also generalises over the robot's cell: an
    action that has changed something at some cell, and at this cell has been a costly no-op
    and never changed anything, counts as a known no-op at this cell in every observation
    (appliances stand next to some cells only, and walls do not move). Learned from the
    learner's own steps (per cell and action: worked here, failed here), not from the rules;
    an action never seen to work anywhere stays untried everywhere, so a rare first success
    is still found. Where the rule is wrong it only hides a second cell an action works
    from; the cell it was seen to work at keeps it."""
    moves_by_cell: bool = False
    """With ``mask_foreign_cells``, a move seen at a cell (worked or bumped) counts as tried
    there in every observation, whatever the facts: in this world a move reads the cell
    alone. The frontier walk then walks those moves in states it never visited
    (``KnownMoves.predict_moves``), so a new combination of facts is explored where its
    other actions are left to try, not cell by cell."""
    unique_replay: bool = False
    """(DQN) the buffer keeps each distinct (observation, action) once: the world is
    deterministic, so a repeat is the same transition; every tried pair is then sampled
    equally often, a rare bump as often as the common moves (a table's sweep does the same)."""

    def __post_init__(self):
        _require(len(self.hidden_sizes) >= 1 and all(h >= 1 for h in self.hidden_sizes),
                 'hidden_sizes', self.hidden_sizes, 'one or more positive widths')
        _require(0 < self.learning_rate < 1, 'learning_rate', self.learning_rate, 'in (0, 1)')
        _require(0 <= self.gamma <= 1, 'gamma', self.gamma, 'in [0, 1]')
        _require(self.batch_size >= 1, 'batch_size', self.batch_size, '>= 1')
        _require(self.target_update >= 1, 'target_update', self.target_update, '>= 1')
        _require(self.buffer_size >= self.batch_size, 'buffer_size', self.buffer_size,
                 '>= batch_size')
        _require(0 <= self.eps_end <= self.eps_start <= 1, 'eps_start', self.eps_start,
                 'with 0 <= eps_end <= eps_start <= 1')
        _require(self.eps_decay > 0, 'eps_decay', self.eps_decay, '> 0')
        _require(self.learning_starts >= self.batch_size, 'learning_starts',
                 self.learning_starts, '>= batch_size')
        _require(self.loss in ('mse', 'huber'), 'loss', self.loss, "'mse' or 'huber'")
        _require(self.optimizer == 'adam', 'optimizer', self.optimizer, "'adam'")
        _require(self.input_encoding in ENCODINGS, 'input_encoding', self.input_encoding,
                 f'one of {ENCODINGS}')
        _require(self.output_bias is None or math.isfinite(self.output_bias), 'output_bias',
                 self.output_bias, 'finite or unset')
        _require(self.return_bound or not self.graph_bound, 'graph_bound', self.graph_bound,
                 'false without return_bound (the graph raises the return bound)')
        _require(self.mask_self_loops or not self.mask_foreign_cells, 'mask_foreign_cells',
                 self.mask_foreign_cells, 'false without mask_self_loops (it widens that mask)')
        _require(self.mask_foreign_cells or not self.moves_by_cell, 'moves_by_cell',
                 self.moves_by_cell, 'false without mask_foreign_cells (it reads its cells)')

    @property
    def replay_graph_gamma(self) -> float | None:
        """The discount of the ``TransitionGraph`` the learner's buffers keep, or None."""
        return self.gamma if self.graph_bound else None


NAMES = typing.Tuple[str, ...]  # a list of strings in YAML (may be empty)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The world the agent trains in."""

    layout: str = 'compact_kitchen'
    """Layout name in config/layouts or a path."""
    random_start: bool = False
    """Start each episode on a uniformly drawn kitchen floor cell instead of the layout's."""
    max_episode_steps: int = 1000
    """Episodes are truncated (not terminal) after this many steps."""
    extra_tasks: NAMES = ()
    """Task files (names in config/tasks or paths) added to the recipes' tasks: new chores."""

    def __post_init__(self):
        _require(self.max_episode_steps >= 1, 'max_episode_steps', self.max_episode_steps,
                 '>= 1')


@dataclasses.dataclass(frozen=True)
class CheckpointConfig:
    """When a run with an output folder writes its checkpoint."""

    save_every: int = 1
    """Save after every this many cycles (HRL) or episodes (DQN)."""
    full_replay_every: int = 200
    """DQN: write a full replay snapshot every this many saves; between them only the new
    transitions are appended as a chunk."""

    def __post_init__(self):
        _require(self.save_every >= 1, 'save_every', self.save_every, '>= 1')
        _require(self.full_replay_every >= 1, 'full_replay_every', self.full_replay_every,
                 '>= 1')


@dataclasses.dataclass(frozen=True)
class HRLConfig:
    """The hierarchical agent of thesis section 3.2 (algorithms 2 and 3, table B.1)."""

    agent: str = 'hrl'
    """Agent kind; must be 'hrl'."""
    cycles: int = 10000
    """C: number of training cycles."""
    collect_steps: int = 2000
    """N: environment steps collected per cycle."""
    remind_every: int = 10
    """R: algorithm 3 runs the remind block in cycles c with c mod R == 0."""
    success_threshold: float = 0.75
    """rho: fraction of the last 100 training episodes a task must solve."""
    master_updates: int = 500
    """I_theta: master updates per cycle."""
    subpolicy_updates: int = 500
    """I_phi: sub-policy updates per cycle (and per old task in a remind block)."""
    num_subpolicies: int = 3
    """K: number of sub-policies (not in table B.1; section 4.1.1 says three)."""
    new_task_subpolicy_eps_decay: float = 5e5
    """eps_decay(phi) of algorithm 3 (new task); subpolicy.eps_decay is algorithm 2's."""
    reset_master_each_cycle: bool = True
    """Re-initialise the master at the start of every cycle (algorithms 2 and 3)."""
    master_eps_since_reset: bool = True
    """Master epsilon counts steps since the master's last reset (else since training began)."""
    subpolicy_batch_by_k: bool = False
    """Sample sub-policy k's minibatch only from transitions collected under k."""
    remind_shared_batch: bool = False
    """Remind block: update all K sub-policies on one shared minibatch per iteration."""
    remind_target: str = 'td'
    """What a remind update fits at an old task's buffered steps: 'td', the Q-learning target
    (algorithm 3), or 'snapshot', every action's value of a frozen copy of the sub-policy
    taken when the lifelong stage began (from its init checkpoint): the old tasks' values are
    pulled back to what they were, not to targets that move with the network."""
    reset_old_masters: bool = False
    """Algorithm 3: re-initialise the old tasks' masters when the stage starts from its init
    checkpoint. A new task's stage never trains them while the sub-policies they choose
    among change, so a kept master's learnt correction goes stale; under master_init
    'subpolicies' (required) a re-initialised master ranks the sub-policies by their
    current values and so follows them."""
    remind_masters: bool = False
    """Algorithm 3: every remind iteration on an old task (in the block and after each step)
    also updates that task's master on its master buffer, against the sub-policies as they
    are now, so its correction follows them. Its minibatches are drawn from a generator of
    their own: the sub-policies' training is the same, step for step, as without."""
    remind_paths: bool = False
    """Algorithm 3: when the stage starts from its init checkpoint, each old task's greedy
    episode from the fixed start is recorded, if it solves the task; every remind iteration
    on that task (in the block and after each step) is then followed by one large-margin
    step on that path (``QLearner.fit_margin``): at each of its steps the acting
    sub-policy's value of the action taken must lead its other allowed actions' by
    ``path_margin``, and the task's master's value of that sub-policy its other choices'.
    The new task's updates then cannot flip the few choices the old greedy episode hangs on,
    which a remind by TD targets does not guard."""
    path_margin: float = 1.0
    """The lead ``remind_paths`` asks for (in reward units)."""
    path_margin_weight: float = 1.0
    """Every large-margin step's gradient is multiplied by this (1: the loss averaged over
    the way's steps, as before the switch). Adam scales every step by the TD updates'
    larger gradients, so at 1 the margin steps move the networks little."""
    path_source: str = 'greedy'
    """Which episode ``remind_paths`` records for an old task: 'greedy' (its greedy episode,
    if it solves the task) or 'best_stored' (the best way to the goal through the
    transitions the task's sub-policy buffer holds, ``TransitionGraph.best_way``, where it is
    shorter than the greedy episode or that does not solve the task; each step's sub-policy
    the one whose values rank its action best). The buffers, relabelled from later tasks'
    episodes, often hold shorter ways than the greedy episode, and ways for tasks never
    greedy-solved."""
    imprint_new_way: bool = False
    """Algorithm 3: at the start of every cycle the new task's best stored way from the fixed
    start (as ``path_source: best_stored`` finds it) is recorded, and every collected step's
    updates are followed by a large-margin step on it (``path_margin``), so the new task's
    greedy policy takes the best way its buffer holds instead of looping on near-tied
    values."""
    imprint_cycle_way: bool = False
    """``imprint_new_way`` in both algorithms: every cycle's task (algorithm 2's drawn task,
    algorithm 3's new task) gets its best stored way recorded and imprinted."""
    guard_stage_ways: bool = False
    """Algorithm 2 with ``imprint_cycle_way``: every cycle also records the best stored way
    of each other task of the stage that has a master (shortened alike) and follows every
    collected step's updates with a large-margin step on each, so that a task keeps its
    greedy way while the other tasks' cycles train the shared sub-policies."""
    imprint_on_success: bool = False
    """With ``imprint_new_way`` or ``imprint_cycle_way``: a cycle that began with no way of
    its task to imprint records one as soon as an episode reaching the goal is stored, not
    at the next cycle's start (a stage may end before then)."""
    settle_ways: bool = False
    """At every cycle's end, large-margin steps on every way the cycle's margin steps keep
    (the imprinted way, the guarded ways, algorithm 3's old-task paths) until each leads by
    ``path_margin`` at every one of its steps, at most ``settle_max_updates`` rounds. One
    margin step per collected step is a small push beside the TD updates (its gradient is
    averaged over the way's steps, Adam scales by the TD gradients'), so a walked way can
    stay ungreedy for thousands of steps and an old task's way can flip within a cycle; the
    greedy checks and evaluations, which come between cycles, then see the settled ways.
    No environment steps."""
    settle_max_updates: int = 500
    """The most rounds of ``settle_ways`` per cycle (a round: one margin step on each way
    still behind somewhere)."""
    finish_settle_max_updates: int = 0
    """The most rounds of the finishing pass's settling (``near_cells_once_met`` with
    ``settle_ways``); 0: ``settle_max_updates``. The pass comes once per stage, after
    every TD update of the stage has set Adam's scale, so a master's margin step there moves
    its outputs by thousandths and a way can need thousands of rounds to lead; the greedy
    episodes that evaluate the stage come after it."""
    shorten_ways: bool = False
    """Before a best stored way from the fixed start is recorded (``imprint_new_way``,
    ``imprint_cycle_way``, ``path_source: best_stored``), edits of it are tried in the world
    (``shortcuts.WayShortener``: its fact steps re-routed along the shortest moves its
    buffer shows, dropped or moved), every step counted as the run's; the shortest way that
    reached the goal is stored as an episode and so becomes the best stored way. A task's way
    is shortened again only once a way shorter than its last result is stored."""
    shorten_pairs: bool = False
    """With ``shorten_ways``: the edits also move two consecutive fact steps as one (open a
    door and take what is behind it), which one step moved at a time cannot reach."""
    shorten_all_tasks: bool = False
    """With ``shorten_ways``: the shortener's moves and the cells its actions work from are
    read from every task's stored transitions, not the task's own only (the world is the
    same for all tasks; a new task's few episodes may not show the shortest route); the
    goal's flags still come from the task's own."""
    shorten_near_cells: bool = False
    """With ``shorten_ways``: an edit may also take a fact step from a cell one known move
    from those its action was seen working at (``shortcuts.StoredModel.near_cells``: an
    appliance usually has more than one side, and a way found by exploring seldom shows
    the nearest). A guess that does nothing in the world is refuted, and the step taken
    from the nearest cell the action was seen working at, unless it does nothing there
    either (then the facts were the reason); refuted guesses are kept across shortenings,
    in checkpoints and into later stages."""
    near_cells_once_met: bool = False
    """With ``shorten_near_cells``: its guesses are made only once every task of the run has
    met the threshold (before, the shortener is as without them, so the search for goals
    keeps its steps). Then, at the next cycle boundary, one finishing pass
    (``HRLTrainer._finish_ways``): every kept way shortened again with the guesses, then
    settled; a run stopped at the threshold waits for it and checks greedy episodes again
    after it."""
    shorten_budget: int = 2000
    """The most environment steps one shortening of a task's way may take; one cut by it
    while it still found shorter ways is taken up again at the next recording."""
    cap_unsolved: bool = False
    """Until a task's buffers hold a transition reaching its goal, collection on it ranks
    every tried action (sub-policies and master) at no more than ``subpolicy.gamma x
    subpolicy.untried_value``: while no goal is known the best a tried step can lead to is
    an untried one, so an untried action always comes first. Without the cap, values the
    shared networks fitted on other tasks' observations (those differ in the task bits only)
    outrank the new task's untried actions and it is not explored. Greedy evaluation is not
    affected."""
    polish_deviation: float = 0.0
    """Polishing, once every task of the run has met the threshold: untried actions act at
    the higher of the network's value and ``untried_value`` (master and sub-policies, not
    ``untried_value`` alone), and with this probability the acting sub-policy takes an
    untried action (drawn uniformly; none ``avoid_repeats`` excludes while another is left)
    instead of its choice. The greedy episode is the best way the buffers hold; a deviation from it
    reaches states the networks' values, no longer overruled by the optimism, lead on from,
    so shorter ways get found and stored. 0: off (its draws come from a generator of their
    own, kept in checkpoints)."""
    finish_episode: bool = False
    """Let the episode running after N steps finish before the cycle ends (else it is cut)."""
    master_init: str = 'random'
    """What a (re-)initialised master holds: 'random' (fresh random weights, the thesis) or
    'subpolicies': its output is the best acting value of each sub-policy (``acting_values``:
    untried actions at their ``untried_value``) plus its network, whose output layer starts
    at zero, so a fresh master hands over to the sub-policy that knows the way from there
    and learns only the correction (the neural form of ``TableHRLConfig.master_init``)."""
    avoid_repeats: bool = False
    """Collection never takes an action twice from one observation in one episode while
    that observation has an action not yet taken in it: in a deterministic world a repeat
    is a loop, which a fitted value cannot tell from progress (greedy evaluation is not
    affected)."""
    frontier_walk: bool = False
    """While no stored transition has reached the collected task's goal, where its
    observation has no action left that is untried and not a known no-op, the acting
    sub-policy takes the first step of a shortest way, along the transitions the run has
    taken (exact: the world is deterministic), to the nearest observation that has one
    (ties at random). Until a goal is known every tried action's value is an estimate of the
    way to the nearest untried one, which an optimistic table's sweep makes exact and a
    fitted network blurs: this walks that way instead of the blur."""
    cycle_unmet_tasks: bool = False
    """A joint stage (algorithm 2) draws each cycle's task among the tasks whose last 100
    episodes are below the threshold (among all once each meets it): a task already met
    does not take half the cycles from one still exploring. Its record waits meanwhile, and
    its ways are kept by the imprint and the guard, not by its own cycles."""
    goal_walk: bool = False
    """Once a stored transition has reached the collected task's goal, the acting sub-policy
    takes the first step of a shortest way to it along the transitions the run has taken
    (those of ``frontier_walk``, and the steps ``shorten_ways`` tried), where one is known:
    training episodes go the known way, whose steps the buffers and the margin steps of the
    imprinted way fit, instead of leaving it for untried actions the networks value above
    a way they have not fitted yet. Greedy evaluation is the networks' alone."""
    goal_from_known_moves: bool = False
    """The walks count a task's goal as known once any step the run has taken (for any
    task, in this stage or, through the checkpoint, an earlier one) reached a state where
    the goal holds, not only once a transition stored for the task did: while the task has
    no success of its own, collection takes the goal walk's step where a known way leads
    from the state to such a state, and the frontier walk's elsewhere. The world is one and
    the goal is the task's rule, so a new task whose goal earlier exploration passed
    through is walked there in its first episode (needs ``goal_walk``)."""
    end_at_dead_end: bool = False
    """While the collected task's goal is unknown, an episode ends (cut, counted a failure)
    at a state with no action left to try from which no known move leads to one: every
    state the known moves reach from it has had every action tried (the counts' view), so
    the world being deterministic, the rest of the episode would walk what is known (needs
    ``frontier_walk``)."""
    lost_goals_after: int = 0
    """Above 0: a state where a fact the collected task's goal needs false is true, and that
    fact has held in at least this many distinct known states without any known step turning
    it false (permanent, as far as the run knows: an item taken is not put back), counts as
    having nothing left to try; the frontier walk never heads there, and an episode that
    lands there ends (needs ``end_at_dead_end``). The goal's facts are the task's rule, as
    for the goal walk."""
    lost_goals_last: bool = False
    """The lost states of ``lost_goals_after`` are explored last instead of never: once no
    known way from the start leads to a state with something left to try that holds no
    lost fact, the task's lost states count like any other (until another fact counts as
    lost), so a fact wrongly taken for permanent delays the search instead of ending it
    (needs ``lost_goals_after``)."""
    lost_goals_grace: int = 0
    """Above 0: each episode may take this many steps in the lost states of
    ``lost_goals_after`` before they count as having nothing left to try: until then they
    count like any other, so a fact wrongly taken for permanent is explored a little further
    every episode, while a true dead end costs at most this many steps of an episode (needs
    ``lost_goals_after``)."""
    shared_counts: bool = False
    """The sub-policies share one table of tried actions and of costly no-ops: an action is
    untried at an observation until some sub-policy has tried it (with ``count_optimism``,
    exploration covers the world's (observation, action) pairs once, not once per k)."""
    subpolicy_updates_per_step: int = 0
    """Updates of every sub-policy after every collected step (each on its own minibatch of
    the task's buffer; its own steps only with ``subpolicy_batch_by_k``), beside the I_phi
    block at the cycle's start (0: the block only, as in algorithm 2)."""
    master_updates_per_step: int = 0
    """Updates of the cycle's master after every collected step, beside the I_theta block."""
    remind_updates_per_step: int = 0
    """Algorithm 3: remind iterations after every collected step, beside the remind block,
    each on one old task drawn uniformly (every sub-policy on its own minibatch of that
    task's buffer). Per-step updates on the new task alone would otherwise outnumber the
    block's I_phi per old task by N / I_phi and overwrite what the old tasks need."""
    step_update_every: int = 1
    """Run the per-step updates (master, sub-policies, reminds, imprinted and guarded ways)
    after every this many collected steps instead of every step, counted over the run (a
    function of the step counter, so a resumed run keeps the schedule): the replay ratio
    divided by this, with the updates' proportions kept."""
    new_task_step_update_every: int = 0
    """With a new task (algorithm 3), the per-step updates' period instead of
    ``step_update_every`` (0: the same): there the per-step work grows with the old tasks
    (their reminds and guarded ways), while the new task's search is short."""
    relabel: bool = False
    """Cross-task relabelling: each episode's steps are also stored in the sub-policy buffer
    of every other task of the run, with that task's observation, reward and end computed
    by the rules. Episodes are then stored when they end (as with ``return_bound``)."""
    torch_threads: int = 1
    """torch.set_num_threads for the run (per update worker); 0 leaves torch's default."""
    parallel_updates: bool = True
    """Run the master's and each sub-policy's updates on their own threads (same weights)."""
    fuse_updates: bool = False
    """Without ``parallel_updates``: run the sub-policies' updates of a step as one batched
    pass (``fused.fused_update``; the same weights, bit for bit, at one torch thread)."""
    flush_denormal: bool = True
    """Flush subnormal floats to zero in training (subnormal CPU arithmetic is far slower)."""
    master: QLearnerConfig = QLearnerConfig(
        learning_rate=1e-2, gamma=0.9, target_update=20, buffer_size=2000, eps_decay=450)
    """The master policy theta."""
    subpolicy: QLearnerConfig = QLearnerConfig(
        learning_rate=2.5e-4, gamma=0.9, target_update=1000, buffer_size=100000,
        eps_decay=1e7)
    """Every sub-policy phi_k."""
    env: EnvConfig = EnvConfig()
    """The world."""
    checkpoint: CheckpointConfig = CheckpointConfig()
    """Checkpoint schedule."""

    def __post_init__(self):
        _require(self.agent == 'hrl', 'agent', self.agent, "'hrl'")
        _check_common(self, 'cycles')
        _require(self.collect_steps >= 1, 'collect_steps', self.collect_steps, '>= 1')
        _require(self.remind_every >= 1, 'remind_every', self.remind_every, '>= 1')
        _require(self.master_updates >= 0, 'master_updates', self.master_updates, '>= 0')
        _require(self.subpolicy_updates >= 0, 'subpolicy_updates', self.subpolicy_updates,
                 '>= 0')
        _require(self.num_subpolicies >= 1, 'num_subpolicies', self.num_subpolicies, '>= 1')
        _require(self.new_task_subpolicy_eps_decay > 0, 'new_task_subpolicy_eps_decay',
                 self.new_task_subpolicy_eps_decay, '> 0')
        _require(self.master_init in ('random', 'subpolicies'), 'master_init',
                 self.master_init, "'random' or 'subpolicies'")
        _require(self.subpolicy_updates_per_step >= 0, 'subpolicy_updates_per_step',
                 self.subpolicy_updates_per_step, '>= 0')
        _require(self.master_updates_per_step >= 0, 'master_updates_per_step',
                 self.master_updates_per_step, '>= 0')
        _require(self.remind_updates_per_step >= 0, 'remind_updates_per_step',
                 self.remind_updates_per_step, '>= 0')
        _require(self.step_update_every >= 1, 'step_update_every', self.step_update_every,
                 '>= 1')
        _require(self.new_task_step_update_every >= 0, 'new_task_step_update_every',
                 self.new_task_step_update_every, '>= 0')
        _require(self.remind_target in ('td', 'snapshot'), 'remind_target', self.remind_target,
                 "'td' or 'snapshot'")
        _require(self.path_margin > 0, 'path_margin', self.path_margin, '> 0')
        _require(self.path_margin_weight > 0, 'path_margin_weight', self.path_margin_weight,
                 '> 0')
        _require(0 <= self.polish_deviation <= 1, 'polish_deviation', self.polish_deviation,
                 'in [0, 1]')
        _require(self.polish_deviation == 0 or self.subpolicy.count_optimism,
                 'polish_deviation', self.polish_deviation,
                 '0 without subpolicy.count_optimism (it deviates to untried actions)')
        _require(not self.cap_unsolved or self.subpolicy.count_optimism, 'cap_unsolved',
                 self.cap_unsolved, 'false without subpolicy.count_optimism (it caps tried '
                 'actions below the untried ones)')
        _require(not self.frontier_walk or (self.subpolicy.count_optimism
                                            and self.shared_counts), 'frontier_walk',
                 self.frontier_walk, 'false without subpolicy.count_optimism and '
                 "shared_counts (it walks to the shared table's untried actions)")
        _require_walk_switches(self)
        _require(self.path_source in ('greedy', 'best_stored'), 'path_source',
                 self.path_source, "'greedy' or 'best_stored'")
        _require(self.shorten_budget >= 1, 'shorten_budget', self.shorten_budget, '>= 1')
        _require(not self.guard_stage_ways or self.imprint_cycle_way, 'guard_stage_ways',
                 self.guard_stage_ways, 'false without imprint_cycle_way (it guards the ways '
                 'that one imprints)')
        _require(not self.settle_ways or self.imprint_new_way or self.imprint_cycle_way
                 or self.remind_paths, 'settle_ways', self.settle_ways,
                 'false without imprint_new_way, imprint_cycle_way or remind_paths (no way '
                 'is kept to settle)')
        _require(self.settle_max_updates >= 1, 'settle_max_updates', self.settle_max_updates,
                 '>= 1')
        _require(self.lost_goals_grace >= 0 and (
            not self.lost_goals_grace or self.lost_goals_after), 'lost_goals_grace',
            self.lost_goals_grace, '>= 0, and 0 without lost_goals_after (it spends steps in '
            'those states)')
        _require(self.finish_settle_max_updates >= 0, 'finish_settle_max_updates',
                 self.finish_settle_max_updates, '>= 0 (0: settle_max_updates)')
        _require(not self.imprint_on_success or self.imprint_new_way or self.imprint_cycle_way,
                 'imprint_on_success', self.imprint_on_success,
                 'false without imprint_new_way or imprint_cycle_way (nothing is imprinted)')
        _require(not self.shorten_ways or self.imprint_new_way or self.imprint_cycle_way or (
            self.remind_paths and self.path_source == 'best_stored'), 'shorten_ways',
            self.shorten_ways, 'false unless a best stored way is recorded (imprint_new_way, '
            "imprint_cycle_way, or remind_paths with path_source 'best_stored')")
        _require(not self.shorten_pairs or self.shorten_ways, 'shorten_pairs',
                 self.shorten_pairs, 'false without shorten_ways (it widens its edits)')
        _require(not self.shorten_all_tasks or self.shorten_ways, 'shorten_all_tasks',
                 self.shorten_all_tasks, 'false without shorten_ways (it widens its model)')
        _require(not self.shorten_near_cells or self.shorten_ways, 'shorten_near_cells',
                 self.shorten_near_cells, 'false without shorten_ways (it widens its model)')
        _require(not self.near_cells_once_met or self.shorten_near_cells,
                 'near_cells_once_met', self.near_cells_once_met,
                 'false without shorten_near_cells (it delays its guesses)')
        _require(self.master_init == 'subpolicies' or not self.reset_old_masters,
                 'reset_old_masters', self.reset_old_masters,
                 "false with master_init 'random' (the old tasks would get random masters)")
        _require(not (self.fuse_updates and self.parallel_updates), 'fuse_updates',
                 self.fuse_updates, 'false with parallel_updates (it fuses the one-thread '
                 "runner's updates)")
        _require(self.master_init == 'random' or not self.parallel_updates, 'parallel_updates',
                 self.parallel_updates, "false with master_init 'subpolicies' (a master's "
                 'update reads the sub-policies)')


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """The adapted Q-learning baseline of thesis section 3.3 (algorithm 4, table B.2)."""

    agent: str = 'dqn'
    """Agent kind; must be 'dqn'."""
    episodes: int = 10000
    """C: number of training episodes (one sampled task each)."""
    success_threshold: float = 0.75
    """rho: fraction of the last 100 training episodes a task must solve."""
    updates_per_step: int = 1
    """Minibatch updates after every environment step (algorithm 4: one); with
    ``update_every`` > 1, after every that many steps."""
    update_every: int = 1
    """Run the ``updates_per_step`` updates after every this many environment steps, counted
    over the run and all environments together: a replay ratio of ``updates_per_step /
    update_every`` updates per step, fractional where ``num_envs`` environments share the
    update cost (a function of the step counter, so a resumed run keeps the schedule)."""
    new_task_update_every: int = 0
    """With a new task (a lifelong stage), the updates' period instead of ``update_every``
    (0: the same); the margin steps on the collected task's way follow the updates."""
    num_envs: int = 1
    """Environments stepped in lockstep as one batch: an episode unit runs this many episodes
    (tasks and starts drawn in order), acting with one forward pass for all live ones per
    step; each episode is stored and counted when it ends. 1: one episode at a time."""
    store_at_step: bool = False
    """With ``return_bound`` or ``relabel``, store each step's transition when it is taken as
    well (its bound not known yet); the episode's end stores it again with its bound, which
    ``unique_replay`` (required) makes a raise of the stored entry's bound. Environments in
    lockstep then learn from each other's steps as they are taken."""
    tried_at_step: bool = False
    """Count an (observation, action) as tried (and a costly no-op as seen) when it is taken,
    not when its transition is stored at the episode's end (``return_bound``, ``relabel``),
    so that environments in lockstep do not all try the same untried action."""
    relabel: bool = False
    """Cross-task relabelling: every transition is also stored for every other task of the
    run, with that task's observation, reward and end computed by the rules. Transitions
    are then stored when their episode ends."""
    novelty_bonus: bool = False
    """Directed exploration: act on the network's values plus a novelty value per (world
    state, action), learnt exactly over the discrete observation with reward 0: every
    untried pair starts at ``novelty_value``, an update per step and a backward sweep per
    episode, so the bonus leads to the nearest untried action. Greedy evaluation (and the
    ROS nodes) use the network alone."""
    table_behaviour: bool = False
    """The behaviour policy is an optimistic table of the task's own values (unseen entries
    at ``novelty_value``, discount ``novelty_gamma``, an update per step and a backward sweep
    per episode); the network learns off-policy from what it collects, and is the policy
    greedy evaluation and the ROS nodes use."""
    explore_until_goal: bool = False
    """Until an episode of the task first reaches its goal, act on the novelty values alone
    (exact, reward-free: every untried (world state, action) at ``novelty_value``, an
    update per step and a backward sweep per episode, so the agent heads for the nearest
    untried action, as an optimistic table does before any reward); from then on the network
    acts. The network learns from every step either way."""
    avoid_repeats: bool = False
    """Acting never takes an action twice from one observation in one episode while that
    observation has another action left (``HRLConfig.avoid_repeats``; with
    ``count_optimism``, whose counts are kept when the episode is stored, a state revisited
    in an episode would otherwise get the same untried action again)."""
    frontier_walk: bool = False
    """While no episode has reached the task's goal, where its observation has no action
    left that is untried and not a known no-op, the agent takes the first step of a shortest
    way, along the transitions the run has taken, to the nearest observation that has one
    (``HRLConfig.frontier_walk``; needs ``tried_at_step``, so that the tables it reads are
    those of the episode so far)."""
    goal_walk: bool = False
    """Once an episode has reached the task's goal, the agent takes the first step of a
    shortest way to it along the transitions the run has taken, where one is known
    (``HRLConfig.goal_walk``; needs ``frontier_walk``, which records them)."""
    goal_from_known_moves: bool = False
    """Until an episode has reached the task's goal, the agent takes the goal walk's step
    where a known way leads to a state, reached by any step the run has taken, where the
    goal holds (``HRLConfig.goal_from_known_moves``; needs ``goal_walk``)."""
    end_at_dead_end: bool = False
    """While the task's goal is unknown, an episode ends at a state from which no known move
    leads to an action left to try (``HRLConfig.end_at_dead_end``; needs ``frontier_walk``)."""
    lost_goals_after: int = 0
    """Above 0, states where the goal needs a permanent fact false count as having nothing
    left to try (``HRLConfig.lost_goals_after``; needs ``end_at_dead_end``)."""
    lost_goals_last: bool = False
    """Those lost states are explored once nothing else is left to try from the start
    (``HRLConfig.lost_goals_last``; needs ``lost_goals_after``)."""
    imprint_way: bool = False
    """At an episode's start, once every ``imprint_every`` steps, the best way to each
    training task's goal from the fixed start that the buffer holds is recorded
    (``TransitionGraph.best_way``); after every step's updates a large-margin step
    (``QLearner.fit_margin``, ``path_margin``) on the episode's task's way, so the greedy
    policy takes the best stored way instead of looping on near-tied values (the flat
    agent's ``HRLConfig.imprint_cycle_way``)."""
    imprint_every: int = 1000
    """Steps between two recordings of the ways (``imprint_way``)."""
    path_margin: float = 1.0
    """The lead ``imprint_way``'s margin steps ask of the way's action over the others."""
    shorten_ways: bool = False
    """Each way ``imprint_way`` records is first shortened in the world, the steps counted
    as the run's, and the shortest found stored as an episode (the hierarchy's
    ``HRLConfig.shorten_ways``)."""
    shorten_pairs: bool = False
    """With ``shorten_ways``: pairs of consecutive fact steps moved as one too
    (``HRLConfig.shorten_pairs``)."""
    shorten_all_tasks: bool = False
    """With ``shorten_ways``: moves and action cells read from every task's rows of the
    buffer (``HRLConfig.shorten_all_tasks``)."""
    shorten_near_cells: bool = False
    """With ``shorten_ways``: fact steps also tried one known move from where their action
    was seen working (``HRLConfig.shorten_near_cells``)."""
    near_cells_once_met: bool = False
    """With ``shorten_near_cells``: its guesses only once every task has met the threshold,
    then one finishing pass records every way again with them and takes large-margin steps
    on each until it leads (``HRLConfig.near_cells_once_met``)."""
    settle_max_updates: int = 500
    """The most rounds of margin steps the finishing pass takes (``near_cells_once_met``)."""
    shorten_budget: int = 2000
    """The most environment steps one shortening of a task's way may take
    (``HRLConfig.shorten_budget``)."""
    cap_unsolved: bool = False
    """Until an episode of a task has reached its goal, the greedy choice on it ranks every
    tried action at no more than ``q.gamma x q.untried_value`` (the hierarchy's
    ``HRLConfig.cap_unsolved``): values the network fitted on other tasks' observations
    cannot outrank the task's untried actions. The tasks whose goal was reached are kept in
    checkpoints; older checkpoints give them from their buffer."""
    novelty_value: float = 1.0
    """Novelty of an untried (state, action); with ``table_behaviour`` the table's Q0."""
    novelty_gamma: float = 0.99
    """Discount of the novelty values (how far an untried action still attracts)."""
    torch_threads: int = 1
    """torch.set_num_threads for the run (per update worker); 0 leaves torch's default."""
    flush_denormal: bool = True
    """Flush subnormal floats to zero in training (subnormal CPU arithmetic is far slower)."""
    q: QLearnerConfig = QLearnerConfig(
        learning_rate=2.5e-4, gamma=0.85, target_update=1000, buffer_size=1000000,
        eps_decay=5e5, learning_starts=1000)
    """The single Q-network."""
    env: EnvConfig = EnvConfig()
    """The world."""
    checkpoint: CheckpointConfig = CheckpointConfig()
    """Checkpoint schedule."""

    def __post_init__(self):
        _require(self.agent == 'dqn', 'agent', self.agent, "'dqn'")
        _check_common(self, 'episodes')
        _require(self.updates_per_step >= 0, 'updates_per_step', self.updates_per_step, '>= 0')
        _require(self.update_every >= 1, 'update_every', self.update_every, '>= 1')
        _require(self.new_task_update_every >= 0, 'new_task_update_every',
                 self.new_task_update_every, '>= 0')
        _require(self.num_envs >= 1, 'num_envs', self.num_envs, '>= 1')
        _require(not self.store_at_step or self.q.unique_replay, 'store_at_step',
                 self.store_at_step, 'false without q.unique_replay (the episode would be '
                 'stored twice)')
        _require(self.imprint_every >= 1, 'imprint_every', self.imprint_every, '>= 1')
        _require(self.path_margin > 0, 'path_margin', self.path_margin, '> 0')
        _require(self.shorten_budget >= 1, 'shorten_budget', self.shorten_budget, '>= 1')
        _require(not self.shorten_ways or self.imprint_way, 'shorten_ways', self.shorten_ways,
                 'false without imprint_way (it shortens the ways imprint_way records)')
        _require(not self.shorten_pairs or self.shorten_ways, 'shorten_pairs',
                 self.shorten_pairs, 'false without shorten_ways (it widens its edits)')
        _require(not self.shorten_all_tasks or self.shorten_ways, 'shorten_all_tasks',
                 self.shorten_all_tasks, 'false without shorten_ways (it widens its model)')
        _require(not self.shorten_near_cells or self.shorten_ways, 'shorten_near_cells',
                 self.shorten_near_cells, 'false without shorten_ways (it widens its model)')
        _require(not self.near_cells_once_met or self.shorten_near_cells,
                 'near_cells_once_met', self.near_cells_once_met,
                 'false without shorten_near_cells (it delays its guesses)')
        _require(self.settle_max_updates >= 0, 'settle_max_updates', self.settle_max_updates,
                 '>= 0')
        _require(not self.cap_unsolved or self.q.count_optimism, 'cap_unsolved',
                 self.cap_unsolved, 'false without q.count_optimism (it caps tried actions '
                 'below the untried ones)')
        _require(self.num_envs == 1 or not self.cap_unsolved, 'cap_unsolved',
                 self.cap_unsolved, 'false with num_envs > 1 (lockstep collection acts '
                 'uncapped)')
        _require(not self.frontier_walk or (self.q.count_optimism and self.tried_at_step
                                            and self.num_envs == 1), 'frontier_walk',
                 self.frontier_walk, 'false without q.count_optimism and tried_at_step, or '
                 'with num_envs > 1 (it reads the tried table of the episode so far)')
        _require_walk_switches(self)
        _require(self.num_envs == 1 or not self.imprint_way, 'imprint_way', self.imprint_way,
                 'false with num_envs > 1 (the margin step follows one episode at a time)')
        _require(self.num_envs == 1 or not (self.novelty_bonus or self.table_behaviour or
                                            self.explore_until_goal), 'num_envs', self.num_envs,
                 '1 with novelty_bonus, table_behaviour or explore_until_goal (their tables '
                 'learn step by step)')


@dataclasses.dataclass(frozen=True)
class TableConfig:
    """One action-value table over the observation, learnt by tabular Q-learning."""

    initial_value: float = 1.0
    """Q0 of every unseen (observation, action): above every value a loop of adequate actions
    or moves can have (0 and below), so untried actions look best and get tried. Small
    enough that a found way to the goal is not abandoned to try everything else."""
    learning_rate: float = 1.0
    """Step size of each update (1 is exact here: the world is deterministic)."""
    gamma: float = 0.99
    """Discount rate of the target (0.99 keeps far unseen states worth a detour)."""
    backward_sweep: bool = True
    """After each episode, update its transitions again from the last to the first, so the
    goal's reward reaches the start in one pass."""
    eps: float = 0.0
    """Chance of a uniformly random choice (optimism does the exploring; 0 by default)."""

    def __post_init__(self):
        _require(0 < self.learning_rate <= 1, 'learning_rate', self.learning_rate, 'in (0, 1]')
        _require(0 <= self.gamma <= 1, 'gamma', self.gamma, 'in [0, 1]')
        _require(math.isfinite(self.initial_value), 'initial_value', self.initial_value,
                 'finite')
        _require(0 <= self.eps <= 1, 'eps', self.eps, 'in [0, 1]')


@dataclasses.dataclass(frozen=True)
class TableDQNConfig:
    """The flat baseline of algorithm 4 with a table instead of a Q-network (a reference)."""

    agent: str = 'dqn_table'
    """Agent kind; must be 'dqn_table'."""
    episodes: int = 100000
    """Number of training episodes (one uniformly sampled task each)."""
    success_threshold: float = 0.75
    """rho: fraction of the last 100 training episodes a task must solve."""
    relabel: bool = True
    """Every transition also trains every other task of the run, with that task's reward and
    end computed by the rules (the state holds every fact, so no other input is needed)."""
    q: TableConfig = TableConfig()
    """The table."""
    env: EnvConfig = EnvConfig()
    """The world."""
    checkpoint: CheckpointConfig = CheckpointConfig(save_every=100)
    """Checkpoint schedule (in episodes)."""

    def __post_init__(self):
        _require(self.agent == 'dqn_table', 'agent', self.agent, "'dqn_table'")
        _check_common(self, 'episodes')


@dataclasses.dataclass(frozen=True)
class TableHRLConfig:
    """The hierarchy of algorithms 2 and 3 with tables: per-task masters over K sub-policies."""

    agent: str = 'hrl_table'
    """Agent kind; must be 'hrl_table'."""
    cycles: int = 10000
    """C: number of training cycles."""
    collect_steps: int = 2000
    """N: environment steps per cycle (episodes are cut at the cycle's end, as in HRLConfig)."""
    remind_every: int = 10
    """R: algorithm 3 replays the old tasks' buffers in cycles c with c mod R == 0."""
    success_threshold: float = 0.75
    """rho: fraction of the last 100 training episodes a task must solve."""
    num_subpolicies: int = 3
    """K: number of sub-policies."""
    reset_master_each_cycle: bool = True
    """Re-initialise the cycle's master at the start of every cycle."""
    master_init: str = 'optimistic'
    """What a (re-)initialised master holds: 'optimistic' (Q0 for every sub-policy) or
    'subpolicies' (each unseen entry starts at the best value sub-policy k has there, Q0
    where k has never acted), so a fresh master hands over to the sub-policies that know
    the way and explores only where none does."""
    subpolicy_batch_by_k: bool = True
    """Sub-policy k learns only from the steps it took (else every sub-policy learns from
    every step, and the K tables become one)."""
    master_commit_steps: int = 1
    """The master chooses at steps 0, M, 2M, ... of an episode and keeps its choice in
    between (MLSH-style commitment), learning one semi-Markov update per span: the span's
    discounted reward plus gamma^M times the best value after it. 1: it chooses every step,
    as in the thesis."""
    relabel: bool = True
    """Every sub-policy transition also trains the other tasks of the run (rewards by rules)."""
    replay_size: int = 100000
    """Transitions kept per task for the remind block (the task-specific buffer)."""
    master: TableConfig = TableConfig()
    """Every task's master: observation -> value of each sub-policy."""
    subpolicy: TableConfig = TableConfig()
    """Every sub-policy: observation -> value of each primitive action."""
    env: EnvConfig = EnvConfig()
    """The world."""
    checkpoint: CheckpointConfig = CheckpointConfig(save_every=10)
    """Checkpoint schedule (in cycles)."""

    def __post_init__(self):
        _require(self.agent == 'hrl_table', 'agent', self.agent, "'hrl_table'")
        _check_common(self, 'cycles')
        _require(self.collect_steps >= 1, 'collect_steps', self.collect_steps, '>= 1')
        _require(self.remind_every >= 1, 'remind_every', self.remind_every, '>= 1')
        _require(self.num_subpolicies >= 1, 'num_subpolicies', self.num_subpolicies, '>= 1')
        _require(self.replay_size >= 1, 'replay_size', self.replay_size, '>= 1')
        _require(self.master_commit_steps >= 1, 'master_commit_steps',
                 self.master_commit_steps, '>= 1')
        _require(self.master_init in ('optimistic', 'subpolicies'), 'master_init',
                 self.master_init, "'optimistic' or 'subpolicies'")


CONFIG_CLASSES = {'hrl': HRLConfig, 'dqn': DQNConfig, 'hrl_table': TableHRLConfig,
                  'dqn_table': TableDQNConfig}


def with_extra_tasks(config, task_files):
    """``config`` with ``task_files`` appended to ``env.extra_tasks`` (each once, in order)."""
    files = tuple(dict.fromkeys(config.env.extra_tasks + tuple(map(str, task_files))))
    return dataclasses.replace(config, env=dataclasses.replace(config.env, extra_tasks=files))


def load_hparams(source, agent: str | None = None):
    """Load an agent's config (``CONFIG_CLASSES``) from a YAML path, a set name or a mapping.

    :param source: a path, a bare name in ``config/hparams`` (``thesis_hrl``), a mapping, or
        an already built config. A mapping without ``agent`` whose keys are agent kinds
        holds one section per kind (``smoke.yaml``).
    :param agent: expected kind (a key of ``CONFIG_CLASSES``); the mapping's ``agent`` key
        must agree.
    """
    if isinstance(source, tuple(CONFIG_CLASSES.values())):
        data, where = dataclasses.asdict(source), '<config>'
    elif isinstance(source, dict):
        data, where = source, '<mapping>'
    else:
        path = paths.resolve_config_file(source, 'hparams')
        data = read_yaml(path)
        where = str(path)
    if not isinstance(data, dict):
        raise ValueError(f'{where}: expected a mapping at top level')
    if 'agent' not in data and set(data) <= set(CONFIG_CLASSES):
        # a file with one section per agent kind
        if agent not in data:
            raise ValueError(f'{where}: holds sections {sorted(data)}; ask for one of them')
        data, where = data[agent], f'{where}:{agent}'
        if not isinstance(data, dict):
            raise ValueError(f'{where}: expected a mapping')
    kind = data.get('agent', agent)
    if agent is not None and kind != agent:
        raise ValueError(f'{where}: agent is {kind!r} but {agent!r} was asked for')
    if kind not in CONFIG_CLASSES:
        raise ValueError(f'{where}: agent must be one of {sorted(CONFIG_CLASSES)}, got {kind!r}')
    return from_dict(CONFIG_CLASSES[kind], dict(data, agent=kind), where)


def from_dict(cls, data, where='<mapping>'):
    """Build dataclass ``cls`` from a mapping, casting each value by its field type."""
    if not isinstance(data, dict):
        raise ValueError(f'{where}: expected a mapping, got {type(data).__name__}')
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f'{where}: unknown key(s) {unknown}; known: {sorted(names)}')
    values = {}
    for name, raw in data.items():
        key = f'{where}:{name}' if where.startswith('<') else f'{where}: {name}'
        kind = hints[name]
        if raw is None and _default(cls, name) is None:  # an optional field left unset
            values[name] = None
        elif dataclasses.is_dataclass(kind):
            values[name] = from_dict(kind, raw, key)
        else:
            values[name] = _cast(kind, raw, key)
    try:
        return cls(**values)
    except ValueError as error:
        raise ValueError(f'{where}: {error}') from None


def to_dict(config) -> dict:
    """The config as plain YAML-able data (tuples as lists)."""
    def plain(value):
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        return value
    return plain(dataclasses.asdict(config))


def field_docs(cls) -> dict:
    """Field name -> its one-line doc (the string literal under the field)."""
    import ast
    import inspect
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body
    docs = {}
    for node, following in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(following, ast.Expr) \
                and isinstance(following.value, ast.Constant):
            docs[node.target.id] = ' '.join(following.value.value.split())
    return docs


def _default(cls, name):
    field = next(f for f in dataclasses.fields(cls) if f.name == name)
    return field.default


def _cast(kind, raw, key):
    if kind is bool:
        if isinstance(raw, bool):
            return raw
        raise ValueError(f'{key}: expected true or false, got {raw!r}')
    if kind is int:
        number = _number(raw, key)
        if not math.isfinite(number) or number != int(number):
            raise ValueError(f'{key}: expected an integer, got {raw!r}')
        return int(number)
    if kind is float:
        number = _number(raw, key)
        if not math.isfinite(number):
            raise ValueError(f'{key}: expected a finite number, got {raw!r}')
        return float(number)
    if kind is str:
        if not isinstance(raw, str):
            raise ValueError(f'{key}: expected a string, got {raw!r}')
        return raw
    if kind == NAMES:
        if not isinstance(raw, (list, tuple)) or not all(isinstance(v, str) for v in raw):
            raise ValueError(f'{key}: expected a list of strings, got {raw!r}')
        return tuple(raw)
    if kind is tuple:
        if not isinstance(raw, (list, tuple)) or not raw:
            raise ValueError(f'{key}: expected a non-empty list of integers, got {raw!r}')
        return tuple(_cast(int, item, key) for item in raw)
    raise TypeError(f'{key}: unsupported field type {kind}')


def _number(raw, key):
    if isinstance(raw, bool):
        raise ValueError(f'{key}: expected a number, got {raw!r}')
    if isinstance(raw, (int, float)):
        return raw
    if isinstance(raw, str):
        try:
            return float(raw.strip())
        except ValueError:
            pass
    raise ValueError(f'{key}: expected a number, got {raw!r}')


def _check_common(config, count_field):
    _require(getattr(config, count_field) >= 1, count_field, getattr(config, count_field),
             '>= 1')
    _require(0 < config.success_threshold <= 1, 'success_threshold', config.success_threshold,
             'in (0, 1]')
    if hasattr(config, 'torch_threads'):
        _require(config.torch_threads >= 0, 'torch_threads', config.torch_threads, '>= 0')

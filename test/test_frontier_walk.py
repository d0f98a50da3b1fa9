"""``frontier_walk``: the known moves, and the walk to the nearest action left to try."""

from config_helpers import changed_set
import numpy as np
import pytest

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import load_hparams
from hrl_agent.learn.graph import KnownMoves
from hrl_agent.learn.trainers import build_trainer
from kitchen_sim.vocabulary import Action, NUM_ACTIONS


def test_known_moves_find_the_first_step_of_a_shortest_way():
    moves = KnownMoves()
    moves.add(1, 0, 1)  # changed nothing: not an edge
    for state, action, next_state in ((1, 0, 2), (2, 0, 3), (1, 1, 4), (4, 2, 5), (5, 3, 3)):
        moves.add(state, action, next_state)
    assert len(moves) == 5
    rng = np.random.default_rng(0)

    def wanted(names):
        return lambda states: np.isin(states, names)
    assert moves.first_step(1, wanted([3]), rng) == 0  # 1 -0-> 2 -0-> 3, not via 4 and 5
    assert moves.first_step(1, wanted([5]), rng) == 1
    assert moves.first_step(1, wanted([1]), rng) is None  # only states after the start
    assert moves.first_step(3, wanted([1]), rng) is None  # no known way back
    assert {moves.first_step(1, wanted([2, 4]), np.random.default_rng(s))
            for s in range(20)} == {0, 1}  # ties drawn
    restored = KnownMoves.from_state_dict(moves.state_dict())
    assert restored.state_dict()['next_state'].tolist() == [2, 4, 3, 5, 3]
    assert restored.first_step(1, wanted([5]), rng) == 1


def frontier_set(**changes):
    switches = {'frontier_walk': True, 'shared_counts': True, 'master_init': 'subpolicies',
                'parallel_updates': False, 'master': {'eps_start': 0.0, 'eps_end': 0.0},
                'subpolicy': {'count_optimism': True, 'mask_self_loops': True,
                              'mask_foreign_cells': True, 'eps_start': 0.0, 'eps_end': 0.0}}
    return changed_set('smoke', 'hrl', **{**switches, **changes})


def test_frontier_walk_needs_the_shared_optimistic_table():
    with pytest.raises(ValueError, match='frontier_walk'):
        load_hparams(changed_set('smoke', 'hrl', frontier_walk=True, shared_counts=True), 'hrl')
    with pytest.raises(ValueError, match='frontier_walk'):
        load_hparams(frontier_set(shared_counts=False), 'hrl')


def test_the_walk_heads_for_the_nearest_state_with_an_untried_action(world):
    trainer = build_trainer('hrl', frontier_set(), ['make_tea'], world=world)
    task = world.recipes.task('make_tea')
    trainer.agent.master(task.id)
    learner = trainer.agent.subpolicies[0]
    here, right = world.initial_state(), world.encode((4, 3))
    assert trainer._frontier_step(here, task) is None  # untried actions here
    obs = trainer._observe(here, task.id)[1]
    for action in range(NUM_ACTIONS):
        learner.mark_tried(obs, action)
    assert trainer._frontier_step(here, task) is None  # nothing left, no known way
    trainer.known_moves.add(here, Action.MOVE_RIGHT, right)
    assert trainer._frontier_step(here, task) == Action.MOVE_RIGHT
    right_obs = trainer._observe(right, task.id)[1]
    for action in range(NUM_ACTIONS):
        learner.mark_tried(right_obs, action)
    assert trainer._frontier_step(here, task) is None  # the way leads nowhere new


def record_walk(trainer, monkeypatch) -> tuple:
    """Lists the run fills: (step, the walk's answer) per call, (step, action) per step."""
    walked, taken = [], []
    step = trainer._frontier_step
    monkeypatch.setattr(trainer, '_frontier_step', lambda state, task: walked.append(
        (trainer.steps, step(state, task))) or walked[-1][1])
    env_step = trainer._env_step
    monkeypatch.setattr(trainer, '_env_step', lambda state, action, task: taken.append(
        (trainer.steps, action)) or env_step(state, action, task))
    return walked, taken


def test_collection_takes_the_walks_steps_until_the_goal_is_known(world, monkeypatch):
    trainer = build_trainer('hrl', frontier_set(cycles=3, collect_steps=500), ['make_tea'],
                            world=world)
    walked, taken = record_walk(trainer, monkeypatch)
    trainer.run()
    steps = [(at, action) for at, action in walked if action is not None]
    assert steps and set(steps) <= set(taken)
    monkeypatch.setattr(trainer, 'goal_known', {world.recipes.task('make_tea').id})
    walked.clear()
    trainer.run(max_steps=trainer.steps + 100)
    assert not walked


def test_a_run_records_its_moves_and_a_checkpoint_keeps_them(world, tmp_path):
    trainer = build_trainer('hrl', frontier_set(cycles=2), ['make_tea'], world=world,
                            out_dir=tmp_path / 'run')
    trainer.run()
    assert len(trainer.known_moves) > 10
    resumed = build_trainer('hrl', frontier_set(cycles=3), ['make_tea'], world=world,
                            out_dir=tmp_path / 'run', resume=True)
    for name, column in trainer.known_moves.state_dict().items():
        assert resumed.known_moves.state_dict()[name].tolist() == column.tolist(), name
    path = trainer.save(tmp_path / 'x.pt')
    assert 'known_moves' in checkpoint.load(path)
    plain = build_trainer('hrl', changed_set('smoke', 'hrl', cycles=1), ['make_tea'],
                          world=world)
    plain.run()
    assert len(plain.known_moves) == 0


def dqn_frontier_set(**changes):
    switches = {'frontier_walk': True, 'tried_at_step': True, 'avoid_repeats': True,
                'episodes': 3,
                'q': {'count_optimism': True, 'mask_self_loops': True,
                      'mask_foreign_cells': True, 'return_bound': True,
                      'eps_start': 0.0, 'eps_end': 0.0}}
    return changed_set('smoke', 'dqn', **{**switches, **changes})


def test_the_flat_agents_walk_needs_counts_taken_at_each_step():
    for changes in ({'tried_at_step': False}, {'q': {'count_optimism': False}},
                    {'num_envs': 2}):
        with pytest.raises(ValueError, match='frontier_walk'):
            load_hparams(dqn_frontier_set(**changes), 'dqn')


def test_the_flat_agent_takes_the_walks_steps_and_keeps_its_moves(
        world, monkeypatch, tmp_path):
    config = dqn_frontier_set(env={'max_episode_steps': 400})
    trainer = build_trainer('dqn', config, ['make_tea'], world=world, out_dir=tmp_path / 'r')
    walked, taken = record_walk(trainer, monkeypatch)
    trainer.run()
    steps = [(at, action) for at, action in walked if action is not None]
    assert steps and set(steps) <= set(taken) and len(trainer.known_moves) > 10
    trainer.save()
    resumed = build_trainer('dqn', dqn_frontier_set(episodes=4,
                                                    env={'max_episode_steps': 400}),
                            ['make_tea'], world=world, out_dir=tmp_path / 'r', resume=True)
    assert resumed.known_moves.state_dict()['next_state'].tolist() == \
        trainer.known_moves.state_dict()['next_state'].tolist()


def test_ending_at_a_dead_end_needs_the_walk():
    with pytest.raises(ValueError, match='end_at_dead_end'):
        load_hparams(changed_set('smoke', 'hrl', end_at_dead_end=True), 'hrl')
    with pytest.raises(ValueError, match='end_at_dead_end'):
        load_hparams(changed_set('smoke', 'dqn', end_at_dead_end=True), 'dqn')


def leave_nothing_to_try_at_the_start(trainer, world, task):
    """Every action tried at the start's observation, and no known move out of it."""
    obs = trainer._observe(world.initial_state(), task.id)[1]
    for action in range(NUM_ACTIONS):
        trainer._frontier_learner().mark_tried(obs, action)


@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
@pytest.mark.parametrize('ends', [True, False])
def test_an_episode_ends_where_no_known_way_leads_to_anything_left_to_try(
        world, monkeypatch, agent, ends):
    config = frontier_set(end_at_dead_end=ends, cycles=1, collect_steps=1,
                          finish_episode=True) if agent == 'hrl' \
        else dqn_frontier_set(end_at_dead_end=ends, episodes=1)
    trainer = build_trainer(agent, config, ['make_tea'], world=world)
    task = world.recipes.task('make_tea')
    if agent == 'hrl':
        trainer.agent.master(task.id)
    here = world.initial_state()
    leave_nothing_to_try_at_the_start(trainer, world, task)
    assert trainer._walk_step(here, task, False) is None and trainer.at_dead_end
    trainer.known_moves.add(here, Action.MOVE_RIGHT, world.encode((4, 3)))
    assert trainer._walk_step(here, task, False) == Action.MOVE_RIGHT
    assert not trainer.at_dead_end
    trainer.known_moves = KnownMoves()
    lengths = []
    finish = trainer._finish_episode
    monkeypatch.setattr(trainer, '_finish_episode', lambda task, done: lengths.append(
        trainer.steps) or finish(task, done))
    trainer.run()
    assert lengths[0] == 1 if ends else lengths[0] > 1  # the first step: from the dead end


def test_the_fact_history_counts_states_and_falls():
    from hrl_agent.learn.graph import FactHistory
    history = FactHistory(3)
    history.add(0b000, 0b001)  # fact 0 rises
    history.add(0b001, 0b011)  # fact 1 rises
    history.add(0b011, 0b001)  # fact 1 falls
    history.add(0b011, 0b111)
    assert history.held == [3, 2, 1]  # in the distinct states 0b001, 0b011 and 0b111
    assert history.fell == 0b010
    assert history.permanent(3) == 0b001 and history.permanent(1) == 0b101
    moves = KnownMoves()
    for action, (state, next_state) in enumerate(
            ((0b000, 0b001), (0b001, 0b011), (0b011, 0b001), (0b011, 0b111))):
        moves.add(state, action, next_state)
    rebuilt = FactHistory.of_moves(moves, 3)
    assert (rebuilt.held, rebuilt.fell) == (history.held, history.fell)


def test_lost_goals_need_the_dead_end_and_a_count():
    with pytest.raises(ValueError, match='lost_goals_after'):
        load_hparams(frontier_set(lost_goals_after=5), 'hrl')
    with pytest.raises(ValueError, match='lost_goals_after'):
        load_hparams(frontier_set(end_at_dead_end=True, lost_goals_after=-1), 'hrl')
    with pytest.raises(ValueError, match='lost_goals_after'):
        load_hparams(dqn_frontier_set(lost_goals_after=5), 'dqn')


@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
def test_a_state_holding_a_permanent_fact_the_goal_needs_false_has_nothing_to_try(
        world, agent):
    config = frontier_set(end_at_dead_end=True, lost_goals_after=2) if agent == 'hrl' \
        else dqn_frontier_set(end_at_dead_end=True, lost_goals_after=2)
    trainer = build_trainer(agent, config, ['make_omelette'], world=world)
    omelette, pancakes = (world.recipes.task(n) for n in ('make_omelette', 'make_pancakes'))
    if agent == 'hrl':
        trainer.agent.master(omelette.id)
    milk = 1 << world.recipes.facts.index('has_milk')
    assert omelette.goal_mask & milk and not omelette.goal_value & milk
    start = world.initial_state()
    with_milk = [start | milk, world.encode((4, 3)) | milk]
    assert trainer._has_untried(with_milk, omelette).all()  # not seen in two states yet
    trainer._record_move(start, 0, with_milk[0])  # the history is read from the moves here
    assert trainer._has_untried(with_milk, omelette).all()
    trainer._record_move(with_milk[0], Action.MOVE_RIGHT, with_milk[1])  # kept up: two now
    assert not trainer._has_untried(with_milk, omelette).any()
    assert trainer._has_untried(with_milk, pancakes).all()  # pancakes need the milk
    assert trainer._walk_step(with_milk[0], omelette, False) is None and trainer.at_dead_end
    trainer._record_move(with_milk[1], 0, world.encode((4, 3)))  # seen falling: not lost
    assert trainer._has_untried(with_milk, omelette).all()


def test_lost_goals_last_needs_lost_goals():
    with pytest.raises(ValueError, match='lost_goals_last'):
        load_hparams(frontier_set(end_at_dead_end=True, lost_goals_last=True), 'hrl')
    with pytest.raises(ValueError, match='lost_goals_last'):
        load_hparams(dqn_frontier_set(end_at_dead_end=True, lost_goals_last=True), 'dqn')


def milk_lost_for_omelette(world, agent, config) -> tuple:
    """A trainer for make_omelette whose known moves hold the milk in two states.

    With ``lost_goals_after`` 2 those states are lost: (trainer, omelette, the two states).
    """
    trainer = build_trainer(agent, config, ['make_omelette'], world=world)
    omelette = world.recipes.task('make_omelette')
    if agent == 'hrl':
        trainer.agent.master(omelette.id)
    milk = 1 << world.recipes.facts.index('has_milk')
    start = world.initial_state()
    with_milk = [start | milk, world.encode((4, 3)) | milk]
    trainer._record_move(start, 0, with_milk[0])
    trainer._record_move(with_milk[0], Action.MOVE_RIGHT, with_milk[1])
    assert not trainer._has_untried(with_milk, omelette).any()  # lost: milk held twice
    return trainer, omelette, with_milk


@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
@pytest.mark.parametrize('last', [True, False])
def test_lost_states_are_explored_once_nothing_else_is_left_from_the_start(
        world, agent, last):
    options = {'end_at_dead_end': True, 'lost_goals_after': 2, 'lost_goals_last': last}
    config = frontier_set(**options) if agent == 'hrl' else dqn_frontier_set(**options)
    trainer, omelette, with_milk = milk_lost_for_omelette(world, agent, config)
    milk = 1 << world.recipes.facts.index('has_milk')
    # the start still has something left to try: the lost state is a dead end either way
    assert trainer._walk_step(with_milk[0], omelette, False) is None and trainer.at_dead_end
    assert trainer._kept_frontier_ran_out(omelette) is False
    leave_nothing_to_try_at_the_start(trainer, world, omelette)
    step = trainer._walk_step(with_milk[0], omelette, False)
    if last:  # nothing left from the start but in lost states: they count like any other
        assert step is None and not trainer.at_dead_end
        assert trainer._has_untried(with_milk, omelette).all()
    else:
        assert step is None and trainer.at_dead_end
        assert not trainer._has_untried(with_milk, omelette).any()
    eggs = 1 << world.recipes.facts.index('has_eggs')  # needed true: never lost
    pancake_mix = 1 << world.recipes.facts.index('has_pancake_mix')
    assert omelette.goal_mask & pancake_mix and not omelette.goal_value & pancake_mix
    trainer._record_move(with_milk[1], 0, with_milk[1] | pancake_mix | eggs)
    trainer._record_move(with_milk[1] | pancake_mix | eggs, Action.MOVE_RIGHT,
                         world.encode((5, 3)) | milk | pancake_mix)
    # another fact counts as lost now: the lost states are kept out again until the start
    # is checked once more
    assert not trainer._has_untried([with_milk[1] | pancake_mix], omelette).any()


def test_known_moves_predict_a_cells_moves_from_every_state_there():
    facts, cell_a, cell_b = 0b11, 0b100, 0b1000  # the facts' bits, then the cell's
    moves = KnownMoves()
    moves.add(cell_a | 0b01, 0, cell_b | 0b01)  # a move (action 0) from cell a
    moves.add(cell_a | 0b01, 5, cell_a | 0b11)  # not a move: read with the facts
    rng = np.random.default_rng(0)

    def wanted(names):
        return lambda states: np.isin(states, names)
    assert moves.first_step(cell_a | 0b10, wanted([cell_b | 0b10]), rng) is None
    moves.predict_moves(facts, [0, 1])
    assert moves.first_step(cell_a | 0b10, wanted([cell_b | 0b10]), rng) == 0
    assert moves.reaches(cell_a | 0b10, wanted([cell_b | 0b10]))
    assert not moves.reaches(cell_a | 0b10, wanted([cell_a | 0b11]))  # action 5 is exact
    moves.add(cell_b | 0b00, 1, cell_a | 0b00)  # recorded after: predicted too
    assert moves.first_step(cell_b | 0b10, wanted([cell_a | 0b10]), rng) == 1
    # the goal walk keeps to the steps taken: none of them reached that state
    assert len(moves) == 3 and moves.distances_to(lambda state: state == cell_b | 0b10) == {}
    restored = KnownMoves.from_state_dict(moves.state_dict())
    assert restored.first_step(cell_a | 0b10, wanted([cell_b | 0b10]), rng) is None
    restored.predict_moves(facts, [0, 1])
    assert restored.first_step(cell_a | 0b10, wanted([cell_b | 0b10]), rng) == 0


def test_moves_by_cell_needs_the_cells():
    with pytest.raises(ValueError, match='moves_by_cell'):
        load_hparams(dqn_frontier_set(q={'count_optimism': True, 'mask_self_loops': True,
                                         'moves_by_cell': True}), 'dqn')


@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
@pytest.mark.parametrize('by_cell', [True, False])
def test_a_move_seen_at_a_cell_is_tried_there_whatever_the_facts(world, agent, by_cell):
    cells = {'count_optimism': True, 'mask_self_loops': True, 'mask_foreign_cells': True,
             'moves_by_cell': by_cell, 'eps_start': 0.0, 'eps_end': 0.0}
    config = frontier_set(subpolicy=cells) if agent == 'hrl' \
        else dqn_frontier_set(q={**cells, 'return_bound': True})
    trainer = build_trainer(agent, config, ['make_omelette'], world=world)
    task = world.recipes.task('make_omelette')
    if agent == 'hrl':
        trainer.agent.master(task.id)
    learner = trainer._frontier_learner()
    start, right = world.initial_state(), world.encode((4, 3))
    milk = 1 << world.recipes.facts.index('has_milk')
    trainer._record_move(start, Action.MOVE_RIGHT, right)
    obs, right_obs = (trainer._observe(state, task.id)[1] for state in (start, right))
    learner.mark(obs, Action.MOVE_RIGHT, -0.1, right_obs)
    with_milk = trainer._observe(start | milk, task.id)[1]
    untried, _ = learner.acting_masks(with_milk[None])
    assert untried[0, Action.MOVE_RIGHT] != by_cell  # never taken with the milk
    assert untried[0, Action.MOVE_LEFT]  # never seen at this cell
    for action in range(NUM_ACTIONS):
        learner.mark_tried(with_milk, action)
    # nothing left to try here; the move is walked where the facts never were
    step = trainer._frontier_step(start | milk, task)
    assert step == (Action.MOVE_RIGHT if by_cell else None)
    assert trainer.at_dead_end != by_cell


def test_a_resumed_run_walks_the_cells_moves_again(world, tmp_path):
    cells = {'count_optimism': True, 'mask_self_loops': True, 'mask_foreign_cells': True,
             'moves_by_cell': True, 'eps_start': 0.0, 'eps_end': 0.0, 'return_bound': True}
    trainer = build_trainer('dqn', dqn_frontier_set(q=cells), ['make_tea'], world=world,
                            out_dir=tmp_path / 'run')
    trainer.run()
    trainer.save(trainer.checkpoint_path)
    resumed = build_trainer('dqn', dqn_frontier_set(q=cells), ['make_tea'], world=world,
                            out_dir=tmp_path / 'run', resume=True)
    assert resumed.resumed and resumed.known_moves._cell_moves
    assert resumed.known_moves._cell_moves == trainer.known_moves._cell_moves
    plain = build_trainer('dqn', dqn_frontier_set(), ['make_tea'], world=world)
    assert not plain.known_moves._cell_moves


def test_lost_goals_grace_needs_lost_goals_and_no_negative_count():
    with pytest.raises(ValueError, match='lost_goals_grace'):
        load_hparams(frontier_set(end_at_dead_end=True, lost_goals_grace=5), 'hrl')
    with pytest.raises(ValueError, match='lost_goals_grace'):
        load_hparams(frontier_set(end_at_dead_end=True, lost_goals_after=2,
                                  lost_goals_grace=-1), 'hrl')


def test_lost_states_count_like_any_other_for_the_episodes_grace(world):
    config = frontier_set(end_at_dead_end=True, lost_goals_after=2, lost_goals_grace=2)
    trainer, omelette, with_milk = milk_lost_for_omelette(world, 'hrl', config)
    start = world.initial_state()
    assert trainer.lost_grace_left == 0  # no episode started: no grace
    trainer.lost_grace_left = 2
    assert trainer._has_untried(with_milk, omelette).all()
    trainer._spend_lost_grace(start, omelette)  # a step outside the lost states is free
    assert trainer.lost_grace_left == 2
    trainer._spend_lost_grace(with_milk[0], omelette)
    assert trainer.lost_grace_left == 1 and trainer._has_untried(with_milk, omelette).all()
    trainer._spend_lost_grace(with_milk[1], omelette)
    assert trainer.lost_grace_left == 0 and not trainer._has_untried(with_milk, omelette).any()
    trainer._spend_lost_grace(with_milk[1], omelette)
    assert trainer.lost_grace_left == 0


def test_every_episode_starts_with_the_whole_grace(world, monkeypatch):
    config = frontier_set(end_at_dead_end=True, lost_goals_after=2, lost_goals_grace=7,
                          cycles=1, collect_steps=30, finish_episode=True,
                          env={'max_episode_steps': 10})
    trainer = build_trainer('hrl', config, ['make_tea'], world=world)
    graces = []

    def spending(state, task):  # every step spends one, lost or not
        graces.append(trainer.lost_grace_left)
        trainer.lost_grace_left -= 1
    monkeypatch.setattr(trainer, '_spend_lost_grace', spending)
    trainer.run()
    assert graces == list(range(7, -3, -1)) * 3

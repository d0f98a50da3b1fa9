"""Way shortening: the learnt move graph, and edits of a known way tried in the world."""

import itertools

import numpy as np
import pytest

from hrl_agent.learn.shortcuts import StoredModel, WayShortener
from kitchen_sim import Planner
from kitchen_sim.vocabulary import Action, ACTION_NAMES, NUM_ACTIONS
from kitchen_sim.world import World


@pytest.fixture(scope='module')
def world():
    return World.load()


def every_transition(world, facts=(0,), actions=range(NUM_ACTIONS), extra=()) -> StoredModel:
    """The model of rows of the actions from every floor cell under the given fact bits.

    ``extra``: (state, action, next state) rows added after them (claims, true or not).
    """
    rows = {'obs': [], 'action': [], 'next_obs': [], 'terminated': []}
    for bits, cell in itertools.product(facts, sorted(world.layout.reachable)):
        state = world.encode(cell, bits)
        for action in actions:
            rows['obs'].append(world.observe(state, 1))
            rows['action'].append(action)
            rows['next_obs'].append(world.observe(world.step(state, action)[0], 1))
            rows['terminated'].append(False)
    for state, action, after in extra:
        rows['obs'].append(world.observe(state, 1))
        rows['action'].append(action)
        rows['next_obs'].append(world.observe(after, 1))
        rows['terminated'].append(False)
    return StoredModel({name: np.array(column).astype(
        {'action': np.int64, 'terminated': np.bool_}.get(name, np.uint8))
        for name, column in rows.items()})


def test_the_learnt_routes_are_the_layouts_shortest_walks(world):
    graph = every_transition(world)
    planner = Planner(world)
    cells = sorted(world.layout.reachable)
    for source, target in itertools.product(cells, cells):
        route = graph.route(source, target)
        assert len(route) == len(planner.walk(source, target))
        state = world.encode(source)
        for move in route:
            state = world.step(state, move)[0]
        assert world.cell(state) == target


def rows_of(world, transitions, task_id=1) -> dict:
    """Buffer-like rows of (state, action, next state, terminated) transitions."""
    return {'obs': np.stack([world.observe(s, task_id) for s, _, _, _ in transitions]
                            ).astype(np.uint8),
            'action': np.array([a for _, a, _, _ in transitions]),
            'next_obs': np.stack([world.observe(n, task_id) for _, _, n, _ in transitions]
                                 ).astype(np.uint8),
            'terminated': np.array([end for _, _, _, end in transitions])}


def test_moves_come_only_from_rows_that_moved_and_kept_the_facts(world):
    start = world.initial_state()
    move = next(a for a in range(4) if world.step(start, a)[0] != start)
    moved = world.step(start, move)[0]
    model = StoredModel(rows_of(world, [(start, move, moved, False),
                                        (start, move ^ 1, moved | 1, False)]))  # and a fact
    assert model.route(world.cell(start), world.cell(moved)) == [move]
    assert model.route(world.cell(moved), world.cell(start)) is None  # never seen
    assert model.action_cells[move ^ 1] == {world.cell(start)}
    assert model.goal_flags == ()  # no goal reached


def test_the_goal_flags_are_those_every_reached_goal_state_agrees_on(world):
    start = world.initial_state()
    cell = world.cell(start)
    model = StoredModel(rows_of(world, [(start, 4, world.encode(cell, 0b011), True),
                                        (start, 4, world.encode(cell, 0b101), True),
                                        (start, 4, world.encode(cell, 0b111), False)]))
    flags = dict(model.goal_flags)
    assert flags[0] == 1 and 1 not in flags and 2 not in flags
    assert all(value == 0 for i, value in flags.items() if i > 2)


def observer(world, task):
    """The shortener's ``observe``: a state's uint8 observation for ``task``."""
    return lambda state: world.observe(state, task.id).astype(np.uint8)


def counted_step(world, task):
    """A ``step`` for the shortener and the list its calls are counted in."""
    calls = []

    def step(state, action):
        calls.append((state, action))
        after = world.step(state, action)[0]
        return after, task.holds(world.facts(after))
    return step, calls


def padded_way(world, task) -> tuple:
    """The planner's way for ``task`` with a detour, a needless fetch and a fire on and off."""
    planner = Planner(world)
    plan = planner.plan(world.initial_state(), task)
    start = world.initial_state()
    out = next(a for a in range(4) if world.step(start, a)[0] != start)
    actions = [out, out ^ 1] + list(plan.actions)  # there and back (a move and its reverse)
    door = actions.index(Action.OPEN_DOOR)
    actions[door + 1:door + 1] = [Action.GET_TEA]
    stove = actions.index(Action.SCRUB)
    actions[stove:stove] = [Action.TURN_ON_FIRE, Action.TURN_OFF_FIRE]
    states = [world.initial_state()]
    for action in actions:
        states.append(world.step(states[-1], action)[0])
    assert task.holds(world.facts(states[-1]))
    assert all(a != b for a, b in zip(states, states[1:]))
    return states, actions, len(plan)


def replayed(world, task, states, actions) -> bool:
    """Whether the actions, replayed from the first state, pass the states and end the task."""
    state = states[0]
    for action, expected in zip(actions, states[1:]):
        state = world.step(state, action)[0]
        if state != expected:
            return False
    return task.holds(world.facts(state))


def padded_stove(world, budget=10_000) -> tuple:
    """clean_stove's padded way and a shortener over every transition from the empty facts.

    (task, states, actions, optimum, shortener, the list its step calls are counted in).
    """
    task = world.recipes.task('clean_stove')
    states, actions, optimal = padded_way(world, task)
    step, calls = counted_step(world, task)
    shortener = WayShortener(every_transition(world), step, observer(world, task), budget)
    return task, states, actions, optimal, shortener, calls


def test_a_padded_way_is_shortened_to_the_optimum_and_every_step_is_counted(world):
    task, states, actions, optimal, shortener, calls = padded_stove(world)
    short_states, short_actions = shortener.shorten(states, actions)
    assert len(short_actions) == optimal < len(actions)
    assert replayed(world, task, short_states, short_actions)
    assert shortener.used == len(calls) > 0
    assert all(a != b for a, b in zip(short_states, short_states[1:]))  # no no-op kept


def test_a_pair_of_steps_out_of_place_is_moved_back_as_one(world):
    task = world.recipes.task('make_tea')
    plan = Planner(world).plan(world.initial_state(), task)
    step, _ = counted_step(world, task)
    lengths = {}
    for move_pairs in (False, True):
        shortener = WayShortener(every_transition(world), step, observer(world, task), 100_000,
                                 move_pairs=move_pairs)
        steps = shortener.fact_steps(list(plan.states), list(plan.actions))
        assert [a for _, a, _ in steps[3:5]] == [Action.FILL, Action.CLOSE_TAP]
        rest = steps[:3] + steps[5:]
        late = shortener.execute(world.initial_state(), rest[:5] + steps[3:5] + rest[5:])
        assert late is not None and len(late[1]) > len(plan)
        short_states, short_actions = shortener.shorten(*late)
        assert replayed(world, task, short_states, short_actions)
        lengths[move_pairs] = len(short_actions)
    assert lengths == {False: len(plan) + 1, True: len(plan)}


def test_every_tasks_rows_show_the_routes_and_cells_a_tasks_own_rows_miss(world):
    task = world.recipes.task('clean_stove')
    names = {name: action for action, name in enumerate(ACTION_NAMES)}
    # a 12-step way (9 is the optimum): scrubbed from the stove's far side, reached round
    actions = [names[name] for name in (
        'move_up', 'move_left', 'open_door', 'get_cleaning_cloth', 'get_cleaning_product',
        'close_door', 'move_right', 'move_down', 'move_right', 'move_down', 'scrub',
        'rinse_and_dry')]
    states = [world.initial_state()]
    for action in actions:
        states.append(world.step(states[-1], action)[0])
    assert task.holds(world.facts(states[-1]))
    own = rows_of(world, [(s, a, n, i == len(actions) - 1) for i, (s, a, n) in
                          enumerate(zip(states, actions, states[1:]))], task.id)
    others = rows_of(world, [(world.encode(cell), a, world.step(world.encode(cell), a)[0],
                              False) for cell in sorted(world.layout.reachable)
                             for a in range(NUM_ACTIONS)], task.id)
    every = {name: np.concatenate([own[name], others[name]]) for name in own}
    optimal = Planner(world).distance(world.initial_state(), task.id)
    lengths = []
    for model in (StoredModel(own), StoredModel(own, every)):
        step, _ = counted_step(world, task)
        shortener = WayShortener(model, step, observer(world, task), 10_000, move_pairs=True)
        found = shortener.shorten(states, actions)
        assert replayed(world, task, *found)
        lengths.append(len(found[1]))
    assert lengths == [len(actions), optimal] and optimal < len(actions)
    assert StoredModel(own, every).goal_flags == StoredModel(own).goal_flags


def test_the_edits_move_one_step_or_two_consecutive_steps_and_drop_one(world):
    steps = [('cell', action, ()) for action in 'abcd']
    candidates = WayShortener(None, None, None, 0, move_pairs=True).edits(steps)
    orders = [''.join(a for _, a, _ in candidate) for _, candidate in candidates]
    singles = {''.join(a for _, a, _ in candidate)
               for _, candidate in WayShortener(None, None, None, 0).edits(steps)}
    assert singles < set(orders) and 'cdab' not in singles
    assert orders[0] == 'abcd'
    assert {'cdab', 'acdb', 'bcad'} <= set(orders)  # pairs moved as one
    assert {order for order in orders if len(order) == 3} == {'bcd', 'acd', 'abd', 'abc'}
    assert [dropped for dropped, _ in candidates if dropped] == [(a, ()) for a in 'abcd']


def test_an_optimal_way_is_kept_and_the_budget_bounds_the_tries(world):
    task = world.recipes.task('clean_stove')
    plan = Planner(world).plan(world.initial_state(), task)
    graph = every_transition(world)
    step, calls = counted_step(world, task)
    shortener = WayShortener(graph, step, observer(world, task), budget=10_000)
    kept = shortener.shorten(list(plan.states), list(plan.actions))
    assert kept == (list(plan.states), list(plan.actions))
    assert shortener.used > 0  # the drops were tried, and failed
    _, states, actions, _, tight, calls = padded_stove(world, budget=7)
    found_states, found_actions = tight.shorten(states, actions)
    assert tight.used == len(calls) <= 7
    assert replayed(world, task, found_states, found_actions)


def test_a_fact_step_made_needless_is_skipped_and_a_broken_route_ends_the_try(world):
    task, states, actions, _, shortener, _ = padded_stove(world)
    step = shortener.step
    steps = shortener.fact_steps(states, actions)
    fire_on = [a for _, a, _ in steps].index(Action.TURN_ON_FIRE)
    found = shortener.execute(states[0], steps[:fire_on] + steps[fire_on + 1:])
    assert found is not None and Action.TURN_OFF_FIRE not in found[1]
    assert replayed(world, task, *found)
    start = world.initial_state()
    bump = next(a for a in range(4) if world.step(start, a)[0] == start)
    away = next(a for a in range(4) if world.step(start, a)[0] != start)
    target = world.cell(world.step(start, away)[0])
    wrong = StoredModel(rows_of(world, [(start, 4, start, False)]))
    wrong.moves[world.cell(start)] = {bump: target}  # a move the world does not have
    lost = WayShortener(wrong, step, observer(world, task), budget=10_000)
    assert lost.execute(start, [(target, Action.OPEN_DOOR, ())]) is None
    assert lost.used == 1


def cabinet_cells(world) -> tuple:
    """The cabinet's cells: (distance, opens, nearest).

    The walking distance from the start per floor cell, whether the cabinet door opens from
    a cell, and the nearest cell it opens from.
    """
    start = world.initial_state()
    walk = Planner(world).walk
    distance = {c: len(walk(world.cell(start), c)) for c in world.layout.reachable}

    def opens(cell):
        state = world.encode(cell)
        return world.step(state, Action.OPEN_DOOR)[0] != state
    return distance, opens, min((c for c in distance if opens(c)), key=distance.get)


def test_a_likely_cell_is_tried_and_refuted_where_the_action_worked_from_those_facts(world):
    task = world.recipes.task('clean_stove')
    start = world.initial_state()
    distance, opens, cabinet = cabinet_cells(world)
    near = min((c for c in distance if not opens(c)), key=distance.get)
    assert distance[near] < distance[cabinet]
    door, open_bits = world.encode(cabinet), 1  # cabinet_door_open is fact 0
    claims = [(door, Action.OPEN_DOOR, world.encode(cabinet, open_bits)),
              (world.encode(cabinet, open_bits), Action.CLOSE_DOOR, door),
              (world.encode(near, open_bits), Action.CLOSE_DOOR, world.encode(near))]  # untrue
    model = every_transition(world, actions=range(4), extra=claims)
    assert model.likely_cells(Action.OPEN_DOOR) == {cabinet, near}
    step, _ = counted_step(world, task)
    shortener = WayShortener(model, step, observer(world, task), budget=10_000)
    wanted = [(cabinet, Action.OPEN_DOOR, ((0, 1),))]
    _, (planned,) = shortener.plan(world.cell(start), wanted)
    assert planned[0] == near  # nearer, and likely
    assert shortener.execute(start, [planned]) is None
    assert shortener.refuted == {(near, Action.OPEN_DOOR)}
    _, (planned,) = shortener.plan(world.cell(start), wanted)
    assert planned[0] == cabinet
    found = shortener.execute(start, [planned])
    assert found is None and shortener.used == distance[near] + 1 + distance[cabinet] + 1


def way_rows(world, task, actions) -> tuple:
    """(states, rows) of ``actions`` from the start, which reach ``task``'s goal."""
    states = [world.initial_state()]
    for action in actions:
        states.append(world.step(states[-1], action)[0])
    assert task.holds(world.facts(states[-1]))
    return states, rows_of(world, [(s, a, n, i == len(actions) - 1) for i, (s, a, n) in
                                   enumerate(zip(states, actions, states[1:]))], task.id)


def with_every_move(world, rows, task) -> dict:
    """``rows`` and the four moves from every floor cell (no other action's cells)."""
    moves = rows_of(world, [(world.encode(cell), a, world.step(world.encode(cell), a)[0], False)
                            for cell in sorted(world.layout.reachable) for a in range(4)],
                    task.id)
    return {name: np.concatenate([rows[name], moves[name]]) for name in rows}


def test_near_cells_add_the_cells_one_known_move_from_an_actions_own(world):
    task = world.recipes.task('clean_stove')
    start = world.initial_state()
    door = world.cell(start)
    rows = rows_of(world, [(start, Action.OPEN_DOOR, start | 1, False)], task.id)
    every = with_every_move(world, rows, task)
    plain, near = StoredModel(rows, every), StoredModel(rows, every, near_cells=True)
    assert plain.likely_cells(Action.OPEN_DOOR) == {door}
    x, y = door
    expected = {door} | {c for c in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1))
                         if c in world.layout.reachable}
    assert near.likely_cells(Action.OPEN_DOOR) == expected != {door}
    assert near.neighbours(door) == expected - {door}


def test_steps_taken_from_far_sides_are_moved_to_near_ones_only_with_near_cells(world):
    task = world.recipes.task('make_pancakes')
    names = {name: action for action, name in enumerate(ACTION_NAMES)}
    # a 20-step way a run found (16 is the optimum): the frying pan and the eggs fetched one
    # cell further along their cupboards than needed
    actions = [names[name] for name in (
        'move_up', 'move_right', 'get_frying_pan', 'move_left', 'move_left', 'open_door',
        'get_milk', 'get_pancake_mix', 'move_left', 'get_eggs', 'move_right', 'close_door',
        'move_right', 'whisk', 'move_down', 'add_and_mix', 'turn_on_fire', 'heat_up', 'flip',
        'turn_off_fire')]
    states, own = way_rows(world, task, actions)
    every = with_every_move(world, own, task)
    lengths = []
    for near_cells in (False, True):
        step, calls = counted_step(world, task)
        shortener = WayShortener(StoredModel(own, every, near_cells=near_cells), step,
                                 observer(world, task), 10_000, move_pairs=True)
        found = shortener.shorten(states, actions)
        assert replayed(world, task, *found) and shortener.used == len(calls)
        lengths.append(len(found[1]))
    optimal = Planner(world).distance(world.initial_state(), task.id)
    assert lengths == [len(actions), optimal] and optimal < len(actions)
    assert shortener.refuted  # guesses failed on the way, and were dropped


def test_a_near_guess_that_fails_is_refuted_and_taken_from_the_actions_own_cell(world):
    task = world.recipes.task('clean_stove')
    start = world.initial_state()
    distance, opens, cabinet = cabinet_cells(world)
    door = world.encode(cabinet)
    rows = rows_of(world, [(door, Action.OPEN_DOOR, world.encode(cabinet, 1), False)], task.id)
    model = StoredModel(rows, with_every_move(world, rows, task), near_cells=True)
    guesses = {c for c in model.neighbours(cabinet)
               if not opens(c) and distance[c] < distance[cabinet]}
    assert guesses  # nearer cells where the door does not open
    step, _ = counted_step(world, task)
    shortener = WayShortener(model, step, observer(world, task), budget=10_000)
    wanted = [(cabinet, Action.OPEN_DOOR, ((0, 1),))]
    for _ in guesses:
        _, (planned,) = shortener.plan(world.cell(start), wanted)
        assert planned[0] in guesses
        used = shortener.used
        assert shortener.execute(start, [planned]) is None  # the door opened: not the goal
        # and the step was taken from the cabinet's own cell after the guess failed
        assert shortener.used - used == distance[planned[0]] + 1 + len(
            Planner(world).walk(planned[0], cabinet)) + 1
    assert shortener.refuted == {(cell, Action.OPEN_DOOR) for cell in guesses}
    _, (planned,) = shortener.plan(world.cell(start), wanted)
    assert planned[0] == cabinet


def test_a_near_guess_is_not_refuted_where_the_actions_own_cell_fails_too(world):
    task = world.recipes.task('clean_stove')
    start = world.initial_state()
    distance, opens, cabinet = cabinet_cells(world)
    opened = world.step(world.encode(cabinet), Action.OPEN_DOOR)[0]
    cloth = world.step(opened, Action.GET_CLEANING_CLOTH)[0]
    assert cloth != opened  # the cloth is taken from the open cabinet
    rows = rows_of(world, [(opened, Action.GET_CLEANING_CLOTH, cloth, False)], task.id)
    model = StoredModel(rows, with_every_move(world, rows, task), near_cells=True)
    refuted = {((0, 0), Action.FLIP)}  # the caller's, kept across shortenings
    step, _ = counted_step(world, task)
    shortener = WayShortener(model, step, observer(world, task), 10_000, refuted=refuted)
    wanted = [(cabinet, Action.GET_CLEANING_CLOTH, ())]
    _, (planned,) = shortener.plan(world.cell(start), wanted)
    assert planned[0] != cabinet  # a nearer guess
    assert shortener.execute(start, [planned]) is None  # the door is shut: fails at both
    assert shortener.refuted is refuted and refuted == {((0, 0), Action.FLIP)}

"""The world's transition function: canonical sequences, rewards, encoding, memoisation."""

import numpy as np
import pytest
import yaml

from kitchen_sim import paths, Planner, World
from kitchen_sim.rules import MOVE_ACTIONS, Recipes
from kitchen_sim.vocabulary import Action, OBS_SIZE, OBSERVED_FACTS, REWARD_ADEQUATE, \
    REWARD_BUMP, REWARD_INADEQUATE, REWARD_MOVE


def run(world, state, actions):
    """Step through ``actions``; return the states and the (reward, adequate) pairs."""
    states, outcomes = [state], []
    for action in actions:
        state, reward, adequate = world.step(state, action)
        states.append(state)
        outcomes.append((reward, adequate))
    return states, outcomes


@pytest.mark.parametrize('layout', ['compact_kitchen', 'open_house'])
def test_canonical_sequences_complete_their_task_from_every_kitchen_cell(layout, canonical):
    world = World.load(layout)
    planner = Planner(world)
    for task in world.recipes.tasks:
        for cell in world.layout.kitchen_cells():
            actions = canonical(world, planner, task, cell)
            states, outcomes = run(world, world.initial_state(cell), actions)
            assert all(adequate for _, adequate in outcomes), (task.name, cell)
            reached = [task.holds(world.facts(s)) for s in states]
            assert reached == [False] * len(actions) + [True], (task.name, cell)
            for action, (reward, _) in zip(actions, outcomes):
                assert reward == (REWARD_MOVE if action in MOVE_ACTIONS else REWARD_ADEQUATE)


def test_bumps_and_inadequate_actions_cost_three_and_change_nothing(world):
    start = world.initial_state((1, 2))  # top-left corner of the compact kitchen
    assert world.step(start, Action.MOVE_LEFT) == (start, REWARD_BUMP, False)
    assert world.step(start, Action.MOVE_UP) == (start, REWARD_BUMP, False)  # the cabinet
    assert world.step(start, Action.GET_TEA) == (start, REWARD_INADEQUATE, False)  # door shut
    assert world.step(start, Action.OPEN_TAP) == (start, REWARD_INADEQUATE, False)  # no sink
    opened, reward, adequate = world.step(start, Action.OPEN_DOOR)
    assert (reward, adequate) == (REWARD_ADEQUATE, True)
    assert world.fact_names(opened) == ['cabinet_door_open']
    assert world.step(opened, Action.OPEN_DOOR) == (opened, REWARD_INADEQUATE, False)
    moved, reward, adequate = world.step(start, Action.MOVE_RIGHT)
    assert (world.cell(moved), reward, adequate) == ((2, 2), REWARD_MOVE, True)


def test_state_encoding_round_trips(world):
    for cell in world.layout.reachable:
        for bits in (0, 1, world.fact_mask):
            state = world.encode(cell, bits)
            assert world.cell(state) == cell and world.facts(state) == bits


def test_step_is_memoised_and_deterministic(world):
    actions = np.random.default_rng(1).integers(0, 29, 2000).tolist()

    def rollout(w):
        state, out = w.initial_state(), []
        for action in actions:
            out.append(w.step(state, action))
            state = out[-1][0]
        return out

    warm = rollout(world)
    assert rollout(world) == warm  # answered from the cache
    assert rollout(World.load()) == warm  # computed afresh


def test_observation_layout(world):
    state = world.encode((4, 3), world.recipes.fact_mask('fire_on')
                         | world.recipes.fact_mask('saucepan_full'))
    obs = world.observe(state, 6)
    assert obs.shape == (OBS_SIZE,) == (29,) and obs.dtype == np.float32
    assert obs[:2].tolist() == [4, 3]
    flags = obs[2:24]
    assert flags.sum() == 2 and flags[14] == flags[18] == 1  # fire_on, saucepan_full
    assert obs[24:].tolist() == [0, 0, 1, 1, 0]  # task 6, most significant bit first
    obs[0] = 99  # the caller's copy; the world's cache is untouched
    assert world.observe(state, 6)[0] == 4


def test_hidden_facts_of_a_recipe_file_stay_out_of_the_observation(world):
    with open(paths.config_dir() / 'recipes.yaml', encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    data.pop('fragments')
    data['hidden_facts'] = ['lid_on']
    hidden = World(world.layout, Recipes.from_dict(data))
    lid = hidden.recipes.fact_mask('lid_on')
    assert lid == 1 << len(OBSERVED_FACTS)
    state = hidden.encode((4, 3), lid | hidden.recipes.fact_mask('fire_on'))
    assert hidden.observe(state, 6).tolist() == world.observe(
        world.encode((4, 3), world.recipes.fact_mask('fire_on')), 6).tolist()


def test_goals_met_names_the_completed_tasks(world, planner):
    plan = planner.plan(world.initial_state(), 'make_soup')
    assert world.goals_met(plan.states[-1]) == ['make_soup']
    assert world.goals_met(plan.states[-2]) == []


def test_adequate_mask_agrees_with_step(world, planner):
    for state in planner.plan(world.initial_state(), 'make_pasta').states:
        mask = world.adequate_mask(state)
        assert mask.dtype == bool and mask.shape == (29,)
        assert mask.tolist() == [world.step(state, a)[2] for a in range(29)]


def test_variants_at_two_appliances_must_exclude_where_both_are_in_reach(tmp_path):
    """In the open house (9, 1) touches sink and stove; in the compact kitchen no cell does."""
    with open(paths.config_dir() / 'recipes.yaml', encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    data.pop('fragments')
    data['actions']['turn_on_fire'].append(
        {'at': 'sink', 'requires': {'fire_on': False}, 'sets': {'fire_on': True}})
    path = tmp_path / 'recipes.yaml'
    path.write_text(yaml.safe_dump(data))
    World.load('compact_kitchen', path)
    with pytest.raises(ValueError, match=r'both usable from \(9, 1\)'):
        World.load('open_house', path)


def test_the_batter_is_visible_at_every_stage(world):
    """The batter's content and stage are in the observation from the fetch to the flip.

    has_* say what is in it; whisked, the frying pan off the hand (on the stove) and heated_up
    tell the stages apart; a later ingredient un-whisks a bowl still in hand and goes straight
    into batter already on the stove.
    """
    # (2, 2) is by the cabinet, (3, 2) by the pan shelf, (3, 3) by the stove
    actions = [Action.OPEN_DOOR, Action.GET_EGGS, Action.MOVE_RIGHT, Action.WHISK,
               Action.GET_FRYING_PAN, Action.WHISK, Action.MOVE_LEFT, Action.GET_MILK,
               Action.MOVE_RIGHT, Action.WHISK, Action.WHISK, Action.MOVE_DOWN,
               Action.TURN_ON_FIRE, Action.ADD_AND_MIX]
    states, outcomes = run(world, world.initial_state((2, 2)), [int(a) for a in actions])
    facts = [set(world.fact_names(s)) for s in states]
    assert outcomes[3] == (REWARD_INADEQUATE, False)  # whisking needs the frying pan
    assert {'has_eggs', 'whisked', 'frying_pan_in_hand'} <= facts[6]
    assert {'has_eggs', 'has_milk'} <= facts[8] and 'whisked' not in facts[8]
    assert {'has_eggs', 'has_milk', 'whisked'} <= facts[10]
    assert outcomes[10] == (REWARD_INADEQUATE, False)  # nothing new to whisk
    poured = facts[14]
    assert {'has_eggs', 'has_milk', 'whisked'} <= poured and 'frying_pan_in_hand' not in poured
    # an ingredient fetched after the pour goes into the batter, which stays whisked
    later = [Action.MOVE_UP, Action.MOVE_LEFT, Action.GET_PANCAKE_MIX, Action.MOVE_RIGHT,
             Action.GET_FRYING_PAN, Action.MOVE_DOWN, Action.FLIP, Action.HEAT_UP, Action.FLIP]
    more, outcomes = run(world, states[-1], [int(a) for a in later])
    facts = [set(world.fact_names(s)) for s in more]
    assert {'has_pancake_mix', 'whisked'} <= facts[3] and 'frying_pan_in_hand' not in facts[3]
    assert outcomes[4] == (REWARD_INADEQUATE, False)  # the pan is on the stove
    assert outcomes[6] == (REWARD_INADEQUATE, False)  # not heated yet
    assert 'heated_up' in facts[8] and 'frying_pan_in_hand' not in facts[8]
    assert {'heated_up', 'frying_pan_in_hand', 'whisked'} <= facts[9]
    stages = (states[6], states[8], states[14], more[3], more[8], more[9])
    observations = {world.observe(s, 0).tobytes() for s in stages}
    assert len(observations) == 6
    assert world.step(more[-1], int(Action.ADD_AND_MIX))[2] is False  # no second pour

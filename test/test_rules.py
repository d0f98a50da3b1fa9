"""Recipes: the shipped rules compile as specified; broken recipe files are refused by name."""

import copy

import pytest
import yaml

from kitchen_sim import paths
from kitchen_sim.rules import DO_NOTHING, Recipes
from kitchen_sim.vocabulary import ACTION_NAMES, OBSERVED_FACTS

KITCHEN_TASKS = ('clean_stove', 'make_tea', 'make_soup', 'make_pasta', 'make_omelette',
                 'make_pancakes')


@pytest.fixture(scope='module')
def recipe_data():
    with open(paths.config_dir() / 'recipes.yaml', encoding='utf-8') as stream:
        return yaml.safe_load(stream)


def test_task_ids_and_canonical_lengths_follow_the_task_table():
    recipes = Recipes.load()
    assert [(t.id, t.name) for t in recipes.tasks] == list(enumerate(KITCHEN_TASKS, 1))
    lengths = {t.name: len(t.canonical_actions) for t in recipes.tasks}
    assert lengths == {'clean_stove': 6, 'make_tea': 11, 'make_soup': 8, 'make_pasta': 15,
                       'make_omelette': 10, 'make_pancakes': 12}


def test_observed_facts_come_first_in_observation_order():
    recipes = Recipes.load()
    assert recipes.facts[:len(OBSERVED_FACTS)] == OBSERVED_FACTS


def test_task_lookup_by_name_id_and_digit_string():
    recipes = Recipes.load()
    assert recipes.task('make_tea') is recipes.task(2) is recipes.task('2')
    assert recipes.task(0) is recipes.task('do_nothing') is DO_NOTHING


@pytest.mark.parametrize('bad', ['make_coffee', 7, 32, -1, True, 2.0, None, '', [2]])
def test_unknown_task_is_a_value_error(bad):
    with pytest.raises(ValueError, match='unknown task'):
        Recipes.load().task(bad)


def test_variants_of_one_action_exclude_each_other():
    for per_action in Recipes.load().variants:
        for i, first in enumerate(per_action):
            for second in per_action[i + 1:]:
                assert first.excludes(second)


def test_every_goal_excludes_the_goals_of_the_other_kitchen_tasks():
    """So that completing one chore never completes the intended other one."""
    tasks = Recipes.load().tasks
    for first in tasks:
        for second in tasks:
            if first is not second:
                shared = first.goal_mask & second.goal_mask
                differ = (first.goal_value ^ second.goal_value) & shared
                extra = second.goal_mask & ~first.goal_mask
                assert differ or extra, (first.name, second.name)


def _variant(data, action, index=0):
    return data['actions'][action][index]


BROKEN = {
    'unknown top-level key': (lambda d: d.update(rewards={}), 'unknown keys'),
    'unknown action': (lambda d: d['actions'].update(teleport=d['actions']['fill']),
                       "unknown action 'teleport'"),
    'rules for a move': (lambda d: d['actions'].update(move_up=d['actions']['fill']),
                         'move_up is a move'),
    'unknown fact in requires': (lambda d: _variant(d, 'fill')['requires'].update(
        kettle_on=True), "unknown fact 'kettle_on'"),
    'unknown fact in a goal': (lambda d: d['tasks']['make_tea']['goal'].update(
        tea_hot=True), "unknown fact 'tea_hot'"),
    'non-boolean value': (lambda d: _variant(d, 'fill')['requires'].update(tap_open='yes'),
                          'must be true or false'),
    'unknown appliance': (lambda d: _variant(d, 'fill').update(at='fridge'), '`at` must be'),
    'unknown variant key': (lambda d: _variant(d, 'fill').update(cost=2), 'unknown keys'),
    'variant without effect': (lambda d: _variant(d, 'fill').pop('sets'), 'has no effect'),
    'contradictory variant': (lambda d: _variant(d, 'open_tap').update(
        requires={'tap_open': True}), 'contradictory'),
    'non-exclusive variants': (lambda d: d['actions']['heat_up'][1].pop('unless'),
                               'variants 0 and 1 can both match'),
    'unless that always blocks': (lambda d: d['actions']['heat_up'][1].update(
        unless={'fire_on': True}), 'requires everything its `unless` names'),
    'goal nothing can reach': (lambda d: d['actions'].pop('rinse_and_dry'),
                               r"clean_stove: unreachable goal: no rule ever makes \['rinsed'\]"),
    'duplicate task id': (lambda d: d['tasks']['make_tea'].update(id=1),
                          'id 1 already used by clean_stove'),
    'task id out of range': (lambda d: d['tasks']['make_tea'].update(id=32), 'id must be'),
    'task id not an int': (lambda d: d['tasks']['make_tea'].update(id='2'), 'id must be'),
    'task named do_nothing': (lambda d: d['tasks'].update(
        do_nothing=d['tasks'].pop('make_tea')), 'lower_snake_case'),
    'empty goal': (lambda d: d['tasks']['make_tea'].update(goal={}), 'goal must be'),
    'canonical move': (lambda d: d['tasks']['make_tea']['canonical'].append(
        ['stove', ['move_up']]), "'move_up' is not a non-move"),
    'hidden fact shadows a flag': (lambda d: d.update(hidden_facts=['fire_on']),
                                   'declared twice'),
    'no tasks': (lambda d: d.update(tasks={}), 'tasks must be'),
}


@pytest.mark.parametrize('case', sorted(BROKEN))
def test_broken_recipes_are_refused_by_name(case, recipe_data, tmp_path):
    mutate, message = BROKEN[case]
    data = copy.deepcopy(recipe_data)
    data.pop('fragments')  # safe_load already merged the anchors into the goals
    mutate(data)
    path = tmp_path / 'recipes.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match=message):
        Recipes.load(path)


def test_recipe_yaml_syntax_error_is_a_value_error(tmp_path):
    path = tmp_path / 'recipes.yaml'
    path.write_text('actions: {fill: [\n')
    with pytest.raises(ValueError, match='malformed YAML'):
        Recipes.load(path)


def test_extra_task_file_must_not_redefine_or_add_rules(tmp_path):
    path = tmp_path / 'tea_again.yaml'
    path.write_text(yaml.safe_dump({'tasks': {'make_tea': {'id': 9, 'goal': {'has_tea': True}}}}))
    with pytest.raises(ValueError, match="task 'make_tea' already defined"):
        Recipes.load(extra_tasks=[path])
    tea_only = {'id': 2, 'goal': {'has_tea': True}}
    path.write_text(yaml.safe_dump({'tasks': {'get_tea_only': tea_only}}))
    with pytest.raises(ValueError, match='id 2 already used by make_tea'):
        Recipes.load(extra_tasks=[path])
    path.write_text(yaml.safe_dump({'actions': {}, 'tasks': {}}))
    with pytest.raises(ValueError, match='expected only `tasks`'):
        Recipes.load(extra_tasks=[path])
    with pytest.raises(ValueError, match='unknown tasks'):
        Recipes.load(extra_tasks=['no_such_task_file'])


def test_action_names_in_recipes_cover_every_non_move():
    recipes = Recipes.load()
    for index, name in enumerate(ACTION_NAMES):
        assert bool(recipes.variants[index]) == (index >= 4), name


def test_the_shipped_rules_are_fully_observable():
    """No hidden facts: the 22 flags are the whole world state, so every task is observable."""
    recipes = Recipes.load(extra_tasks=['make_boiled_water'])
    assert recipes.facts == OBSERVED_FACTS
    assert all(recipes.hidden_dependencies(t) == () for t in recipes.tasks)


def test_a_hidden_fact_read_on_the_way_to_a_goal_is_a_dependency():
    data = {'hidden_facts': ['lid_on'],
            'actions': {'open_door': [{'at': 'cabinet', 'requires': {'lid_on': False},
                                       'sets': {'cabinet_door_open': True}}],
                        'close_door': [{'at': 'cabinet', 'sets': {'lid_on': True}}],
                        'scrub': [{'at': 'stove', 'requires': {'cabinet_door_open': True},
                                   'sets': {'stove_cleaned': True}}]},
            'tasks': {'door': {'id': 1, 'goal': {'cabinet_door_open': True}},
                      'scrubbed': {'id': 2, 'goal': {'stove_cleaned': True}},
                      'lid': {'id': 3, 'goal': {'lid_on': True}}}}
    recipes = Recipes.from_dict(data)
    assert [recipes.hidden_dependencies(t) for t in recipes.tasks] == [
        ('lid_on',), ('lid_on',), ('lid_on',)]
    data['actions']['open_door'][0].pop('requires')
    recipes = Recipes.from_dict(data)
    assert [recipes.hidden_dependencies(t) for t in recipes.tasks] == [(), (), ('lid_on',)]

"""The task-file format: fragments across files, composite goals, strict and precise errors."""

import re

import pytest
import yaml

from kitchen_sim import paths, Planner, World
from kitchen_sim.layout import Layout
from kitchen_sim.rules import Recipes
from kitchen_sim.yaml_files import read_yaml

TEA_AND_STOVE = """\
tasks:
  tea_and_clean_stove:
    id: 9
    description: tea made and the stove cleaned, the kitchen left safe
    goal: {all_of: [make_tea, clean_stove]}
    canonical:
      - [cabinet, [open_door, get_tea, get_cleaning_cloth, get_cleaning_product, close_door]]
      - [pan_shelf, [get_saucepan]]
      - [sink, [open_tap, fill, close_tap]]
      - [stove, [turn_on_fire, heat_up, add_and_mix, turn_off_fire, scrub, rinse_and_dry]]
"""


def write(tmp_path, text, name='chore.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_goal_can_combine_tasks_and_it_plans(tmp_path):
    path = write(tmp_path, TEA_AND_STOVE)
    recipes = Recipes.load(extra_tasks=[path])
    combined = recipes.task('tea_and_clean_stove')
    tea, stove = recipes.task('make_tea'), recipes.task('clean_stove')
    assert combined.goal_mask == tea.goal_mask | stove.goal_mask
    assert combined.goal_value == tea.goal_value | stove.goal_value
    world = World(Layout.load(), recipes)
    plan = Planner(world).plan(world.initial_state(), combined)
    assert plan is not None
    assert world.goals_met(plan.states[-1])[:2] == ['clean_stove', 'make_tea']


def test_a_fragment_of_the_shipped_recipes_is_usable_from_a_task_file(tmp_path):
    path = write(tmp_path, 'tasks:\n  fetch_tea:\n    id: 12\n'
                           '    goal: {all_of: [safe_kitchen], has_tea: true}\n')
    task = Recipes.load(extra_tasks=[path]).task('fetch_tea')
    explicit = Recipes.load(extra_tasks=[{'tasks': {'fetch_tea': {'id': 12, 'goal': {
        'has_tea': True, 'cabinet_door_open': False, 'tap_open': False, 'fire_on': False}}}}])
    assert (task.goal_mask, task.goal_value) == (explicit.task('fetch_tea').goal_mask,
                                                 explicit.task('fetch_tea').goal_value)


def test_a_task_file_may_declare_fragments_for_another_file(tmp_path):
    fragments = write(tmp_path, 'fragments:\n  tea_in_hand: {has_tea: true}\n', 'frag.yaml')
    chore = write(tmp_path, 'tasks:\n  fetch_tea:\n    id: 12\n'
                            '    goal: {all_of: [tea_in_hand, safe_kitchen]}\n')
    task = Recipes.load(extra_tasks=[fragments, chore]).task('fetch_tea')
    assert task.holds(Recipes.load().fact_mask('has_tea'))


def test_a_single_path_is_one_task_file(tmp_path):
    path = write(tmp_path, TEA_AND_STOVE)
    assert Recipes.load(extra_tasks=str(path)).task(9).name == 'tea_and_clean_stove'


def test_task_definitions_load_again_as_a_task_file(tmp_path):
    recipes = Recipes.load(extra_tasks=[write(tmp_path, TEA_AND_STOVE), 'make_boiled_water'])
    definitions = recipes.task_definitions(['tea_and_clean_stove', 'make_boiled_water'])
    again = Recipes.load(extra_tasks=[yaml.safe_load(yaml.safe_dump(definitions))])
    assert again.tasks == recipes.tasks


def test_a_duplicate_key_is_refused_with_its_line(tmp_path):
    path = write(tmp_path, 'tasks:\n  fetch_tea:\n    id: 12\n    goal: {has_tea: true}\n'
                           '  fetch_tea:\n    id: 13\n    goal: {has_tea: true}\n')
    message = r"(?s)chore.yaml: malformed YAML: .*duplicate key 'fetch_tea' on line 5 \(first"
    with pytest.raises(ValueError, match=message + r' on line 2\)'):
        Recipes.load(extra_tasks=[path])
    layout = write(tmp_path, 'name: x\nname: y\n', 'layout.yaml')
    with pytest.raises(ValueError, match=r"(?s)layout .*duplicate key 'name'"):
        Layout.load(layout)


def test_a_merge_key_may_still_be_overridden(tmp_path):
    path = write(tmp_path, 'base: &base {a: 1, b: 2}\nderived: {<<: *base, b: 3}\n')
    assert read_yaml(path)['derived'] == {'a': 1, 'b': 3}


BROKEN_TASK_FILES = {
    'bad id': ('id: 0\n    goal: {has_tea: true}', r'task fetch_tea: id must be an integer'),
    'unknown fact': ('id: 12\n    goal: {has_coffee: true}', "unknown fact 'has_coffee'"),
    'unknown all_of name': ('id: 12\n    goal: {all_of: [make_coffee]}',
                            "all_of: 'make_coffee' is no task or fragment"),
    'all_of not a list': ('id: 12\n    goal: {all_of: make_tea}',
                          "all_of must be a list of task or fragment names, got 'make_tea'"),
    'contradiction': ('id: 12\n    goal: {all_of: [make_tea], saucepan_in_hand: false}',
                      'contradictory goal: saucepan_in_hand is true in make_tea but false in '
                      'its own facts'),
    'misspelt appliance': ('id: 12\n    goal: {has_tea: true}\n'
                           '    canonical: [[cabnet, [open_door, get_tea]]]',
                           "canonical step 0: unknown appliance 'cabnet'; one of"),
    'canonical as a string': ('id: 12\n    goal: {has_tea: true}\n    canonical: open_door',
                              'canonical must be a list'),
    'inadequate canonical action': ('id: 12\n    goal: {has_tea: true}\n'
                                    '    canonical: [[cabinet, [get_tea]]]',
                                    r'canonical step 0: get_tea at the cabinet changes nothing'),
    'canonical short of the goal': ('id: 12\n    goal: {has_tea: true, cabinet_door_open: false}'
                                    '\n    canonical: [[cabinet, [open_door, get_tea]]]',
                                    r"ends without the goal: \['cabinet_door_open: false'\]"),
    'unknown task key': ('id: 12\n    goal: {has_tea: true}\n    reward: 5',
                         r"expected a mapping with keys .*got \['reward'\]"),
}


@pytest.mark.parametrize('case', sorted(BROKEN_TASK_FILES))
def test_a_broken_task_file_names_the_file_the_task_and_the_key(case, tmp_path):
    body, message = BROKEN_TASK_FILES[case]
    path = write(tmp_path, f'tasks:\n  fetch_tea:\n    {body}\n')
    with pytest.raises(ValueError) as error:
        Recipes.load(extra_tasks=[path])
    text = str(error.value)
    assert text.startswith(f'task file {path}: task fetch_tea: '), text
    assert re.search(message, text), text


def test_a_goal_cycle_is_refused(tmp_path):
    path = write(tmp_path, 'fragments:\n  a: {all_of: [b]}\n  b: {all_of: [a]}\n'
                           'tasks:\n  loop:\n    id: 12\n    goal: {all_of: [a]}\n')
    with pytest.raises(ValueError, match=r'fragment a: all_of goes round in a circle: a -> b'
                                         r' -> a'):
        Recipes.load(extra_tasks=[path])


def test_a_fragment_defined_twice_names_both_files(tmp_path):
    path = write(tmp_path, 'fragments:\n  safe_kitchen: {fire_on: false}\n')
    with pytest.raises(ValueError, match=r"fragment 'safe_kitchen' already defined in "
                                         r'recipes .*recipes.yaml'):
        Recipes.load(extra_tasks=[path])


SHIPPED_TASK_FILES = sorted(p.stem for p in (paths.config_dir() / 'tasks').glob('*.yaml'))


@pytest.mark.parametrize('name', SHIPPED_TASK_FILES)
def test_every_shipped_task_file_loads_plans_and_its_canonical_reaches_the_goal(
        name, canonical):
    recipes = Recipes.load(extra_tasks=[name])
    world = World(Layout.load(), recipes)
    planner = Planner(world)
    for task in recipes.tasks[len(Recipes.load().tasks):]:
        state = world.initial_state()
        for action in canonical(world, planner, task):
            state, _, adequate = world.step(state, action)
            assert adequate
        assert task.holds(world.facts(state))
        assert len(planner.plan(world.initial_state(), task).non_move_actions) \
            <= len(task.canonical_actions)

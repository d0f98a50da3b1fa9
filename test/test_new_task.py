"""A chore added as data only: registered, planned and completed, with no code change."""

import gymnasium
import pytest
import yaml

import kitchen_sim  # noqa: F401  (registers KitchenSim-v0)
from kitchen_sim import Planner, World
from kitchen_sim.rules import Recipes
from kitchen_sim.vocabulary import OBS_SIZE, REWARD_TASK_DONE

FETCH_TEA = {'tasks': {'fetch_tea': {
    'id': 12,
    'description': 'bring the tea out of the cabinet and shut it',
    'goal': {'has_tea': True, 'cabinet_door_open': False},
    'canonical': [['cabinet', ['open_door', 'get_tea', 'close_door']]],
}}}


@pytest.fixture
def fetch_tea_file(tmp_path):
    path = tmp_path / 'fetch_tea.yaml'
    path.write_text(yaml.safe_dump(FETCH_TEA))
    return path


def complete_in_env(task, extra_tasks):
    env = gymnasium.make('KitchenSim-v0', task=task, extra_tasks=extra_tasks)
    obs, _ = env.reset(seed=0)
    world = env.unwrapped.world
    assert obs.shape == (OBS_SIZE,)
    plan = Planner(world).plan(env.unwrapped.state, task)
    assert plan is not None and len(plan) > 0
    for action in plan.actions[:-1]:
        _, reward, terminated, truncated, _ = env.step(action)
        assert reward <= 0 and not (terminated or truncated)
    obs, reward, terminated, truncated, info = env.step(plan.actions[-1])
    assert (reward, terminated, truncated) == (REWARD_TASK_DONE, True, False)
    assert task in info['goals_met']
    return world.recipes.task(task), obs


def test_a_task_file_registers_plans_and_completes(fetch_tea_file):
    recipes = Recipes.load(extra_tasks=[fetch_tea_file])
    assert recipes.task(12).name == 'fetch_tea'
    assert [t.name for t in recipes.tasks][:6] == [t.name for t in Recipes.load().tasks]
    task, obs = complete_in_env('fetch_tea', [fetch_tea_file])
    assert obs[24:].tolist() == [0, 1, 1, 0, 0]  # id 12 in the same five bits
    world = World.load(extra_tasks=[fetch_tea_file])
    planner = Planner(world)
    assert len(planner.plan(world.initial_state(), 'fetch_tea').non_move_actions) == \
        len(task.canonical_actions) == 3


def test_the_shipped_example_task(canonical):
    task, _ = complete_in_env('make_boiled_water', ['make_boiled_water'])
    assert task.id == 7
    world = World.load(extra_tasks=['make_boiled_water'])
    planner = Planner(world)
    state = world.initial_state()
    for action in canonical(world, planner, task):
        state, _, adequate = world.step(state, action)
        assert adequate
    assert world.goals_met(state) == ['make_boiled_water']


def test_without_the_file_the_task_is_unknown():
    with pytest.raises(ValueError, match='unknown task'):
        gymnasium.make('KitchenSim-v0', task='fetch_tea')


def test_a_broken_task_file_loads_nothing(fetch_tea_file, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({'tasks': {'brew': {'id': 13, 'goal': {'has_coffee': True}}}}))
    with pytest.raises(ValueError, match="unknown fact 'has_coffee'"):
        World.load(extra_tasks=[fetch_tea_file, bad])
    with pytest.raises(ValueError, match="unknown fact 'has_coffee'"):
        gymnasium.make('KitchenSim-v0', task='fetch_tea', extra_tasks=[fetch_tea_file, bad])
    assert len(Recipes.load().tasks) == 6

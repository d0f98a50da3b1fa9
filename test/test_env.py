"""The Gymnasium environment: API conformance, episodes, rewards, truncation, bad input."""

import itertools
import warnings

import gymnasium
from gymnasium.utils.env_checker import check_env
import numpy as np
import pytest

import kitchen_sim  # noqa: F401  (registers KitchenSim-v0)
from kitchen_sim import KitchenEnv, paths, Planner
from kitchen_sim.rules import MOVE_ACTIONS
from kitchen_sim.vocabulary import Action, REWARD_TASK_DONE

LAYOUTS = sorted(p.stem for p in (paths.config_dir() / 'layouts').glob('*.yaml'))


@pytest.mark.parametrize('layout', LAYOUTS)
@pytest.mark.parametrize('random_start', [False, True])
def test_passes_the_gymnasium_checker_without_warnings(layout, random_start):
    env = gymnasium.make('KitchenSim-v0', layout=layout, random_start=random_start)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        check_env(env.unwrapped)


def rollout(env, seed, steps=400):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    trace = [obs.tolist()]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        trace.append((obs.tolist(), reward, terminated, truncated, info['cell']))
        if terminated or truncated:
            trace.append(env.reset()[0].tolist())
    return trace


@pytest.mark.parametrize('random_start', [False, True])
def test_same_seed_same_rollout(random_start):
    first = rollout(gymnasium.make('KitchenSim-v0', random_start=random_start), 7)
    second = rollout(gymnasium.make('KitchenSim-v0', random_start=random_start), 7)
    assert first == second
    starts = {tuple(rollout(gymnasium.make('KitchenSim-v0', random_start=random_start),
                            seed, 0)[0][:2]) for seed in range(12)}
    assert (len(starts) > 1) == random_start


def play(env, actions):
    total, outcomes = 0.0, []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        outcomes.append((reward, terminated, truncated, info))
    return total, outcomes


def test_canonical_sequences_pay_exactly_the_reward_table(canonical):
    env = KitchenEnv()
    planner = Planner(env.world)
    for task in env.world.recipes.tasks:
        env.reset(options={'task': task.name})
        actions = canonical(env.world, planner, task)
        total, outcomes = play(env, actions)
        moves = sum(a in MOVE_ACTIONS for a in actions)
        for action, (reward, terminated, truncated, info) in zip(actions[:-1], outcomes):
            assert reward == (-0.1 if action in MOVE_ACTIONS else 0.0)
            assert not terminated and not truncated and info['adequate']
        reward, terminated, truncated, info = outcomes[-1]
        assert (reward, terminated, truncated) == (REWARD_TASK_DONE, True, False)
        assert info['goals_met'] == [task.name] and info['task_id'] == task.id
        assert total == pytest.approx(REWARD_TASK_DONE - 0.1 * moves, abs=1e-9)
        with pytest.raises(RuntimeError, match='reset'):
            env.step(0)


def test_completing_another_task_pays_nothing_and_goes_on(canonical):
    env = KitchenEnv()
    planner = Planner(env.world)
    tasks = env.world.recipes.tasks
    for intended, done in itertools.permutations(tasks, 2):
        env.reset(options={'task': intended.id})
        total, outcomes = play(env, canonical(env.world, planner, done))
        assert not any(terminated or truncated for _, terminated, truncated, _ in outcomes)
        assert all(reward <= 0 for reward, *_ in outcomes), (intended.name, done.name)
        assert outcomes[-1][3]['goals_met'] == [done.name]
        env.step(int(Action.MOVE_UP))  # the episode is still running


@pytest.mark.parametrize('task', ['make_pancakes', 'do_nothing'])
def test_truncated_at_exactly_1000_steps(task):
    env = gymnasium.make('KitchenSim-v0', task=task)
    env.reset(seed=0)
    for step in range(1, 1001):
        _, reward, terminated, truncated, _ = env.step(int(Action.CLOSE_TAP))
        assert reward == -3.0 and not terminated
        assert truncated == (step == 1000)


def test_do_nothing_has_id_zero_and_never_terminates():
    env = KitchenEnv(task=0)
    obs, info = env.reset()
    assert info['task'] == 'do_nothing' and obs[24:].sum() == 0


@pytest.mark.parametrize('action', [-1, 29, 1000])
def test_action_out_of_range_is_refused(action):
    env = KitchenEnv()
    env.reset()
    with pytest.raises(ValueError, match='outside 0..28'):
        env.step(action)


@pytest.mark.parametrize('action', [1.0, '3', True, np.bool_(False), None, np.float32(2),
                                    np.array([1, 2])])
def test_action_of_wrong_type_is_refused(action):
    env = KitchenEnv()
    env.reset()
    with pytest.raises(ValueError, match='must be an integer'):
        env.step(action)


def test_numpy_integer_actions_are_accepted():
    env = KitchenEnv()
    env.reset()
    for action in (np.int64(3), np.int8(1), np.array(2)):
        env.step(action)


@pytest.mark.parametrize('task', ['make_coffee', 7, 99, -3, 1.5, True])
def test_unknown_task_is_refused_and_nothing_changes(task):
    with pytest.raises(ValueError, match='unknown task'):
        gymnasium.make('KitchenSim-v0', task=task)
    env = KitchenEnv(task='make_tea')
    env.reset(seed=3)
    state = env.state
    with pytest.raises(ValueError, match='unknown task'):
        env.reset(options={'task': task})
    with pytest.raises(ValueError, match='unknown task'):
        env.set_task(task)
    assert env.task.name == 'make_tea' and env.state == state


def test_bad_constructor_and_reset_arguments_are_refused():
    with pytest.raises(ValueError, match='unknown layout'):
        KitchenEnv(layout='castle')
    with pytest.raises(ValueError, match='render_mode'):
        KitchenEnv(render_mode='human')
    with pytest.raises(ValueError, match='max_episode_steps'):
        KitchenEnv(max_episode_steps=0)
    with pytest.raises(ValueError, match='unknown reset options'):
        KitchenEnv().reset(options={'speed': 2})


def test_info_action_mask_lists_the_adequate_actions():
    env = KitchenEnv()
    _, info = env.reset()
    for action in [0, 3, 1, 10, 11, 5]:
        mask = info['action_mask']
        _, _, _, _, info = env.step(action)
        assert info['adequate'] == bool(mask[action])


def test_render_modes():
    env = KitchenEnv(render_mode='rgb_array')
    env.reset()
    image = env.render()
    assert image.dtype == np.uint8 and image.shape == (20 * 24, 20 * 24, 3)
    text = KitchenEnv(render_mode='ansi')
    text.reset()
    assert '@' in text.render() and 'make_pancakes' in text.render()
    assert KitchenEnv().render() is None

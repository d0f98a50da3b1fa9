"""The measurement tools: the difficulty table (kitchen_difficulty) and kitchen_bench."""

import json

import numpy as np
from PIL import Image
import pytest

from kitchen_sim import bench, difficulty, KitchenEnv
from kitchen_sim.vocabulary import NUM_ACTIONS


def test_random_successes_match_the_same_actions_played_in_the_env(world):
    task = world.recipes.task('clean_stove')
    episodes, seed = 60, 5
    wins = difficulty.random_successes(world, task, episodes, seed)
    actions = np.random.default_rng([seed, task.id]).integers(0, NUM_ACTIONS, (episodes, 1000))
    env = KitchenEnv(task=task.name, world=world)
    played = 0
    for row in actions.tolist():
        env.reset()
        for action in row:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                played += terminated
                break
    assert wins == played > 0
    assert difficulty.random_successes(world, task, episodes, seed) == wins


def test_rows_carry_the_optimal_plans(world, planner):
    rows = difficulty.difficulty_rows(world, 20, 0)
    assert [r['task'] for r in rows] == [t.name for t in world.recipes.tasks]
    for row in rows:
        plan = planner.plan(world.initial_state(), row['task'])
        assert (row['plan_length'], row['non_moves']) == (len(plan), len(plan.non_move_actions))
        assert row['rate'] == row['successes'] / 20
        assert row['hidden'] == world.recipes.hidden_dependencies(world.recipes.task(row['task']))


def test_command_line_prints_the_table_and_writes_the_png(tmp_path, capsys):
    png = tmp_path / 'pics' / 'house.png'
    assert difficulty.main(['--episodes', '30', '--png', str(png), '--markdown']) == 0
    out, err = capsys.readouterr()
    assert '| 6 | make_pancakes | 16 | 12 |' in out and '| none |' in out
    assert '30/30 episodes' in err
    image = Image.open(png)
    assert image.size == (480, 480)


def test_command_line_refuses_bad_arguments(capsys):
    assert difficulty.main(['--layout', 'castle', '--episodes', '1', '--png', '']) == 2
    assert 'unknown layouts' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        difficulty.main(['--episodes', '-1'])


def test_bench_reports_every_loop_and_task(capsys):
    assert bench.main(['--steps', '3000', '--markdown']) == 0
    out = capsys.readouterr().out
    for what in ('engine', 'KitchenEnv.step', "gymnasium.make('KitchenSim-v0')",
                 'make_pasta from the start'):
        assert what in out
    assert bench.main(['--task', 'make_coffee', '--steps', '10']) == 2


def test_command_line_measures_a_task_file(capsys):
    assert difficulty.main(['--episodes', '20', '--png', '', '--task-file',
                            'make_boiled_water']) == 0
    assert 'make_boiled_water' in capsys.readouterr().out
    assert difficulty.main(['--episodes', '1', '--png', '', '--task-file', 'nope']) == 2


def test_bench_composites_records_every_pair_and_refuses_a_bad_layout(tmp_path, capsys):
    out = tmp_path / 'composites.json'
    assert bench.main(['--composites', '--out', str(out)]) == 0
    records = json.loads(out.read_text())['records']
    assert len(records) == 15  # every pair of the six shipped tasks
    refused = [r['goal'] for r in records if 'refused' in r]
    assert ['make_omelette', 'make_pancakes'] in refused  # milk: false in one, true in other
    planned = [r for r in records if r.get('length')]
    assert all(r['non_move_actions'] <= r['length'] for r in planned)
    assert bench.main(['--composites', '--layout', 'no_such_layout']) == 2
    assert 'unknown layouts' in capsys.readouterr().err

"""The exploration probe (hrl_exploration_probe): what each mode of knowing no-ops saves."""

import json

import numpy as np
import pytest

from hrl_agent.lab import exploration_probe
from kitchen_sim.vocabulary import Action
from kitchen_sim.world import World


@pytest.fixture(scope='module')
def world():
    return World.load()


def test_the_oracle_never_tries_a_no_op_and_finds_make_tea_sooner(world):
    exact = exploration_probe.probe(world, 'make_tea', 0, 30000, 'exact')
    oracle = exploration_probe.probe(world, 'make_tea', 0, 30000, 'oracle')
    assert exact['no_op_share'] > 0.2 and oracle['no_op_share'] == 0.0
    assert exact['first_success_steps'] and oracle['first_success_steps']
    assert oracle['first_success_steps'] < exact['first_success_steps']
    assert oracle['threshold_steps'] <= oracle['steps'] <= 30000


def test_cells_learns_where_actions_fail_from_its_own_steps(world):
    table = exploration_probe.OptimisticTable(world, 'cells')
    start = world.initial_state()  # (3, 3), next to the stove
    turn_on = Action.TURN_ON_FIRE
    table.observe(start, turn_on, adequate=False)
    lit_elsewhere = world.encode((2, 3), 0)
    assert table.values(world.encode((3, 3), 1))[turn_on] == exploration_probe.UNTRIED_VALUE
    table.observe(lit_elsewhere, turn_on, adequate=True)  # it works somewhere: ruled out here
    assert np.isneginf(table.values(world.encode((3, 3), 1))[turn_on])
    assert table.values(world.encode((2, 3), 1))[turn_on] == exploration_probe.UNTRIED_VALUE
    with pytest.raises(ValueError, match='mode'):
        exploration_probe.OptimisticTable(world, 'psychic')


def test_a_run_is_reproducible_and_stops_at_its_budget(world):
    first = exploration_probe.probe(world, 'make_pasta', 3, 2000, 'cells')
    second = exploration_probe.probe(world, 'make_pasta', 3, 2000, 'cells')
    assert first['steps'] == 2000 and first['threshold_steps'] is None
    first.pop('wall_s'), second.pop('wall_s')
    assert first == second


def test_the_command_writes_every_mode_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / 'probe.json'
    assert exploration_probe.main(['--tasks', 'clean_stove', '--max-steps', '3e3',
                                   '--out', str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r['mode'] for r in data['records']] == ['exact', 'cells', 'oracle']
    assert data['command'].startswith('hrl_exploration_probe --tasks clean_stove')
    assert exploration_probe.main(['--tasks', 'fly', '--out', str(tmp_path / 'x.json')]) == 2
    assert 'unknown task' in capsys.readouterr().err
    assert not (tmp_path / 'x.json').exists()
    with pytest.raises(SystemExit):
        exploration_probe.main(['--tasks', 'make_tea', '--max-steps', '0', '--out', str(out)])

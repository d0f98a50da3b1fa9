"""The exploration probe (hrl_exploration_probe): the oracle only removes no-op tries."""

import json

import pytest

from hrl_agent.lab import exploration_probe
from kitchen_sim.world import World


@pytest.fixture(scope='module')
def world():
    return World.load()


def test_the_oracle_never_tries_a_no_op_and_finds_make_tea_sooner(world):
    exact = exploration_probe.probe(world, 'make_tea', 0, 30000, oracle=False)
    oracle = exploration_probe.probe(world, 'make_tea', 0, 30000, oracle=True)
    assert exact['no_op_share'] > 0.2 and oracle['no_op_share'] == 0.0
    assert exact['first_success_steps'] and oracle['first_success_steps']
    assert oracle['first_success_steps'] < exact['first_success_steps']
    assert oracle['threshold_steps'] <= oracle['steps'] <= 30000


def test_a_run_is_reproducible_and_stops_at_its_budget(world):
    first = exploration_probe.probe(world, 'make_pasta', 3, 2000, oracle=False)
    second = exploration_probe.probe(world, 'make_pasta', 3, 2000, oracle=False)
    assert first['steps'] == 2000 and first['threshold_steps'] is None
    first.pop('wall_s'), second.pop('wall_s')
    assert first == second


def test_the_command_writes_both_modes_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / 'probe.json'
    assert exploration_probe.main(['--tasks', 'clean_stove', '--max-steps', '3e3',
                                   '--out', str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r['oracle'] for r in data['records']] == [False, True]
    assert data['command'].startswith('hrl_exploration_probe --tasks clean_stove')
    assert exploration_probe.main(['--tasks', 'fly', '--out', str(tmp_path / 'x.json')]) == 2
    assert 'unknown task' in capsys.readouterr().err
    assert not (tmp_path / 'x.json').exists()
    with pytest.raises(SystemExit):
        exploration_probe.main(['--tasks', 'make_tea', '--max-steps', '0', '--out', str(out)])

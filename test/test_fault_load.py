"""The fault-and-load pass over the graph across processes (long form: ``-m slow``)."""

import json

import pytest
from ros_helpers import domain_id

from hrl_agent.ros import fault_load


def run(tmp_path, *flags):
    out = tmp_path / 'figures.json'
    code = fault_load.main(list(flags) + ['--domain-id', str(domain_id(71)), '--out', str(out)])
    return code, json.loads(out.read_text())


@pytest.mark.timeout(240)
def test_short_form_survives_every_fault(tmp_path):
    code, figures = run(tmp_path, '--short')
    assert code == 0, figures['failures']
    assert figures['fuzz']['messages'] == 300 and figures['fuzz']['refused'] > 0
    assert figures['kill']['kills'] == 2
    assert figures['flood']['answered'] == figures['flood']['calls'] == 300
    assert figures['soak']['steps'] >= 3000
    assert set(figures['soak']['rss']) == {'sim_node', 'master_node', 'subpolicy_node'}
    assert figures['exit_codes'] == {'sim_node': 0, 'master_node': 0, 'subpolicy_node': 0}


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_long_form(tmp_path):
    code, figures = run(tmp_path)
    assert code == 0, figures['failures']


def test_a_bad_checkpoint_is_refused_before_any_node_starts(tmp_path, capsys):
    assert fault_load.main(['--short', '--checkpoint', str(tmp_path / 'none.pt')]) == 2
    assert 'not found' in capsys.readouterr().err

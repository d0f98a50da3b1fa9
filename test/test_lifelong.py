"""The lifelong-chain benchmark: stages on top of each other, retention, resume, summary."""

import json

from hrl_agent.lab import lifelong

CHAIN = ('make_pancakes', 'clean_stove')


def test_each_stage_starts_from_the_model_the_one_before_left():
    record = lifelong.run_chain('hrl_table', 'hrl_table', CHAIN, 0, None, 40000, 2000, 3, 5)
    first, second = record['stages']
    assert first['old_tasks'] == [] and second['old_tasks'] == ['make_pancakes']
    assert first['greedy_steps'] is not None and second['greedy_steps'] is not None
    # the second stage trained only clean_stove (algorithm 3): make_pancakes is solved by
    # the master and sub-policies the first stage left
    assert second['accuracy'] == {'make_pancakes': 1.0, 'clean_stove': 1.0}
    assert second['retention'] == [1, 1]
    assert second['forgetting'] == {'make_pancakes': 0.0}
    assert second['steps'] < 40000 + 1000


def test_main_resumes_and_summarizes(tmp_path, capsys):
    out = tmp_path / 'l.json'
    argv = ['--learners', 'dqn_table', '--chain', *CHAIN, '--seeds', '0', '--max-steps',
            '40000', '--eval-every', '3000', '--workers', '1', '--out', str(out)]
    assert lifelong.main(argv) == 0
    data = json.loads(out.read_text())
    assert len(data['records']) == 1
    rows = data['summary']
    assert [(row['stage'], row['task']) for row in rows] == list(enumerate(CHAIN))
    assert rows[1]['retained'] == [1] and rows[1]['old_tasks'] == ['make_pancakes']
    assert lifelong.main(argv + ['--markdown']) == 0
    assert len(json.loads(out.read_text())['records']) == 1  # nothing rerun
    assert '| dqn_table | dqn_table | 2: clean_stove | 1/1' in capsys.readouterr().out


def test_bad_input_is_refused_before_any_run(tmp_path, capsys):
    out = tmp_path / 'l.json'
    assert lifelong.main(['--chain', 'make_tea', 'make_coffee', '--out', str(out)]) == 2
    assert 'unknown task' in capsys.readouterr().err
    assert lifelong.main(['--chain', 'make_tea', 'make_tea', '--out', str(out)]) == 2
    assert 'repeats' in capsys.readouterr().err
    assert lifelong.main(['--chain', 'make_tea', '--hparams', 'hrl_table=nope',
                          '--out', str(out)]) == 2
    capsys.readouterr()
    assert lifelong.main(['--chain', 'make_tea', '--layout', 'nowhere', '--out', str(out)]) == 2
    assert 'nowhere' in capsys.readouterr().err
    assert not out.exists()

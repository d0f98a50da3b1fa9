"""The time-to-competence benchmark: records, resume, summary."""

import json

import pytest

from hrl_agent.lab import competence


def test_measure_records_threshold_and_greedy_competence():
    record = competence.measure('dqn_table', 'dqn_table', 'make_pancakes', 0, None, 60000,
                                2000, 3)
    assert record['threshold_steps'] is not None and record['greedy_steps'] is not None
    assert record['greedy_length_ratio'] >= 1.0
    assert record['evaluations'][-1][1] == 1.0
    assert record['steps'] <= 60000 + 1000  # an episode may overshoot a chunk
    curve = record['success_curve']  # training success over the last 100, at each evaluation
    assert [s for s, _ in curve] == [s for s, _ in record['evaluations']]
    assert curve[-1][1] >= 0.75 and all(0 <= rate <= 1 for _, rate in curve)


def test_main_resumes_and_summarizes(tmp_path, capsys):
    out = tmp_path / 'c.json'
    argv = ['--learners', 'dqn_table', '--tasks', 'clean_stove', '--seeds', '0', '1',
            '--max-steps', '30000', '--eval-every', '3000', '--workers', '1', '--out', str(out)]
    assert competence.main(argv) == 0
    first = json.loads(out.read_text())
    assert len(first['records']) == 2
    (row,) = first['summary']
    assert row['seeds'] == 2 and row['task'] == 'clean_stove'
    assert competence.main(argv + ['--markdown']) == 0
    assert len(json.loads(out.read_text())['records']) == 2  # nothing rerun
    assert '| dqn_table | compact_kitchen | clean_stove | 2/2' in capsys.readouterr().out


def test_several_sets_of_a_learner_run_and_summarise_apart(tmp_path):
    out = tmp_path / 'c.json'
    assert competence.main(['--learners', 'dqn_table', '--hparams',
                            'dqn_table=dqn_table,dqn_table_no_sweep', '--tasks', 'clean_stove',
                            '--seeds', '0', '--max-steps', '4000', '--eval-every', '2000',
                            '--workers', '1', '--out', str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r['hparams'] for r in data['records']] == ['dqn_table', 'dqn_table_no_sweep']
    sets = sorted(row['hparams'] for row in data['summary'])
    assert sets == ['dqn_table', 'dqn_table_no_sweep']
    with pytest.raises(SystemExit, match='LEARNER=SET'):
        competence.main(['--hparams', 'dqn_table=dqn_table,', '--out', str(out)])


def test_summary_counts_unreached_seeds():
    base = {'learner': 'x', 'layout': 'l', 'task': 't', 'threshold_time_s': 1.0,
            'greedy_time_s': 1.0, 'greedy_length_ratio': 1.0, 'steps': 10}
    rows = competence.summarize([dict(base, threshold_steps=5, greedy_steps=6),
                                 dict(base, threshold_steps=None, greedy_steps=None)])
    assert rows[0]['threshold_reached'] == 1 and rows[0]['median_threshold_steps'] is None


def test_bad_input_is_refused_before_any_run(tmp_path, capsys):
    out = tmp_path / 'c.json'
    assert competence.main(['--tasks', 'make_coffee', '--out', str(out)]) == 2
    assert 'unknown task' in capsys.readouterr().err
    assert competence.main(['--hparams', 'dqn_table=nope', '--learners', 'dqn_table',
                            '--out', str(out)]) == 2
    assert competence.main(['--layout', 'nowhere', '--out', str(out)]) == 2
    assert not out.exists()


def test_near_optimal_runs_train_on_to_a_short_greedy_episode():
    record = competence.measure('dqn_table', 'dqn_table', 'make_pancakes', 0, None, 60000,
                                2000, 1, near_optimal=100.0)  # any solving episode is short
    assert record['near_optimal'] == 100.0
    assert record['near_optimal_steps'] == record['greedy_steps']
    assert record['near_optimal_length_ratio'] == record['greedy_length_ratio']
    strict = competence.measure('dqn_table', 'dqn_table', 'make_pancakes', 0, None, 14000,
                                2000, 1, near_optimal=1.0)
    # the table's greedy episode stays 3.1x the optimum: the run trains on to its budget
    assert strict['greedy_steps'] is not None and strict['greedy_length_ratio'] > 1.0
    assert strict['near_optimal_steps'] is None and strict['near_optimal_length_ratio'] is None
    assert strict['steps'] >= 14000 and strict['evaluations'][-1][0] >= 14000


def test_near_optimal_fields_appear_only_in_the_rows_of_runs_that_asked():
    base = {'learner': 'x', 'layout': 'l', 'task': 't', 'threshold_time_s': 1.0,
            'threshold_steps': 5, 'greedy_time_s': 1.0, 'greedy_steps': 6,
            'greedy_length_ratio': 1.5, 'steps': 10}
    (plain,) = competence.summarize([base])
    assert 'near_optimal' not in plain and 'near' not in competence.markdown([plain])
    asked = [dict(base, near_optimal=1.1, near_optimal_steps=steps, near_optimal_time_s=2.0,
                  near_optimal_length_ratio=1.0) for steps in (8, 12)]
    (row,) = competence.summarize(asked)
    assert row['near_optimal_reached'] == 2 and row['median_near_optimal_steps'] == 10
    table = competence.markdown([row])
    assert 'greedy within 1.1x: seeds, median steps, s |' in table
    assert table.splitlines()[-1].endswith('| 2/2, 10, 2.0 |')
    (missed,) = competence.summarize([asked[0], dict(asked[1], near_optimal_steps=None)])
    assert missed['near_optimal_reached'] == 1 and missed['median_near_optimal_steps'] is None


def test_a_near_optimal_ratio_below_one_is_refused(tmp_path, capsys):
    assert competence.main(['--near-optimal', '0.9', '--out', str(tmp_path / 'c.json')]) == 2
    assert '--near-optimal must be at least 1' in capsys.readouterr().err

"""Forward transfer and retention from run data (hrl_transfer)."""

import json

from hrl_agent.lab import transfer
from hrl_agent.lab.stages import RESULT_FILE, stage_dir


def write_run(tmp_path):
    tmp_path.mkdir(parents=True, exist_ok=True)
    profile = {'name': 'p', 'agents': ['dqn_table'], 'seeds': [0, 1],
               'stages': ['4.1.2', '4.1.4']}
    (tmp_path / 'profile.json').write_text(json.dumps(profile))
    for seed, steps, reached in ((0, 100, True), (1, 50000, False)):
        folder = stage_dir(tmp_path, 'dqn_table', seed, '4.1.4')
        folder.mkdir(parents=True)
        (folder / RESULT_FILE).write_text(json.dumps({
            'steps_to_threshold': steps if reached else None, 'reached_threshold': reached,
            'retention': [2, 2] if reached else [1, 2], 'accuracy': 100.0}))
    return {'records': [{'learner': 'dqn_table', 'task': 'make_soup', 'seed': s,
                         'threshold_steps': 400} for s in (0, 1)]}


def test_rows_and_summary(tmp_path):
    competence = write_run(tmp_path)
    rows = transfer.transfer_rows(tmp_path, competence)
    found = [(r['stage'], r['seed'], r['ratio']) for r in rows]
    assert found == [('4.1.4', 0, 0.25), ('4.1.4', 1, None)]
    (summary,) = transfer.summarize(rows)
    assert summary['ratios'] == [0.25] and summary['retained'] == [3, 4]
    assert '| dqn_table | 4.1.4 | make_soup | 2 | 100 | 400 | 0.250 | - | 3/4 | - |' in \
        transfer.markdown([summary])


def test_command_writes_the_data(tmp_path, capsys):
    competence = write_run(tmp_path / 'run')
    (tmp_path / 'c.json').write_text(json.dumps(competence))
    assert transfer.main(['--run', str(tmp_path / 'run'), '--competence',
                          str(tmp_path / 'c.json'), '--out', str(tmp_path / 'o.json'),
                          '--markdown']) == 0
    assert json.loads((tmp_path / 'o.json').read_text())['summary'][0]['median_ratio'] == 0.25
    assert 'steps ratio per seed' in capsys.readouterr().out


def test_missing_files_are_a_clear_error(tmp_path, capsys):
    assert transfer.main(['--run', str(tmp_path / 'none'), '--competence',
                          str(tmp_path / 'none.json'), '--out', str(tmp_path / 'o.json')]) == 2
    assert 'cannot read' in capsys.readouterr().err


def test_normalised_auc_and_its_forward_transfer():
    # a rate of 1 from step 100 on, over 200 steps: a ramp to 100, then flat
    assert transfer.normalised_auc([[100, 1.0]], 200) == 0.75
    assert transfer.normalised_auc([[100, 0.5], [200, 0.5]], 200) == 0.375
    after, alone = [[100, 1.0]], [[100, 0.0], [200, 1.0]]  # alone: 0.25 over 200 steps
    with_old, scratch, gain = transfer.auc_forward_transfer(after, alone)
    assert (with_old, scratch) == (0.75, 0.25) and gain == (0.75 - 0.25) / 0.75
    _, _, none = transfer.auc_forward_transfer(alone, alone)
    assert none == 0
    assert transfer.auc_forward_transfer(alone, after)[2] < 0  # slower after the old tasks
    assert transfer.auc_forward_transfer([], alone) == (None, None, None)


def test_rows_carry_the_auc_transfer_from_progress_and_competence_curves(tmp_path):
    competence = write_run(tmp_path)
    folder = stage_dir(tmp_path, 'dqn_table', 0, '4.1.4')
    (folder / 'progress.jsonl').write_text(''.join(
        json.dumps({'steps': s, 'success_rate': {'make_soup': p}}) + '\n'
        for s, p in ((50, 0.5), (100, 1.0))))
    competence['records'][0]['success_curve'] = [[200, 0.5], [400, 1.0]]
    row = transfer.transfer_rows(tmp_path, competence)[0]
    assert row['auc_after_old_tasks'] == transfer.normalised_auc([[50, 0.5], [100, 1.0]], 400)
    assert row['auc_alone'] == transfer.normalised_auc([[200, 0.5], [400, 1.0]], 400)
    assert 0 < row['auc_forward_transfer'] < 1

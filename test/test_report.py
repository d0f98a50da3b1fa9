"""The experiment report: thesis reference data, table cells, continual-learning metrics, files."""

import dataclasses
import json

import pytest

from hrl_agent.lab import report
from hrl_agent.lab.experiments import Profile
from hrl_agent.lab.stages import proposed_tasks, RESULT_FILE, seen_tasks, stage_dir, STAGES, \
    to_plain


def fake_result(stage, agent, seed, accuracy, steps=None, seconds=None, old_accuracy=100.0):
    """A stage result as the runner writes it, with chosen measurements."""
    stage_obj = STAGES[stage]
    proposed = proposed_tasks(stage_obj)
    evaluation = {task: {'accuracy': accuracy if task in proposed else old_accuracy,
                         'optimality_ratio': 1.5, 'no_master': False}
                  for task in seen_tasks(stage_obj)}
    old = [t for t in seen_tasks(stage_obj) if t not in proposed]
    return {'stage': stage, 'agent': agent, 'seed': seed, 'proposed_tasks': list(proposed),
            'reached_threshold': steps is not None, 'steps_to_threshold': steps,
            'time_to_threshold_s': seconds, 'accuracy': accuracy, 'evaluation': evaluation,
            'retention': [sum(old_accuracy >= 75 for _ in old), len(old)] if old else None}


def write_stage(run_dir, result=None, progress=()):
    folder = stage_dir(run_dir, result['agent'] if result else progress[0]['agent'],
                       result['seed'] if result else 0,
                       result['stage'] if result else progress[0]['stage'])
    folder.mkdir(parents=True, exist_ok=True)
    if result:
        (folder / RESULT_FILE).write_text(json.dumps(result), encoding='utf-8')
    with open(folder / 'progress.jsonl', 'w', encoding='utf-8') as stream:
        for record in progress:
            stream.write(json.dumps(record) + '\n')


def test_reference_holds_the_thesis_tables():
    reference = report.load_reference()
    assert sorted(reference) == sorted(STAGES)
    assert reference['4.1.1']['hrl']['time_min'] == [212, 3]
    assert float(reference['4.1.1']['dqn']['steps'][0]) == pytest.approx(4.98e5)
    assert float(reference['4.1.3']['hrl']['steps'][1]) == pytest.approx(7.8e5)
    assert reference['4.1.6']['dqn']['time_min'] is None
    assert reference['4.1.6']['dqn']['accuracy'] == 0
    assert reference['4.1.6']['hrl']['retention'] == [4, 4]
    assert report._thesis_cells(reference['4.1.2']['dqn'])[0] == '2:06 ± 1:39'


def test_unreached_threshold_shows_dash_and_counts_seeds():
    reached = fake_result('4.1.1', 'dqn', 0, 100.0, steps=2000, seconds=3725)
    missed = fake_result('4.1.1', 'dqn', 1, 20.0)
    cells = report.stage_row([reached, missed])['cells']
    assert cells[0] == '1:02:05' and cells[1] == '2.00e3'
    assert cells[2] == '60% ± 40%' and cells[4] == '1/2'
    assert report.stage_row([missed])['cells'][:2] == ['-', '-']


def test_forgetting_and_forward_transfer():
    found = {}
    for stage, accuracy in (('4.1.2', 100.0), ('4.1.4', 90.0), ('4.1.5', 80.0)):
        result = fake_result(stage, 'hrl', 0, accuracy, steps=1000, seconds=10,
                             old_accuracy=50.0)
        found[('hrl', 0, stage)] = {'result': result, 'progress': []}
    forget = report.forgetting(found, 'hrl')
    # make_tea: 100 at the end of 4.1.2, 50 at the end of 4.1.5; make_soup: 90 -> 50
    assert forget['make_tea']['values'] == [50.0]
    assert forget['make_soup'] == {'learnt_in': '4.1.4', 'values': [40.0],
                                   'final_stage': ['4.1.5']}
    assert report.forward_transfer(found, 'hrl') is None
    found[('hrl', 0, '4.1.1')] = {'result': fake_result('4.1.1', 'hrl', 0, 100.0, steps=4000,
                                                        seconds=5), 'progress': []}
    found[('hrl', 0, '4.1.6')] = {'result': fake_result('4.1.6', 'hrl', 0, 100.0, steps=1000,
                                                        seconds=5), 'progress': []}
    assert report.forward_transfer(found, 'hrl')['ratio'] == pytest.approx(0.25)


def test_report_of_finished_partial_and_missing_stages(tmp_path):
    write_stage(tmp_path, fake_result('4.1.1', 'dqn', 0, 100.0, steps=5000, seconds=60),
                [{'steps': 1000 * i, 'episode_rewards': [float(i)], 'elapsed_s': i}
                 for i in range(1, 6)])
    write_stage(tmp_path, progress=[
        {'agent': 'dqn', 'stage': '4.1.2', 'steps': 1000, 'episode_rewards': [-3.0],
         'elapsed_s': 4.0}])
    path = report.write_report(tmp_path, note='A test run.')
    text = path.read_text(encoding='utf-8')
    assert 'A test run.' in text
    table = text.split('## Table 4.1')[1].split('## ')[0]
    assert '| Q-learning | 0:01:00 | 5.00e3 | 100% | - | 1/1 | 0:34 ± 0:04 |' in table
    assert '| HRL | not run |' in table
    assert '| Q-learning | partial |' in text.split('## Table 4.2')[1].split('## ')[0]
    assert 'partial (step 1000' in text
    assert (path.parent / 'fig4.1_4.1.1_curves.png').is_file()
    assert (path.parent / 'fig4.2_4.1.2_curves.png').is_file()
    assert not (path.parent / 'fig4.3_4.1.3_curves.png').exists()
    assert (path.parent / 'evaluation_dqn.png').is_file()  # the heat map
    assert '![evaluation_dqn.png](evaluation_dqn.png)' in text
    assert 'Figure 4.7a: not measured' in text
    assert '| 4.1.1 | Q-learning | 1000 | 244 |' in text  # 5000 steps in 5 s; 4.98e5 in 34 min
    summary = json.loads((path.parent / 'summary.json').read_text(encoding='utf-8'))
    assert summary['stages']['4.1.1']['dqn']['steps'] == [5000.0]
    rows = (path.parent / 'tables.csv').read_text(encoding='utf-8').splitlines()
    assert rows[0].startswith('stage,agent,time,steps')
    assert len(rows) == 1 + 2 * len(STAGES)


@pytest.mark.parametrize('layout, shown', [('open_house', 'layout open_house.'),
                                           (None, 'layout of each hyperparameter set.')])
def test_report_names_the_profile_layout(tmp_path, layout, shown):
    profile = dataclasses.replace(Profile.load('thesis'), layout=layout)
    (tmp_path / 'profile.json').write_text(json.dumps(to_plain(dataclasses.asdict(profile))))
    text = report.write_report(tmp_path).read_text(encoding='utf-8')
    header = next(part for part in text.split('\n\n') if part.startswith('Profile `thesis`'))
    assert header.endswith(shown)

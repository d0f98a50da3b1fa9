"""The README's tables of measured figures agree with the committed data files they quote.

``README`` here is the README with the pages it hands its long evidence to (the main job's
versions, the lab notes), read as one text: a figure is checked wherever it is quoted.
"""

import csv
import dataclasses
import json
import os
import pathlib
import re

import pytest

from hrl_agent.lab import job_versions
from hrl_agent.learn.config import load_hparams

REPO = pathlib.Path(__file__).resolve().parents[1]
EVIDENCE_PAGES = ('README.md', 'docs/main_job.md', 'docs/lab_notes.md')


def repo_relative_links(page: str) -> str:
    """A page's text with its relative links written from the repository's root."""
    folder = pathlib.PurePosixPath(page).parent

    def from_root(match):
        target = match.group(1)
        if re.match(r'[a-z]+:|#', target):
            return match.group(0)
        return '](' + os.path.normpath(folder / target) + ')'
    return re.sub(r'\]\(([^)\s]+)\)', from_root, (REPO / page).read_text(encoding='utf-8'))


README = '\n'.join(repo_relative_links(page) for page in EVIDENCE_PAGES)
LABELS = {'HRL (tables)': 'hrl_table', 'Q-learning (tables)': 'dqn_table',
          'HRL (hrl_fast_settled_finish)': 'hrl',
          'Q-learning (dqn_main_lifelong_quarter_updates)': 'dqn'}


# the main job's run on the goal-walk set, before the settled ways (its figures are quoted)
GOAL_WALK_JOB = REPO / 'results/main_job/guarded_goal_walk_2026-12-22T15-06_summary.json'
GOAL_WALK_DETOURS = REPO / 'results/optimality/guarded_goal_walk_2026-12-22T15-06.json'
# the main job's run on the settled ways, before the near-cell finishing pass
SETTLED_JOB = REPO / 'results/main_job/settled_ways_2026-12-23T14-18_summary.json'
SETTLED_DETOURS = REPO / 'results/optimality/settled_ways_2026-12-23T14-18.json'
# the main job's run on the once-met sets, before goals from the known moves
ONCE_MET_JOB = REPO / 'results/main_job/once_met_2026-12-23T19-40_summary.json'


def table_after(marker: str) -> list:
    """The rows (lists of cells) of the first Markdown table after ``marker``."""
    text = README[README.index(marker):]
    rows = []
    for line in (raw.strip() for raw in text.splitlines()[1:]):
        if line.startswith('|'):
            rows.append([cell.strip() for cell in line.strip('|').split('|')])
        elif rows:
            break
    return rows[2:]  # header and rule


def number(cell: str):
    return None if cell == '-' else float(cell.replace(',', ''))


def test_main_job_table_matches_its_summary():
    summary = json.loads((REPO / 'results/main_job/summary.json').read_text())['stages']
    rows = table_after('<!-- main job table: results/main_job/summary.json -->')
    assert len(rows) == 4 * 6
    for stage, label, steps, seconds, accuracy, retention in rows:
        found = summary[stage][LABELS[label]]
        if found['steps']:
            assert number(steps) == pytest.approx(found['steps'][0])
            assert number(seconds) == pytest.approx(found['time_s'][0], abs=0.05)
        else:
            assert steps == '-' and seconds == '-'
        assert number(accuracy.rstrip('%')) == pytest.approx(found['accuracy'][0], abs=0.5)
        expected = f'{found["retention"][0][0]}/{found["retention"][0][1]}' \
            if found['retention'] else '-'
        assert retention == expected


def test_main_job_wall_time_is_the_runners_own():
    run_time = json.loads((REPO / 'results/main_job/summary.json').read_text())['run_time']
    assert run_time['complete'] and not run_time['resumed']
    text = ' '.join(README.split())
    assert f'it took {run_time["since_launch_s"]:.0f} s from the start of `scripts/main` to ' \
        'the end of the stages' in text
    assert f'the runner {run_time["wall_s"]:.0f} s of it' in text
    assert f'{run_time["since_launch_s"] / 600:.2f}x the ten minutes' in text


KNOWN_GOALS_JOB = REPO / 'results/main_job/known_goals_2026-12-23T21-31_summary.json'
# the main job's run before the lifelong stages' quarter updates (the hierarchy on
# hrl_fast_known_goals, the flat agent as now)
CELL_MOVES_JOB = REPO / 'results/main_job/cell_moves_2026-12-24T00-39_summary.json'
# the main job's run with the hierarchy's lifelong quarter updates, before the flat agent's
HIERARCHY_QUARTER_JOB = REPO / 'results/main_job/lifelong_quarter_2026-12-24T04-58_summary.json'


def test_main_job_against_the_known_goal_version_is_quoted_from_both_summaries():
    now = json.loads(CELL_MOVES_JOB.read_text())
    before = json.loads(KNOWN_GOALS_JOB.read_text())
    assert before['profile']['hparams']['dqn'] == 'dqn_main_known_goals'
    assert now['profile']['hparams']['dqn'] == 'dqn_main_cell_moves_lost'
    assert all(found['steps'] for by in now['stages'].values() for found in by.values())
    for stage, by in now['stages'].items():  # the hierarchy as then, step for step
        for name in ('steps', 'accuracy', 'retention'):
            assert by['hrl'][name] == before['stages'][stage]['hrl'][name]
    text = ' '.join(README.split())

    def seconds(summary, stage, agent):
        return summary['stages'][stage][agent]['time_s'][0]
    assert f"took {seconds(now, '4.1.2', 'hrl'):.0f} s of training to its 4.1.2 threshold " \
        f"against {seconds(before, '4.1.2', 'hrl'):.0f} s then, and the table HRL's 4.1.3 " \
        f"{seconds(now, '4.1.3', 'hrl_table'):.0f} s against " \
        f"{seconds(before, '4.1.3', 'hrl_table'):.0f} s" in text
    flat_now = sum(seconds(now, stage, 'dqn') for stage in now['stages'])
    met_before = sum(seconds(before, stage, 'dqn') for stage in before['stages']
                     if stage != '4.1.3')
    capped = json.loads((REPO / 'results/lifelong/main_chain/dqn_main_known_goals/seed0/'
                         '4.1.3.json').read_text())
    assert not before['stages']['4.1.3']['dqn']['steps']
    assert f'six stages took {flat_now:.0f} s of training to their thresholds against ' \
        f"{met_before + capped['train_s']:.0f} s in that run ({met_before:.0f} s to its five " \
        f"thresholds and {capped['train_s']:.0f} s of its 4.1.3" in text
    run = before['run_time']
    assert f"took {run['since_launch_s']:.0f} s from the start to the end of its stages " \
        f"({run['since_launch_s'] / 600:.2f}x; the runner {run['wall_s']:.0f} s" in text


def test_main_job_earlier_runs_are_quoted_from_their_summaries():
    folder = REPO / 'results/main_job'
    morning = json.loads((folder / 'hrl_fast_2026-12-21T13-52_summary.json').read_text())
    rerun = json.loads((folder / 'rerun_2026-12-21T16-12_summary.json').read_text())
    # the version before the guarded stages (hrl_fast) run twice: the same steps, accuracies
    # and retention
    assert rerun['metrics'] == morning['metrics']
    for stage, agents in morning['stages'].items():
        for agent, result in agents.items():
            for name in ('steps', 'accuracy', 'retention', 'reached'):
                assert rerun['stages'][stage][agent][name] == result[name]
    text = ' '.join(README.split())
    for run, wording in ((morning, 'finished in {:.0f} s on a fresh clone in the morning '
                                   '({:.2f}x;'),
                         (rerun, 'in {:.0f} s in a loaded rerun ({:.2f}x;')):
        seconds = run['run_time']['since_launch_s']
        assert wording.format(seconds, seconds / 600) in text


def test_detour_table_matches_its_file():
    runs = json.loads((REPO / 'results/optimality/main_job.json').read_text())['runs']
    labels = {value: key for key, value in LABELS.items()}
    expected = []
    for run, records in runs.items():
        agent, stage = pathlib.Path(run).parts[3], pathlib.Path(run).parts[5]
        for record in records:
            if record['solved'] and (stage != '4.1.3' or record['task'] == 'make_omelette'):
                waste = record['waste']
                known = record.get('known_length')
                expected.append([stage, labels[agent], record['task'],
                                 f'{record["length"]} / {record["optimal"]}',
                                 '-' if known is None else str(known),
                                 str(waste['move']), str(waste['fact_change']),
                                 str(waste['no_op'])])
                assert sum(waste.values()) == record['gap'] == record['length'] - \
                    record['optimal']
    assert table_after('<!-- detours: results/optimality/main_job.json -->') == expected
    total = [sum(int(row[i]) for row in expected) for i in (5, 6, 7)]
    assert f'Of the {sum(total)} extra steps of these {len(expected)} episodes, {total[1]} ' \
        'are fact changes' in ' '.join(README.split())
    assert f'{total[0]} are moves and {"none" if not total[2] else total[2]} are no-ops' in \
        ' '.join(README.split())
    ratios = {kind: [int(row[3].split(' / ')[0]) / int(row[3].split(' / ')[1])
                     for row in expected if (LABELS[row[1]] in ('hrl', 'dqn')) == neural]
              for kind, neural in (('neural', True), ('tables', False))}
    assert "the neural agents' greedy episodes are {:.2f}-{:.2f}x the optimum".format(
        min(ratios['neural']), max(ratios['neural'])) in ' '.join(README.split())
    assert "where the tables' are {:.2f}-{:.2f}x".format(
        min(ratios['tables']), max(ratios['tables'])) in ' '.join(README.split())


@pytest.mark.parametrize('name', ['compact_kitchen', 'open_house', 'fast_sets',
                                  'fast_sets_alone', 'fast_omelette_seed1_long',
                                  'dqn_main_alone', 'fast_open_house', 'dqn_graph_bound',
                                  'pasta_alone_pair_ways', 'world_open_house',
                                  'goal_walk_open_house', 'settled_open_house',
                                  'settled_alone', 'near_alone', 'once_met_open_house',
                                  'main_hierarchy_alone', 'lost_grace_alone_hrl'])
def test_competence_table_matches_its_records(name):
    summary = json.loads((REPO / f'results/competence/{name}.json').read_text())['summary']
    marker = f'<!-- competence: results/competence/{name}.json -->'
    rows = {(r[0], r[2]): r for r in table_after(marker)}
    assert len(rows) == len(summary)
    for entry in summary:
        row = rows[entry['learner'], entry['task']]
        assert row[1] == entry['layout']
        threshold = re.match(r'(\d+)/(\d+), ([\d,-]+)', row[3])
        assert int(threshold[1]) == entry['threshold_reached']
        if entry['median_threshold_steps'] is not None:
            assert number(threshold[3]) == pytest.approx(entry['median_threshold_steps'], abs=1)
        greedy = re.match(r'(\d+)/(\d+), ([\d,-]+)', row[4])
        assert int(greedy[1]) == entry['greedy_reached']
        if entry['median_greedy_steps'] is not None:
            assert number(greedy[3]) == pytest.approx(entry['median_greedy_steps'], abs=1)


def test_the_main_sets_open_house_run_is_quoted_from_its_records():
    records = json.loads((REPO / 'results/competence/world_open_house.json').read_text())[
        'records']
    assert {(r['hparams'], r['layout'], r['task']) for r in records} == {
        ('hrl_fast_world_ways', 'open_house', 'make_pancakes')}
    thresholds = sorted(r['threshold_steps'] for r in records)
    greedy = sorted(r['greedy_steps'] for r in records)
    ratios = [r['greedy_length_ratio'] for r in records]
    assert max(r['greedy_steps'] for r in records) <= 200000
    text = ' '.join(README.split())
    assert 'threshold on all three seeds ({:,}, {:,} and {:,} steps)'.format(*thresholds) in text
    high, low = sorted({f'{ratio:.2f}' for ratio in ratios}, reverse=True)
    assert sorted(f'{ratio:.2f}' for ratio in ratios) == [low, high, high]
    assert f'{high}x the optimum on two seeds and {low}x on the third, from {greedy[0]:,}-' \
        f'{greedy[-1]:,} steps' in text


def test_the_exploration_probe_is_quoted_from_its_records():
    data = json.loads((REPO / 'results/exploration/oracle_probe.json').read_text())
    text = ' '.join(README.split())
    assert f"`{data['command']}`" in text
    runs = {(r['task'], r['seed'], r['mode']): r for r in data['records']}
    exact = [r for r in data['records'] if r['mode'] == 'exact']
    shares = [100 * r['no_op_share'] for r in exact]
    assert f'{min(shares):.0f}-{max(shares):.0f}% of its steps try actions' in text
    assert [runs['make_pasta', seed, 'exact']['first_success_steps'] for seed in (0, 1, 2)] == \
        [None, 69933, None]
    assert 'at 69,933 steps on seed 1 and not in 400,000 on seeds 0 and 2' in text
    assert all(r['steps'] == 400000 for r in exact if r['first_success_steps'] is None)
    oracle = [runs['make_pasta', seed, 'oracle']['first_success_steps'] for seed in (0, 1, 2)]
    assert 'with the oracle it comes at {:,}, {:,} and {:,}'.format(*oracle) in text
    tea = sorted(runs['make_tea', seed, 'exact']['first_success_steps'] for seed in (0, 1, 2))
    fast = sorted(runs['make_tea', seed, 'oracle']['first_success_steps'] for seed in (0, 1, 2))
    assert f'make_tea: {tea[0]:,}-{tea[-1]:,} against {fast[0]:,}-{fast[-1]:,}' in text
    cells = [runs['make_pasta', seed, 'cells']['first_success_steps'] for seed in (0, 1, 2)]
    assert 'finds make_pasta at {:,}, {:,} and {:,} steps'.format(*cells) in text
    tea = sorted(runs['make_tea', seed, 'cells']['first_success_steps'] for seed in (0, 1, 2))
    assert f'make_tea at {tea[0]:,}-{tea[-1]:,}, its no-op share' in text
    shares = [100 * r['no_op_share'] for r in data['records'] if r['mode'] == 'cells']
    assert f'no-op share {min(shares):.0f}-{max(shares):.0f}%' in text


def test_specialisation_table_matches_its_summary():
    summary = json.loads((REPO / 'results/specialisation/hrl_table.json').read_text())['summary']
    rows = table_after('<!-- specialisation: results/specialisation/hrl_table.json -->')
    assert len(rows) == len(summary)
    for row, entry in zip(rows, summary):
        assert row[:3] == [entry['group'], entry['task'], str(entry['runs'])]
        assert row[3] == f"{entry['solved']}/{entry['episodes']}"
        for cell, name in zip(row[4:], ('normalised_mi', 'shuffled_normalised_mi',
                                        'switch_rate', 'agreement')):
            assert cell == f'{entry[name][0]:.2f} ± {entry[name][1]:.2f}'


def test_transfer_table_matches_its_summary():
    summary = json.loads((REPO / 'results/transfer/reference.json').read_text())['summary']
    rows = table_after('<!-- transfer: results/transfer/reference.json -->')
    assert len(rows) == len(summary)
    for row, entry in zip(rows, summary):
        assert row[:4] == [entry['agent'], entry['stage'], entry['task'], str(entry['seeds'])]
        assert number(row[4]) == entry['median_steps_after']
        assert number(row[5]) == entry['median_steps_alone']
        assert row[6] == ', '.join(f'{r:.3f}' for r in entry['ratios'])
        assert row[7] == ', '.join(f'{t:.2f}' for t in entry['auc_forward_transfers'])
        assert row[8] == f"{entry['retained'][0]}/{entry['retained'][1]}"
        again = entry['retained_with_new_masters']
        assert row[9] == ('-' if again is None else f'{again[0]}/{again[1]}')


def test_ablation_table_matches_its_records():
    def summary(name):
        rows = json.loads((REPO / f'results/competence/{name}.json').read_text())['summary']
        return {r['task']: r for r in rows if r['learner'] == 'dqn_table'}
    files = [summary('compact_kitchen'), summary('ablation_no_sweep'),
             summary('ablation_no_optimism')]
    rows = table_after('<!-- ablation: results/competence/ablation_no_sweep.json')
    assert len(rows) == 4
    for row in rows:
        for cell, found in zip(row[1:], files):
            entry = found[row[0]]
            reached, _, steps = cell.partition(', ')
            assert reached == f"{entry['threshold_reached']}/{entry['seeds']}"
            assert number(steps) == entry['median_threshold_steps']


def test_composite_planning_table_matches_its_records():
    records = json.loads((REPO / 'results/bench/composite_planning.json').read_text())['records']
    rows = table_after('<!-- composites: results/bench/composite_planning.json -->')
    assert len(rows) == len(records)
    for (goal, length, non_move, ms), record in zip(rows, records):
        assert goal == ' + '.join(record['goal'])
        if 'refused' in record:
            assert length == f'refused: {record["refused"]}'
        elif record['length'] is None:
            assert length == 'no plan exists' and number(ms) == record['ms']
        else:
            assert (number(length), number(non_move), number(ms)) == (
                record['length'], record['non_move_actions'], record['ms'])
    within = [r for r in records if (r.get('non_move_actions') or 99) <= 20]
    assert max(r['ms'] for r in within) <= 200  # the README says every such goal met it


def test_grid_cost_table_follows_the_thesis_steps_and_the_throughput_table():
    import yaml

    from hrl_agent.learn.config import load_hparams
    measured = {row[0]: number(row[1]) for row in table_after('### Throughput')}
    rate = {'HRL': measured['HRL, `--torch-threads 1`, two update threads'],
            'DQN': measured['DQN, `--torch-threads 1` (with the HRL and SB3)']}
    thesis = yaml.safe_load((REPO / 'config/experiments/thesis_reference.yaml').read_text())
    hrl, dqn = load_hparams('thesis_hrl', 'hrl'), load_hparams('thesis_dqn', 'dqn')
    budget = {'HRL': hrl.cycles * hrl.collect_steps,
              'DQN': dqn.episodes * dqn.env.max_episode_steps}
    rows = table_after('<!-- grid cost: config/experiments/thesis_reference.yaml')
    cpus, hours, cap_hours = 0, 0, 0
    for label, chain_cpus, steps_s, steps, cost, cap, cap_cost in rows[:2]:
        thesis_steps = sum(float(stage[label.lower()]['steps'][0])
                           if stage[label.lower()]['steps'] else budget[label]
                           for stage in thesis['tables'].values())
        per_cpu_hour = rate[label] * 3600 / number(chain_cpus)  # steps per CPU-hour
        assert number(steps_s) == rate[label]
        assert number(steps) == thesis_steps
        assert number(cap) == 6 * budget[label]
        assert number(cost) == round(3 * thesis_steps / per_cpu_hour)
        assert number(cap_cost) == round(3 * 6 * budget[label] / per_cpu_hour)
        cpus += 3 * number(chain_cpus)
        hours += 3 * thesis_steps / per_cpu_hour
        cap_hours += 3 * 6 * budget[label] / per_cpu_hour
    grid = rows[2]
    assert grid[0] == 'grid'
    assert [number(grid[1]), number(grid[4]), number(grid[6])] == [
        cpus, round(hours), round(cap_hours)]


def test_committing_master_steps_match_their_run_summaries():
    folder = REPO / 'results/specialisation/hrl_table_commit'
    steps = {path.stem: json.loads(path.read_text())['steps_to_threshold']
             for path in folder.glob('*.json')}
    for stage in ('pancakes', 'teapasta'):
        quoted = ' / '.join(f'{steps[f"hrl_table_commit_{stage}_seed{s}"]:,}' for s in range(3))
        assert quoted in README.replace('\n', ' ')


@pytest.mark.parametrize('learner', ['dqn_fast', 'hrl_fast'])
def test_neural_ablation_table_matches_its_records(learner):
    path = f'results/competence/ablation_{learner}.json'
    records = json.loads((REPO / path).read_text())
    rows = table_after(f'<!-- {learner} ablation: {path} -->')
    assert len(rows) == len(records['records'])
    for (_, threshold, greedy, ratio), record in zip(rows, records['records']):
        assert number(threshold) == record['threshold_steps']
        assert number(greedy) == record['greedy_steps']
        assert ratio == ('-' if record['greedy_length_ratio'] is None
                         else f"{record['greedy_length_ratio']:.2f}")


@pytest.mark.parametrize('path', ['results/lifelong/chain_fast.json',
                                  'results/lifelong/graph_bound_seed0.json'])
def test_lifelong_table_is_the_summary_of_its_records(path):
    from hrl_agent.lab import lifelong
    data = json.loads((REPO / path).read_text())
    summary = data['summary']
    assert summary == json.loads(json.dumps(lifelong.summarize(data['records'])))
    marker = f'<!-- lifelong: {path} -->'
    text = README[README.index(marker) + len(marker):].strip()
    table = lifelong.markdown(summary).splitlines()
    assert [line.strip() for line in text.splitlines()[:len(table)]] == table


@pytest.mark.parametrize('path', sorted((REPO / 'results/competence').glob('*.json')),
                         ids=lambda path: path.stem)
def test_every_competence_file_holds_the_summary_of_its_records(path):
    from hrl_agent.lab import competence
    data = json.loads(path.read_text())
    assert data['summary'] == json.loads(json.dumps(competence.summarize(data['records'])))


def test_hierarchy_variants_table_matches_its_summaries():
    files = [('hrl_fast_remind_paths', 'remind_paths_2026-12-22T01-55_summary.json'),
             ('hrl_fast_remind_best_ways', 'hierarchy_remind_best_ways_summary.json'),
             ('hrl_fast_imprint_ways', 'hierarchy_imprint_ways_summary.json')]
    expected = []
    for stage in ('4.1.4', '4.1.5', '4.1.6'):
        for name, file in files:
            data = json.loads((REPO / 'results/main_job' / file).read_text())
            assert data['profile']['hparams']['hrl'] == name
            entry = data['stages'][stage]['hrl']
            matrix = data['metrics']['hrl']['evaluation_matrix'][stage]
            kept, old = entry['retention'][0]
            solved = sum(values[0] >= 100 for values in matrix.values())
            expected.append([stage, f'`{name}`',
                             f"{int(entry['steps'][0]):,}" if entry['steps'] else '-',
                             f"{entry['accuracy'][0]:.0f}%", f'{kept}/{old}',
                             f'{solved}/{len(matrix)}'])
    assert table_after('<!-- hierarchy variants: results/main_job/remind_paths_') == expected


def test_the_serial_runs_of_the_main_job_train_as_the_committed_fused_one():
    folder = REPO / 'results/main_job'
    committed = json.loads((folder / 'fused_2026-12-21T22-54_summary.json').read_text())
    assert committed['profile']['hparams']['hrl'] == 'hrl_fast_remind_paths'
    text = ' '.join(README.split())
    serial = {name: json.loads((folder / f'{name}_summary.json').read_text())
              for name in ('serial_2026-12-21T18-59', 'rerun_2026-12-21T20-32')}
    for run in serial.values():
        assert run['metrics'] == committed['metrics']
        for stage, agents in committed['stages'].items():
            for agent, result in agents.items():
                for name in ('steps', 'accuracy', 'retention', 'reached'):
                    assert run['stages'][stage][agent][name] == result[name]
    loaded = serial['serial_2026-12-21T18-59']['run_time']['since_launch_s']
    assert f'whose committed run took {loaded:.0f} s on a loaded machine ' \
        f'({loaded / 600:.2f}x;' in text
    quiet = serial['rerun_2026-12-21T20-32']['run_time']
    assert f'took {quiet["since_launch_s"]:.0f} s ({quiet["since_launch_s"] / 600:.2f}x; ' \
        f'the runner {quiet["wall_s"]:.0f} s;' in text
    seconds = [', '.join(f"{run['stages'][stage]['hrl']['time_s'][0]:.0f}"
                         for stage in ('4.1.4', '4.1.5', '4.1.6')).rsplit(', ', 1)
               for run in (committed, serial['rerun_2026-12-21T20-32'])]
    assert 'reached their thresholds in {} and {} s of training in the fused run against {} ' \
        'and {} s in that rerun'.format(*seconds[0], *seconds[1]) in text


def test_the_main_jobs_earlier_flat_sets_trained_the_hierarchy_and_tables_alike():
    """dqn_main (10,000 steps) -> dqn_main_imprint (15,000): the rest trained as before."""
    folder = REPO / 'results/main_job'
    later, earlier = (json.loads((folder / name).read_text()) for name in
                      ('remind_paths_2026-12-22T01-55_summary.json',
                       'fused_2026-12-21T22-54_summary.json'))
    assert (later['profile']['hparams']['dqn'], earlier['profile']['hparams']['dqn']) == \
        ('dqn_main_imprint', 'dqn_main')
    assert (later['profile']['max_steps']['dqn'], earlier['profile']['max_steps']['dqn']) == \
        (15000, 10000)
    for agent in ('hrl', 'hrl_table', 'dqn_table'):
        assert later['metrics'][agent] == earlier['metrics'][agent]
        for stage, agents in earlier['stages'].items():
            for name in ('steps', 'accuracy', 'retention', 'reached'):
                assert later['stages'][stage][agent][name] == agents[agent][name]
    flat = later['stages']
    assert [flat[stage]['dqn']['reached'] for stage in flat] == [1, 0, 0, 0, 0, 0]
    text = ' '.join(README.split())
    kept = [f"{flat[stage]['dqn']['retention'][0][0]}/{flat[stage]['dqn']['retention'][0][1]}"
            for stage in ('4.1.4', '4.1.5', '4.1.6')]
    before = ['{}/{}'.format(*earlier['stages'][stage]['dqn']['retention'][0])
              for stage in ('4.1.5', '4.1.6')]
    steps = flat['4.1.1']['dqn']['steps'][0]
    assert f'it met the threshold of 4.1.1 at {steps:,.0f} steps, solved no later stage' \
        f"'s task greedily and kept {kept[0]}, {kept[1]} and {kept[2]}" in text
    assert all(flat[stage]['dqn']['accuracy'] == [0.0] for stage in list(flat)[1:])
    assert f'met no threshold and kept {before[0]} and {before[1]}' in text
    seconds = ', '.join(f"{flat[stage]['hrl']['time_s'][0]:.0f}"
                        for stage in ('4.1.4', '4.1.5', '4.1.6')).rsplit(', ', 1)
    assert '({} and {} s in the later one)'.format(*seconds) in text


def test_the_main_jobs_hierarchy_and_flat_agent_are_quoted_from_its_summary():
    folder = REPO / 'results/main_job'
    current, world, ungated, pairs, previous, before, older = (
        json.loads((folder / name).read_text()) for name in (
            'world_frontier_2026-12-22T12-16_summary.json',
            'world_ways_greedy_2026-12-22T09-18_summary.json',
            'world_ways_2026-12-22T08-01_summary.json',
            'pair_ways_2026-12-22T07-33_summary.json',
            'short_ways_2026-12-22T05-44_summary.json',
            'imprint_ways_cap_2026-12-22T03-06_summary.json',
            'remind_paths_2026-12-22T01-55_summary.json'))
    assert current['profile']['hparams'] == dict(world['profile']['hparams'],
                                                 hrl='hrl_fast_world_frontier')
    assert world['profile']['hparams']['hrl'] == 'hrl_fast_world_ways'
    assert current['profile']['hparams']['dqn'] == 'dqn_main_world_ways'
    assert pairs['profile']['hparams'] == dict(world['profile']['hparams'],
                                               hrl='hrl_fast_pair_ways', dqn='dqn_main_pair_ways')
    assert world['profile']['stop_at_greedy'] and 'stop_at_greedy' not in ungated['profile']
    assert current['profile']['stop_at_greedy']
    assert ungated['profile']['hparams'] == world['profile']['hparams']
    # the world-ways job before stop_at_greedy and the pair-ways job trained alike to it:
    # the same steps, accuracies and retention
    for earlier in (ungated, pairs):
        assert earlier['metrics'] == world['metrics']
        for stage, agents in world['stages'].items():
            for agent, result in agents.items():
                for name in ('steps', 'accuracy', 'retention', 'reached'):
                    assert earlier['stages'][stage][agent][name] == result[name]
    seconds = ungated['run_time']['since_launch_s']
    assert f'{seconds:.0f} s ({seconds / 600:.2f}x; [its summary](results/main_job/' \
        'world_ways_2026-12-22T08-01_summary.json))' in ' '.join(README.split())
    seconds = world['run_time']['since_launch_s']
    assert f'{seconds:.0f} s ({seconds / 600:.2f}x; [its summary](results/main_job/' \
        'world_ways_greedy_2026-12-22T09-18_summary.json))' in ' '.join(README.split())
    # the new set keeps on this seed what the one before kept
    for stage in ('4.1.4', '4.1.5', '4.1.6'):
        assert world['stages'][stage]['hrl']['retention'] == \
            current['stages'][stage]['hrl']['retention']
    steps = ', '.join(f"{int(world['stages'][stage]['hrl']['steps'][0]):,}"
                      for stage in ('4.1.1', '4.1.4', '4.1.5', '4.1.6')).rsplit(', ', 1)
    assert '{} and {} steps for 4.1.1, 4.1.4, 4.1.5 and 4.1.6, the same tasks kept'.format(
        *steps) in ' '.join(README.split())
    seconds = pairs['run_time']['since_launch_s']
    assert f'{seconds:.0f} s ({seconds / 600:.2f}x; [its summary](results/main_job/' \
        'pair_ways_2026-12-22T07-33_summary.json))' in ' '.join(README.split())
    assert previous['profile']['hparams']['hrl'] == 'hrl_fast_short_ways'
    assert before['profile']['hparams']['hrl'] == 'hrl_fast_imprint_ways_cap'
    text = ' '.join(README.split())
    stages = current['stages']
    thesis = {'4.1.1': 4.88e6, '4.1.4': 1.10e6, '4.1.5': 1.31e6, '4.1.6': 6.58e6}
    for stage, wording in (('4.1.1', "in {:,.0f} steps, {:.4f} of the thesis HRL's 4.88e6 and "
                                     "{:.2f}x the HRL table's {:,.0f}"),
                           ('4.1.4', "make_soup in {:,.0f} steps ({:.4f} of the thesis's 1.10e6, "
                                     "{:.2f}x the table's {:,.0f})"),
                           ('4.1.5', 'clean_stove in {:,.0f} ({:.4f} of 1.31e6, {:.2f}x the '
                                     "table's {:,.0f})"),
                           ('4.1.6', 'make_pancakes in {:,.0f} ({:.4f} of 6.58e6, {:.2f}x the '
                                     "table's {:,.0f};")):
        steps, table = stages[stage]['hrl']['steps'][0], stages[stage]['hrl_table']['steps'][0]
        assert wording.format(steps, steps / thesis[stage], steps / table, table) in text, stage
    transfer = stages['4.1.6']['hrl']['steps'][0] / stages['4.1.1']['hrl']['steps'][0]
    assert f"over 4.1.1's steps {transfer:.2f}, the earlier tasks did not help" in text
    assert not stages['4.1.2']['hrl']['steps'] and not stages['4.1.3']['hrl']['steps']
    kept = [stages[stage]['hrl']['retention'][0] for stage in ('4.1.4', '4.1.5', '4.1.6')]
    assert kept == [[1, 2], [2, 3], [3, 4]]
    assert 'it retains 1 of 2, 2 of 3 and 3 of 4 old tasks' in text
    final = current['metrics']['hrl']['evaluation_matrix']['4.1.6']
    assert [task for task, values in final.items() if values[0] < 100] == ['make_pasta']
    assert 'ends 4.1.6 with four of its five tasks at 100% greedy (clean_stove, make_tea, ' \
        'make_soup, make_pancakes)' in text
    detours = json.loads((REPO / 'results/optimality/world_frontier_2026-12-22T12-16.json')
                         .read_text())['runs']
    for agent, bound, count in (('hrl', 1.18, 4), ('dqn', 1.11, 3)):
        records = detours[f'runs/experiments/main/{agent}/seed0/4.1.6/train']
        solved = [r['length'] / r['optimal'] for r in records if r['solved']]
        assert len(solved) == count and bound - 0.01 < max(solved) <= bound + 0.005
    assert 'each within 1.18x the optimum' in text and 'each within 1.11x the optimum' in text
    before_detours = json.loads((REPO / 'results/optimality/world_ways_2026-12-22T09-18.json')
                                .read_text())['runs']
    solved = [r['length'] / r['optimal'] for run in ('4.1.1', '4.1.6') for r in before_detours[
        f'runs/experiments/main/hrl/seed0/{run}/train'] if r['solved']]
    assert 1.05 < max(solved) <= 1.06 and 'every solved task within 1.06x the optimum' in text
    earlier = previous['stages']
    steps = ', '.join(f"{int(earlier[stage]['hrl']['steps'][0]):,}"
                      for stage in ('4.1.1', '4.1.4', '4.1.5')).rsplit(', ', 1)
    assert 'needed {} and {} steps for 4.1.1, 4.1.4 and 4.1.5, found no make_pancakes ' \
        "success in 4.1.6's 10,000 steps".format(*steps) in text
    assert not earlier['4.1.6']['hrl']['steps']
    assert 'retained {}, {} and {}, ended with three of five tasks'.format(*(
        '{} of {}'.format(*earlier[stage]['hrl']['retention'][0])
        for stage in ('4.1.4', '4.1.5', '4.1.6'))) in text
    for file, wording in ((before, 'needed {} and {} steps for 4.1.1, 4.1.4, 4.1.5 and 4.1.6'),
                          (older, 'needed {} and {} steps for the same four stages')):
        steps = ', '.join(f"{int(file['stages'][stage]['hrl']['steps'][0]):,}"
                          for stage in ('4.1.1', '4.1.4', '4.1.5', '4.1.6')).rsplit(', ', 1)
        assert wording.format(*steps) in text
    assert 'retained {}, {} and {}, ended with four of five tasks'.format(*(
        '{} of {}'.format(*before['stages'][stage]['hrl']['retention'][0])
        for stage in ('4.1.4', '4.1.5', '4.1.6'))) in text
    flat = stages['4.1.1']['dqn']['steps'][0]
    ratio = current['metrics']['dqn']['optimality_ratio']['make_pancakes'][0]
    table = stages['4.1.1']['dqn_table']['steps'][0]
    assert f'met the threshold of 4.1.1 alone, at {flat:,.0f} steps ' \
        f"({flat / table:.2f}x the Q table's" in text
    assert f'make_pancakes in {16 * ratio:.0f} steps ({ratio:.2f}x the optimum)' in text
    kept = [stages[stage]['dqn']['retention'][0] for stage in ('4.1.4', '4.1.5', '4.1.6')]
    assert 'retention {}, {}, {}'.format(*(f'{a}/{b}' for a, b in kept)) in text
    assert kept == [earlier[stage]['dqn']['retention'][0] for stage in ('4.1.4', '4.1.5', '4.1.6')]
    assert f"it met the threshold of 4.1.1 at {earlier['4.1.1']['dqn']['steps'][0]:,.0f} " \
        'steps and kept the same tasks' in text
    earlier = before['stages']
    kept = [earlier[stage]['dqn']['retention'][0] for stage in ('4.1.4', '4.1.5', '4.1.6')]
    ratio = before['metrics']['dqn']['optimality_ratio']['make_pancakes'][0]
    assert f"it met the threshold of 4.1.1 at {earlier['4.1.1']['dqn']['steps'][0]:,.0f} " \
        f'steps, walked make_pancakes in {16 * ratio:.0f} steps and kept ' \
        '{}, {} and {}'.format(*(f'{a}/{b}' for a, b in kept)) in text


def test_polish_table_matches_its_run_summaries():
    expected = []
    for task in ('make_pancakes', 'make_soup', 'clean_stove'):
        for seed in (0, 1):
            row = [task, str(seed)]
            for name in ('hrl_fast', 'hrl_fast_polish'):
                run = json.loads((REPO / f'results/polish/{name}_{task}_seed{seed}.json')
                                 .read_text())
                assert run['tasks'] == [task] and run['steps'] >= 30000
                threshold = run['steps_to_threshold']
                row += [f'{threshold:,}' if threshold else '-',
                        f"{run['accuracy'][task] * 100:.0f}%, {run['mean_length'][task]:.0f}"
                        f" / {run['optimal_length'][task]:.0f}"]
            expected.append(row)
    assert table_after('<!-- polish: results/polish/ -->') == expected


def polish_steps_rows() -> list:
    """The rows the README's polishing-steps table must show, from the competence records."""
    data = json.loads((REPO / 'results/competence/polish_near_optimal.json').read_text())
    rows = []
    for name in ('hrl_fast', 'hrl_fast_polish', 'hrl_fast_polish_20', 'hrl_fast_polish_imprint',
                 'hrl_fast_short_ways', 'hrl_fast_world_ways'):
        for task in ('make_pancakes', 'make_soup', 'clean_stove'):
            runs = sorted((r for r in data['records'] if r['hparams'] == name and
                           r['task'] == task), key=lambda r: r['seed'])
            assert [r['seed'] for r in runs] == [0, 1]
            assert all(r['near_optimal'] == 1.1 and r['threshold_steps'] for r in runs)

            def cells(values):
                return ', '.join('-' if v is None else f'{v:,}' for v in values)
            near = [r['near_optimal_steps'] for r in runs]
            after = [[accuracy for steps, accuracy in r['evaluations']
                      if steps > r['threshold_steps']] for r in runs]
            rows.append([f'`{name}`', task, cells(r['threshold_steps'] for r in runs),
                         cells(near), cells(None if n is None else n - r['threshold_steps']
                                            for n, r in zip(near, runs)),
                         ', '.join(f'{sum(a < 1 for a in accuracies)}/{len(accuracies)}'
                                   for accuracies in after)])
    return rows


def test_polishing_steps_table_matches_the_competence_records():
    assert table_after('<!-- polish steps: results/competence/polish_near_optimal.json -->') \
        == polish_steps_rows()
    failed = {}
    for row in polish_steps_rows():
        for cell in row[-1].split(', '):
            lost, evaluations = (int(n) for n in cell.split('/'))
            totals = failed.setdefault(row[0].strip('`'), [0, 0])
            totals[0] += lost
            totals[1] += evaluations
    text = ' '.join(README.split())
    assert '({} of {} evaluations with `hrl_fast_polish`, {} of {} without polishing)'.format(
        *failed['hrl_fast_polish'], *failed['hrl_fast']) in text
    assert 'more of the time ({} of {})'.format(*failed['hrl_fast_polish_imprint']) in text
    records = json.loads((REPO / 'results/competence/polish_near_optimal.json').read_text())
    runs = [r for r in records['records'] if r['hparams'] == 'hrl_fast_short_ways']
    near = [r for r in runs if r['near_optimal_steps'] is not None]
    assert len(runs) == 6 and len(near) == 5
    assert all(r['near_optimal_length_ratio'] == 1.0 for r in near)
    assert all(r['near_optimal_steps'] == r['greedy_steps'] for r in near)  # the first solving
    steps = [r['near_optimal_steps'] for r in near]
    before = sum(r['near_optimal_steps'] < r['threshold_steps'] for r in near)
    assert f'gets five of the six runs to the optimum itself at their first solving greedy ' \
        f'episode, {min(steps):,}-{max(steps):,} steps in, four of them before the threshold' \
        in text and before == 4
    (left,) = [r for r in runs if r['near_optimal_steps'] is None]
    assert (left['task'], left['seed'], left['steps'] >= 30000) == ('make_pancakes', 0, True)
    assert f"stays at {16 * left['greedy_length_ratio']:.0f} steps for 16 " \
        f"({left['greedy_length_ratio']:.2f}x)" in text
    world = [r for r in records['records'] if r['hparams'] == 'hrl_fast_world_ways']
    assert len(world) == 6 and all(r['near_optimal_length_ratio'] == 1.0 and
                                   r['near_optimal_steps'] == r['greedy_steps'] for r in world)
    steps = [r['near_optimal_steps'] for r in world]
    before = sum(r['near_optimal_steps'] < r['threshold_steps'] for r in world)
    assert f'gets all six there at their first solving greedy episode, {min(steps):,}-' \
        f'{max(steps):,} steps in, {before} of them before the threshold' in text


def dqn_imprint_rows() -> list:
    """The README's flat-imprint table: dqn_main (fast_sets.json) beside dqn_main_imprint."""
    folder = REPO / 'results/competence'
    plain = {(r['task'], r['seed']): r for r in json.loads(
        (folder / 'fast_sets.json').read_text())['records'] if r['learner'] == 'dqn'}
    imprint = {(r['task'], r['seed']): r for r in json.loads(
        (folder / 'dqn_imprint.json').read_text())['records']}
    assert {r['hparams'] for r in imprint.values()} == {'dqn_main_imprint'}

    def steps(value):
        return '-' if value is None else f'{value:,}'
    rows = []
    for task in ('make_pancakes', 'make_tea', 'clean_stove', 'make_soup'):
        for seed in (0, 1, 2):
            row = [task, str(seed)]
            for run in (plain[task, seed], imprint[task, seed]):
                ratio = run['greedy_length_ratio']
                row += [steps(run['threshold_steps']), steps(run['greedy_steps']),
                        '-' if ratio is None else f'{ratio:.2f}']
            rows.append(row)
    return rows


def test_the_flat_imprint_curriculum_is_quoted_from_its_summary():
    folder = REPO / 'results/main_job'
    imprint = json.loads((folder / 'flat_imprint_summary.json').read_text())
    plain = json.loads((folder / 'fused_2026-12-21T22-54_summary.json').read_text())
    assert imprint['profile']['hparams']['dqn'] == 'dqn_main_imprint'
    assert plain['profile']['hparams']['dqn'] == 'dqn_main'
    stages = imprint['stages']
    assert sum(stages[stage]['dqn']['reached'] for stage in stages) == 0
    accuracy = [run['stages']['4.1.1']['dqn']['accuracy'][0] for run in (imprint, plain)]
    kept = [run['stages']['4.1.5']['dqn']['retention'][0] for run in (imprint, plain)]
    final = imprint['metrics']['dqn']['evaluation_matrix']['4.1.6']
    text = ' '.join(README.split())
    assert f"solves 4.1.1's make_pancakes ({accuracy[0]:.0f}% against `dqn_main`'s " \
        f'{accuracy[1]:.0f}%)' in text
    assert kept[0] == [2, 3] and kept[1] == [1, 3]
    assert 'keeps two of three old tasks after 4.1.5 (against one)' in text
    assert sum(values[0] >= 100 for values in final.values()) == 0 and len(final) == 5
    assert 'after 4.1.6 it solves none of five' in text
    assert f"the runner {imprint['run_time']['wall_s']:.0f} s on two cores" in text


def test_flat_imprint_table_matches_the_competence_records():
    assert table_after('<!-- dqn imprint: results/competence/dqn_imprint.json -->') == \
        dqn_imprint_rows()
    rows = dqn_imprint_rows()
    solved = [sum(row[i] != '-' for row in rows) for i in (3, 6)]
    ratios = [[float(row[i]) for row in rows if row[i] != '-'] for i in (4, 7)]
    text = ' '.join(README.split())
    assert f'({solved[1]} of {len(rows)}, against {solved[0]} of {len(rows)} in 60,000' in text
    assert f'the greedy episodes are {min(ratios[1]):.2f}-{max(ratios[1]):.2f}x the optimum ' \
        f"(`dqn_main`'s {min(ratios[0]):.2f}-{max(ratios[0]):.2f} where it solved)" in text


def test_the_fused_updates_figures_are_the_benchmarks_and_the_main_jobs():
    docs = ' '.join((REPO / 'docs/agents.md').read_text(encoding='utf-8').split())
    bench = json.loads((REPO / 'results/bench/fused_updates.json').read_text())
    assert bench['same_weights'] is True
    mean = bench['mean_ms_per_block']
    assert f"{mean['serial']:.1f} ms a block serial, {mean['fused']:.1f} ms fused " \
        f"({bench['fused_over_serial']:.2f}x)" in docs
    assert f"`{bench['command']}`" in docs
    folder = REPO / 'results/main_job'
    fused, serial = (json.loads((folder / name).read_text())['stages'] for name in
                     ('fused_2026-12-21T22-54_summary.json',
                      'rerun_2026-12-21T20-32_summary.json'))
    ratios = [fused[stage]['hrl']['time_s'][0] / serial[stage]['hrl']['time_s'][0]
              for stage in ('4.1.4', '4.1.5', '4.1.6')]
    assert f'thresholds in {min(ratios):.2f}-{max(ratios):.2f}x the seconds' in docs
    before, after = (json.loads((folder / name).read_text())['run_time']['since_launch_s']
                     for name in ('rerun_2026-12-21T20-32_summary.json',
                                  'fused_2026-12-21T22-54_summary.json'))
    assert f'the whole job went from {before:.0f} s to {after:.0f} s' in docs


CHAIN_SETS = ('hrl_table', 'hrl_fast_remind_paths', 'hrl_fast_remind_paths_cap',
              'hrl_fast_imprint_ways_cap', 'hrl_fast_short_ways')


def chain_results(name: str, seed: int) -> dict:
    folder = REPO / 'results/lifelong/main_chain' / name / f'seed{seed}'
    return {stage: json.loads((folder / f'{stage}.json').read_text())
            for stage in ('4.1.4', '4.1.5', '4.1.6')}


def test_the_main_chain_table_matches_its_result_files():
    expected = []
    for name in CHAIN_SETS:
        for seed in range(3):
            results = chain_results(name, seed)
            cells = []
            for result in results.values():
                assert result['seed'] == seed
                steps = result['steps_to_threshold']
                cell = '-' if steps is None else f'{steps:,}'
                cells.append(cell + (f" (greedy {result['accuracy']:.0f}%)"
                                     if result['accuracy'] < 100 else ''))
            final = results['4.1.6']['evaluation'].values()
            expected.append([f'`{name}`', str(seed), *cells,
                             ', '.join('{}/{}'.format(*r['retention']) for r in results.values()),
                             f'{sum(e["accuracy"] >= 100 for e in final)}/{len(final)}'])
    assert table_after('<!-- main chain: results/lifelong/main_chain -->') == expected


def test_the_main_chain_counts_are_the_result_files():
    def counts(name):
        runs = [chain_results(name, seed) for seed in range(3)]
        table = [chain_results('hrl_table', seed) for seed in range(3)]
        stages = [(r, t) for run, ref in zip(runs, table) for r, t in
                  zip(run.values(), ref.values())]
        reached = [r for r, _ in stages if r['steps_to_threshold'] is not None]
        return {'reached': len(reached),
                'reached_solved': sum(r['accuracy'] >= 100 for r in reached),
                'within_3x': sum(r['steps_to_threshold'] is not None and
                                 r['steps_to_threshold'] <= 3 * t['steps_to_threshold']
                                 for r, t in stages),
                'kept': sum(r['retention'][0] for r, _ in stages),
                'final': sum(e['accuracy'] >= 100 for run in runs
                             for e in run['4.1.6']['evaluation'].values())}
    cap, plain, no_way, short = (counts(name) for name in (
        'hrl_fast_imprint_ways_cap', 'hrl_fast_remind_paths', 'hrl_fast_remind_paths_cap',
        'hrl_fast_short_ways'))
    assert cap == {'reached': 9, 'reached_solved': 8, 'within_3x': 8, 'kept': 11, 'final': 8}
    assert short == {'reached': 8, 'reached_solved': 8, 'within_3x': 8, 'kept': 11, 'final': 9}
    assert plain == {'reached': 8, 'reached_solved': 7, 'within_3x': 4, 'kept': 12, 'final': 10}
    assert no_way['kept'] == 8
    text = ' '.join(README.split())
    assert '(9 of 9; greedy-solved 8 of 9) against 8 of 9 (7 of them greedy-solved)' in text
    assert "within 3x the HRL table's steps on 8 of 9 stage runs against 4 of 9" in text
    assert 'the old-task checks kept are 11 of 27 against 12, and the tasks at 100% after ' \
        '4.1.6 8 of 15 against 10' in text
    assert 'retention is lower (8 of 27)' in text
    assert 'the lifelong stages meet 8 of 9 thresholds (all greedy-solved) against 9 of 9, ' \
        'keep the same 11 of 27 old-task checks and end 4.1.6 with 9 of 15 tasks at 100% ' \
        'against 8' in text
    # seed 0 of each main-job set is that job's own run of those stages
    for name, file in (('hrl_fast_short_ways', 'short_ways_2026-12-22T05-44_summary.json'),
                       ('hrl_fast_imprint_ways_cap',
                        'imprint_ways_cap_2026-12-22T03-06_summary.json'),
                       ('hrl_fast_remind_paths', 'remind_paths_2026-12-22T01-55_summary.json')):
        job = json.loads((REPO / 'results/main_job' / file).read_text())['stages']
        assert [chain_results(name, 0)[stage]['steps_to_threshold']
                for stage in ('4.1.4', '4.1.5', '4.1.6')] == \
            [(job[stage]['hrl']['steps'] or [None])[0] for stage in ('4.1.4', '4.1.5', '4.1.6')]


FLAT_STAGES = ('4.1.1', '4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6')


def flat_chain(name: str, seed: int) -> dict:
    folder = REPO / 'results/lifelong/main_chain' / name / f'seed{seed}'
    return {stage: json.loads((folder / f'{stage}.json').read_text()) for stage in FLAT_STAGES}


def flat_chain_rows(name: str, label: str) -> tuple:
    """A flat chain table's rows for seeds 0-2 of ``name``, and (thresholds, kept, solved)."""
    rows, met, kept, final = [], 0, 0, 0
    for seed in range(3):
        results = flat_chain(name, seed)
        assert {r['seed'] for r in results.values()} == {seed}
        reached = [stage for stage, r in results.items() if r['steps_to_threshold']]
        retained = [results[stage]['retention'] for stage in ('4.1.4', '4.1.5', '4.1.6')]
        solved = sum(e['accuracy'] >= 100 for e in results['4.1.6']['evaluation'].values())
        rows.append([label, str(seed), ', '.join(reached),
                     ' / '.join(f"{r['accuracy']:.0f}" for r in results.values()),
                     ', '.join('{}/{}'.format(*r) for r in retained), f'{solved}/5'])
        met, kept, final = met + len(reached), kept + sum(r[0] for r in retained), \
            final + solved
    return rows, (met, kept, final)


def test_the_flat_chain_table_and_counts_match_the_result_files():
    expected, totals = [], {}
    for name in ('dqn_main_imprint', 'dqn_main_imprint_cap', 'dqn_main_short_ways',
                 'dqn_main_pair_ways', 'dqn_main_world_ways', 'dqn_main_world_cells',
                 'dqn_main_goal_walk'):
        rows, totals[name] = flat_chain_rows(name, f'`{name}`')
        expected += rows
    assert table_after('<!-- flat chain: results/lifelong/main_chain -->') == expected
    assert totals == {'dqn_main_imprint': (3, 10, 7), 'dqn_main_imprint_cap': (6, 13, 7),
                      'dqn_main_short_ways': (6, 20, 10), 'dqn_main_pair_ways': (7, 21, 11),
                      'dqn_main_world_ways': (8, 23, 13), 'dqn_main_world_cells': (8, 23, 12),
                      'dqn_main_goal_walk': (8, 25, 15)}
    text = ' '.join(README.split())
    assert 'The cap meets 6 stage thresholds of 18 against 3 and keeps 13 old-task checks of ' \
        '27 against 10; the tasks at 100% after 4.1.6 are 7 of 15 with both' in text
    steps = flat_chain('dqn_main_imprint_cap', 2)['4.1.2']['steps_to_threshold']
    assert f'make_tea and make_pasta together, in {steps:,} steps' in text
    assert 'it meets as many thresholds, 6 of 18, and keeps 20 of 27 old-task checks, with ' \
        '10 of 15 tasks at 100% after 4.1.6' in text
    short = flat_chain('dqn_main_short_ways', 2)
    pasta = short['4.1.6']['evaluation']['make_pasta']
    assert pasta['accuracy'] == 100 and pasta['mean_length'] == pasta['optimal_length'] == 27
    assert f"its seed 2 meets 4.1.2 in {short['4.1.2']['steps_to_threshold']:,} steps and " \
        'walks make_pasta in 27 steps, the optimum' in text
    assert 'it meets 7 of 18 thresholds, keeps 21 of 27 old-task checks and ends 4.1.6 with ' \
        '11 of 15 tasks at 100%' in text
    pairs = flat_chain('dqn_main_pair_ways', 2)
    assert [stage for stage, r in pairs.items() if not r['steps_to_threshold']] == ['4.1.3']
    assert [pairs[stage]['retention'] for stage in ('4.1.4', '4.1.5', '4.1.6')] == \
        [[2, 2], [3, 3], [4, 4]]
    assert pairs['4.1.6']['evaluation']['make_pasta']['mean_length'] == 27
    assert 'it meets 8 of 18 thresholds, keeps 23 of 27 old-task checks and ends 4.1.6 with ' \
        '13 of 15 tasks at 100%' in text
    for seed in (1, 2):
        final = flat_chain('dqn_main_world_ways', seed)['4.1.6']
        assert final['steps_to_threshold'] and all(
            e['accuracy'] == 100 and e['mean_length'] == e['optimal_length']
            for e in final['evaluation'].values())
    pasta = [r['evaluation']['make_pasta']['accuracy']
             for r in flat_chain('dqn_main_world_ways', 1).values()
             if 'make_pasta' in r['evaluation']]
    assert pasta == [0, 0, 0, 100, 100]  # 4.1.2, 4.1.3, 4.1.4, 4.1.5, 4.1.6
    # seed 0 of each is a main job's own flat run
    cells = [flat_chain('dqn_main_world_cells', seed) for seed in range(3)]
    assert [run['4.1.1']['steps_to_threshold'] for run in cells] == [4934, 6135, 4624]
    assert [flat_chain('dqn_main_world_ways', seed)['4.1.1']['steps_to_threshold']
            for seed in range(3)] == [8444, 5304, 10183]
    assert 'on seeds 0 and 2 (4,934 and 4,624 steps against 8,444 and 10,183) and later on ' \
        'seed 1 (6,135 against 5,304)' in text and 'it meets 8 of 18 thresholds, keeps 23 of ' \
        '27 old-task checks and ends 4.1.6 with 12 of 15 tasks at 100%, level with' in text
    for name, file in (('dqn_main_world_cells', 'flat_cells_2026-12-22T12-31_summary.json'),
                       ('dqn_main_world_ways', 'world_frontier_2026-12-22T12-16_summary.json'),
                       ('dqn_main_goal_walk', GOAL_WALK_JOB.name),
                       ('dqn_main_pair_ways', 'pair_ways_2026-12-22T07-33_summary.json'),
                       ('dqn_main_short_ways', 'short_ways_2026-12-22T05-44_summary.json'),
                       ('dqn_main_imprint_cap', 'imprint_ways_cap_2026-12-22T03-06_summary.json'),
                       ('dqn_main_imprint', 'remind_paths_2026-12-22T01-55_summary.json')):
        job = json.loads((REPO / 'results/main_job' / file).read_text())['stages']
        assert [r['accuracy'] for r in flat_chain(name, 0).values()] == \
            [job[stage]['dqn']['accuracy'][0] for stage in FLAT_STAGES]


SHORT_TASKS = ('clean_stove', 'make_tea', 'make_soup', 'make_pasta', 'make_pancakes')


def test_the_short_ways_table_and_ratios_match_the_result_files():
    expected, ratios = [], {}
    for name in ('hrl_fast_imprint_ways_cap', 'hrl_fast_short_ways'):
        for seed in range(3):
            final = chain_results(name, seed)['4.1.6']['evaluation']
            cells = []
            for task in SHORT_TASKS:
                record = final[task]
                solved = record['accuracy'] >= 100
                cells.append(f"{record['mean_length']:.0f} / {record['optimal_length']:.0f}"
                             if solved else '-')
                if solved:
                    ratios.setdefault(name, []).append(record['mean_length'] /
                                                       record['optimal_length'])
            expected.append([f'`{name}`', str(seed), *cells])
    assert table_after('<!-- short ways: results/lifelong/main_chain -->') == expected
    text = ' '.join(README.split())
    short, before = ratios['hrl_fast_short_ways'], ratios['hrl_fast_imprint_ways_cap']
    near = sum(ratio <= 1.1 for ratio in short)
    assert f'the greedy episodes after 4.1.6 are {min(short):.2f}-{max(short):.2f}x the ' \
        f'optimum (within 1.1x on {near} of the {len(short)} solved) against ' \
        f'{min(before):.2f}-{max(before):.2f}x' in text
    folder = REPO / 'results/lifelong/main_chain/hrl_fast_short_ways'
    spent = [json.loads((folder / f'seed{seed}' / f'{stage}.json').read_text())[
        'shortening_steps'] for seed in range(3) for stage in ('4.1.2', '4.1.4', '4.1.5', '4.1.6')]
    spent = [steps for steps in spent if steps]
    assert f'The shortening took {min(spent):,}-{max(spent):,} steps in a stage' in text


MORE_SEEDS = (3, 4, 5)
# the chains run with stop_at_greedy (the main profile's since it joined): the set and switch
CHAIN_LABELS = {'hrl_fast_world_ways_greedy_stop': '`hrl_fast_world_ways`, `stop_at_greedy`',
                'hrl_fast_guarded_ways': '`hrl_fast_guarded_ways`, `stop_at_greedy`',
                'hrl_fast_world_frontier': '`hrl_fast_world_frontier`, `stop_at_greedy`',
                'hrl_fast_guarded_frontier': '`hrl_fast_guarded_frontier`, `stop_at_greedy`',
                'hrl_fast_guarded_goal_walk_before_way_fix':
                    '`hrl_fast_guarded_goal_walk`, before the fix'}


def chain_row(name: str, seeds, within_column: bool = True) -> list:
    """A chain table's row over the lifelong stages of ``seeds``.

    Thresholds met (greedy-solved) and within 3x the HRL table's steps, old-task checks
    kept, tasks at 100% after 4.1.6, their greedy / optimal range and how many are within
    1.1x (``within_column``).
    """
    runs = [chain_results(name, seed) for seed in seeds]
    table = [chain_results('hrl_table', seed) for seed in seeds]
    assert [run['4.1.6']['seed'] for run in runs] == list(seeds)
    stages = [(r, t) for run, ref in zip(runs, table)
              for r, t in zip(run.values(), ref.values())]
    reached = [r for r, _ in stages if r['steps_to_threshold'] is not None]
    within = sum(r['steps_to_threshold'] is not None and
                 r['steps_to_threshold'] <= 3 * t['steps_to_threshold'] for r, t in stages)
    final = [e for run in runs for e in run['4.1.6']['evaluation'].values()]
    solved = [e['mean_length'] / e['optimal_length'] for e in final if e['accuracy'] >= 100]
    greedy = sum(r['accuracy'] >= 100 for r in reached)
    checks = len(stages)  # 4.1.4-4.1.6 of each seed, with 2 + 3 + 4 old tasks
    row = [CHAIN_LABELS.get(name, f'`{name}`'), f'{len(reached)}/{checks} ({greedy})',
           f'{within}/{checks}', f"{sum(r['retention'][0] for r, _ in stages)}/{3 * checks}",
           f'{len(solved)}/{len(final)}', f'{min(solved):.2f}-{max(solved):.2f}x']
    if within_column:
        row.append(f'{sum(ratio <= 1.1 for ratio in solved)}/{len(solved)}')
    return row


def more_seeds_rows() -> list:
    """The README's seeds 3-5 table: per set, the chain's counts against the HRL table's."""
    return [chain_row(name, MORE_SEEDS, within_column=False)
            for name in ('hrl_fast_imprint_ways_cap', 'hrl_fast_short_ways')]


def test_the_more_seeds_table_matches_the_result_files():
    assert table_after('<!-- more seeds: results/lifelong/main_chain -->') == more_seeds_rows()
    totals = {}
    for name in ('hrl_fast_imprint_ways_cap', 'hrl_fast_short_ways'):
        runs = [chain_results(name, seed) for seed in range(6)]
        table = [chain_results('hrl_table', seed) for seed in range(6)]
        stages = [(r, t) for run, ref in zip(runs, table)
                  for r, t in zip(run.values(), ref.values())]
        totals[name] = (
            sum(r['steps_to_threshold'] is not None for r, _ in stages),
            sum(r['steps_to_threshold'] is not None and
                r['steps_to_threshold'] <= 3 * t['steps_to_threshold'] for r, t in stages),
            sum(r['retention'][0] for r, _ in stages),
            sum(e['accuracy'] >= 100 for run in runs for e in run['4.1.6']['evaluation'].values()),
            [seed for seed, run in enumerate(runs) if run['4.1.6']['steps_to_threshold'] is None])
    short, cap = totals['hrl_fast_short_ways'], totals['hrl_fast_imprint_ways_cap']
    text = ' '.join(README.split())
    assert f'Over the six seeds the shortened set meets {short[0]} of 18 lifelong thresholds ' \
        f'against {cap[0]}, is within 3x the table on {short[1]} of 18 with both, keeps ' \
        f'{short[2]} of 54 old-task checks against {cap[2]} and ends 4.1.6 with {short[3]} of ' \
        f'30 tasks at 100% against {cap[3]}' in text and short[1] == cap[1]
    assert (short[4], cap[4]) == ([0, 3], [5])
    assert "Its 4.1.6 fails on seeds 0 and 3, the other set's on seed 5" in text
    folder = REPO / 'results/lifelong/main_chain/hrl_fast_short_ways/seed3'
    pasta = json.loads((folder / '4.1.2.json').read_text())['evaluation']['make_pasta']
    assert (pasta['accuracy'], pasta['mean_length'], pasta['optimal_length']) == (100, 30, 27)
    assert [r['retention'] for r in chain_results('hrl_fast_short_ways', 3).values()] == \
        [[2, 2], [3, 3], [4, 4]]


SIX_SEED_SETS = ('hrl_fast_imprint_ways_cap', 'hrl_fast_short_ways', 'hrl_fast_pair_ways',
                 'hrl_fast_world_ways', 'hrl_fast_world_ways_greedy_stop',
                 'hrl_fast_guarded_ways')


def six_seed_rows() -> list:
    """The README's six-seed table of the shortening sets, from their chain result files."""
    return [chain_row(name, range(6)) for name in SIX_SEED_SETS]


def test_the_six_seed_table_matches_the_result_files():
    rows = six_seed_rows()
    assert table_after('<!-- six seeds: results/lifelong/main_chain -->') == rows
    # seed 0 of the pair and world sets is the main job's run of those stages (the same
    # steps, accuracies and retention with both sets)
    job, world_job = (json.loads((REPO / 'results/main_job' / name).read_text())['stages']
                      for name in ('world_frontier_2026-12-22T12-16_summary.json',
                                   'world_ways_greedy_2026-12-22T09-18_summary.json'))
    for name, summary in (('hrl_fast_pair_ways', world_job), ('hrl_fast_world_ways', world_job),
                          ('hrl_fast_world_ways_greedy_stop', world_job),
                          ('hrl_fast_world_frontier', job)):
        assert [chain_results(name, 0)[stage]['steps_to_threshold']
                for stage in ('4.1.4', '4.1.5', '4.1.6')] == \
            [summary[stage]['hrl']['steps'][0] for stage in ('4.1.4', '4.1.5', '4.1.6')]
    for name in ('hrl_fast_pair_ways', 'hrl_fast_world_ways'):
        folder = REPO / 'results/lifelong/main_chain' / name
        tea = [json.loads((folder / f'seed{seed}' / '4.1.2.json').read_text())[
            'evaluation']['make_tea']['accuracy'] for seed in range(6)]
        final = [chain_results(name, seed)['4.1.6']['evaluation'] for seed in range(6)]
        assert [seed for seed in range(6) if tea[seed] < 100] == [0, 1, 2, 3, 5]
        assert [seed for seed in (0, 1, 2, 3, 5) if final[seed]['make_tea']['accuracy'] >= 100] \
            == [0, 3]
        assert [seed for seed in range(6) if final[seed]['make_pasta']['accuracy'] >= 100] == [3]
        assert chain_results(name, 3)['4.1.4']['steps_to_threshold'] is None
    # stop_at_greedy changes seed 4 alone: its 4.1.5 trains on until clean_stove is solved
    gated = [chain_results('hrl_fast_world_ways_greedy_stop', seed) for seed in range(6)]
    for seed in range(6):
        plain = chain_results('hrl_fast_world_ways', seed)
        assert gated[seed]['4.1.5']['profile'] == 'greedy_chain' or seed == 0
        changed = [stage for stage in plain if plain[stage]['total_steps'] !=
                   gated[seed][stage]['total_steps']]
        assert changed == (['4.1.5', '4.1.6'] if seed == 4 else [])
    stage = gated[4]['4.1.5']
    assert (stage['steps_to_threshold'], stage['greedy_solved_steps'], stage['accuracy']) == \
        (1155, 2157, 100)
    assert "seed 4's 4.1.5 trains on from 1,155 steps to 2,157" in ' '.join(README.split())
    world = [chain_results('hrl_fast_world_ways', seed) for seed in range(6)]
    assert [seed for seed in range(6) if world[seed]['4.1.6']['steps_to_threshold'] is None] \
        == [1]
    assert world[1]['4.1.6']['evaluation']['make_pancakes']['accuracy'] == 100
    assert world[4]['4.1.5']['steps_to_threshold'] and world[4]['4.1.5']['accuracy'] == 0
    assert all(chain_results('hrl_fast_pair_ways', seed)['4.1.6']['steps_to_threshold']
               for seed in range(6))
    text = ' '.join(README.split())
    assert rows[-2][-1] == rows[-3][-1] == '21/21' and rows[-4][-1] == '15/21' and \
        rows[1][-1] == '13/20'
    # guard_stage_ways: 4.1.2 solves make_tea greedily on more seeds, make_pasta on none
    solved = {name: {task: [seed for seed in range(6) if json.loads(
        (REPO / 'results/lifelong/main_chain' / name / f'seed{seed}' / '4.1.2.json')
        .read_text())['evaluation'][task]['accuracy'] >= 100]
        for task in ('make_tea', 'make_pasta')}
        for name in ('hrl_fast_world_ways', 'hrl_fast_guarded_ways')}
    assert solved == {'hrl_fast_world_ways': {'make_tea': [4], 'make_pasta': [3]},
                      'hrl_fast_guarded_ways': {'make_tea': [0, 3, 4], 'make_pasta': []}}
    assert all(chain_results('hrl_fast_guarded_ways', seed)['4.1.4']['profile'] ==
               'guarded_chain' for seed in range(6))
    assert 'every task solved after 4.1.6 on every seed is walked within 1.06x the optimum ' \
        '(21 of 21' in text


def test_make_pasta_alone_with_the_shortening_sets_is_quoted_from_its_record():
    data = json.loads((REPO / 'results/competence/pasta_alone_pair_ways.json').read_text())
    (record,) = data['records']
    assert (record['hparams'], record['seed'], record['steps']) == \
        ('hrl_fast_pair_ways', 1, 250000)
    assert max(rate for _, rate in record['success_curve']) == 0
    assert f"greedy success in 250,000 steps ({record['train_s']:,.0f} s of training)" in \
        ' '.join(README.split())


def test_the_long_pasta_stage_is_quoted_from_its_result_files():
    folder = REPO / 'results/lifelong/long_4.1.2/hrl_fast_world_ways'
    runs = [json.loads((folder / f'seed{seed}' / '4.1.2.json').read_text()) for seed in (0, 1)]
    assert all(run['total_steps'] >= 60000 and run['steps_to_threshold'] is None and
               run['evaluation']['make_pasta']['accuracy'] == 0 for run in runs)
    assert [run['evaluation']['make_tea']['accuracy'] for run in runs] == [100, 0]
    assert 'not even in six times as many: 4.1.2 alone at 60,000 steps a stage' in \
        ' '.join(README.split())


def test_the_polishing_cost_in_the_main_job_is_quoted_from_its_summary():
    summary = json.loads((REPO / 'results/main_job/'
                          'world_frontier_2026-12-22T12-16_summary.json').read_text())
    rates = [1000 * summary['stages'][stage]['hrl']['time_s'][0] /
             summary['stages'][stage]['hrl']['steps'][0] for stage in ('4.1.4', '4.1.5', '4.1.6')]
    left = 600 - summary['run_time']['since_launch_s']
    assert f'it has {left:.0f} s of its ten minutes left, while a lifelong stage of the ' \
        f'hierarchy trains at {min(rates):.1f}-{max(rates):.1f} ms a step' in \
        ' '.join(README.split())


def test_the_frontier_chains_and_long_stages_are_quoted_from_their_result_files():
    rows = [chain_row(name, range(6)) for name in (
        'hrl_fast_world_ways_greedy_stop', 'hrl_fast_world_frontier', 'hrl_fast_guarded_frontier')]
    assert table_after('<!-- frontier chains: results/lifelong/main_chain -->') == rows
    guarded = [json.loads((REPO / 'results/lifelong/main_chain/hrl_fast_guarded_frontier' /
                           f'seed{seed}' / '4.1.2.json').read_text())['evaluation']
               for seed in range(6)]
    assert [sorted(task for task, e in run.items() if e['accuracy'] >= 100)
            for run in guarded] == [['make_tea']] * 2 + [['make_pasta']] + [['make_tea']] * 3
    runs = [chain_results('hrl_fast_world_frontier', seed) for seed in range(6)]
    assert all(run[stage]['profile'] == 'frontier_chain' for run in runs for stage in run)
    final = [run['4.1.6']['evaluation'] for run in runs]
    assert [seed for seed in range(6) if final[seed]['make_pasta']['accuracy'] >= 100] == \
        [1, 2, 3]
    kept_all = [seed for seed, run in enumerate(runs)
                if all(r['retention'][0] == r['retention'][1] for r in run.values())]
    assert kept_all == [1, 3]
    folder = REPO / 'results/lifelong/main_chain/hrl_fast_world_frontier'
    first = [json.loads((folder / f'seed{seed}' / '4.1.2.json').read_text()) for seed in range(6)]
    assert [seed for seed in range(6) if first[seed]['evaluation']['make_pasta']['accuracy']
            >= 100] == [3]
    assert all(stage['steps_to_threshold'] is None for stage in first)
    assert sum(any(e['accuracy'] >= 100 for e in stage['evaluation'].values())
               for stage in first) == 3
    long = {name: [json.loads((REPO / 'results/lifelong/long_4.1.2' / name / f'seed{seed}' /
                               '4.1.2.json').read_text()) for seed in (0, 1)]
            for name in ('hrl_fast_world_cells', 'hrl_fast_world_frontier')}
    cells, walk = long['hrl_fast_world_cells'], long['hrl_fast_world_frontier']
    assert all(run['steps_to_threshold'] is None and run['total_steps'] >= 60000 and
               run['evaluation']['make_pasta']['accuracy'] == 0 and
               run['evaluation']['make_tea']['accuracy'] == 100 for run in cells)
    met = walk[1]
    pasta, tea = met['evaluation']['make_pasta'], met['evaluation']['make_tea']
    thesis = json.loads((REPO / 'results/main_job/summary.json').read_text())
    text = ' '.join(README.split())
    assert f"meets its threshold on seed 1 at {met['steps_to_threshold']:,} steps, both tasks " \
        f"greedy-solved (make_pasta in {pasta['mean_length']:.0f} steps, the optimum, make_tea " \
        f"in {tea['mean_length']:.0f} against {tea['optimal_length']:.0f})" in text
    table = thesis['stages']['4.1.2']['hrl_table']['steps'][0]
    assert f"{met['steps_to_threshold'] / 6.05e6:.4f} of the thesis HRL's 6.05e6 and " \
        f"{met['steps_to_threshold'] / table:.3f}x the HRL table's {table:,.0f}" in text
    missed = walk[0]
    assert missed['steps_to_threshold'] is None and \
        f"seed 0 runs its {missed['total_steps']:,} steps short" in text
    assert (missed['evaluation']['make_pasta']['accuracy'],
            missed['evaluation']['make_tea']['accuracy']) == (100, 0)
    walked = {r['seed']: r for r in json.loads(
        (REPO / 'results/competence/pasta_alone_world_frontier.json').read_text())['records']}
    assert (walked[2]['threshold_steps'], walked[2]['greedy_steps']) == (28631, 26208)
    assert walked[0]['threshold_steps'] is None and walked[0]['greedy_steps'] == 60489
    assert walked[1]['greedy_steps'] is None and max(r for _, r in walked[1]['success_curve']) == 0
    ratios = [f"{walked[seed]['greedy_length_ratio']:.2f}" for seed in (2, 0)]
    assert 'meets the threshold on seed 2 at 28,631 steps (greedy-solved at 26,208, ' \
        f"{ratios[0]}x the optimum); seed 0's greedy policy solves it at its last " \
        f'evaluation, 60,489 steps ({ratios[1]}x)' in text
    alone = json.loads((REPO / 'results/competence/pasta_alone_world_cells.json').read_text())
    assert [(r['seed'], r['steps'], max(rate for _, rate in r['success_curve']))
            for r in alone['records']] == [(0, 40000, 0), (1, 40000, 0)]


def test_the_flat_walk_is_quoted_from_its_result_files():
    folder = REPO / 'results/lifelong/flat_walk/dqn_main_world_frontier/seed0'
    walk = {stage: json.loads((folder / f'{stage}.json').read_text())
            for stage in ('4.1.1', '4.1.2', '4.1.4', '4.1.5')}
    assert all(run['profile'] == 'dqn_frontier' and run['seed'] == 0 for run in walk.values())
    assert [run['steps_to_threshold'] for run in walk.values()] == [7161, None, None, None]
    cells = flat_chain('dqn_main_world_cells', 0)
    assert [cells[stage]['steps_to_threshold'] is not None
            for stage in ('4.1.2', '4.1.4', '4.1.5')] == [False, True, True]
    assert 'it meets 4.1.1 at 7,161 steps and none of 4.1.2, 4.1.4 and 4.1.5' in \
        ' '.join(README.split())


def test_the_flat_cells_job_trained_the_hierarchy_as_the_main_job():
    folder = REPO / 'results/main_job'
    current, cells = (json.loads((folder / name).read_text())
                      for name in ('world_frontier_2026-12-22T12-16_summary.json',
                                   'flat_cells_2026-12-22T12-31_summary.json'))
    assert cells['profile']['hparams'] == dict(current['profile']['hparams'],
                                               dqn='dqn_main_world_cells')
    for stage, agents in current['stages'].items():
        for agent in ('hrl', 'hrl_table', 'dqn_table'):
            for name in ('steps', 'accuracy', 'retention', 'reached'):
                assert cells['stages'][stage][agent][name] == agents[agent][name], (stage, agent)
    assert 'whose hierarchy trained step for step as the main job' in ' '.join(README.split())


GOAL_WALK_412 = (
    ('`hrl_fast_goal_walk`, before the fix', range(3),
     'goal_walk_4.1.2/hrl_fast_goal_walk/seed{}.json'),
    ('`hrl_fast_guarded_goal_walk`, before the fix', range(6),
     'main_chain/hrl_fast_guarded_goal_walk_before_way_fix/seed{}/4.1.2.json'),
    ('`hrl_fast_guarded_goal_walk`', range(6),
     'main_chain/hrl_fast_guarded_goal_walk/seed{}/4.1.2.json'))


def goal_walk_412_rows() -> list:
    """The README's 4.1.2 table of the goal walk: per set and seed, from its result files."""
    rows = []
    for label, seeds, path in GOAL_WALK_412:
        for seed in seeds:
            result = json.loads((REPO / 'results/lifelong' / path.format(seed)).read_text())
            assert (result['seed'], result['stage']) == (seed, '4.1.2')
            accuracy = result['evaluation']
            rows.append([label, str(seed),
                         *('-' if v is None else f'{v:,}' for v in (
                             result['steps_to_threshold'], result['greedy_solved_steps'])),
                         f"{result['total_steps']:,}",
                         f"{accuracy['make_tea']['accuracy']:.0f} / "
                         f"{accuracy['make_pasta']['accuracy']:.0f}"])
    return rows


def test_the_goal_walk_tables_are_quoted_from_their_result_files():
    rows = goal_walk_412_rows()
    assert table_after('<!-- goal walk 4.1.2: results/lifelong -->') == rows
    assert table_after('<!-- goal walk chains: results/lifelong/main_chain -->') == [
        chain_row(name, range(6)) for name in ('hrl_fast_guarded_goal_walk_before_way_fix',
                                               'hrl_fast_guarded_goal_walk')]
    unguarded, before, fixed = ([row for row in rows if row[0] == label]
                                for label, _, _ in GOAL_WALK_412)
    met = [int(row[2].replace(',', '')) for row in fixed if row[2] != '-']
    assert len(met) == 3 and all(row[3] != '-' for row in fixed if row[2] != '-')
    assert [row[1] for row in before if row[2] != '-' and row[3] == '-'] == ['3']
    assert sum(row[2] != '-' for row in unguarded) == 2 and all(
        row[3] == '-' for row in unguarded)
    summary = json.loads(GOAL_WALK_JOB.read_text())
    table = summary['stages']['4.1.2']['hrl_table']['steps'][0]
    seed0 = met[0]
    text = ' '.join(README.split())
    assert f'meets its threshold on three of six seeds ({min(met):,}-{max(met):,} ' \
        'steps), each greedy-solved' in text
    assert f"seed 0 meets it at {seed0:,} steps ({seed0 / 6.05e6:.4f} of the thesis HRL's " \
        f"6.05e6 and {seed0 / table:.3f}x the HRL table's {table:,.0f} in the main job)" in text
    folder = REPO / 'results/lifelong/main_chain/hrl_fast_guarded_goal_walk'
    pasta_found = [any(json.loads(line)['success_rate']['make_pasta'] > 0 for line in (
        folder / f'seed{seed}' / '4.1.2.progress.jsonl').read_text().splitlines())
        for seed in range(6)]
    assert [seed for seed in range(6) if not pasta_found[seed]] == [1, 4, 5]
    assert 'on seeds 1, 4 and 5 no training episode solves it in 25,000 steps' in text
    main_job = GOAL_WALK_JOB
    seed0_stages = {stage: json.loads((folder / 'seed0' / f'{stage}.json').read_text())
                    for stage in ('4.1.2', '4.1.4', '4.1.5', '4.1.6')}
    job = json.loads(main_job.read_text())['stages']
    assert all(result['profile'] == 'main' and result['steps_to_threshold'] ==
               job[stage]['hrl']['steps'][0] for stage, result in seed0_stages.items())
    runs = [chain_results('hrl_fast_guarded_goal_walk', seed) for seed in range(6)]
    pasta = [run['4.1.6']['evaluation']['make_pasta'] for run in runs]
    assert [seed for seed in range(6) if pasta[seed]['accuracy'] >= 100 and
            runs[seed]['4.1.4']['evaluation']['make_pasta']['accuracy'] < 100] == [5]
    assert pasta[5]['mean_length'] == 41
    solved = {name: [e for seed in range(6) for e in chain_results(name, seed)['4.1.6'][
        'evaluation'].values() if e['accuracy'] >= 100]
        for name in ('hrl_fast_world_frontier', 'hrl_fast_guarded_goal_walk')}
    within = {name: sum(e['mean_length'] <= 1.1 * e['optimal_length'] for e in runs)
              for name, runs in solved.items()}
    now, earlier = 'hrl_fast_guarded_goal_walk', 'hrl_fast_world_frontier'
    assert f'the solved ways are {within[now]} of {len(solved[now])} within 1.1x ' \
        f'({within[earlier]} of {len(solved[earlier])} with the frontier set)' in text


def test_the_goal_walk_main_job_is_quoted_from_its_summary():
    summary = json.loads(GOAL_WALK_JOB.read_text())
    assert summary['profile']['hparams']['hrl'] == 'hrl_fast_guarded_goal_walk'
    assert summary['profile']['hparams']['dqn'] == 'dqn_main_goal_walk'
    assert summary['profile']['max_steps']['hrl'] == 20000
    stages, text = summary['stages'], ' '.join(README.split())
    thesis = {'4.1.1': 4.88e6, '4.1.2': 6.05e6, '4.1.4': 1.10e6, '4.1.5': 1.31e6,
              '4.1.6': 6.58e6}
    for stage, wording in (('4.1.1', "at {:,.0f} steps ({:.4f} of the thesis HRL's 4.88e6, "
                                     "{:.2f}x the HRL table's {:,.0f})"),
                           ('4.1.2', "at {:,.0f} ({:.4f} of 6.05e6, {:.3f}x the table's {:,.0f};"),
                           ('4.1.4', 'make_soup at {:,.0f} ({:.4f} of 1.10e6, {:.2f}x the '
                                     "table's {:,.0f};"),
                           ('4.1.5', 'clean_stove at {:,.0f} ({:.4f} of 1.31e6, {:.2f}x)'),
                           ('4.1.6', 'make_pancakes at {:,.0f} ({:.4f} of 6.58e6, {:.2f}x;')):
        steps, table = stages[stage]['hrl']['steps'][0], stages[stage]['hrl_table']['steps'][0]
        assert wording.format(steps, steps / thesis[stage], steps / table, table) in text, stage
    assert not stages['4.1.3']['hrl']['steps']
    assert [stages[s]['hrl']['retention'][0] for s in ('4.1.4', '4.1.5', '4.1.6')] == \
        [[2, 2], [3, 3], [3, 4]]
    final = summary['metrics']['hrl']['evaluation_matrix']['4.1.6']
    assert sorted(t for t, v in final.items() if v[0] < 100) == ['make_tea']
    # the run before the best_way fix: alike but for 4.1.6, where it lost make_soup too
    before = json.loads((REPO / 'results/main_job/'
                         'goal_walk_before_way_fix_2026-12-22T14-39_summary.json').read_text())
    for stage, agents in before['stages'].items():
        for agent, result in agents.items():
            if (stage, agent) != ('4.1.6', 'hrl'):
                assert [result[k] for k in ('steps', 'accuracy', 'retention')] == [
                    stages[stage][agent][k] for k in ('steps', 'accuracy', 'retention')]
    assert before['stages']['4.1.6']['hrl']['retention'] == [[2, 4]]
    flat = summary['metrics']['dqn']['evaluation_matrix']['4.1.6']
    assert all(v[0] == 100 for v in flat.values()) and len(flat) == 5
    assert [s for s in stages if stages[s]['dqn']['steps']] == ['4.1.1', '4.1.5', '4.1.6']
    assert [stages[s]['dqn']['retention'][0] for s in ('4.1.4', '4.1.5', '4.1.6')] == \
        [[2, 2], [3, 3], [4, 4]]
    for stage, wording in (('4.1.1', "4.1.1 at {:,.0f} steps ({:.2f}x the Q table's {:,.0f})"),
                           ('4.1.5', '4.1.5 at {:,.0f} ({:.2f}x)'),
                           ('4.1.6', '4.1.6 at {:,.0f} ({:.2f}x)')):
        steps, table = stages[stage]['dqn']['steps'][0], stages[stage]['dqn_table']['steps'][0]
        assert wording.format(steps, steps / table, table) in text, stage
    detours = json.loads((GOAL_WALK_DETOURS).read_text())['runs']
    ratios = [r['length'] / r['optimal'] for r in
              detours['runs/experiments/main/dqn/seed0/4.1.6/train'] if r['solved']]
    assert len(ratios) == 5 and f'100% greedy, {min(ratios):.2f}-{max(ratios):.2f}x the ' \
        'optimum' in text
    greedy = json.loads((REPO / 'results/lifelong/main_chain/hrl_fast_guarded_goal_walk/seed0/'
                         '4.1.4.json').read_text())
    assert (greedy['steps_to_threshold'], greedy['greedy_solved_steps']) == (
        stages['4.1.4']['hrl']['steps'][0], 12377)  # the chain's seed 0 trained alike
    assert 'its greedy policy solved it only at 12,377 steps' in text


def test_the_way_defect_is_quoted_from_the_run_before_the_fix():
    records = json.loads((REPO / 'results/competence/pasta_alone_goal_walk.json').read_text())[
        'records']
    seed0 = next(r for r in records if r['seed'] == 0)
    solved_from = next(steps for steps, rate in seed0['success_curve'] if rate == 1.0)
    assert all(rate == 1.0 for steps, rate in seed0['success_curve'] if steps >= solved_from)
    assert all(accuracy == 0 for _, accuracy in seed0['evaluations'])
    assert f"met its threshold at {seed0['threshold_steps']:,} steps, every training episode " \
        f'solving it from {solved_from:,} on, while its greedy policy solved it at no ' \
        f"evaluation up to {seed0['evaluations'][-1][0]:,}" in ' '.join(README.split())


def test_make_pasta_alone_after_the_way_fix_is_quoted_from_its_records():
    records = {r['seed']: r for r in json.loads(
        (REPO / 'results/competence/pasta_alone_goal_walk_fixed.json').read_text())['records']}
    assert {r['hparams'] for r in records.values()} == {'hrl_fast_guarded_goal_walk'}
    first, third = records[0], records[2]
    text = ' '.join(README.split())
    assert f"seed 0 greedy-solved at {first['greedy_steps']:,} steps " \
        f"({first['greedy_length_ratio']:.2f}x the optimum) and at the threshold at " \
        f"{first['threshold_steps']:,}, seed 2 at the threshold at " \
        f"{third['threshold_steps']:,} and greedy-solved at {third['greedy_steps']:,} " \
        f"({third['greedy_length_ratio']:.2f}x); seed 1 has no success in 60,000 steps" in text
    assert records[1]['threshold_steps'] is None and records[1]['greedy_steps'] is None
    assert all(rate == 0 for _, rate in records[1]['success_curve'])


def test_the_goal_walk_open_house_run_is_quoted_from_its_records():
    records = sorted(json.loads((REPO / 'results/competence/goal_walk_open_house.json')
                                .read_text())['records'], key=lambda r: r['seed'])
    assert {(r['hparams'], r['layout']) for r in records} == {
        ('hrl_fast_guarded_goal_walk', 'open_house')}
    met = [r['threshold_steps'] for r in records]
    greedy = [r['greedy_steps'] for r in records]
    ratios = [r['greedy_length_ratio'] for r in records]
    assert all(steps <= 2e5 for steps in met + greedy)
    assert f'({met[0]:,}, {met[1]:,} and {met[2]:,} steps) and solve the task greedily ' \
        f'({min(ratios):.2f}-{max(ratios):.2f}x the optimum), from {min(greedy):,}-' \
        f'{max(greedy):,} steps' in ' '.join(README.split())


def test_the_settled_main_job_is_quoted_from_its_summary():
    summary = json.loads(SETTLED_JOB.read_text())
    assert summary['profile']['hparams']['hrl'] == 'hrl_fast_settled_ways'
    stages, text = summary['stages'], ' '.join(README.split())
    thesis = {'4.1.1': 4.88e6, '4.1.2': 6.05e6, '4.1.3': 6.77e6, '4.1.4': 1.10e6,
              '4.1.5': 1.31e6, '4.1.6': 6.58e6}
    for stage, wording in (
            ('4.1.1', "at {:,.0f} steps ({:.4f} of the thesis HRL's 4.88e6, {:.2f}x the HRL "
                      "table's {:,.0f}, as before"),
            ('4.1.2', "at {:,.0f} steps ({:.4f} of 6.05e6, {:.3f}x the table's {:,.0f}), in the "
                      'cycle that crossed the 20,000-step cap'),
            ('4.1.3', "at {:,.0f} ({:.4f} of the thesis's 6.77e6, {:.4f}x the table's {:,.0f})"),
            ('4.1.4', "make_soup at {:,.0f} ({:.4f} of 1.10e6, {:.2f}x the table's {:,.0f})"),
            ('4.1.5', 'clean_stove at {:,.0f} ({:.4f} of 1.31e6, {:.2f}x)'),
            ('4.1.6', 'make_pancakes at {:,.0f} ({:.4f} of 6.58e6, {:.2f}x;')):
        steps, table = stages[stage]['hrl']['steps'][0], stages[stage]['hrl_table']['steps'][0]
        assert wording.format(steps, steps / thesis[stage], steps / table, table) in text, stage
    assert f"{stages['4.1.6']['hrl']['steps'][0] / stages['4.1.1']['hrl']['steps'][0]:.2f} of " \
        "4.1.1's steps" in text
    assert all(stages[s]['hrl']['accuracy'] == [100.0] for s in stages)
    assert [stages[s]['hrl']['retention'][0] for s in ('4.1.4', '4.1.5', '4.1.6')] == \
        [[2, 2], [3, 3], [4, 4]]
    final = summary['metrics']['hrl']['evaluation_matrix']['4.1.6']
    assert len(final) == 5 and all(v == [100.0] for v in final.values())
    folder = REPO / 'results/lifelong/main_chain/hrl_fast_settled_ways/seed0'
    results = {s: json.loads((folder / f'{s}.json').read_text())
               for s in ('4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6')}
    for stage, result in results.items():  # the job's own stages
        assert result['profile'] == 'main'
        assert result['steps_to_threshold'] == stages[stage]['hrl']['steps'][0]
    first = results['4.1.2']
    assert first['steps_to_threshold'] > 20000 and first['greedy_solved_steps'] is None
    lengths = {t: (e['mean_length'], e['optimal_length'])
               for t, e in first['evaluation'].items()}
    assert lengths['make_pasta'] == (32, 27)
    assert 'its final evaluation solves both (make_pasta in 32 steps against 27)' in text
    assert f"greedy-solved at {results['4.1.3']['greedy_solved_steps']:,}; and" in text
    assert f"greedy-solved at {results['4.1.4']['greedy_solved_steps']:,}, clean_stove" in text
    last = {t: (e['mean_length'], e['optimal_length'])
            for t, e in results['4.1.6']['evaluation'].items()}
    assert last['make_tea'] == (19, 18) and last['make_soup'] == (13, 11)
    assert all(a == b for t, (a, b) in last.items() if t not in ('make_tea', 'make_soup'))
    rows = [json.loads(line) for line in
            (folder / '4.1.2.progress.jsonl').read_text().splitlines()]
    found = next(r['steps'] for r in rows if r['success_rate']['make_pasta'] > 0)
    assert rows[-2]['steps'] < 20000 <= rows[-1]['steps'] == first['total_steps']  # the cap
    assert f'first make_pasta success comes in the cycle ending at {found:,} steps' in text
    before = json.loads(GOAL_WALK_JOB.read_text())
    more = stages['4.1.2']['hrl']['steps'][0] - before['stages']['4.1.2']['hrl']['steps'][0]
    assert f'its 4.1.2 takes {more:,.0f} more steps' in text
    seconds = before['run_time']['since_launch_s']
    assert f'`hrl_fast_guarded_goal_walk`), {seconds:.0f} s ({seconds / 600:.2f}x; [its' in text
    flat_15k = json.loads((REPO / 'results/main_job/'
                           'settled_flat_15k_2026-12-23T13-10_summary.json').read_text())
    assert flat_15k['profile']['max_steps']['dqn'] == 15000
    assert summary['profile']['max_steps']['dqn'] == 60000
    fields = ('steps', 'accuracy', 'retention')
    for stage in stages:  # the flat cap alone changed: the hierarchy trained alike
        for agent in ('hrl_table', 'dqn_table', 'hrl'):
            assert [flat_15k['stages'][stage][agent][k] for k in fields] == [
                stages[stage][agent][k] for k in fields]
        for agent in ('hrl_table', 'dqn_table', 'dqn'):  # and the goal-walk job's others
            assert [before['stages'][stage][agent][k] for k in fields] == [
                flat_15k['stages'][stage][agent][k] for k in fields]
    seconds = flat_15k['run_time']['since_launch_s']
    assert f'whose hierarchy trained exactly as in that one (a test checks it), {seconds:.0f} ' \
        f's ({seconds / 600:.2f}x; [its' in text
    for stage, wording in (('4.1.1', "4.1.1 at {:,.0f} steps (0.67x the Q table's {:,.0f})"),
                           ('4.1.2', "4.1.2 at {:,.0f} ({:.2f}x the table's {:,.0f})"),
                           ('4.1.3', "4.1.3 at {:,.0f} ({:.2f}x the table's {:,.0f})"),
                           ('4.1.4', "4.1.4 at {:,.0f} ({:.2f}x the table's {:,.0f})"),
                           ('4.1.5', "4.1.5 at {:,.0f} ({:.2f}x the table's {:,.0f})"),
                           ('4.1.6', "4.1.6 at {:,.0f} ({:.2f}x the table's {:,.0f})")):
        steps, table = stages[stage]['dqn']['steps'][0], stages[stage]['dqn_table']['steps'][0]
        args = (steps, table) if stage == '4.1.1' else (steps, steps / table, table)
        assert wording.format(*args) in text, stage
    assert all(stages[s]['dqn']['accuracy'] == [100.0] for s in stages)
    assert [stages[s]['dqn']['retention'][0] for s in ('4.1.4', '4.1.5', '4.1.6')] == \
        [[2, 2], [3, 3], [4, 4]]
    inside = 60000 - stages['4.1.2']['dqn']['steps'][0]
    assert f'Its 4.1.2 comes {inside:,.0f} steps inside the cap' in text


SETTLE_SETS = ('hrl_fast_guarded_goal_walk', 'hrl_fast_margin_weight_10',
               'hrl_fast_settled_ways_unweighted', 'hrl_fast_settled_ways')


def settle_ablation_rows() -> list:
    """The README's settling table: per stage and set, from its ``hrl_train`` summary."""
    rows = []
    for stage in ('4.1.4', '4.1.6'):
        for name in SETTLE_SETS:
            run = json.loads((REPO / f'results/settle/{stage}_{name}.json').read_text())
            old = [t for t in run['tasks'] if t != run['new_task']]
            rows.append([stage, f'`{name}`', *('-' if v is None else f'{v:,}' for v in (
                run['steps_to_threshold'], run['greedy_solved_steps'])), f"{run['steps']:,}",
                f"{run['retention'][0]}/{run['retention'][1]}",
                ', '.join(t for t in old if run['accuracy'][t] < 1) or '-'])
    return rows


def test_the_settling_ablation_is_quoted_from_its_summaries():
    assert table_after('<!-- settle ablation: results/settle -->') == settle_ablation_rows()
    for stage, new in (('4.1.4', 'make_soup'), ('4.1.6', 'make_pancakes')):
        for name in SETTLE_SETS:
            run = json.loads((REPO / f'results/settle/{stage}_{name}.json').read_text())
            assert run['new_task'] == new and run['accuracy'][new] == 1.0
    job = json.loads(GOAL_WALK_JOB.read_text())['stages']
    for stage in ('4.1.4', '4.1.6'):  # the set before trained as in its main job
        run = json.loads((REPO / f'results/settle/{stage}_hrl_fast_guarded_goal_walk.json')
                         .read_text())
        assert run['steps_to_threshold'] == job[stage]['hrl']['steps'][0]
        assert [run['retention']] == job[stage]['hrl']['retention']


def from_scratch_rows(name: str) -> list:
    """Per seed of a set's chains: 4.1.2 and 4.1.3, each threshold / greedy-solved / run."""
    rows = []
    for seed in range(6):
        cells = [str(seed)]
        for stage in ('4.1.2', '4.1.3'):
            result = json.loads((REPO / 'results/lifelong/main_chain' / name / f'seed{seed}' /
                                 f'{stage}.json').read_text())
            assert (result['seed'], result['stage']) == (seed, stage)
            cells.append(' / '.join('-' if v is None else f'{v:,}' for v in (
                result['steps_to_threshold'], result['greedy_solved_steps'],
                result['total_steps'])))
            cells.append(', '.join(t for t, e in sorted(result['evaluation'].items())
                                   if e['accuracy'] < 100) or '-')
        rows.append(cells)
    return rows


def test_the_settled_chains_are_quoted_from_their_result_files():
    assert table_after('<!-- settled from scratch: results/lifelong/main_chain -->') == \
        from_scratch_rows('hrl_fast_settled_ways')
    assert table_after('<!-- settled chains: results/lifelong/main_chain -->') == [
        chain_row(name, range(6)) for name in ('hrl_fast_guarded_goal_walk',
                                               'hrl_fast_settled_ways')]


def competence_records(name) -> dict:
    """A committed competence file's records by seed."""
    found = json.loads((REPO / f'results/competence/{name}.json').read_text())['records']
    return {r['seed']: r for r in found}


def test_the_settled_open_house_run_is_quoted_from_its_records():
    now, before = competence_records('settled_open_house'), competence_records(
        'goal_walk_open_house')
    assert {r['hparams'] for r in now.values()} == {'hrl_fast_settled_ways'}
    assert [now[s]['threshold_steps'] for s in range(3)] == [
        before[s]['threshold_steps'] for s in range(3)]
    text = ' '.join(README.split())
    assert 'at the same steps on all three seeds ({:,}, {:,} and {:,})'.format(
        *(now[s]['threshold_steps'] for s in range(3))) in text
    assert 'greedily from {:,}, {:,} and {:,} steps'.format(
        *(now[s]['greedy_steps'] for s in range(3))) in text
    ratios = [now[s]['greedy_length_ratio'] for s in range(3)]
    assert f'({min(ratios):.2f}-{max(ratios):.2f}x the optimum)' in text
    sooner = before[2]['greedy_steps'] - now[2]['greedy_steps']
    assert f"seed 2's greedy policy takes the way {sooner:,} steps sooner, before its" in text
    assert now[2]['greedy_steps'] < now[2]['threshold_steps']
    assert [now[s]['greedy_steps'] for s in (0, 1)] == [before[s]['greedy_steps'] for s in (0, 1)]


def settle_chain_rows() -> list:
    """The README's seed-0 chains per settling set: each stage's threshold / greedy-solved."""
    job = json.loads(GOAL_WALK_JOB.read_text())['stages']
    rows = []
    for name in SETTLE_SETS:
        folder = REPO / 'results/lifelong/main_chain' / name / 'seed0'
        cells = [f'`{name}`']
        for stage in ('4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6'):
            path = folder / f'{stage}.json'
            if not path.exists():  # the goal-walk set's 4.1.3: its main job's summary
                assert (name, stage) == ('hrl_fast_guarded_goal_walk', '4.1.3')
                found = job[stage]['hrl']
                assert not found['steps'] and found['accuracy'][0] < 100
                cells.append('- / -')
                continue
            result = json.loads(path.read_text())
            assert (result['seed'], result['stage']) == (0, stage)
            cells.append(' / '.join('-' if v is None else f'{v:,}' for v in (
                result['steps_to_threshold'], result['greedy_solved_steps'])))
        lifelong = [json.loads((folder / f'{s}.json').read_text())
                    for s in ('4.1.4', '4.1.5', '4.1.6')]
        cells.append(f"{sum(r['retention'][0] for r in lifelong)}/9")
        final = lifelong[-1]['evaluation'].values()
        cells.append(f"{sum(e['accuracy'] >= 100 for e in final)}/{len(final)}")
        rows.append(cells)
    return rows


def test_the_settling_chains_on_seed_0_are_quoted_from_their_result_files():
    assert table_after('<!-- settle chains seed 0: results/lifelong/main_chain -->') == \
        settle_chain_rows()


def test_the_settling_sentences_are_quoted_from_their_files():
    import csv
    text = ' '.join(README.split())

    def rounds(name):
        with open(REPO / f'results/settle/{name}.progress.csv', newline='') as handle:
            return [int(row['settle_rounds']) for row in csv.DictReader(handle)]
    settle = {stage: {name: json.loads((REPO / f'results/settle/{stage}_{name}.json')
                                       .read_text()) for name in SETTLE_SETS}
              for stage in ('4.1.4', '4.1.6')}
    alone, before = (settle['4.1.4'][n]['greedy_solved_steps'] for n in (
        'hrl_fast_settled_ways_unweighted', 'hrl_fast_guarded_goal_walk'))
    assert f'greedy-solved at {alone:,} steps, not {before:,}' in text
    capped = rounds('4.1.4_hrl_fast_settled_ways_unweighted')
    assert capped[-3:] == [500] * 3 and 'its rounds run into the cap (500 in each of its last ' \
        'three cycles' in text
    assert rounds('4.1.4_hrl_fast_settled_ways') == [0, 25, 1] and '(0, 25 and 1 in its three ' \
        'cycles)' in text
    assert settle['4.1.4']['hrl_fast_margin_weight_10']['greedy_solved_steps'] == \
        settle['4.1.4']['hrl_fast_settled_ways']['greedy_solved_steps']
    assert all(settle['4.1.6'][n]['retention'] == [4, 4] for n in SETTLE_SETS[1:])
    chains = REPO / 'results/lifelong/main_chain'

    def progress(name, stage):
        lines = (chains / name / 'seed0' / f'{stage}.progress.jsonl').read_text().splitlines()
        return [json.loads(line) for line in lines]
    late = progress('hrl_fast_settled_ways_unweighted', '4.1.3')[-1]['success_rate']
    assert f"({late['make_pasta']:.0%} of its episodes so far)" in text
    assert all(row['success_rate']['make_omelette'] == 0
               for row in progress('hrl_fast_margin_weight_10', '4.1.3'))
    firsts = [json.loads((chains / name / 'seed0' / '4.1.2.json').read_text())[
        'steps_to_threshold'] for name in SETTLE_SETS]
    assert f'(4.1.2: {min(firsts):,}-{max(firsts):,} steps over the four sets)' in text
    most = max(row['settle_rounds'] for stage in ('4.1.2', '4.1.3')
               for row in progress('hrl_fast_settled_ways', stage))
    assert f'The settling takes up to {most} rounds in a cycle' in text


def test_the_settled_from_scratch_sentences_are_quoted_from_their_files():
    import glob
    folder = REPO / 'results/lifelong/main_chain/hrl_fast_settled_ways'

    def never(seed, stage, task):
        lines = (folder / f'seed{seed}' / f'{stage}.progress.jsonl').read_text().splitlines()
        return all(json.loads(line)['success_rate'][task] == 0 for line in lines)
    rows = from_scratch_rows('hrl_fast_settled_ways')
    met = {stage: [int(row[0]) for row in rows if not row[column].startswith('-')]
           for stage, column in (('4.1.2', 1), ('4.1.3', 3))}
    assert met == {'4.1.2': [0, 1, 2, 3], '4.1.3': [0, 2]}
    assert all(never(seed, '4.1.2', 'make_pasta') for seed in (4, 5))
    assert all(never(seed, '4.1.3', 'make_omelette') for seed in (1, 3, 4, 5))
    assert never(5, '4.1.3', 'make_pasta') and not never(4, '4.1.3', 'make_pasta')
    text = ' '.join(README.split())
    assert 'and now seed 1, at 19,672 steps' in text and rows[1][1].startswith('19,672 /')
    assert 'met before in a committed main job or chain, is met on two seeds (0 and 2, at ' \
        f"{rows[0][3].split(' / ')[0]} and {rows[2][3].split(' / ')[0]} steps, greedy-solved " \
        f"at {rows[0][3].split(' / ')[1]} and {rows[2][3].split(' / ')[1]})" in text
    for path in glob.glob(str(REPO / 'results/lifelong/main_chain/*/seed*/4.1.3.json')):
        if not any(name in path for name in ('hrl_fast_settled_ways', 'dqn_main_goal_walk_60k',
                                             'near_cells', 'near_once_met',
                                             'known_goals', 'cell_moves',
                                             'quarter_updates')):  # came later
            # no earlier neural chain met 4.1.3
            assert json.loads(pathlib.Path(path).read_text())['steps_to_threshold'] is None
    for path in (REPO / 'results/main_job').glob('*summary.json'):
        job = json.loads(path.read_text())
        hierarchy = job['profile']['hparams'].get('hrl')
        if hierarchy not in ('hrl_fast_settled_ways', 'hrl_fast_near_once_met',
                             'hrl_fast_known_goals', 'hrl_fast_lifelong_quarter_updates',
                             'hrl_fast_settled_finish'):
            stage = job['stages']['4.1.3']  # nor any earlier main job's neural agent
            assert all(not stage[agent]['steps'] for agent in ('hrl', 'dqn') if agent in stage)


def test_the_settled_lifelong_sentences_are_quoted_from_their_files():
    before, now = (chain_row(name, range(6)) for name in ('hrl_fast_guarded_goal_walk',
                                                          'hrl_fast_settled_ways'))
    text = ' '.join(README.split())
    kept, solved, within = (now[i].split('/') for i in (3, 4, 6))
    assert f'the chains keep {kept[0]} of {kept[1]} old-task checks ' \
        f"({before[3].split('/')[0]} before) and end with {solved[0]} of {solved[1]} tasks " \
        f"solved greedily ({before[4].split('/')[0]})" in text
    assert f'The ways are {within[0]} of {within[1]} within 1.1x the optimum ' \
        f"({before[6].replace('/', ' of ')}), {now[5]}." in text
    folder = REPO / 'results/lifelong/main_chain/hrl_fast_settled_ways'
    lost = []
    for seed in range(6):
        for stage in ('4.1.4', '4.1.5', '4.1.6'):
            result = json.loads((folder / f'seed{seed}' / f'{stage}.json').read_text())
            unsolved = [t for t, e in result['evaluation'].items() if e['accuracy'] < 100]
            assert result['retention'][1] - result['retention'][0] == len(unsolved)
            lost += [(seed, stage, task) for task in unsolved]
    assert lost == [(4, '4.1.4', 'make_pasta'), (4, '4.1.5', 'make_pasta'),
                    (4, '4.1.6', 'make_pasta'), (5, '4.1.4', 'make_pasta'),
                    (5, '4.1.5', 'make_pasta')]
    assert 'the five checks missed are make_pasta on seeds 4 and 5' in text


def test_the_settled_tasks_alone_are_quoted_from_their_records():
    def records(name):
        found = json.loads((REPO / f'results/competence/{name}.json').read_text())['records']
        return {(r['task'], r['seed']): r for r in found}
    now, before = records('settled_alone'), records('pasta_alone_goal_walk_fixed')
    text = ' '.join(README.split())
    pasta = [now['make_pasta', seed] for seed in (0, 2)]
    assert [r['threshold_steps'] for r in pasta] == [
        before['make_pasta', seed]['threshold_steps'] for seed in (0, 2)]
    earlier = [before['make_pasta', seed]['greedy_steps'] for seed in (0, 2)]
    assert pasta[0]['greedy_steps'] == earlier[0] and pasta[1]['greedy_steps'] < earlier[1]
    assert '(seed 0 at {:,}, seed 2 at {:,}) and is greedy-solved at {:,} and {:,} steps ' \
        '({:.2f}x and {:.2f}x the optimum; seed 0 as before, seed 2 sooner than its {:,})'.format(
            *(r['threshold_steps'] for r in pasta), *(r['greedy_steps'] for r in pasta),
            *(r['greedy_length_ratio'] for r in pasta), earlier[1]) in text
    omelette = now['make_omelette', 0]
    assert '(threshold {:,}, greedy-solved at {:,}, {:.2f}x)'.format(
        omelette['threshold_steps'], omelette['greedy_steps'],
        omelette['greedy_length_ratio']) in text
    fast = [r['threshold_steps'] for name in ('fast_sets_alone', 'fast_omelette_seed1_long')
            for (task, _), r in records(name).items()
            if task == 'make_omelette' and r['threshold_steps'] is not None]
    assert len(fast) == 3 and f'met it at {min(fast):,}-{max(fast):,} steps on the three ' \
        'seeds' in text
    for task, seed in (('make_pasta', 1), ('make_omelette', 1), ('make_omelette', 2)):
        assert now[task, seed]['threshold_steps'] is None
        assert all(rate == 0 for _, rate in now[task, seed]['success_curve'])


def test_the_flat_chains_at_the_main_cap_are_quoted_from_their_result_files():
    rows, totals = flat_chain_rows('dqn_main_goal_walk_60k', '`dqn_main_goal_walk`, 60,000 steps')
    assert table_after('<!-- flat chain 60k: results/lifelong/main_chain -->') == rows
    _, before = flat_chain_rows('dqn_main_goal_walk', '')
    text = ' '.join(README.split())
    assert 'The three chains meet {} of 18 thresholds, keep {} of 27 old-task checks and end ' \
        'with {} of 15 tasks at 100% (the same set at 15,000 steps, run before the `best_way` ' \
        'fix: {}, {} and {})'.format(*totals, *before) in text
    job = json.loads(SETTLED_JOB.read_text())['stages']
    chains = [flat_chain('dqn_main_goal_walk_60k', seed) for seed in range(3)]
    assert [chains[0][s]['steps_to_threshold'] for s in FLAT_STAGES] == [
        job[s]['dqn']['steps'][0] for s in FLAT_STAGES]  # seed 0: the main job's own
    assert all(r['profile'] == 'main' for r in chains[0].values())
    assert f"Seed 1 meets 4.1.2 at {chains[1]['4.1.2']['steps_to_threshold']:,} steps" in text
    assert [s for s in FLAT_STAGES if not chains[1][s]['steps_to_threshold']] == ['4.1.3']
    assert [s for s in FLAT_STAGES if not chains[2][s]['steps_to_threshold']] == [
        '4.1.2', '4.1.3', '4.1.4', '4.1.5']
    assert chains[2]['4.1.6']['evaluation']['make_pasta']['accuracy'] == 100


NEAR_SETS = (('hrl', 'hrl_fast_settled_ways', 'hrl_fast_near_cells'),
             ('dqn', 'dqn_main_goal_walk', 'dqn_main_near_cells'))
# the seed-0 chains of the sets before near cells are their main job's own stages
NEAR_CHAIN_FOLDERS = {'hrl_fast_settled_ways': 'hrl_fast_settled_ways',
                      'dqn_main_goal_walk': 'dqn_main_goal_walk_60k'}


def near_first_stage_rows() -> list:
    """The README's make_pancakes (4.1.1) table with and without near cells."""
    rows = []
    for agent, *names in NEAR_SETS:
        for name in names:
            run = json.loads((REPO / f'results/near_cells/4.1.1_{name}.json').read_text())
            assert (run['agent'], run['tasks']) == (agent, ['make_pancakes'])
            rows.append([f'`{name}`', f"{run['steps_to_threshold']:,}",
                         f"{run['greedy_solved_steps']:,}",
                         '{:.0f} / {:.0f}'.format(run['mean_length']['make_pancakes'],
                                                  run['optimal_length']['make_pancakes'])])
    return rows


def near_chain_rows(seeds=range(3), sets=NEAR_SETS) -> list:
    """Per set and seed: each stage's threshold, old-task checks kept, the ways after 4.1.6."""
    rows = []
    for _, *names in sets:
        for name in names:
            for seed in seeds:
                folder = REPO / 'results/lifelong/main_chain' / NEAR_CHAIN_FOLDERS.get(
                    name, name) / f'seed{seed}'
                results = {stage: json.loads((folder / f'{stage}.json').read_text())
                           for stage in ('4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6')}
                assert {r['seed'] for r in results.values()} == {seed}
                final = [e for e in results['4.1.6']['evaluation'].values()
                         if e['accuracy'] >= 100]
                ratios = [e['mean_length'] / e['optimal_length'] for e in final]
                rows.append([f'`{name}`', str(seed)] + [
                    '-' if r['steps_to_threshold'] is None else f"{r['steps_to_threshold']:,}"
                    for r in results.values()] + [
                    f"{sum(results[s]['retention'][0] for s in ('4.1.4', '4.1.5', '4.1.6'))}/9",
                    f'{len(final)}/5', f'{sum(r <= 1.1 for r in ratios)}/{len(final)}',
                    f'{min(ratios):.2f}-{max(ratios):.2f}x'])
    return rows


def test_the_near_cell_tables_are_quoted_from_their_files():
    assert table_after('<!-- near cells 4.1.1: results/near_cells -->') == \
        near_first_stage_rows()
    assert table_after('<!-- near cells chains: results/lifelong/main_chain -->') == \
        near_chain_rows()


def test_the_near_cell_main_profile_run_is_quoted_from_its_summary():
    summary = json.loads((REPO / 'results/near_cells/main_profile_summary.json').read_text())
    assert (summary['profile']['hparams']['hrl'], summary['profile']['hparams']['dqn']) == \
        ('hrl_fast_near_cells', 'dqn_main_near_cells')
    assert summary['profile']['max_steps']['hrl'] == 25_000
    text = ' '.join(README.split())
    run = summary['run_time']
    assert f"{run['since_launch_s']:.0f} s from launch (runner {run['wall_s']:.0f} s)" in text
    missed = sorted(f'{agent} {stage}' for stage, by in summary['stages'].items()
                    for agent, found in by.items() if not found['steps'])
    assert missed == ['dqn 4.1.3', 'hrl 4.1.3']


def test_the_near_cell_sentences_are_quoted_from_their_files():
    def run(name):
        return json.loads((REPO / f'results/near_cells/4.1.1_{name}.json').read_text())
    sooner = run('hrl_fast_settled_ways')['steps_to_threshold'] - \
        run('hrl_fast_near_cells')['steps_to_threshold']
    text = ' '.join(README.split())
    assert f'the hierarchy meets the threshold {sooner:,} steps sooner' in text
    assert run('hrl_fast_settled_ways')['mean_length']['make_pancakes'] == 20


def test_the_near_cell_main_profile_sentences_are_quoted_from_their_files():
    text = ' '.join(README.split())
    short = json.loads((REPO / 'results/near_cells/4.1.2_hrl_fast_near_cells_20k.json')
                       .read_text())
    assert short['steps_to_threshold'] is None and short['seed'] == 0
    last = [json.loads(line) for line in (
        REPO / 'results/near_cells/4.1.2_hrl_fast_near_cells_20k.progress.jsonl')
        .read_text().splitlines()][-1]
    assert f"ends at {short['total_steps']:,} steps, make_pasta at " \
        f"{100 * last['success_rate']['make_pasta']:.0f}% of its" in text
    folder = REPO / 'results/lifelong/main_chain'
    near = json.loads((folder / 'hrl_fast_near_cells/seed0/4.1.3.json').read_text())
    flat = json.loads((folder / 'dqn_main_near_cells/seed0/4.1.3.json').read_text())
    before = json.loads((folder / 'hrl_fast_settled_ways/seed0/4.1.3.json').read_text())
    assert f"the hierarchy's in {near['total_steps']:,} steps " \
        f"({near['shortening_steps']:,} of them the shortener's), the flat agent's in " \
        f"{flat['total_steps']:,}" in text
    assert f"({near['shortening_steps']:,} of {near['total_steps']:,} steps, against " \
        f"{before['shortening_steps']:,} of {before['total_steps']:,})" in text
    detours = json.loads((REPO / 'results/near_cells/main_profile_detours.json').read_text())
    solved = [t for runs in detours['runs'].values() for t in runs if t['solved']]
    assert all(t['length'] <= 1.1 * t['optimal'] for t in solved)
    assert [(t['task'], t['length'], t['optimal']) for t in solved
            if t['length'] > t['optimal']] == [('make_tea', 19, 18)] * 3
    met = {seed: json.loads((folder / f'{name}/seed{seed}/4.1.3.json').read_text())[
        'steps_to_threshold'] is not None for name in ('hrl_fast_settled_ways',)
        for seed in range(3)}
    assert sum(met.values()) == 2 and not any(
        json.loads((folder / f'hrl_fast_near_cells/seed{seed}/4.1.3.json').read_text())[
            'steps_to_threshold'] for seed in range(3))


def test_the_ways_over_1_1x_in_the_main_job_are_at_the_optimum_with_near_cells():
    def lengths(path):
        runs = json.loads((REPO / path).read_text())['runs']
        return {(run.split('/')[-4], run.split('/')[-2], t['task']): (t['length'], t['optimal'])
                for run, found in runs.items() for t in found if t['solved']}
    job = lengths(SETTLED_DETOURS.relative_to(REPO))
    near = lengths('results/near_cells/main_profile_detours.json')
    over = [key for key, (length, optimal) in job.items()
            if key[0] in ('hrl', 'dqn') and length > 1.1 * optimal]
    assert len(over) == 7 and all(near[key][0] == near[key][1] for key in over)


def test_the_near_cell_chain_sentences_are_quoted_from_their_files():
    def chains(name):
        folder = REPO / 'results/lifelong/main_chain' / NEAR_CHAIN_FOLDERS.get(name, name)
        return [{stage: json.loads((folder / f'seed{seed}' / f'{stage}.json').read_text())
                 for stage in ('4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6')}
                for seed in range(3)]

    def ways(name):
        final = [e for run in chains(name) for e in run['4.1.6']['evaluation'].values()
                 if e['accuracy'] >= 100]
        ratios = [e['mean_length'] / e['optimal_length'] for e in final]
        return sum(r <= 1.1 for r in ratios), len(ratios), max(ratios)
    text = ' '.join(README.split())
    (near, near_n, near_max), (before, before_n, before_max) = (
        ways('hrl_fast_near_cells'), ways('hrl_fast_settled_ways'))
    (flat, flat_n, flat_max), (old, old_n, old_max) = (
        ways('dqn_main_near_cells'), ways('dqn_main_goal_walk'))
    assert f'within 1.1x the optimum on {near} of {near_n} solved tasks for the hierarchy ' \
        f'({before} of {before_n} before) and {flat} of {flat_n} for the flat agent ' \
        f'({old} of {old_n}), at most {near_max:.2f}x and {flat_max:.2f}x ' \
        f'({before_max:.2f}x and {old_max:.2f}x before)' in text
    for name in ('hrl_fast_near_cells', 'hrl_fast_settled_ways'):
        assert all(run[s]['retention'][0] == run[s]['retention'][1] for run in chains(name)
                   for s in ('4.1.4', '4.1.5', '4.1.6'))
    flat_near, flat_before = chains('dqn_main_near_cells'), chains('dqn_main_goal_walk')
    assert flat_near[1]['4.1.2']['steps_to_threshold'] is None
    assert [flat_near[1][s]['steps_to_threshold'] for s in ('4.1.4', '4.1.5')] == [None] * 2
    assert sum(flat_near[1][s]['retention'][0] for s in ('4.1.4', '4.1.5', '4.1.6')) == 6
    unsolved = {stage: [t for t, e in flat_near[1][stage]['evaluation'].items()
                        if e['accuracy'] < 100] for stage in ('4.1.4', '4.1.5', '4.1.6')}
    assert unsolved == {'4.1.4': ['make_pasta'], '4.1.5': ['make_tea'], '4.1.6': ['make_tea']}
    assert f"(the set before did, at {flat_before[1]['4.1.2']['steps_to_threshold']:,}" \
        in text
    assert flat_near[2]['4.1.2']['steps_to_threshold'] and \
        not flat_before[2]['4.1.2']['steps_to_threshold']

    def met(name):
        return sum(run['4.1.3']['steps_to_threshold'] is not None for run in chains(name))
    assert (met('dqn_main_near_cells'), met('dqn_main_goal_walk'),
            met('hrl_fast_near_cells'), met('hrl_fast_settled_ways')) == (1, 1, 0, 2)


def test_the_near_cell_tasks_alone_are_quoted_from_their_records():
    found = json.loads((REPO / 'results/competence/near_alone.json').read_text())['records']
    runs = {(r['task'], r['seed']): r for r in found}
    assert {r['hparams'] for r in found} == {'hrl_fast_near_cells'} and len(runs) == 6
    text = ' '.join(README.split())
    for task in ('make_pasta', 'make_omelette'):
        met = [runs[task, seed]['threshold_steps'] for seed in (0, 2)]
        assert f'{task} on seeds 0 and 2 ({met[0]:,} and {met[1]:,} steps' in text or \
            f'{task} meets the threshold on seeds 0 and 2 ({met[0]:,} and {met[1]:,} steps)' \
            in text
        assert runs[task, 1]['threshold_steps'] is None and runs[task, 1]['steps'] == 200_000
    before = json.loads((REPO / 'results/competence/settled_alone.json').read_text())['records']
    assert [r['threshold_steps'] for r in before if (r['task'], r['seed']) ==
            ('make_omelette', 2)] == [None]


ONCE_MET_SETS = (('hrl', 'hrl_fast_near_once_met'), ('dqn', 'dqn_main_near_once_met'))


def test_the_once_met_chains_are_quoted_from_their_files():
    assert table_after('<!-- once met chains: results/lifelong/main_chain -->') == \
        near_chain_rows(sets=ONCE_MET_SETS)
    folder = REPO / 'results/lifelong/main_chain/hrl_fast_near_once_met/seed0'
    job = json.loads(ONCE_MET_JOB.read_text())
    assert job['profile']['hparams']['hrl'] == 'hrl_fast_near_once_met'
    for stage, found in job['stages'].items():  # seed 0: the main job's own stages
        result = json.loads((folder / f'{stage}.json').read_text())
        assert result['steps_to_threshold'] == found['hrl']['steps'][0]


def test_every_stage_end_of_the_once_met_main_job_is_within_1_1x():
    runs = json.loads((REPO / 'results/near_cells/once_met_stage_ends.json').read_text())['runs']
    assert sorted(run.split('/')[-2] for run in runs) == [
        '4.1.1', '4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6']
    ratios = [t['length'] / t['optimal'] for found in runs.values() for t in found]
    assert all(t['solved'] for found in runs.values() for t in found)
    assert len(ratios) == 1 + 2 + 3 + 3 + 4 + 5
    text = ' '.join(README.split())
    assert f'{len(ratios)} greedy ways, every one within {max(ratios):.2f}x' in text
    assert max(ratios) <= 1.1


def test_the_once_met_main_jobs_runs_train_alike_and_are_quoted():
    folder = REPO / 'results/main_job'
    first = json.loads((folder / 'near_once_met_2026-12-23T18-03_summary.json').read_text())
    job = json.loads((folder / 'near_once_met_2026-12-23T18-17_summary.json').read_text())
    assert first['metrics'] == job['metrics'] and first['profile'] == job['profile']
    now = json.loads(ONCE_MET_JOB.read_text())
    assert now['profile']['hparams'] == {**job['profile']['hparams'],
                                         'dqn': 'dqn_main_near_once_met'}
    for stage, agents in now['stages'].items():  # the flat agent alone changed
        for agent in ('hrl', 'hrl_table', 'dqn_table'):
            assert agents[agent]['steps'] == job['stages'][stage][agent]['steps']
    text = ' '.join(README.split())
    run = now['run_time']
    assert f"took {run['since_launch_s']:.0f} s from the start to the end of its stages " \
        f"({run['since_launch_s'] / 600:.2f}x; the runner {run['wall_s']:.0f} s; [its " \
        'summary](results/main_job/once_met_2026-12-23T19-40_summary.json))' in text

    def seconds(summary, agent):
        return round(sum(s[agent]['time_s'][0] for s in summary['stages'].values()))
    spent = {name: {agent: seconds(summary, agent) for agent in ('hrl', 'hrl_table', 'dqn')}
             for name, summary in (('now', now), ('before', job))}
    assert ('took {} s of training to its six thresholds against {} s in the run before (the '
            'table HRL {} s against {} s), while the flat agent, now with its finishing pass, '
            'took {} s against {} s').format(
                spent['now']['hrl'], spent['before']['hrl'], spent['now']['hrl_table'],
                spent['before']['hrl_table'], spent['now']['dqn'],
                spent['before']['dqn']) in text
    job_run = job['run_time']
    assert f"took {job_run['since_launch_s']:.0f} s ({job_run['since_launch_s'] / 600:.2f}x, " \
        f"the runner {job_run['wall_s']:.0f} s;" in text
    for stage, agents in first['stages'].items():
        for agent, result in agents.items():
            for name in ('steps', 'accuracy', 'retention', 'reached'):
                assert job['stages'][stage][agent][name] == result[name]
    run = first['run_time']
    assert f"took {run['since_launch_s']:.0f} s ({run['since_launch_s'] / 600:.2f}x, the " \
        f"runner {run['wall_s']:.0f} s;" in text
    seconds = [summary['stages']['4.1.2']['hrl']['time_s'][0] for summary in (first, job)]
    assert "the hierarchy's 4.1.2 to the threshold in {:.0f} s against {:.0f} s".format(
        *seconds) in text
    settled = json.loads(SETTLED_JOB.read_text())
    seconds = settled['run_time']['since_launch_s']
    assert f'took {seconds:.0f} s ({seconds / 600:.2f}x; [its summary]' \
        '(results/main_job/settled_ways_2026-12-23T14-18_summary.json))' in text
    soup = [summary['stages']['4.1.4']['hrl'] for summary in (job, settled)]
    assert '({:,.0f} steps to the threshold against {:,.0f}; in the run before, {:.0f} s of ' \
        'training against {:.0f})'.format(soup[0]['steps'][0], soup[1]['steps'][0],
                                          soup[0]['time_s'][0], soup[1]['time_s'][0]) in text


def test_the_once_met_open_house_run_is_quoted_from_its_records():
    now, before = competence_records('once_met_open_house'), competence_records(
        'settled_open_house')
    assert {r['hparams'] for r in now.values()} == {'hrl_fast_near_once_met'}
    assert all(now[s]['threshold_steps'] == before[s]['threshold_steps'] for s in range(3))
    text = ' '.join(README.split())
    greedy = [now[s]['greedy_steps'] for s in range(3)]
    ratios = [now[s]['greedy_length_ratio'] for s in range(3)]
    assert 'solved greedily from {:,}, {:,} and {:,} steps (seed 1 {:,} steps later'.format(
        *greedy, greedy[1] - before[1]['greedy_steps']) in text
    assert f'{min(ratios):.2f}-{max(ratios):.2f}x the optimum when first solved' in text


def test_the_flat_once_met_main_job_is_quoted_from_its_summary():
    stages = json.loads(ONCE_MET_JOB.read_text())['stages']
    before = json.loads(SETTLED_JOB.read_text())['stages']
    text = ' '.join(README.split())
    for stage in ('4.1.1', '4.1.2', '4.1.3'):  # the passes' guesses wait: the same steps
        assert stages[stage]['dqn']['steps'] == before[stage]['dqn']['steps']
    for stage in ('4.1.4', '4.1.5', '4.1.6'):
        steps, table = stages[stage]['dqn']['steps'][0], stages[stage]['dqn_table']['steps'][0]
        assert f"{stage} at {steps:,.0f} ({steps / table:.2f}x the table's {table:,.0f})" in text
        assert steps < before[stage]['dqn']['steps'][0]
    assert [stages[s]['dqn']['retention'][0] for s in ('4.1.4', '4.1.5', '4.1.6')] == \
        [[2, 2], [3, 3], [4, 4]]
    runs = json.loads((REPO / 'results/near_cells/once_met_flat_stage_ends.json').read_text())[
        'runs']
    assert len(runs) == 6 and all(t['solved'] and t['length'] == t['optimal']
                                  for found in runs.values() for t in found)


KNOWN_GOAL_SETS = (('hrl', 'hrl_fast_known_goals'), ('dqn', 'dqn_main_known_goals'))


def lifelong_steps(rows, name) -> list:
    """The lifelong stages' thresholds (4.1.4-4.1.6) of a set's chain rows, as numbers."""
    return [number(cell) for row in rows if row[0] == f'`{name}`' for cell in row[4:7]]


def assert_seed0_is_the_jobs(sets, summary_path):
    """A chain's seed 0 is the main job's own stages: the job named the sets, the steps agree."""
    job = json.loads(summary_path.read_text())
    for agent, name in sets:
        assert job['profile']['hparams'][agent] == name
        folder = REPO / 'results/lifelong/main_chain' / name / 'seed0'
        for stage, found in job['stages'].items():
            if stage != '4.1.1':
                result = json.loads((folder / f'{stage}.json').read_text())
                assert result['steps_to_threshold'] == (found[agent]['steps'] or [None])[0]


def test_the_known_goal_chains_are_quoted_from_their_files():
    rows = near_chain_rows(sets=KNOWN_GOAL_SETS)
    assert table_after('<!-- known goals chains: results/lifelong/main_chain -->') == rows
    assert_seed0_is_the_jobs(KNOWN_GOAL_SETS, KNOWN_GOALS_JOB)
    text = ' '.join(README.split())
    now = lifelong_steps(rows, 'hrl_fast_known_goals')
    before = lifelong_steps(near_chain_rows(sets=ONCE_MET_SETS), 'hrl_fast_near_once_met')
    assert f'meets every lifelong stage on every seed in {min(now):,.0f}-{max(now):,.0f} ' \
        f'steps' in text and f'(the once-met set: {min(before):,.0f}-{max(before):,.0f})' in text
    flat = [row for row in rows if row[0] == '`dqn_main_known_goals`']
    assert [row[3] for row in flat] == ['-'] * 3  # 4.1.3 on no seed
    assert all(cell != '-' for row in flat for cell in row[2:3] + row[4:7])
    steps = 0
    for line in (REPO / 'results/lifelong/main_chain/dqn_main_known_goals/seed1/'
                 '4.1.3.progress.jsonl').read_text().splitlines():
        record = json.loads(line)
        if record.get('task') == 'make_omelette' and 'episode_lengths' in record:
            steps += sum(record['episode_lengths'])
            assert all(reward < 0 for reward in record['episode_rewards'])
    assert f"On seed 1, {steps:,} steps of make_omelette's own episodes found no success" in text


def test_the_known_goals_of_the_main_job_are_quoted_from_their_file():
    runs = json.loads((REPO / 'results/known_goals/main_job_known_goals.json').read_text())[
        'runs']
    found = {run: {r['task']: r for r in records['tasks']} for run, records in runs.items()}
    end = found['runs/experiments/main/hrl/seed0/4.1.2/train']
    soup = end['make_soup']
    text = ' '.join(README.split())
    assert f"{soup['goal_states']} known states hold its goal, with a known way of " \
        f"{soup['known_way']} steps from the start (the optimum is {soup['optimal']})" in text
    assert f"clean_stove's goal {end['clean_stove']['goal_states']}, make_pancakes' " \
        f"{end['make_pancakes']['goal_states']}; only make_omelette's none" in text
    assert end['make_omelette']['goal_states'] == 0
    assert found['runs/experiments/main/dqn/seed0/4.1.3/train']['make_omelette'][
        'goal_states'] == 0
    for stage in ('4.1.4', '4.1.5'):  # the goals of the next stage's new task were known
        new_task = {'4.1.4': 'clean_stove', '4.1.5': 'make_pancakes'}[stage]
        for agent in ('hrl', 'dqn'):
            assert found[f'runs/experiments/main/{agent}/seed0/{stage}/train'][new_task][
                'known_way'] is not None


def test_the_known_goals_main_job_is_quoted_from_its_summary():
    stages = json.loads(KNOWN_GOALS_JOB.read_text())['stages']
    before = json.loads(ONCE_MET_JOB.read_text())['stages']
    text = ' '.join(README.split())
    soup, soup_before = stages['4.1.4']['hrl'], before['4.1.4']['hrl']
    table = stages['4.1.4']['hrl_table']['steps'][0]
    assert f"meets the threshold at {soup['steps'][0]:,.0f} steps " \
        f"({soup['steps'][0] / table:.2f}x the HRL table's {table:,.0f}; " \
        f"{soup['time_s'][0]:.0f} s of training against {soup_before['time_s'][0]:.0f} s)" in text
    later = [(stages[s]['hrl']['steps'][0], stages[s]['hrl_table']['steps'][0])
             for s in ('4.1.5', '4.1.6')]
    assert '4.1.5 and 4.1.6, whose goals the moves had reached too, at {:,.0f} and {:,.0f} ' \
        "({:.2f}x and {:.2f}x the table's)".format(
            later[0][0], later[1][0], later[0][0] / later[0][1], later[1][0] / later[1][1]) in text
    assert f"The flat agent's 4.1.2 meets it at {stages['4.1.2']['dqn']['steps'][0]:,.0f} steps " \
        f"({before['4.1.2']['dqn']['steps'][0]:,.0f} before)" in text
    missed = sorted(f'{agent} {stage}' for stage, by in stages.items()
                    for agent, result in by.items() if not result['steps'])
    assert missed == ['dqn 4.1.3']
    assert all(result['steps'] for by in before.values() for result in by.values())


def test_every_stage_end_of_the_known_goals_main_job_is_quoted_from_its_files():
    folder = REPO / 'results/known_goals'
    hierarchy = json.loads((folder / 'stage_ends_hrl.json').read_text())['runs']
    flat = json.loads((folder / 'stage_ends_dqn.json').read_text())['runs']
    ways = [t for found in hierarchy.values() for t in found]
    assert len(hierarchy) == len(flat) == 6 and all(t['solved'] for t in ways)
    assert max(t['length'] / t['optimal'] for t in ways) <= 1.06
    for run, found in flat.items():
        if '/4.1.3/' in run:  # missed: no finishing pass
            assert {t['task']: (t['solved'], t['length']) for t in found} == {
                'make_tea': (True, 21), 'make_pasta': (False, 1000),
                'make_omelette': (False, 1000)}
        else:
            assert all(t['solved'] and t['length'] == t['optimal'] for t in found)


def test_the_main_jobs_stages_are_quoted_against_the_thesis_and_tables():
    stages = json.loads((REPO / 'results/main_job/summary.json').read_text())['stages']
    text = ' '.join(README.split())
    thesis = {'4.1.4': 1.10e6, '4.1.5': 1.31e6, '4.1.6': 6.58e6}
    for (stage, task), steps in zip((('4.1.4', 'make_soup'), ('4.1.5', 'clean_stove'),
                                     ('4.1.6', 'make_pancakes')),
                                    [stages[s]['hrl']['steps'][0] for s in thesis]):
        table = stages[stage]['hrl_table']['steps'][0]
        assert f'{task} at {steps:,.0f}' in text
        assert f'({steps / thesis[stage]:.4f} of' in text
        assert f"{steps / table:.2f}x the table's {table:,.0f})" in text
    for stage in ('4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6'):
        steps, table = stages[stage]['dqn']['steps'][0], stages[stage]['dqn_table']['steps'][0]
        assert f"{stage} at {steps:,.0f} ({steps / table:.2f}x the table's {table:,.0f}" in text
    assert f"meets 4.1.1 at {stages['4.1.1']['dqn']['steps'][0]:,.0f} steps" in text


def test_the_flat_agent_alone_with_known_goals_is_quoted_from_its_records():
    records = json.loads((REPO / 'results/competence/known_goals_alone.json').read_text())[
        'records']
    found = {(r['task'], r['seed']): r for r in records}
    assert {r['hparams'] for r in records} == {'dqn_main_known_goals'} and len(found) == 6
    text = ' '.join(README.split())
    pasta = [found['make_pasta', seed] for seed in range(3)]
    assert 'learns make_pasta on all three seeds, the threshold at {:,}, {:,} and {:,} steps ' \
        '(greedy 100% from {:,}, {:,} and {:,})'.format(
            *[r['threshold_steps'] for r in pasta], *[r['greedy_steps'] for r in pasta]) in text
    omelette = [found['make_omelette', seed]['threshold_steps'] for seed in range(3)]
    assert omelette[2] is None and found['make_omelette', 2]['steps'] >= 100_000
    assert f'make_omelette on two, at {omelette[0]:,} and {omelette[1]:,}' in text
    assert f'make_omelette alone takes its seed 1 {omelette[1]:,} steps to the threshold' in text


def test_the_lost_goal_runs_are_quoted_from_their_files():
    folder = REPO / 'results/lost_goals'

    def run(name):
        return json.loads((folder / f'{name}.json').read_text())

    def cell(found, steps='steps', threshold='steps_to_threshold'):
        return f'{found[threshold]:,}' if found[threshold] else f'- ({found[steps]:,} steps)'
    alone = {r['seed']: r for r in json.loads((
        REPO / 'results/competence/known_goals_alone.json').read_text())['records']
        if r['task'] == 'make_omelette'}
    chain = json.loads((REPO / 'results/lifelong/main_chain/dqn_main_known_goals/seed1/'
                        '4.1.3.json').read_text())
    assert table_after('<!-- lost goals: results/lost_goals -->') == [
        ['make_omelette alone, seed 2', cell(alone[2], threshold='threshold_steps'),
         cell(run('flat_omelette_seed2_end_at_dead_end')),
         cell(run('flat_omelette_seed2_lost_goals'))],
        ['4.1.3, seed 1', cell(chain, 'total_steps'),
         cell(run('flat_4.1.3_seed1_end_at_dead_end')),
         cell(run('flat_4.1.3_seed1_lost_goals'))]]
    text = ' '.join(README.split())
    for stage in ('hrl', 'dqn'):  # both agents miss 4.1.2 on seed 0 with the lost goals
        found = json.loads((folder / f'chain_seed0/{stage}_4.1.2.json').read_text())
        assert found['steps_to_threshold'] is None and found['seed'] == 0
        assert found['evaluation']['make_pasta']['accuracy'] == 0
    permanent = json.loads((folder / 'chain_seed0/permanent_after_200.json').read_text())['runs']
    held = permanent['hrl/seed0/4.1.2/train']['permanent']['saucepan_in_hand']
    assert f'saucepan_in_hand, held in {held:,} known states' in text
    assert 'saucepan_in_hand' not in permanent['dqn/seed0/4.1.2/train']['permanent']
    omelette, pasta = run('flat_omelette_seed2_lost_goals_1000'), run(
        'flat_4.1.2_seed0_lost_goals_1000')
    assert f"make_omelette alone on seed 2 at {omelette['steps_to_threshold']:,} steps, 4.1.2 " \
        f"on seed 0 missed again in {pasta['steps']:,} steps, make_pasta unsolved" in text
    assert pasta['steps_to_threshold'] is None and pasta['accuracy']['make_pasta'] == 0


def test_the_flat_lost_goal_set_alone_is_quoted_from_its_records():
    records = json.loads((REPO / 'results/competence/lost_goals_alone.json').read_text())[
        'records']
    found = {(r['task'], r['seed']): r for r in records}
    assert {r['hparams'] for r in records} == {'dqn_main_lost_goals'} and len(found) == 6
    text = ' '.join(README.split())
    for task in ('make_omelette', 'make_pasta'):
        runs = [found[task, seed] for seed in range(3)]
        assert all(r['threshold_steps'] for r in runs)  # every seed meets it
        assert '{} at {:,}, {:,} and {:,} steps to the threshold (greedy 100% from {:,}, {:,} ' \
            'and {:,})'.format(task, *[r['threshold_steps'] for r in runs],
                               *[r['greedy_steps'] for r in runs]) in text or \
            '{} at {:,}, {:,} and {:,} (greedy 100% from {:,}, {:,} and {:,})'.format(
                task, *[r['threshold_steps'] for r in runs],
                *[r['greedy_steps'] for r in runs]) in text


def test_the_hierarchys_lost_goal_set_alone_is_quoted_from_its_records():
    records = json.loads((REPO / 'results/competence/lost_goals_alone_hrl.json').read_text())[
        'records']
    found = {(r['task'], r['seed']): r for r in records}
    assert {r['hparams'] for r in records} == {'hrl_fast_lost_goals'} and len(found) == 6
    text = ' '.join(README.split())
    omelette = [found['make_omelette', seed]['threshold_steps'] for seed in range(3)]
    pasta = [found['make_pasta', seed]['threshold_steps'] for seed in range(3)]
    assert f'make_omelette on all three seeds, at {omelette[0]:,}, {omelette[1]:,} and ' \
        f'{omelette[2]:,} steps' in text
    assert pasta[1] is None
    missed = found['make_pasta', 1]['steps']
    assert f'make_pasta on two, at {pasta[0]:,} and {pasta[2]:,} (seed 1 none in {missed:,}' \
        in text
    before = {(r['task'], r['seed']): r for r in json.loads(
        (REPO / 'results/competence/near_alone.json').read_text())['records']}
    assert before['make_omelette', 1]['threshold_steps'] is None
    assert before['make_omelette', 1]['steps'] >= 200_000


def test_the_lost_goals_last_runs_are_quoted_from_their_files():
    folder = REPO / 'results/lost_goals'

    def run(name):
        return json.loads((folder / f'{name}.json').read_text())
    text = ' '.join(README.split())
    hrl, before = run('hrl_4.1.2_seed0_lost_last'), run('chain_seed0/hrl_4.1.2')
    assert hrl['steps'] == before['total_steps'] and hrl['episodes'] == before['episodes']
    assert hrl['steps_to_threshold'] is None and hrl['accuracy']['make_pasta'] == 0
    assert f"step for step as with the lost goals alone ({hrl['steps']:,} steps" in text
    flat, cut = run('flat_4.1.2_seed0_lost_last'), run('flat_4.1.2_seed0_end_at_dead_end')
    assert flat['steps_to_threshold'] is None and cut['steps_to_threshold'] is None
    assert flat['steps'] == cut['steps'] and flat['episodes'] == cut['episodes']
    assert f"missed alike ({flat['steps']:,} steps)" in text
    assert f"the same {cut['episodes']} episodes" in text
    joint = [run(f'flat_4.1.3_seed{seed}_lost_last') for seed in (0, 1)]
    assert run('flat_4.1.3_seed1_lost_goals')['steps_to_threshold'] == \
        joint[1]['steps_to_threshold']
    missed = json.loads((REPO / 'results/lifelong/main_chain/dqn_main_known_goals/seed0/'
                         '4.1.3.json').read_text())
    assert missed['steps_to_threshold'] is None
    assert f"Its 4.1.3 meets the threshold at {joint[0]['steps_to_threshold']:,} steps on seed " \
        f"0 (the known-goal set: none in {missed['total_steps']:,}) and at " \
        f"{joint[1]['steps_to_threshold']:,} on seed 1" in text


CELL_MOVE_SETS = (('dqn', 'dqn_main_cell_moves_lost'),)


def test_the_cell_move_runs_are_quoted_from_their_files():
    def run(path):
        return json.loads((REPO / 'results' / f'{path}.json').read_text())

    def cell(found, steps='steps'):
        threshold = found['steps_to_threshold']
        return f'{threshold:,}' if threshold else f'- ({found[steps]:,} steps)'
    known = 'lifelong/main_chain/dqn_main_known_goals/seed0'
    both = [run(f'cell_moves/flat_{stage}_seed0_cell_moves_lost') for stage in ('4.1.2', '4.1.3')]
    assert table_after('<!-- cell moves: results/cell_moves -->') == [
        ['4.1.2', cell(run(f'{known}/4.1.2'), 'total_steps'), 'not run',
         cell(run('lost_goals/chain_seed0/dqn_4.1.2'), 'total_steps'), cell(both[0])],
        ['4.1.3', cell(run(f'{known}/4.1.3'), 'total_steps'),
         cell(run('cell_moves/flat_4.1.3_seed0_cell_moves')),
         cell(run('lost_goals/flat_4.1.3_seed0_lost_last')), cell(both[1])]]
    job = json.loads(HIERARCHY_QUARTER_JOB.read_text())['stages']
    for stage, found in zip(('4.1.2', '4.1.3'), both):  # the main job's own stages
        assert job[stage]['dqn']['steps'][0] == found['steps_to_threshold']
    text = ' '.join(README.split())
    ratio = both[0]['steps_to_threshold'] / run(f'{known}/4.1.2')['steps_to_threshold']
    assert f"4.1.2 at {ratio:.2f}x the known-goal set's steps" in text
    hierarchy = run('cell_moves/hrl_4.1.3_seed1_cell_moves')
    assert hierarchy['steps_to_threshold'] is None
    assert hierarchy['accuracy']['make_pasta'] == hierarchy['accuracy']['make_omelette'] == 0
    assert f"unsolved in {hierarchy['steps']:,} steps" in text
    met, missed = (run(f'cell_moves/hrl_{stage}_cell_moves_lost')
                   for stage in ('4.1.3_seed1', '4.1.2_seed0'))
    assert f"it meets that 4.1.3 on seed 1, at {met['steps_to_threshold']:,} steps" in text
    assert missed['steps_to_threshold'] is None and missed['accuracy'] == {
        'make_tea': 0, 'make_pasta': 0} and missed['success_rate_last_100']['make_pasta'] == 0
    assert f"make_pasta unsolved in {missed['steps']:,} steps, the greedy policy" in text
    assert f"{1000 * missed['wall_s'] / missed['steps']:.1f} ms a step in that 4.1.2" in text
    assert f"({missed['episodes']} in {missed['steps']:,} steps)" in text
    relabelled = run('known_goals/flat_4.1.3_seed0_relabel')
    assert relabelled['steps_to_threshold'] is None
    assert relabelled['success_rate_last_100']['make_omelette'] > 0
    assert relabelled['success_rate_last_100']['make_pasta'] == 0
    assert f"but no make_pasta in {relabelled['steps']:,} steps" in text


def test_the_cell_move_chains_are_quoted_from_their_files():
    rows = near_chain_rows(sets=CELL_MOVE_SETS)
    assert table_after('<!-- cell moves chains: results/lifelong/main_chain -->') == rows
    assert_seed0_is_the_jobs(CELL_MOVE_SETS, HIERARCHY_QUARTER_JOB)


def test_the_cell_move_chain_sentences_are_quoted_from_their_files():
    rows = near_chain_rows(sets=CELL_MOVE_SETS)
    before = near_chain_rows(sets=KNOWN_GOAL_SETS)[3:]  # the flat known-goal rows
    assert [row[0] for row in before] == ['`dqn_main_known_goals`'] * 3
    text = ' '.join(README.split())
    met = [row[3] for row in rows if row[3] != '-']
    assert len(met) == 2 and all(row[3] == '-' for row in before)
    assert f'meets 4.1.3 on two seeds of three ({met[0]} and {met[1]} steps; the known-goal ' \
        'set on none)' in text
    missed = json.loads((REPO / 'results/lifelong/main_chain/dqn_main_cell_moves_lost/seed2/'
                         '4.1.3.json').read_text())
    assert rows[2][3] == '-' and {task: found['accuracy'] for task, found in
                                  missed['evaluation'].items()} == {
        'make_omelette': 0, 'make_pasta': 0, 'make_tea': 100}
    assert f"neither make_pasta nor make_omelette in {missed['total_steps']:,} steps" in text
    assert "4.1.2 on all three ({}, {} and {} against the known-goal set's {}, {} and {}".format(
        *[row[2] for row in rows], *[row[2] for row in before]) in text
    assert all(row[7] == '9/9' and row[8] == '5/5' and row[9] == '5/5' for row in rows)
    off = {seed: {task: (found['mean_length'], found['optimal_length'])
                  for task, found in json.loads((
                      REPO / f'results/lifelong/main_chain/dqn_main_cell_moves_lost/seed{seed}/'
                      '4.1.6.json').read_text())['evaluation'].items()
                  if found['mean_length'] != found['optimal_length']} for seed in range(3)}
    assert off == {0: {'make_tea': (19, 18)}, 1: {'make_tea': (19, 18)}, 2: {}}
    assert '(make_tea at 19 steps against 18 on seeds 0 and 1)' in text


def test_the_cell_move_set_alone_is_quoted_from_its_records():
    records = json.loads((REPO / 'results/competence/cell_moves_alone.json').read_text())[
        'records']
    found = {(r['task'], r['seed']): r for r in records}
    assert {r['hparams'] for r in records} == {'dqn_main_cell_moves_lost'} and len(found) == 6
    text = ' '.join(README.split())
    omelette = [found['make_omelette', seed] for seed in range(3)]
    assert 'learns make_omelette on all three seeds, at {:,}, {:,} and {:,} steps to the ' \
        'threshold (greedy 100% from {:,}, {:,} and {:,})'.format(
            *[r['threshold_steps'] for r in omelette],
            *[r['greedy_steps'] for r in omelette]) in text
    pasta = [found['make_pasta', seed] for seed in (0, 2)]
    assert 'make_pasta on two, at {:,} and {:,} (greedy 100% from {:,} and {:,})'.format(
        *[r['threshold_steps'] for r in pasta], *[r['greedy_steps'] for r in pasta]) in text
    missed = found['make_pasta', 1]
    assert missed['threshold_steps'] is None and missed['greedy_steps'] is None
    assert f"on seed 1 make_pasta meets neither in {missed['steps']:,} steps" in text


QUARTER_SETS = (('hrl', 'hrl_fast_quarter_updates'),)


def quarter_update_runs(seed, name) -> dict:
    """4.1.2 of a set on a seed: its chain's result (seeds 0-2) or its run's summary."""
    if seed < 3:
        return json.loads((REPO / f'results/lifelong/main_chain/hrl_fast_{name}/seed{seed}/'
                           '4.1.2.json').read_text())
    return json.loads((REPO / f'results/quarter_updates/hrl_4.1.2_seed{seed}_{name}.json')
                      .read_text())


def test_the_quarter_update_tables_are_quoted_from_their_files():
    rows = [[str(seed)] + ['-' if steps is None else f'{steps:,}' for steps in (
        quarter_update_runs(seed, name)['steps_to_threshold']
        for name in ('known_goals', 'quarter_updates'))] for seed in range(6)]
    assert table_after('<!-- quarter updates: results/quarter_updates -->') == rows
    chain = near_chain_rows(sets=QUARTER_SETS)
    assert table_after('<!-- quarter updates chains: results/lifelong/main_chain -->') == chain
    met = {name: sum(row[index] != '-' for row in rows)
           for index, name in ((1, 'known_goals'), (2, 'quarter_updates'))}
    assert met == {'known_goals': 4, 'quarter_updates': 2}
    text = ' '.join(README.split())
    assert "the set meets 4.1.2 on two seeds of six, the set with every step's updates on " \
        'four' in text
    for name in ('known_goals', 'quarter_updates'):  # the misses ran to the cap unsolved
        for seed in range(3, 6):
            run = quarter_update_runs(seed, name)
            if run['steps_to_threshold'] is None:
                assert run['steps'] >= 25_000 and run['accuracy']['make_pasta'] == 0
    later = [quarter_update_runs(seed, 'known_goals') for seed in (6, 7)]
    assert all(run['steps_to_threshold'] is None and run['steps'] >= 25_000 and
               run['success_rate_last_100']['make_pasta'] == 0 for run in later)
    assert 'within the 25,000-step cap on four seeds of eight' in text
    for seed in (4, 5):  # a longer cap, stopped by hand: still no make_pasta
        with open(REPO / f'results/quarter_updates/hrl_4.1.2_seed{seed}_known_goals_cap60k_'
                  'interrupted.progress.csv', encoding='utf-8') as stream:
            rows = list(csv.DictReader(stream))
        last = rows[-1]
        assert all(float(row['train/success_rate/make_pasta']) == 0 for row in rows)
        assert f"{int(last['time/steps']):,}" in text
        assert round(1000 * float(last['time/wall_s']) / int(last['time/steps'])) == 22
        assert f"{int(last['time/steps']) / 25_000:.2f}x" in text
    assert 'at about 22 ms a step' in text
    pair = [quarter_update_runs(3, name) for name in ('quarter_updates', 'known_goals')]
    quarter, every = (1000 * run['wall_s'] / run['steps'] for run in pair)
    assert f"seed 3's 4.1.2 took {quarter:.2f} ms a step with N = 4 against {every:.2f} ms" \
        in text
    eighth = json.loads((REPO / 'results/quarter_updates/hrl_4.1.2_seed0_eighth_updates.json')
                        .read_text())
    assert eighth['steps_to_threshold'] is None and eighth['accuracy']['make_pasta'] == 1.0
    assert f"at {100 * eighth['success_rate_last_100']['make_pasta']:.0f}% of the last 100 " \
        'make_pasta episodes' in text
    lost = [json.loads((REPO / 'results/lifelong/main_chain/hrl_fast_quarter_updates/seed2/'
                        f'{stage}.json').read_text())['evaluation'] for stage in (
        '4.1.4', '4.1.5', '4.1.6')]
    assert all(e['make_pasta']['accuracy'] == 0 and all(
        found['accuracy'] == 100 for task, found in e.items() if task != 'make_pasta')
        for e in lost)
    main_set = near_chain_rows(sets=KNOWN_GOAL_SETS)[:3]
    assert main_set[1][3] == '-' and chain[1][3] != '-' and chain[2][3] == '-'


def test_the_main_jobs_rerun_trained_alike_and_is_quoted_from_its_summary():
    folder = REPO / 'results/main_job'
    now = json.loads(CELL_MOVES_JOB.read_text())
    rerun = json.loads((folder / 'rerun_2026-12-24T03-08_summary.json').read_text())
    assert rerun['profile'] == now['profile'] and rerun['metrics'] == now['metrics']
    for stage, agents in now['stages'].items():
        for agent, found in agents.items():
            for name in ('steps', 'accuracy', 'retention', 'reached'):
                assert rerun['stages'][stage][agent][name] == found[name]
    text = ' '.join(README.split())
    run = rerun['run_time']
    assert run['complete'] and not run['resumed']
    seconds = run['since_launch_s']
    assert f'took {seconds:.0f} s from the start ({seconds / 600:.2f}x; the runner ' \
        f"{run['wall_s']:.0f} s; [its summary](results/main_job/" \
        'rerun_2026-12-24T03-08_summary.json))' in text

    def training(summary, agent):
        return sum(by[agent]['time_s'][0] for by in summary['stages'].values())
    assert f"the hierarchy's training to its six thresholds took {training(rerun, 'hrl'):.0f} s " \
        f"against {training(now, 'hrl'):.0f} s, the flat agent's {training(rerun, 'dqn'):.0f} s " \
        f"against {training(now, 'dqn'):.0f} s and the table HRL's " \
        f"{training(rerun, 'hrl_table'):.0f} s against {training(now, 'hrl_table'):.0f} s" in text


LIFELONG_QUARTER = REPO / 'results/quarter_updates/lifelong'


def lifelong_quarter_rows() -> list:
    """Per seed and set: the three lifelong stages' thresholds, their seconds, what is kept."""
    return lifelong_pair_rows(LIFELONG_QUARTER, 'hrl_fast', [
        (seed, name) for seed in range(3) for name in (
            'known_goals', 'quarter_updates' if seed == 0 else 'lifelong_quarter_updates')])


def lifelong_pair_rows(folder, prefix, runs_named) -> list:
    """The rows of ``lifelong_quarter_rows`` for (seed, set name less ``prefix``) pairs."""
    rows = []
    for seed, name in runs_named:
        runs = [json.loads((folder / f'seed{seed}_{name}_{stage}.json')
                           .read_text()) for stage in ('4.1.4', '4.1.5', '4.1.6')]
        rows.append([str(seed), f'`{prefix}_{name}`'] + [
            '-' if run['steps_to_threshold'] is None else f"{run['steps_to_threshold']:,}"
            for run in runs] + [
            f"{sum(run['wall_s'] for run in runs):.0f}",
            f"{sum(run['retention'][0] for run in runs)}/9",
            f"{sum(a == 1.0 for a in runs[-1]['accuracy'].values())}/5"])
    return rows


def test_the_lifelong_quarter_updates_are_quoted_from_their_files():
    rows = lifelong_quarter_rows()
    assert table_after('<!-- lifelong quarter updates: results/quarter_updates/lifelong -->') \
        == rows
    for stage in ('4.1.4', '4.1.5', '4.1.6'):  # the two sets' lifelong stages train alike
        quarter, lifelong = (json.loads((LIFELONG_QUARTER / f'seed0_{name}_{stage}.json')
                                        .read_text()) for name in (
            'quarter_updates', 'lifelong_quarter_updates'))
        for field in ('steps', 'steps_to_threshold', 'episodes', 'accuracy', 'retention'):
            assert quarter[field] == lifelong[field]
    job = json.loads(CELL_MOVES_JOB.read_text())['stages']
    seed0 = [row for row in rows if row[0] == '0' and row[1] == '`hrl_fast_known_goals`'][0]
    assert [number(cell) for cell in seed0[2:5]] == [
        job[stage]['hrl']['steps'][0] for stage in ('4.1.4', '4.1.5', '4.1.6')]
    for seed, steps in ((1, 19_672), (2, 14_602)):  # the parents: the chains' 4.1.2
        chain = json.loads((REPO / f'results/lifelong/main_chain/hrl_fast_known_goals/'
                            f'seed{seed}/4.1.2.json').read_text())
        assert chain['steps_to_threshold'] == steps
        assert f'{steps:,}' in ' '.join(README.split())
    text = ' '.join(README.split())
    ratios = [number(fast[5]) / number(slow[5]) for slow, fast in zip(rows[::2], rows[1::2])]
    assert f'in {min(ratios):.2f}-{max(ratios):.2f}x the seconds' in text
    assert all(row[6] == '9/9' and row[7] == '5/5' for row in rows)
    assert rows[2][2:5] == rows[3][2:5]  # seed 1 to the step
    more = max(number(b) - number(a) for slow, fast in zip(rows[::2], rows[1::2])
               for a, b in zip(slow[2:5], fast[2:5]))
    assert more == number(rows[1][4]) - number(rows[0][4])
    assert f"(at most {more:.0f} more, seed 0's 4.1.6;" in text


LIFELONG_STAGES = ('4.1.4', '4.1.5', '4.1.6')


def assert_trained_alike(now, before, changed=None):
    """Two main-job summaries agree stage for stage, but agent ``changed``'s lifelong stages."""
    for stage, by in now['stages'].items():
        for agent, found in by.items():
            if agent != changed or stage not in LIFELONG_STAGES:
                for name in ('steps', 'accuracy', 'retention', 'reached'):
                    assert found[name] == before['stages'][stage][agent][name]


def same_job_rerun(path, reference) -> dict:
    """Another run of ``reference``'s version: the same profile, metrics and stages, whole."""
    rerun = json.loads(path.read_text())
    assert rerun['profile'] == reference['profile']
    assert rerun['metrics'] == reference['metrics']
    assert_trained_alike(rerun, reference)
    assert rerun['run_time']['complete'] and not rerun['run_time']['resumed']
    return rerun


def test_the_main_job_with_the_lifelong_quarter_updates_against_the_run_before():
    now = json.loads(HIERARCHY_QUARTER_JOB.read_text())
    before = json.loads(CELL_MOVES_JOB.read_text())
    assert now['profile']['hparams'].pop('hrl') == 'hrl_fast_lifelong_quarter_updates'
    assert before['profile']['hparams'].pop('hrl') == 'hrl_fast_known_goals'
    assert now['profile']['hparams']['dqn'] == 'dqn_main_cell_moves_lost'
    assert now['profile'] == before['profile']
    assert_trained_alike(now, before, changed='hrl')
    quarter = [json.loads((LIFELONG_QUARTER / f'seed0_quarter_updates_{stage}.json').read_text())
               for stage in LIFELONG_STAGES]
    steps = [now['stages'][stage]['hrl']['steps'][0] for stage in LIFELONG_STAGES]
    assert steps == [run['steps_to_threshold'] for run in quarter]
    assert_seed0_is_the_jobs((('hrl', 'hrl_fast_lifelong_quarter_updates'),),
                             HIERARCHY_QUARTER_JOB)

    def hierarchy(summary, name):
        return [summary['stages'][stage]['hrl'][name][0] for stage in LIFELONG_STAGES]
    text = ' '.join(README.split())
    assert 'met their thresholds at {:,.0f}, {:,.0f} and {:,.0f} steps ({:,.0f}, {:,.0f} and ' \
        '{:,.0f} with an update every step) in {:.0f}, {:.0f} and {:.0f} s of training, ' \
        'against {:.0f}, {:.0f} and {:.0f} s'.format(
            *steps, *hierarchy(before, 'steps'), *hierarchy(now, 'time_s'),
            *hierarchy(before, 'time_s')) in text
    assert f"took {sum(hierarchy(now, 'time_s')):.0f} s of training to their thresholds " \
        f"against {sum(hierarchy(before, 'time_s')):.0f} s" in text
    assert f"the job took {now['run_time']['since_launch_s']:.0f} s from the start against " \
        f"{before['run_time']['since_launch_s']:.0f} s" in text
    run = before['run_time']
    assert f"took {run['since_launch_s']:.0f} s from the start to the end of its stages " \
        f"({run['since_launch_s'] / 600:.2f}x; the runner {run['wall_s']:.0f} s)" in text
    trained = sum(found['time_s'][0] for by in now['stages'].values() for found in by.values())
    runner = now['run_time']['wall_s']
    assert f'its stages took {trained:.0f} s of training to their thresholds of its two ' \
        f"workers' {2 * runner:,.0f} s (the runner's {runner:.0f} s twice)" in text


def same_stage_end_ways(agent, now, before) -> dict:
    """``agent``'s six stage ends in results/``now``, on the same ways as in ``before``."""
    ends = [json.loads((REPO / f'results/{folder}/stage_ends_{agent}.json').read_text())['runs']
            for folder in (now, before)]
    lengths = [{run: [(t['task'], t['solved'], t['length']) for t in found]
                for run, found in runs.items()} for runs in ends]
    assert lengths[0] == lengths[1] and len(lengths[0]) == 6
    return ends[0]


def test_the_main_jobs_hierarchy_ends_its_stages_on_the_same_ways_as_before():
    ends = same_stage_end_ways('hrl', 'quarter_updates', 'known_goals')
    ways = [t for found in ends.values() for t in found]
    assert all(t['solved'] for t in ways) and max(t['length'] / t['optimal'] for t in ways) <= 1.06
    assert '--out results/quarter_updates/stage_ends_hrl.json`; make_tea 19 steps against 18' \
        in ' '.join(README.split())
    assert sorted({(t['task'], t['length'], t['optimal']) for t in ways
                   if t['length'] != t['optimal']}) == [('make_tea', 19, 18)]


def test_the_lifelong_quarter_main_jobs_rerun_trained_alike_and_is_quoted_from_its_summary():
    now = json.loads(HIERARCHY_QUARTER_JOB.read_text())
    rerun = same_job_rerun(REPO / 'results/main_job/rerun_2026-12-24T05-38_summary.json', now)
    run = rerun['run_time']
    text = ' '.join(README.split())
    assert f"took {run['since_launch_s']:.0f} s from the start " \
        f"({run['since_launch_s'] / 600:.2f}x; the runner {run['wall_s']:.0f} s; [its " \
        'summary](results/main_job/rerun_2026-12-24T05-38_summary.json))' in text

    def training(summary, agent):
        return sum(by[agent]['time_s'][0] for by in summary['stages'].values())
    ratios = [training(rerun, agent) / training(now, agent)
              for agent in ('hrl', 'dqn', 'hrl_table', 'dqn_table')]
    assert f'{min(ratios):.2f}-{max(ratios):.2f}x as long as in the run above' in text
    assert f"(the hierarchy {training(rerun, 'hrl'):.0f} s against " \
        f"{training(now, 'hrl'):.0f} s, the flat agent {training(rerun, 'dqn'):.0f} s against " \
        f"{training(now, 'dqn'):.0f} s, the table HRL {training(rerun, 'hrl_table'):.0f} s " \
        f"against {training(now, 'hrl_table'):.0f} s)" in text


def test_the_main_job_with_the_flat_lifelong_quarter_updates_against_the_run_before():
    now = json.loads(FLAT_QUARTER_JOB.read_text())
    before = json.loads(HIERARCHY_QUARTER_JOB.read_text())
    rerun = json.loads((REPO / 'results/main_job/rerun_2026-12-24T05-38_summary.json')
                       .read_text())
    assert now['profile']['hparams'].pop('dqn') == 'dqn_main_lifelong_quarter_updates'
    assert before['profile']['hparams'].pop('dqn') == 'dqn_main_cell_moves_lost'
    assert now['profile'] == before['profile']
    assert_trained_alike(now, before, changed='dqn')
    flat = [json.loads((REPO / 'results/quarter_updates/lifelong_flat/'
                        f'seed0_lifelong_quarter_updates_{stage}.json').read_text())
            for stage in LIFELONG_STAGES]
    steps = [now['stages'][stage]['dqn']['steps'][0] for stage in LIFELONG_STAGES]
    assert steps == [run['steps_to_threshold'] for run in flat]
    assert_seed0_is_the_jobs((('dqn', 'dqn_main_lifelong_quarter_updates'),), FLAT_QUARTER_JOB)

    def lifelong(summary, name):
        return [summary['stages'][stage]['dqn'][name][0] for stage in LIFELONG_STAGES]
    text = ' '.join(README.split())
    assert 'met their thresholds at {:,.0f}, {:,.0f} and {:,.0f} steps ({:,.0f}, {:,.0f} and ' \
        "{:,.0f} with every step's updates) in {:.0f}, {:.0f} and {:.0f} s of training, " \
        "against {:.0f}, {:.0f} and {:.0f} s in the job's version before and {:.0f}, {:.0f} " \
        'and {:.0f} s in its rerun on a slow hour'.format(
            *steps, *lifelong(before, 'steps'), *lifelong(now, 'time_s'),
            *lifelong(before, 'time_s'), *lifelong(rerun, 'time_s')) in text

    def training(summary, agents=('hrl', 'dqn', 'hrl_table', 'dqn_table')):
        return sum(by[agent]['time_s'][0] for by in summary['stages'].values()
                   for agent in agents)
    assert f"took {training(now):,.0f} s in all against that rerun's {training(rerun):,.0f} s, " \
        f"the hierarchy's {training(now, ['hrl']):.0f} s against " \
        f"{training(rerun, ['hrl']):.0f} s" in text
    run = before['run_time']
    assert f"took {run['since_launch_s']:.0f} s from the start " \
        f"({run['since_launch_s'] / 600:.2f}x; the runner {run['wall_s']:.0f} s), on a " \
        'quicker hour' in text


FLAT_QUARTER_JOB = REPO / 'results/main_job/flat_lifelong_quarter_2026-12-24T06-10_summary.json'
# the main job's run of the schedule change, before the table hierarchy's hot path (whose
# figures the versions' history quotes); summary.json is the latest run
SCHEDULE_JOB = REPO / 'results/main_job/schedule_2026-12-24T09-02_summary.json'


def test_the_main_job_ending_its_cycles_at_the_threshold_against_the_run_before():
    now = json.loads(SCHEDULE_JOB.read_text())
    before = json.loads(FLAT_QUARTER_JOB.read_text())
    assert now['profile'].pop('end_cycle_at_threshold') is True
    assert 'end_cycle_at_threshold' not in before['profile']
    assert now['profile'] == before['profile'] and now['metrics'] == before['metrics']
    assert_trained_alike(now, before)
    ends = same_stage_end_ways('hrl', 'cycle_end', 'quarter_updates')
    assert all(t['solved'] for found in ends.values() for t in found)
    folder = REPO / 'results/cycle_end'
    runs = [[json.loads((where / f'hrl_seed0_{stage}.json').read_text()) for stage in FLAT_STAGES]
            for where in (folder, folder / 'before')]
    for results, summary in zip(runs, (now, before)):
        assert [r['steps_to_threshold'] for r in results] == \
            [summary['stages'][stage]['hrl']['steps'][0] for stage in FLAT_STAGES]
        assert [r['time_to_threshold_s'] for r in results] == \
            [summary['stages'][stage]['hrl']['time_s'][0] for stage in FLAT_STAGES]
    totals = [[r['total_steps'] for r in results] for results in runs]
    assert all(a < b for a, b in zip(*totals))
    after = [sum(r['train_s'] - r['time_to_threshold_s'] for r in results) for results in runs]
    shares = [late / sum(r['time_to_threshold_s'] for r in results)
              for late, results in zip(after, runs)]
    text = ' '.join(README.split())
    assert 'six stages took {} steps in all, against {}, and {:.0f} s of training after their ' \
        'thresholds against {:.0f} s: {:.0%} of their training to the thresholds against ' \
        '{:.0%}'.format(', '.join(f'{n:,}' for n in totals[0][:-1]) + f' and {totals[0][-1]:,}',
                        ', '.join(f'{n:,}' for n in totals[1][:-1]) + f' and {totals[1][-1]:,}',
                        *after, *shares) in text
    start = [summary['run_time']['since_launch_s'] - summary['run_time']['wall_s']
             for summary in (now, before)]
    assert "the runner's start took {:.0f} s (the time from the start less the runner's) " \
        'against {:.0f} s'.format(*start) in text
    flat = [sum(by['dqn']['time_s'][0] for by in summary['stages'].values())
            for summary in (now, before)]
    assert 'the same work in both runs, took {:.0f} s against {:.0f} s'.format(*flat) in text
    run = before['run_time']
    assert f"took {run['since_launch_s']:.0f} s from the start " \
        f"({run['since_launch_s'] / 600:.2f}x; the runner {run['wall_s']:.0f} s), on a slow " \
        'hour' in text


def test_the_earlier_runs_of_these_changes_and_the_table_checkpoints():
    now = json.loads(SCHEDULE_JOB.read_text())
    text = ' '.join(README.split())
    quoted = []
    for name, alone in (('table_checkpoints_2026-12-24T08-46', 'the first three alone'),
                        ('cycle_end_2026-12-24T08-28', 'the first two alone')):
        earlier = same_job_rerun(REPO / f'results/main_job/{name}_summary.json', now)
        run = earlier['run_time']
        flat = sum(by['dqn']['time_s'][0] for by in earlier['stages'].values())
        quoted.append(f"{alone} {'took ' if not quoted else ''}{run['since_launch_s']:.0f} s "
                      f"{'from the start ' if not quoted else ''}"
                      f"({run['since_launch_s'] / 600:.2f}x; the runner {run['wall_s']:.0f} s; "
                      f'[its summary](results/main_job/{name}_summary.json)), the flat '
                      f"agent's training {flat:.0f} s")
    assert ', and '.join(quoted) + ': quicker hours' in text
    saves = json.loads((REPO / 'results/cycle_end/table_save_every.json').read_text())['runs']
    every_10, every_100 = saves['save_every_10'], saves['save_every_100']
    assert every_10['summary']['steps'] == every_100['summary']['steps'] == \
        now['stages']['4.1.3']['hrl_table']['steps'][0]
    assert f"that stage took {every_10['process_wall_s']:.1f} s as a process with a checkpoint " \
        f"every 10 cycles and {every_100['process_wall_s']:.1f} s with one every 100" in text


def test_the_main_jobs_flat_agent_ends_its_stages_on_the_same_ways_as_before():
    same_stage_end_ways('dqn', 'quarter_updates', 'cell_moves')
    assert '`dqn`, `results/quarter_updates/stage_ends_dqn.json`, the same ways as with every ' \
        "step's updates" in ' '.join(README.split())


def test_the_flat_lifelong_quarter_updates_are_quoted_from_their_files():
    folder = REPO / 'results/quarter_updates/lifelong_flat'
    rows = lifelong_pair_rows(folder, 'dqn_main', [
        (seed, name) for seed in range(3)
        for name in ('cell_moves_lost', 'lifelong_quarter_updates')])
    assert table_after('<!-- lifelong flat quarter updates: '
                       'results/quarter_updates/lifelong_flat -->') == rows
    for seed in range(3):  # the main set's runs are its chains' stages
        for stage in LIFELONG_STAGES:
            chain = json.loads((REPO / 'results/lifelong/main_chain/dqn_main_cell_moves_lost/'
                                f'seed{seed}/{stage}.json').read_text())
            run = json.loads((folder / f'seed{seed}_cell_moves_lost_{stage}.json').read_text())
            assert run['steps_to_threshold'] == chain['steps_to_threshold']
    for seed, steps in ((1, 20_708), (2, 23_478)):  # the parents: the chains' 4.1.2
        chain = json.loads((REPO / 'results/lifelong/main_chain/dqn_main_cell_moves_lost/'
                            f'seed{seed}/4.1.2.json').read_text())
        assert chain['steps_to_threshold'] == steps
    text = ' '.join(README.split())
    assert "which reach the chains' 20,708 and 23,478" in text
    ratios = [number(fast[5]) / number(slow[5]) for slow, fast in zip(rows[::2], rows[1::2])]
    assert f'in {min(ratios):.2f}-{max(ratios):.2f}x the seconds' in text
    assert all(row[6] == '9/9' and row[7] == '5/5' for row in rows)
    more = max(number(b) - number(a) for slow, fast in zip(rows[::2], rows[1::2])
               for a, b in zip(slow[2:5], fast[2:5]))
    assert f"within {more:.0f} steps of the main set's" in text
    job = json.loads(HIERARCHY_QUARTER_JOB.read_text())['stages']
    cost = [1000 * job[stage]['dqn']['time_s'][0] / job[stage]['dqn']['steps'][0]
            for stage in LIFELONG_STAGES]
    joint = 1000 * job['4.1.3']['dqn']['time_s'][0] / job['4.1.3']['dqn']['steps'][0]
    assert f'({min(cost):.1f}-{max(cost):.1f} ms against {joint:.1f} in its 4.1.3' in text


def test_main_job_versions_table_is_the_commands_output():
    text = (REPO / 'docs/main_job.md').read_text(encoding='utf-8')
    marker = '<!-- job versions: hrl_job_versions results/main_job --markdown -->\n'
    table = text[text.index(marker) + len(marker):].split('\n\n')[0] + '\n'
    assert table == job_versions.markdown(job_versions.version_rows(REPO / 'results/main_job'))


def training_s(summary, agent) -> float:
    """An agent's training seconds to its thresholds over a job's stages."""
    return sum(by[agent]['time_s'][0] for by in summary['stages'].values())


def run_quote(path) -> str:
    """How the README quotes a job's run: its time, ratio, runner's time and summary link."""
    run = json.loads(path.read_text())['run_time']
    return f"took {run['since_launch_s']:.0f} s ({run['since_launch_s'] / 600:.2f}x; the " \
        f"runner {run['wall_s']:.0f} s; [its summary](results/main_job/{path.name}))"


def test_the_slow_hour_rerun_trained_alike_and_is_quoted_from_its_summary():
    path = REPO / 'results/main_job/slow_hour_2026-12-24T10-25_summary.json'
    latest = json.loads(SCHEDULE_JOB.read_text())
    slow = same_job_rerun(path, latest)
    text = ' '.join(README.split())
    assert run_quote(path) in text
    ratios = [training_s(slow, agent) / training_s(latest, agent) for agent in latest['metrics']]
    assert f'thresholds {min(ratios):.2f}-{max(ratios):.2f}x as long (the hierarchy ' \
        f"{training_s(slow, 'hrl'):.0f} s against {training_s(latest, 'hrl'):.0f} s" in text


# the main job's run of the table hierarchy's hot path, on a slow hour
TABLE_HOT_PATH_JOB = REPO / 'results/main_job/table_hot_path_2026-12-24T11-09_summary.json'


def test_the_table_hot_path_run_trained_as_the_version_before_and_is_quoted():
    same_job_rerun(TABLE_HOT_PATH_JOB, json.loads(SCHEDULE_JOB.read_text()))
    text = ' '.join(README.split())
    assert 'whose run on a slower hour ' + run_quote(TABLE_HOT_PATH_JOB) in text
    assert 'The version before those, with the same training, ' + run_quote(SCHEDULE_JOB) \
        in text


# the main job's quick run of the hierarchy's bit-exact step (the master's prior asked once)
PRIOR_ONCE_JOB = REPO / 'results/main_job/prior_once_2026-12-24T13-00_summary.json'


def test_the_prior_once_run_trained_as_the_version_before_and_is_quoted_against_it():
    before = json.loads(TABLE_HOT_PATH_JOB.read_text())
    now = same_job_rerun(PRIOR_ONCE_JOB, before)
    text = ' '.join(README.split())
    assert "That version's run on a quick hour " + run_quote(PRIOR_ONCE_JOB) in text
    ratios = {agent: training_s(now, agent) / training_s(before, agent)
              for agent in now['metrics']}
    assert f'took {min(ratios.values()):.2f}-{max(ratios.values()):.2f}x as long as there, ' \
        f"the flat agent's, whose training code did not change, {ratios['dqn']:.2f}x" in text


def test_the_second_run_of_the_prior_once_version_trained_alike_and_is_quoted():
    path = REPO / 'results/main_job/rerun_2026-12-24T15-36_summary.json'
    latest = json.loads(PRIOR_ONCE_JOB.read_text())
    slower = same_job_rerun(path, latest)
    text = ' '.join(README.split())
    assert 'A second run of it on a fresh clone, on a slower hour, ' + run_quote(path) in text
    ratios = [training_s(slower, agent) / training_s(latest, agent) for agent in latest['metrics']]
    assert f'thresholds {min(ratios):.2f}-{max(ratios):.2f}x as long as in the quick run (the ' \
        f"hierarchy {training_s(slower, 'hrl'):.0f} s against {training_s(latest, 'hrl'):.0f} s)" \
        in text


# the main job's run with the hierarchy's cap at 40,000, before the finishing pass's own cap
CAP_40K_JOB = REPO / 'results/main_job/cap_40k_2026-12-24T16-19_summary.json'


def test_the_cap_run_raised_the_hierarchys_cap_alone_and_trained_alike():
    before = json.loads(PRIOR_ONCE_JOB.read_text())
    now = json.loads(CAP_40K_JOB.read_text())
    caps = (now['profile']['max_steps'].pop('hrl'), before['profile']['max_steps'].pop('hrl'))
    assert caps == (40000, 25000)
    assert now['profile'] == before['profile'] and now['metrics'] == before['metrics']
    assert_trained_alike(now, before)
    text = ' '.join(README.split())
    assert "raises only the hierarchy's stage cap, from 25,000 steps to 40,000" in text
    ratios = [training_s(now, agent) / training_s(before, agent) for agent in now['metrics']]
    assert f'its thresholds took {min(ratios):.2f}-{max(ratios):.2f}x as long as in the ' \
        'quickest run of the same training' in text
    slowest = json.loads(TABLE_HOT_PATH_JOB.read_text())
    ratios = [training_s(slowest, agent) / training_s(before, agent)
              for agent in now['metrics']]
    assert f'to its thresholds took {min(ratios):.2f}-{max(ratios):.2f}x as long. ' in text


FINISH_SETTLING = REPO / 'results/finish_settling'


def finishing_rounds(run: str, stage: str) -> int:
    """The settling rounds of a hierarchy stage's finishing pass, from its progress lines."""
    path = FINISH_SETTLING / f'{run}_hrl_{stage}_progress.jsonl'
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    return next(line['settle_rounds'] for line in lines if line.get('finishing_pass'))


def test_the_settled_finish_run_trained_as_the_cap_version_and_is_quoted():
    now = json.loads((REPO / 'results/main_job/summary.json').read_text())
    before = json.loads(CAP_40K_JOB.read_text())
    sets = (now['profile']['hparams'].pop('hrl'), before['profile']['hparams'].pop('hrl'))
    assert sets == ('hrl_fast_settled_finish', 'hrl_fast_lifelong_quarter_updates')
    assert now['profile'] == before['profile']
    assert_trained_alike(now, before)
    assert dataclasses.replace(load_hparams(sets[1], 'hrl'), finish_settle_max_updates=5000) \
        == load_hparams(sets[0], 'hrl')
    for run, summary in (('main_job_now', now), ('main_job_before', before)):
        for stage in ('4.1.4', '4.1.6'):  # the progress lines are those of the summary's run
            result = json.loads((FINISH_SETTLING / f'{run}_hrl_{stage}_result.json').read_text())
            assert result['steps_to_threshold'] == summary['stages'][stage]['hrl']['steps'][0]
    rounds = [finishing_rounds('main_job_now', stage) for stage in ('4.1.4', '4.1.6')]
    assert [finishing_rounds('main_job_before', stage) for stage in ('4.1.4', '4.1.6')] == \
        [500, 500] and max(rounds) < 5000
    text = ' '.join(README.split())
    assert 'finishing passes of 4.1.4 and 4.1.6 ran {} and {} rounds, where the version before ' \
        'stopped both at 500'.format(*rounds) in text
    assert 'The version before it (`hrl_fast_lifelong_quarter_updates` with its 40,000-step ' \
        'cap) ' + run_quote(CAP_40K_JOB) in text


FINISH_RUNS = (("this machine's", 'main_job'), ('`ATEN_CPU_CAPABILITY=default`', 'aten_default'),
               ('`MKL_CBWR=COMPATIBLE`', 'mkl_cbwr_compatible'))


def test_the_finishing_pass_table_is_read_from_its_runs():
    def row(arithmetic, name, version, hparams):
        run = f'{name}_{version}'
        after = [json.loads((FINISH_SETTLING / f'{run}_hrl_{stage}_result.json').read_text())
                 for stage in ('4.1.4', '4.1.6')]
        assert {result['profile'] for result in after} == {'main'}
        soup = after[0]['evaluation']['make_soup']
        final = after[1]['evaluation'].values()
        ratios = [task['optimality_ratio'] for task in final]
        return [arithmetic, f'`{hparams}`', f"{finishing_rounds(run, '4.1.4'):,}",
                f"{soup['mean_length']:.0f} / {soup['optimal_length']:.0f}",
                f"{finishing_rounds(run, '4.1.6'):,}",
                f"{sum(task['accuracy'] == 100 for task in final)}/{len(ratios)}",
                f'{min(ratios):.2f}-{max(ratios):.2f}x']
    expected = [row(arithmetic, name, version, hparams) for arithmetic, name in FINISH_RUNS
                for version, hparams in (('before', 'hrl_fast_lifelong_quarter_updates'),
                                         ('now', 'hrl_fast_settled_finish'))]
    assert table_after('<!-- finish settling: results/finish_settling -->') == expected
    settled = expected[1::2]
    assert all(number(line[4]) < 5000 and number(line[2]) < 5000 for line in settled)
    text = ' '.join(README.split())
    first = sorted(number(line[2]) for line in settled)
    assert f'after {first[0]:.0f}-{first[-1]:,.0f} rounds in 4.1.4 and {settled[0][4]} in ' \
        "this machine's 4.1.6" in text

    def training(run):
        return json.loads((FINISH_SETTLING / f'{run}_hrl_4.1.4_result.json').read_text())[
            'train_s']
    assert "whose pass took {:,.0f} rounds, 4.1.4's training took {:.1f} s against {:.1f} s " \
        'before'.format(first[-1], training('aten_default_now'),
                        training('aten_default_before')) in text
    detours = json.loads((FINISH_SETTLING / 'mkl_cbwr_compatible_before_hrl_4.1.4_detours.json')
                         .read_text())
    soup = next(r for runs in detours['runs'].values() for r in runs if r['task'] == 'make_soup')
    assert (soup['length'], soup['known_length'], soup['waste']['move']) == (13, 11, 2)
    assert expected[2][3] == expected[4][3] == '13 / 11'  # before, under both settings
    assert 'on this machine {:.1f} s against {:.1f} s'.format(
        training('main_job_now'), training('main_job_before')) in text


def test_the_hierarchys_step_figures_are_its_side_by_side_stages():
    folder = REPO / 'results/hierarchy_speed'
    stages = ('4.1.2', '4.1.4', '4.1.5', '4.1.6')
    runs = {name: [json.loads((folder / name / f'hrl_{stage}_result.json').read_text())
                   for stage in stages] for name in ('now', 'before')}
    for now, before in zip(runs['now'], runs['before']):
        for name in ('steps_to_threshold', 'total_steps', 'episodes', 'evaluation', 'usage',
                     'retention', 'accuracy'):
            assert now[name] == before[name], (now['stage'], name)

    def total(name, field):
        return sum(result[field] for result in runs[name])
    wall = {name: total(name, 'stage_wall_s') for name in runs}
    train = {name: total(name, 'train_s') for name in runs}
    around = {name: wall[name] - train[name] for name in runs}
    first = {name: runs[name][0]['time_to_threshold_s'] for name in runs}
    text = ' '.join((REPO / 'docs/agents.md').read_text(encoding='utf-8').split())

    def pair(values) -> str:
        return f"{values['now']:.1f} s against {values['before']:.1f} s"
    assert f"the four stages took {pair(wall)} ({wall['now'] / wall['before']:.2f}x): " \
        f"{pair(train).replace(' s against', ' s of training against', 1)} " \
        f"({train['now'] / train['before']:.2f}x; 4.1.2 to its threshold {pair(first)}), and " \
        f"{around['now']:.1f} s around it (evaluation, usage figures, checkpoints) against " \
        f"{around['before']:.1f} s ({around['now'] / around['before']:.2f}x)" in text
    readme = ' '.join(README.split())
    assert f"that version's hierarchy took {wall['now'] / wall['before']:.2f}x the seconds of " \
        'the one before over its stages 4.1.2 and 4.1.4-4.1.6' in readme


def test_the_table_hierarchys_hot_path_figures_are_its_runs():
    folder = REPO / 'results/table_speed'
    now, before = (json.loads((folder / f'hrl_table_4.1.3_{name}.json').read_text())
                   for name in ('now', 'before'))
    for name in ('steps', 'steps_to_threshold', 'episodes', 'accuracy', 'success_rate_last_100'):
        assert now[name] == before[name]
    text = ' '.join((REPO / 'docs/agents.md').read_text(encoding='utf-8').split())
    assert f"met its threshold at {now['steps_to_threshold']:,} steps in both, in " \
        f"{now['time_to_threshold_s']:.1f} s of training against " \
        f"{before['time_to_threshold_s']:.1f} s " \
        f"({now['time_to_threshold_s'] / before['time_to_threshold_s']:.2f}x), with the same " \
        f"{now['episodes']:,} episodes" in text


def test_the_probes_make_pasta_tail_is_quoted_from_its_records():
    data = json.loads((REPO / 'results/exploration/cells_probe_seeds_3_7.json').read_text())
    text = ' '.join(README.split())
    assert f"`{data['command']}`" in text
    runs = {(r['task'], r['seed']): r for r in data['records'] if r['mode'] == 'cells'}
    seeds = (3, 4, 5, 6, 7)
    pasta = [runs['make_pasta', seed]['first_success_steps'] for seed in seeds]
    assert "make_pasta's first success at {:,}, {:,}, {:,}, {:,} and {:,} steps".format(
        *pasta) in text
    tea = sorted(runs['make_tea', seed]['first_success_steps'] for seed in seeds)
    assert f'(make_tea at {tea[0]:,}-{tea[-1]:,})' in text
    met = sum(runs['make_pasta', seed]['threshold_steps'] is not None for seed in seeds)
    assert met == 4 and "meets make_pasta's threshold within its 200,000 steps on four" in text
    earlier = json.loads((REPO / 'results/exploration/oracle_probe.json').read_text())
    first = [r['first_success_steps'] for r in earlier['records']
             if r['task'] == 'make_pasta' and r['mode'] == 'cells'] + pasta
    late = [seed for seed, steps in enumerate(first) if steps > 25000]
    assert late == [3, 5] and 'on two of the eight seeds 0-7 (3 and 5) its first' in text


def task_seed_records(name: str) -> dict:
    """A committed competence file's records by (task, seed)."""
    data = json.loads((REPO / f'results/competence/{name}.json').read_text())
    return {(r['task'], r['seed']): r for r in data['records']}


def test_the_main_hierarchy_set_alone_is_quoted_from_its_records():
    main = task_seed_records('main_hierarchy_alone')
    lost = task_seed_records('lost_goals_alone_hrl')
    assert {r['hparams'] for r in main.values()} == {'hrl_fast_lifelong_quarter_updates'}
    pasta = [main['make_pasta', seed] for seed in (0, 2)]
    omelette = main['make_omelette', 0]
    misses = [main['make_pasta', 1], main['make_omelette', 1], main['make_omelette', 2]]
    assert all(r['threshold_steps'] is None and r['steps'] == 50000 and
               not any(rate for _, rate in r['success_curve']) for r in misses)
    text = ' '.join((REPO / 'docs/lab_notes.md').read_text(encoding='utf-8').split())
    assert 'make_pasta meets the threshold on seeds 0 and 2 ({:,} and {:,} steps; greedy ' \
        '100% from {:,} and {:,}, {:.2f}x and {:.2f}x the optimum there), make_omelette on ' \
        'seed 0 alone ({:,}; greedy 100% from {:,}, at the optimum)'.format(
            *(r['threshold_steps'] for r in pasta), *(r['greedy_steps'] for r in pasta),
            *(r['greedy_length_ratio'] for r in pasta), omelette['threshold_steps'],
            omelette['greedy_steps']) in text
    assert omelette['greedy_length_ratio'] == 1.0
    assert lost['make_pasta', 1]['threshold_steps'] is None
    assert f"(none in {lost['make_pasta', 1]['steps']:,} with `hrl_fast_lost_goals`)" in text
    assert 'which the lost-goal set met at {:,} and {:,}'.format(
        lost['make_omelette', 1]['threshold_steps'],
        lost['make_omelette', 2]['threshold_steps']) in text


def test_the_lost_grace_sentences_are_quoted_from_their_records():
    grace = task_seed_records('lost_grace_alone_hrl')
    lost = task_seed_records('lost_goals_alone_hrl')
    assert {r['hparams'] for r in grace.values()} == {'hrl_fast_lost_grace'}
    text = ' '.join((REPO / 'docs/lab_notes.md').read_text(encoding='utf-8').split())
    pasta = [grace['make_pasta', seed]['threshold_steps'] for seed in (1, 0, 2)]
    assert 'seed 1, which every hierarchy set before missed, at {:,} steps, and seeds 0 and 2 ' \
        'at {:,} and {:,}, step for step as with `hrl_fast_lost_goals`'.format(*pasta) in text
    assert [lost['make_pasta', seed]['threshold_steps'] for seed in (0, 2)] == pasta[1:]
    assert lost['make_pasta', 1]['threshold_steps'] is None
    omelette = [(grace['make_omelette', seed], lost['make_omelette', seed]) for seed in range(3)]
    assert omelette[1][0]['threshold_steps'] is None
    assert '{:,} steps on seed 0 ({:,} without the grace), {:,} on seed 2 ({:,}) and none in ' \
        '{:,} on seed 1 ({:,})'.format(
            omelette[0][0]['threshold_steps'], omelette[0][1]['threshold_steps'],
            omelette[2][0]['threshold_steps'], omelette[2][1]['threshold_steps'],
            omelette[1][0]['steps'], omelette[1][1]['threshold_steps']) in text
    met = sum(r['threshold_steps'] is not None for r in grace.values())
    assert met == sum(r['threshold_steps'] is not None for r in lost.values()) == 5
    assert 'on five (seed, task) pairs of six, as with the lost goals alone' in text
    joint = json.loads((REPO / 'results/lost_goals/hrl_4.1.2_seed0_lost_grace.json').read_text())
    alone = json.loads((REPO / 'results/lost_goals/hrl_make_pasta_seed1_lost_grace.json')
                       .read_text())
    before = json.loads((REPO / 'results/lost_goals/chain_seed0/hrl_4.1.2.json').read_text())
    assert joint['tasks'] == ['make_tea', 'make_pasta'] and alone['tasks'] == ['make_pasta']
    assert before['steps_to_threshold'] is None
    assert f"meets the threshold at {joint['steps_to_threshold']:,} steps, where the lost " \
        f"goals alone found no make_pasta in {before['total_steps']:,}" in text
    assert f"met it at {alone['steps_to_threshold']:,} steps, as in the three-seed run" in text
    assert alone['steps_to_threshold'] == pasta[0]


def test_the_float_arithmetic_stage_table_is_quoted_from_its_results():
    folder = REPO / 'results/float_arithmetic'
    runs = {"this machine's": REPO / 'results/hierarchy_speed/now/hrl_4.1.2_result.json',
            '`ATEN_CPU_CAPABILITY=default`': folder / 'hrl_4.1.2_cap25k_aten_default/result.json',
            '`MKL_CBWR=COMPATIBLE`': folder / 'hrl_4.1.2_cap25k_mkl_cbwr_compatible/result.json'}
    rows = table_after('<!-- float arithmetic 4.1.2: results/float_arithmetic -->')
    assert [row[0] for row in rows] == list(runs)
    for (_, threshold, steps, accuracy), path in zip(rows, runs.values()):
        result = json.loads(path.read_text())
        assert (result['stage'], result['profile']) == ('4.1.2', 'main')
        assert threshold == ('-' if result['steps_to_threshold'] is None
                             else f"{result['steps_to_threshold']:,}")
        assert steps == f"{result['total_steps']:,}"
        assert accuracy == f"{result['accuracy']:.0f}%"
    last = json.loads((folder / 'hrl_4.1.2_cap25k_mkl_cbwr_compatible/progress.jsonl')
                      .read_text().splitlines()[-1])
    rate = last['success_rate']['make_pasta']  # over its (fewer than 100) episodes so far
    episodes = next(n for n in range(1, 101) if abs(rate * n - round(rate * n)) < 1e-9)
    text = ' '.join((REPO / 'docs/lab_notes.md').read_text(encoding='utf-8').split())
    assert f'{round(rate * episodes)} of its {episodes} make_pasta episodes solved' in text
    assert last['steps'] == result['total_steps'] and not last['threshold_reached']


FLOAT_JOBS = {name: REPO / f'results/float_arithmetic/main_job_{name}_summary.json'
              for name in ('aten_default', 'mkl_cbwr_compatible')}


def test_the_float_arithmetic_jobs_are_quoted_from_their_summaries():
    here = json.loads(CAP_40K_JOB.read_text())  # the version they ran
    jobs = [here] + [json.loads(path.read_text()) for path in FLOAT_JOBS.values()]
    for job in jobs[1:]:
        assert job['profile'] == here['profile'] and job['run_time']['complete']
        for stage, by in job['stages'].items():  # the tables do no torch arithmetic
            for agent in ('hrl_table', 'dqn_table'):
                assert by[agent]['steps'] == here['stages'][stage][agent]['steps']

    def cell(found):
        return f"{found['steps'][0]:,.0f}" if found['steps'] else '-'
    rows = table_after('<!-- float arithmetic jobs: results/float_arithmetic -->')
    assert rows == [[stage] + [cell(job['stages'][stage][agent]) for agent in ('hrl', 'dqn')
                               for job in jobs] for stage in here['stages']]
    met = [sum(found['reached'] for by in job['stages'].values() for found in by.values())
           for job in jobs[1:]]
    assert met == [23, 24]
    assert f'the job met {max(met)} and {min(met)} of its 24 stages' in ' '.join(README.split())
    text = ' '.join((REPO / 'docs/lab_notes.md').read_text(encoding='utf-8').split())
    missed = json.loads((REPO / 'results/float_arithmetic/'
                         'main_job_aten_default_hrl_4.1.3_result.json').read_text())
    assert missed['steps_to_threshold'] is None and missed['evaluation']['make_omelette'][
        'accuracy'] == 0
    assert f"finds no make_omelette in {missed['total_steps']:,} steps (greedy accuracy " \
        f"{missed['accuracy']:.0f}% at the end" in text
    for job in jobs[1:]:
        for agent in ('hrl', 'dqn'):
            final = job['metrics'][agent]['evaluation_matrix']['4.1.6']
            assert len(final) == 5 and all(values == [100.0] for values in final.values())
            kept = job['stages']['4.1.6'][agent]['retention'][0]
            assert kept[0] == kept[1]
        soup = job['metrics']['hrl']['optimality_ratio']['make_soup'][0]
        assert f'{soup:.2f}x the optimum under both' in text and soup > 1.1
    ratios = []  # how far the neural stages' steps moved, where both runs met them
    for job in jobs[1:]:
        for stage, by in here['stages'].items():
            for agent in ('hrl', 'dqn'):
                there = job['stages'][stage][agent]['steps']
                if there:
                    steps = (there[0], by[agent]['steps'][0])
                    ratios.append(max(steps) / min(steps))
    assert f'by up to {max(ratios):.2f}x either way where both met' in text

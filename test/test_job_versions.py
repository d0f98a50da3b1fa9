"""hrl_job_versions: one row per committed job summary, in the order the runs finished."""

import json

import pytest

from hrl_agent.lab import job_versions


def write_summary(folder, name, finished, agents, since_launch=None, reached=1):
    """A summary as the experiment runner writes it: two stages, one seed, the given agents."""
    hparams = {'hrl': 'hrl_fast', 'dqn': 'dqn_main', 'hrl_table': 'hrl_table'}
    run_time = {'finished': finished, 'wall_s': 100.4}
    if since_launch is not None:
        run_time['since_launch_s'] = since_launch
    stages = {stage: {agent: {'reached': reached, 'seeds': 1} for agent in agents}
              for stage in ('4.1.1', '4.1.2')}
    last_stage = {'make_tea': [100.0], 'make_pasta': [50.0]}
    metrics = {agent: {'evaluation_matrix': {'4.1.2': last_stage}} for agent in agents}
    summary = {'profile': {'agents': agents, 'stages': ['4.1.1', '4.1.2'],
                           'hparams': {agent: hparams[agent] for agent in agents},
                           'max_steps': dict.fromkeys(agents, 2.5e4)},
               'run_time': run_time, 'stages': stages, 'metrics': metrics}
    (folder / name).write_text(json.dumps(summary))


def test_rows_follow_the_finish_times_and_quote_each_summary(tmp_path):
    write_summary(tmp_path, 'summary.json', '2026-12-24 09:00:00', ['hrl', 'dqn'], 563.2)
    write_summary(tmp_path, 'old_summary.json', '2026-12-21 13:52:42', ['hrl_table', 'hrl'],
                  reached=0)
    (tmp_path / 'report.md').write_text('not a summary')
    old, new = job_versions.version_rows(tmp_path)
    assert old == {'finished': '2026-12-21 13:52:42', 'summary': 'old_summary.json',
                   'hierarchy set, cap': '`hrl_fast`, 25,000', 'flat set, cap': '-',
                   'thresholds met': '0/4', 'hierarchy at 100% greedy at the end': '1/2',
                   'flat at 100% greedy at the end': '-', 'from launch': '-',
                   'runner': '100 s'}
    assert new['flat set, cap'] == '`dqn_main`, 25,000'
    assert new['thresholds met'] == '4/4'
    assert new['from launch'] == '563 s (0.94x)'


def test_markdown_has_a_header_a_rule_and_a_line_per_row(tmp_path):
    write_summary(tmp_path, 'summary.json', '2026-12-24 09:00:00', ['hrl', 'dqn'], 600)
    lines = job_versions.markdown(job_versions.version_rows(tmp_path)).splitlines()
    assert len(lines) == 3
    assert lines[0].count('|') == lines[1].count('|') == lines[2].count('|') == \
        len(job_versions.COLUMNS) + 1
    assert '| 600 s (1.00x) | 100 s |' in lines[2]


def test_cli_prints_json_or_markdown(tmp_path, capsys):
    write_summary(tmp_path, 'summary.json', '2026-12-24 09:00:00', ['hrl'], 300)
    assert job_versions.main([str(tmp_path)]) == 0
    assert json.loads(capsys.readouterr().out)[0]['summary'] == 'summary.json'
    assert job_versions.main([str(tmp_path), '--markdown']) == 0
    assert capsys.readouterr().out.startswith('| finished | summary |')


@pytest.mark.parametrize('make, message', [
    ('missing', 'is not a folder'), ('empty', 'holds no *summary.json')])
def test_cli_refuses_a_folder_without_summaries(tmp_path, capsys, make, message):
    folder = tmp_path / 'runs'
    if make == 'empty':
        folder.mkdir()
    with pytest.raises(SystemExit) as exit_info:
        job_versions.main([str(folder)])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_update_replaces_the_table_after_the_marker_and_keeps_the_rest(tmp_path, capsys):
    write_summary(tmp_path, 'summary.json', '2026-12-24 09:00:00', ['hrl', 'dqn'], 600)
    page = tmp_path / 'versions.md'
    page.write_text('# Versions\n\n<!-- job versions: hrl_job_versions runs -->\n| old |\n'
                    '|---|\n| row |\n\nThe text after.\n')
    assert job_versions.main([str(tmp_path), '--update', str(page)]) == 0
    table = job_versions.markdown(job_versions.version_rows(tmp_path))
    assert page.read_text() == ('# Versions\n\n<!-- job versions: hrl_job_versions runs -->\n'
                                + table + '\nThe text after.\n')
    assert '1 rows written' in capsys.readouterr().out
    assert job_versions.main([str(tmp_path), '--update', str(page)]) == 0  # idempotent
    assert page.read_text().count('| finished |') == 1


def test_update_refuses_a_page_without_the_marker(tmp_path, capsys):
    write_summary(tmp_path, 'summary.json', '2026-12-24 09:00:00', ['hrl'], 300)
    page = tmp_path / 'plain.md'
    page.write_text('no table here\n')
    with pytest.raises(SystemExit) as exit_info:
        job_versions.main([str(tmp_path), '--update', str(page)])
    assert exit_info.value.code == 2 and 'no line starting' in capsys.readouterr().err
    assert page.read_text() == 'no table here\n'


def test_update_puts_the_table_under_a_marker_on_the_pages_last_line(tmp_path):
    write_summary(tmp_path, 'summary.json', '2026-12-24 09:00:00', ['hrl'], 300)
    page = tmp_path / 'versions.md'
    page.write_text('# Versions\n<!-- job versions: hrl_job_versions runs -->')  # no newline
    assert job_versions.main([str(tmp_path), '--update', str(page)]) == 0
    table = job_versions.markdown(job_versions.version_rows(tmp_path))
    wanted = '# Versions\n<!-- job versions: hrl_job_versions runs -->\n' + table
    assert page.read_text() == wanted
    assert job_versions.main([str(tmp_path), '--update', str(page)]) == 0  # idempotent
    assert page.read_text() == wanted

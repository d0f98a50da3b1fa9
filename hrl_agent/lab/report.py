"""The report of an experiment run: tables 4.1-4.6, figures 4.1-4.8, continual-learning metrics.

``write_report(run_dir)`` reads every stage folder of a run (``result.json`` of the finished
stages, ``progress.jsonl`` of all, finished or not) and writes ``<run_dir>/report/``:
``report.md``, ``summary.json``, ``tables.csv`` and the PNG figures. Only measured values
appear; a stage that never reached the threshold shows ``-`` for Time and Steps, as the
thesis does, and a stage still running is drawn and labelled partial.
"""

import argparse
import csv
import datetime
import json
import os
import pathlib
import platform
import sys

import numpy as np
import yaml

from hrl_agent.lab.stages import AGENT_LABELS, AGENTS, chore_stages, CURRICULUM, proposed_tasks, \
    read_progress, read_result, RUN_TIME_FILE, seen_tasks, STAGES, to_plain, USAGE_FIGURES
from kitchen_sim.paths import config_dir

TABLE_OF_STAGE = {'4.1.1': '4.1', '4.1.2': '4.2', '4.1.3': '4.3', '4.1.4': '4.4',
                  '4.1.5': '4.5', '4.1.6': '4.6'}
LIFELONG_CHAIN = ('4.1.2', '4.1.4', '4.1.5', '4.1.6')


# --- reading a run ---------------------------------------------------------------------------
def run_stages(profile: dict | None) -> tuple:
    """The curriculum, then the chore stages of a run's ``profile.json`` (if it has any)."""
    if not profile or not profile.get('chores'):
        return CURRICULUM
    return CURRICULUM + chore_stages(profile['stages'][-1], profile['chores'])


def collect(run_dir, stages=CURRICULUM) -> dict:
    """Every stage folder of a run: {(agent, seed, stage): {'result', 'progress'}}."""
    run_dir = pathlib.Path(run_dir)
    found = {}
    for agent in AGENTS:
        for seed_dir in sorted((run_dir / agent).glob('seed*')):
            seed = int(seed_dir.name[4:])
            for stage in stages:
                folder = seed_dir / stage.name
                if not folder.is_dir():
                    continue
                found[(agent, seed, stage.name)] = {
                    'result': read_result(folder), 'progress': read_progress(folder)}
    return found


def load_reference(path=None) -> dict:
    """The thesis's tables 4.1-4.6 (``config/experiments/thesis_reference.yaml``)."""
    path = pathlib.Path(path or config_dir() / 'experiments' / 'thesis_reference.yaml')
    with open(path, encoding='utf-8') as stream:
        return yaml.safe_load(stream)['tables']


# --- formatting ------------------------------------------------------------------------------
def _hms(seconds) -> str:
    seconds = int(round(seconds))
    return f'{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}'


def _sci(value) -> str:
    if value == 0:
        return '0'
    exponent = int(np.floor(np.log10(abs(value))))
    return f'{value / 10 ** exponent:.2f}e{exponent}'


def _mean_std(values, fmt, spread_fmt=None) -> str:
    if not values:
        return '-'
    if len(values) == 1:
        return fmt(values[0])
    return f'{fmt(float(np.mean(values)))} ± {(spread_fmt or fmt)(float(np.std(values)))}'


def _thesis_cells(reference) -> list:
    if reference is None:
        return ['', '', '', '']
    time_min, steps = reference['time_min'], reference['steps']
    time = '-' if time_min is None else \
        f'{int(time_min[0]) // 60}:{int(time_min[0]) % 60:02d} ± ' \
        f'{int(time_min[1]) // 60}:{int(time_min[1]) % 60:02d}'
    steps_text = '-' if steps is None else f'{_sci(float(steps[0]))} ± {_sci(float(steps[1]))}'
    retention = reference.get('retention')
    return [time, steps_text, f'{float(reference["accuracy"]):.0f}%',
            '-' if retention is None else f'{retention[0]}/{retention[1]}']


def stage_row(results: list) -> dict:
    """Measured Time, Steps, Accuracy, Retention of one (agent, stage) over its seeds."""
    reached = [r for r in results if r['reached_threshold']]
    times = [float(r['time_to_threshold_s']) for r in reached]
    steps = [float(r['steps_to_threshold']) for r in reached]
    accuracy = [float(r['accuracy']) for r in results]
    retention = [r['retention'] for r in results if r.get('retention')]
    return {
        'seeds': len(results), 'reached': len(reached),
        'time_s': times, 'steps': steps, 'accuracy': accuracy,
        'retention': retention,
        'cells': [
            _mean_std(times, _hms), _mean_std(steps, _sci),
            _mean_std(accuracy, lambda v: f'{v:.0f}%'),
            _retention_cell(retention),
            f'{len(reached)}/{len(results)}'],
    }


def chore_lines(stages, found, agents, summary) -> list:
    """The table of the chore stages (new tasks from the profile's task files), if any ran."""
    rows = []
    for stage in stages:
        if stage.known is None:
            continue
        for agent in agents:
            results = [run['result'] for (a, _, st), run in sorted(found.items())
                       if a == agent and st == stage.name and run['result']]
            if results:
                row = stage_row(results)
                summary['stages'].setdefault(stage.name, {})[agent] = {
                    k: v for k, v in row.items() if k != 'cells'}
                rows.append([stage.new_task, stage.parent, AGENT_LABELS[agent]] + row['cells'])
    if not rows:
        return []
    return ['## New chores from task files', '',
            'Each chore is learnt on top of the stage before it (the HRL with algorithm 3, '
            'the DQN on every task so far). Accuracy: greedy successes on the chore; '
            'Retention: the tasks known before it, at or above the threshold.', ''] + _table(
        ['Chore', 'after', 'Agent', 'Time', 'Steps', 'Accuracy', 'Retention', 'reached'],
        rows) + ['']


def _retention_cell(retention) -> str:
    if not retention:
        return '-'
    kept = [r[0] for r in retention]
    if len(set(kept)) == 1:
        return f'{kept[0]}/{retention[0][1]}'
    return f'{np.mean(kept):.1f} ± {np.std(kept):.1f} of {retention[0][1]}'


# --- figures ---------------------------------------------------------------------------------
def _episode_rewards(progress: list) -> list:
    rewards = []
    for record in progress:
        value = record.get('episode_rewards')
        if isinstance(value, list):
            rewards.extend(float(v) for v in value)
        elif value is not None:
            rewards.append(float(value))
    return rewards


def trailing_mean(values, window=100) -> np.ndarray:
    """Mean of the last ``window`` values at each index (fewer at the start)."""
    sums = np.cumsum(np.concatenate([[0.0], values]))
    ends = np.arange(1, len(values) + 1)
    starts = np.maximum(0, ends - window)
    return (sums[ends] - sums[starts]) / (ends - starts)


def plot_curves(stage, runs: dict, path) -> bool:
    """Figures 4.1-4.6: cumulative reward and reward per episode, one column per agent."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    agents = [agent for agent in AGENTS if any(key[0] == agent for key in runs)]
    if not agents:
        return False
    figure, axes = plt.subplots(2, len(agents), figsize=(max(7, 6 * len(agents)), 7),
                                squeeze=False)
    for column, agent in enumerate(agents):
        top, bottom = axes[0][column], axes[1][column]
        for (run_agent, seed), run in sorted(runs.items()):
            if run_agent != agent:
                continue
            rewards = np.array(_episode_rewards(run['progress']))
            if rewards.size == 0:
                continue
            label = f'seed {seed}' + ('' if run['result'] else ' (partial)')
            style = '-' if run['result'] else '--'
            line, = top.plot(np.cumsum(rewards), style, label=label)
            bottom.plot(rewards, style, alpha=0.25, color=line.get_color())
            bottom.plot(trailing_mean(rewards), style, label=label, color=line.get_color())
        title = AGENT_LABELS[agent]
        top.set_title(f'{title}: cumulative reward')
        bottom.set_title(f'{title}: reward per episode (faint) and mean of the last 100')
        for axis in (top, bottom):
            axis.set_xlabel('episode')
            if axis.lines:
                axis.legend(fontsize=8)
        top.set_ylabel('cumulative reward')
        bottom.set_ylabel('reward')
    partial = any(run['result'] is None for run in runs.values())
    figure.suptitle(f'{stage.name} {stage.title}: {" + ".join(proposed_tasks(stage))}'
                    + ('\npartial: training not finished' if partial else ''), fontsize=11)
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)
    return True


def plot_usage(figure_name, usages: dict, path) -> bool:
    """Figures 4.7/4.8: fraction of greedy episodes using each sub-policy per timestep."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    if not usages:
        return False
    figure, axes = plt.subplots(1, len(usages), figsize=(6 * len(usages), 3.6), squeeze=False)
    for axis, (seed, usage) in zip(axes[0], sorted(usages.items())):
        fraction = np.array(usage['fraction'])
        for k in range(fraction.shape[1]):
            axis.plot(fraction[:, k], label=f'φ_{k}')
        axis.set_title(f'seed {seed}: {usage["task"]}, solved {usage["solved"]}/'
                       f'{usage["episodes"]}', fontsize=9)
        axis.set_xlabel('timestep')
        axis.set_ylabel('fraction of episodes')
        axis.set_ylim(-0.02, 1.02)
        axis.legend(fontsize=8)
    master = 'master re-trained from scratch' if next(iter(usages.values()))[
        'retrained_master'] else 'master as trained'
    figure.suptitle(f'Figure {figure_name}: sub-policy selection ({master})')
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)
    return True


def plot_evaluation_matrix(title, matrix: dict, path) -> bool:
    """The evaluation matrix as a heat map: stages down, tasks across, mean greedy accuracy."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    if not matrix:
        return False
    stages = sorted(matrix)
    tasks = sorted({t for row in matrix.values() for t in row})
    values = np.full((len(stages), len(tasks)), np.nan)
    for i, stage in enumerate(stages):
        for j, task in enumerate(tasks):
            if task in matrix[stage]:
                values[i, j] = np.mean(matrix[stage][task])
    figure, axis = plt.subplots(figsize=(1.3 * len(tasks) + 2, 0.5 * len(stages) + 1.6))
    image = axis.imshow(values, vmin=0, vmax=100, cmap='viridis', aspect='auto')
    for (i, j), value in np.ndenumerate(values):
        if not np.isnan(value):
            axis.text(j, i, f'{value:.0f}', ha='center', va='center',
                      color='black' if value > 60 else 'white', fontsize=8)
    axis.set_xticks(range(len(tasks)), tasks, rotation=30, ha='right', fontsize=8)
    axis.set_yticks(range(len(stages)), [f'after {s}' for s in stages], fontsize=8)
    figure.colorbar(image, ax=axis, label='greedy accuracy %')
    axis.set_title(f'{title}: greedy accuracy after each stage', fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)
    return True


# --- continual-learning metrics -------------------------------------------------------------
def evaluation_matrix(found, agent) -> dict:
    """{stage: {task: [accuracy per seed]}} for the finished stages of ``agent``."""
    matrix = {}
    for (run_agent, _, stage), run in sorted(found.items()):
        if run_agent != agent or run['result'] is None:
            continue
        for task, values in run['result']['evaluation'].items():
            matrix.setdefault(stage, {}).setdefault(task, []).append(float(values['accuracy']))
    return matrix


def forgetting(found, agent) -> dict:
    """Per task of the lifelong chain: accuracy after its own stage minus after the last one.

    Per seed, the last stage is the last finished stage of 4.1.2 -> 4.1.4 -> 4.1.5 -> 4.1.6.
    """
    out = {}
    seeds = sorted({seed for (a, seed, _) in found if a == agent})
    for seed in seeds:
        done = [s for s in LIFELONG_CHAIN
                if (agent, seed, s) in found and found[(agent, seed, s)]['result']]
        if len(done) < 2 or done != list(LIFELONG_CHAIN[:len(done)]):
            continue
        last = found[(agent, seed, done[-1])]['result']['evaluation']
        for stage in done[:-1]:
            own = found[(agent, seed, stage)]['result']
            learnt = own['proposed_tasks']
            for task in learnt:
                entry = out.setdefault(task, {'learnt_in': stage, 'values': [],
                                              'final_stage': []})
                entry['values'].append(float(own['evaluation'][task]['accuracy'])
                                       - float(last[task]['accuracy']))
                entry['final_stage'].append(done[-1])
    return out


def forward_transfer(found, agent) -> dict | None:
    """make_pancakes: steps to threshold in 4.1.6 (after four tasks) over 4.1.1 (alone)."""
    alone = [found[k]['result'] for k in found
             if k[0] == agent and k[2] == '4.1.1' and found[k]['result']]
    later = [found[k]['result'] for k in found
             if k[0] == agent and k[2] == '4.1.6' and found[k]['result']]
    if not alone or not later:
        return None
    alone_steps = [r['steps_to_threshold'] for r in alone if r['reached_threshold']]
    later_steps = [r['steps_to_threshold'] for r in later if r['reached_threshold']]
    return {'task': 'make_pancakes', 'alone_steps': alone_steps, 'after_steps': later_steps,
            'alone_runs': len(alone), 'after_runs': len(later),
            'ratio': (float(np.mean(later_steps)) / float(np.mean(alone_steps))
                      if alone_steps and later_steps else None)}


def optimality(found, agent) -> dict:
    """{task: [ratio per seed]}: greedy length over optimal plan length, at its own stage."""
    out = {}
    for (run_agent, _, _), run in sorted(found.items()):
        if run_agent != agent or run['result'] is None:
            continue
        for task in run['result']['proposed_tasks']:
            ratio = run['result']['evaluation'][task].get('optimality_ratio')
            if ratio is not None:
                out.setdefault(task, []).append(float(ratio))
    return out


def throughput_lines(found, reference) -> list:
    """Training speed per (stage, agent): our steps per training second next to the thesis's."""
    rows = []
    for stage in CURRICULUM:
        for agent in AGENTS:
            runs = [run for (a, _, st), run in sorted(found.items())
                    if a == agent and st == stage.name and run['progress']]
            if not runs:
                continue
            rates = [run['progress'][-1]['steps'] / run['progress'][-1]['elapsed_s']
                     for run in runs if run['progress'][-1].get('elapsed_s')]
            ref = reference.get(stage.name, {}).get(agent) or {}
            thesis = (f'{float(ref["steps"][0]) / (60 * float(ref["time_min"][0])):.0f}'
                      if ref.get('steps') and ref.get('time_min') else '-')
            rows.append([stage.name, AGENT_LABELS[agent],
                         _mean_std(rates, lambda v: f'{v:.0f}'), thesis])
    if not rows:
        return []
    intro = ("Environment steps per second of training (all the stage's steps so far over its "
             "training time); the thesis's is its mean Steps over its mean Time (V100 GPU).")
    return ['## Training speed', '', intro, ''] \
        + _table(['Stage', 'Agent', 'steps/s', 'thesis steps/s'], rows) + ['']


# --- the report ------------------------------------------------------------------------------
def _table(header, rows) -> list:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(cell) for cell in row) + ' |' for row in rows]
    return lines


def _run_state(found) -> dict:
    state = {}
    for (agent, seed, stage), run in found.items():
        if run['result']:
            state[(agent, seed, stage)] = 'finished'
        elif run['progress']:
            last = run['progress'][-1]
            state[(agent, seed, stage)] = f'partial (step {last.get("steps", 0)}, ' \
                                          f'{_hms(last["elapsed_s"])} of training)'
        else:
            state[(agent, seed, stage)] = 'started, no progress yet'
    return state


def write_report(run_dir, reference_path=None, note=None, out=None) -> pathlib.Path:
    """Write ``report.md``, its figures and data (default in ``<run_dir>/report``).

    :param run_dir: the run folder.
    :param reference_path: the thesis's tables (default ``thesis_reference.yaml``).
    :param note: a paragraph put under the title.
    :param out: the folder to write to.
    :returns: the path of ``report.md``.
    """
    run_dir = pathlib.Path(run_dir)
    out = pathlib.Path(out) if out is not None else run_dir / 'report'
    out.mkdir(parents=True, exist_ok=True)
    reference = load_reference(reference_path)
    profile = None
    if (run_dir / 'profile.json').is_file():
        with open(run_dir / 'profile.json', encoding='utf-8') as stream:
            profile = json.load(stream)
    stages = run_stages(profile)
    found = collect(run_dir, stages)
    state = _run_state(found)
    summary = {'run_dir': str(run_dir), 'profile': profile, 'stages': {}, 'metrics': {}}
    # the profile's agents (without a profile the thesis's two), a 'not run' row for one
    # that has nothing yet, and any other that ran
    wanted = profile['agents'] if profile else ('hrl', 'dqn')
    agents = [agent for agent in AGENTS if agent in wanted
              or any(key[0] == agent for key in found)]
    lines = [f'# Experiment report: {profile["name"] if profile else run_dir.name}', '',
             f'Generated {datetime.datetime.now().strftime("%Y-%m-%d %H:%M")} on '
             f'{platform.node() or "unknown host"} ({platform.machine()}, '
             f'{os.cpu_count()} cores, {platform.python_implementation()} '
             f'{platform.python_version()}).', '']
    if note:
        lines += [note, '']
    if profile:
        stop = f'{profile["stop_at_threshold"]}'
        if profile.get('stop_at_greedy'):
            stop += ', once greedy episodes solve its tasks too'
        if profile.get('end_cycle_at_threshold'):
            stop += "; a hierarchy's cycle ends at the episode meeting it"
        lines += [f'Profile `{profile["name"]}`: agents {", ".join(profile["agents"])}; seeds '
                  f'{", ".join(map(str, profile["seeds"]))}; stages '
                  f'{", ".join(profile["stages"])}; threshold {profile["threshold"]} of the '
                  f'last 100 episodes; stop at threshold: {stop}; '
                  f'evaluation {profile["eval_episodes"]} greedy episodes per task; layout '
                  f'{profile.get("layout") or "of each hyperparameter set"}.', '']
    if (run_dir / RUN_TIME_FILE).is_file():
        run_time = json.loads((run_dir / RUN_TIME_FILE).read_text(encoding='utf-8'))
        summary['run_time'] = run_time
        lines += [f'The last invocation of the runner took {run_time["wall_s"]:.0f} s wall for '
                  f'its stages (training and evaluation; {run_time["workers"]} '
                  f'{run_time["backend"]} workers on {run_time["cores"]} cores'
                  f'{", resumed" if run_time["resumed"] else ""}'
                  f'{"" if run_time["complete"] else ", not complete"})'
                  + (f'; {run_time["since_launch_s"]:.0f} s from the start of the job script '
                     'to the end of the stages, its bootstrap included'
                     if 'since_launch_s' in run_time else '') + '.', '']
    lines += ['## What ran', '']
    grouped = {}
    for (agent, seed, stage), text in sorted(state.items()):
        grouped.setdefault((stage, agent), []).append(f'seed {seed}: {text}')
    rows = [[stage, AGENT_LABELS[agent], '; '.join(texts)]
            for (stage, agent), texts in sorted(grouped.items())]
    lines += _table(['Stage', 'Agent', 'Seeds'], rows) if rows else ['Nothing ran.']
    lines += ['', 'Stages not listed were not run. Time is wall-clock time to the threshold '
              '(ours h:mm:ss, thesis hh:mm on V100 GPUs); Steps are environment steps to the '
              'threshold; both are "-" when no seed reached it, and "reached" counts the seeds '
              'that did (the mean ± std is over those). Accuracy: greedy successes out of '
              "the evaluation episodes on the stage's own task(s); Retention: old tasks with "
              'greedy accuracy at or above the threshold.', '']
    csv_rows = []
    for stage in CURRICULUM:
        runs = {(a, s): run for (a, s, st), run in found.items() if st == stage.name}
        table = TABLE_OF_STAGE[stage.name]
        lines += [f'## Table {table}: {stage.name} {stage.title}', '',
                  f'Trained on {" + ".join(stage.tasks) if not stage.lifelong else stage.new_task}'
                  + (f' after {stage.parent} (old tasks: '
                     f'{", ".join(seen_tasks(STAGES[stage.parent]))})' if stage.parent else '')
                  + '.', '']
        rows = []
        for agent in agents:
            results = [run['result'] for (a, _), run in sorted(runs.items())
                       if a == agent and run['result']]
            ref = _thesis_cells(reference.get(stage.name, {}).get(agent))
            if results:
                row = stage_row(results)
                summary['stages'].setdefault(stage.name, {})[agent] = {
                    k: v for k, v in row.items() if k != 'cells'}
                rows.append([AGENT_LABELS[agent]] + row['cells'] + ref)
                csv_rows.append([stage.name, agent] + row['cells'] + ref)
            else:
                partial = [s for (a, s), run in runs.items() if a == agent]
                text = 'partial' if partial else 'not run'
                rows.append([AGENT_LABELS[agent]] + [text] * 4 + ['0/0'] + ref)
                csv_rows.append([stage.name, agent] + [text] * 4 + ['0/0'] + ref)
        lines += _table(['Agent', 'Time', 'Steps', 'Accuracy', 'Retention', 'reached',
                         'thesis Time', 'thesis Steps', 'thesis Accuracy',
                         'thesis Retention'], rows)
        unreached = [f'{AGENT_LABELS[a]} seed {s}' for (a, s), run in sorted(runs.items())
                     if run['result'] and not run['result']['reached_threshold']]
        if unreached:
            lines += ['', f'Did not reach the threshold within the budget: '
                      f'{", ".join(unreached)}.']
        for (agent, seed), run in sorted(runs.items()):
            if run['result'] is None and run['progress']:
                last = run['progress'][-1]
                rates = ', '.join(f'{task} {100 * rate:.0f}%'
                                  for task, rate in (last.get('success_rate') or {}).items())
                lines += ['', f'Partial (training not finished): {AGENT_LABELS[agent]} seed '
                          f'{seed} at step {last.get("steps", 0)}, episode '
                          f'{last.get("episodes", 0)}, after {_hms(last["elapsed_s"])} of '
                          f'training; success over the last 100 training episodes: {rates}.']
        figure_index = table.replace('4.', '4.', 1)
        png = f'fig{figure_index}_{stage.name}_curves.png'
        if runs and plot_curves(stage, runs, out / png):
            lines += ['', f'Figure {figure_index} (training curves): ![{png}]({png})']
        lines.append('')
    lines += chore_lines(stages, found, agents, summary)
    lines += ['## Figures 4.7 and 4.8: sub-policy selection', '']
    usage_found = False
    for figure_name, stage_name, task, retrained in USAGE_FIGURES:
        measured = {s: run['result']['usage'][figure_name] for (a, s, st), run in found.items()
                    if a == 'hrl' and st == stage_name and run['result']
                    and figure_name in run['result'].get('usage', {})}
        usages = {s: u for s, u in measured.items() if 'fraction' in u}
        no_master = sorted(s for s, u in measured.items() if u.get('no_master'))
        master = 'master re-trained from scratch' if retrained else 'master as trained'
        png = f'fig{figure_name}_usage.png'
        if plot_usage(figure_name, usages, out / png):
            usage_found = True
            lines += [f'Figure {figure_name}: model after {stage_name}, task {task}, {master}: '
                      f'![{png}]({png})', '']
        elif not measured:
            lines += [f'Figure {figure_name}: not measured (HRL stage {stage_name} not '
                      f'finished).', '']
        if no_master:
            lines += [f'Figure {figure_name}: no master for {task} (never sampled for a cycle) '
                      f'in seed(s) {", ".join(map(str, no_master))}.', '']
    if usage_found:
        lines += ['Each curve is the fraction of the greedy episodes that chose sub-policy '
                  'φ_k at that timestep.', '']
    lines += throughput_lines(found, reference)
    lines += ['## Continual learning', '']
    for agent in agents:
        matrix = evaluation_matrix(found, agent)
        untrained = {(st, t) for (a, _, st), run in found.items() if a == agent and run['result']
                     for t, e in run['result']['evaluation'].items() if e.get('no_master')}
        fwd = forward_transfer(found, agent)
        forget = forgetting(found, agent)
        ratios = optimality(found, agent)
        summary['metrics'][agent] = {'evaluation_matrix': matrix, 'forgetting': forget,
                                     'forward_transfer': fwd, 'optimality_ratio': ratios}
        if not matrix:
            lines += [f'{AGENT_LABELS[agent]}: no finished stage.', '']
            continue
        tasks = sorted({t for row in matrix.values() for t in row})
        lines += [f'### {AGENT_LABELS[agent]}: greedy accuracy after each stage', '']
        lines += _table(['after stage'] + tasks, [
            [stage] + [_mean_std(matrix[stage][t], lambda v: f'{v:.0f}%')
                       + ('*' if (stage, t) in untrained else '')
                       if t in matrix[stage] else '' for t in tasks]
            for stage in sorted(matrix)])
        if untrained:
            lines += ['', '\\* in some seed the task had no master (never sampled for a '
                      'cycle); it counts as 0%.']
        png = f'evaluation_{agent}.png'
        if plot_evaluation_matrix(AGENT_LABELS[agent], matrix, out / png):
            lines += ['', f'![{png}]({png})']
        lines.append('')
        if forget:
            lines += ["Forgetting (accuracy at the end of the task's own stage minus at the "
                      'end of the chain 4.1.2 → 4.1.4 → 4.1.5 → 4.1.6, percentage points):', '']
            lines += _table(['task', 'learnt in', 'chain ends at', 'forgetting'], [
                [t, e['learnt_in'], ', '.join(sorted(set(e['final_stage']))),
                 _mean_std(e['values'], lambda v: f'{v:+.0f}', lambda v: f'{v:.0f}')]
                for t, e in sorted(forget.items())])
            lines.append('')
        else:
            lines += ['Forgetting: not measured (needs 4.1.2 and at least 4.1.4 finished).', '']
        if fwd is None:
            lines += ['Forward transfer: not measured (needs 4.1.1 and 4.1.6 finished).', '']
        elif fwd['ratio'] is None:
            lines += [f'Forward transfer on make_pancakes: not measurable, the threshold was '
                      f'reached in {len(fwd["alone_steps"])}/{fwd["alone_runs"]} runs alone '
                      f'(4.1.1) and {len(fwd["after_steps"])}/{fwd["after_runs"]} after four '
                      f'tasks (4.1.6).', '']
        else:
            verdict = 'the earlier tasks helped' if fwd['ratio'] < 1 else \
                'no help from the earlier tasks'
            lines += [f'Forward transfer on make_pancakes: steps to threshold in 4.1.6 over '
                      f'4.1.1 = {fwd["ratio"]:.2f} ({verdict}).', '']
        if ratios:
            lines += ['Planner-optimality ratio (mean greedy episode length / optimal plan '
                      'length; 1 is optimal; failed episodes count at their full length):', '']
            lines += _table(['task', 'ratio'], [[t, _mean_std(v, lambda x: f'{x:.2f}')]
                                                for t, v in sorted(ratios.items())])
            lines.append('')
    with open(out / 'report.md', 'w', encoding='utf-8') as stream:
        stream.write('\n'.join(lines) + '\n')
    with open(out / 'summary.json', 'w', encoding='utf-8') as stream:
        json.dump(to_plain(summary), stream, indent=1, sort_keys=True)
    with open(out / 'tables.csv', 'w', encoding='utf-8', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['stage', 'agent', 'time', 'steps', 'accuracy', 'retention', 'reached',
                         'thesis_time', 'thesis_steps', 'thesis_accuracy', 'thesis_retention'])
        writer.writerows(csv_rows)
    return out / 'report.md'


def main(argv=None) -> int:
    """``python -m hrl_agent.lab.report RUN_DIR``: (re)write the report of a run folder."""
    parser = argparse.ArgumentParser(description='Write the report of an experiment run.')
    parser.add_argument('run_dir', help='the run folder given to hrl_experiments --out')
    parser.add_argument('--note', help="a paragraph added under the report's title")
    parser.add_argument('--out', help='folder to write the report to (default RUN_DIR/report)')
    args = parser.parse_args(argv)
    if not pathlib.Path(args.run_dir).is_dir():
        print(f'report: {args.run_dir} is not a folder', file=sys.stderr)
        return 2
    print(write_report(args.run_dir, note=args.note, out=args.out))
    return 0


if __name__ == '__main__':
    sys.exit(main())

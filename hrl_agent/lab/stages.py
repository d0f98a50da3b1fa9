"""The chapter-4 curriculum and the files a stage leaves in its run folder.

Stages 4.1.1-4.1.6 and figures 4.7-4.8 as data; the result marker and progress records of a
stage, read by the runner and the report.
"""

import dataclasses
import json
import math
import os
import pathlib

import numpy as np

AGENTS = ('hrl', 'dqn', 'hrl_table', 'dqn_table')
AGENT_LABELS = {'hrl': 'HRL', 'dqn': 'Q-learning', 'hrl_table': 'HRL (tables)',
                'dqn_table': 'Q-learning (tables)'}
RESULT_FILE = 'result.json'
PROGRESS_FILE = 'progress.jsonl'
RUN_TIME_FILE = 'run_time.json'  # in the run folder: the last invocation's wall time


@dataclasses.dataclass(frozen=True)
class Stage:
    """One experiment of section 4.1."""

    name: str
    title: str
    tasks: tuple            # tasks trained from scratch (4.1.1-4.1.3)
    new_task: str = None    # the new task (4.1.4-4.1.6)
    parent: str = None      # the stage whose model this one starts from
    known: tuple = None     # a chore stage: the tasks its parent's model knows

    @property
    def lifelong(self) -> bool:
        """Whether the stage learns a new task on top of a previous stage."""
        return self.new_task is not None


CURRICULUM = (
    Stage('4.1.1', 'Learning one task', ('make_pancakes',)),
    Stage('4.1.2', 'Learning two tasks simultaneously', ('make_tea', 'make_pasta')),
    Stage('4.1.3', 'Learning three tasks simultaneously',
          ('make_tea', 'make_pasta', 'make_omelette')),
    Stage('4.1.4', 'Learning a new task (similar task)', (), 'make_soup', '4.1.2'),
    Stage('4.1.5', 'Learning a new task (dissimilar task)', (), 'clean_stove', '4.1.4'),
    Stage('4.1.6', 'Learning additional new task (similar task)', (), 'make_pancakes',
          '4.1.5'),
)
STAGES = {stage.name: stage for stage in CURRICULUM}

# Figures 4.7 and 4.8: (figure, stage whose model is tested, task, master re-trained).
USAGE_FIGURES = (
    ('4.7a', '4.1.2', 'make_tea', False),
    ('4.7b', '4.1.4', 'make_soup', False),
    ('4.8a', '4.1.5', 'clean_stove', False),
    ('4.8b', '4.1.5', 'clean_stove', True),
)


CHORE_STAGE_PREFIX = 'new.'


def chore_stages(parent: str, chores) -> tuple:
    """One lifelong stage per new chore, each after the one before, the first after ``parent``.

    A chore is a task of the profile's task files; its stage ``new.<task>`` learns it on top
    of everything the chain knows (algorithm 3 for the HRL, all tasks for the DQN).
    """
    stages, known = [], seen_tasks(STAGES[parent])
    for task in chores:
        stages.append(Stage(f'{CHORE_STAGE_PREFIX}{task}', 'Learning a new chore from a task '
                            'file', (), task, parent, known))
        parent, known = stages[-1].name, known + (task,)
    return tuple(stages)


def old_tasks(stage: Stage) -> tuple:
    """Tasks the stage's starting model already knows."""
    if stage.known is not None:
        return stage.known
    if stage.parent is None:
        return ()
    return seen_tasks(STAGES[stage.parent])


def seen_tasks(stage: Stage) -> tuple:
    """Every task the model knows at the end of the stage."""
    return old_tasks(stage) + (stage.tasks if not stage.lifelong else (stage.new_task,))


def proposed_tasks(stage: Stage) -> tuple:
    """The tasks whose 75-of-100 threshold defines the stage's Time and Steps."""
    return (stage.new_task,) if stage.lifelong else stage.tasks


def with_parents(names) -> list:
    """The named stages plus the stages they start from, in curriculum order."""
    wanted = set()
    for name in names:
        if name not in STAGES:
            raise ValueError(f'unknown stage {name!r}; stages are {", ".join(STAGES)}')
        while name is not None:
            wanted.add(name)
            name = STAGES[name].parent
    return [stage.name for stage in CURRICULUM if stage.name in wanted]


class StageError(RuntimeError):
    """A stage cannot run: its starting checkpoint is missing or corrupt."""


def stage_dir(out, agent: str, seed: int, stage: str) -> pathlib.Path:
    """The folder of one stage of one (agent, seed) chain."""
    return pathlib.Path(out) / agent / f'seed{seed}' / stage


def read_result(folder) -> dict | None:
    """The stage-done marker's result, or None while the stage is unfinished."""
    path = pathlib.Path(folder) / RESULT_FILE
    if not path.is_file():
        return None
    try:
        with open(path, encoding='utf-8') as stream:
            return json.load(stream)
    except (OSError, json.JSONDecodeError) as error:
        raise StageError(f'{path}: unreadable stage result ({error}); delete it to rerun '
                         f'the stage') from error


def read_progress(folder) -> list:
    """The progress records of a stage (one per cycle or episode)."""
    path = pathlib.Path(folder) / PROGRESS_FILE
    if not path.is_file():
        return []
    records = []
    with open(path, encoding='utf-8') as stream:
        for line in stream:
            line = line.strip()
            if line:
                try:
                    records.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # a line cut by a kill: what follows it was never written whole
    return records


def to_plain(value):
    """A JSON-ready copy of ``value`` (numpy scalars and arrays, tuples, paths)."""
    if isinstance(value, dict):
        return {str(key): to_plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist())
    if isinstance(value, np.generic):
        return to_plain(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, pathlib.PurePath):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def write_json(path, data):
    """Write ``data`` (made JSON-ready by ``to_plain``) to ``path`` atomically.

    A reader sees the old file or the new one, never half of one.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + '.tmp')
    with open(tmp, 'w', encoding='utf-8') as stream:
        json.dump(to_plain(data), stream, indent=1, sort_keys=True)
    os.replace(tmp, path)


def load_run(path) -> tuple:
    """(greedy policy, world, env settings) of a trained run folder or checkpoint file.

    The world is the run's: its ``hparams.yaml`` names the layout and the task files.
    """
    import yaml

    from hrl_agent.learn.policy import load_policy
    from kitchen_sim.world import World
    path = pathlib.Path(path)
    folder = path if path.is_dir() else path.parent
    policy = load_policy(path)
    env = yaml.safe_load((folder / 'hparams.yaml').read_text(encoding='utf-8'))['env']
    return policy, World.load(env['layout'], extra_tasks=env.get('extra_tasks') or None), env


def policy_tasks(policy, world, names=None) -> list:
    """The ``Task`` objects of ``names``, or of every task the policy has a master for."""
    by_id = {v: k for k, v in policy.task_registry.items()}
    return [world.recipes.task(t) for t in (names or [by_id[t] for t in policy.task_ids])]

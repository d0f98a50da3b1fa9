"""What two runs of the experiment runner are compared by: their files without timings."""

import json
import pathlib

from hrl_agent.lab import ray_backend
from hrl_agent.lab import stages as curriculum

TIME_FIELDS = {'train_s', 'stage_wall_s', 'time_to_threshold_s', 'finished', 'elapsed_s'}


def deterministic(record: dict) -> dict:
    """A result or progress record without its wall-clock fields."""
    return {key: value for key, value in record.items() if key not in TIME_FIELDS}


def run_files(out: pathlib.Path) -> dict:
    """{relative path: deterministic content} of the results and progress of a run folder."""
    files = {}
    for path in sorted(out.rglob('*')):
        name = str(path.relative_to(out))
        if path.name == curriculum.RESULT_FILE:
            files[name] = deterministic(json.loads(path.read_text(encoding='utf-8')))
        elif path.name == curriculum.PROGRESS_FILE:
            files[name] = [deterministic(record) for record in curriculum.read_progress(
                path.parent)]
        elif path.is_file() and path.name != ray_backend.GRID_FILE and path.suffix != '.tmp':
            files[name] = None  # the same files (checkpoints hold timings); a kill may leave
            # the temporary file of an unfinished checkpoint behind
    return files

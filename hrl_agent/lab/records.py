"""The JSON file a lab command writes: the command line that made it, then its records."""

import json
import pathlib
import sys


def write_runs(out, program: str, argv, runs: dict):
    """Write ``{'command': ..., 'runs': runs}`` to ``out`` (its folder made as needed).

    ``argv``: the arguments as given, or None for ``sys.argv[1:]``.
    """
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({'command': program + ' ' + ' '.join(argv or sys.argv[1:]),
                               'runs': runs}, indent=1) + '\n', encoding='utf-8')

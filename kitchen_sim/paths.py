"""Where the configuration files live, from a source checkout or an installed package."""

import os
import pathlib
import sys

PACKAGE_DIR = pathlib.Path(__file__).resolve().parent


def config_dir() -> pathlib.Path:
    """Return the folder holding layouts, recipes and hyperparameter sets.

    Looked up in order: ``$KITCHEN_SIM_CONFIG``; ``config/`` beside the package (a source
    checkout); ``share/kitchen_sim/config`` of the install prefix (``colcon build`` or
    ``pip install .``).
    """
    override = os.environ.get('KITCHEN_SIM_CONFIG')
    if override:
        return pathlib.Path(override)
    candidates = [PACKAGE_DIR.parent / 'config']
    # colcon: <prefix>/lib/pythonX.Y/site-packages/kitchen_sim
    candidates += [p / 'share' / 'kitchen_sim' / 'config' for p in PACKAGE_DIR.parents[:4]]
    candidates.append(pathlib.Path(sys.prefix) / 'share' / 'kitchen_sim' / 'config')
    for candidate in candidates:
        if (candidate / 'recipes.yaml').is_file():
            return candidate
    raise FileNotFoundError(
        'kitchen_sim configuration not found; looked in: '
        + ', '.join(str(c) for c in candidates) + ' (set KITCHEN_SIM_CONFIG)')


def resolve_config_file(name_or_path, subdir: str = '') -> pathlib.Path:
    """Map a bare name (``compact_kitchen``) or a path to an existing YAML file."""
    path = pathlib.Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') or path.is_file():
        if not path.is_file():
            raise ValueError(f'config file not found: {path}')
        return path
    folder = config_dir() / subdir
    candidate = folder / f'{name_or_path}.yaml'
    if not candidate.is_file():
        known = sorted(p.stem for p in folder.glob('*.yaml'))
        raise ValueError(f'unknown {subdir or "config"} {name_or_path!r}; known: {known}')
    return candidate

"""Style checks of ROS 2 Jazzy (ament_flake8 with its plugins) over the whole package."""

import pathlib

from ament_flake8.main import main_with_errors
import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent
CONFIG = REPO / 'config' / 'lint' / 'flake8.ini'
SOURCES = ['kitchen_sim', 'hrl_agent', 'test', 'launch', 'setup.py']


@pytest.mark.linter
@pytest.mark.timeout(300)
def test_flake8():
    paths = [str(REPO / p) for p in SOURCES if (REPO / p).exists()]
    rc, errors = main_with_errors(argv=['--config', str(CONFIG)] + paths)
    assert rc == 0, f'found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)

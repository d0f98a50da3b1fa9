"""The pinned requirements: the core set scripts/main installs, inside the full set."""

import pathlib
import re
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
# top-level modules of what the full set adds on top of the core (ROS 2, tests, lint, logs)
OUTSIDE_CORE = ('rclpy', 'rcl_interfaces', 'std_msgs', 'geometry_msgs', 'std_srvs',
                'nav_msgs', 'visualization_msgs', 'sensor_msgs', 'launch', 'launch_ros',
                'ament_index_python', 'colcon_core', 'pytest', 'tensorboard', 'flake8')


def pins(path: pathlib.Path) -> tuple:
    """(name -> version pinned in the file itself, files it includes with ``-r``)."""
    found, included = {}, []
    for line in path.read_text(encoding='utf-8').splitlines():
        line = line.split('#')[0].strip()
        if line.startswith('-r '):
            included.append(line[3:].strip())
        elif line:
            name, version = re.fullmatch(r'([A-Za-z0-9_.\-]+)(?:\[[\w,]+\])?==(\S+)',
                                         line).groups()
            found[name.lower()] = version
    return found, included


def test_the_full_set_is_the_core_set_and_more_each_package_pinned_once():
    core, core_includes = pins(REPO / 'requirements-core.txt')
    full, full_includes = pins(REPO / 'requirements.txt')
    assert core_includes == [] and full_includes == ['requirements-core.txt']
    assert not set(core) & set(full)
    assert core['torch'] == '2.13.0'
    assert {'numpy', 'gymnasium', 'pyyaml', 'matplotlib'} <= set(core)
    assert {'ros-jazzy-rclpy', 'pytest', 'flake8'} <= set(full)


def test_the_main_job_bootstraps_the_core_and_the_tests_the_full_set():
    main = (REPO / 'scripts/main').read_text(encoding='utf-8')
    tests = (REPO / 'scripts/run-tests').read_text(encoding='utf-8')
    assert re.search(r'^bash "\$repo/scripts/bootstrap.sh" core\b', main, re.M)
    assert re.search(r'^bash scripts/bootstrap.sh$', tests, re.M)


def test_the_bootstrap_refuses_an_unknown_set():
    done = subprocess.run(['bash', str(REPO / 'scripts/bootstrap.sh'), 'everything'],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "unknown set 'everything'" in done.stderr


def test_the_main_jobs_modules_import_without_what_the_core_leaves_out():
    code = ('import sys\n'
            'for name in %r: sys.modules[name] = None\n'
            'import kitchen_sim, hrl_agent.learn.trainers, hrl_agent.lab.experiments\n'
            'import hrl_agent.lab.report, matplotlib.pyplot, yaml, tqdm\n' % (OUTSIDE_CORE,))
    subprocess.run([sys.executable, '-c', code], cwd=REPO, check=True)

"""The package's layers, read from its own imports: who may import whom, and no circles.

Rooms: the world (``kitchen_sim``), its ROS side (``kitchen_sim.ros``), the learners
(``hrl_agent.learn``), the agent's nodes (``hrl_agent.ros``) and the lab (``hrl_agent.lab``).
Every ``import`` statement counts, also those inside functions.
"""

import ast
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ('kitchen_sim', 'hrl_agent')
ROS_ROOTS = ('rclpy', 'rcl_interfaces', 'std_msgs', 'geometry_msgs', 'std_srvs', 'launch',
             'launch_ros')
ROS_ROOMS = ('kitchen_sim.ros', 'hrl_agent.ros')


def module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def project_modules() -> dict:
    """{module name: file} for every module of both packages."""
    return {module_name(path): path for package in PACKAGES
            for path in sorted((REPO / package).rglob('*.py'))}


def imports_of(path: pathlib.Path, modules) -> set:
    """Every module ``path`` imports: project modules resolved, others by their full name."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            for alias in node.names:
                child = f'{node.module}.{alias.name}'
                found.add(child if child in modules else node.module)
    return found


def in_room(module: str, room: str) -> bool:
    return module == room or module.startswith(room + '.')


@pytest.fixture(scope='module')
def graph():
    modules = project_modules()
    return {name: imports_of(path, modules) for name, path in modules.items()}


def test_the_world_never_imports_the_agents(graph):
    wrong = {(m, i) for m, found in graph.items() if in_room(m, 'kitchen_sim')
             for i in found if in_room(i, 'hrl_agent')}
    assert not wrong


def test_the_world_core_does_not_import_its_ros_side(graph):
    wrong = {(m, i) for m, found in graph.items()
             if in_room(m, 'kitchen_sim') and not in_room(m, 'kitchen_sim.ros')
             for i in found if in_room(i, 'kitchen_sim.ros')}
    assert not wrong


def test_rclpy_only_in_the_ros_rooms(graph):
    wrong = {(m, i) for m, found in graph.items()
             if not any(in_room(m, room) for room in ROS_ROOMS)
             for i in found if i.split('.')[0] in ROS_ROOTS}
    assert not wrong


@pytest.mark.parametrize('room, forbidden', [
    ('hrl_agent.learn', ('hrl_agent.ros', 'hrl_agent.lab')),
    ('hrl_agent.lab', ('hrl_agent.ros',)),
])
def test_rooms_import_only_downwards(graph, room, forbidden):
    wrong = {(m, i) for m, found in graph.items() if in_room(m, room)
             for i in found if any(in_room(i, f) for f in forbidden)}
    assert not wrong


def test_no_import_cycles(graph):
    edges = {m: {i for i in found if i in graph and i != m} for m, found in graph.items()}
    state, stack, cycles = {}, [], []

    def visit(module):
        state[module] = 'open'
        stack.append(module)
        for target in sorted(edges[module]):
            if state.get(target) == 'open':
                cycles.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target)
        stack.pop()
        state[module] = 'done'

    for module in sorted(edges):
        if module not in state:
            visit(module)
    assert not cycles


def test_the_checker_sees_lazy_imports(tmp_path):
    """The rules above are not vacuous: imports inside functions are read too."""
    path = tmp_path / 'probe.py'
    path.write_text('def f():\n    from hrl_agent.learn import trainer\n    import rclpy\n')
    assert imports_of(path, project_modules()) == {'hrl_agent.learn.trainer', 'rclpy'}


def test_the_ros_free_core_imports_with_rclpy_blocked():
    code = ('import sys\n'
            'for name in %r: sys.modules[name] = None\n'
            'import kitchen_sim, kitchen_sim.ros.lockstep, hrl_agent.ros.graph_core\n'
            'import hrl_agent.learn.trainers, hrl_agent.learn.policy\n'
            'import hrl_agent.lab.train, hrl_agent.lab.experiments, hrl_agent.lab.report\n'
            'import hrl_agent.lab.bench\n' % (ROS_ROOTS,))
    subprocess.run([sys.executable, '-c', code], cwd=REPO, check=True)

"""Fast DDS shared memory left by SIGKILLed processes is removed when a node starts."""

import fcntl
import os
import signal
import time

import pytest

from kitchen_sim.ros import protocol


def make_files(folder, name, port=False, age_s=60.0):
    paths = [folder / name, folder / f'{name}_el']
    if port:
        paths.append(folder / f'sem.{name}_mutex')
    for path in paths:
        path.write_bytes(b'')
        os.utime(path, (time.time() - age_s,) * 2)
    return paths


def held(lock) -> bool:
    """Whether a live process holds this lock file."""
    try:
        with open(lock, 'ab') as stream:
            fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    return False


def test_only_files_of_dead_owners_are_removed(tmp_path):
    dead = make_files(tmp_path, 'fastrtps_0123456789abcdef')
    dead_port = make_files(tmp_path, 'fastrtps_port7413', port=True)
    alive = make_files(tmp_path, 'fastrtps_port7415', port=True)
    young = make_files(tmp_path, 'fastrtps_fedcba9876543210', age_s=0.0)
    other = tmp_path / 'unrelated_el'
    other.write_bytes(b'')
    with open(alive[1], 'ab') as held:  # a live owner holds its lock file
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        removed = protocol.remove_dead_shared_memory(tmp_path)
    assert sorted(removed) == sorted(p.name for p in dead + dead_port)
    assert all(p.exists() for p in alive + young + [other])
    assert not any(p.exists() for p in dead + dead_port)


def test_a_missing_folder_is_no_error(tmp_path):
    assert protocol.remove_dead_shared_memory(tmp_path / 'none') == []


@pytest.mark.timeout(60)
def test_a_started_node_removes_what_a_killed_one_left(tmp_path):
    from test_graph_processes import DOMAIN, Graph, installed_env
    graph = Graph(installed_env(DOMAIN))
    try:
        before = set(protocol.SHARED_MEMORY_DIR.iterdir())
        graph.start('sim', 'sim_node', {'auto_reset': False})
        assert graph.call('/kitchen/sim_node/status').success
        graph.processes['sim'].send_signal(signal.SIGKILL)
        graph.processes['sim'].wait(10)
        left = [path for path in set(protocol.SHARED_MEMORY_DIR.iterdir()) - before
                if path.name.startswith('fastrtps_') and path.name[-3:] in ('_el', '_sl')
                and not held(path)]  # a held lock is another live process's
        assert left, 'a SIGKILLed sim_node left no shared memory'
        for path in left:  # as if killed a while ago (younger files are left alone)
            os.utime(path, (time.time() - 60,) * 2)
        graph.start('sim', 'sim_node', {'auto_reset': False})
        assert graph.call('/kitchen/sim_node/status').success
        # gone, or a port the new node opened again under the same name (then it holds it)
        assert not [p for p in left if p.exists() and not held(p)]
        assert any(not p.exists() for p in left)
    finally:
        graph.close()

"""The installed executables, started as a user would, run the graph across processes.

Needs ``install/`` from ``colcon build`` (``scripts/run-tests`` builds it first); the child
processes get the environment of ``. install/setup.bash`` with ``AMENT_PREFIX_PATH`` set to
the venv first, discover each other on loopback, and are stopped with SIGINT.
"""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import Pose2D
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from ros_helpers import domain_id, Inbox, plain_rollout, smoke_checkpoint
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from hrl_agent.learn.policy import load_policy
from hrl_agent.ros.rollout_graph import RolloutDriver, ros_args
from kitchen_sim.ros import protocol as ri

pytestmark = pytest.mark.timeout(120)

REPO = pathlib.Path(__file__).resolve().parents[1]
BIN = REPO / 'install' / 'kitchen_sim' / 'lib' / 'kitchen_sim'
DOMAIN = domain_id(61)
STEPS = 150


@pytest.fixture(scope='module')
def user_env():
    """The environment after ``export AMENT_PREFIX_PATH=$VIRTUAL_ENV; . install/setup.bash``."""
    return installed_env(DOMAIN)


def installed_env(domain):
    """The users' environment for the installed executables, on ROS domain ``domain``."""
    if not (BIN / 'sim_node').exists():
        pytest.skip('install/ is missing: run colcon build (scripts/run-tests does) first')
    venv = str(pathlib.Path(sys.executable).parents[1])
    script = (f'export AMENT_PREFIX_PATH={venv} VIRTUAL_ENV={venv}; '
              f'. {REPO}/install/setup.bash; env -0')
    raw = subprocess.run(['bash', '-c', script], check=True, capture_output=True).stdout
    env = dict(item.split('=', 1) for item in raw.decode().split('\0') if '=' in item)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return env


class Graph:
    """Child processes of installed executables plus a client node in this process."""

    def __init__(self, env):
        self.env = env
        self.processes = {}
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.driver = RolloutDriver(context=self.context)
        self.executor.add_node(self.driver)

    def start(self, name, executable, params):
        self.processes[name] = subprocess.Popen(
            [str(BIN / executable)] + ros_args(params, log_level='error'), env=self.env)

    def spin_until(self, predicate, timeout=20.0):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def call(self, service, timeout=20.0, attempts=3):
        """Call a Trigger service, repeating a call whose answer is lost or late.

        A service that has just started may be discovered before its reply path to this
        client is; Fast DDS then logs "failed to send response (timeout)" and the answer
        never comes. An answer may also be late: ``~/train`` builds its trainer (torch
        imports included) before it answers, seconds on a loaded machine. Every call made
        stays awaited, and a success from any of them is the answer: a repeated ``~/train``
        is refused as already running by the job the first call started.
        """
        client = self.driver.create_client(Trigger, service)
        assert self.spin_until(client.service_is_ready, timeout), service
        futures = []
        for _ in range(attempts):
            futures.append(client.call_async(Trigger.Request()))
            if self.spin_until(lambda: any(f.done() for f in futures), timeout / attempts):
                self.spin_until(lambda: all(f.done() for f in futures), 0.5)
                answers = [f.result() for f in futures if f.done()]
                return next((a for a in answers if a.success), answers[0])
        raise AssertionError(f'{service}: no answer to {attempts} calls in {timeout} s')

    def interrupt(self, timeout=15.0):
        """SIGINT every child (Ctrl-C); their exit codes by name."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        codes = {}
        for name, process in self.processes.items():
            try:
                codes[name] = process.wait(timeout)
            except subprocess.TimeoutExpired:
                process.kill()
                codes[name] = 'hung'
        return codes

    def close(self):
        self.interrupt()
        self.executor.shutdown(timeout_sec=5.0)
        self.driver.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def graph(user_env, tmp_path_factory):
    checkpoint = smoke_checkpoint(tmp_path_factory)
    graph = Graph(user_env)
    graph.checkpoint = checkpoint
    graph.start('sim', 'sim_node', {'task': 'make_tea', 'auto_reset': False,
                                    'max_episode_steps': STEPS})
    graph.start('master', 'master_node', {'checkpoint': checkpoint})
    graph.start('executor', 'subpolicy_node', {'checkpoint': checkpoint})
    assert graph.spin_until(lambda: graph.driver.ready(1), 30.0), 'graph not discovered'
    yield graph
    graph.close()


def run_episode(graph, timeout=30.0):
    episode = json.loads(graph.call('/kitchen/sim_node/reset').message)['episode']
    assert graph.spin_until(lambda: episode in graph.driver.ends, timeout)
    return graph.driver.ends[episode]


def test_rollout_across_processes_and_user_commands(graph, tmp_path):
    policy = load_policy(graph.checkpoint)
    reference = plain_rollout(policy, 'make_tea', 2, max_episode_steps=STEPS)
    ends = [run_episode(graph) for _ in range(2)]
    assert [e['actions'] for e in ends] == [r['actions'] for r in reference]
    assert [e['return'] for e in ends] == [r['return'] for r in reference]

    # ros2 node list / topic list
    names = {f'{ns}/{n}' for n, ns in graph.driver.get_node_names_and_namespaces()}
    assert {'/kitchen/sim_node', '/kitchen/master_node', '/kitchen/subpolicy_node'} <= names
    # ros2 param set /kitchen/sim_node task make_soup  (and a refused value)
    params = AsyncParameterClient(graph.driver, '/kitchen/sim_node')
    assert graph.spin_until(params.services_are_ready)
    for value, ok in (('make_soup', True), ('make_cake', False), (3, False)):
        future = params.set_parameters([Parameter('task', value=value)])
        assert graph.spin_until(future.done)
        result = future.result().results[0]
        assert result.successful == ok, (value, result.reason)
    status = json.loads(graph.call('/kitchen/sim_node/status').message)
    assert status['next_task'] == 'make_soup' and status['task'] == 'make_tea'
    # the checkpoint knows make_tea only: back to it, then watch an episode
    future = params.set_parameters([Parameter('task', value='make_tea')])
    assert graph.spin_until(future.done) and future.result().results[0].successful
    # ros2 topic echo /kitchen/pose and /kitchen/reward, ros2 service call .../status
    poses = Inbox(graph.driver, Pose2D, ri.POSE_TOPIC, ri.WATCH_QOS)
    rewards = Inbox(graph.driver, Float64MultiArray, ri.REWARD_TOPIC, ri.WATCH_QOS)
    assert graph.spin_until(lambda: graph.driver.count_publishers('/kitchen/pose') >= 1)
    time.sleep(0.5)
    end = run_episode(graph)
    assert graph.spin_until(lambda: len(rewards.messages) == end['steps'], 5.0)
    assert [m.data[1] for m in rewards.messages] == list(range(1, end['steps'] + 1))
    assert [m.data[2] for m in rewards.messages] == reference[0]['rewards']
    assert (poses.messages[-1].x, poses.messages[-1].y) == tuple(end['final_observation'][:2])
    status = json.loads(graph.call('/kitchen/sim_node/status').message)
    assert status['episode'] == 3 and not status['pending']
    # the trainer executable answers a wrong-state command and its status
    graph.start('trainer', 'trainer_node', {'out_dir': str(tmp_path)})
    stop = graph.call('/kitchen/trainer_node/stop')
    assert not stop.success and 'nothing to stop' in stop.message
    assert json.loads(graph.call('/kitchen/trainer_node/status').message)['state'] == 'idle'
    assert graph.interrupt() == {'sim': 0, 'master': 0, 'executor': 0, 'trainer': 0}


@pytest.mark.parametrize('victim', ['master', 'executor'])
def test_killed_peer_process_restarted_resumes(graph, victim):
    rewards = Inbox(graph.driver, Float64MultiArray, ri.REWARD_TOPIC, ri.WATCH_QOS)
    assert graph.spin_until(lambda: graph.driver.count_publishers('/kitchen/reward') >= 1)
    time.sleep(0.5)
    episode = json.loads(graph.call('/kitchen/sim_node/reset').message)['episode']
    assert graph.spin_until(lambda: len(rewards.messages) >= 20)
    process = graph.processes[victim]
    process.kill()
    process.wait(10)
    graph.spin_until(lambda: False, 0.5)
    stalled = len(rewards.messages)
    assert stalled < STEPS, 'episode ended before the peer died'
    graph.spin_until(lambda: False, 0.5)
    assert len(rewards.messages) == stalled                 # lockstep waits for the peer
    executable = 'master_node' if victim == 'master' else 'subpolicy_node'
    graph.start(victim, executable, {'checkpoint': graph.checkpoint})
    assert graph.spin_until(lambda: episode in graph.driver.ends, 40.0)
    reference = plain_rollout(load_policy(graph.checkpoint), 'make_tea', 1,
                              max_episode_steps=STEPS)
    assert graph.driver.ends[episode]['actions'] == reference[0]['actions']
    subprocess.run([str(pathlib.Path(sys.executable).parent / 'fastdds'), 'shm', 'clean'],
                   capture_output=True, timeout=20)


def test_rollout_executable_with_processes(user_env, tmp_path_factory):
    checkpoint = smoke_checkpoint(tmp_path_factory)
    done = subprocess.run(
        [str(BIN / 'rollout'), '--checkpoint', checkpoint, '--task', 'make_tea',
         '--episodes', '2', '--max-episode-steps', str(STEPS), '--processes'],
        env=user_env, capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert lines[0].startswith('episode   1  task make_tea')
    assert lines[-1].startswith('2 episodes: ')
    bad = subprocess.run([str(BIN / 'rollout'), '--checkpoint', 'missing.pt'],
                         env=user_env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "checkpoint 'missing.pt' not found" in bad.stderr


def set_parameters(graph, node, **values):
    """``ros2 param set`` through the node's parameter services; the results."""
    client = AsyncParameterClient(graph.driver, f'/kitchen/{node}')
    assert graph.spin_until(client.services_are_ready)
    future = client.set_parameters([
        Parameter(k, Parameter.Type.STRING_ARRAY if isinstance(v, list) else None, v)
        for k, v in values.items()])
    assert graph.spin_until(future.done)
    return future.result().results


def test_a_running_graph_learns_a_chore_from_a_file(graph, tmp_path):
    progress = Inbox(graph.driver, String, ri.PROGRESS_TOPIC, ri.EVENT_QOS)
    graph.start('trainer', 'trainer_node', {'out_dir': str(tmp_path), 'tasks': '[make_tea]',
                                            'max_steps': 100})

    def train():
        done = len([m for m in progress.messages if '"done"' in m.data])
        assert graph.call('/kitchen/trainer_node/train', timeout=60.0).success
        assert graph.spin_until(lambda: len([m for m in progress.messages
                                             if '"done"' in m.data]) > done, 60.0)
        return json.loads(progress.messages[-1].data)['checkpoint']
    train()  # make_tea, then the chore on top of it, from the node's own checkpoint
    broken = tmp_path / 'broken.yaml'
    broken.write_text('tasks: {brew: {id: 13, goal: {has_coffee: true}}}\n')
    for node in ('sim_node', 'trainer_node'):
        refused = set_parameters(graph, node, task_files=[str(broken)])[0]
        assert not refused.successful and "unknown fact 'has_coffee'" in refused.reason
        assert set_parameters(graph, node, task_files=['make_boiled_water'])[0].successful
    assert set_parameters(graph, 'trainer_node', new_task='make_boiled_water')[0].successful
    checkpoint = train()
    assert load_policy(checkpoint).task_ids == [2, 7]
    assert set_parameters(graph, 'sim_node', task='make_boiled_water')[0].successful
    graph.spin_until(lambda: False, 1.0)  # master and executor reload the announced checkpoint
    end = run_episode(graph, timeout=60.0)
    assert end['task'] == 'make_boiled_water'
    reference = plain_rollout(load_policy(checkpoint), 'make_boiled_water', 1,
                              max_episode_steps=STEPS, extra_tasks=['make_boiled_water'])
    assert end['actions'] == reference[0]['actions']

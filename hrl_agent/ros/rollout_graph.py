"""Bring up the whole kitchen graph for a checkpoint and run episodes through it.

``rollout --checkpoint run/policy.pt --task make_tea --episodes 5`` starts the simulator,
master and sub-policy executor nodes (in this process, or as child processes with
``--processes``), drives N episodes through ``/kitchen/sim_node/reset`` and the episode
events, and prints each episode and a summary. ``--bench`` times the graph in one process
and across processes against the in-process rollout of the same policy.
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

import rclpy
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from hrl_agent.ros.graph_core import load_checked
from kitchen_sim.env import KitchenEnv
from kitchen_sim.ros import protocol as ri
from kitchen_sim.ros.lockstep import reference_rollout

PACKAGE = 'kitchen_sim'
# One-process executors: rclpy's C++ EventsExecutor (experimental in Jazzy, several times
# faster for a chain of small callbacks), or the classic Python executors.
EXECUTORS = {'events': EventsExecutor, 'single': SingleThreadedExecutor,
             'multi': MultiThreadedExecutor}
EXECUTABLES = {'sim_node': 'kitchen_sim.ros.sim_node',
               'master_node': 'hrl_agent.ros.master_node',
               'subpolicy_node': 'hrl_agent.ros.subpolicy_node',
               'trainer_node': 'hrl_agent.ros.trainer_node'}


class RolloutDriver(Node):
    """Starts episodes with ``sim_node/reset`` and collects their end events."""

    def __init__(self, **kwargs):
        kwargs.setdefault('namespace', ri.NAMESPACE)
        super().__init__('rollout', **kwargs)
        self.ends = {}
        self.reset_client = self.create_client(Trigger, f'{ri.SIM_NODE}/reset')
        self.create_subscription(String, ri.EPISODE_TOPIC, self.episode_callback, ri.EVENT_QOS)

    def episode_callback(self, msg):
        """Keep episode end events by episode number."""
        event = json.loads(msg.data)
        if event.get('event') == 'end':
            self.ends[event['episode']] = event

    def ready(self, executors):
        """Whether the simulator's service and the lockstep peers are all discovered."""
        obs = self.resolve_topic_name(ri.OBSERVATION_TOPIC)
        return (self.reset_client.service_is_ready()
                and self.count_subscribers(obs) >= 1 + executors
                and self.count_publishers(self.resolve_topic_name(ri.ACTION_TOPIC)) >= executors
                and self.count_subscribers(self.resolve_topic_name(ri.SUBPOLICY_TOPIC))
                >= executors)


def spin_until(executor, predicate, timeout):
    """Spin ``executor`` until ``predicate()``; TimeoutError after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError
        executor.spin_once(timeout_sec=0.05)


def run_episodes(executor, driver, episodes, timeout, executors=1, on_episode=None,
                 timing=None):
    """Run ``episodes`` episodes through the graph; their end events, in order.

    :param timing: a dict that receives ``seconds``, from the first reset to the last end
        (the graph's bring-up excluded)
    """
    try:
        spin_until(executor, lambda: driver.ready(executors), timeout)
    except TimeoutError:
        raise TimeoutError(f'graph not ready after {timeout} s (simulator, master and '
                           f'executor nodes not all discovered)') from None
    ends = []
    started = time.perf_counter()
    for _ in range(episodes):
        future = driver.reset_client.call_async(Trigger.Request())
        spin_until(executor, future.done, timeout)
        episode = json.loads(future.result().message)['episode']
        try:
            spin_until(executor, lambda: episode in driver.ends, timeout)
        except TimeoutError:
            raise TimeoutError(f'episode {episode} did not end within {timeout} s') from None
        ends.append(driver.ends.pop(episode))
        if on_episode is not None:
            on_episode(ends[-1])
    if timing is not None:
        timing['seconds'] = time.perf_counter() - started
    return ends


def graph_nodes(context, checkpoint, task, seed=0, step_rate_hz=0.0, per_index=False,
                max_episode_steps=1000, random_start=False, policy_loader=None):
    """The simulator, master and executor node(s) of a rollout, on ``context``."""
    from hrl_agent.ros.master_node import MasterNode
    from hrl_agent.ros.subpolicy_node import SubpolicyNode
    from kitchen_sim.ros.sim_node import SimNode
    from rclpy.parameter import Parameter
    sim = SimNode(context=context, parameter_overrides=[
        Parameter('task', value=task), Parameter('seed', value=seed),
        Parameter('step_rate_hz', value=float(step_rate_hz)),
        Parameter('auto_reset', value=False), Parameter('random_start', value=random_start),
        Parameter('max_episode_steps', value=max_episode_steps)])
    policy_params = [Parameter('checkpoint', value=checkpoint)]
    nodes = [sim, MasterNode(policy_loader, context=context,
                             parameter_overrides=policy_params)]
    if per_index:
        num = load_checked(checkpoint, policy_loader).num_subpolicies
        nodes += [SubpolicyNode(policy_loader, index=k, context=context,
                                parameter_overrides=policy_params) for k in range(num)]
    else:
        nodes.append(SubpolicyNode(policy_loader, context=context,
                                   parameter_overrides=policy_params))
    return nodes


def rollout_in_process(checkpoint, task, episodes, seed=0, step_rate_hz=0.0,
                       per_index=False, max_episode_steps=1000, random_start=False,
                       executor='events', timeout=60.0, on_episode=None,
                       policy_loader=None, domain_id=None, timing=None):
    """Run the whole graph in this process; the episodes' end events."""
    context = rclpy.Context()
    rclpy.init(context=context, **({} if domain_id is None else {'domain_id': domain_id}))
    executor = EXECUTORS[executor](context=context)
    nodes = []
    try:
        nodes = graph_nodes(context, checkpoint, task, seed, step_rate_hz, per_index,
                            max_episode_steps, random_start, policy_loader)
        driver = RolloutDriver(context=context)
        nodes.append(driver)
        for node in nodes:
            executor.add_node(node)
        return run_episodes(executor, driver, episodes, timeout, len(nodes) - 3, on_episode,
                            timing)
    finally:
        executor.shutdown(timeout_sec=5.0)
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()


def node_command(executable):
    """How to start one of the package's executables: its installed file, or ``python -m``."""
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        path = os.path.join(prefix, 'lib', PACKAGE, executable)
        if os.access(path, os.X_OK):
            return [path]
    return [sys.executable, '-m', EXECUTABLES[executable]]


def ros_args(params, name=None, log_level='warn'):
    """``--ros-args`` for parameters (and a node name), as ``ros2 run`` would pass them."""
    args = ['--ros-args', '--log-level', log_level]
    if name:
        args += ['-r', f'__node:={name}']
    for key, value in params.items():
        value = str(value).lower() if isinstance(value, bool) else value
        args += ['-p', f'{key}:={value}']
    return args


def start_graph_processes(checkpoint, task, seed=0, step_rate_hz=0.0, per_index=False,
                          max_episode_steps=1000, random_start=False, log_level='warn'):
    """Start the simulator, master and executor(s) as child processes; the Popen list."""
    sim_params = {'task': task, 'seed': seed, 'step_rate_hz': float(step_rate_hz),
                  'auto_reset': False, 'random_start': random_start,
                  'max_episode_steps': max_episode_steps}
    policy_params = {'checkpoint': checkpoint}
    commands = [node_command('sim_node') + ros_args(sim_params, log_level=log_level),
                node_command('master_node') + ros_args(policy_params, log_level=log_level)]
    if per_index:
        for k in range(load_checked(checkpoint).num_subpolicies):
            commands.append(node_command('subpolicy_node') + ros_args(
                dict(policy_params, index=k), f'{ri.SUBPOLICY_NODE}_{k}', log_level))
    else:
        commands.append(node_command('subpolicy_node')
                        + ros_args(policy_params, log_level=log_level))
    return [subprocess.Popen(command) for command in commands]


def stop_processes(processes, timeout=10.0):
    """SIGINT every child (as Ctrl-C would) and wait; their exit codes."""
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    codes = []
    for process in processes:
        try:
            codes.append(process.wait(timeout))
        except subprocess.TimeoutExpired:
            process.kill()
            codes.append(process.wait())
    return codes


def rollout_processes(checkpoint, task, episodes, seed=0, step_rate_hz=0.0, per_index=False,
                      max_episode_steps=1000, random_start=False, timeout=60.0,
                      on_episode=None, log_level='warn', timing=None):
    """Run the graph as child processes, drive it from here; (end events, exit codes)."""
    processes = start_graph_processes(checkpoint, task, seed, step_rate_hz, per_index,
                                      max_episode_steps, random_start, log_level)
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    driver = RolloutDriver(context=context)
    executor.add_node(driver)
    try:
        ends = run_episodes(executor, driver, episodes, timeout, len(processes) - 2,
                            on_episode, timing)
    finally:
        codes = stop_processes(processes)
        executor.shutdown(timeout_sec=5.0)
        driver.destroy_node()
        context.try_shutdown()
    return ends, codes


def print_episode(end):
    """One line per episode, as a user would watch it."""
    print(f'episode {end["episode"]:3d}  task {end["task"]:<14s} steps {end["steps"]:4d}  '
          f'return {end["return"]:8.1f}  {"success" if end["success"] else "no success"}',
          flush=True)


def summary(ends, seconds):
    """The final summary line."""
    steps = sum(e['steps'] for e in ends)
    wins = sum(e['success'] for e in ends)
    mean_return = sum(e['return'] for e in ends) / max(len(ends), 1)
    return (f'{len(ends)} episodes: {wins} successes ({100.0 * wins / max(len(ends), 1):.0f}%), '
            f'mean return {mean_return:.1f}, {steps} steps in {seconds:.2f} s '
            f'({steps / max(seconds, 1e-9):.0f} steps/s)')


def smoke_checkpoint(task, directory):
    """Train the ``smoke`` hyperparameter set briefly and save: a checkpoint to run."""
    from hrl_agent.learn.trainers import build_trainer
    trainer = build_trainer(agent='hrl', hparams='smoke', tasks=[task], out_dir=directory)
    trainer.run(max_steps=300)
    return str(trainer.save())


def bench(checkpoint, task, episodes, seed, max_episode_steps):
    """Steps/s in-process, through the graph in one process, and across processes.

    Graph timings run from the first reset to the last episode end (bring-up excluded).
    """
    policy = load_checked(checkpoint)
    env = KitchenEnv(task=task, max_episode_steps=max_episode_steps)
    started = time.perf_counter()
    reference = reference_rollout(policy, task, episodes, seed, env=env)
    rows = [('in-process: policy.act on KitchenEnv', reference,
             time.perf_counter() - started)]
    for name, executor in (('EventsExecutor', 'events'), ('SingleThreadedExecutor', 'single')):
        timing = {}
        ends = rollout_in_process(checkpoint, task, episodes, seed,
                                  max_episode_steps=max_episode_steps, executor=executor,
                                  timing=timing)
        rows.append((f'graph, one process, {name}', ends, timing['seconds']))
    timing = {}
    ends, codes = rollout_processes(checkpoint, task, episodes, seed,
                                    max_episode_steps=max_episode_steps, timing=timing)
    rows.append(('graph, 3 processes + driver (loopback)', ends, timing['seconds']))
    print(f'{"mode":<48s}{"steps":>7s}{"seconds":>9s}{"steps/s":>9s}  same trajectory')
    identical = True
    for name, ends, seconds in rows:
        steps = sum(e['steps'] for e in ends)
        same = [e['actions'] for e in ends] == [e['actions'] for e in reference]
        identical = identical and same
        print(f'{name:<48s}{steps:7d}{seconds:9.2f}{steps / seconds:9.0f}  '
              f'{"yes" if same else "NO"}')
    if any(codes):
        print(f'child exit codes {codes}', file=sys.stderr)
    return 0 if identical and not any(codes) else 1


def main(argv=None):
    """Command line of the ``rollout`` executable."""
    ri.localhost_unless_widened()  # before any rclpy.init here; the child nodes inherit it
    parser = argparse.ArgumentParser(prog='rollout', description=__doc__.split('\n\n')[0])
    parser.add_argument('--checkpoint', help='policy checkpoint (required unless --bench, '
                        'which then trains a smoke checkpoint)')
    parser.add_argument('--task', default='make_tea', help='task name or id')
    parser.add_argument('--episodes', type=int, default=5)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--processes', action='store_true',
                        help='start the nodes as child processes (default: one process)')
    parser.add_argument('--per-index', action='store_true',
                        help='one executor node per sub-policy (figure 3.3) instead of one')
    parser.add_argument('--executor', choices=sorted(EXECUTORS), default='events',
                        help='one process: the executor that spins all nodes')
    parser.add_argument('--step-rate-hz', type=float, default=0.0,
                        help='pace the simulator (0: as fast as actions arrive)')
    parser.add_argument('--max-episode-steps', type=int, default=1000)
    parser.add_argument('--random-start', action='store_true')
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='seconds to wait for the graph and for each episode')
    parser.add_argument('--bench', action='store_true',
                        help='time in-process, one-process graph and multi-process graph')
    args = parser.parse_args(rclpy.utilities.remove_ros_args(
        sys.argv[1:] if argv is None else argv))
    if args.episodes < 1:
        parser.error('--episodes must be at least 1')
    try:
        if args.bench:
            with tempfile.TemporaryDirectory() as scratch:
                checkpoint = args.checkpoint or smoke_checkpoint(args.task, scratch)
                return bench(checkpoint, args.task, args.episodes, args.seed,
                             args.max_episode_steps)
        if not args.checkpoint:
            parser.error('--checkpoint is required')
        load_checked(args.checkpoint)
        started = time.perf_counter()
        options = {'seed': args.seed, 'step_rate_hz': args.step_rate_hz,
                   'per_index': args.per_index, 'max_episode_steps': args.max_episode_steps,
                   'random_start': args.random_start, 'timeout': args.timeout,
                   'on_episode': print_episode}
        if args.processes:
            ends, codes = rollout_processes(args.checkpoint, args.task, args.episodes,
                                            **options)
        else:
            ends = rollout_in_process(args.checkpoint, args.task, args.episodes,
                                      executor=args.executor, **options)
            codes = []
        print(summary(ends, time.perf_counter() - started))
        if any(codes):
            print(f'rollout: node processes exited with codes {codes}', file=sys.stderr)
            return 1
        return 0
    except (ValueError, TimeoutError) as error:
        print(f'rollout: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())

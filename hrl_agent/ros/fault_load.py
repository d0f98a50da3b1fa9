"""``kitchen_fault_load``: the graph under faults and load, across processes, on localhost.

Starts ``sim_node``, ``master_node`` and ``subpolicy_node`` as child processes (the
installed executables, or ``python -m``) on a private domain with discovery on localhost
only, with a tabular policy trained for the purpose (or ``--checkpoint``), and runs:

1. ``fuzz``: malformed, stale and out-of-range messages on every lockstep topic, and hostile
   parameter values (wrong types, out of range, 100 KB strings, missing files, NaN) on every
   node, between episodes; every node must survive and every episode still be the
   in-process reference rollout, action for action.
2. ``kill``: SIGKILL of the master and of the executor in the middle of an episode, restart
   with the same command; the episode must finish as the reference, no step lost or doubled.
3. ``flood``: sequential ``std_srvs/Trigger`` calls to ``sim_node/status``; calls per second.
4. ``soak``: episodes for a number of steps, the resident memory of every child sampled
   once a second (first, last and largest).

Last, every child must stop on SIGINT within 10 s with exit status 0. Counts and durations
are bounded by the form: ``--short`` (CI, seconds) or the default (minutes). Writes the
figures to ``--out`` (JSON) and exits 0 only if every check held.
"""

import argparse
import json
import os
import pathlib
import random
import signal
import subprocess
import sys
import tempfile
import time

FORMS = {
    'short': {'fuzz_messages': 300, 'fuzz_parameters': 40, 'kills': 1, 'flood_calls': 300,
              'soak_steps': 3000, 'episodes_between': 2},
    'long': {'fuzz_messages': 5000, 'fuzz_parameters': 600, 'kills': 5, 'flood_calls': 20000,
             'soak_steps': 100000, 'episodes_between': 5},
}
TASK = 'clean_stove'
PARAMETERS = {
    'sim_node': ['task', 'seed', 'step_rate_hz', 'auto_reset', 'random_start',
                 'republish_period_s', 'layout', 'max_episode_steps', 'publish_image'],
    'master_node': ['checkpoint'], 'subpolicy_node': ['checkpoint', 'index'],
}


def hostile_value(rng: random.Random, missing_file: str):
    """A parameter value a careless or hostile user might send."""
    return rng.choice([
        -1, 0, 2 ** 40, -2 ** 40, 1e-12, float('nan'), float('inf'), -3.5, 1e300,
        True, False, '', 'x' * 100000, 'make_coffee', missing_file, '/dev/null', '../../etc',
        '\x00\x01', [1, 2, 3], ['a', 'b'], [1.5, 2.5], 'make_tea', 0.0, 0.5,
    ])


def rss_kib(pid: int):
    """Resident memory of a process in KiB (None once it has gone)."""
    try:
        with open(f'/proc/{pid}/status', encoding='utf-8') as stream:
            for line in stream:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def train_policy(directory) -> str:
    """A tabular hierarchy that solves the task: a policy whose episodes end quickly."""
    from hrl_agent.learn.trainers import build_trainer
    trainer = build_trainer('hrl_table', 'hrl_table', [TASK], seed=0, out_dir=directory)
    trainer.run(max_steps=200000, stop_at_threshold=True)
    return str(trainer.save())


class Harness:
    """The child processes, a driver node, and the checks against the reference."""

    def __init__(self, checkpoint, domain, seed):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from hrl_agent.learn.policy import load_policy
        from hrl_agent.ros.rollout_graph import node_command, RolloutDriver, ros_args
        from kitchen_sim.env import KitchenEnv
        from kitchen_sim.ros.lockstep import reference_rollout
        self.checkpoint = checkpoint
        self.rng = random.Random(seed)
        policy = load_policy(checkpoint)
        self.reference = reference_rollout(policy, TASK, 1, 0, env=KitchenEnv(task=TASK))[0]
        sim = {'task': TASK, 'seed': 0, 'auto_reset': False}
        self.commands = {
            'sim_node': node_command('sim_node') + ros_args(sim, log_level='fatal'),
            'master_node': node_command('master_node') + ros_args(
                {'checkpoint': checkpoint}, log_level='fatal'),
            'subpolicy_node': node_command('subpolicy_node') + ros_args(
                {'checkpoint': checkpoint}, log_level='fatal'),
        }
        self.processes = {name: self._spawn(name) for name in self.commands}
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.driver = RolloutDriver(context=self.context)
        self.executor.add_node(self.driver)
        self.failures = []

    def _spawn(self, name):
        return subprocess.Popen(self.commands[name], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)

    def spin_until(self, predicate, timeout=30.0) -> bool:
        """Spin the driver until ``predicate()``; False after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def alive(self) -> list:
        """Names of the children that have exited."""
        return [name for name, p in self.processes.items() if p.poll() is not None]

    def check(self, ok, what):
        if not ok:
            self.failures.append(what)
        return ok

    def episode(self, during=None) -> dict | None:
        """One episode from a reset; ``during(step)`` runs while it is in progress."""
        from std_srvs.srv import Trigger
        if not self.spin_until(lambda: self.driver.ready(1), 30.0):
            self.check(False, 'graph not ready')
            return None
        future = self.driver.reset_client.call_async(Trigger.Request())
        if not self.spin_until(future.done, 10.0):
            self.check(False, 'reset not answered')
            return None
        number = json.loads(future.result().message)['episode']
        if during is not None:
            during()
        if not self.spin_until(lambda: number in self.driver.ends, 60.0):
            self.check(False, f'episode {number} did not end')
            return None
        end = self.driver.ends.pop(number)
        self.check(end['actions'] == self.reference['actions'],
                   f'episode {number} differs from the reference rollout')
        return end

    # --- the phases -------------------------------------------------------------------
    def fuzz(self, messages, parameters, episodes_between) -> dict:
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from std_msgs.msg import Float32MultiArray, Float64MultiArray, Int32MultiArray

        from kitchen_sim.ros import protocol as ri
        node = self.driver
        publishers = {
            ri.OBSERVATION_TOPIC: node.create_publisher(Float32MultiArray, ri.OBSERVATION_TOPIC,
                                                        ri.LOCKSTEP_QOS),
            ri.ACTION_TOPIC: node.create_publisher(Int32MultiArray, ri.ACTION_TOPIC,
                                                   ri.LOCKSTEP_QOS),
            ri.SUBPOLICY_TOPIC: node.create_publisher(Int32MultiArray, ri.SUBPOLICY_TOPIC,
                                                      ri.LOCKSTEP_QOS),
            ri.REWARD_TOPIC: node.create_publisher(Float64MultiArray, ri.REWARD_TOPIC,
                                                   ri.WATCH_QOS),
        }
        rng = self.rng
        started = time.monotonic()
        sent = 0
        for i in range(messages):
            topic = rng.choice(list(publishers))
            length = rng.choice([0, 1, 2, 3, 30, 31, 32, 200])
            if topic in (ri.ACTION_TOPIC, ri.SUBPOLICY_TOPIC):
                msg = Int32MultiArray(data=[rng.randint(-2 ** 31, 2 ** 31 - 1)
                                            for _ in range(length)])
            else:
                values = [rng.choice([float('nan'), float('inf'), -1.0, 1e30,
                                      float(rng.randint(0, 40))]) for _ in range(length)]
                msg = (Float32MultiArray if topic == ri.OBSERVATION_TOPIC
                       else Float64MultiArray)(data=values)
            publishers[topic].publish(msg)
            sent += 1
            if i % 50 == 0:
                self.executor.spin_once(timeout_sec=0.01)
        clients = {name: AsyncParameterClient(node, f'{ri.NAMESPACE}/{name}')
                   for name in PARAMETERS}
        refused = accepted = 0
        missing = str(pathlib.Path(tempfile.gettempdir()) / 'no-such-checkpoint.pt')
        for _ in range(parameters):
            name = rng.choice(list(PARAMETERS))
            client = clients[name]
            if not self.spin_until(lambda c=client: c.services_are_ready(), 10.0):
                self.check(False, f'{name} parameter services not ready')
                break
            parameter = Parameter(rng.choice(PARAMETERS[name]),
                                  value=hostile_value(rng, missing))
            future = client.set_parameters([parameter])
            if not self.spin_until(future.done, 10.0):
                self.check(False, f'{name}: set_parameters not answered')
                continue
            result = future.result()
            if result is None or not result.results or result.results[0].successful:
                accepted += 1
            else:
                refused += 1
        restore = clients['sim_node'].set_parameters([
            Parameter('task', value=TASK), Parameter('seed', value=0),
            Parameter('step_rate_hz', value=0.0), Parameter('auto_reset', value=False),
            Parameter('random_start', value=False), Parameter('republish_period_s', value=0.2),
            Parameter('publish_image', value=False)])
        self.spin_until(restore.done, 10.0)
        for name in ('master_node', 'subpolicy_node'):
            future = clients[name].set_parameters([Parameter('checkpoint',
                                                             value=self.checkpoint)])
            self.spin_until(future.done, 10.0)
        index = clients['subpolicy_node'].set_parameters([Parameter('index', value=-1)])
        self.spin_until(index.done, 10.0)
        ends = [self.episode() for _ in range(episodes_between)]
        self.check(not self.alive(), f'nodes died while fuzzed: {self.alive()}')
        return {'messages': sent, 'parameter_sets': accepted + refused, 'refused': refused,
                'accepted': accepted, 'episodes_after': sum(e is not None for e in ends),
                'seconds': time.monotonic() - started, 'dead': self.alive()}

    def kill(self, rounds) -> dict:
        started = time.monotonic()
        killed = []
        for _ in range(rounds):
            for name in ('master_node', 'subpolicy_node'):
                def strike(name=name):
                    self.spin_until(lambda: False, 0.05)  # a few steps into the episode
                    process = self.processes[name]
                    process.send_signal(signal.SIGKILL)
                    process.wait()
                    self.processes[name] = self._spawn(name)
                    killed.append(name)
                end = self.episode(during=strike)
                self.check(end is not None, f'episode after killing {name} did not finish')
        self.check(not self.alive(), f'nodes dead after restarts: {self.alive()}')
        return {'kills': len(killed), 'seconds': time.monotonic() - started}

    def flood(self, calls) -> dict:
        from std_srvs.srv import Trigger
        client = self.driver.create_client(Trigger, 'sim_node/status')
        self.check(self.spin_until(client.service_is_ready, 10.0), 'status service missing')
        answered = 0
        started = time.monotonic()
        for _ in range(calls):
            future = client.call_async(Trigger.Request())
            if self.spin_until(future.done, 10.0) and future.result().success:
                answered += 1
        seconds = time.monotonic() - started
        self.check(answered == calls, f'{calls - answered} status calls unanswered')
        return {'calls': calls, 'answered': answered, 'seconds': seconds,
                'calls_per_s': calls / seconds if seconds else None}

    def soak(self, steps) -> dict:
        samples = {name: [] for name in self.processes}
        started = time.monotonic()
        last_sample = 0.0
        done = episodes = 0
        while done < steps:
            end = self.episode()
            if end is None:
                break
            done += end['steps']
            episodes += 1
            if time.monotonic() - last_sample >= 1.0:
                last_sample = time.monotonic()
                for name, process in self.processes.items():
                    samples[name].append(rss_kib(process.pid))
        for name, process in self.processes.items():
            samples[name].append(rss_kib(process.pid))
        seconds = time.monotonic() - started
        self.check(not self.alive(), f'nodes died in the soak: {self.alive()}')
        rss = {name: {'first_mib': values[0] / 1024, 'last_mib': values[-1] / 1024,
                      'max_mib': max(values) / 1024}
               for name, values in samples.items() if values and None not in values}
        return {'steps': done, 'episodes': episodes, 'seconds': seconds,
                'steps_per_s': done / seconds if seconds else None, 'rss': rss}

    def close(self):
        from hrl_agent.ros.rollout_graph import stop_processes
        codes = stop_processes(list(self.processes.values()))
        self.executor.shutdown(timeout_sec=5.0)
        self.driver.destroy_node()
        self.context.try_shutdown()
        return codes


def main(argv=None) -> int:
    """Run the phases of the chosen form; 0 if every check held."""
    parser = argparse.ArgumentParser(prog='kitchen_fault_load',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--short', action='store_true', help='the CI form (seconds)')
    parser.add_argument('--checkpoint', help='policy to run (default: one trained here)')
    parser.add_argument('--domain-id', type=int, help='ROS domain (default: from the pid)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the fuzzing')
    parser.add_argument('--out', help='JSON file of the figures')
    args = parser.parse_args(argv)
    if args.checkpoint:
        from hrl_agent.ros.graph_core import load_checked
        try:
            load_checked(args.checkpoint)
        except ValueError as error:
            print(f'kitchen_fault_load: {error}', file=sys.stderr)
            return 2
    # localhost only, whatever the caller's environment says: the children inherit it
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain = args.domain_id if args.domain_id is not None else 150 + os.getpid() % 60
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    form = FORMS['short' if args.short else 'long']
    with tempfile.TemporaryDirectory(prefix='kitchen_fault_load_') as tmp:
        checkpoint = args.checkpoint or train_policy(tmp)
        harness = Harness(checkpoint, domain, args.seed)
        figures = {'form': 'short' if args.short else 'long', 'limits': form}
        started = time.monotonic()
        try:
            harness.episode()  # warm-up: discovery and the first reference comparison
            figures['fuzz'] = harness.fuzz(form['fuzz_messages'], form['fuzz_parameters'],
                                           form['episodes_between'])
            figures['kill'] = harness.kill(form['kills'])
            figures['flood'] = harness.flood(form['flood_calls'])
            figures['soak'] = harness.soak(form['soak_steps'])
        finally:
            codes = harness.close()
            figures['exit_codes'] = dict(zip(harness.processes, codes))
            stuck = [name for name, code in figures['exit_codes'].items() if code != 0]
            harness.check(not stuck, f'not stopped cleanly by SIGINT within 10 s: {stuck}')
        figures['seconds'] = time.monotonic() - started
        figures['failures'] = harness.failures
    text = json.dumps(figures, indent=1, sort_keys=True, default=str)
    if args.out:
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.out).write_text(text, encoding='utf-8')
    print(text)
    return 0 if not figures['failures'] else 1


if __name__ == '__main__':
    sys.exit(main())

"""The graph in one process gives the in-process rollout, step for step, and survives restarts."""

import json

import pytest
from rclpy.parameter import Parameter
from ros_helpers import domain_id, plain_rollout, RosFixture, smoke_checkpoint, TinyPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from hrl_agent.learn.policy import load_policy
from hrl_agent.ros.master_node import MasterNode
from hrl_agent.ros.rollout_graph import graph_nodes, rollout_in_process, RolloutDriver
from hrl_agent.ros.subpolicy_node import SubpolicyNode
from kitchen_sim.env import KitchenEnv
from kitchen_sim.ros import protocol as ri
from kitchen_sim.ros.lockstep import reference_rollout

pytestmark = pytest.mark.timeout(120)


def same(ends, reference):
    assert [e['actions'] for e in ends] == [r['actions'] for r in reference]
    assert [e['return'] for e in ends] == [r['return'] for r in reference]
    assert [e['success'] for e in ends] == [r['success'] for r in reference]


@pytest.fixture
def tiny(tmp_path):
    return str(TinyPolicy(3, (2, 6), seed=3).save(tmp_path / 'tiny.pt'))


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_trained_checkpoint_rollout_equals_in_process(tmp_path_factory, executor):
    checkpoint = smoke_checkpoint(tmp_path_factory)
    policy = load_policy(checkpoint)
    reference = plain_rollout(policy, 'make_tea', 2, seed=0, max_episode_steps=150)
    ends = rollout_in_process(checkpoint, 'make_tea', 2, seed=0, max_episode_steps=150,
                              executor=executor, domain_id=domain_id(51))
    same(ends, reference)
    # the bench's reference (lockstep.reference_rollout) is the same rollout
    same(reference_rollout(policy, 'make_tea', 2, 0,
                           env=KitchenEnv(task='make_tea', max_episode_steps=150)), reference)


@pytest.mark.parametrize('options', [
    {'per_index': True}, {'step_rate_hz': 400.0}, {'random_start': True, 'seed': 5},
    {'executor': 'multi'}], ids=['per_index', 'paced', 'random_start', 'multi_threaded'])
def test_tiny_policy_rollout_equals_in_process(tiny, options):
    seed = options.get('seed', 0)
    reference = plain_rollout(TinyPolicy.load(tiny), 'make_pancakes', 2, seed=seed,
                              max_episode_steps=60,
                              random_start=options.get('random_start', False))
    ends = rollout_in_process(tiny, 'make_pancakes', 2, max_episode_steps=60,
                              policy_loader=TinyPolicy.load, domain_id=domain_id(52),
                              **options)
    same(ends, reference)


@pytest.fixture
def graph(tiny):
    ros = RosFixture(domain_id(53))
    nodes = graph_nodes(ros.context, tiny, 'make_tea', max_episode_steps=120,
                        policy_loader=TinyPolicy.load)
    for node in nodes:
        ros.add(node)
    nodes[0].set_parameters([Parameter('republish_period_s', value=0.05)])
    driver = ros.add(RolloutDriver(context=ros.context))
    assert ros.spin_until(lambda: driver.ready(1))
    yield ros, nodes, driver
    ros.close()


@pytest.mark.parametrize('victim', ['master', 'executor'])
def test_killed_peer_restarted_mid_episode_resumes(graph, tiny, victim):
    ros, nodes, driver = graph
    sim = nodes[0]
    ros.call(driver.reset_client, Trigger.Request())
    assert ros.spin_until(lambda: sim.sim.step >= 40)
    index = 1 if victim == 'master' else 2
    dead = nodes[index]
    ros.executor.remove_node(dead)
    dead.destroy_node()
    ros.nodes.remove(dead)
    ros.spin_for(0.3)
    stalled_at = sim.sim.step
    assert sim.sim.pending and 40 <= stalled_at < 120
    ros.spin_for(0.2)
    assert sim.sim.step == stalled_at                   # nothing moves without the peer
    params = [Parameter('checkpoint', value=tiny)]
    cls = MasterNode if victim == 'master' else SubpolicyNode
    ros.add(cls(TinyPolicy.load, context=ros.context, parameter_overrides=params))
    assert ros.spin_until(lambda: 1 in driver.ends, timeout=20.0)
    reference = plain_rollout(TinyPolicy.load(tiny), 'make_tea', 1, max_episode_steps=120)
    same([driver.ends[1]], reference)


def test_checkpoint_update_switches_master_and_executor(graph, tmp_path):
    ros, nodes, driver = graph
    newer = str(TinyPolicy(3, (2,), seed=8).save(tmp_path / 'newer.pt'))
    announce = driver.create_publisher(String, ri.CHECKPOINT_TOPIC, ri.CHECKPOINT_QOS)
    announce.publish(String(data=newer))
    assert ros.spin_until(lambda: all(n.get_parameter('checkpoint').value == newer
                                      for n in nodes[1:]))
    answer = ros.call(driver.reset_client, Trigger.Request())
    episode = json.loads(answer.message)['episode']
    assert ros.spin_until(lambda: episode in driver.ends, timeout=20.0)
    same([driver.ends[episode]], plain_rollout(TinyPolicy.load(newer), 'make_tea', 1,
                                               max_episode_steps=120))

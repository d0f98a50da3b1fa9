"""Tests of the sub-policy executor node: pairing observation and choice, one or all k."""

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import domain_id, Inbox, RosFixture, TinyPolicy
from std_msgs.msg import Float32MultiArray, Int32MultiArray
from std_srvs.srv import Trigger

from hrl_agent.ros.graph_core import ExecutorCore
from hrl_agent.ros.subpolicy_node import SubpolicyNode
from kitchen_sim.env import KitchenEnv
from kitchen_sim.ros import protocol as ri

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def ros():
    fixture = RosFixture(domain_id(37))
    yield fixture
    fixture.close()


@pytest.fixture
def checkpoint(tmp_path):
    return str(TinyPolicy(3, (2,), seed=5).save(tmp_path / 'p.pt'))


def start(ros, checkpoint, index=-1):
    node = ros.add(SubpolicyNode(TinyPolicy.load, index=index, context=ros.context,
                                 parameter_overrides=[Parameter('checkpoint',
                                                                value=checkpoint)]))
    probe = ros.add(Node('probe', namespace=ri.NAMESPACE, context=ros.context))
    actions = Inbox(probe, Int32MultiArray, ri.ACTION_TOPIC, ri.LOCKSTEP_QOS)
    obs_pub = probe.create_publisher(Float32MultiArray, ri.OBSERVATION_TOPIC,
                                     ri.LOCKSTEP_QOS)
    choice_pub = probe.create_publisher(Int32MultiArray, ri.SUBPOLICY_TOPIC, ri.LOCKSTEP_QOS)
    assert ros.spin_until(lambda: node.count_publishers(
        node.resolve_topic_name(ri.SUBPOLICY_TOPIC)) >= 1 and node.count_publishers(
        node.resolve_topic_name(ri.OBSERVATION_TOPIC)) >= 1 and node.count_subscribers(
        node.resolve_topic_name(ri.ACTION_TOPIC)) >= 1)
    return node, probe, actions, obs_pub, choice_pub


def first_obs():
    return KitchenEnv(task='make_tea').reset(seed=0)[0]


def test_core_pairs_in_either_order_once_per_choice():
    core = ExecutorCore()
    assert core.on_observation(1, 0, 'o0') is None
    assert core.on_choice(1, 0, 2) == (1, 0, 2, 'o0')
    assert core.on_observation(1, 0, 'o0') is None   # re-published: no choice re-sent yet
    assert core.on_choice(1, 1, 0) is None            # choice before its observation
    assert core.on_observation(1, 1, 'o1') == (1, 1, 0, 'o1')
    assert core.on_choice(1, 0, 2) is None            # stale choice
    only_two = ExecutorCore(index=2)
    only_two.on_observation(4, 7, 'o')
    assert only_two.on_choice(4, 7, 1) is None
    assert only_two.on_choice(4, 7, 2) == (4, 7, 2, 'o')


def test_names_and_types(ros, checkpoint):
    _, probe, _, _, _ = start(ros, checkpoint)
    ros.spin_for(0.3)
    services = dict(probe.get_service_names_and_types())
    assert services['/kitchen/subpolicy_node/reload'] == ['std_srvs/srv/Trigger']
    assert dict(probe.get_topic_names_and_types())['/kitchen/action'] == \
        ['std_msgs/msg/Int32MultiArray']


@pytest.mark.parametrize('choice_first', [False, True])
def test_action_of_chosen_subpolicy(ros, checkpoint, choice_first):
    node, _, actions, obs_pub, choice_pub = start(ros, checkpoint)
    policy = TinyPolicy.load(checkpoint)
    obs = first_obs()
    for k in range(3):
        messages = [lambda: obs_pub.publish(ri.pack_observation(2, k, obs)),
                    lambda: choice_pub.publish(ri.pack_index('subpolicy', 2, k, k))]
        for send in (messages[::-1] if choice_first else messages):
            send()
            ros.spin_for(0.05)
        assert ros.spin_until(lambda: len(actions.messages) == k + 1, 2.0)
        assert actions.data()[-1] == [2, k, policy.subpolicy_action(k, obs)]


def test_one_node_per_index_answers_only_its_k(ros, checkpoint):
    node, _, actions, obs_pub, choice_pub = start(ros, checkpoint, index=1)
    assert node.get_name() == 'subpolicy_node_1'
    obs = first_obs()
    obs_pub.publish(ri.pack_observation(1, 0, obs))
    choice_pub.publish(ri.pack_index('subpolicy', 1, 0, 0))
    ros.spin_for(0.3)
    assert not actions.messages
    choice_pub.publish(ri.pack_index('subpolicy', 1, 0, 1))
    assert ros.spin_until(lambda: actions.messages, 2.0)
    policy = TinyPolicy.load(checkpoint)
    assert actions.data()[-1] == [1, 0, policy.subpolicy_action(1, obs)]


def test_bad_choice_and_parameters(ros, checkpoint, tmp_path):
    node, probe, actions, obs_pub, choice_pub = start(ros, checkpoint)
    obs_pub.publish(ri.pack_observation(1, 0, first_obs()))
    choice_pub.publish(ri.pack_index('subpolicy', 1, 0, 7))     # K is 3
    choice_pub.publish(Int32MultiArray(data=[1, 0, 1, 1]))      # malformed
    ros.spin_for(0.3)
    assert not actions.messages
    too_big = node.set_parameters([Parameter('index', value=3)])[0]
    assert not too_big.successful and 'K = 3' in too_big.reason
    assert not node.set_parameters([Parameter('index', value=-2)])[0].successful
    assert not node.set_parameters([Parameter('index', value='one')])[0].successful
    client = probe.create_client(Trigger, '/kitchen/subpolicy_node/reload')
    assert ros.call(client, Trigger.Request()).success
    assert not node.set_parameters([Parameter('checkpoint', value=str(tmp_path / 'gone.pt'))])[
        0].successful
    (tmp_path / 'p.pt').unlink()
    answer = ros.call(client, Trigger.Request())
    assert not answer.success and 'not found' in answer.message
    choice_pub.publish(ri.pack_index('subpolicy', 1, 0, 2))     # still serving
    assert ros.spin_until(lambda: actions.messages, 2.0)

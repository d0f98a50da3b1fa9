"""Tests of the simulator node: every topic, service and parameter, and bad input."""

import json
import time

from geometry_msgs.msg import Pose2D
from nav_msgs.msg import OccupancyGrid
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import domain_id, Inbox, RosFixture
from sensor_msgs.msg import Image
from std_msgs.msg import Float32MultiArray, Float64MultiArray, Int32MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from kitchen_sim.env import KitchenEnv
from kitchen_sim.ros import protocol as ri
from kitchen_sim.ros import views
from kitchen_sim.ros.sim_node import SimNode

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def ros():
    fixture = RosFixture(domain_id(11))
    yield fixture
    fixture.close()


def start(ros, **params):
    params.setdefault('task', 'make_tea')
    params.setdefault('max_episode_steps', 5)
    sim = ros.add(SimNode(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()]))
    probe = ros.add(Node('probe', namespace=ri.NAMESPACE, context=ros.context))
    boxes = {
        'obs': Inbox(probe, Float32MultiArray, ri.OBSERVATION_TOPIC, ri.LOCKSTEP_QOS),
        'reward': Inbox(probe, Float64MultiArray, ri.REWARD_TOPIC, ri.WATCH_QOS),
        'pose': Inbox(probe, Pose2D, ri.POSE_TOPIC, ri.WATCH_QOS),
        'episode': Inbox(probe, String, ri.EPISODE_TOPIC, ri.EVENT_QOS)}
    action_pub = probe.create_publisher(Int32MultiArray, ri.ACTION_TOPIC, ri.LOCKSTEP_QOS)
    assert ros.spin_until(lambda: sim.count_subscribers(
        sim.resolve_topic_name(ri.OBSERVATION_TOPIC)) >= 1 and sim.count_publishers(
        sim.resolve_topic_name(ri.ACTION_TOPIC)) >= 1)
    return sim, probe, boxes, action_pub


def send(ros, pub, episode, step, action):
    pub.publish(ri.pack_index('action', episode, step, action))
    ros.spin_for(0.1)


def status(ros, probe):
    client = probe.create_client(Trigger, '/kitchen/sim_node/status')
    answer = ros.call(client, Trigger.Request())
    assert answer.success
    return json.loads(answer.message)


def test_names_and_types(ros):
    sim, probe, _, _ = start(ros)
    ros.spin_for(0.3)
    topics = dict(probe.get_topic_names_and_types())
    assert topics['/kitchen/observation'] == ['std_msgs/msg/Float32MultiArray']
    assert topics['/kitchen/reward'] == ['std_msgs/msg/Float64MultiArray']
    assert topics['/kitchen/pose'] == ['geometry_msgs/msg/Pose2D']
    assert topics['/kitchen/episode'] == ['std_msgs/msg/String']
    assert topics['/kitchen/action'] == ['std_msgs/msg/Int32MultiArray']
    services = dict(probe.get_service_names_and_types())
    assert services['/kitchen/sim_node/reset'] == ['std_srvs/srv/Trigger']
    assert services['/kitchen/sim_node/status'] == ['std_srvs/srv/Trigger']
    assert services['/kitchen/sim_node/set_parameters'] == \
        ['rcl_interfaces/srv/SetParameters']


def test_step_publishes_observation_reward_pose_and_events(ros):
    sim, probe, boxes, pub = start(ros, auto_reset=False)
    env = KitchenEnv(task='make_tea', max_episode_steps=5)
    obs, _ = env.reset(seed=0)
    ros.call(probe.create_client(Trigger, '/kitchen/sim_node/reset'), Trigger.Request())
    assert sim.set_parameters([Parameter('auto_reset', value=True)])[0].successful
    assert ros.spin_until(lambda: boxes['obs'].messages and boxes['episode'].messages)
    assert boxes['obs'].data()[0] == [1.0, 0.0] + obs.tolist()
    assert boxes['obs'].messages[0].layout.data_offset == 2
    assert json.loads(boxes['episode'].messages[0].data)['event'] == 'start'
    actions = [3, 0, 9, 1, 2]
    for step, action in enumerate(actions):
        send(ros, pub, 1, step, action)
        obs, reward, terminated, truncated, info = env.step(action)
        assert boxes['reward'].data()[-1] == [1.0, step + 1.0, reward]
        pose = boxes['pose'].messages[-1]
        assert (pose.x, pose.y) == info['cell']
        if not truncated:
            assert boxes['obs'].data()[-1] == [1.0, step + 1.0] + obs.tolist()
    events = [json.loads(m.data) for m in boxes['episode'].messages]
    assert [(e['event'], e['episode']) for e in events] == [('start', 1), ('end', 1),
                                                            ('start', 2)]
    end = events[1]
    assert end['truncated'] and not end['success']
    assert end['actions'] == actions and end['steps'] == 5
    assert end['final_observation'] == obs.tolist()
    # auto_reset started episode 2
    assert ros.spin_until(lambda: boxes['obs'].data()[-1][:2] == [2.0, 0.0])


def test_duplicate_stale_invalid_and_malformed_actions_are_ignored(ros):
    sim, probe, boxes, pub = start(ros)
    ros.spin_until(lambda: boxes['obs'].messages)
    send(ros, pub, 1, 0, 3)
    send(ros, pub, 1, 0, 3)        # duplicate
    send(ros, pub, 0, 1, 3)        # stale episode
    send(ros, pub, 1, 5, 3)        # future step
    send(ros, pub, 1, 1, 29)       # outside 0..28
    send(ros, pub, 1, 1, -1)
    bad = Int32MultiArray(data=[1, 1])
    pub.publish(bad)
    ros.spin_for(0.1)
    assert len(boxes['reward'].messages) == 1
    state = status(ros, probe)
    assert (state['episode'], state['step'], state['pending']) == (1, 1, True)
    send(ros, pub, 1, 1, 2)        # the node still steps
    assert status(ros, probe)['step'] == 2


def test_reset_service_starts_new_episode_and_drops_old_actions(ros):
    sim, probe, boxes, pub = start(ros, auto_reset=False)
    ros.spin_for(0.2)
    assert not boxes['obs'].messages and not status(ros, probe)['pending']
    client = probe.create_client(Trigger, '/kitchen/sim_node/reset')
    for expected in (1, 2):
        answer = ros.call(client, Trigger.Request())
        assert answer.success and json.loads(answer.message) == \
            {'episode': expected, 'task': 'make_tea'}
    send(ros, pub, 1, 0, 3)        # action of the abandoned episode
    assert status(ros, probe)['step'] == 0
    send(ros, pub, 2, 0, 3)
    assert status(ros, probe)['step'] == 1


def test_task_parameter_validated_and_applied_at_reset(ros):
    sim, probe, boxes, pub = start(ros, auto_reset=False)
    good = sim.set_parameters([Parameter('task', value='make_soup')])[0]
    assert good.successful
    unknown = sim.set_parameters([Parameter('task', value='make_cake')])[0]
    assert not unknown.successful and 'unknown task' in unknown.reason
    wrong_type = sim.set_parameters([Parameter('task', value=5)])[0]
    assert not wrong_type.successful
    client = probe.create_client(Trigger, '/kitchen/sim_node/reset')
    assert json.loads(ros.call(client, Trigger.Request()).message)['task'] == 'make_soup'
    assert ros.spin_until(lambda: boxes['obs'].messages)
    assert boxes['obs'].data()[-1][-5:] == [0.0, 0.0, 0.0, 1.0, 1.0]  # task id 3


def test_other_parameters_validated(ros):
    sim, _, _, _ = start(ros)
    for name, value in [('step_rate_hz', -1.0), ('republish_period_s', 0.0),
                        ('seed', -3), ('step_rate_hz', 'fast'), ('auto_reset', 1),
                        ('layout', 'open_house'), ('max_episode_steps', 10)]:
        result = sim.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, (name, value)
        assert result.reason
    for name, value in [('seed', 7), ('random_start', True), ('republish_period_s', 0.5)]:
        assert sim.set_parameters([Parameter(name, value=value)])[0].successful


def test_seed_and_random_start_match_env(ros):
    sim, probe, boxes, _ = start(ros, auto_reset=False, random_start=True, seed=11)
    client = probe.create_client(Trigger, '/kitchen/sim_node/reset')
    env = KitchenEnv(task='make_tea', random_start=True)
    expected = [env.reset(seed=11)[0].tolist(), env.reset()[0].tolist()]
    for _ in expected:
        ros.call(client, Trigger.Request())
    assert ros.spin_until(lambda: len(boxes['obs'].messages) >= 2)
    assert [d[2:] for d in boxes['obs'].data()[:2]] == expected


def test_pending_observation_is_republished(ros):
    sim, probe, boxes, _ = start(ros, republish_period_s=0.05)
    assert ros.spin_until(lambda: len(boxes['obs'].messages) >= 4, timeout=5.0)
    assert all(d[:2] == [1.0, 0.0] for d in boxes['obs'].data())


def test_paced_mode_applies_at_most_one_action_per_tick(ros):
    sim, probe, boxes, pub = start(ros, step_rate_hz=20.0, max_episode_steps=20)
    ros.spin_until(lambda: boxes['obs'].messages)
    started = time.monotonic()
    for step in range(4):
        pub.publish(ri.pack_index('action', 1, step, 3))
        assert ros.spin_until(lambda: len(boxes['reward'].messages) == step + 1, 3.0)
    assert time.monotonic() - started >= 0.12  # 4 ticks of 50 ms, the first may be early
    assert [d[:2] for d in boxes['reward'].data()] == [[1.0, s + 1.0] for s in range(4)]
    assert sim.set_parameters([Parameter('step_rate_hz', value=0.0)])[0].successful
    send(ros, pub, 1, 4, 3)
    assert len(boxes['reward'].messages) == 5


def test_params_files_load_into_every_node(tmp_path):
    import pathlib

    import rclpy
    import yaml

    from hrl_agent.ros.master_node import MasterNode
    from hrl_agent.ros.subpolicy_node import SubpolicyNode
    from hrl_agent.ros.trainer_node import TrainerNode
    config = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'ros'
    for cls in (SimNode, MasterNode, SubpolicyNode, TrainerNode):
        path = config / f'{cls.__module__.rsplit(".", 1)[1]}.yaml'
        (name, section), = yaml.safe_load(path.read_text()).items()
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain_id(12),
                   args=['--ros-args', '--params-file', str(path)])
        try:
            node = cls(context=context)
            assert node.get_fully_qualified_name() == name
            for key, value in section['ros__parameters'].items():
                assert node.get_parameter(key).value == value, (name, key)
            node.destroy_node()
        finally:
            context.try_shutdown()


def test_a_rate_too_slow_for_a_timer_is_refused_not_fatal(ros):
    sim, probe, boxes, pub = start(ros, step_rate_hz=1e-12)
    assert sim.get_parameter('step_rate_hz').value == 0.0  # started unpaced, with an error
    ros.spin_until(lambda: boxes['obs'].messages)
    send(ros, pub, 1, 0, 3)
    assert ros.spin_until(lambda: boxes['reward'].messages, 3.0)  # applied at once
    result = sim.set_parameters([Parameter('step_rate_hz', value=1e-12)])[0]
    assert not result.successful and 'below' in result.reason
    assert sim.set_parameters([Parameter('step_rate_hz', value=1e-3)])[0].successful


def test_paced_mode_keeps_the_first_action_of_a_step(ros):
    sim, probe, boxes, pub = start(ros, step_rate_hz=2.0, max_episode_steps=1,
                                   auto_reset=True)
    ros.spin_until(lambda: boxes['obs'].messages)
    pub.publish(ri.pack_index('action', 1, 0, 5))
    pub.publish(ri.pack_index('action', 1, 0, 7))  # same step, before the tick

    def ends():
        events = [json.loads(m.data) for m in boxes['episode'].messages]
        return [e for e in events if e['event'] == 'end']
    assert ros.spin_until(ends, 5.0)
    assert ends()[0]['actions'] == [5]


def test_status_names_the_task_before_the_first_episode(ros):
    sim, probe, _, _ = start(ros, task='make_tea', auto_reset=False)
    assert status(ros, probe)['task'] == 'make_tea'


def test_a_huge_task_name_is_not_echoed_whole(ros):
    sim, _, _, _ = start(ros)
    result = sim.set_parameters([Parameter('task', value='x' * 100000)])[0]
    assert not result.successful and len(result.reason) < 1000


def test_episode_events_carry_a_run_id_that_a_restart_changes(ros):
    sim, probe, boxes, _ = start(ros, auto_reset=False)
    ros.call(probe.create_client(Trigger, '/kitchen/sim_node/reset'), Trigger.Request())
    assert ros.spin_until(lambda: boxes['episode'].messages)
    first = json.loads(boxes['episode'].messages[0].data)
    assert first['episode'] == 1 and first['run'] == sim.run_id == status(ros, probe)['run']
    restarted = ros.add(SimNode(context=ros.context, namespace='/kitchen_restarted'))
    assert restarted.run_id != sim.run_id  # its episode 1 is not this run's episode 1


def test_views_for_rviz(ros):
    sim, probe, boxes, pub = start(ros, publish_image=True)
    # a viewer that joins late still gets the map and the appliances (transient-local)
    grid = Inbox(probe, OccupancyGrid, views.MAP_TOPIC, ri.LATCHED_QOS)
    appliances = Inbox(probe, MarkerArray, views.APPLIANCES_TOPIC, ri.LATCHED_QOS)
    robot = Inbox(probe, MarkerArray, views.ROBOT_TOPIC, ri.EVENT_QOS)
    image = Inbox(probe, Image, views.IMAGE_TOPIC, ri.EVENT_QOS)
    assert ros.spin_until(lambda: grid.messages and appliances.messages)
    layout = sim.sim.env.world.layout
    (map_msg,) = grid.messages
    assert (map_msg.info.width, map_msg.info.height) == (layout.width, layout.height)
    assert map_msg.header.frame_id == views.FRAME
    wall = next((x, y) for y, row in enumerate(layout.kinds) for x, k in enumerate(row)
                if k == 'wall')
    assert map_msg.data[wall[1] * layout.width + wall[0]] == 100
    assert map_msg.data[layout.start[1] * layout.width + layout.start[0]] == 0
    labels = [m.text for m in appliances.messages[0].markers if m.ns == 'labels']
    assert 'stove' in labels and 'sink' in labels
    assert ros.spin_until(lambda: boxes['obs'].messages)
    send(ros, pub, 1, 0, 3)
    assert ros.spin_until(lambda: robot.messages and image.messages, 3.0)
    cell = sim.sim.env.world.cell(sim.sim.env.state)
    position = robot.messages[-1].markers[0].pose.position
    assert (position.x, position.y) == (cell[0] + 0.5, cell[1] + 0.5)
    frame = image.messages[-1]
    assert frame.encoding == 'rgb8' and len(frame.data) == frame.height * frame.step


def test_no_image_unless_asked(ros):
    sim, probe, boxes, pub = start(ros)
    image = Inbox(probe, Image, views.IMAGE_TOPIC, ri.EVENT_QOS)
    ros.spin_until(lambda: boxes['obs'].messages)
    send(ros, pub, 1, 0, 3)
    ros.spin_for(0.3)
    assert not image.messages


BOILED_WATER_TASK = {'make_boiled_water': 7}


def set_remotely(ros, probe, node_name, **values):
    """Set parameters through the node's set_parameters service, as ``ros2 param set`` does."""
    client = probe.create_client(SetParameters, f'/kitchen/{node_name}/set_parameters')
    request = SetParameters.Request(parameters=[
        Parameter(k, Parameter.Type.STRING_ARRAY if isinstance(v, list) else None,
                  v).to_parameter_msg() for k, v in values.items()])
    return ros.call(client, request).results[0]


def test_task_files_at_run_time_add_a_chore_and_refuse_a_broken_file(ros, tmp_path):
    sim, probe, boxes, pub = start(ros, max_episode_steps=50)
    tasks = Inbox(probe, String, ri.TASKS_TOPIC, ri.LATCHED_QOS)
    assert ros.spin_until(lambda: boxes['obs'].messages and tasks.messages)
    assert 'make_boiled_water' not in json.loads(tasks.messages[-1].data)['tasks']
    send(ros, pub, 1, 0, 1)
    before = status(ros, probe)
    broken = tmp_path / 'broken.yaml'
    broken.write_text('tasks:\n  brew:\n    id: 13\n    goal: {has_coffee: true}\n')
    refused = set_remotely(ros, probe, 'sim_node', task_files=[str(broken)])
    assert not refused.successful
    assert refused.reason.startswith(f'task_files refused, nothing changed: task file {broken}: '
                                     "task brew: goal: unknown fact 'has_coffee'")
    assert status(ros, probe) == before  # same episode, step, task set
    assert set_remotely(ros, probe, 'sim_node', task_files=['make_boiled_water']).successful
    assert ros.spin_until(lambda: 'make_boiled_water' in json.loads(
        tasks.messages[-1].data)['tasks'])
    now = status(ros, probe)
    assert now['tasks'] == dict(before['tasks'], **BOILED_WATER_TASK)
    assert (now['episode'], now['step']) == (before['episode'], before['step'])
    send(ros, pub, 1, 1, 1)  # the rollout goes on
    assert status(ros, probe)['step'] == 2
    assert set_remotely(ros, probe, 'sim_node', task='make_boiled_water').successful
    in_use = set_remotely(ros, probe, 'sim_node', task_files=[])
    assert not in_use.successful and 'make_boiled_water is in use' in in_use.reason
    ros.call(probe.create_client(Trigger, '/kitchen/sim_node/reset'), Trigger.Request())
    assert ros.spin_until(lambda: boxes['obs'].data()[-1][-5:] == [0.0, 0.0, 1.0, 1.0, 1.0])
    assert status(ros, probe)['task'] == 'make_boiled_water'  # id 7 in the task bits


def test_task_files_and_a_chore_task_at_start_up(ros):
    sim, probe, boxes, _ = start(ros, task='make_boiled_water',
                                 task_files=['make_boiled_water'])
    assert ros.spin_until(lambda: boxes['obs'].messages)
    assert status(ros, probe)['task'] == 'make_boiled_water'
    both = set_remotely(ros, probe, 'sim_node', task_files=['tea_and_clean_stove'],
                        task='tea_and_clean_stove')
    assert not both.successful and 'make_boiled_water is in use' in both.reason

"""Tests of the master node: choices per observation, checkpoint loading and reloading."""

import json

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import domain_id, Inbox, RosFixture, TinyPolicy
from std_msgs.msg import Float32MultiArray, Int32MultiArray, String
from std_srvs.srv import Trigger

from hrl_agent.ros.graph_core import sim_task_meanings, task_meaning_problem
from hrl_agent.ros.master_node import MasterNode
from kitchen_sim.env import KitchenEnv
from kitchen_sim.ros import protocol as ri
from kitchen_sim.rules import Recipes

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def ros():
    fixture = RosFixture(domain_id(23))
    yield fixture
    fixture.close()


@pytest.fixture
def checkpoints(tmp_path):
    paths = []
    for seed in (1, 2):
        paths.append(str(TinyPolicy(4, (2, 6), seed=seed).save(tmp_path / f'p{seed}.pt')))
    return paths


def start(ros, checkpoint, loader=TinyPolicy.load):
    """A master node (``loader`` None: the package's own) and a probe."""
    master = ros.add(MasterNode(loader, context=ros.context, parameter_overrides=[
        Parameter('checkpoint', value=checkpoint)]))
    probe = ros.add(Node('probe', namespace=ri.NAMESPACE, context=ros.context))
    choices = Inbox(probe, Int32MultiArray, ri.SUBPOLICY_TOPIC, ri.LOCKSTEP_QOS)
    obs_pub = probe.create_publisher(Float32MultiArray, ri.OBSERVATION_TOPIC,
                                     ri.LOCKSTEP_QOS)
    assert ros.spin_until(lambda: master.count_publishers(
        master.resolve_topic_name(ri.OBSERVATION_TOPIC)) >= 1 and probe.count_subscribers(
        master.resolve_topic_name(ri.SUBPOLICY_TOPIC)) >= 1)
    return master, probe, choices, obs_pub


def observations(task, count=5):
    env = KitchenEnv(task=task)
    obs, _ = env.reset(seed=0)
    result = [obs]
    for action in [3, 1, 1, 0, 2][:count - 1]:
        result.append(env.step(action)[0])
    return result


def ask(ros, obs_pub, choices, episode, step, obs):
    before = len(choices.messages)
    obs_pub.publish(ri.pack_observation(episode, step, obs))
    return ros.spin_until(lambda: len(choices.messages) > before, timeout=2.0)


def test_names_and_types(ros, checkpoints):
    _, probe, _, _ = start(ros, checkpoints[0])
    ros.spin_for(0.3)
    topics = dict(probe.get_topic_names_and_types())
    assert topics['/kitchen/subpolicy'] == ['std_msgs/msg/Int32MultiArray']
    assert topics['/kitchen/checkpoint_updated'] == ['std_msgs/msg/String']
    services = dict(probe.get_service_names_and_types())
    assert services['/kitchen/master_node/reload'] == ['std_srvs/srv/Trigger']


def test_choice_per_observation_from_task_master(ros, checkpoints):
    master, _, choices, obs_pub = start(ros, checkpoints[0])
    policy = TinyPolicy.load(checkpoints[0])
    for task in ('make_tea', 'make_pancakes'):
        for step, obs in enumerate(observations(task)):
            assert ask(ros, obs_pub, choices, 3, step, obs)
            assert choices.data()[-1] == [3, step, policy.master_action(obs)]
    # a re-published observation is answered again, with the same choice
    assert ask(ros, obs_pub, choices, 3, 4, obs)
    assert choices.data()[-1] == choices.data()[-2]


def test_unknown_task_and_malformed_observation_are_not_answered(ros, checkpoints):
    master, _, choices, obs_pub = start(ros, checkpoints[0])
    assert not ask(ros, obs_pub, choices, 1, 0, observations('make_soup')[0])
    obs_pub.publish(Float32MultiArray(data=[1.0, 0.0, 3.0]))
    obs_pub.publish(Float32MultiArray(data=[1.5, 0.0] + [0.0] * 29))
    ros.spin_for(0.2)
    assert not choices.messages
    assert ask(ros, obs_pub, choices, 1, 0, observations('make_tea')[0])  # still serving


def test_reload_service(ros, checkpoints, tmp_path):
    master, probe, choices, obs_pub = start(ros, checkpoints[0])
    client = probe.create_client(Trigger, '/kitchen/master_node/reload')
    answer = ros.call(client, Trigger.Request())
    assert answer.success and '"num_subpolicies": 4' in answer.message
    # new weights at the same path are picked up without a restart
    TinyPolicy(4, (2, 6), seed=2).save(checkpoints[0])
    assert ros.call(client, Trigger.Request()).success
    second = TinyPolicy.load(checkpoints[1])
    for step, obs in enumerate(observations('make_tea')):
        assert ask(ros, obs_pub, choices, 1, step, obs)
        assert choices.data()[-1][2] == second.master_action(obs)
    # a missing file: a clear failure, the previous weights stay
    (tmp_path / 'p1.pt').unlink()
    answer = ros.call(client, Trigger.Request())
    assert not answer.success and 'not found' in answer.message
    assert ask(ros, obs_pub, choices, 2, 0, observations('make_tea')[0])


def test_checkpoint_parameter_and_topic(ros, checkpoints, tmp_path):
    master, probe, choices, obs_pub = start(ros, checkpoints[0])
    missing = master.set_parameters([Parameter('checkpoint', value=str(tmp_path / 'x.pt'))])
    assert not missing[0].successful and 'not found' in missing[0].reason
    junk = tmp_path / 'junk.pt'
    junk.write_bytes(b'not a checkpoint')
    broken = master.set_parameters([Parameter('checkpoint', value=str(junk))])[0]
    assert not broken.successful and 'cannot load' in broken.reason
    assert not master.set_parameters([Parameter('checkpoint', value=3)])[0].successful
    assert master.get_parameter('checkpoint').value == checkpoints[0]
    announce = probe.create_publisher(String, ri.CHECKPOINT_TOPIC, ri.CHECKPOINT_QOS)
    announce.publish(String(data=checkpoints[1]))
    assert ros.spin_until(lambda: master.get_parameter('checkpoint').value == checkpoints[1])
    second = TinyPolicy.load(checkpoints[1])
    obs = observations('make_pancakes')[2]
    assert ask(ros, obs_pub, choices, 1, 2, obs)
    assert choices.data()[-1] == [1, 2, second.master_action(obs)]


def test_starts_without_checkpoint_and_waits(ros, checkpoints, tmp_path):
    master, _, choices, obs_pub = start(ros, str(tmp_path / 'later.pt'))
    assert master.policy is None
    assert not ask(ros, obs_pub, choices, 1, 0, observations('make_tea')[0])
    assert master.set_parameters([Parameter('checkpoint', value=checkpoints[0])])[0].successful
    assert ask(ros, obs_pub, choices, 1, 0, observations('make_tea')[0])


def test_an_empty_checkpoint_path_is_refused_and_the_policy_kept(ros, checkpoints):
    master, probe, choices, obs_pub = start(ros, checkpoints[0])
    result = master.set_parameters([Parameter('checkpoint', value='')])[0]
    assert not result.successful and 'empty' in result.reason
    announce = probe.create_publisher(String, ri.CHECKPOINT_TOPIC, ri.CHECKPOINT_QOS)
    announce.publish(String(data=''))  # latched: every node started later would get it too
    ros.spin_for(0.3)
    assert master.policy is not None
    assert master.get_parameter('checkpoint').value == checkpoints[0]
    assert ask(ros, obs_pub, choices, 1, 0, observations('make_tea')[0])


def test_a_checkpoint_without_the_running_tasks_master_is_refused(ros, checkpoints, tmp_path):
    master, _, choices, obs_pub = start(ros, checkpoints[0])  # masters for tasks 2 and 6
    assert ask(ros, obs_pub, choices, 1, 0, observations('make_tea')[0])  # task 2 runs
    other = str(TinyPolicy(4, (6,), seed=3).save(tmp_path / 'only6.pt'))
    result = master.set_parameters([Parameter('checkpoint', value=other)])[0]
    assert not result.successful and 'no master for the running task id 2' in result.reason
    assert master.get_parameter('checkpoint').value == checkpoints[0]
    assert ask(ros, obs_pub, choices, 1, 1, observations('make_tea')[1])


def test_a_run_folder_stands_for_its_checkpoint(ros, tmp_path):
    folder = tmp_path / 'run'
    folder.mkdir()
    TinyPolicy(4, (2, 6), seed=1).save(folder / 'checkpoint.pt')
    master, _, choices, obs_pub = start(ros, str(folder))
    assert master.policy is not None
    assert ask(ros, obs_pub, choices, 1, 0, observations('make_tea')[0])


def test_a_task_id_whose_meaning_changed_is_not_answered(ros, checkpoints):
    master, probe, choices, obs_pub = start(ros, checkpoints[0])
    trained = Recipes.load().task_definitions(['make_tea', 'make_pancakes'])['tasks']
    master.policy.task_definitions = trained
    tasks_pub = probe.create_publisher(String, ri.TASKS_TOPIC, ri.LATCHED_QOS)
    tea = observations('make_tea')[0]
    same = {'tasks': trained, 'run': 'r1'}
    tasks_pub.publish(String(data=json.dumps(same)))
    assert ros.spin_until(lambda: master.sim_tasks)
    assert ask(ros, obs_pub, choices, 1, 0, tea)
    changed = json.loads(json.dumps(same))
    changed['tasks']['make_tea']['goal']['has_tea'] = True
    tasks_pub.publish(String(data=json.dumps(changed)))
    assert ros.spin_until(lambda: master.sim_tasks[2][1].get('has_tea'))
    assert not ask(ros, obs_pub, choices, 1, 1, tea)
    assert ask(ros, obs_pub, choices, 1, 1, observations('make_pancakes')[0])  # unchanged
    tasks_pub.publish(String(data='{"tasks": 5}'))  # malformed: dropped, the last one kept
    ros.spin_for(0.2)
    assert master.sim_tasks[2][1].get('has_tea')


def test_task_meaning_problem_without_definitions_is_no_objection():
    policy = TinyPolicy(2, (2,))
    meanings = sim_task_meanings({'tasks': {'make_tea': {'id': 2, 'goal': {'has_tea': True}}}})
    assert meanings == {2: ('make_tea', {'has_tea': True})}
    assert task_meaning_problem(meanings, policy, 2) is None  # an older checkpoint
    policy.task_definitions = {'make_tea': {'id': 2, 'goal': {'has_tea': False}}}
    assert 'another goal' in task_meaning_problem(meanings, policy, 2)
    assert task_meaning_problem({}, policy, 2) is None
    with pytest.raises(ValueError, match='malformed task definitions'):
        sim_task_meanings({'tasks': {'x': {'goal': {}}}})


def test_a_committing_master_holds_its_choice_by_the_messages_steps(ros, tmp_path):
    from hrl_agent.learn.tabular import observation_key
    from hrl_agent.learn.trainers import build_trainer
    trainer = build_trainer('hrl_table', {'agent': 'hrl_table', 'master_commit_steps': 3,
                                          'cycles': 1, 'collect_steps': 200}, ['make_tea'])
    trainer.run()
    tea = observations('make_tea')
    for obs, k in ((tea[0], 0), (tea[1], 2), (tea[2], 2), (tea[3], 1)):
        for choice in range(3):
            trainer.masters[2].update(observation_key(obs), choice,
                                      50.0 if choice == k else -50.0, 1.0)
    path = str(trainer.save(tmp_path / 'commit.pt'))
    master, _, choices, obs_pub = start(ros, path, loader=None)
    for step in range(4):
        assert ask(ros, obs_pub, choices, 1, step, tea[step])
    assert [c[2] for c in choices.data()] == [0, 0, 0, 1]  # chosen at steps 0 and 3

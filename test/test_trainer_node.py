"""Tests of the trainer node: verbs as Trigger services, worker thread, progress, checkpoints."""

import json
import threading

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import domain_id, Inbox, RosFixture
from std_msgs.msg import String
from std_srvs.srv import Trigger

from hrl_agent.ros.master_node import MasterNode
from hrl_agent.ros.trainer_node import TrainerNode
from kitchen_sim.ros import protocol as ri

pytestmark = pytest.mark.timeout(90)


class FakeTrainer:
    """Counts steps until stopped; records the arguments it was built with."""

    def __init__(self, out_dir, **kwargs):
        self.kwargs = dict(kwargs, out_dir=out_dir)
        self.out_dir = out_dir
        self.steps = 0
        self.num_subpolicies = 2
        self.release = threading.Event()

    def run(self, max_steps=None, stop_event=None, on_progress=None, stop_at_threshold=False,
            stop_at_greedy=False, end_cycle_at_threshold=False):
        self.stops = (stop_at_threshold, stop_at_greedy, end_cycle_at_threshold)
        while not (stop_event.is_set() or (max_steps and self.steps >= max_steps)):
            self.steps += 10
            on_progress({'steps': self.steps})
            stop_event.wait(0.01)
        return self.status()

    def remind(self):
        self.steps += 5
        return {'remind_steps': 5}

    def remind_problem(self):
        return None

    def step_budget(self):
        return None

    def save(self, path=None):
        path = f'{self.out_dir}/checkpoint.pt'
        with open(path, 'w') as stream:
            stream.write(str(self.steps))
        return path

    def add_subpolicy(self):
        self.num_subpolicies += 1
        return self.num_subpolicies - 1

    def status(self):
        return {'steps': self.steps, 'num_subpolicies': self.num_subpolicies}


@pytest.fixture
def ros():
    fixture = RosFixture(domain_id(41))
    yield fixture
    for node in fixture.nodes:
        if isinstance(node, TrainerNode):
            node.shutdown_worker()
    fixture.close()


def start(ros, tmp_path, factory='fake', **params):
    """A trainer node (``factory`` None: the real ``build_trainer``) and a probe."""
    params.setdefault('out_dir', str(tmp_path))
    built = []

    def fake_factory(**kwargs):
        built.append(FakeTrainer(**kwargs))
        return built[-1]
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    trainer = ros.add(TrainerNode(fake_factory if factory == 'fake' else factory,
                                  context=ros.context, parameter_overrides=overrides))
    probe = ros.add(Node('probe', namespace=ri.NAMESPACE, context=ros.context))
    progress = Inbox(probe, String, ri.PROGRESS_TOPIC, ri.EVENT_QOS)
    announced = Inbox(probe, String, ri.CHECKPOINT_TOPIC, ri.CHECKPOINT_QOS)

    def call(verb):
        client = probe.create_client(Trigger, f'/kitchen/trainer_node/{verb}')
        return ros.call(client, Trigger.Request())
    return trainer, probe, progress, announced, call, built


def events(inbox, kind):
    return [e for e in (json.loads(m.data) for m in inbox.messages) if e['event'] == kind]


def test_names_and_types(ros, tmp_path):
    _, probe, _, _, _, _ = start(ros, tmp_path)
    ros.spin_for(0.3)
    services = dict(probe.get_service_names_and_types())
    for verb in ('train', 'remind', 'stop', 'save', 'add_subpolicy', 'status'):
        assert services[f'/kitchen/trainer_node/{verb}'] == ['std_srvs/srv/Trigger']
    topics = dict(probe.get_topic_names_and_types())
    assert topics['/kitchen/training/progress'] == ['std_msgs/msg/String']


def test_train_stop_save_and_wrong_state_commands(ros, tmp_path):
    trainer, _, progress, announced, call, built = start(
        ros, tmp_path, tasks=['make_tea', 'make_soup'], seed=4, agent='hrl')
    assert not call('stop').success                      # nothing running
    answer = call('train')
    assert answer.success and json.loads(answer.message) == {'started': 'train'}
    assert built[0].kwargs['tasks'] == ['make_tea', 'make_soup']
    assert built[0].kwargs['seed'] == 4 and built[0].kwargs['new_task'] is None
    assert ros.spin_until(lambda: len(events(progress, 'progress')) >= 3)
    again = call('train')
    assert not again.success and 'already running' in again.message
    assert not call('save').success and not call('add_subpolicy').success
    busy = trainer.set_parameters([Parameter('tasks', value=['make_pasta'])])[0]
    assert not busy.successful and 'stop first' in busy.reason
    state = json.loads(call('status').message)
    assert state['state'] == 'train' and state['last_progress']['steps'] > 0
    assert call('stop').success
    assert ros.spin_until(lambda: events(progress, 'done'))
    done = events(progress, 'done')[0]
    assert done['checkpoint'] == f'{tmp_path}/checkpoint.pt'
    assert ros.spin_until(lambda: announced.messages)
    assert announced.messages[-1].data == done['checkpoint']
    assert json.loads(call('status').message)['state'] == 'idle'
    saved = call('save')
    assert saved.success and json.loads(saved.message)['checkpoint'] == done['checkpoint']


def test_max_steps_remind_and_add_subpolicy(ros, tmp_path):
    trainer, _, progress, announced, call, built = start(ros, tmp_path, max_steps=30,
                                                         new_task='make_pasta')
    assert call('train').success
    assert ros.spin_until(lambda: events(progress, 'done'))
    assert built[0].steps == 30 and built[0].kwargs['new_task'] == 'make_pasta'
    assert built[0].stops == (False, False, False)
    assert call('remind').success
    assert ros.spin_until(lambda: len(events(progress, 'done')) == 2)
    assert events(progress, 'done')[1]['result'] == {'remind_steps': 5}
    added = call('add_subpolicy')
    assert added.success and json.loads(added.message) == {'added_subpolicy': 2}
    status = json.loads(call('status').message)
    assert status['trainer']['num_subpolicies'] == 3
    assert len(built) == 1                                 # one trainer across the verbs
    assert trainer.set_parameters([Parameter('seed', value=9)])[0].successful
    assert call('save').success and len(built) == 2        # rebuilt from new parameters


def test_stop_parameters_reach_the_trainer(ros, tmp_path):
    _, _, progress, _, call, built = start(ros, tmp_path, max_steps=20,
                                           stop_at_threshold=True, stop_at_greedy=True,
                                           end_cycle_at_threshold=True)
    assert call('train').success
    assert ros.spin_until(lambda: events(progress, 'done'))
    assert built[0].stops == (True, True, True)


def test_bad_parameters_and_agent_specific_verbs(ros, tmp_path):
    trainer, _, progress, _, call, _ = start(ros, tmp_path, agent='dqn')
    for name, value in [('agent', 'ppo'), ('tasks', []), ('hparams', ''), ('seed', -1),
                        ('max_steps', 'many'), ('out_dir', ''), ('stop_at_greedy', 'yes'),
                        ('end_cycle_at_threshold', 'yes')]:
        result = trainer.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and result.reason, name
    assert 'needs agent' in call('remind').message
    assert 'needs agent' in call('add_subpolicy').message


def test_failing_trainer_is_reported_and_node_keeps_serving(ros, tmp_path):
    def broken(**kwargs):
        raise ValueError('unknown hyperparameter set nope')
    _, _, _, _, call, _ = start(ros, tmp_path, broken, hparams='nope')
    answer = call('train')
    assert not answer.success and 'unknown hyperparameter set nope' in answer.message
    assert call('status').success


def test_real_trainer_hands_checkpoint_to_master(ros, tmp_path):
    trainer, _, progress, announced, call, _ = start(
        ros, tmp_path, factory=None, hparams='smoke', tasks=['make_tea'], max_steps=100)
    master = ros.add(MasterNode(context=ros.context))
    assert master.policy is None
    assert call('train').success
    assert ros.spin_until(lambda: events(progress, 'done') or events(progress, 'error'),
                          timeout=60.0)
    assert not events(progress, 'error'), events(progress, 'error')
    path = events(progress, 'done')[0]['checkpoint']
    assert ros.spin_until(lambda: master.get_parameter('checkpoint').value == path)
    assert master.policy is not None and master.policy.task_ids == [2]
    assert json.loads(call('status').message)['trainer']['steps'] >= 100


def test_the_real_trainers_are_warmed_up_off_the_executor(ros, tmp_path, monkeypatch):
    warmed_on = []
    monkeypatch.setattr('hrl_agent.learn.trainers.warm_up',
                        lambda: warmed_on.append(threading.current_thread().name))
    start(ros, tmp_path)  # an injected factory: nothing to warm up
    start(ros, tmp_path, factory=None)
    assert ros.spin_until(lambda: warmed_on)
    ros.spin_for(0.2)
    assert warmed_on == ['trainer-warm-up']


def test_remind_before_any_training_is_refused_at_once(ros, tmp_path):
    _, _, progress, _, call, _ = start(ros, tmp_path, factory=None, hparams='smoke',
                                       tasks=['make_tea'])
    answer = call('remind')
    assert not answer.success and 'no sub-policy buffer' in answer.message
    ros.spin_for(0.2)
    assert not events(progress, 'error')


def test_a_step_cap_beyond_the_sets_budget_is_said(ros, tmp_path):
    _, _, progress, _, call, _ = start(ros, tmp_path, factory=None, hparams='smoke',
                                       tasks=['make_tea'], max_steps=3000)
    answer = call('train')
    assert answer.success
    assert 'budget of the set, 400 steps' in json.loads(answer.message)['note']  # smoke: 4 x 100
    assert ros.spin_until(lambda: events(progress, 'done'), timeout=60.0)


def test_task_files_and_a_new_task_continue_from_the_last_checkpoint(ros, tmp_path):
    trainer, _, progress, _, call, built = start(ros, tmp_path, tasks=['make_tea'],
                                                 max_steps=20)
    assert call('train').success
    assert ros.spin_until(lambda: events(progress, 'done'))
    first = events(progress, 'done')[0]['checkpoint']
    assert built[0].kwargs['init_checkpoint'] is None and built[0].kwargs['extra_tasks'] == []
    broken = tmp_path / 'broken.yaml'
    broken.write_text('tasks:\n  brew:\n    id: 13\n    goal: {has_coffee: true}\n')
    refused = trainer.set_parameters([Parameter('task_files', Parameter.Type.STRING_ARRAY,
                                                [str(broken)])])[0]
    assert not refused.successful and f'task file {broken}: task brew' in refused.reason
    assert trainer.trainer is built[0]  # nothing changed
    assert all(r.successful for r in trainer.set_parameters([
        Parameter('task_files', Parameter.Type.STRING_ARRAY, ['make_boiled_water']),
        Parameter('new_task', value='make_boiled_water')]))
    assert call('train').success
    assert ros.spin_until(lambda: len(events(progress, 'done')) == 2)
    assert built[1].kwargs['init_checkpoint'] == first
    assert built[1].kwargs['extra_tasks'] == ['make_boiled_water']
    assert built[1].kwargs['new_task'] == 'make_boiled_water'


def test_a_running_graph_learns_a_chore_it_was_not_built_with(ros, tmp_path):
    trainer, _, progress, _, call, _ = start(
        ros, tmp_path, factory=None, hparams='smoke', tasks=['make_tea'], max_steps=100)
    master = ros.add(MasterNode(context=ros.context))
    assert call('train').success
    assert ros.spin_until(lambda: events(progress, 'done'), timeout=60.0)
    assert ros.spin_until(lambda: master.policy is not None)
    assert master.policy.task_ids == [2]
    assert all(r.successful for r in trainer.set_parameters([
        Parameter('task_files', Parameter.Type.STRING_ARRAY, ['make_boiled_water']),
        Parameter('new_task', value='make_boiled_water')]))
    assert call('train').success
    assert ros.spin_until(lambda: len(events(progress, 'done')) == 2
                          or events(progress, 'error'), timeout=60.0)
    assert not events(progress, 'error'), events(progress, 'error')
    assert ros.spin_until(lambda: master.policy.task_ids == [2, 7])  # algorithm 3: a master
    assert master.policy.task_definitions['make_boiled_water']['id'] == 7
    status = json.loads(call('status').message)['trainer']
    assert status['tasks'] == ['make_tea', 'make_boiled_water']
    assert status['new_task'] == 'make_boiled_water'

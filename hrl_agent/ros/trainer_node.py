"""ROS 2 node that trains, reminds, grows and saves the agent, and hands out checkpoints."""

import threading
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from kitchen_sim.ros import protocol as ri
from kitchen_sim.rules import Recipes

# Parameters that define the trainer: changing one builds a new trainer at the next verb.
_BUILD_PARAMS = ('agent', 'hparams', 'tasks', 'new_task', 'out_dir', 'seed', 'checkpoint',
                 'task_files')


class TrainerNode(Node):
    """The trainer's verbs as ``std_srvs/Trigger`` services over a ``hrl_agent.learn`` trainer.

    Services: ``~/train``, ``~/remind``, ``~/stop``, ``~/save``, ``~/add_subpolicy``,
    ``~/status``.
    Training and remind run on a worker thread (the executor keeps serving ``~/status`` and
    ``~/stop``) and publish JSON progress on ``training/progress``; every save is announced
    on ``checkpoint_updated``, from which the master and executors reload.

    A new chore at run time: set ``task_files`` (and the simulator's), then ``new_task``;
    ``~/train`` learns it with algorithm 3 (HRL) or on all tasks (DQN) from the node's last
    checkpoint when ``checkpoint`` is empty, keeping what the node learnt so far.

    :param trainer_factory: ``build_trainer``-like callable (tests inject a small one)
    """

    def __init__(self, trainer_factory=None, **kwargs):
        kwargs.setdefault('namespace', ri.NAMESPACE)
        super().__init__(ri.TRAINER_NODE, **kwargs)
        self._factory = trainer_factory
        self.declare_parameter('agent', 'hrl', ri.descriptor(
            "Agent: 'hrl' (hierarchical DQN) or 'dqn' (flat multi-task DQN)."))
        self.declare_parameter('hparams', 'smoke', ri.descriptor(
            'Hyperparameter set: a name in config/hparams or a YAML path.'))
        self.declare_parameter('tasks', ['make_tea'], ri.descriptor(
            'Tasks trained together (names).'))
        self.declare_parameter('new_task', '', ri.descriptor(
            'A new task learnt after the tasks, with remind; empty for none.'))
        self.declare_parameter('out_dir', 'runs/trainer_node', ri.descriptor(
            'Run folder (checkpoint.pt, config, logs), relative to the working directory.'))
        self.declare_parameter('seed', 0, ri.descriptor(
            'Seed of the trainer.', integer_range=(0, 2**31 - 1)))
        self.declare_parameter('checkpoint', '', ri.descriptor(
            'Checkpoint to start from; empty starts from scratch, or, with new_task set, '
            'from the last checkpoint this node saved.'))
        ri.declare_string_array(self, 'task_files', (
            "Task files (names in config/tasks or paths) added to the set's tasks; a file "
            'that does not load is refused and nothing changes.'))
        self.declare_parameter('max_steps', 0, ri.descriptor(
            "Environment steps per ~/train call; 0 uses the hyperparameter set's budget.",
            integer_range=(0, 2**31 - 1)))
        self.declare_parameter('stop_at_threshold', False, ri.descriptor(
            'End training once every task reaches the success threshold.'))
        self.declare_parameter('stop_at_greedy', False, ri.descriptor(
            'With stop_at_threshold: end only once greedy episodes solve the tasks too.'))
        self.declare_parameter('end_cycle_at_threshold', False, ri.descriptor(
            "With stop_at_threshold: a hierarchy's cycle ends its collection at the episode "
            'that meets the threshold.'))
        self.add_on_set_parameters_callback(self._validate_callback)
        self.add_post_set_parameters_callback(self._apply_callback)

        self.trainer = None
        self._worker = None
        self._job = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._last_progress = {}
        self.last_checkpoint = ''
        self.progress_pub = self.create_publisher(String, ri.PROGRESS_TOPIC, ri.EVENT_QOS)
        self.checkpoint_pub = self.create_publisher(String, ri.CHECKPOINT_TOPIC,
                                                    ri.CHECKPOINT_QOS)
        for verb in ('train', 'remind', 'stop', 'save', 'add_subpolicy', 'status'):
            self.create_service(Trigger, f'~/{verb}', getattr(self, f'{verb}_callback'))
        if trainer_factory is None:  # the imports a first build needs, off the executor
            threading.Thread(target=_warm_up, name='trainer-warm-up', daemon=True).start()

    # --- parameters -----------------------------------------------------------------
    def _validate_callback(self, params):
        for p in params:
            if p.name in _BUILD_PARAMS and self.busy:
                return SetParametersResult(successful=False, reason=(
                    f'cannot change {p.name} while {self._job} runs: call ~/stop first'))
            if p.name == 'agent' and p.value not in ('hrl', 'dqn'):
                return SetParametersResult(successful=False,
                                           reason=f"agent must be 'hrl' or 'dqn', not "
                                                  f'{p.value!r}')
            if p.name == 'tasks' and (not p.value or any(not t for t in p.value)):
                return SetParametersResult(successful=False,
                                           reason='tasks must be a non-empty list of names')
            if p.name in ('hparams', 'out_dir') and not p.value:
                return SetParametersResult(successful=False,
                                           reason=f'{p.name} must not be empty')
            if p.name == 'task_files':
                try:
                    Recipes.load(extra_tasks=list(p.value))
                except ValueError as error:
                    return SetParametersResult(
                        successful=False, reason=f'task_files refused, nothing changed: {error}')
        return SetParametersResult(successful=True)

    def _apply_callback(self, params):
        if any(p.name in _BUILD_PARAMS for p in params):
            self.trainer = None  # rebuilt from the new parameters at the next verb

    def _build(self):
        if self.trainer is None:
            factory = self._factory
            if factory is None:
                from hrl_agent.learn.trainers import build_trainer as factory
            value = self.get_parameter
            new_task = value('new_task').value or None
            start = value('checkpoint').value or (self.last_checkpoint if new_task else '')
            self.trainer = factory(
                agent=value('agent').value, hparams=value('hparams').value,
                tasks=list(value('tasks').value), new_task=new_task,
                out_dir=value('out_dir').value, seed=value('seed').value,
                init_checkpoint=start or None,
                extra_tasks=ri.string_array(self, 'task_files'))
        return self.trainer

    # --- work on the worker thread --------------------------------------------------
    @property
    def busy(self):
        """Whether training or remind is running (cleared before the done event is sent)."""
        return self._job is not None

    def _start(self, job, work, response, check=None):
        if self.busy:
            response.success = False
            response.message = f'{self._job} is already running: call ~/stop first'
            return response
        try:
            trainer = self._build()
        except (ValueError, OSError) as error:
            response.success = False
            response.message = f'cannot build the trainer: {error}'
            return response
        problem = check(trainer) if check is not None else None
        if problem is not None:
            response.success = False
            response.message = f'cannot {job}: {problem}'
            return response
        self._stop.clear()
        self._job = job
        self._worker = threading.Thread(target=self._run, args=(job, work, trainer),
                                        name=f'trainer-{job}', daemon=True)
        self._worker.start()
        response.success = True
        response.message = ri.to_json({'started': job})
        return response

    def _run(self, job, work, trainer):
        started = time.monotonic()
        try:
            result = work(trainer)
            path = str(trainer.save())
        except Exception as error:  # report on the topic; the node keeps serving
            self._job = None
            self.get_logger().error(f'{job} failed: {type(error).__name__}: {error}')
            self._publish_progress({'event': 'error', 'job': job, 'error': str(error)})
            return
        self._job = None
        self._announce(path)
        self._publish_progress({'event': 'done', 'job': job, 'result': result,
                                'checkpoint': path,
                                'seconds': round(time.monotonic() - started, 3)})
        self.get_logger().info(f'{job} done in {time.monotonic() - started:.1f} s; '
                               f'saved {path}')

    def _publish_progress(self, payload):
        with self._lock:
            self._last_progress = payload
        self.progress_pub.publish(ri.json_message(payload))

    def _announce(self, path):
        self.last_checkpoint = path
        self.checkpoint_pub.publish(String(data=path))

    # --- services -------------------------------------------------------------------
    def train_callback(self, request, response):
        """Train on the ``tasks`` (then ``new_task`` with remind, if set), then save."""
        max_steps = self.get_parameter('max_steps').value or None
        at_threshold = self.get_parameter('stop_at_threshold').value
        at_greedy = self.get_parameter('stop_at_greedy').value
        end_cycle = self.get_parameter('end_cycle_at_threshold').value

        def work(trainer):
            return trainer.run(max_steps=max_steps, stop_event=self._stop,
                               on_progress=lambda p: self._publish_progress(
                                   dict(p, event='progress', job='train')),
                               stop_at_threshold=at_threshold, stop_at_greedy=at_greedy,
                               end_cycle_at_threshold=end_cycle)
        response = self._start('train', work, response)
        budget = self.trainer.step_budget() if response.success else None
        if max_steps and budget is not None and max_steps > budget:
            note = (f'max_steps {max_steps} is beyond the budget of the set, {budget} steps '
                    f'(cycles x collect_steps): training stops at {budget}')
            self.get_logger().warning(note)
            response.message = ri.to_json({'started': 'train', 'note': note})
        return response

    def remind_callback(self, request, response):
        """Run the remind block (hierarchical agent only), then save."""
        if self.get_parameter('agent').value != 'hrl':
            response.success = False
            response.message = "remind needs agent 'hrl'"
            return response
        return self._start('remind', lambda trainer: trainer.remind(), response,
                           check=lambda trainer: trainer.remind_problem())

    def stop_callback(self, request, response):
        """Ask the running job to stop; it saves what it has and announces the checkpoint."""
        if not self.busy:
            response.success = False
            response.message = 'nothing to stop: no training or remind is running'
            return response
        self._stop.set()
        response.success = True
        response.message = ri.to_json({'stopping': self._job})
        return response

    def save_callback(self, request, response):
        """Save a checkpoint now and announce it (only while idle)."""
        if self.busy:
            response.success = False
            response.message = f'{self._job} is running: call ~/stop (it saves on stopping)'
            return response
        try:
            path = str(self._build().save())
        except (ValueError, OSError) as error:
            response.success = False
            response.message = f'save failed: {error}'
            return response
        self._announce(path)
        response.success = True
        response.message = ri.to_json({'checkpoint': path})
        return response

    def add_subpolicy_callback(self, request, response):
        """Grow K by one sub-policy (hierarchical agent, while idle)."""
        if self.busy:
            response.success = False
            response.message = f'{self._job} is running: call ~/stop first'
        elif self.get_parameter('agent').value != 'hrl':
            response.success = False
            response.message = "add_subpolicy needs agent 'hrl'"
        else:
            try:
                index = self._build().add_subpolicy()
            except (ValueError, OSError) as error:
                response.success = False
                response.message = f'add_subpolicy failed: {error}'
                return response
            response.success = True
            response.message = ri.to_json({'added_subpolicy': index})
        return response

    def status_callback(self, request, response):
        """State, the last progress report and (while idle) the trainer's status, as JSON."""
        with self._lock:
            progress = dict(self._last_progress)
        status = {'state': self._job or 'idle', 'last_progress': progress,
                  'last_checkpoint': self.last_checkpoint}
        if not self.busy and self.trainer is not None:
            status['trainer'] = self.trainer.status()
        response.success = True
        response.message = ri.to_json(status)
        return response

    def shutdown_worker(self, timeout=10.0):
        """Stop the running job and wait for it (used before destroying the node)."""
        self._stop.set()
        if self._worker is not None:
            self._worker.join(timeout)

    def destroy_node(self):
        """Stop the running job first: the worker must not outlive its node."""
        self.shutdown_worker()
        super().destroy_node()


def _warm_up():
    from hrl_agent.learn.trainers import warm_up
    warm_up()


def main(args=None):
    """Run the trainer node until interrupted."""
    ri.spin_node(TrainerNode, args)


if __name__ == '__main__':
    main()

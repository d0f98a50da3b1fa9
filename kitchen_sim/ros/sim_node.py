"""ROS 2 node that owns the kitchen simulator and steps it in lockstep with the graph."""

import time
import uuid

from geometry_msgs.msg import Pose2D
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from std_msgs.msg import Float32MultiArray, Float64MultiArray, Int32MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from kitchen_sim.env import KitchenEnv
from kitchen_sim.render import render_rgb
from kitchen_sim.ros import protocol as ri
from kitchen_sim.ros import views
from kitchen_sim.ros.lockstep import LockstepSim


MIN_STEP_RATE_HZ = 1e-3  # slower rates are refused: 1e-10 Hz overflows the timer's int64 ns


class SimNode(Node):
    """Publishes observation, reward, pose and episode events; applies the graph's actions.

    One observation is pending at a time; the action message must carry its episode and
    step. Anything else is stale (dropped) or invalid (logged and dropped). The pending
    observation is re-published every ``republish_period_s`` until its action arrives, so a
    peer that restarts picks the rollout up where it stopped.
    """

    def __init__(self, **kwargs):
        kwargs.setdefault('namespace', ri.NAMESPACE)
        super().__init__(ri.SIM_NODE, **kwargs)
        self.declare_parameter('task', 'make_pancakes', ri.descriptor(
            'Task of the next episode (name or id); takes effect at the next reset.'))
        self.declare_parameter('seed', 0, ri.descriptor(
            'Seed of the next episode (used with random_start).', integer_range=(0, 2**31 - 1)))
        self.declare_parameter('step_rate_hz', 0.0, ri.descriptor(
            f'Steps per second; 0 applies each action as soon as it arrives; otherwise at '
            f'least {MIN_STEP_RATE_HZ} (one step per {1 / MIN_STEP_RATE_HZ / 3600:.0f} h).',
            float_range=(0.0, 10000.0)))
        self.declare_parameter('auto_reset', True, ri.descriptor(
            'Start the next episode as soon as one ends (and one at start-up).'))
        self.declare_parameter('random_start', False, ri.descriptor(
            'Start each episode on a random free kitchen cell instead of the layout start.'))
        self.declare_parameter('republish_period_s', 0.2, ri.descriptor(
            'Re-publish the pending observation after this long without its action.',
            float_range=(0.01, 60.0)))
        self.declare_parameter('publish_image', False, ri.descriptor(
            'Publish the rendered frame (sensor_msgs/Image, rgb8) on image after every step.'))
        ri.declare_string_array(self, 'task_files', (
            'Task files (names in config/tasks or paths) added to the shipped tasks; settable '
            'at run time: a file that does not load, or that drops or changes the running '
            'task, is refused and nothing changes.'))
        self.declare_parameter('layout', 'compact_kitchen', ri.descriptor(
            'Layout name or path (fixed at start-up).', read_only=True))
        self.declare_parameter('max_episode_steps', 1000, ri.descriptor(
            'Steps before an episode is truncated (fixed at start-up).',
            integer_range=(1, 1000000), read_only=True))

        param = self.get_parameter
        env = KitchenEnv(task=param('task').value, layout=param('layout').value,
                         extra_tasks=ri.string_array(self, 'task_files'),
                         random_start=param('random_start').value,
                         max_episode_steps=param('max_episode_steps').value)
        self.sim = LockstepSim(env, param('seed').value)
        self.sim.set_task(param('task').value)
        # episode numbers restart at 1 with the node: the run id tells two runs apart
        self.run_id = uuid.uuid4().hex[:12]
        self._buffered = None       # paced mode: the action waiting for the next tick
        self._next_world = None     # a task_files change checked, waiting to be applied
        self._last_publish = 0.0
        self._rate_timer = None
        self.add_on_set_parameters_callback(self._validate_callback)
        self.add_post_set_parameters_callback(self._apply_callback)

        self.obs_pub = self.create_publisher(Float32MultiArray, ri.OBSERVATION_TOPIC,
                                             ri.LOCKSTEP_QOS)
        self.reward_pub = self.create_publisher(Float64MultiArray, ri.REWARD_TOPIC,
                                                ri.WATCH_QOS)
        self.pose_pub = self.create_publisher(Pose2D, ri.POSE_TOPIC, ri.WATCH_QOS)
        self.episode_pub = self.create_publisher(String, ri.EPISODE_TOPIC, ri.EVENT_QOS)
        self.tasks_pub = self.create_publisher(String, ri.TASKS_TOPIC, ri.LATCHED_QOS)
        self._publish_tasks()
        # views for RViz: the map once (latched), the markers and the frame after each step
        self.map_pub = self.create_publisher(OccupancyGrid, views.MAP_TOPIC, ri.LATCHED_QOS)
        self.appliances_pub = self.create_publisher(MarkerArray, views.APPLIANCES_TOPIC,
                                                    ri.LATCHED_QOS)
        self.robot_pub = self.create_publisher(MarkerArray, views.ROBOT_TOPIC, ri.EVENT_QOS)
        self.image_pub = self.create_publisher(Image, views.IMAGE_TOPIC, ri.EVENT_QOS)
        stamp = self.get_clock().now().to_msg()
        self.map_pub.publish(views.occupancy_grid(env.world.layout, stamp))
        self.appliances_pub.publish(views.appliance_array(env.world.layout, stamp))
        self.create_subscription(Int32MultiArray, ri.ACTION_TOPIC, self.action_callback,
                                 ri.LOCKSTEP_QOS)
        self.create_service(Trigger, '~/reset', self.reset_callback)
        self.create_service(Trigger, '~/status', self.status_callback)
        self._republish_timer = self.create_timer(param('republish_period_s').value,
                                                  self.republish_callback)
        rate = param('step_rate_hz').value
        if rate_problem(rate):
            self.get_logger().error(f'{rate_problem(rate)}; running unpaced (step_rate_hz 0)')
            self.set_parameters([Parameter('step_rate_hz', value=0.0)])
            rate = 0.0
        self._set_rate(rate)
        if param('auto_reset').value:
            self._start_episode()

    # --- parameters -----------------------------------------------------------------
    def _validate_callback(self, params):
        values = {p.name: p.value for p in params}
        world = self.sim.env.world
        self._next_world = None
        if 'task_files' in values:
            try:
                world = self.sim.world_with_task_files(values['task_files'], values.get('task'))
            except ValueError as error:
                return SetParametersResult(successful=False,
                                           reason=f'task_files refused, nothing changed: {error}')
        if 'task' in values:
            try:
                world.recipes.task(values['task'])
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
        if 'step_rate_hz' in values and rate_problem(values['step_rate_hz']):
            return SetParametersResult(successful=False,
                                       reason=rate_problem(values['step_rate_hz']))
        if 'task_files' in values:
            self._next_world = world
        return SetParametersResult(successful=True)

    def _apply_callback(self, params):
        if self._next_world is not None:  # before `task`, which may name a new chore
            self.sim.use_world(self._next_world)
            self._next_world = None
            self._publish_tasks()
            self.get_logger().info('tasks now: ' + ', '.join(
                f'{t.id}={t.name}' for t in self.sim.env.world.recipes.tasks))
        for p in params:
            if p.name == 'task':
                self.sim.set_task(p.value)
            elif p.name == 'seed':
                self.sim.set_seed(p.value)
            elif p.name == 'random_start':
                self.sim.env.random_start = p.value
            elif p.name == 'step_rate_hz':
                self._set_rate(p.value)
            elif p.name == 'republish_period_s':
                self._republish_timer.timer_period_ns = int(p.value * 1e9)
                self._republish_timer.reset()
            elif p.name == 'auto_reset' and p.value and not self.sim.pending:
                self._start_episode()

    def _set_rate(self, hz):
        if self._rate_timer is not None:
            self.destroy_timer(self._rate_timer)
            self._rate_timer = None
        if hz > 0:
            self._rate_timer = self.create_timer(1.0 / hz, self.tick_callback)
        elif self._buffered is not None:
            action, self._buffered = self._buffered, None
            self._apply(action)

    # --- episodes and steps ---------------------------------------------------------
    def _start_episode(self):
        self._buffered = None
        event = self.sim.start_episode()
        self.episode_pub.publish(ri.json_message(dict(event, run=self.run_id)))
        self.pose_pub.publish(ri.pose_message(event['cell']))
        self._publish_views(event['cell'])
        self._publish_pending()
        self.get_logger().info(f'episode {event["episode"]} started: task {event["task"]}')

    def _publish_views(self, cell):
        stamp = self.get_clock().now().to_msg()
        self.robot_pub.publish(views.robot_array(cell, stamp))
        if self.get_parameter('publish_image').value:
            env = self.sim.env
            self.image_pub.publish(views.image_message(render_rgb(env.world, env.state), stamp))

    def _publish_tasks(self):
        definitions = self.sim.env.world.recipes.task_definitions()
        self.tasks_pub.publish(ri.json_message(dict(definitions, run=self.run_id)))

    def _publish_pending(self):
        self.obs_pub.publish(ri.pack_observation(self.sim.episode, self.sim.step, self.sim.obs))
        self._last_publish = time.monotonic()

    def action_callback(self, msg):
        """Apply the action of the pending step (or buffer it until the next tick)."""
        try:
            episode, step, action = ri.unpack_index(msg)
        except ValueError as error:
            self.get_logger().error(f'malformed action message {list(msg.data)}: {error}')
            return
        problem = self.sim.check_action(episode, step, action)
        if problem is not None:
            kind, reason = problem
            if kind == 'invalid':
                self.get_logger().error(reason)
            else:
                self.get_logger().debug(reason)
            return
        if self._rate_timer is None:
            self._apply(action)
        elif self._buffered is None:
            self._buffered = action
        else:  # a second action for the step waiting for its tick: the first one stands
            self.get_logger().debug(f'duplicate action for episode {episode} step {step} '
                                    f'ignored: {self._buffered} is waiting for the tick')

    def tick_callback(self):
        """Paced mode: apply the buffered action, at most one per tick."""
        if self._buffered is not None:
            action, self._buffered = self._buffered, None
            self._apply(action)

    def _apply(self, action):
        result = self.sim.apply(action)
        self.reward_pub.publish(ri.pack_reward(result.episode, result.step, result.reward))
        self.pose_pub.publish(ri.pose_message(result.cell))
        self._publish_views(result.cell)
        if result.end is None:
            self._publish_pending()
            return
        self.episode_pub.publish(ri.json_message(dict(result.end, run=self.run_id)))
        self.get_logger().info(
            f'episode {result.episode} ended: task {result.end["task"]}, '
            f'{result.step} steps, return {result.end["return"]:.1f}, '
            f'{"success" if result.end["success"] else "no success"}')
        if self.get_parameter('auto_reset').value:
            self._start_episode()

    def republish_callback(self):
        """Re-publish the pending observation that has waited a whole period."""
        period = self.get_parameter('republish_period_s').value
        if self.sim.pending and self._buffered is None \
                and time.monotonic() - self._last_publish >= period:
            self._publish_pending()

    # --- services -------------------------------------------------------------------
    def reset_callback(self, request, response):
        """Abandon the current episode (if any) and start one with the ``task`` parameter."""
        self._start_episode()
        response.success = True
        response.message = ri.to_json(
            {'episode': self.sim.episode, 'task': self.sim.env.task.name})
        return response

    def status_callback(self, request, response):
        """Episode, step, task and whether an action is awaited, as JSON."""
        response.success = True
        response.message = ri.to_json({
            'run': self.run_id, 'episode': self.sim.episode, 'step': self.sim.step,
            'pending': self.sim.pending,
            'task': self.sim.env.task.name, 'next_task': self.sim.task,
            'tasks': {t.name: t.id for t in self.sim.env.world.recipes.tasks},
            'cell': list(self.sim.env.world.cell(self.sim.env.state))})
        return response


def rate_problem(hz) -> str | None:
    """Why ``step_rate_hz`` cannot be used, or None (0 is unpaced; ROS timers take int64 ns)."""
    if 0 < hz < MIN_STEP_RATE_HZ:
        return (f'step_rate_hz {hz!r} is below {MIN_STEP_RATE_HZ} (use 0 for unpaced): its '
                f'timer period would not fit')
    return None


def main(args=None):
    """Run the simulator node until interrupted."""
    ri.spin_node(SimNode, args)


if __name__ == '__main__':
    main()

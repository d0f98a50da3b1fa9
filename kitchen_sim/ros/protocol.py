"""The kitchen graph's protocol: names, QoS profiles and message packing every node shares.

Every lockstep message is a standard ``std_msgs`` multi-array whose first two numbers are
the episode and the step it belongs to (``layout.data_offset == 2``, the multi-array's own
field for a header before the data); the payload follows. A receiver drops a message that
is malformed, stale or a duplicate by looking at those two numbers.
"""

import fcntl
import json
import os
import pathlib
import time

from geometry_msgs.msg import Pose2D
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, \
    ParameterType
import rclpy
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float32MultiArray, Float64MultiArray, Int32MultiArray, \
    MultiArrayDimension, MultiArrayLayout, String

from kitchen_sim.vocabulary import OBS_SIZE

DISCOVERY_RANGE_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


def localhost_unless_widened(environ=None) -> str:
    """Keep DDS discovery on this host unless the user set ``ROS_AUTOMATIC_DISCOVERY_RANGE``.

    Every executable calls it before ``rclpy.init``: unset, the range behaves like SUBNET
    (the discovery port is bound on every interface). A user widens it by setting the
    variable (``SUBNET``, or ``SYSTEM_DEFAULT`` with ``ROS_STATIC_PEERS``). Returns the range.
    """
    environ = os.environ if environ is None else environ
    return environ.setdefault(DISCOVERY_RANGE_VARIABLE, 'LOCALHOST')


SHARED_MEMORY_DIR = pathlib.Path('/dev/shm')


def remove_dead_shared_memory(folder=SHARED_MEMORY_DIR, min_age_s: float = 10.0) -> list:
    """Delete the Fast DDS shared-memory files whose owning process has died; their names.

    Fast DDS keeps each segment and port next to a lock file (``<name>_el`` or ``_sl``) that
    its owner holds while alive. A SIGKILLed process cannot remove them, so they pile up; a
    lock file nobody holds marks such leftovers. Lock files younger than ``min_age_s`` are
    left alone: a process starting beside this one may not have taken its lock yet. Every
    executable calls this at start-up.
    """
    removed = []
    try:
        locks = sorted(p for p in folder.glob('fastrtps_*') if p.name[-3:] in ('_el', '_sl'))
    except OSError:
        return removed
    now = time.time()
    for lock in locks:
        try:
            if now - lock.stat().st_mtime < min_age_s:
                continue
            with open(lock, 'ab') as stream:
                fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)  # fails while the owner lives
        except OSError:
            continue
        segment = lock.with_name(lock.name[:-3])
        for path in (lock, segment, folder / f'sem.{segment.name}_mutex'):
            try:
                path.unlink()
                removed.append(path.name)
            except FileNotFoundError:
                pass
            except OSError:
                break
    return removed


def spin_node(make_node, args=None):
    """The ``main`` of every node executable.

    Discovery kept on localhost unless widened, the shared memory of dead Fast DDS processes
    removed, ``rclpy.init``, ``make_node()`` spun until Ctrl-C or shutdown, then the node
    destroyed and rclpy shut down.
    """
    localhost_unless_widened()
    remove_dead_shared_memory()
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


NAMESPACE = '/kitchen'

# Topics, relative to the namespace.
OBSERVATION_TOPIC = 'observation'       # Float32MultiArray [episode, step, 29 numbers]
REWARD_TOPIC = 'reward'                 # Float64MultiArray [episode, step, reward]
POSE_TOPIC = 'pose'                     # geometry_msgs/Pose2D (grid cell; theta 0)
EPISODE_TOPIC = 'episode'               # String, JSON episode start / end events
SUBPOLICY_TOPIC = 'subpolicy'           # Int32MultiArray [episode, step, k]
ACTION_TOPIC = 'action'                 # Int32MultiArray [episode, step, action]
PROGRESS_TOPIC = 'training/progress'    # String, JSON progress of the trainer
CHECKPOINT_TOPIC = 'checkpoint_updated'  # String, path of a freshly saved checkpoint
TASKS_TOPIC = 'tasks'                   # String, JSON task definitions of the simulator

SIM_NODE = 'sim_node'
MASTER_NODE = 'master_node'
SUBPOLICY_NODE = 'subpolicy_node'
TRAINER_NODE = 'trainer_node'

HEADER = 2  # episode, step

# Lockstep traffic: reliable, so a step is never silently dropped; keep-last 10, a few
# steps of slack for a receiver that is briefly busy; volatile, because an observation
# that was pending before a node joined is re-published by the simulator anyway.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
# Reward and pose, for watchers: reliable, keep-last 1000 (a whole episode), so a watcher
# that falls behind by up to an episode still sees every step; volatile.
WATCH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Episode events and training progress: reliable and deeper (100), so a slow watcher
# still sees every episode end; volatile, a late watcher wants news, not history.
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# The latest checkpoint: reliable, keep-last 1, transient-local, so that a master or
# executor started (or restarted) after a save still learns of the newest weights; the
# same for the map, which a viewer started late must still get.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
CHECKPOINT_QOS = LATCHED_QOS


def _layout(label, size):
    return MultiArrayLayout(
        dim=[MultiArrayDimension(label=label, size=size, stride=size)], data_offset=HEADER)


_OBS_LAYOUT = _layout('observation', OBS_SIZE)
_INT_LAYOUTS = {name: _layout(name, 1) for name in ('action', 'subpolicy')}
_REWARD_LAYOUT = _layout('reward', 1)


def pack_observation(episode, step, obs):
    """Observation message: ``[episode, step, obs...]`` (floats, exact for integers)."""
    msg = Float32MultiArray(layout=_OBS_LAYOUT)
    msg.data = [float(episode), float(step)] + [float(v) for v in obs]
    return msg


def unpack_observation(msg):
    """``(episode, step, obs list)`` of an observation message; ValueError if malformed."""
    data = msg.data
    if len(data) != HEADER + OBS_SIZE:
        raise ValueError(f'observation message has {len(data)} numbers, expected '
                         f'{HEADER + OBS_SIZE} (episode, step, {OBS_SIZE} observation values)')
    episode, step = _header(data[0], data[1])
    return episode, step, data[HEADER:]


def pack_index(kind, episode, step, value):
    """``Int32MultiArray [episode, step, value]``; ``kind`` is 'action' or 'subpolicy'."""
    msg = Int32MultiArray(layout=_INT_LAYOUTS[kind])
    msg.data = [int(episode), int(step), int(value)]
    return msg


def unpack_index(msg):
    """``(episode, step, value)`` of an action or sub-policy message; ValueError if malformed."""
    data = msg.data
    if len(data) != HEADER + 1:
        raise ValueError(f'message has {len(data)} numbers, expected 3 (episode, step, value)')
    episode, step = _header(data[0], data[1])
    return episode, step, int(data[2])


def pack_reward(episode, step, reward):
    """``Float64MultiArray [episode, step, reward]``; ``step`` counts the actions applied."""
    msg = Float64MultiArray(layout=_REWARD_LAYOUT)
    msg.data = [float(episode), float(step), float(reward)]
    return msg


def unpack_reward(msg):
    """``(episode, step, reward)`` of a reward message; ValueError if malformed."""
    data = msg.data
    if len(data) != HEADER + 1:
        raise ValueError(f'reward message has {len(data)} numbers, expected 3')
    episode, step = _header(data[0], data[1])
    return episode, step, float(data[2])


def pose_message(cell):
    """The robot's grid cell as a ``Pose2D`` (x, y in cells; the robot has no heading)."""
    return Pose2D(x=float(cell[0]), y=float(cell[1]), theta=0.0)


def to_json(payload):
    """``payload`` as compact, key-sorted JSON (service answers, event messages)."""
    return json.dumps(payload, sort_keys=True, default=_plain)


def _plain(value):
    """JSON form of numpy scalars and arrays (and, as a last resort, ``str``)."""
    if hasattr(value, 'tolist'):
        return value.tolist()
    return str(value)


def json_message(payload):
    """A ``std_msgs/String`` holding ``payload`` as JSON."""
    return String(data=to_json(payload))


def _header(episode, step):
    if not (float(episode).is_integer() and float(step).is_integer()) \
            or episode < 0 or step < 0:
        raise ValueError(f'episode and step must be non-negative integers, got '
                         f'{episode!r}, {step!r}')
    return int(episode), int(step)


def descriptor(description, integer_range=None, float_range=None, read_only=False):
    """A ``ParameterDescriptor``; ranges are ``(low, high)`` pairs, both included."""
    desc = ParameterDescriptor(description=description, read_only=read_only)
    if integer_range is not None:
        desc.integer_range = [IntegerRange(from_value=integer_range[0],
                                           to_value=integer_range[1], step=1)]
    if float_range is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]),
                                                        to_value=float(float_range[1]),
                                                        step=0.0)]
    return desc


def declare_string_array(node, name: str, description: str):
    """Declare a string-array parameter whose default is the empty list.

    rclpy types an empty default list as a byte array, which then refuses strings; the
    parameter is declared by type instead and reads as ``[]`` until set.
    """
    node.declare_parameter(name, Parameter.Type.STRING_ARRAY, ParameterDescriptor(
        description=description, type=ParameterType.PARAMETER_STRING_ARRAY))


def string_array(node, name: str) -> list:
    """The value of a parameter declared by :func:`declare_string_array`."""
    try:
        return list(node.get_parameter(name).value)
    except ParameterUninitializedException:
        return []

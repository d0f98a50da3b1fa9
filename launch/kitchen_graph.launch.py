"""Launch the kitchen graph: ``ros2 launch kitchen_sim kitchen_graph.launch.py checkpoint:=...``.

Arguments: ``checkpoint`` (policy file), ``task``, ``step_rate_hz``, ``trainer`` (true also
starts the trainer node). Parameters not given come from ``config/ros/*.yaml``. Discovery
stays on localhost unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set by the caller.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Simulator, master, executor (and optionally trainer) in the ``/kitchen`` namespace."""
    config = os.path.join(get_package_share_directory('kitchen_sim'), 'config', 'ros')
    checkpoint = LaunchConfiguration('checkpoint')

    def node(executable, extra=None, **kwargs):
        params = [os.path.join(config, f'{executable}.yaml')] + ([extra] if extra else [])
        return Node(package='kitchen_sim', executable=executable, namespace='kitchen',
                    name=executable, parameters=params, output='screen', **kwargs)

    return LaunchDescription([
        # discovery stays on this host unless the caller's environment widens it
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', EnvironmentVariable(
            'ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST')),
        DeclareLaunchArgument('checkpoint', default_value='runs/trainer_node/checkpoint.pt'),
        DeclareLaunchArgument('task', default_value='make_tea'),
        DeclareLaunchArgument('step_rate_hz', default_value='0.0'),
        DeclareLaunchArgument('trainer', default_value='false'),
        node('sim_node', {'task': LaunchConfiguration('task'),
                          'step_rate_hz': LaunchConfiguration('step_rate_hz')}),
        node('master_node', {'checkpoint': checkpoint}),
        node('subpolicy_node', {'checkpoint': checkpoint}),
        node('trainer_node', condition=IfCondition(LaunchConfiguration('trainer'))),
    ])

"""Launch driver_node alone in a real ROS 2 install.

`ros2 launch nonplanar_sim_bridge driver.launch.py [namespace:=ego] [params_file:=...]`.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('nonplanar_sim_bridge'), 'config', 'driver_node.yaml')
    return LaunchDescription(
        [
            DeclareLaunchArgument('namespace', default_value='ego'),
            DeclareLaunchArgument('params_file', default_value=default_params),
            DeclareLaunchArgument('use_sim_time', default_value='true'),
            Node(
                package='nonplanar_sim_bridge',
                executable='driver_node',
                name='driver_node',
                namespace=LaunchConfiguration('namespace'),
                parameters=[LaunchConfiguration('params_file'), {'use_sim_time': LaunchConfiguration('use_sim_time')}],
                output='screen',
            ),
        ]
    )

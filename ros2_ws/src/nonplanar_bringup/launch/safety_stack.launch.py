"""The safety stack alone in a real ROS 2 install: road_map_node + safety_node + ebd_node, no simulator, no driver.

`ros2 launch nonplanar_bringup safety_stack.launch.py [namespace:=ego] [use_sim_time:=false] [road:=uturn]
[road_params:=''] [road_model:=nonplanar] [odom_topic:=odom] [imu_topic:=imu] [brake_pedal_topic:=driver/brake_pedal]
[road_map_params_file:=...] [safety_params_file:=...] [ebd_params_file:=...]`

For a vehicle stack that publishes odometry, IMU and the driver's brake pedal itself (docs/integration.md). The
nodes come from nonplanar_bringup.graph.safety_stack, the description ``nonplanar-launch --safety-only``
starts on the PyPI setup: each with its shipped parameter file (or the one given), the road on road_map_node,
the road model on safety_node, ``use_sim_time`` on all three, and the respawn of the graph (safety_node and
ebd_node are restarted when their process ends). ``*_topic`` remap the three inputs, relative to the namespace
unless they start with ``/``: e.g. ``odom_topic:=/localization/odometry``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from nonplanar_bringup.graph import safety_stack
from nonplanar_bringup.launch_support import graph_node

#: Launch argument -> the contract topic name it remaps (nonplanar_msgs_py.contract.TOPICS: odom, imu, brake_pedal).
INPUT_REMAPS = {'odom_topic': 'odom', 'imu_topic': 'imu', 'brake_pedal_topic': 'driver/brake_pedal'}
#: Launch argument of each node's parameter file (default: the shipped one).
PARAMS_FILE_ARGS = {
    'road_map_node': 'road_map_params_file',
    'safety_node': 'safety_params_file',
    'ebd_node': 'ebd_params_file',
}


def _nodes(context):
    arg = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    specs = safety_stack(
        road=arg('road'),
        road_params=arg('road_params'),
        road_model=arg('road_model'),
        use_sim_time=arg('use_sim_time').lower() == 'true',
    )
    remappings = [(topic, arg(name)) for name, topic in INPUT_REMAPS.items() if arg(name) != topic]
    return [graph_node(spec, arg('namespace'), arg(PARAMS_FILE_ARGS[spec.name]) or None, remappings) for spec in specs]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument('namespace', default_value='ego'),
            DeclareLaunchArgument('use_sim_time', default_value='false'),
            DeclareLaunchArgument('road', default_value='uturn'),
            DeclareLaunchArgument('road_params', default_value=''),
            DeclareLaunchArgument('road_model', default_value='nonplanar'),
            *(DeclareLaunchArgument(name, default_value=topic) for name, topic in INPUT_REMAPS.items()),
            *(DeclareLaunchArgument(name, default_value='') for name in PARAMS_FILE_ARGS.values()),
            OpaqueFunction(function=_nodes),
        ]
    )

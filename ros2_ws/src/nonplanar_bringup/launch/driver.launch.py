"""Launch driver_node alone in a real ROS 2 install.

`ros2 launch nonplanar_bringup driver.launch.py [namespace:=ego] [params_file:=...] [use_sim_time:=...]`
"""

from nonplanar_bringup.launch_support import single_node_launch


def generate_launch_description():
    return single_node_launch('nonplanar_sim_bridge', 'driver_node', 'driver_node.yaml')

#!/bin/bash
# Source the apt ROS install, then the workspace overlay, then run the command.
set -e
source /opt/ros/jazzy/setup.bash
source /opt/nonplanar_safety/ros2_ws/install/setup.bash
exec "$@"

#!/bin/bash
# Source ROS 2 and the workspace, then run the command (a node, ros2 launch, ros2 bag, ...).
set -e
source /opt/ros/jazzy/setup.bash
source /ros_ws/install/setup.bash
exec "$@"

#!/bin/sh
# Source ROS and the workspace, then run the command.
set -e
. /opt/ros/jazzy/setup.sh
. /ws/install/setup.sh
exec "$@"

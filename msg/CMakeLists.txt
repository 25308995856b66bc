cmake_minimum_required(VERSION 3.8)
project(tapnet_interfaces)

# Builds with colcon on a full Jazzy install, and with plain cmake against the PyPI wheels
# (tools/ros_setup.py: CMAKE_PREFIX_PATH and CMAKE_INSTALL_PREFIX are the virtual environment).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/DetectedBox.msg"
  "msg/PrecedenceEdge.msg"
  "msg/SourceScene.msg"
  "msg/EMS.msg"
  "msg/ContainerState.msg"
  "msg/PickPlan.msg"
  "msg/PlacedBox.msg"
  "msg/CellState.msg"
  "msg/GroundTruth.msg"
  "msg/MeasuredBoxes.msg"
  "srv/GetNextPick.srv"
  "srv/ResetScene.srv"
  "srv/Capture.srv"
  "srv/TeleportBox.srv"
  "srv/PresentHeldBox.srv"
  "srv/SwapContainer.srv"
  "srv/CheckGrasps.srv"
  "action/ExecutePickPlace.action"
  "action/ExecuteTrajectory.action"
  DEPENDENCIES geometry_msgs std_msgs action_msgs builtin_interfaces trajectory_msgs sensor_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tapnet_sim</name>
  <version>0.1.0</version>
  <description>pybullet packing cell: casually stacked boxes, containers, two RGBD cameras, UR5e with suction.</description>
  <maintainer email="maintainers@tapnet.dev">tapnet maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>tapnet_policy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>tapnet_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

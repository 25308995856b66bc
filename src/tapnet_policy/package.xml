<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tapnet_policy</name>
  <version>0.1.0</version>
  <description>TAP-Net++ packing policy (paper sec. 3.2, 4): the TAP environment, stability, generators, metrics, benchmark, baselines, training.</description>
  <maintainer email="maintainers@tapnet.dev">tapnet maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>tapnet_perception</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>tapnet_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>qdp_ros2cli</name>
  <version>0.1.0</version>
  <description>qdp's `ros2` command for the pip install (no ros2cli there): run, pkg, topic, node, interface, param, action, service and bag verbs built on rclpy and rosbags.</description>
  <maintainer email="qdp@example.com">qdp maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>qdp_common</exec_depend>
  <exec_depend>qdp_bringup</exec_depend>
  <exec_depend>qdp_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosidl_parser</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

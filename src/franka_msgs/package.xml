<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>franka_msgs</name>
  <version>0.1.0</version>
  <description>qdp's copy of franka_msgs' gripper interfaces (franka_ros2, jazzy): the Grasp, Move and Homing actions of franka_gripper and GraspEpsilon, with the same names and fields, built only where franka_msgs is not installed.</description>
  <maintainer email="qdp@example.com">qdp maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

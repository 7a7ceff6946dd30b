# qdp's copy of the franka_gripper interfaces of franka_msgs (frankarobotics/franka_ros2, jazzy branch): the same
# package and type names and the same fields, so qdp's nodes talk to a real franka_gripper node and franka_ros2's
# clients to the sim. Only the gripper's types; scripts/setup.sh does not build this package when a franka_msgs is
# installed already (a sourced ROS 2 with franka_ros2).
cmake_minimum_required(VERSION 3.8)
project(franka_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GraspEpsilon.msg"
  "action/Grasp.action"
  "action/Homing.action"
  "action/Move.action"
  DEPENDENCIES action_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

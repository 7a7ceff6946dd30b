cmake_minimum_required(VERSION 3.8)
project(qdp_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PrimitiveGoal.msg"
  "msg/PrimitiveStatus.msg"
  "msg/EpisodeState.msg"
  "msg/PolicyEpisodeEnd.msg"
  "msg/ClothCoverage.msg"
  "srv/ResetEpisode.srv"
  "action/ExecutePrimitive.action"
  DEPENDENCIES action_msgs builtin_interfaces geometry_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

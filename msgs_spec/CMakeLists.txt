cmake_minimum_required(VERSION 3.16)
project(pathsc_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SemanticPacket.msg"
  "msg/DeltaCommand.msg"
  "msg/PlanStats.msg"
  "msg/ReceivedMap.msg"
  DEPENDENCIES std_msgs sensor_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

# tf2_msgs/msg/TFMessage, the upstream definition (ros2/geometry2, Jazzy), built here because
# no ros-jazzy-tf2-msgs wheel exists: the same definition gives the same type hash, so tf2
# and Foxglove read /tf and /tf_static from this package as from the upstream one. Only the
# message /tf and /tf_static carry; upstream's TF2Error, FrameGraph and LookupTransform are
# left out (they do not change TFMessage's hash).
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

# Only TFMessage, the type of /tf and /tf_static, with the upstream definition (the field list
# is what the RIHS01 type hash covers): built here only where no system ROS provides tf2_msgs
# (scripts/setup.sh decides). The upstream package also holds TF2Error and the LookupTransform
# action, which nothing in fourwia uses.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

# The uhp records as a ROS 2 interface package: copy this directory into a
# colcon workspace's src/ and `colcon build --packages-select uhp_msgs`.
# The .msg files are generated from the record layouts (crates/uhp-ros2);
# type_hashes.txt lists the RIHS01 hashes rosidl computes for them, which
# are those in uhp-bridge's key expressions.
cmake_minimum_required(VERSION 3.8)
project(uhp_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Estimate.msg"
  "msg/Diagnostics.msg"
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

<?xml version="1.0"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.9</version>
  <description>tf2 messages: TFMessage (the /tf and /tf_static topics). Built from the upstream definitions by semantic_vtr's set-up where the ROS
  install lacks the package (the PyPI ROS wheels).</description>
  <maintainer email="maintainers@semantic-vtr.invalid">semantic_vtr maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

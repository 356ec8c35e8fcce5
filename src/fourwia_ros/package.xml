<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fourwia_ros</name>
  <version>0.1.0</version>
  <description>The rclpy glue of the fourwia nodes: node base, QoS profiles, /diagnostics helpers, wire codecs (messages and raw CDR), the input gate, stamp sync.</description>
  <maintainer email="fourwia@example.com">fourwia maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- exactly what fourwia_ros/ imports (cdr.py also loads the nested types of the messages it
       is given, e.g. std_msgs/Header, through the message packages' own dependencies) -->
  <exec_depend>fourwia_model</exec_depend>
  <exec_depend>fourwia_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <!-- /tf, /tf_static (fourwia_ros.frames); src/tf2_msgs where no ROS install has it -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fourwia_ftc</name>
  <version>0.1.0</version>
  <description>Fault-tolerant controller: reference model, sliding-mode high-level control, OSQP control allocation, fault memory, sample pairing, safe command, and the controller node.</description>
  <maintainer email="fourwia@example.com">fourwia maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- exactly what the code imports (the nodes: rclpy + messages; the cores: model, numpy, osqp) -->
  <exec_depend>fourwia_model</exec_depend>
  <exec_depend>fourwia_ros</exec_depend>
  <exec_depend>fourwia_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-osqp</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

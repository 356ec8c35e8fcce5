<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fourwia_can</name>
  <version>0.1.0</version>
  <description>The hardware bridge: the vehicle CAN (fourwia.dbc: in-wheel motor inverters, steering angle, IMU, vehicle speed, driver input), an AUTOSAR-E2E-style codec with input supervision and the command path (pure), and can_bridge_node, which publishes what plant_node publishes and drives the inverters. Onboard: never imports the simulator.</description>
  <maintainer email="fourwia@example.com">fourwia maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>fourwia_msgs</exec_depend>
  <exec_depend>fourwia_model</exec_depend>
  <exec_depend>fourwia_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-cantools</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

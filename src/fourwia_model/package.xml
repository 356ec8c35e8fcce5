<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fourwia_model</name>
  <version>0.1.0</version>
  <description>Pure-Python vehicle model shared by the onboard nodes and the simulator: nominal parameters and their loader, the Magic Formula tire, the one kinematics (eqs. 3, 6-9, load transfer), sample and diagnosis contract types, actuator conversions. No rclpy, no message packages.</description>
  <maintainer email="fourwia@example.com">fourwia maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fourwia_plant</name>
  <version>0.1.0</version>
  <description>The simulated 4WIA electric vehicle (the vehicle side of the graph in simulation): 3-DOF body with four wheel-spin dynamics and load transfer, motor faults, sensors, scenarios, driver model, the in-process PlantSim and plant_node. Not installed on a car.</description>
  <maintainer email="fourwia@example.com">fourwia maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>fourwia_msgs</exec_depend>
  <exec_depend>fourwia_model</exec_depend>
  <exec_depend>fourwia_ros</exec_depend>
  <exec_depend>fourwia_can</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

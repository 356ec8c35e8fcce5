<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fourwia_eval</name>
  <version>0.1.0</version>
  <description>Off-board evaluation: the in-process closed loop (plant + diagnosis + controller cores), scoring, diagnosis runs and grids, plots, fault campaigns on Dask distributed.</description>
  <maintainer email="fourwia@example.com">fourwia maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fourwia_model</exec_depend>
  <exec_depend>fourwia_plant</exec_depend>
  <exec_depend>fourwia_diagnosis</exec_depend>
  <exec_depend>fourwia_ftc</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>rclpy</test_depend>
  <test_depend>fourwia_ros</test_depend>
  <test_depend>python3-osqp</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fourwia_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the fourwia graph as processes, rosbag2-compatible MCAP recording, replay and reports.</description>
  <maintainer email="fourwia@example.com">fourwia maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- replay publishes /clock (rosgraph_msgs/Clock, loaded by type name) -->
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>fourwia_model</exec_depend>
  <exec_depend>fourwia_msgs</exec_depend>
  <exec_depend>fourwia_ros</exec_depend>
  <exec_depend>fourwia_plant</exec_depend>
  <exec_depend>fourwia_eval</exec_depend>
  <!-- the node executables bringup and rediagnose start -->
  <exec_depend>fourwia_diagnosis</exec_depend>
  <exec_depend>fourwia_ftc</exec_depend>
  <exec_depend>fourwia_can</exec_depend>
  <!-- ros2 launch fourwia_bringup fourwia.launch.yaml on a full ROS install (not installable
       here: fourwia_bringup.launchfile reads the file instead) -->
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>launch_yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip: mcap (requirements/python.txt; brings zstandard and lz4 for chunk compression) -->
  <exec_depend>python3-mcap</exec_depend>
  <!-- the live view's WebSocket server (pip: foxglove-sdk) -->
  <exec_depend>python3-foxglove-sdk</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- the independent reader the bag tests check against (pip: mcap-ros2-support) -->
  <test_depend>python3-mcap-ros2-support</test_depend>
  <test_depend>diagnostic_msgs</test_depend>
  <!-- the live view test's WebSocket client (pip: websockets) -->
  <test_depend>python3-websockets</test_depend>
  <test_depend>tf2_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

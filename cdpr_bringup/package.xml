<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cdpr_bringup</name>
  <version>0.1.0</version>
  <description>Robot and parameter YAML, launch files, scenarios, the cell runner, rosbag record/replay/offline analysis, rerun views and the paper's figures.</description>
  <maintainer email="dev@cdpr-cell.invalid">CDPR collision cell developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>cdpr_msgs_py</exec_depend>
  <exec_depend>cdpr_control</exec_depend>
  <exec_depend>cdpr_collision</exec_depend>
  <exec_depend>cdpr_hw_bridge</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>rerun-sdk-pip</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cdpr_hw_bridge</name>
  <version>0.1.0</version>
  <description>Hardware bridge lifecycle node with a mock-hardware physics backend (CRAFT under human contact) and a UDP real-time-target backend; watchdog and safe hold.</description>
  <maintainer email="dev@cdpr-cell.invalid">CDPR collision cell developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>cdpr_msgs_py</exec_depend>
  <exec_depend>cdpr_control</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

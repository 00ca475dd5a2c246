<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cp_sim</name>
  <version>0.1.0</version>
  <description>Vehicle-bridge interaction simulator (FE beam, quarter car, ISO 8608 road, rigid-disk wheel, Newmark-beta) with the bridge_pass node and the modes/study tools.</description>
  <maintainer email="cp-monitor@example.com">CP drive-by monitor developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>cp_msgs_py</exec_depend>
  <exec_depend>cp_estimator</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cp_estimator</name>
  <version>0.1.0</version>
  <description>Contact-point response estimation (Eq. 5/6), frequency identification, the live estimator node, the MCAP recorder and offline replay.</description>
  <maintainer email="cp-monitor@example.com">CP drive-by monitor developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>cp_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags and mcap come from PyPI (requirements.txt); no rosdep key -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quadsim</name>
  <version>0.1.0</version>
  <description>The quadsim command: direct loop, launcher, bag recorder and reader, analysis.</description>
  <maintainer email="quadsim@example.org">Quadsim developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>quad_common</exec_depend>
  <exec_depend>quad_ros</exec_depend>
  <exec_depend>quad_dynamics</exec_depend>
  <exec_depend>quad_sensors</exec_depend>
  <exec_depend>quad_reference</exec_depend>
  <exec_depend>quad_position_ctrl</exec_depend>
  <exec_depend>quad_attitude_ctrl</exec_depend>
  <exec_depend>quad_rotorpy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>mcap</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

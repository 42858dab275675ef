<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quad_sensors</name>
  <version>0.1.0</version>
  <description>Simulated IMU, barometer, GPS and motion-capture sensors and their ROS 2 node.</description>
  <maintainer email="quadsim@example.org">Quadsim developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>quad_common</exec_depend>
  <exec_depend>quad_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

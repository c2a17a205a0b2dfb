<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nonplanar_msgs_py</name>
  <version>0.1.0</version>
  <description>Topic contract of nonplanar-safety: topic names, message types, QoS profiles, frames, units and validating codecs over standard common_interfaces messages.</description>
  <maintainer email="maintainers@nonplanar-safety.dev">nonplanar-safety maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- What the package's Python files import, one key each (tests/test_manifests.py checks it) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

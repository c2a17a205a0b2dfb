<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nonplanar_safety</name>
  <version>0.1.0</version>
  <description>Predictive braking on nonplanar roads: road surfaces, operating limits, SOCP safety planner, EBD, and their ROS 2 nodes.</description>
  <maintainer email="maintainers@nonplanar-safety.dev">nonplanar-safety maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- What the package's Python files and launch files import, one key each (tests/test_manifests.py) -->
  <exec_depend>nonplanar_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- osqp, clarabel, mcap, zstandard have no rosdep keys: pip, pinned in requirements/runtime.txt -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

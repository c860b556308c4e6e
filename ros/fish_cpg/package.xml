<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_cpg</name>
  <version>0.1.0</version>
  <description>The general kinematic model of the robotic fish (CPG oscillator, travelling body wave, the motion table, the link-by-link chain fit) and the cpg node, fish-cpg, that publishes joint targets.</description>
  <maintainer email="maintainers@users.noreply.robofish.example">robofish maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

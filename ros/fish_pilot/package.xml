<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_pilot</name>
  <version>0.1.0</version>
  <description>The closed loop of the robotic fish: pose filter, heading controller, (integral) LOS guidance, goals and paths, keep-in-tank, and the pilot node, fish-pilot.</description>
  <maintainer email="maintainers@users.noreply.robofish.example">robofish maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_msgs_py</exec_depend>
  <exec_depend>fish_cpg</exec_depend>
  <exec_depend>fish_dynamics_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

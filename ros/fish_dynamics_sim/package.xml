<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_dynamics_sim</name>
  <version>0.1.0</version>
  <description>The N-link hydrodynamic model of the robotic fish with PD joints, its stiff integrator, a virtual overhead camera, offline tools (simulate, sweep, fit, optimize) and the sim node, fish-sim.</description>
  <maintainer email="maintainers@users.noreply.robofish.example">robofish maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_msgs_py</exec_depend>
  <exec_depend>fish_cpg</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_servo_driver</name>
  <version>0.1.0</version>
  <description>The servo driver of the robotic fish: Pololu Maestro and Lynxmotion SSC-32 protocols, per-joint calibration, a serial link with reconnect, a board emulator on a pseudo-terminal (fish-servo-emulator) and the driver node, fish-servo-driver.</description>
  <maintainer email="maintainers@users.noreply.robofish.example">robofish maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-serial</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

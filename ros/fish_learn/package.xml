<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_learn</name>
  <version>0.1.0</version>
  <description>The learned pilot's gymnasium environments (FishGoto, FishHeading, FishPath and a vectorised one on the batched simulator) and fish learn (PPO, stable-baselines3); the policies it writes fly in fish_pilot with numpy alone.</description>
  <maintainer email="maintainers@users.noreply.robofish.example">robofish maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_msgs_py</exec_depend>
  <exec_depend>fish_cpg</exec_depend>
  <exec_depend>fish_dynamics_sim</exec_depend>
  <exec_depend>fish_pilot</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ftc_control</name>
  <version>0.1.0</version>
  <description>Observer-based finite-time tracking control for robot manipulators whose joint
    velocities are not measured: finite-time and sliding-mode velocity observers, finite-time
    controllers, a plant simulator (the paper's two-link arm or any URDF robot), and MCAP bag recording and playback.</description>
  <maintainer email="ftc-control@example.org">ftc_control developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <!-- robot models from URDF (ros-jazzy-pinocchio); the Panda scenario's URDF -->
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>example-robot-data</exec_depend>
  <!-- mujoco: pip (engine: mujoco of plant_simulator), as numba and the bag libraries -->
  <!-- not in rosdep's base keys: installed with pip (see README) -->
  <!-- numba, mcap, mcap-ros2-support, rosbags -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

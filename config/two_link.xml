<!--
  The two-link planar arm of Section 5, eq. (49), of "Observer-Based Finite-Time Control for
  Robotic Manipulators with Uncertainties", as an MJCF model, written the way MuJoCo users
  write theirs: default classes in an included file, a mesh for the picture, collision
  capsules, position servos and a keyframe. The inertials are those of two_link.urdf (its
  comment maps them to the minimum parameters p1..p4 of (49)); both joints turn about z, so
  with gravity along -z the arm is horizontal, as in (49).

  plant_simulator with engine: mujoco and mjcf_path: two_link.xml switches the servos off
  (the controller's torque is the only drive) and keeps the file's dynamics. The collision
  capsules of the two links never touch each other (adjacent bodies), so no contact acts.
-->
<mujoco model="two_link">
  <compiler angle="radian" meshdir="two_link_mjcf" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4"/>
  <include file="two_link_mjcf/defaults.xml"/>
  <asset>
    <mesh name="link1_mesh" file="link.obj" scale="0.2 0.04 0.04"/>
    <mesh name="link2_mesh" file="link.obj" scale="0.15 0.03 0.03"/>
  </asset>
  <worldbody>
    <body name="link1" childclass="arm">
      <inertial mass="1.0" pos="0.05 0 0" diaginertia="0.0001 0.0073 0.0073"/>
      <joint name="joint1"/>
      <geom class="visual" mesh="link1_mesh"/>
      <geom class="collision" fromto="0 0 0 0.2 0 0" size="0.02"/>
      <body name="link2" pos="0.2 0 0">
        <inertial mass="0.75" pos="-0.01 0.054 0" diaginertia="0.00002 0.000338 0.000338"/>
        <joint name="joint2"/>
        <geom class="visual" mesh="link2_mesh"/>
        <geom class="collision" fromto="0 0 0 0.15 0 0" size="0.015"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="servo1" joint="joint1" kp="50" kv="2" forcerange="-100 100"/>
    <position name="servo2" joint="joint2" kp="50" kv="2" forcerange="-100 100"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.2 0.2"/>
  </keyframe>
</mujoco>

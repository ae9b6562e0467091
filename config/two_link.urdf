<?xml version="1.0"?>
<!--
  The two-link planar arm of Section 5, eq. (49), of "Observer-Based Finite-Time Control for
  Robotic Manipulators with Uncertainties", as a URDF. Both joints turn about z, so with
  gravity along -z the arm is horizontal (G = 0), as in (49). Friction is not in the URDF: the
  params file gives it per joint (viscous_friction, coulomb_friction).

  Mapping of the minimum inertia parameters p1..p4 of (49) (kg m^2) to link masses and
  inertias (one choice of many; this one keeps both links' kinematics fixed):
    link 1 of length l1 = joint 2's offset along x; link 2 of mass m2 with centre of mass
    (cx, cy, 0) in its frame and inertia izz2 about it; link 1's inertia I1 about joint 1:
      p1 = I1 + m2 l1^2        p2 = izz2 + m2 (cx^2 + cy^2)
      p3 = m2 l1 cx            p4 = m2 l1 cy
  (from the kinetic energy: M11 = p1 + p2 + 2 p3 cos q2 - 2 p4 sin q2, M12 = p2 + p3 cos q2
   - p4 sin q2, M22 = p2, the M of (49)). Section 5's actual values p = (0.0398, 0.0026,
  -0.0015, 0.0081) with l1 = 0.2 m and m2 = 0.75 kg give cx = -0.01 m, cy = 0.054 m,
  izz2 = 0.0026 - 0.75 (0.01^2 + 0.054^2) = 0.000338, and I1 = 0.0398 - 0.03 = 0.0098, which
  link 1 (1 kg, centre of mass 0.05 m out) has as izz1 = 0.0098 - 1 * 0.05^2 = 0.0073.
  The inertias about x and y do not enter the planar dynamics; they are chosen physically
  valid (a rod along x). config/oftc1_urdf.yaml gives the estimated parameters as a changed
  inertial of both links (nominal_model.links).

  For drawing only (Foxglove's 3D panel, the report's arm strip; no dynamics): each link has
  a <visual> rod, and link 2 ends at the massless frame link2_tip, 0.2 m out along its x
  (the paper gives no link lengths; l2 = l1 here). Pinocchio merges the fixed joint without
  changing M, C or G. No materials: the layouts colour the plant's arm and the reference arm.
-->
<robot name="two_link">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
    </visual>
  </link>
  <joint name="joint1" type="continuous">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="100.0" velocity="0.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0073" iyz="0" izz="0.0073"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.2"/></geometry>
    </visual>
  </link>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="100.0" velocity="0.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="-0.01 0.054 0" rpy="0 0 0"/>
      <mass value="0.75"/>
      <inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.000338" iyz="0" izz="0.000338"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.012" length="0.2"/></geometry>
    </visual>
  </link>
  <joint name="link2_tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="link2_tip"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
  <link name="link2_tip"/>
</robot>

<?xml version="1.0"?>
<!-- the inertials identified by ftc identify on ur-20_02_12-50sec_12harm.csv -->
<!-- ftc-identify: URDF inertials before identification {"inertials": {"forearm_link": [3.87, 0.0, 0.0, 0.2855, 0.110590365764, 0.0, 0.0, 0.110590365764, 0.0, 0.010884375], "shoulder_link": [7.778, 0.0, 0.0, 0.0, 0.0314743125769, 0.0, 0.0, 0.0314743125769, 0.0, 0.021875625], "upper_arm_link": [12.93, 0.0, 0.0, 0.3065, 0.42307374077, 0.0, 0.0, 0.42307374077, 0.0, 0.036365625], "wrist_1_link": [1.96, 0.0, 0.135, 0.0, 0.0051082479567, 0.0, 0.0, 0.0051082479567, 0.0, 0.0055125], "wrist_2_link": [1.96, 0.0, 0.0, 0.12, 0.0051082479567, 0.0, 0.0, 0.0051082479567, 0.0, 0.0055125], "wrist_3_link": [0.202, 0.0, 0.092, 0.0, 0.000144345775595, 0.0, 0.0, 0.000204525, -2.9467291983379424e-16, 0.000144345775595]}, "source": "ur10e.urdf"} -->
<robot name="ur10e">
  <gazebo>
    <plugin filename="libgazebo_ros_control.so" name="ros_control">
      
      
    </plugin>
  </gazebo>
  <link name="base_link">
    <visual>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/visual/base.dae" />
      </geometry>
      <material name="LightGrey">
        <color rgba="0.7 0.7 0.7 1.0" />
      </material>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/collision/base.stl" />
      </geometry>
    </collision>
    <inertial>
      <mass value="4.0" />
      <origin rpy="0 0 0" xyz="0.0 0.0 0.0" />
      <inertia ixx="0.0061063308908" ixy="0.0" ixz="0.0" iyy="0.0061063308908" iyz="0.0" izz="0.01125" />
    </inertial>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link" />
    <child link="shoulder_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 0.0 0.181" />
    <axis xyz="0 0 1" />
    <limit effort="330.0" lower="-6.28318530718" upper="6.28318530718" velocity="3.14" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="shoulder_link">
    <visual>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/visual/shoulder.dae" />
      </geometry>
      <material name="LightGrey">
        <color rgba="0.7 0.7 0.7 1.0" />
      </material>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/collision/shoulder.stl" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="7.778000004" />
      <inertia ixx="0.03147431262" ixy="0.0" ixz="0.0" iyy="0.03147431262" iyz="0.0" izz="0.02187845498" />
    </inertial>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link" />
    <child link="upper_arm_link" />
    <origin rpy="0.0 1.57079632679 0.0" xyz="0.0 0.176 0.0" />
    <axis xyz="0 1 0" />
    <limit effort="330.0" lower="-6.28318530718" upper="6.28318530718" velocity="3.14" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="upper_arm_link">
    <visual>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/visual/upperarm.dae" />
      </geometry>
      <material name="LightGrey">
        <color rgba="0.7 0.7 0.7 1.0" />
      </material>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/collision/upperarm.stl" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="-0.001031263298 0.00532257186 0.2143910598" rpy="0 0 0" />
      <mass value="12.93555819" />
      <inertia ixx="1.106109369" ixy="0.04358480325" ixz="0.02438749282" iyy="1.077190824" iyz="-0.1062975281" izz="0.09568934789" />
    </inertial>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link" />
    <child link="forearm_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 -0.137 0.613" />
    <axis xyz="0 1 0" />
    <limit effort="150.0" lower="-3.14159265359" upper="3.14159265359" velocity="3.14" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="forearm_link">
    <visual>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/visual/forearm.dae" />
      </geometry>
      <material name="LightGrey">
        <color rgba="0.7 0.7 0.7 1.0" />
      </material>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/collision/forearm.stl" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="0.01187446213 0.02105050648 0.296358251" rpy="0 0 0" />
      <mass value="3.35865256" />
      <inertia ixx="0.1455710025" ixy="-4.127507629e-05" ixz="-0.000853882944" iyy="0.1453313412" iyz="-0.005333611924" izz="0.0002535888251" />
    </inertial>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link" />
    <child link="wrist_1_link" />
    <origin rpy="0.0 1.57079632679 0.0" xyz="0.0 0.0 0.571" />
    <axis xyz="0 1 0" />
    <limit effort="54.0" lower="-6.28318530718" upper="6.28318530718" velocity="6.28" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="wrist_1_link">
    <visual>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/visual/wrist1.dae" />
      </geometry>
      <material name="LightGrey">
        <color rgba="0.7 0.7 0.7 1.0" />
      </material>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/collision/wrist1.stl" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="-0.001044385007 0.1326433872 0.01301084801" rpy="0 0 0" />
      <mass value="2.054590329" />
      <inertia ixx="0.004593087232" ixy="0.0001151060175" ixz="-0.0002785289898" iyy="0.005239084542" iyz="0.002285904987" izz="0.005256421608" />
    </inertial>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link" />
    <child link="wrist_2_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 0.135 0.0" />
    <axis xyz="0 0 1" />
    <limit effort="54.0" lower="-6.28318530718" upper="6.28318530718" velocity="6.28" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="wrist_2_link">
    <visual>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/visual/wrist2.dae" />
      </geometry>
      <material name="LightGrey">
        <color rgba="0.7 0.7 0.7 1.0" />
      </material>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/collision/wrist2.stl" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="-0.001367909552 0.02743561586 0.1120529791" rpy="0 0 0" />
      <mass value="2.189232094" />
      <inertia ixx="0.005427244121" ixy="1.653808489e-05" ixz="-0.0004091489257" iyy="0.005749830987" iyz="0.002583624766" izz="0.004291229132" />
    </inertial>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link" />
    <child link="wrist_3_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 0.0 0.12" />
    <axis xyz="0 1 0" />
    <limit effort="54.0" lower="-6.28318530718" upper="6.28318530718" velocity="6.28" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="wrist_3_link">
    <visual>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/visual/wrist3.dae" />
      </geometry>
      <material name="LightGrey">
        <color rgba="0.7 0.7 0.7 1.0" />
      </material>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://ur_e_description/meshes/ur10e/collision/wrist3.stl" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="0.005628006422 0.08931783595 0.005030805615" rpy="0 0 0" />
      <mass value="0.2093513833" />
      <inertia ixx="0.000189220459" ixy="7.774640427e-05" ixz="-1.457764082e-05" iyy="0.0001934881191" iyz="6.44700369e-05" izz="0.0001891287412" />
    </inertial>
  </link>
  <joint name="ee_fixed_joint" type="fixed">
    <parent link="wrist_3_link" />
    <child link="ee_link" />
    <origin rpy="0.0 0.0 1.57079632679" xyz="0.0 0.117 0.0" />
  </joint>
  <link name="ee_link">
    <collision>
      <geometry>
        <box size="0.01 0.01 0.01" />
      </geometry>
      <origin rpy="0 0 0" xyz="-0.01 0 0" />
    </collision>
  </link>
  <transmission name="shoulder_pan_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_pan_joint">
      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>
    </joint>
    <actuator name="shoulder_pan_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="shoulder_lift_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_lift_joint">
      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>
    </joint>
    <actuator name="shoulder_lift_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="elbow_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow_joint">
      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>
    </joint>
    <actuator name="elbow_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="wrist_1_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_1_joint">
      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>
    </joint>
    <actuator name="wrist_1_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="wrist_2_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_2_joint">
      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>
    </joint>
    <actuator name="wrist_2_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="wrist_3_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_3_joint">
      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>
    </joint>
    <actuator name="wrist_3_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <gazebo reference="shoulder_link">
    <selfCollide>true</selfCollide>
  </gazebo>
  <gazebo reference="upper_arm_link">
    <selfCollide>true</selfCollide>
  </gazebo>
  <gazebo reference="forearm_link">
    <selfCollide>true</selfCollide>
  </gazebo>
  <gazebo reference="wrist_1_link">
    <selfCollide>true</selfCollide>
  </gazebo>
  <gazebo reference="wrist_3_link">
    <selfCollide>true</selfCollide>
  </gazebo>
  <gazebo reference="wrist_2_link">
    <selfCollide>true</selfCollide>
  </gazebo>
  <gazebo reference="ee_link">
    <selfCollide>true</selfCollide>
  </gazebo>
  <link name="base" />
  <joint name="base_link-base_fixed_joint" type="fixed">
    <origin rpy="0 0 -3.14159265359" xyz="0 0 0" />
    <parent link="base_link" />
    <child link="base" />
  </joint>
  <link name="tool0" />
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <origin rpy="-1.57079632679 0 0" xyz="0 0.117 0" />
    <parent link="wrist_3_link" />
    <child link="tool0" />
  </joint>
  <link name="world" />
  <joint name="world_joint" type="fixed">
    <parent link="world" />
    <child link="base_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 0.0 0.0" />
  </joint>
</robot>

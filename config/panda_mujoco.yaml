# panda_mujoco: the 7-joint Franka Emika Panda on MuJoCo, commanded the way ROS arms are
# (JointTrajectory on /ftc_controller/joint_trajectory), with drive dynamics the controller is
# not told. The plant is MuJoCo (engine: mujoco), its model built from the same
# example-robot-data URDF the controller uses, so
#   ftc sim --params config/panda_mujoco.yaml --set plant_simulator:engine=native ...
# runs the same scenario on the package's own plant. The plant carries what real drives do:
#   rotor inertia 0.1 kg m^2 per joint and damping 1 N m s/rad (the values of MuJoCo
#   Menagerie's franka_emika_panda/panda.xml), dry friction 0.8 N m (0.3 on the wrist; the
#   Coulomb-like terms identified on real Pandas are 0.3-1.3 N m per joint: C. Gaz et al.,
#   "Dynamic Identification of the Franka Emika Panda Robot With Retrieval of Feasible
#   Parameters Using Penalty-Based Optimization", IEEE RA-L 2019), plus panda_trajectory's unknown
#   1.5 kg payload and disturbance. The controller's URDF has no rotor inertia, no payload and
#   half the friction.
# Robust by design, not by luck: the gains come from
#   ftc tune --params <this file as panda_trajectory's gains> --armature 0 0.3 --no-verify
# which gives the nominal model the rotor inertia that centres the plant's unknown one in
# 0..0.3 kg m^2 (nominal_model.armature, the geometric centre per joint) and designs the
# implicit OFTC (22) and the observer (27) for the inertia ratio range that leaves
# (eig(M^-1 M0) in [0.1445, 11.32]). By the same conditions these gains tolerate
# eig(M^-1 M0) in [0.07605, 13.13]: a plant rotor inertia from 0 to 0.58 kg m^2 on every joint.
# Measured (bench/eval_robustness.py, docs/robustness.md): worst RMS tracking error after the
# first waypoint on random collision-free waypoints, both engines, armature 0..0.3: see
# docs/robustness.md (about 1e-3 rad, torque within 0.61 of the effort limits).
#   ftc sim --params config/panda_mujoco.yaml --trajectory config/panda_waypoints.yaml \
#       --duration 8 --output runs/panda_mujoco
#   ftc demo --scenario panda_mujoco --output runs/panda_mujoco_live
# The plant takes its torque as ros2_control's effort_controllers/JointGroupEffortController
# does (std_msgs/Float64MultiArray on /effort_controller/commands, which ftc_controller's
# command_topic publishes) and publishes /joint_states as joint_state_broadcaster does (every
# joint, fingers included, with position, velocity and effort). The observer and the
# controller still read positions only.
/**:
  ros__parameters:
    scenario: panda_mujoco
    urdf_path: package://example-robot-data/robots/panda_description/urdf/panda.urdf
    joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
    rate_hz: 1000.0
    timing_mode: lockstep
    cpu_dma_latency_us: 0
    realtime_priority: 50
    gravity: [0.0, 0.0, -9.81]
    nominal_model:
      viscous_friction: [0.15, 0.15, 0.15, 0.15, 0.05, 0.05, 0.05]
      coulomb_friction: [0.4, 0.4, 0.4, 0.4, 0.15, 0.15, 0.15]
plant_simulator:
  ros__parameters:
    engine: mujoco
    mujoco: {timestep: 0.001, integrator: RK4}
    model:
      payload:
        link: panda_hand
        mass: 1.5
        com: [0.0, 0.0, 0.1]
        inertia: [0.0025, 0.0, 0.0, 0.0025, 0.0, 0.0025]
      armature: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
      viscous_friction: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      coulomb_friction: [0.8, 0.8, 0.8, 0.8, 0.3, 0.3, 0.3]
    substeps: 10
    initial_position: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    disturbance:
      amplitude: [1.0, 1.0, 1.0, 1.0, 0.2, 0.2, 0.1]
      frequency: 10.0
    publish_velocity: false
    command_topic: /effort_controller/commands   # ros2_control's interface (docs/robots.md)
velocity_observer:
  ros__parameters:
    observer_type: finite_time
    discretization: implicit
    l1: [6955.6, 6505.22, 9091.31, 9720.75, 13585.2, 12705.5, 17756.5]
    l2: [53756000.0, 47019800.0, 91835500.0, 104992000.0, 205062000.0, 179366000.0, 350324000.0]
    beta1: 0.7
    beta2: 0.4
    substeps: 10
    nominal_model:
      armature: [0.139244, 0.138814, 0.133425, 0.138614, 0.077558, 0.0843757, 0.0385919]
ftc_controller:
  ros__parameters:
    law: oftc
    velocity_source: observer
    reference_type: trajectory
    allow_partial_joints_goal: false
    trajectory:
      stop_deceleration: [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0]
      check_limits: true
    k1: [35.13, 35.13, 35.13, 35.13, 35.13, 35.13, 35.13]
    k2: [1479.87, 1283.67, 2196.68, 2294.19, 3885.2, 3377.91, 5515.57]
    k3: [1479.87, 1283.67, 2196.68, 2294.19, 3885.2, 3377.91, 5515.57]
    alpha: 0.8
    switching: implicit
    implicit: {inertia_ratio: 15.9582, disturbance_filter: 0.00181126}
    command_topic: /effort_controller/commands
    nominal_model:
      armature: [0.139244, 0.138814, 0.133425, 0.138614, 0.077558, 0.0843757, 0.0385919]

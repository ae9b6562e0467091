# panda_trajectory: the 7-joint Franka Emika Panda of panda_oftc1.yaml (URDF of the
# example-robot-data wheel, an unknown 1.5 kg payload in the hand, twice the friction the model
# believes, a disturbance torque tau_d = a sin(10 t)), commanded the way ROS arms are: the
# controller holds the position it starts at and follows trajectory_msgs/JointTrajectory
# commands on /ftc_controller/joint_trajectory (reference_type: trajectory,
# docs/trajectories.md).
#   ftc sim --params config/panda_trajectory.yaml --trajectory config/panda_waypoints.yaml \
#       --duration 8 --output runs/panda_traj
#   ftc demo --scenario panda_trajectory --output runs/panda_traj_live
#   ftc send-trajectory config/panda_waypoints.yaml     (to a running graph)
#
# The law: OFTC (22) stepped implicitly (switching: implicit) with the finite-time observer
# (27) discretized implicitly, gains by
#   ftc tune --params config/panda_oftc1.yaml --output panda_tuned.yaml
# (Remarks 4 and 6 for the scenario's bounds, the sampled loop stable at 1 kHz with up to one
# period of delay in its linear model), with the disturbance estimate beta = 0.0525 that ftc
# tune's discrete condition allows (its check in simulation on panda_oftc1's slow sine had
# lowered it to 0). Measured with ftc sim on random waypoints inside the joint limits (family
# A: 8 runs of 5 positions-only waypoints 10 % of the range from the limits, at up to half the
# velocity limits; B: 8 runs 2 % from the limits, up to 80 %, the inner points with
# velocities), RMS tracking error after the first waypoint, worst joint, worst run of A / B:
#   explicit OFTC with sat (48), panda_oftc1's gains:          5.0e-2 / 5.5e-2 rad
#   this law without the disturbance estimate (beta = 0):       1.3e-4 / 2.4e-4 rad
#   this law (beta = 0.0525):                                   3.2e-5 / 3.2e-5 rad
# peak torque 0.79 / 0.92 of the URDF effort limits. Not robust to a full period of command
# delay on such motions: with plant_simulator command_delay: 1 the wrist torques chatter up to
# their 12 N m limit and the loop diverged in 3 of 3 runs of each family (without the torque
# limit it stayed near 1e-3 rad with 4.6 times the effort limit, 2 runs); the explicit law
# stays bounded there, at 5.0e-2 / 5.5e-2 rad. This law needs the answer within the period, as
# ftc sim, the lockstep graph and a realtime loop that keeps its rate give it.
/**:
  ros__parameters:
    scenario: panda_trajectory
    urdf_path: package://example-robot-data/robots/panda_description/urdf/panda.urdf
    joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
             panda_joint6, panda_joint7]
    rate_hz: 1000.0
    timing_mode: lockstep
    cpu_dma_latency_us: 0
    realtime_priority: 50
    gravity: [0.0, 0.0, -9.81]
    nominal_model:                      # what the controller and the observer believe
      viscous_friction: [0.15, 0.15, 0.15, 0.15, 0.05, 0.05, 0.05]   # N m s/rad
      coulomb_friction: [0.4, 0.4, 0.4, 0.4, 0.15, 0.15, 0.15]       # N m
plant_simulator:
  ros__parameters:
    model:                              # the actual arm: the URDF, a payload, more friction
      payload:                          # 1.5 kg held 0.1 m out along the hand's axis
        link: panda_hand
        mass: 1.5
        com: [0.0, 0.0, 0.1]
        inertia: [0.0025, 0.0, 0.0, 0.0025, 0.0, 0.0025]   # ixx ixy ixz iyy iyz izz, kg m^2
      viscous_friction: [0.3, 0.3, 0.3, 0.3, 0.1, 0.1, 0.1]
      coulomb_friction: [0.8, 0.8, 0.8, 0.8, 0.3, 0.3, 0.3]
    substeps: 10                        # 10 kHz RK4
    initial_position: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # the "ready" pose
    initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    disturbance:
      amplitude: [1.0, 1.0, 1.0, 1.0, 0.2, 0.2, 0.1]   # N m
      frequency: 10.0                                  # rad/s
    publish_velocity: false
velocity_observer:
  ros__parameters:
    observer_type: finite_time          # (27), implicit discretization (docs/implicit.md)
    discretization: implicit
    l1: [873.115, 584.297, 624.75, 1067.31, 1395.03, 2084.59, 1594.88]
    l2: [847033.0, 379336.0, 433681.0, 1265720.0, 2162330.0, 4828350.0, 2826270.0]
    beta1: 0.7
    beta2: 0.4
    substeps: 10
ftc_controller:
  ros__parameters:
    law: oftc
    velocity_source: observer
    reference_type: trajectory          # hold the start, then follow ~/joint_trajectory
    allow_partial_joints_goal: false
    trajectory:
      stop_deceleration: [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0]   # rad/s^2
      check_limits: true                # the URDF's position and velocity limits
    k1: [313.986, 313.986, 313.986, 313.986, 313.986, 313.986, 313.986]
    k2: [117.196, 53.8518, 72.8291, 124.298, 214.702, 346.482, 263.23]
    k3: [117.196, 53.8518, 72.8291, 124.298, 214.702, 346.482, 263.23]
    alpha: 0.8
    switching: implicit
    implicit: {inertia_ratio: 1.40922, disturbance_filter: 0.0525}
    # max_effort: the URDF's effort limits (87 N m, wrist 12 N m) when not given

# panda_oftc1: OFTC1 (controller (22) with the finite-time observer (27)) on a 7-joint Franka
# Emika Panda, whose model comes from the URDF of the example-robot-data wheel (found through
# the installed package: package://example-robot-data/...). Gravity is on. The uncertainty is
# what a user meets: an unknown 1.5 kg payload in the hand (the plant has it, the controller's
# and observer's model does not), friction that is twice what the model believes, and a
# disturbance torque tau_d = a sin(10 t). The fingers are not in `joints`: they are locked.
#   ftc sim --params config/panda_oftc1.yaml --duration 5 --output runs/panda
#   ftc demo --params config/panda_oftc1.yaml --duration 5 --output runs/panda_live
#
# Gains, from the paper's conditions (test/core/simulation/test_urdf_scenarios.py recomputes them):
# - Remark 4, k3_i > d_i, d bounding |w| = |M0^-1 rho|, the acceleration the nominal model
#   misses. Along the reference (inverse dynamics of the actual arm with payload, friction
#   and disturbance, forward dynamics of the nominal one): d = [4.0, 3.7, 4.3, 10.4, 8.0,
#   34.5, 50.1] rad/s^2 (largest on the wrist: small inertias, the payload's weight acting on
#   joint 6). k3 = [10, 10, 10, 20, 20, 60, 60]: 1.2 to 2.7 times d.
# - Remark 6, L2 > f+, the bound on the observer's model error F~ (46): about d near the
#   reference; L2 = 4000 on every joint, 80 times the largest d. Condition (44) on L1 (with
#   beta1 = 0.7 it asks L1 > 410 for this L2) is not met: it is sufficient, not necessary,
#   and at 1 kHz a larger L1 made the estimate worse (L1 = 250: 4x the velocity error of
#   L1 = 60, measured with ftc sim); L1 = 60.
# - The switching term uses the boundary layer sat of (48) (Remark 8), delta = 0.05 rad/s: the
#   explicit sgn at 1 kHz chatters (torque total variation 20,000 N m/s on joint 4 against
#   8 N m/s with sat, for the same tracking error).
# - K1 = K2 = 20 (Theorem 3.1 needs only K1, K2 > 0; lower than the paper's 50 for the
#   heavier, slower arm), alpha = 0.8 as in Section 5.
/**:
  ros__parameters:
    scenario: panda_oftc1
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
    # q_d(0) (the reference's offset) plus 0.05 rad on every joint
    initial_position: [0.05, -0.735, 0.05, -2.306, 0.05, 1.621, 0.835]
    initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    disturbance:
      amplitude: [1.0, 1.0, 1.0, 1.0, 0.2, 0.2, 0.1]   # N m
      frequency: 10.0                                  # rad/s
    publish_velocity: false
velocity_observer:
  ros__parameters:
    observer_type: finite_time          # (27) with the nominal model and the torque commands
    l1: [60.0, 60.0, 60.0, 60.0, 60.0, 60.0, 60.0]
    l2: [4000.0, 4000.0, 4000.0, 4000.0, 4000.0, 4000.0, 4000.0]
    beta1: 0.7
    beta2: 0.4
    substeps: 10
ftc_controller:
  ros__parameters:
    law: oftc
    velocity_source: observer
    k1: [20.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
    k2: [20.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
    k3: [10.0, 10.0, 10.0, 20.0, 20.0, 60.0, 60.0]
    alpha: 0.8
    singularity_threshold: 0.01
    singularity_delta: 0.01
    switching: sat                      # (48), Remark 8
    boundary_layer: 0.05
    # a smooth joint-space reference about the Panda's "ready" pose, inside the joint limits
    # and at most 0.63 rad/s (the limits: 2.175 rad/s, joints 5-7 2.61 rad/s); checked at start
    reference:
      amplitude: [0.4, 0.3, 0.4, 0.3, 0.4, 0.3, 0.4]
      frequency: 0.25
      phase: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      offset: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    # max_effort: the URDF's effort limits (87 N m, wrist 12 N m) when not given

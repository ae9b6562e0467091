# oftc1_urdf: the OFTC1 scenario of config/oftc1.yaml (controller (22) + observer (27), Section
# 5's uncertainty and disturbance) with both models built from config/two_link.urdf: the plant
# is the URDF as it is (Section 5's actual parameters), and the controller's and observer's
# model is the same URDF with the inertials of both links changed to give Section 5's
# estimated parameters (p1..p4 = 0.0286, 0.01624, -0.00045, 0.004923; the mapping is in the
# URDF's comment). Friction is given per joint. `ftc sim` of this file equals that of
# config/oftc1.yaml (test/core/simulation/test_urdf_scenarios.py).
#   ftc sim --params config/oftc1_urdf.yaml --duration 5 --output runs/oftc1_urdf
/**:
  ros__parameters:
    scenario: oftc1_urdf
    urdf_path: two_link.urdf            # relative to this file; or package://..., or robot_description
    joints: [joint1, joint2]
    rate_hz: 1000.0
    timing_mode: lockstep
    cpu_dma_latency_us: 0
    realtime_priority: 50
    gravity: [0.0, 0.0, -9.81]          # along the joint axes: no torque (a horizontal arm)
    nominal_model:                      # the controller's and observer's model: the URDF, changed
      links:
        names: [link1, link2]
        #          mass  com x    com y    com z  ixx      ixy  ixz  iyy                   iyz  izz
        inertial: [1.0,  0.05,    0.0,     0.0,   0.0001,  0.0, 0.0, 0.0061,               0.0, 0.0060999999999999995,
                   0.5,  -0.0045, 0.04923, 0.0,   0.00002, 0.0, 0.0, 0.015018078550000001, 0.0, 0.015018078550000001]
      viscous_friction: [0.634384, 0.01196]
      coulomb_friction: [0.91748, 0.044647]
plant_simulator:
  ros__parameters:
    model:                              # the actual arm: the URDF as it is, and its friction
      viscous_friction: [0.534684, 0.001]
      coulomb_friction: [0.81958, 0.002]
    substeps: 10
    initial_position: [0.2, 0.2]
    initial_velocity: [0.0, 0.0]
    disturbance:
      amplitude: [0.2, 0.1]
      frequency: 10.0
    publish_velocity: false
velocity_observer:
  ros__parameters:
    observer_type: finite_time
    l1: [30.0, 50.0]
    l2: [500.0, 800.0]
    beta1: 0.7
    beta2: 0.4
    substeps: 10
ftc_controller:
  ros__parameters:
    law: oftc
    velocity_source: observer
    k1: [50.0, 50.0]
    k2: [50.0, 50.0]
    k3: [20.0, 20.0]
    alpha: 0.8
    singularity_threshold: 0.01
    singularity_delta: 0.01
    switching: sgn
    boundary_layer: 0.05
    reference:
      amplitude: [1.0, 1.0]
      frequency: 1.0
      phase: [0.0, 0.0]
      offset: [0.0, 0.0]
    max_effort: [100.0, 100.0]

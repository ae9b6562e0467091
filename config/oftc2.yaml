# oftc2: Theorem 5.1 / Simulation 2 (OFTC2): controller (42) with the sliding-mode observer (43).
# Plant with the actual parameters and the disturbance; controller and observer hold the
# estimated parameters (38)-(39).
# One file fully describes the scenario: load it with
#   plant_simulator --ros-args --params-file config/oftc2.yaml   (and the other nodes), or
#   ftc sim --params config/oftc2.yaml --output runs/oftc2
/**:
  ros__parameters:
    scenario: oftc2
    joints: [joint1, joint2]
    rate_hz: 1000.0                     # control and sampling rate (Hz)
    timing_mode: lockstep               # lockstep | realtime
    cpu_dma_latency_us: 0               # keep idle CPUs awake while the nodes run (-1: leave them)
    realtime_priority: 50               # realtime mode: SCHED_FIFO 50 for the nodes (0: normal)
    nominal_model:                      # the controller's and observer's model (M0, C0, F0)
      inertia: [0.0286, 0.01624, -0.00045, 0.004923]
      viscous_friction: [0.634384, 0.01196]
      coulomb_friction: [0.91748, 0.044647]
plant_simulator:
  ros__parameters:
    # actual parameters of the arm, Section 5
    model:
      inertia: [0.0398, 0.0026, -0.0015, 0.0081]       # p1..p4 (kg m^2)
      viscous_friction: [0.534684, 0.001]               # fv1, fv2
      coulomb_friction: [0.81958, 0.002]                # fc1, fc2
    substeps: 10                                        # RK4 steps per control period (10 kHz)
    initial_position: [0.2, 0.2]                        # q(0) (rad)
    initial_velocity: [0.0, 0.0]                        # q'(0) (rad/s)
    disturbance:                                        # tau_d = [0.2 sin(10 t), 0.1 sin(10 t)]
      amplitude: [0.2, 0.1]
      frequency: 10.0                                   # rad/s
    publish_velocity: false
velocity_observer:
  ros__parameters:
    observer_type: sliding_mode         # observer (43)
    l1: [30.0, 50.0]                    # Simulation 2
    l3: [30.0, 20.0]
    beta1: 0.7
    boundary_layer: 0.0                 # 0: sgn as in (43)
    substeps: 10
ftc_controller:
  ros__parameters:
    law: oftc                           # (42)
    velocity_source: observer
    k1: [50.0, 50.0]
    k2: [50.0, 50.0]
    k3: [20.0, 20.0]
    alpha: 0.8
    singularity_threshold: 0.01         # lambda of (21)
    singularity_delta: 0.01             # Delta of (21)
    switching: sgn
    boundary_layer: 0.05
    reference:                          # q_d = sin(2 pi t) on both joints
      amplitude: [1.0, 1.0]
      frequency: 1.0
      phase: [0.0, 0.0]
      offset: [0.0, 0.0]
    max_effort: [100.0, 100.0]

# fidc: FIDC baseline (50) of Su [14] with measured velocity, Section 5's gains.
# Plant with the actual parameters and the disturbance; the controller holds the estimated
# parameters. The observer (27) runs beside it (its estimate is recorded, not used).
# One file fully describes the scenario: load it with
#   plant_simulator --ros-args --params-file config/fidc.yaml   (and the other nodes), or
#   ftc sim --params config/fidc.yaml --output runs/fidc
/**:
  ros__parameters:
    scenario: fidc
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
    publish_velocity: true
velocity_observer:
  ros__parameters:
    observer_type: finite_time          # observer (27)
    l1: [30.0, 50.0]                    # Simulation 1
    l2: [500.0, 800.0]
    beta1: 0.7                          # = (1 + beta2)/2
    beta2: 0.4
    substeps: 10
ftc_controller:
  ros__parameters:
    law: fidc                           # (50)
    velocity_source: measured
    kp: [1000.0, 1000.0]
    kd: [500.0, 500.0]
    alpha1: 0.7
    alpha2: 0.8235294117647058          # 2 alpha1 / (alpha1 + 1)
    reference:                          # q_d = sin(2 pi t) on both joints
      amplitude: [1.0, 1.0]
      frequency: 1.0
      phase: [0.0, 0.0]
      offset: [0.0, 0.0]
    max_effort: [100.0, 100.0]

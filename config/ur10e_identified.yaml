# identified by `ftc identify` on ur-20_02_12-50sec_12harm.csv: 5457 samples (0 skipped by the time base, 0 with a non-finite value), 936 filtered samples fitted
# filter: Butterworth order 4, cutoff 3.1 Hz, forwards and backwards (scipy.signal.sosfiltfilt) on a uniform 100 Hz grid (cubic interpolation); velocity from the velocities, acceleration by central differences of the filtered velocity; sgn(q̇) filtered like the torque; decimated to 16.6667 Hz; |q̇| < 0.001 rad/s taken as rest
# base parameters: 58 of 84 (QR with column pivoting); condition number of the log's base regressor 11.5 (columns scaled to unit norm)
# fit: physically consistent bodies (log-Cholesky), friction and armature >= 0, prior toward the URDF weight 100; a joint's equations at rest left out
# torque RMS on this log [N·m] per joint, URDF -> identified:
#   shoulder_pan_joint: 22.4 -> 2.02
#   shoulder_lift_joint: 22.4 -> 3.94
#   elbow_joint: 8.15 -> 0.93
#   wrist_1_joint: 3.32 -> 0.323
#   wrist_2_joint: 3.51 -> 0.548
#   wrist_3_joint: 3.67 -> 0.357
#   pooled: 13.6 -> 1.87
# plant: the identified model (--plant identified)
# ftc-identify: {"cutoff_hz": 3.1, "order": 4, "velocity_zero": 0.001, "velocities": "velocities", "effort_scale": [10.0, 10.6956, 8.4566, 9.0029, 9.48, 10.1232]}
/**:
  ros__parameters:
    urdf_path: ur10e_identified.urdf
    joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    gravity: [0.0, 0.0, -9.81]
    model:
      viscous_friction: [17.7651, 17.8701, 9.49213, 2.96124, 2.28257, 2.94765]
      coulomb_friction: [13.9552, 14.0037, 5.37071, 2.34227, 2.81238, 2.39109]
      armature: [4.22226, 6.2617, 1.00927, 0.367474, 0.329975, 0.387922]
      torque_offset: [0.108423, 0.519888, 0.41676, 0.011605, 0.00452221, 0.0146013]
    nominal_model:
      viscous_friction: [17.7651, 17.8701, 9.49213, 2.96124, 2.28257, 2.94765]
      coulomb_friction: [13.9552, 14.0037, 5.37071, 2.34227, 2.81238, 2.39109]
      armature: [4.22226, 6.2617, 1.00927, 0.367474, 0.329975, 0.387922]
      torque_offset: [0.108423, 0.519888, 0.41676, 0.011605, 0.00452221, 0.0146013]
velocity_observer:
  ros__parameters:
    observer_type: kalman
    timing_mode: realtime
    joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    order: 1
    kalman:
      model: constant_acceleration
      process_noise: [0.0563212, 0.219985, 0.170681, 0.0382837, 0.024482, 0.0241673]
      measurement_noise: [4.48897e-05, 3.42691e-05, 4.28692e-05, 6.16314e-05, 4.98126e-05, 4.06169e-05]
      maneuver_gate: 5.0
    accel_bound: [4.2, 4.2, 4.2, 4.2, 4.2, 4.2]
    l1: [3.0740852297878796, 3.0740852297878796, 3.0740852297878796, 3.0740852297878796, 3.0740852297878796,
      3.0740852297878796]
    l2: [4.620000000000001, 4.620000000000001, 4.620000000000001, 4.620000000000001, 4.620000000000001,
      4.620000000000001]
    beta1: 0.5
    beta2: 0.0

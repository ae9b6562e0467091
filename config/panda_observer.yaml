# velocity_observer for a live Franka Emika Panda: the Kalman filter per joint, on the time
# base's recovered clock (a host stamps /joint_states: repeated rows skipped, host stamps
# repaired), ready to take the robot's measured link-side torques from the effort field of
# /joint_states (torque_source: effort) and the model of its URDF (example-robot-data's Panda,
# hand included; fingers in the message are ignored, the arm's 7 joints picked by name).
#   velocity_observer --ros-args --params-file config/panda_observer.yaml
#   ftc observe RUN_BAG OUT_BAG --params config/panda_observer.yaml     (a recorded bag)
# The estimate appears on /velocity_observer/joint_states (position p^1, velocity p^2, the
# input's stamps).
#
# Why the URDF's model is not used as the filter's input here (kalman.model_input: false):
# with the URDF's inertials, F^ = U = M0(q)^-1 (tau - h0(q, v)) is mostly error on a real
# Panda. Torque-sensor offsets of a few tenths of N.m divided by a wrist's inertia of about
# 0.01 kg.m^2 are tens of rad/s^2, against a motion's few; on a real Franka log the earlier
# file (observer (27) with this model, l1 = 10, l2 = 100) had 4.3x the backward difference's
# velocity error where the model-free observer had 0.04x. Measured here on simulated Pandas
# whose true model differs from the URDF's by realistic amounts (masses +-10 %, inertias
# +-20 %, a 0.3-0.8 kg tool, link-side friction, sensor offsets +-0.5 N.m; 1 kHz ticks
# stamped by a host, 5 % of ticks lost, 5 % of rows repeated; bench/eval_panda_observer.py):
# the likelihood of the log is highest without the model's input (ftc tune-observer
# --model-input picks input_gain 0 on all seven joints in three of four seeds, 0.25 on one
# joint in the fourth), and that earlier (27) file has 680 to 7800 times this filter's error.
# So this file is the model-free filter, with noise tuned by ftc tune-observer on such a
# simulated Panda (2^19 counts/rev, 5e-6 rad noise): 1.02-1.08 x the error of the filter
# tuned on each test log itself. Tune it on your robot:
#
# A better model, and the model in the filter, from your robot's own log:
#   1. record a log of rich motion of every joint with the torques (a bag of /joint_states
#      with effort; docs/identification.md says what to record), then
#        ftc identify RUN_BAG --params config/panda_observer.yaml --output panda_identified.yaml
#      (inertials, friction, armature and the torque-sensor offsets of your robot; it writes
#      panda_identified.urdf beside it and prints the torque prediction against the URDF's;
#      ftc identify --validate OTHER_BAG --params panda_identified.yaml checks another log);
#   2.   ftc tune-observer RUN_BAG --params panda_identified.yaml --model-input \
#            --output panda_observer_tuned.yaml
#      tunes the filter's noise on your log and keeps the model's acceleration (input_gain
#      > 0) on each joint where it makes the log more likely; it prints, per joint, how far
#      the model's acceleration is from the motion's.
#   ftc tune-observer RUN_BAG --params config/panda_observer.yaml --output tuned.yaml alone
#   retunes this model-free filter's noise on your robot.
velocity_observer:
  ros__parameters:
    observer_type: kalman                 # per joint, on the true steps
    timing_mode: realtime                 # a live robot: best-effort (sensor data) subscription
    torque_source: effort                 # tau from the measurement's effort field (model input)
    urdf_path: package://example-robot-data/robots/panda_description/urdf/panda.urdf
    joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
             panda_joint6, panda_joint7]
    gravity: [0.0, 0.0, -9.81]            # the robot's base upright
    nominal_model:
      viscous_friction: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # link-side torques: none
      coulomb_friction: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      # payload: {link: panda_hand, mass: 0.5, com: [0.0, 0.0, 0.1],
      #           inertia: [0.001, 0.0, 0.0, 0.001, 0.0, 0.001]}   # a known tool or object
    kalman:
      model: constant_acceleration
      # tuned by ftc tune-observer on a simulated Panda (see above), rounded
      process_noise: [0.61, 0.053, 0.35, 0.082, 0.27, 0.15, 0.13]     # white jerk PSD, rad^2/s^5
      measurement_noise: [6.0e-06, 6.1e-06, 6.1e-06, 6.1e-06, 6.0e-06, 5.8e-06, 6.1e-06]  # rad
      maneuver_gate: 8.0                  # sigma: a stop or an impact is followed in a step
      model_input: false                  # true: F^ = input_gain x U from the model (see above)

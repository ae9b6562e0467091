# A JointTrajectory for the Panda of config/panda_trajectory.yaml (ftc demo --scenario
# panda_trajectory sends it; ftc sim --trajectory and ftc send-trajectory take it too).
# The fields of trajectory_msgs/JointTrajectory, times in seconds from the start (no header:
# the trajectory starts when the controller takes it in). From the "ready" pose, through two
# positions-only waypoints (a C² spline), a segment with velocities at both ends (cubic
# Hermite, as joint_trajectory_controller interpolates it), and back to rest at the last point
# (positions only: reached at rest, then held). Peak speed 0.81 rad/s (limits 2.175, wrist
# 2.61 rad/s), every point well inside the joint limits.
joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
              panda_joint6, panda_joint7]
points:
  - positions: [0.5, -0.4, 0.3, -2.0, 0.3, 1.9, 1.2]
    time_from_start: 1.5
  - positions: [0.9, 0.1, 0.5, -1.6, -0.2, 2.3, 0.6]
    time_from_start: 3.0
  - positions: [0.4, 0.2, 0.1, -1.8, -0.5, 2.0, 0.2]
    velocities: [-0.5, 0.0, -0.3, -0.2, -0.2, -0.3, -0.4]
    time_from_start: 4.0
  - positions: [-0.3, -0.2, -0.3, -2.2, -0.4, 1.6, 0.0]
    velocities: [-0.3, -0.3, -0.2, -0.2, 0.2, -0.2, 0.2]
    time_from_start: 5.2
  - positions: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    time_from_start: 6.8

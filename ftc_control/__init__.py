"""Observer-based finite-time tracking control for robot manipulators (ROS 2 Jazzy).

The numerical core (:mod:`ftc_control.core`) imports no rclpy; the ROS nodes in
:mod:`ftc_control.nodes` wrap it.
"""
from __future__ import annotations

__version__ = "0.1.0"

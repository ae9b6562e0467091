"""Scenarios: one ROS 2 params file fully describes one closed-loop run.

The same YAML file configures the three nodes (``--params-file``) and the offline simulator
(``ftc sim --params``). This module holds the parameter table of each node (type, default,
description, range: the nodes build their ParameterDescriptors from it) and turns a params file
into validated core objects. No rclpy here.

File layout (ROS 2 params file)::

    /**:                      # keys every node reads
      ros__parameters: {scenario: oftc1, joints: [joint1, joint2], rate_hz: 1000.0, ...}
    plant_simulator:
      ros__parameters: {model: {inertia: [...]}, substeps: 10, ...}
    velocity_observer:
      ros__parameters: {observer_type: finite_time, l1: [...], ...}
    ftc_controller:
      ros__parameters: {law: oftc, k1: [...], ...}
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from ftc_control.core.control.laws import ControllerConfig
from ftc_control.core.dynamics.model import PAPER_ACTUAL, PAPER_ESTIMATED, TwoLinkArm
from ftc_control.core.observers.model_based import ObserverConfig
from ftc_control.core.control.reference import SineReference
from ftc_control.core.control.trajectory import TrajectoryConfig
from ftc_control.core.spec import ParamSpec, flatten, validate
from ftc_control.errors import FtcParameterError

NODES = ("plant_simulator", "velocity_observer", "ftc_controller")
TIMING_MODES = ("lockstep", "realtime")
OBSERVER_TYPES = ("finite_time", "sliding_mode", "model_free", "kalman")
REFERENCE_TYPES = ("sine", "trajectory")

_J = -1  # "one value per joint"


def _model_rows(prefix: str, values: Mapping[str, Any], what: str) -> list[ParamSpec]:
    urdf = f"{what}, URDF models: "
    return [
        ParamSpec(f"{prefix}.inertia", "double_array", list(values["inertia"]),
                  f"{what}: minimum inertia parameters p1, p2, p3, p4 of eq. (49) (kg·m²); "
                  "the two-link model only (no URDF)", length=4, read_only=True),
        ParamSpec(f"{prefix}.viscous_friction", "double_array", list(values["viscous_friction"]),
                  f"{what}: viscous friction fv per joint, as in eq. (49) (N·m·s/rad); default "
                  "Section 5's values for the two-link model, 0 for a URDF model", low=0.0,
                  length=_J, read_only=True),
        ParamSpec(f"{prefix}.coulomb_friction", "double_array", list(values["coulomb_friction"]),
                  f"{what}: Coulomb friction fc per joint, as in eq. (49) (N·m); default "
                  "Section 5's values for the two-link model, 0 for a URDF model", low=0.0,
                  length=_J, read_only=True),
        ParamSpec(f"{prefix}.armature", "double_array", [0.0, 0.0],
                  f"{what}: rotor inertia reflected to each joint, added to the diagonal of "
                  "M(q) (kg·m²); default 0 (ftc identify fits it)", low=0.0, length=_J,
                  read_only=True),
        ParamSpec(f"{prefix}.torque_offset", "double_array", [0.0, 0.0],
                  f"{what}: constant torque per joint in h(q, q̇), what a torque sensor or a "
                  "motor current reads at zero load (N·m); default 0 (ftc identify fits it)",
                  length=_J, read_only=True),
        ParamSpec(f"{prefix}.coulomb_velocity", "double", 0.0,
                  urdf + "0: the Coulomb friction term is fc sgn(q̇) as in (49); > 0: fc "
                  "sat(q̇ / this) (rad/s), no jump at rest (for a model evaluated at an "
                  "estimated velocity)", low=0.0, read_only=True),
        ParamSpec(f"{prefix}.payload.link", "string", "",
                  urdf + "link carrying an extra rigid body (a payload, a tool); '' for none",
                  read_only=True),
        ParamSpec(f"{prefix}.payload.mass", "double", 0.0, urdf + "payload mass (kg)", low=0.0,
                  read_only=True),
        ParamSpec(f"{prefix}.payload.com", "double_array", [0.0, 0.0, 0.0],
                  urdf + "payload centre of mass in the link's frame (m)", length=3,
                  read_only=True),
        ParamSpec(f"{prefix}.payload.inertia", "double_array", [0.0] * 6,
                  urdf + "payload inertia about its centre of mass, link axes: ixx, ixy, ixz, "
                  "iyy, iyz, izz (kg·m²)", length=6, read_only=True),
        ParamSpec(f"{prefix}.links.names", "string_array", [],
                  urdf + "links whose inertial differs from the URDF's", read_only=True),
        ParamSpec(f"{prefix}.links.mass_scale", "double_array", [],
                  urdf + "per link of links.names: factor on its mass (centre of mass kept); "
                  "[] for 1", low=0.0, read_only=True),
        ParamSpec(f"{prefix}.links.inertia_scale", "double_array", [],
                  urdf + "per link of links.names: factor on its rotational inertia about the "
                  "centre of mass; [] for 1", low=0.0, read_only=True),
        ParamSpec(f"{prefix}.links.inertial", "double_array", [],
                  urdf + "per link of links.names, 10 values replacing its URDF inertial: mass, "
                  "com x y z, ixx ixy ixz iyy iyz izz (before the scale factors); [] keeps the "
                  "URDF's", read_only=True),
    ]


SHARED = [
    ParamSpec("scenario", "string", "custom",
              "label of the scenario (ftc_state, oftc1, oftc2, fidc, or any name)", read_only=True),
    ParamSpec("joints", "string_array", ["joint1", "joint2"],
              "joint names, in the order of the model's joints; messages are matched by name",
              read_only=True),
    ParamSpec("rate_hz", "double", 1000.0, "control and sampling rate (Hz)", low=1.0,
              high=100000.0, read_only=True),
    ParamSpec("timing_mode", "string", "lockstep",
              "lockstep: the plant waits for each torque and publishes /clock; "
              "realtime: the plant runs on a wall-clock timer", choices=TIMING_MODES,
              read_only=True),
    ParamSpec("cpu_dma_latency_us", "int", -1,
              "while the node runs, hold a PM QoS request on /dev/cpu_dma_latency keeping idle "
              "CPUs within this wake-up latency (µs); 0: idle CPUs poll, which cuts the "
              "wake-up cost of every message (needs write access to the device); -1: leave "
              "the system's setting", low=-1, high=2**31 - 1, read_only=True,
              extra={"scope": "process"}),
    ParamSpec("realtime_priority", "int", 0,
              "in realtime timing mode, run the node's threads under SCHED_FIFO at this "
              "priority, so that other load cannot delay its answers (needs root, "
              "CAP_SYS_NICE or an rtprio limit); 0: normal scheduling; ignored in lockstep",
              low=0, high=99, read_only=True, extra={"scope": "process"}),
    ParamSpec("autostart", "bool", True,
              "configure and activate the node (a lifecycle node) at start-up, so that it runs "
              "at once as a plain node does; false: it starts unconfigured and waits for "
              "lifecycle_msgs ~/change_state (ftc demo --managed)", read_only=True,
              extra={"scope": "process"}),
    ParamSpec("urdf_path", "string", "",
              "the robot's URDF file: a path (relative to the params file, or to the working "
              "directory) or package://PACKAGE/PATH; with robot_description also '' the model is "
              "the two-link arm of eq. (49)", read_only=True),
    ParamSpec("robot_description", "string", "",
              "the robot's URDF as text (as ros2_control and robot_state_publisher use it), "
              "instead of urdf_path", read_only=True),
    ParamSpec("gravity", "double_array", [0.0, 0.0, -9.81],
              "URDF models: acceleration of gravity in the URDF's base frame (m/s²); the "
              "two-link model of (49) is horizontal and has none", length=3, read_only=True),
]

ENGINES = ("native", "mujoco")
MUJOCO_INTEGRATORS = ("file", "Euler", "RK4", "implicit", "implicitfast")

PLANT = SHARED + _model_rows("model", PAPER_ACTUAL, "actual plant") + [
    ParamSpec("engine", "string", "native",
              "what integrates the plant: native (this package's RK4 on its rigid-body kernels) "
              "or mujoco (MuJoCo, from mjcf_path or the URDF; docs/robots.md)",
              choices=ENGINES, read_only=True),
    ParamSpec("mjcf_path", "string", "",
              "engine mujoco: an MJCF file that is the plant's model (package://, absolute, or "
              "relative to the params file); its joints are matched to joints by name. Empty: "
              "MuJoCo builds the model from urdf_path / robot_description", read_only=True),
    ParamSpec("mujoco.timestep", "double", 0.0,
              "engine mujoco: 0: period / substeps; > 0: this step (s), a whole number of them "
              "per period; -1: the MJCF's own <option timestep>", low=-1.0, read_only=True),
    ParamSpec("mujoco.integrator", "string", "file",
              "engine mujoco: file (the model file's own; a URDF: MuJoCo's default Euler), "
              "Euler, RK4, implicit or implicitfast", choices=MUJOCO_INTEGRATORS,
              read_only=True),
    ParamSpec("command_topic", "string", "",
              "if set, the torque input is std_msgs/Float64MultiArray on this topic, ordered by "
              "joints, as ros2_control's effort_controllers/JointGroupEffortController takes "
              "it (e.g. /effort_controller/commands), held between commands; /joint_states "
              "then carries every hardware joint with position, velocity and effort, as "
              "joint_state_broadcaster publishes them. Empty: JointState on "
              "ftc_controller/torque", read_only=True),
    ParamSpec("substeps", "int", 10, "integration steps per control period (native: RK4; "
              "mujoco: MuJoCo steps when mujoco.timestep is 0)", low=1, high=10000,
              read_only=True),
    ParamSpec("initial_position", "double_array", [0.2, 0.2], "q(0) (rad)", length=_J,
              read_only=True),
    ParamSpec("initial_velocity", "double_array", [0.0, 0.0], "q̇(0) (rad/s)", length=_J,
              read_only=True),
    ParamSpec("disturbance.amplitude", "double_array", [0.2, 0.1],
              "amplitude a of the disturbance τ_d = a sin(ω t) (N·m)", length=_J),
    ParamSpec("disturbance.frequency", "double", 10.0,
              "angular frequency ω of the disturbance (rad/s)", low=0.0),
    ParamSpec("command_delay", "int", 0,
              "the torque answering sample k is applied from sample k + command_delay on "
              "(periods of computation or transport delay; zero torque before the first); "
              "lockstep and ftc sim", low=0, high=1000, read_only=True),
    ParamSpec("publish_velocity", "bool", False,
              "also publish the measured velocity in /joint_states (for (17) and FIDC (50))",
              read_only=True),
    ParamSpec("publish_effort", "bool", False,
              "also publish the applied torque in /joint_states", read_only=True),
    ParamSpec("command_timeout", "double", 0.0,
              "realtime mode: when the newest command is older than this (s), apply the "
              "timeout_behavior instead; 0: 10 control periods (10 ms at 1 kHz). Until then the "
              "last command is held, which on a light joint moves it more than the stop does",
              low=0.0),
    ParamSpec("timeout_behavior", "string", "hold",
              "realtime mode, after command_timeout: hold: bring the arm back to where the "
              "commands stopped (critically damped, the plant's own model, gravity "
              "compensated); damp: brake to rest where it is; zero: no torque (the arm "
              "coasts or falls)", choices=("hold", "damp", "zero")),
    ParamSpec("timeout_bandwidth", "double", 20.0,
              "natural frequency ω of the timeout_behavior (rad/s): hold keeps the excursion "
              "below |q̇| / (e ω), damp stops within |q̇| / ω", low=0.0, low_open=True),
    ParamSpec("wait_for_controller", "bool", True,
              "realtime mode: re-send sample 0 every 0.2 s and start the clock only when a "
              "torque answers it (lockstep always waits); false: run from the start, with zero "
              "torque until commands come", read_only=True),
    ParamSpec("wait_for_nodes", "string_array", [],
              "hold the first sample until these nodes subscribe and the torque topic has a "
              "publisher: NAME waits for NAME on /joint_states, /plant/ground_truth and "
              "/clock (a recorder: nothing is published before it listens); "
              "NAME@TOPIC only on that one (joint_states, plant/ground_truth or clock; a "
              "name may come again), e.g. velocity_observer@joint_states", read_only=True),
    ParamSpec("max_duration", "double", 0.0,
              "stop (and exit) after this much simulated time (s); 0 runs until stopped", low=0.0),
    ParamSpec("sensor.counts_per_revolution", "int", 0,
              "encoder resolution for position quantization; 0 disables it", low=0,
              read_only=True),
    ParamSpec("sensor.noise_std", "double", 0.0, "std of additive position noise (rad)",
              low=0.0, read_only=True),
    ParamSpec("sensor.stamp_jitter", "double", 0.0,
              "sampling instants jitter uniformly by up to ± this (s); stamps carry the true "
              "instants", low=0.0, read_only=True),
    ParamSpec("sensor.seed", "int", 0, "seed of the sensor noise generator", low=0,
              read_only=True),
]

OBSERVER = SHARED + _model_rows("nominal_model", PAPER_ESTIMATED,
                                "observer's nominal model (finite_time, sliding_mode)") + [
    ParamSpec("observer_type", "string", "finite_time",
              "finite_time: observer (27) with the nominal model; sliding_mode: observer (43) "
              "with the nominal model; model_free: F̂ = 0, any number of joints, implicit "
              "discretization (docs/observer_tuning.md); kalman: a Kalman filter per joint "
              "(kalman.*), gains from ftc tune-observer",
              choices=OBSERVER_TYPES, read_only=True),
    ParamSpec("l1", "double_array", [30.0, 50.0], "diagonal of L1 of (27)/(43)", low=0.0,
              low_open=True, length=_J),
    ParamSpec("l2", "double_array", [500.0, 800.0],
              "diagonal of L2 of (27); for model_free the gain of the p̂2 correction (L2 of "
              "(27), or L3 of (43) when beta2 = 0)", low=0.0, low_open=True, length=_J),
    ParamSpec("l3", "double_array", [30.0, 20.0],
              "diagonal of L3 of (43) (sliding_mode, rad/s²); for model_free with order 2 the "
              "gain of the third state", low=0.0, low_open=True, length=_J),
    ParamSpec("beta1", "double", 0.7, "β1 of (27)/(43); (27) needs β1 = (1 + β2)/2", low=0.0,
              high=1.0, low_open=True),
    ParamSpec("beta2", "double", 0.4, "β2 of (27); model_free: 0 means the sgn of (43)",
              low=0.0, high=1.0),
    ParamSpec("beta3", "double", 0.0, "model_free, order 2: exponent of the third state",
              low=0.0, high=1.0),
    ParamSpec("order", "int", 1, "model_free: 1 (p̂1, p̂2) or 2 (adds an acceleration state)",
              low=1, high=2, read_only=True),
    ParamSpec("accel_bound", "double_array", [0.0, 0.0],
              "model_free: bound on |q̈| (order 1, rad/s²) or |d³q/dt³| (order 2) per joint; "
              "> 0 on every joint: Levant's rule sets the gains and exponents (l1, l2, l3, "
              "beta* unused); 0: l1, l2, l3, beta* as given", low=0.0, length=_J),
    ParamSpec("boundary_layer", "double", 0.0,
              "δ of (48) replacing sgn in (43) (rad); 0 keeps sgn", low=0.0),
    ParamSpec("substeps", "int", 10, "RK4 substeps per sample interval (finite_time, "
              "sliding_mode, discretization explicit)", low=1, high=10000),
    ParamSpec("discretization", "string", "explicit",
              "finite_time, sliding_mode: explicit (RK4 of (27)/(43) with substeps) or implicit "
              "(one backward-Euler step with the correction terms at the end of the step; "
              "docs/implicit.md)", choices=("explicit", "implicit"), read_only=True),
    ParamSpec("torque_source", "string", "topic",
              "finite_time, sliding_mode (and kalman with kalman.model_input): where the "
              "torque of each sample comes from: topic: "
              "ftc_controller/torque (the closed loop); effort: the effort field of the "
              "measurement (a robot that publishes measured joint torques, such as a Panda); "
              "a sample without one keeps the last", choices=("topic", "effort"),
              read_only=True),
    ParamSpec("max_gap", "double", 0.0,
              "a step longer than this (s) resets the estimator with a warning; 0: "
              "gap_periods x the observed period (median of the recent steps)", low=0.0),
    ParamSpec("gap_periods", "double", 50.0,
              "with max_gap 0: the longest step, in observed periods", low=1.0,
              low_open=True),
    ParamSpec("repeated_samples", "string", "auto",
              "skip: the same positions (every joint) under a new stamp are no new "
              "information (a host writing the latest sample again) and get no estimate; "
              "keep: only a repeated stamp is skipped; auto: keep in lockstep (every "
              "simulated sample is answered); in realtime skip once the clock recovery "
              "finds a host's stamps, keep before that and on the robot's own exact clock "
              "(joints standing still)",
              choices=("auto", "skip", "keep"), read_only=True),
    ParamSpec("clock_recovery", "string", "auto",
              "a source that samples on a fixed tick but is stamped by a host: on: "
              "estimate the tick period and each sample's tick online and use those "
              "instants; auto: the same, used while they make the motion more predictable "
              "than the stamps (exact stamps and true sampling instants stay); off: the "
              "stamps as they are; auto is off in lockstep (docs/observer_tuning.md)",
              choices=("auto", "on", "off"), read_only=True),
    ParamSpec("kalman.model", "string", "constant_acceleration",
              "kalman: the motion model per joint: constant_acceleration (states q, v, a, "
              "white jerk) or constant_jerk (q, v, a, j, white snap)",
              choices=("constant_acceleration", "constant_jerk"), read_only=True),
    ParamSpec("kalman.process_noise", "double_array", [100.0, 100.0],
              "kalman: power spectral density of the white jerk (rad²/s⁵; constant_jerk: "
              "snap, rad²/s⁷) per joint; ftc tune-observer picks it from a log", low=0.0,
              low_open=True, length=_J),
    ParamSpec("kalman.measurement_noise", "double_array", [1.0e-5, 1.0e-5],
              "kalman: standard deviation of the measured position per joint (rad)",
              low=0.0, low_open=True, length=_J),
    ParamSpec("kalman.maneuver_gate", "double", 5.0,
              "kalman: an innovation beyond this many standard deviations raises that "
              "step's process noise (a stop or an impact); 0: never", low=0.0),
    ParamSpec("kalman.model_input", "bool", False,
              "kalman: use F̂ = U = M0(q)^-1 (τ - h0(q, p̂2)) from the torque (torque_source) "
              "and the nominal model (the two-link arm of (49), or a URDF: urdf_path, "
              "robot_description) as the filter's input; false: no input, any robot",
              read_only=True),
    ParamSpec("kalman.input_gain", "double_array", [1.0, 1.0],
              "kalman with kalman.model_input: γ per joint, the filter's input is γ U (v' = γ U "
              "+ a); 1 trusts the model's acceleration fully, 0 ignores it; ftc tune-observer "
              "picks it per joint by the log's likelihood", low=0.0, high=1.0,
              length=_J, read_only=True),
    ParamSpec("stats_period", "double", 10.0,
              "log what the time base skipped, repaired and reset, per joint, every this "
              "many seconds (when something happened) and at shutdown; 0: at shutdown only",
              low=0.0),
]

CONTROLLER = SHARED + _model_rows("nominal_model", PAPER_ESTIMATED,
                                  "controller's model (M0, C0, F0)") + [
    ParamSpec("law", "string", "oftc",
              "ftc_state: (17) with measured velocity; oftc: (22)/(42) with the observer's "
              "velocity; fidc: (50) with measured velocity", choices=("ftc_state", "oftc", "fidc"),
              read_only=True),
    ParamSpec("velocity_source", "string", "observer",
              "measured: velocity field of /joint_states; observer: "
              "/velocity_observer/joint_states", choices=("measured", "observer"),
              read_only=True),
    ParamSpec("k1", "double_array", [50.0, 50.0], "diagonal of K1 of (16) (> 0)", low=0.0,
              low_open=True, length=_J),
    ParamSpec("k2", "double_array", [50.0, 50.0], "diagonal of K2 of (17) (> 0)", low=0.0,
              low_open=True, length=_J),
    ParamSpec("k3", "double_array", [20.0, 20.0], "diagonal of K3 of (22)/(42) (rad/s², >= 0)",
              low=0.0, length=_J),
    ParamSpec("alpha", "double", 0.8, "α of (16)-(17)", low=0.0, high=1.0, low_open=True,
              high_open=True),
    ParamSpec("singularity_threshold", "double", 0.01, "λ of (21) (rad); explicit switching",
              low=0.0, low_open=True),
    ParamSpec("singularity_delta", "double", 0.01, "Δ of (21) (rad); explicit switching",
              low=0.0, low_open=True),
    ParamSpec("switching", "string", "sgn",
              "K3 sgn(ẑ) as in (22)/(42), the boundary layer sat of (48), or implicit: the "
              "closed loop (18) stepped implicitly over the hold interval, sgn and Sig at the "
              "end of the step (docs/implicit.md; singularity_* unused)",
              choices=("sgn", "sat", "implicit")),
    ParamSpec("boundary_layer", "double", 0.05, "δ of (48) for switching = sat (rad/s)",
              low=0.0, low_open=True),
    ParamSpec("implicit.inertia_ratio", "double", 1.0,
              "switching = implicit: γ̂, the law plans over γ̂ times the hold interval, so that "
              "the plant may answer up to about 2 γ̂ times more strongly than the model "
              "(eigenvalues of M^-1 M0) without delay, about γ̂ with one period of delay; "
              "ftc tune computes it", low=0.0, low_open=True),
    ParamSpec("implicit.disturbance_filter", "double", 0.0,
              "switching = implicit: gain β of the one-step disturbance estimate (0: none; "
              "1: the raw estimate)", low=0.0, high=1.0),
    ParamSpec("kp", "double_array", [1000.0, 1000.0], "FIDC K_p of (50)", low=0.0,
              low_open=True, length=_J),
    ParamSpec("kd", "double_array", [500.0, 500.0], "FIDC K_d of (50)", low=0.0,
              low_open=True, length=_J),
    ParamSpec("alpha1", "double", 0.7, "FIDC α1 of (50)", low=0.0, high=1.0, low_open=True,
              high_open=True),
    ParamSpec("alpha2", "double", 2.0 * 0.7 / 1.7, "FIDC α2 of (50), 2α1/(α1 + 1)", low=0.0,
              high=1.0, low_open=True, high_open=True),
    ParamSpec("max_effort", "double_array", [100.0, 100.0],
              "per-joint torque limit; commands are clipped to ± this (N·m); default for a "
              "URDF model: its effort limits", low=0.0,
              low_open=True, length=_J),
    ParamSpec("reference.amplitude", "double_array", [1.0, 1.0],
              "q_d = offset + amplitude sin(2π f t + phase): amplitude (rad)", length=_J),
    ParamSpec("reference.frequency", "double", 1.0, "reference frequency f (Hz)", low=0.0),
    ParamSpec("reference.phase", "double_array", [0.0, 0.0], "reference phase (rad)",
              length=_J),
    ParamSpec("reference.offset", "double_array", [0.0, 0.0], "reference offset (rad)",
              length=_J),
    ParamSpec("command_topic", "string", "",
              "if set, also publish std_msgs/Float64MultiArray torques (ordered by joints) here, "
              "for a ros2_control effort forward_command_controller", read_only=True),
    ParamSpec("reference_type", "string", "sine",
              "sine: q_d is the reference.* sine (the paper's scenarios); trajectory: hold the "
              "measured position the controller starts at, then follow "
              "trajectory_msgs/JointTrajectory commands on ~/joint_trajectory with "
              "joint_trajectory_controller's semantics (docs/trajectories.md)",
              choices=REFERENCE_TYPES, read_only=True),
    ParamSpec("timeout_behavior", "string", "hold",
              "on deactivation (lifecycle) the controller sends this one command, then nothing: "
              "hold: bring the arm back to the last measured position (critically damped, "
              "the controller's model, gravity compensated); damp: brake to rest; zero: no "
              "torque. The plant then holds it, and applies its own timeout_behavior after "
              "its command_timeout", choices=("hold", "damp", "zero")),
    ParamSpec("timeout_bandwidth", "double", 20.0,
              "natural frequency ω of the deactivation command's hold or damp (rad/s)",
              low=0.0, low_open=True),
    ParamSpec("allow_partial_joints_goal", "bool", False,
              "reference_type trajectory: accept commands that name only some of the joints "
              "(the others stop smoothly and hold), as joint_trajectory_controller's "
              "parameter; false: such commands are refused"),
    ParamSpec("trajectory.stop_deceleration", "double_array", [5.0, 5.0],
              "reference_type trajectory: deceleration of a stop (an empty command, the joints "
              "a partial command leaves out) and of the settling after a last point given "
              "with a velocity (rad/s²); the slowest joint sets the duration, at least 0.1 s",
              low=0.0, low_open=True, length=_J),
    ParamSpec("trajectory.check_limits", "bool", True,
              "reference_type trajectory: refuse commands whose points or interpolation leave "
              "the URDF's position limits, or whose interpolated velocity exceeds its velocity "
              "limits (URDF models; the two-link model of (49) has none)"),
]

TABLES: dict[str, list[ParamSpec]] = {
    "plant_simulator": PLANT,
    "velocity_observer": OBSERVER,
    "ftc_controller": CONTROLLER,
}


def validate_node(node: str, values: Mapping[str, Any],
                  base_dirs: Sequence[Path | str] = ()) -> dict[str, Any]:
    """Validate a flat parameter set of one node (defaults fill the rest).

    The number of joints comes from ``joints``; every per-joint array must match it. With a
    URDF model (``urdf_path`` or ``robot_description``) the defaults of ``joints`` (the URDF's
    movable joints), ``max_effort`` (its effort limits) and friction (0) come from the URDF
    (:func:`urdf_defaults`), and a relative ``urdf_path`` is resolved against ``base_dirs``
    (the params file's folder), then the working directory: the checked set holds the
    absolute path.

    Raises
    ------
    FtcParameterError
        Naming the first offending parameter.
    """
    table = TABLES[node]
    values = dict(values)
    if values.get("urdf_path"):
        values["urdf_path"] = _resolved_urdf_path(values["urdf_path"], base_dirs)
    if node == "plant_simulator" and values.get("mjcf_path"):
        values["mjcf_path"] = _resolved_mjcf_path(values["mjcf_path"], base_dirs)
    for name, default in urdf_defaults(node, values).items():
        values.setdefault(name, default)
    joints_spec = next(s for s in table if s.name == "joints")
    joints = joints_spec.check(values.get("joints", joints_spec.default))
    if len(set(joints)) != len(joints):
        raise FtcParameterError("joints", f"expected distinct names, got {joints!r}")
    checked = validate(table, values, n_joints=len(joints))
    build_node_objects(node, checked)  # semantic checks (β1 = (1+β2)/2, M > 0, ...)
    return checked


def _resolved_urdf_path(value: Any, base_dirs: Sequence[Path | str]) -> Any:
    from ftc_control.core.dynamics.urdf import resolve_urdf_path
    if not isinstance(value, str):
        return value   # the table's check names the wrong type
    return str(resolve_urdf_path(value, base_dirs))


def _resolved_mjcf_path(value: Any, base_dirs: Sequence[Path | str]) -> Any:
    from ftc_control.core.dynamics.mujoco_model import resolve_mjcf_path
    if not isinstance(value, str):
        return value
    return str(resolve_mjcf_path(value, base_dirs))


def uses_urdf(p: Mapping[str, Any]) -> bool:
    """Whether a parameter set describes its robot by a URDF."""
    return bool(p.get("urdf_path") or p.get("robot_description"))


def _urdf_text(p: Mapping[str, Any]) -> tuple[str, str, str]:
    """(text, source, parameter) of a URDF model's parameter set."""
    from ftc_control.core.dynamics.urdf import urdf_text
    for name in ("urdf_path", "robot_description"):
        if not isinstance(p.get(name, ""), str):
            raise FtcParameterError(name, f"expected a string, got {p[name]!r}")
    text, source = urdf_text(p.get("urdf_path", ""), p.get("robot_description", ""))
    return text, source, ("robot_description" if p.get("robot_description") else "urdf_path")


def urdf_defaults(node: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults that a URDF model gives the node's parameters ({} without a URDF).

    ``joints``: the URDF's movable joints (tree order); ``max_effort``: their effort limits
    (the table's default where the URDF gives none); friction: 0 per joint (a URDF carries no
    friction the plant should use; ``<dynamics>`` is not read).
    """
    if not uses_urdf(values):
        if values.get("mjcf_path") and node == "plant_simulator":
            return _mjcf_defaults(values)
        return {}
    from ftc_control.core.dynamics.urdf import UrdfDocument, movable_joints
    text, source, what = _urdf_text(values)
    joints = values.get("joints")
    if joints is None:
        joints = movable_joints(text, source, what)
    if not isinstance(joints, (list, tuple)) or not all(isinstance(j, str) for j in joints):
        return {}   # the table's check names the culprit
    out: dict[str, Any] = {"joints": list(joints)}
    names = {s.name for s in TABLES[node]}
    for prefix in ("model", "nominal_model"):
        for kind in ("viscous_friction", "coulomb_friction", "armature", "torque_offset"):
            if f"{prefix}.{kind}" in names:
                out[f"{prefix}.{kind}"] = [0.0] * len(joints)
    if "max_effort" in names:
        doc = UrdfDocument(text, source, what)
        eff = [doc.joints[j].effort if j in doc.joints else math.inf for j in joints]
        fallback = next(s for s in TABLES[node] if s.name == "max_effort").default[0]
        out["max_effort"] = [e if math.isfinite(e) else fallback for e in eff]
    return out


def _mjcf_defaults(values: Mapping[str, Any]) -> dict[str, Any]:
    """A plant on an MJCF without a URDF: joints given (or none: the table names it), and
    friction, rotor inertia and offset 0 per joint (the file's own terms stay)."""
    joints = values.get("joints")
    if not isinstance(joints, (list, tuple)) or not all(isinstance(j, str) for j in joints):
        return {}
    return {f"model.{kind}": [0.0] * len(joints)
            for kind in ("viscous_friction", "coulomb_friction", "armature", "torque_offset")}


def _arm(p: Mapping[str, Any], prefix: str) -> TwoLinkArm:
    if len(p["joints"]) != 2:
        raise FtcParameterError("joints", f"the two-link arm of (49) has 2 joints, got "
                                          f"{len(p['joints'])}: {p['joints']!r} (for another "
                                          "robot give its URDF: urdf_path or "
                                          "robot_description)")
    for name in ("payload.link", "links.names", "coulomb_velocity"):
        if p.get(f"{prefix}.{name}"):
            raise FtcParameterError(f"{prefix}.{name}", "payload, links and coulomb_velocity need "
                                                        "a URDF model (urdf_path or "
                                                        "robot_description)")
    return TwoLinkArm(p[f"{prefix}.inertia"], p[f"{prefix}.viscous_friction"],
                      p[f"{prefix}.coulomb_friction"], prefix=prefix,
                      armature=p[f"{prefix}.armature"],
                      torque_offset=p[f"{prefix}.torque_offset"])


def model_changes(p: Mapping[str, Any], prefix: str) -> Any:
    """The :class:`ftc_control.core.dynamics.urdf.ModelChanges` of ``prefix`` (model, nominal_model)."""
    from ftc_control.core.dynamics.urdf import Inertial, ModelChanges
    payload = None
    if p[f"{prefix}.payload.link"]:
        payload = Inertial(p[f"{prefix}.payload.mass"], tuple(p[f"{prefix}.payload.com"]),
                           tuple(p[f"{prefix}.payload.inertia"]))
    links = tuple(p[f"{prefix}.links.names"])
    flat = list(p[f"{prefix}.links.inertial"])
    inertials: tuple[Any, ...] = ()
    if flat:
        if len(flat) != 10 * len(links):
            raise FtcParameterError(f"{prefix}.links.inertial",
                                    f"expected 10 values (mass, com x y z, ixx ixy ixz iyy iyz "
                                    f"izz) per link of {prefix}.links.names ({len(links)} "
                                    f"links: {10 * len(links)} values), got {len(flat)}")
        inertials = tuple(Inertial(flat[10 * i], tuple(flat[10 * i + 1:10 * i + 4]),
                                   tuple(flat[10 * i + 4:10 * i + 10]))
                          for i in range(len(links)))
    return ModelChanges(prefix=prefix, payload_link=p[f"{prefix}.payload.link"],
                        payload=payload, links=links,
                        mass_scale=tuple(p[f"{prefix}.links.mass_scale"]),
                        inertia_scale=tuple(p[f"{prefix}.links.inertia_scale"]),
                        inertials=inertials,
                        viscous_friction=tuple(p[f"{prefix}.viscous_friction"]),
                        coulomb_friction=tuple(p[f"{prefix}.coulomb_friction"]),
                        coulomb_velocity=p[f"{prefix}.coulomb_velocity"],
                        armature=tuple(p[f"{prefix}.armature"]),
                        torque_offset=tuple(p[f"{prefix}.torque_offset"]))


def model_of(p: Mapping[str, Any], prefix: str) -> Any:
    """The robot model of a checked parameter set: the plant's (``model``) or the controller's
    and observer's (``nominal_model``): a URDF model with its changes, or the two-link arm;
    the plant's on MuJoCo with ``engine: mujoco``."""
    if prefix == "model" and p.get("engine", "native") == "mujoco":
        return mujoco_plant_of(p)
    if p.get("mjcf_path"):
        raise FtcParameterError("mjcf_path", f"an MJCF model needs engine 'mujoco', got "
                                             f"{p.get('engine', 'native')!r}")
    if not uses_urdf(p):
        return _arm(p, prefix)
    text, source, what = _urdf_text(p)
    return _cached_urdf_model(text, source, tuple(p["joints"]), model_changes(p, prefix),
                              tuple(float(g) for g in p["gravity"]), what)


def mujoco_plant_of(p: Mapping[str, Any]) -> Any:
    """The plant's :class:`~ftc_control.core.dynamics.mujoco_model.MujocoArm` of a checked
    plant_simulator set (``engine: mujoco``): from ``mjcf_path``, else from the URDF."""
    from ftc_control.core.dynamics.mujoco_model import MujocoSettings
    mjcf = p.get("mjcf_path", "")
    urdf = _urdf_text(p) if (not mjcf and uses_urdf(p)) else None
    stamp = Path(mjcf).stat().st_mtime_ns if mjcf else 0
    settings = MujocoSettings(period=1.0 / float(p["rate_hz"]), substeps=int(p["substeps"]),
                              timestep=float(p["mujoco.timestep"]),
                              integrator=str(p["mujoco.integrator"]))
    return _cached_mujoco_model(mjcf, stamp, urdf, tuple(p["joints"]),
                                model_changes(p, "model"),
                                tuple(float(g) for g in p["gravity"]), settings)


@functools.lru_cache(maxsize=16)
def _cached_mujoco_model(mjcf: str, stamp: int, urdf: tuple[str, str, str] | None,
                         joints: tuple[str, ...], changes: Any, gravity: tuple[float, ...],
                         settings: Any) -> Any:
    # the model's MjData is a workspace: every integrate sets the whole state it reads
    from ftc_control.core.dynamics.mujoco_model import build_mujoco_model
    return build_mujoco_model(joints=joints, changes=changes, settings=settings,
                              gravity=gravity, urdf=urdf, mjcf_path=mjcf)


@functools.lru_cache(maxsize=32)
def _cached_urdf_model(text: str, source: str, joints: tuple[str, ...], changes: Any,
                       gravity: tuple[float, ...], what: str) -> Any:
    # a model is immutable (Pinocchio's Data is a workspace, not state): validation and the
    # node's objects, or the observer and the controller of ftc sim, may share one
    from ftc_control.core.dynamics.urdf import build_urdf_model
    return build_urdf_model(text, source, joints, changes, gravity=gravity, what=what)


def _check_limits(model: Any, name: str, low: np.ndarray, high: np.ndarray,
                  vel: np.ndarray | None = None) -> None:
    """Refuse a position range [low, high] (or a peak speed) outside the URDF's limits."""
    for i, joint in enumerate(model.joints):
        if low[i] < model.lower[i] - 1e-12 or high[i] > model.upper[i] + 1e-12:
            raise FtcParameterError(name, f"joint {joint}: [{low[i]:.4g}, {high[i]:.4g}] rad "
                                          f"leaves the model's joint limits [{model.lower[i]:.4g}, "
                                          f"{model.upper[i]:.4g}] rad")
        if vel is not None and vel[i] > model.velocity_limit[i] + 1e-12:
            raise FtcParameterError(name, f"joint {joint}: peak speed {vel[i]:.4g} rad/s exceeds "
                                          f"the URDF's velocity limit "
                                          f"{model.velocity_limit[i]:.4g} rad/s")


def controller_config(p: Mapping[str, Any]) -> ControllerConfig:
    """ControllerConfig from a checked ftc_controller parameter set."""
    return ControllerConfig(
        law=p["law"], n_joints=len(p["joints"]), k1=p["k1"], k2=p["k2"], k3=p["k3"],
        alpha=p["alpha"], lam=p["singularity_threshold"], delta_phi=p["singularity_delta"],
        switching=p["switching"], boundary_layer=p["boundary_layer"], kp=p["kp"], kd=p["kd"],
        alpha1=p["alpha1"], alpha2=p["alpha2"], max_effort=p["max_effort"],
        inertia_ratio=p["implicit.inertia_ratio"],
        disturbance_filter=p["implicit.disturbance_filter"], period=1.0 / p["rate_hz"])


def observer_config(p: Mapping[str, Any]) -> ObserverConfig:
    """ObserverConfig from a checked velocity_observer parameter set (model-based kinds)."""
    return ObserverConfig(kind=p["observer_type"], n_joints=len(p["joints"]), l1=p["l1"],
                          l2=p["l2"], l3=p["l3"], beta1=p["beta1"], beta2=p["beta2"],
                          boundary_layer=p["boundary_layer"], substeps=p["substeps"],
                          discretization=p["discretization"])


def differentiator_config(p: Mapping[str, Any]) -> Any:
    """DifferentiatorConfig of the model-free observer from checked velocity_observer params.

    With ``accel_bound > 0`` on every joint, Levant's rule
    (:func:`ftc_control.core.observers.differentiator.gains_for_bound`) sets the gains *and* the
    exponents of the robust exact differentiator of that order, and ``l1, l2, l3, beta*`` are
    not used; with ``accel_bound`` 0 on every joint, those parameters are used as given.
    """
    from ftc_control.core.observers.differentiator import DifferentiatorConfig, gains_for_bound

    order = int(p["order"])
    bound = np.array(p["accel_bound"], dtype=float)
    if np.all(bound > 0):
        return gains_for_bound(bound, bound.size, order=order)
    if np.any(bound > 0):
        raise FtcParameterError("accel_bound", f"expected a bound > 0 on every joint (Levant's "
                                               f"rule) or 0 on every joint (l1, l2 as given), "
                                               f"got {bound.tolist()}")
    if order == 2:
        return DifferentiatorConfig(p["l1"], p["l2"], p["l3"], p["beta1"], p["beta2"],
                                    p["beta3"])
    return DifferentiatorConfig(p["l1"], p["l2"], None, p["beta1"], p["beta2"])


def timebase_config(p: Mapping[str, Any]) -> Any:
    """TimebaseConfig from checked velocity_observer params (``auto`` resolved).

    ``repeated_samples`` and ``clock_recovery`` ``auto``: in lockstep the simulated plant's
    stamps are its true instants and every sample must be answered, so ``keep`` and
    ``off``; in realtime both stay ``auto`` (repeats: ``skip`` when there is no clock
    recovery to tell a robot's own exact clock).
    """
    from ftc_control.core.observers.timebase import TimebaseConfig

    lockstep = p["timing_mode"] == "lockstep"
    repeats = p["repeated_samples"]
    clock = p["clock_recovery"]
    if lockstep and repeats == "auto":
        repeats = "keep"
    if lockstep and clock == "auto":
        clock = "off"
    if repeats == "auto" and clock == "off":
        repeats = "skip"   # no clock to tell exact stamps from a host's
    return TimebaseConfig(max_gap=float(p["max_gap"]), gap_periods=float(p["gap_periods"]),
                          repeats=repeats, clock=clock)


def kalman_config(p: Mapping[str, Any]) -> Any:
    """KalmanConfig from checked velocity_observer params."""
    from ftc_control.core.observers.kalman import KalmanConfig

    return KalmanConfig(p["kalman.process_noise"], p["kalman.measurement_noise"],
                        model=p["kalman.model"], maneuver_gate=float(p["kalman.maneuver_gate"]),
                        n=len(p["joints"]), input_gain=p["kalman.input_gain"])


def trajectory_config(p: Mapping[str, Any], nominal: Any) -> TrajectoryConfig:
    """The controller's :class:`TrajectoryConfig`: its joints, the limits of its model (a
    URDF's position and velocity limits; none for the two-link arm of (49)), and the
    ``allow_partial_joints_goal`` and ``trajectory.*`` parameters."""
    n = len(p["joints"])
    lower = np.asarray(getattr(nominal, "lower", np.full(n, -np.inf)), dtype=float)
    upper = np.asarray(getattr(nominal, "upper", np.full(n, np.inf)), dtype=float)
    velocity = np.asarray(getattr(nominal, "velocity_limit", np.full(n, np.inf)), dtype=float)
    return TrajectoryConfig(tuple(p["joints"]), lower, upper, velocity,
                            np.asarray(p["trajectory.stop_deceleration"], dtype=float),
                            allow_partial_joints_goal=bool(p["allow_partial_joints_goal"]),
                            check_limits=bool(p["trajectory.check_limits"]))


def reference_of(p: Mapping[str, Any]) -> SineReference:
    """The controller's reference trajectory."""
    return SineReference(p["reference.amplitude"], p["reference.frequency"],
                         p["reference.phase"], p["reference.offset"])


def hardware_joints(p: Mapping[str, Any], arm: Any) -> list[tuple[str, float | None]]:
    """Every joint a driver of this plant reports (ros2_control's ``/joint_states``), in the
    model's order: the scenario's (None) and the others with the position the plant holds
    them at (a MuJoCo model's held joints; a URDF's other movable joints at 0 or the limit
    nearest to it, where the native plant locks them).

    Parameters
    ----------
    p : mapping
        A checked plant_simulator parameter set.
    arm : PlantModel
        Its model (``build_node_objects(...)["plant"]``).
    """
    hw = getattr(arm, "hardware", None)
    if hw is not None:
        return list(hw)
    joints = list(p["joints"])
    if not uses_urdf(p):
        return [(j, None) for j in joints]
    from ftc_control.core.dynamics.urdf import UrdfDocument
    text, source, what = _urdf_text(p)
    out: list[tuple[str, float | None]] = []
    for name, info in UrdfDocument(text, source, what).joints.items():
        if name in joints:
            out.append((name, None))
        else:
            lo, hi = info.lower, info.upper
            out.append((name, min(max(0.0, lo), hi) if lo <= hi else 0.0))
    return out


PLANT_TOPICS = ("joint_states", "plant/ground_truth", "clock")


def wait_for_nodes(entries: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """The plant's ``wait_for_nodes``: which node must subscribe to which of its topics.

    Parameters
    ----------
    entries : sequence of str
        ``NAME`` (every topic of :data:`PLANT_TOPICS`) or ``NAME@TOPIC`` (that one; a name
        may come several times). ``@``, not ``:``, so that ``-p wait_for_nodes:=[...]`` on the
        command line needs no quotes.

    Returns
    -------
    dict
        Node name -> topics (relative names, as in :data:`PLANT_TOPICS`).

    Raises
    ------
    FtcParameterError
        For an empty name or an unknown topic, naming ``wait_for_nodes``.
    """
    out: dict[str, tuple[str, ...]] = {}
    for entry in entries:
        name, sep, topic = (part.strip() for part in entry.partition("@"))
        if not name or "/" in name:
            raise FtcParameterError("wait_for_nodes", f"expected NAME or NAME@TOPIC with a "
                                                      f"node name, got {entry!r}")
        topics = (topic.strip("/"),) if sep else PLANT_TOPICS
        if topics[0] not in PLANT_TOPICS:
            raise FtcParameterError("wait_for_nodes", f"in {entry!r}: expected a topic among "
                                                      f"{', '.join(PLANT_TOPICS)}, got "
                                                      f"{topic!r}")
        out[name] = tuple(dict.fromkeys(out.get(name, ()) + topics))
    return out


def build_node_objects(node: str, p: Mapping[str, Any]) -> dict[str, Any]:
    """Core objects of a node from its checked parameters (raises FtcParameterError)."""
    if node == "plant_simulator":
        if p["command_delay"] and p["timing_mode"] != "lockstep":
            raise FtcParameterError("command_delay", f"a simulated delay needs timing_mode "
                                                     f"lockstep (realtime has its own); got "
                                                     f"{p['command_delay']} with "
                                                     f"{p['timing_mode']!r}")
        plant = model_of(p, "model")
        if uses_urdf(p) or p["engine"] == "mujoco":
            q0 = np.asarray(p["initial_position"], dtype=float)
            _check_limits(plant, "initial_position", q0, q0)
        return {"plant": plant, "wait_for": wait_for_nodes(p["wait_for_nodes"])}
    if node == "velocity_observer":
        out: dict[str, Any] = {"timebase": timebase_config(p)}
        if p["observer_type"] == "kalman":
            out["kalman"] = kalman_config(p)
            if p["kalman.model_input"]:
                out["nominal"] = model_of(p, "nominal_model")
        elif p["observer_type"] != "model_free":
            out["observer"] = observer_config(p)
            out["nominal"] = model_of(p, "nominal_model")
        else:
            out["differentiator"] = differentiator_config(p)
        return out
    if node == "ftc_controller":
        cfg = controller_config(p)
        if cfg.law == "ftc_state" or cfg.law == "fidc":
            if p["velocity_source"] != "measured":
                raise FtcParameterError(
                    "velocity_source", f"law {cfg.law!r} uses the measured velocity ((17), (50)); "
                                       f"expected 'measured', got {p['velocity_source']!r}")
        nominal = model_of(p, "nominal_model")
        reference = reference_of(p)
        if uses_urdf(p) and p["reference_type"] == "sine":   # inside the robot's limits
            amp = np.abs(np.asarray(p["reference.amplitude"], dtype=float))
            off = np.asarray(p["reference.offset"], dtype=float)
            _check_limits(nominal, "reference.amplitude", off - amp, off + amp,
                          amp * 2.0 * math.pi * float(p["reference.frequency"]))
        return {"controller": cfg, "nominal": nominal, "reference": reference,
                "trajectory": trajectory_config(p, nominal)}
    raise FtcParameterError("node", f"unknown node {node!r}")


@dataclass(frozen=True)
class ScenarioFile:
    """A params file split per node: ``params[node]`` is the checked flat parameter set."""

    path: Path | None
    params: dict[str, dict[str, Any]]

    @property
    def name(self) -> str:
        """The scenario label."""
        return str(self.params["ftc_controller"]["scenario"])


def node_section(doc: Mapping[str, Any], key: str, path: Any) -> dict[str, Any]:
    """The flat ``{dotted_name: value}`` parameters of one section of a params file.

    ``use_sim_time`` (rclpy's own parameter) is left out; a missing section is empty.

    Raises
    ------
    FtcParameterError
        If the section is not ``key: {ros__parameters: {...}}``.
    """
    section = doc.get(key, {}) or {}
    if not isinstance(section, Mapping) or set(section) - {"ros__parameters"}:
        raise FtcParameterError(key, f"{path}: expected '{key}: {{ros__parameters: {{...}}}}'")
    params = section.get("ros__parameters", {}) or {}
    if not isinstance(params, Mapping):
        raise FtcParameterError(key, f"{path}: ros__parameters must be a mapping")
    flat = flatten(params)
    flat.pop("use_sim_time", None)
    return flat


def node_key(doc: Mapping[str, Any], node: str) -> str | None:
    """The key of ``node``'s section in a params-file document, written as ROS 2 matches it
    (``node``, ``/node`` or ``/**/node``); None if it has none."""
    return next((k for k in (node, f"/{node}", f"/**/{node}") if k in doc), None)


def node_values(doc: Mapping[str, Any], path: Path | str | None = None, every: bool = True
                ) -> dict[str, dict[str, Any]]:
    """The flat, not yet validated parameters of each node of a params-file document: its
    own section (keyed ``node``, ``/node`` or ``/**/node``) over the ``/**`` values its table
    knows. ``every=False``: the nodes the file has a section for only.

    Raises
    ------
    FtcParameterError
        For a document that is not a mapping of node names, a node given twice, an unknown
        node, or an unknown parameter under ``/**``.
    """
    if not isinstance(doc, Mapping):
        raise FtcParameterError("file", f"{path}: expected a ROS 2 params file (a mapping of "
                                        f"node names), got {type(doc).__name__}")
    # node keys may be written 'node', '/node' or '/**/node' (matches under any namespace)
    renamed: dict[str, Any] = {}
    for key, value in doc.items():
        name = key
        if key != "/**":
            name = key[4:] if key.startswith("/**/") else key.lstrip("/")
        if name in renamed:
            raise FtcParameterError(key, f"{path}: node {name} is given twice")
        renamed[name] = value
    unknown = set(renamed) - set(NODES) - {"/**"}
    if unknown:
        raise FtcParameterError(sorted(unknown)[0], f"{path}: unknown node (expected "
                                                    f"{', '.join(('/**',) + NODES)})")
    shared = node_section(renamed, "/**", path)
    known_anywhere = {s.name for t in TABLES.values() for s in t}
    for name in shared:
        if name not in known_anywhere:
            raise FtcParameterError(name, f"{path}: unknown parameter under /**")
    out: dict[str, dict[str, Any]] = {}
    for node in NODES:
        if node not in renamed and not every:
            continue
        names = {s.name for s in TABLES[node]}
        values = {k: v for k, v in shared.items() if k in names}
        values.update(node_section(renamed, node, path))
        out[node] = values
    return out


def parse_scenario(doc: Mapping[str, Any], path: Path | str | None = None) -> ScenarioFile:
    """Split and validate a params-file document (already parsed YAML)."""
    return scenario_from_values(node_values(doc, path), path)


def scenario_from_values(values: Mapping[str, Mapping[str, Any]],
                         path: Path | str | None = None) -> ScenarioFile:
    """Validate the flat parameters of each node (:func:`node_values`) as one scenario.

    ``path`` is the params file they came from (a relative ``urdf_path`` resolves against its
    folder). Raises FtcParameterError naming the first offending parameter, or ``joints`` if
    the nodes disagree on them.
    """
    base_dirs = (Path(path).resolve().parent,) if path else ()
    out = {node: validate_node(node, vals, base_dirs) for node, vals in values.items()}
    joints = {node: tuple(p["joints"]) for node, p in out.items()}
    if len(set(joints.values())) != 1:
        raise FtcParameterError("joints", f"{path}: nodes disagree on joints: {joints}")
    return ScenarioFile(Path(path) if path else None, out)


def read_params_file(path: str | Path) -> Any:
    """The parsed YAML of a params file.

    Raises
    ------
    FtcParameterError
        If the file cannot be read or is not YAML (the message names the file).
    """
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except OSError as exc:
        raise FtcParameterError("params", f"cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise FtcParameterError("params", f"{path} is not valid YAML: {exc}") from None


def load_scenario(path: str | Path) -> ScenarioFile:
    """Read and validate a params file.

    Raises
    ------
    FtcParameterError
        If the file is missing, not YAML, or any parameter is invalid (the message names it).
    """
    return parse_scenario(read_params_file(path), path)


def config_dir() -> Path:
    """The folder holding the shipped scenario files (source tree or installed share/)."""
    here = Path(__file__).resolve().parents[3] / "config"
    if here.is_dir():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("ftc_control")) / "config"
    except Exception:  # noqa: BLE001 - no ament index: fall back to the source layout
        return here


def scenario_path(name: str) -> Path:
    """Path of a shipped scenario file by name (``oftc1`` -> ``config/oftc1.yaml``)."""
    path = config_dir() / f"{name}.yaml"
    if not path.is_file():
        raise FtcParameterError("scenario", f"no shipped scenario {name!r} (looked for {path})")
    return path



def apply_overrides(doc: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``[NODE:]NAME=VALUE`` overrides to a params-file document (in place, returned).

    ``NAME`` is a dotted parameter name; without ``NODE`` it goes under ``/**``. ``VALUE`` is
    parsed as YAML (``1000.0``, ``[1.0, 2.0]``, ``sat``).

    Raises
    ------
    FtcParameterError
        For a malformed override.
    """
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise FtcParameterError("--set", f"expected [NODE:]NAME=VALUE, got {item!r}")
        node, _, name = key.rpartition(":")
        node = node or "/**"
        if node not in NODES and node != "/**":
            raise FtcParameterError("--set", f"unknown node {node!r} in {item!r}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise FtcParameterError("--set", f"cannot parse the value of {item!r}") from None
        section = doc.setdefault(node, {}).setdefault("ros__parameters", {})
        parts = name.split(".")
        for part in parts[:-1]:
            section = section.setdefault(part, {})
        section[parts[-1]] = value
    return doc


def load_scenario_with(path: str | Path, overrides: list[str] | None = None) -> ScenarioFile:
    """:func:`load_scenario` with ``--set`` style overrides applied."""
    if not overrides:
        return load_scenario(path)
    doc = read_params_file(path)
    if not isinstance(doc, dict):
        raise FtcParameterError("params", f"{path}: expected a ROS 2 params file")
    return parse_scenario(apply_overrides(doc, overrides), path)

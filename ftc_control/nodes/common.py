"""Pieces shared by the three control nodes: QoS, input checks, throttled warnings.

Nothing here computes control: the nodes hand arrays to :mod:`ftc_control.core`.
"""
from __future__ import annotations

import math
import re
import sys
import time
import weakref
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from rclpy.node import Node
from rclpy.qos import (HistoryPolicy, QoSProfile, ReliabilityPolicy, DurabilityPolicy,
                       qos_profile_sensor_data)

from ftc_control.core.simulation.scenario import validate_node
from ftc_control.core.spec import ParamSpec
from ftc_control.errors import FtcError, FtcInputError
from ftc_control.nodes.tuning import request_cpu_latency, set_realtime_priority
from ftc_control.messages.joint_state import JointSelector, JointStateArrays, decode_joint_state
from ftc_control.nodes.params import ParameterBinding, declare_table

#: Lockstep subscriptions: reliable, volatile, and deep enough that nothing is dropped. With
#: measured velocity the plant and the controller do not wait for the observer, which may fall
#: behind by seconds of samples; every one of them must still reach it, in order. (A sample is
#: acknowledged once it is in the reader's history, so the writers can stay shallow.)
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: Publishers of the control topics: reliable, volatile. The history is what a reliable
#: subscriber that falls behind (a recorder during a disk stall) can still catch up on: 1000
#: samples, about 0.4 s of a lockstep run at 2,300 steps/s. Publishing to a subscriber in
#: another process cost the same with 100, 1000 or 10000 here (34-39 µs median).
PUBLISH = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
#: Best effort accepts reliable and best-effort publishers (joint_state_broadcaster, bags).
SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos_profile_sensor_data.depth,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)


#: Lockstep inputs of the controller (measurement, estimate) and of the plant (torque): best
#: effort. The loop has at most one message in flight per topic, so nothing is dropped in
#: practice, and a lost one stalls the loop only until the plant's watchdog sends the sample
#: again (RESEND_PERIOD in plant_simulator), which the other nodes answer as before. Best
#: effort spares every step the reliable protocol's heartbeats and acknowledgements, which cost
#: each process thread wake-ups (about 10 % of the loop rate on the 2-core machine of
#: issue 3). The writers stay reliable, so a recorder still gets every message.
LOOP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                  reliability=ReliabilityPolicy.BEST_EFFORT,
                  durability=DurabilityPolicy.VOLATILE)


def input_qos(timing_mode: str) -> QoSProfile:
    """QoS for the observer's subscriptions: reliable in lockstep, sensor-data otherwise.

    The observer runs off the loop when the controller uses the measured velocity and must
    still see every sample, in order (it has no way to ask for one again).
    """
    return RELIABLE if timing_mode == "lockstep" else SENSOR


def loop_input_qos(timing_mode: str) -> QoSProfile:
    """QoS for the controller's and the plant's subscriptions: :data:`LOOP` in lockstep,
    sensor-data otherwise."""
    return LOOP if timing_mode == "lockstep" else SENSOR


#: What varies between two warnings of one kind: numbers, and lists or remarks in brackets.
_VARIABLE = re.compile(r"\[[^\]]*\]|\([^)]*\)|[-+]?(?:\d[\d.]*(?:e[-+]?\d+)?|inf|nan)\b",
                       re.IGNORECASE)


class Throttle:
    """Warnings at most once per ``period`` seconds per kind, with a count of the ones held back.

    The kind of a warning is its ``key`` and its message with the numbers and bracketed lists
    blanked out: two different problems (a missing joint, then an array of the wrong length)
    are each reported at once, while a stream repeating one problem is reported once per
    ``period``.
    """

    MAX_KINDS = 256

    def __init__(self, node: Node, period: float = 2.0) -> None:
        self._log = node.get_logger()
        self._period = period
        self._last: dict[tuple[str, str], float] = {}
        self._held: dict[tuple[str, str], int] = {}

    def warn(self, key: str, message: str, *, error: bool = False) -> None:
        """Log ``message`` (as an error if ``error``) unless its kind was logged less than
        ``period`` ago."""
        kind = (key, _VARIABLE.sub("#", message))
        now = time.monotonic()
        if now - self._last.get(kind, -1e9) >= self._period:
            held = self._held.pop(kind, 0)
            suffix = f" ({held} more like this since the last one)" if held else ""
            # two call sites: rclpy's logger refuses one call site with two severities
            if error:
                self._log.error(message + suffix)
            else:
                self._log.warning(message + suffix)
            if len(self._last) >= self.MAX_KINDS:
                self._last.clear()
            self._last[kind] = now
        else:
            self._held[kind] = self._held.get(kind, 0) + 1


def decode_positions(data: bytes, selector: JointSelector, *, need_velocity: bool = False
                     ) -> tuple[JointStateArrays, np.ndarray, np.ndarray | None]:
    """Decode a JointState and pick the node's joints; raise FtcInputError when unusable.

    Returns
    -------
    msg : JointStateArrays
    q : ndarray, shape (n,)
        Positions of the selected joints (rad), finite.
    v : ndarray or None
        Velocities of the selected joints when ``need_velocity`` (rad/s), finite.
    """
    msg = decode_joint_state(data)
    q = selector.select(msg, "position")
    if q is None:
        raise FtcInputError(f"JointState has no positions (names {list(msg.names)})")
    if not all_finite(q):
        raise FtcInputError(f"JointState has non-finite positions {q.tolist()} for "
                            f"{list(selector.wanted)}")
    v = None
    if need_velocity:
        v = selector.select(msg, "velocity")
        if v is None:
            raise FtcInputError("JointState has no velocities, but this controller uses the "
                                "measured velocity (set publish_velocity: true on the plant)")
        if not all_finite(v):
            raise FtcInputError(f"JointState has non-finite velocities {v.tolist()}")
    return msg, np.array(q, dtype=float), None if v is None else np.array(v, dtype=float)


def bind_parameters(node: Node, name: str, build: Callable[[dict[str, Any]], Any],
                    apply: Callable[[Any], None] | None = None, *,
                    cli_args: Sequence[str] | None = None,
                    state: Callable[[], str] | None = None) -> ParameterBinding:
    """Declare the node's table of :mod:`ftc_control.core.simulation.scenario`; validate whole sets.

    ``build(checked_values) -> object`` turns a checked set into what the node works with; a
    live change is validated (table, then ``build``) before anything is applied. A relative
    ``urdf_path`` resolves against the folders of the node's ``--params-file`` files (from
    ``cli_args`` and the process's arguments), then the working directory; with a URDF model
    the defaults of ``joints``, ``max_effort`` and friction come from the URDF.

    ``state`` (a lifecycle node's state label): nothing is validated here, the node's
    configure does it (:meth:`ParameterBinding.configure`); see :func:`declare_table`.
    """
    from ftc_control.core.simulation.scenario import TABLES, urdf_defaults

    dirs = params_file_dirs(list(sys.argv) + list(cli_args or []))

    def validator(values: dict[str, Any]) -> Any:
        return build(validate_node(name, values, dirs))

    # /** keys of a scenario file reach every node: only names no node knows are typos
    known = {s.name for table in TABLES.values() for s in table}
    overrides = getattr(node, "_parameter_overrides", {})
    strangers = sorted(k for k in overrides if k not in known and k != "use_sim_time"
                       and not k.startswith("qos_overrides."))
    if strangers:
        node.get_logger().warning(
            f"ignoring unknown parameters {', '.join(strangers)} (a typo in the params file?)")
    given = {k: getattr(v, "value", v) for k, v in overrides.items()
             if k in ("urdf_path", "robot_description", "joints", "mjcf_path")}
    if "joints" in given and not isinstance(given["joints"], list):
        given["joints"] = list(given["joints"])
    try:
        if isinstance(given.get("urdf_path"), str) and given["urdf_path"]:
            from ftc_control.core.dynamics.urdf import resolve_urdf_path
            given["urdf_path"] = str(resolve_urdf_path(given["urdf_path"], dirs))
        defaults = urdf_defaults(name, given)
    except FtcError:
        if state is None:
            raise
        defaults = {}     # a lifecycle node's configure reports it (validate_node again)
    binding = declare_table(node, _sized_table(TABLES[name], overrides, defaults), validator,
                            apply, unknown="ignore", state=state)
    apply_os_settings(node, binding.values)
    return binding


def params_file_dirs(args: Sequence[str]) -> tuple[Path, ...]:
    """Folders of the ``--params-file FILE`` arguments in ``args`` (ROS arguments)."""
    out: list[Path] = []
    for i, arg in enumerate(args):
        path = None
        if arg == "--params-file" and i + 1 < len(args):
            path = args[i + 1]
        elif arg.startswith("--params-file="):
            path = arg.partition("=")[2]
        if path:
            d = Path(path).expanduser().resolve().parent
            if d not in out:
                out.append(d)
    return tuple(out)


def apply_os_settings(node: Node, values: Mapping[str, Any]) -> None:
    """The shared parameters that tune the process, not the node: ``cpu_dma_latency_us``
    and, in realtime mode, ``realtime_priority`` (see :mod:`ftc_control.nodes.tuning`).

    Both are read-only, so this runs once, when the node's table is declared.
    """
    log = node.get_logger()
    request = request_cpu_latency(int(values["cpu_dma_latency_us"]), log.warning)
    if request is not None:
        # released with the node object, and by the kernel when the process ends
        weakref.finalize(node, request.close)
        log.info(f"holding a CPU wake-up latency request of {request.microseconds} µs on "
                 f"{request.device}")
    priority = int(values["realtime_priority"])
    if values["timing_mode"] == "realtime" and priority > 0:
        if set_realtime_priority(priority, log.warning):
            log.info(f"threads under SCHED_FIFO, priority {priority}")


def _sized_table(table: Sequence[ParamSpec], overrides: Mapping[str, Any],
                 defaults: Mapping[str, Any] | None = None) -> list[ParamSpec]:
    """``table`` with its per-joint defaults sized for the node's joints, and ``defaults``
    (a URDF model's: joints, effort limits, friction) in place of the table's.

    The same rule as :func:`ftc_control.core.spec.validate`: :meth:`ParamSpec.default_for`.
    """
    defaults = defaults or {}
    joints_spec = next(s for s in table if s.name == "joints")
    joints = (overrides["joints"].value if "joints" in overrides
              else defaults.get("joints", joints_spec.default))
    n = len(joints) if isinstance(joints, Sequence) and not isinstance(joints, str) else 0
    return [replace(spec, default=defaults[spec.name]) if spec.name in defaults
            else replace(spec, default=spec.default_for(n or None)) for spec in table]


def all_finite(values: np.ndarray) -> bool:
    """Whether every entry of a short 1-D array is finite.

    The same answer as ``np.all(np.isfinite(values))`` in a tenth of the time for a few joints
    (numpy's per-call overhead is most of the cost at this size).
    """
    return all(map(math.isfinite, values.tolist()))


def finite_or_zero(values: np.ndarray) -> tuple[np.ndarray, bool]:
    """``values`` if all finite, else zeros; and whether it was finite."""
    if all_finite(values):
        return values, True
    return np.zeros_like(values), False

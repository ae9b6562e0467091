"""The three control nodes as managed (lifecycle) nodes, and their ``/diagnostics``.

:class:`ManagedNode` is an ``rclpy.lifecycle.LifecycleNode`` with the standard states and
transitions, served by the standard ``lifecycle_msgs`` services (``~/change_state``,
``~/get_state``, ``~/get_available_states``, ``~/get_available_transitions``) and
``~/transition_event``. It is a structural wrapper: a node keeps its callbacks and writes

* ``configure_node()``: what its constructor used to do after declaring its parameters (the
  models, the kernels, the publishers and subscriptions); it reads
  ``self.params.current`` / ``self.params.values``, which configure has just validated as a
  whole. Every entity it creates is destroyed again by cleanup (and by a failed configure).
* ``activate_node()`` / ``deactivate_node()``: start and stop the work; ``self.active`` says
  which, and the callbacks return at once while it is False.
* ``cleanup_node()`` (optional): release what is not an rclpy entity (a worker process).
* ``health()``: a :class:`ftc_control.core.diagnostics.Health` for ``/diagnostics``.

Transitions:

configure
    :meth:`~ftc_control.nodes.params.ParameterBinding.configure` validates the parameters as
    a whole, then ``configure_node``. Any error: FAILURE, the reason in the log (``configure
    failed: ...``), the entities made so far destroyed, the node stays unconfigured.
activate
    If structural parameters changed while inactive, the node first configures again with
    them (cleanup, configure). Then ``activate_node``.
deactivate, cleanup, shutdown
    ``deactivate_node``; destroy what configure made; both, then the process ends (status 0).
error processing
    Cleanup; the node returns to unconfigured.

Each transition is logged with its duration (``lifecycle: configure: unconfigured ->
inactive in 41.2 ms``). Parameter ``autostart`` (default true) configures and activates the
node in its constructor, so a node started without a supervisor runs at once, as a plain node
does; a failed configure then raises, and the process ends with status 2 as before.

Diagnostics: ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics`` at 1 Hz in every state,
one status named after the node (levels and thresholds:
:mod:`ftc_control.core.diagnostics`). A node marks its loop events with :meth:`loop_event`.
"""
from __future__ import annotations

import time
import traceback
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from ftc_control.core import diagnostics as dg
from ftc_control.errors import FtcError
from ftc_control.nodes.params import ParameterBinding

__all__ = ["ManagedNode", "DIAGNOSTICS_PERIOD"]

#: Seconds between two /diagnostics messages of a node.
DIAGNOSTICS_PERIOD = 1.0
SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE

_GROUPS = ("publishers", "subscriptions", "timers", "clients", "services")


class ManagedNode(LifecycleNode):
    """Base of the control nodes: lifecycle transitions around the node's own bodies."""

    params: ParameterBinding

    def __init__(self, name: str, *, context: Context | None = None,
                 cli_args: Sequence[str] | None = None) -> None:
        super().__init__(name, context=context, cli_args=cli_args)
        self.active = False
        self.configured = False
        self.configure_error: BaseException | None = None
        self._owned: dict[str, list[Any]] = {g: [] for g in _GROUPS}
        self._finishing = False
        #: True while activate configures again (structural parameters changed while
        #: inactive): a node may carry over what it received meanwhile
        self.reconfiguring = False
        self.thresholds = dg.Thresholds()
        self._loop_times: list[float] = []
        self._window_start = time.perf_counter()
        self._last_event: float | None = None
        self._activated = time.perf_counter()
        # rclpy's ~/change_state raises (and the process dies) on a transition the current
        # state does not have; rclcpp answers success false: so does this node
        service = self._service_change_state
        served = service.callback

        def change_state(request: Any, response: Any) -> Any:
            try:
                return served(request, response)
            except _rclpy.RCLError as exc:
                self.get_logger().warning(
                    f"lifecycle: refused transition {request.transition.id} "
                    f"{request.transition.label!r} in state {self.state_label()}: {exc}")
                response.success = False
                return response
        service.callback = change_state
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)

    # --- what a node writes -------------------------------------------------------------
    def configure_node(self) -> None:
        """Build from ``self.params``: models, kernels, publishers, subscriptions, timers."""

    def activate_node(self) -> None:
        """Start the work (``self.active`` is True from here on)."""

    def deactivate_node(self) -> None:
        """Stop the work (called with ``self.active`` already False)."""

    def cleanup_node(self) -> None:
        """Release what configure made that is not an rclpy entity."""

    def health(self) -> dg.Health:
        """The node's figures for /diagnostics."""
        return dg.Health(self.state_label(), False, 1.0)

    # --- start-up -----------------------------------------------------------------------
    def start(self) -> None:
        """The end of a node's constructor: with ``autostart``, configure and activate.

        Raises
        ------
        FtcError
            The reason configure or activate failed (the process ends with status 2).
        """
        if not self.params.values.get("autostart", True):
            self.get_logger().info(
                f"{self.get_name()}: unconfigured (autostart false): waiting for "
                f"{self.get_fully_qualified_name()}/change_state")
            return
        for trigger, what in ((self.trigger_configure, "configure"),
                              (self.trigger_activate, "activate")):
            if trigger() != SUCCESS:
                exc = self.configure_error
                # nobody else holds this node: destroyed here, or the process hangs at exit
                self.destroy_node()
                if isinstance(exc, FtcError):
                    raise exc
                raise FtcError(f"{self.get_name()}: {what} failed at start-up"
                               + (f": {exc}" if exc is not None else ""))

    def state_label(self) -> str:
        """The lifecycle state: ``unconfigured``, ``inactive``, ``active``, ``finalized``."""
        return str(self._state_machine.current_state[1])

    # --- transitions --------------------------------------------------------------------
    def _entities(self) -> dict[str, set[int]]:
        return {g: {id(e) for e in getattr(self, g)} for g in _GROUPS}

    def _new_since(self, before: dict[str, set[int]]) -> dict[str, list[Any]]:
        return {g: [e for e in getattr(self, g) if id(e) not in before[g]] for g in _GROUPS}

    def _destroy(self, owned: dict[str, list[Any]]) -> None:
        kill = {"publishers": self.destroy_publisher,
                "subscriptions": self.destroy_subscription, "timers": self.destroy_timer,
                "clients": self.destroy_client, "services": self.destroy_service}
        for group, entities in owned.items():
            for e in entities:
                kill[group](e)

    def _done(self, what: str, before: str, t0: float) -> None:
        self.get_logger().info(
            f"lifecycle: {what}: {before} -> {self.state_label_after(what, before)} in "
            f"{1e3 * (time.perf_counter() - t0):.1f} ms")

    @staticmethod
    def state_label_after(what: str, before: str) -> str:
        """The state a successful transition ``what`` leads to from ``before``."""
        return {"configure": "inactive", "activate": "active", "deactivate": "inactive",
                "cleanup": "unconfigured", "shutdown": "finalized"}.get(what, before)

    def _configure(self) -> None:
        before = self._entities()
        try:
            self.params.configure()
            self.configure_node()
        except BaseException:
            self._destroy(self._new_since(before))
            raise
        self._owned = self._new_since(before)
        self.configured = True

    def _cleanup(self) -> None:
        if self.configured:
            try:
                self.cleanup_node()
            finally:
                self._destroy(self._owned)
                self._owned = {g: [] for g in _GROUPS}
                self.configured = False

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        t0 = time.perf_counter()
        self.configure_error = None
        try:
            self._configure()
        except Exception as exc:   # noqa: BLE001 - any reason: FAILURE, said in the log
            self.configure_error = exc
            what = str(exc) if isinstance(exc, FtcError) else (
                f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
            self.get_logger().error(f"lifecycle: configure failed: {what}; the node stays "
                                    "unconfigured")
            return FAILURE
        self._done("configure", state.label, t0)
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        t0 = time.perf_counter()
        try:
            if self.params.restructure:
                self.get_logger().info("lifecycle: structural parameters changed while "
                                       "inactive: configuring again with them")
                self.reconfiguring = True
                try:
                    self._cleanup()
                    self._configure()
                finally:
                    self.reconfiguring = False
            self.active = True
            self._loop_times.clear()
            self._last_event = None
            self._window_start = self._activated = time.perf_counter()
            self.activate_node()
        except Exception as exc:   # noqa: BLE001
            self.active = False
            self.configure_error = exc
            self.get_logger().error(f"lifecycle: activate failed: {exc}")
            return FAILURE
        self._done("activate", state.label, t0)
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        t0 = time.perf_counter()
        self.active = False
        self.deactivate_node()
        self._done("deactivate", state.label, t0)
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        t0 = time.perf_counter()
        self._cleanup()
        self._done("cleanup", state.label, t0)
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        t0 = time.perf_counter()
        if self.active:
            self.active = False
            if not self._finishing:     # at process end the node's final command is sent
                self.deactivate_node()
        if not self._finishing:
            self._cleanup()
            # finalized: nothing is left to do; the process ends (status 0) once the
            # service's answer is out
            self.create_timer(0.1, self.context.try_shutdown)
        self._done("shutdown", state.label, t0)
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        try:
            self._cleanup()
        except Exception as exc:   # noqa: BLE001
            self.get_logger().error(f"lifecycle: cleanup after an error failed: {exc}")
        self.get_logger().error(f"lifecycle: error in {state.label}: back to unconfigured")
        return SUCCESS

    def finish(self) -> None:
        """At process end (after ``before_shutdown``): the shutdown transition, so that
        ``~/transition_event`` says finalized; no second command, no teardown of entities
        (the process destroys the node next)."""
        self._finishing = True
        if self.state_label() in ("unconfigured", "inactive", "active"):
            try:
                self.trigger_shutdown()
            except Exception:   # noqa: BLE001 - the process ends anyway
                pass

    # --- diagnostics --------------------------------------------------------------------
    def loop_event(self, now: float | None = None) -> None:
        """Mark one event of the node's loop (a step, an estimate, a torque) at ``now``."""
        self._loop_times.append(time.perf_counter() if now is None else now)

    def take_window(self) -> dg.LoopWindow:
        """The loop figures since the last report; starts the next window."""
        now = time.perf_counter()
        times, self._loop_times = self._loop_times, []
        period = 1.0 / float(self.params.values.get("rate_hz", 1000.0))
        win = dg.loop_window(times, self._window_start, now, period,
                             self.thresholds.late_factor, self._last_event, self._activated)
        if times:
            self._last_event = times[-1]
        self._window_start = now
        return win

    def _publish_diagnostics(self) -> None:
        if self.state_label() == "finalized":
            return
        try:
            h = self.health() if self.configured else dg.Health(
                self.state_label(), self.params.values.get("timing_mode") == "realtime",
                float(self.params.values.get("rate_hz", 0.0)))
        except Exception as exc:   # noqa: BLE001 - a report must not stop the node
            h = dg.Health(self.state_label(), False, 0.0)
            self.get_logger().warning(f"diagnostics: {exc}")
        level, message, values = dg.evaluate(h, self.thresholds)
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        st = DiagnosticStatus()
        st.level = bytes([level])
        st.name = self.get_fully_qualified_name()
        st.message = message
        st.hardware_id = "ftc_control"
        st.values = [KeyValue(key=k, value=v) for k, v in values]
        msg.status = [st]
        self.pub_diag.publish(msg)

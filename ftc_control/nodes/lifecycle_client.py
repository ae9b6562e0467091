"""A client of a lifecycle node's ``lifecycle_msgs`` services, and the ordered bring-up.

:class:`LifecycleClient` asks one managed node (``~/change_state``, ``~/get_state``,
``~/get_available_transitions``) through a node and an executor of the caller's (the test's
peer, ``ftc demo``'s monitor), spinning that executor until each answer comes.
:class:`ResidualGate` decides from the observer's ``/diagnostics`` when its estimate has
settled (``ftc demo --managed`` activates the controller then).
"""
from __future__ import annotations

import math
import time
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState

from ftc_control.errors import FtcError

__all__ = ["LifecycleClient", "ResidualGate", "TRANSITIONS"]

#: Transition names -> lifecycle_msgs ids (shutdown depends on the state: see
#: :meth:`LifecycleClient.change`).
TRANSITIONS = {"configure": Transition.TRANSITION_CONFIGURE,
               "cleanup": Transition.TRANSITION_CLEANUP,
               "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE}
_SHUTDOWN = {"unconfigured": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
             "inactive": Transition.TRANSITION_INACTIVE_SHUTDOWN,
             "active": Transition.TRANSITION_ACTIVE_SHUTDOWN}


class LifecycleClient:
    """The lifecycle services of the node ``target`` (its fully qualified name).

    Parameters
    ----------
    node : rclpy.node.Node
        The caller's node (the clients are created on it).
    executor : rclpy.executors.Executor
        Spun until each answer arrives (it must serve ``node``).
    target : str
        e.g. ``/ftc_controller`` or ``/oftc1/ftc_controller``.
    """

    def __init__(self, node: Any, executor: Any, target: str) -> None:
        self.node, self.executor, self.target = node, executor, target.rstrip("/")
        self._change = node.create_client(ChangeState, f"{self.target}/change_state")
        self._get = node.create_client(GetState, f"{self.target}/get_state")
        self._transitions = node.create_client(GetAvailableTransitions,
                                               f"{self.target}/get_available_transitions")

    def wait(self, timeout: float) -> bool:
        """Wait until the node's services are there (True), at most ``timeout`` s."""
        end = time.monotonic() + timeout
        for client in (self._change, self._get, self._transitions):
            while not client.service_is_ready():
                if time.monotonic() > end:
                    return False
                self.executor.spin_once(timeout_sec=0.05)
        return True

    def _call(self, client: Any, request: Any, timeout: float) -> Any:
        if not client.service_is_ready() and not self.wait(timeout):
            raise FtcError(f"{self.target}: its lifecycle services did not come up within "
                           f"{timeout:g} s")
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done():
            left = end - time.monotonic()
            if left <= 0:
                client.remove_pending_request(future)
                raise FtcError(f"{self.target}: no answer from {client.srv_name} within "
                               f"{timeout:g} s")
            self.executor.spin_once(timeout_sec=min(left, 0.05))
        return future.result()

    def state(self, timeout: float = 10.0) -> str:
        """The node's state label (``unconfigured``, ``inactive``, ``active``, ``finalized``)."""
        return str(self._call(self._get, GetState.Request(), timeout).current_state.label)

    def available(self, timeout: float = 10.0) -> list[str]:
        """Labels of the transitions available from the node's state."""
        resp = self._call(self._transitions, GetAvailableTransitions.Request(), timeout)
        return [t.transition.label for t in resp.available_transitions]

    def change(self, transition: str, timeout: float = 60.0) -> tuple[bool, float]:
        """Ask for ``transition`` (``configure``, ``activate``, ``deactivate``, ``cleanup``,
        ``shutdown``); (whether it succeeded, seconds from request to answer)."""
        if transition == "shutdown":
            tid = _SHUTDOWN[self.state(timeout)]
        elif transition in TRANSITIONS:
            tid = TRANSITIONS[transition]
        else:
            raise FtcError(f"unknown transition {transition!r}: expected one of "
                           f"{', '.join([*TRANSITIONS, 'shutdown'])}")
        req = ChangeState.Request()
        req.transition.id = tid
        t0 = time.monotonic()
        resp = self._call(self._change, req, timeout)
        return bool(resp.success), time.monotonic() - t0


class ResidualGate:
    """Has the observer's residual stayed below ``bound`` for ``hold`` seconds?

    Fed with the observer's /diagnostics statuses (:meth:`feed`: the key/values of one status
    and its arrival time). A window without a residual (no new sample: the plant waiting)
    neither breaks nor extends the run; a residual above the bound, or not finite, starts it
    again. :attr:`settled` holds once the residuals since the first one of the run have all
    been at most ``bound`` over at least ``hold`` s.
    """

    def __init__(self, bound: float, hold: float) -> None:
        self.bound, self.hold = bound, hold
        self.since: float | None = None
        self.last: float = math.nan
        self.settled = False

    def feed(self, values: dict[str, str], now: float) -> bool:
        """One status of the observer; :attr:`settled`."""
        text = values.get("observer_residual_rad")
        if text is None or values.get("lifecycle_state") != "active":
            return self.settled
        try:
            r = float(text)
        except ValueError:
            return self.settled
        if r == r:                    # nan: no new sample in that window
            self.last = r
            if not r <= self.bound:
                self.since = None
            elif self.since is None:
                self.since = now
        if self.since is not None and now - self.since >= self.hold:
            self.settled = True
        return self.settled

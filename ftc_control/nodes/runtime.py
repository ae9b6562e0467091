"""Spinning and process life cycle for the ftc_control nodes.

Two pieces:

:class:`FastSpinner`
    A single-threaded rclpy executor for event-driven lockstep nodes. rclpy's
    ``SingleThreadedExecutor`` rebuilds a wait set, a generator and a
    coroutine ``Task`` for every callback it runs; at a few hundred
    microseconds per lockstep step that bookkeeping is a large share of the
    budget. FastSpinner keeps **one** ``rclpy`` wait set and the lists of the
    node's entities, and rebuilds them only when the node's entities change
    (rclpy's node calls ``executor.wake()`` whenever one is created or
    destroyed). Each turn it re-adds the cached handles to the wait set
    (``rcl_wait`` empties it), blocks in ``rcl_wait`` with the GIL released,
    and calls the ready callbacks directly.

    It serves *every* entity of its nodes, not only the hot topics:
    subscriptions (raw ones hand the callback the serialized ``bytes``),
    timers, services (so the parameter services keep working and
    ``ros2 param set`` from another process is answered), clients, guard
    conditions and waitables (QoS event handlers). Callbacks that return a
    coroutine are run as rclpy ``Task`` objects, like rclpy does. It wakes
    on its own guard condition (:meth:`FastSpinner.wake`, used by
    ``spin_until_future_complete`` and by :func:`run_node` on a signal), on
    rclpy's SIGINT guard condition, and on context shutdown. QoS event
    handlers (rclpy makes some for every publisher and subscription) are
    looked at ten times a second rather than on every wake; with nothing to
    do, the loop sleeps in ``rcl_wait`` and wakes at that rate only.

    Measured against rclpy's ``EventsExecutor`` (issue 26, ``bench/bench_executor.py``: the
    three lifecycle nodes of oftc1, 3 s simulated per run, fast / events interleaved run by
    run, three pairs, on the shared 2-core machine with five other engineers' work on it):
    realtime 1 kHz p50 latency 0.31-0.35 ms with FastSpinner against 0.44-0.46 ms with
    EventsExecutor in every pair (median 0.345 against 0.452 ms, events 31 % worse), p99
    0.61-0.65 against 0.59-0.61 ms (events 7 % better), late periods 0.03-0.17 % against
    0.10-0.27 %; the lifecycle services answered ``~/get_state`` while the loop ran in a
    median 1.00 against 1.05 ms. Lockstep steps per second spread from 192 to 2213 between
    runs of the same set-up (eight interleaved pairs, 2-3 s simulated: medians 652 against
    577 steps/s, the pairs' ratios from 0.35 to 2.5): the machine's load, not the executor,
    decided them. A later batch in a quieter hour (load 2, four pairs, 2 s each) gave
    events / fast: lockstep 3004 / 2924 steps/s (1.03), realtime p50 0.356 / 0.385 ms, p99
    0.609 / 0.665 ms, late 0.13 / 0.15 %, ``~/get_state`` median 1.07 / 1.03 ms. Pooled over
    all pairs the figures the issue names (lockstep steps/s, late share, p99, the services)
    are within 5 % or better for EventsExecutor; its p50 is not (26 % worse, pooled).

    The rule would switch; the switch was tried (``FTC_EXECUTOR`` defaulting to ``events``)
    and the node tests failed with it: a lockstep graph that never started
    (test_graph_trajectory), the lockstep graph across network namespaces
    (test_hosts, both discovery set-ups), and the recorder ending with status 1 on
    ``SystemError: null argument to internal routine`` from EventsExecutor's
    ``spin_until_future_complete`` at shutdown (test_diagnostics). So the nodes keep
    FastSpinner until those are understood; ``FTC_EXECUTOR=events`` selects the other.

    Callback groups are not consulted: everything runs in the spinning thread,
    one callback at a time (what a ``MutuallyExclusiveCallbackGroup`` would
    give). Entities must not be destroyed from *another* thread while it
    spins (the handles stay "in use" until the next rebuild, so rclpy defers
    their destruction safely, but the callback may still run once).

:func:`run_node`
    ``main()`` of a node process: a fresh rclpy context, the node built by a
    callback, spin until SIGINT/SIGTERM, the node's ``before_shutdown()`` hook
    while the context is still alive (e.g. the controller's final zero
    torque), clean destruction, exit status 0. rclpy's own signal handlers
    shut the context down *before* user code learns of the signal, which
    makes a last publish impossible; run_node therefore installs Python
    handlers for SIGINT and SIGTERM and a wake-up pipe that a small thread
    turns into a future the spinner waits on.
"""
from __future__ import annotations

import faulthandler
import gc
import inspect
import os
import signal
import sys
import threading
import time
from contextlib import ExitStack
from typing import Any, Callable, Iterable, Optional, Sequence

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.event_handler import EventHandler
from rclpy.executors import ExternalShutdownException, Executor, await_or_execute
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.task import Future, Task
from rclpy.utilities import timeout_sec_to_nsec

from ftc_control.errors import FtcError
from ftc_control.nodes.exit_timer import ExitTimer

__all__ = ["FastSpinner", "run_node"]


class FastSpinner(Executor):
    """Single-threaded executor with one reused wait set (see the module docstring).

    Parameters
    ----------
    node : Node, optional
        A node to serve; more can be added with :meth:`add_node`.
    context : Context, optional
        Defaults to the node's context (or rclpy's default context).

    Examples
    --------
    >>> spinner = FastSpinner(node)
    >>> spinner.add_raw_subscription("/joint_states", JointState, on_bytes, 10)
    >>> spinner.spin()   # until the context shuts down or spinner.shutdown()
    """

    #: Seconds between two looks at the QoS event handlers (see :meth:`spin_once`).
    EVENT_POLL_PERIOD = 0.1

    def __init__(self, node: Optional[Node] = None, *, context: Optional[Context] = None) -> None:
        if context is None and node is not None:
            context = node.context
        super().__init__(context=context)
        self._check_entities = True
        self._signature: tuple = ()
        self._ws: Any = None
        self._in_use = ExitStack()
        self._subs: list[Subscription] = []
        self._sub_handles: list[Any] = []
        self._sub_by_ptr: dict[int, Subscription] = {}
        self._timers: list[Any] = []
        self._timer_by_ptr: dict[int, Any] = {}
        self._clients: list[Any] = []
        self._client_by_ptr: dict[int, Any] = {}
        self._services: list[Any] = []
        self._service_by_ptr: dict[int, Any] = {}
        self._guards: list[Any] = []
        self._guard_by_ptr: dict[int, Any] = {}
        self._waitables: list[Any] = []
        self._waitables_always: list[Any] = []
        self._events = False
        self._next_event_poll = 0.0
        self._woken_by: Optional[Future] = None
        self._handles: tuple[list, list, list, list, list] = ([], [], [], [], [])
        if node is not None:
            self.add_node(node)

    # -- entity bookkeeping -------------------------------------------------------------

    def wake(self) -> None:
        """Wake the spin loop (thread-safe); it re-checks the nodes' entities."""
        self._check_entities = True
        super().wake()

    def add_node(self, node: Node) -> bool:  # noqa: D102 - documented in Executor
        self._check_entities = True
        return super().add_node(node)

    def remove_node(self, node: Node) -> None:  # noqa: D102
        self._check_entities = True
        super().remove_node(node)

    def add_raw_subscription(self, topic: str, msg_type: Any, callback: Callable[[bytes], None],
                             qos: QoSProfile | int, *, node: Optional[Node] = None) -> Subscription:
        """Subscribe to ``topic`` and hand ``callback`` the serialized message.

        Parameters
        ----------
        topic : str
            Topic name (resolved by the node: remappings and namespace apply).
        msg_type : type
            The ROS message class (for type support and discovery only).
        callback : callable(bytes)
            Receives the CDR bytes, encapsulation header included (decode with
            :mod:`ftc_control.messages.joint_state`).
        qos : QoSProfile or int
            QoS profile or history depth.
        node : Node, optional
            The node to create it on; defaults to the only node served.

        Returns
        -------
        Subscription
        """
        if node is None:
            nodes = self.get_nodes()
            if len(nodes) != 1:
                raise ValueError(f"add_raw_subscription: pass node=, the spinner serves {len(nodes)}")
            node = nodes[0]
        return node.create_subscription(msg_type, topic, callback, qos, raw=True)

    def _entity_signature(self, nodes: Iterable[Node]) -> tuple:
        sig: list[int] = []
        for node in nodes:
            sig.append(id(node))
            for group in (node.subscriptions, node.timers, node.clients, node.services,
                          node.guards, node.waitables):
                sig.append(-1)
                sig.extend(id(e) for e in group)
        return tuple(sig)

    def _release(self) -> None:
        self._in_use.close()
        self._in_use = ExitStack()

    def _rebuild(self) -> None:
        """Collect the nodes' entities, mark their handles in use, size a new wait set."""
        nodes = self.get_nodes()
        self._release()
        stack = self._in_use

        def usable(handle: Any) -> bool:
            try:
                stack.enter_context(handle)
                return True
            except InvalidHandle:
                return False

        subs = [s for n in nodes for s in n.subscriptions if usable(s.handle)]
        timers = [t for n in nodes for t in n.timers if usable(t.handle)]
        clients = [c for n in nodes for c in n.clients if usable(c.handle)]
        services = [s for n in nodes for s in n.services if usable(s.handle)]
        guards = [g for n in nodes for g in n.guards if usable(g.handle)]
        waitables = []
        for n in nodes:
            for w in n.waitables:
                try:
                    stack.enter_context(w)
                except InvalidHandle:
                    continue
                waitables.append(w)
        own = [g for g in (self._guard, self._sigint_gc) if g is not None and usable(g.handle)]
        context_handle = self._context.handle
        if context_handle is None:
            raise RuntimeError("FastSpinner: the context is not initialized (call rclpy.init)")
        stack.enter_context(context_handle)
        n_events = 0
        n_extra = [0, 0, 0, 0, 0]  # subscriptions, guards, timers, clients, services
        for w in waitables:
            counts = w.get_num_entities()
            n_events += counts.num_events
            n_extra[0] += counts.num_subscriptions
            n_extra[1] += counts.num_guard_conditions
            n_extra[2] += counts.num_timers
            n_extra[3] += counts.num_clients
            n_extra[4] += counts.num_services
        self._ws = _rclpy.WaitSet(
            len(subs) + n_extra[0], len(guards) + len(own) + n_extra[1],
            len(timers) + n_extra[2], len(clients) + n_extra[3],
            len(services) + n_extra[4], n_events, self._context.handle)
        self._subs = subs
        self._sub_by_ptr = {s.handle.pointer: s for s in subs}
        self._timers = timers
        self._timer_by_ptr = {t.handle.pointer: t for t in timers}
        self._clients = clients
        self._client_by_ptr = {c.handle.pointer: c for c in clients}
        self._services = services
        self._service_by_ptr = {s.handle.pointer: s for s in services}
        self._guards = guards
        self._guard_by_ptr = {g.handle.pointer: g for g in guards}
        self._waitables = waitables
        self._waitables_always = [w for w in waitables if not isinstance(w, EventHandler)]
        self._events = len(self._waitables_always) < len(waitables)
        self._next_event_poll = 0.0
        self._handles = ([s.handle for s in subs], [g.handle for g in guards + own],
                         [t.handle for t in timers], [c.handle for c in clients],
                         [s.handle for s in services])
        self._signature = self._entity_signature(nodes)

    # -- running callbacks --------------------------------------------------------------

    def _call(self, callback: Callable, *args: Any) -> None:
        # a callback of this turn may have shut the context down (a plant at max_duration):
        # the others that were ready with it must not run on (publish from) a dead context
        if not self._context.ok():
            return
        result = callback(*args)
        if inspect.iscoroutine(result):
            self._start_task(result)

    def _start_task(self, coroutine: Any) -> None:
        task = Task(coroutine, executor=self)
        task()
        if not task.done():
            with self._tasks_lock:
                self._tasks.append((task, None, None))
        elif task.exception() is not None:
            raise task.exception()

    def _run_tasks(self) -> None:
        with self._tasks_lock:
            tasks = list(self._tasks)
        for task, _, _ in tasks:
            if not task.executing() and not task.done():
                task()
                if task.done() and task.exception() is not None:
                    raise task.exception()
        with self._tasks_lock:
            self._tasks = [t for t in self._tasks if not t[0].done()]

    def _serve(self, srv: Any) -> None:
        request, header = srv.handle.service_take_request(srv.srv_type.Request)
        if header is None:
            return
        if inspect.iscoroutinefunction(srv.callback):
            async def reply() -> None:
                response = await await_or_execute(srv.callback, request, srv.srv_type.Response())
                srv.send_response(response, header)
            self._start_task(reply())
        else:
            srv.send_response(srv.callback(request, srv.srv_type.Response()), header)

    def _answer(self, client: Any) -> None:
        header, response = client.handle.take_response(client.srv_type.Response)
        if header is None:
            return
        try:
            future = client.get_pending_request(header.request_id.sequence_number)
        except KeyError:
            return  # the request was cancelled
        future._set_executor(self)
        future.set_result(response)

    # -- the loop -----------------------------------------------------------------------

    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        """Wait once (at most ``timeout_sec``; None blocks) and run every ready callback.

        QoS event handlers (incompatible QoS, lost messages ...) are added to the wait set at
        most every :attr:`EVENT_POLL_PERIOD` seconds: an event stays pending until it is
        taken, so it is reported within that period, and the hot path saves two Python calls
        per handler and wake.

        Raises
        ------
        ExternalShutdownException
            If the context was shut down (e.g. by rclpy's signal handler).
        """
        if self._is_shutdown:
            return
        if self._tasks:
            self._run_tasks()
        if self._check_entities:
            self._check_entities = False
            if self._ws is None or self._entity_signature(self.get_nodes()) != self._signature:
                self._rebuild()
        ws = self._ws
        subs, guards, timers, clients, services = self._handles
        ws.clear_entities()
        for h in subs:
            ws.add_subscription(h)
        for h in guards:
            ws.add_guard_condition(h)
        for h in timers:
            ws.add_timer(h)
        for h in clients:
            ws.add_client(h)
        for h in services:
            ws.add_service(h)
        waitables = self._waitables_always
        if self._events:
            now = time.monotonic()
            left = self._next_event_poll - now
            if left <= 0.0:
                waitables = self._waitables
                self._next_event_poll = now + self.EVENT_POLL_PERIOD
            elif timeout_sec is None or timeout_sec < 0 or timeout_sec > left:
                timeout_sec = left
        for w in waitables:
            w.add_to_wait_set(ws)
        ws.wait(timeout_sec_to_nsec(timeout_sec))
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()

        if subs:
            for ptr in ws.get_ready_entities("subscription"):
                sub = self._sub_by_ptr.get(ptr)
                if sub is None:
                    continue
                try:
                    info = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:
                    continue
                if info is None:
                    continue
                if sub._callback_type is Subscription.CallbackType.MessageOnly:
                    self._call(sub.callback, info[0])
                else:
                    self._call(sub.callback, *info)
        if timers:
            for ptr in ws.get_ready_entities("timer"):
                tmr = self._timer_by_ptr.get(ptr)
                if tmr is None:
                    continue
                try:
                    if not tmr.handle.is_timer_ready():
                        continue
                    tmr.handle.call_timer()
                except InvalidHandle:
                    continue
                self._call(tmr.callback)
        if services:
            for ptr in ws.get_ready_entities("service"):
                srv = self._service_by_ptr.get(ptr)
                if srv is not None:
                    self._serve(srv)
        if clients:
            for ptr in ws.get_ready_entities("client"):
                client = self._client_by_ptr.get(ptr)
                if client is not None:
                    self._answer(client)
        if self._guards:
            for ptr in ws.get_ready_entities("guard_condition"):
                gc = self._guard_by_ptr.get(ptr)
                if gc is not None and gc.callback is not None:
                    self._call(gc.callback)
        for w in waitables:
            if w.is_ready(ws):
                data = w.take_data()
                for future in getattr(w, "_futures", ()):
                    future._set_executor(self)
                self._start_task(w.execute(data))

    def _wake_on(self, future: Future) -> None:
        """Have ``future`` wake the loop when it completes: once per future, not per turn."""
        if future is not self._woken_by:   # held, so that its id cannot be reused
            self._woken_by = future
            future.add_done_callback(lambda _: self.wake())

    def spin_once_until_future_complete(self, future: Future, timeout_sec: Any = None) -> None:
        """Like :meth:`spin_once`; ``future`` wakes the loop when it completes."""
        self._wake_on(future)
        timeout = getattr(timeout_sec, "timeout", timeout_sec)
        self.spin_once(timeout)

    def spin_until_future_complete(self, future: Future, timeout_sec: Optional[float] = None
                                   ) -> None:
        """Run callbacks until ``future`` is done, the timeout passes or the spinner stops.

        (rclpy's version goes through :meth:`spin_once_until_future_complete` every turn; this
        one registers the wake-up once and keeps the turn lean.)
        """
        self._wake_on(future)
        end = None if timeout_sec is None or timeout_sec < 0 else time.monotonic() + timeout_sec
        while not future.done() and not self._is_shutdown and self._context.ok():
            if end is None:
                self.spin_once(None)
            else:
                left = end - time.monotonic()
                if left <= 0.0:
                    return
                self.spin_once(left)

    def spin(self) -> None:
        """Run callbacks until the context shuts down or :meth:`shutdown` is called."""
        while self._context.ok() and not self._is_shutdown:
            self.spin_once()

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        """Stop spinning and release the entities' handles (then safe to destroy the node)."""
        self._is_shutdown = True
        try:
            self._release()
        except InvalidHandle:
            pass
        self._ws = None
        return super().shutdown(timeout_sec)


# --------------------------------------------------------------------------- process main


class _SignalStop:
    """SIGINT/SIGTERM -> a completed future, without shutting the context down.

    Python runs signal handlers only between bytecodes of the main thread,
    which sits in ``rcl_wait`` with the GIL released. ``signal.set_wakeup_fd``
    makes the C-level handler write the signal number to a pipe; a daemon
    thread blocked on that pipe completes :attr:`future`, whose done-callback
    wakes the executor. A second signal raises KeyboardInterrupt in the main
    thread (for a node stuck in a callback).

    ``stop_deadline`` (s, or None): the process ends that long after the first signal (or
    the end of the spin, whichever comes first), whatever holds it up. Past it, every
    thread's stack goes to stderr and the process exits with status 0 if the node had
    stopped (its spin ended, ``before_shutdown`` ran) and only the teardown hung, else 1.
    Should C code hold the GIL (so that no Python thread runs), faulthandler prints the
    stacks and an :class:`~ftc_control.nodes.exit_timer.ExitTimer` ends the process with the
    same status :attr:`BACKSTOP_DELAY` later. ``teardown_deadline`` (s, or None): the same,
    counted from the end of ``before_shutdown`` (a recorder: its bag is closed by then).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)
    #: Seconds after ``stop_deadline`` at which the watchdog that needs no GIL ends it all.
    BACKSTOP_DELAY = 0.3

    def __init__(self, stop_deadline: Optional[float] = None,
                 teardown_deadline: Optional[float] = None) -> None:
        self.stop_deadline = stop_deadline
        self.teardown_deadline = teardown_deadline
        self.future = Future()
        self.signum: int | None = None
        self.node_stopped = False    # see mark_stopped
        self._exit_timer = ExitTimer()
        self._arm_lock = threading.Lock()
        self._armed = False
        self._count = 0
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self._old_handlers = {s: signal.signal(s, self._handler) for s in self.SIGNALS}
        self._old_fd = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, name="ftc-signal-watch", daemon=True)
        self._thread.start()

    def _handler(self, signum: int, frame: Any) -> None:
        self._count += 1
        if self._count > 1:
            raise KeyboardInterrupt

    def _watch(self) -> None:
        while True:
            try:
                data = os.read(self._read, 1)
            except OSError:
                return
            if not data or data == b"\xff":  # closed, or our own "stop watching" byte
                return
            self.signum = data[0]
            if not self.future.done():
                self.arm_deadline()
                self.future.set_result(data[0])

    def arm_deadline(self) -> None:
        """Start the stop deadline (at the first signal, or when the spin ends for another
        reason: ``max_duration``, an external shutdown); once only."""
        if self.stop_deadline is not None:
            self._arm(self.stop_deadline, "the stop began")

    def mark_stopped(self) -> None:
        """The node's spin ended and ``before_shutdown`` ran: a hang from here on (the
        teardown) ends the process with status 0; the teardown deadline starts now."""
        self.node_stopped = True
        if self._exit_timer.deadline is not None:
            self._exit_timer.arm(self._exit_timer.deadline, 0)
        if self.teardown_deadline is not None:
            self._arm(self.teardown_deadline, "the node stopped")

    def _arm(self, seconds: float, since: str) -> None:
        with self._arm_lock:
            if self._armed:
                return
            self._armed = True
        timer = threading.Timer(seconds, self._deadline_passed, (seconds, since))
        timer.daemon = True
        timer.start()
        # the same without the GIL, should C code hold it: stacks, then _exit from C
        backstop = seconds + self.BACKSTOP_DELAY
        if self._exit_timer.arm(time.monotonic() + backstop, 0 if self.node_stopped else 1):
            faulthandler.dump_traceback_later(backstop - 0.1, exit=False)
        else:
            faulthandler.dump_traceback_later(backstop, exit=True)

    def _deadline_passed(self, seconds: float, since: str) -> None:
        what = ("its teardown (DDS) did not finish" if self.node_stopped
                else "the node did not stop")
        try:
            sys.stdout.flush()
            print(f"ftc_control: still running {seconds:g} s after {since}: {what}; ending "
                  f"the process. Every thread's stack:", file=sys.stderr, flush=True)
            faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
            sys.stderr.flush()
        finally:
            os._exit(0 if self.node_stopped else 1)

    def close(self) -> None:
        """Restore the signal handlers (an armed stop deadline stays: the process is ending)."""
        signal.set_wakeup_fd(self._old_fd)
        for s, old in self._old_handlers.items():
            signal.signal(s, old)
        try:
            os.write(self._write, b"\xff")
        except OSError:
            pass
        self._thread.join(timeout=1.0)
        os.close(self._write)
        os.close(self._read)


#: Seconds from SIGINT/SIGTERM to the end of a control node's process, at the most (plus
#: ``_SignalStop.BACKSTOP_DELAY`` if C code holds the GIL); a stop takes about 0.2 s.
STOP_DEADLINE = 1.2


#: Environment variable naming the executor of :func:`run_node` (``fast``: FastSpinner, the
#: default; ``events``: rclpy's experimental EventsExecutor); for ``bench/bench_executor.py``.
EXECUTOR_ENV = "FTC_EXECUTOR"


def events_executor(node: Node) -> Executor:
    """rclpy's ``EventsExecutor`` on the node's context (spun with finite timeouts only: in
    rclpy 7.1 an unbounded spin takes a core and runs nothing)."""
    from rclpy.experimental.events_executor import EventsExecutor
    return EventsExecutor(context=node.context)


def default_executor_factory() -> Callable[[Node], Executor]:
    """The executor :func:`run_node` uses: :data:`EXECUTOR_ENV`, else FastSpinner."""
    choice = os.environ.get(EXECUTOR_ENV, "fast").strip().lower() or "fast"
    if choice == "fast":
        return FastSpinner
    if choice == "events":
        return events_executor
    raise FtcError(f"{EXECUTOR_ENV}: expected 'fast' or 'events', got {choice!r}")


def run_node(build: Callable[[Context], Node], args: Optional[Sequence[str]] = None, *,
             executor_factory: Optional[Callable[[Node], Executor]] = None,
             stop_deadline: Optional[float] = None,
             teardown_deadline: Optional[float] = None) -> int:
    """Run one node until SIGINT/SIGTERM; the body of every node's ``main()``.

    Parameters
    ----------
    build : callable(Context) -> Node
        Creates the node on the given context (pass it as ``context=`` to
        ``Node.__init__``). ``--ros-args`` of ``args`` apply to it. It may
        raise :class:`~ftc_control.errors.FtcError` (e.g. FtcParameterError
        for an invalid params file).
    args : sequence of str, optional
        Command line without the program name (default ``sys.argv[1:]``).
    executor_factory : callable(Node) -> Executor
        Defaults to :func:`default_executor_factory` (:class:`FastSpinner` unless
        ``FTC_EXECUTOR=events``).
    stop_deadline : float or None
        After SIGINT/SIGTERM, or once the spin has ended, the process ends within this many
        seconds, whatever holds it up (see :class:`_SignalStop`). For a process's entry
        point only (the control nodes pass :data:`STOP_DEADLINE`); None (default): no limit,
        as a recorder closing a large bag or a program that goes on after the node needs.
    teardown_deadline : float or None
        The same, counted from the end of ``before_shutdown`` (the recorder passes
        :data:`STOP_DEADLINE`: its bag is complete by then, only the DDS teardown is left).

    Returns
    -------
    int
        Exit status: 0 after SIGINT/SIGTERM or an external shutdown, 2 if
        ``build`` raised an FtcError or the ``--ros-args`` (params file) could
        not be parsed (printed as ``error: ...`` on stderr), 1 if a callback
        raised an FtcError while spinning.

    Notes
    -----
    If the node has a ``before_shutdown()`` method it is called after the
    spin ends and while the context is still valid, so it can still publish
    (unless the context was shut down from outside).
    """
    argv = list(sys.argv[1:] if args is None else args)
    context = Context()
    in_main = threading.current_thread() is threading.main_thread()
    stopper = _SignalStop(stop_deadline, teardown_deadline) if in_main else None
    node: Optional[Node] = None
    executor: Optional[Executor] = None
    try:
        try:
            rclpy.init(args=["ftc_node", *argv], context=context,
                       signal_handler_options=SignalHandlerOptions.NO if in_main else None)
            node = build(context)
        except FtcError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except _rclpy.RCLError as exc:  # e.g. an unparsable --params-file
            print(f"error: invalid --ros-args: {exc}", file=sys.stderr)
            if "same type" in str(exc):
                print("hint: every element of a list in a params file must have the same type; "
                      "in a list of numbers write 1.0, not 1", file=sys.stderr)
            return 2
        # the objects of start-up (modules, numba, rclpy) never become garbage: move them out of
        # the collector's reach, so that its full passes in the loop scan only what the loop made
        gc.collect()
        gc.freeze()
        executor = (executor_factory or default_executor_factory())(node)
        if executor.get_nodes() == []:
            executor.add_node(node)
        try:
            if isinstance(executor, FastSpinner):
                if stopper is not None:
                    executor.spin_until_future_complete(stopper.future)
                else:
                    executor.spin()
            else:   # rclpy's executors: finite timeouts (EventsExecutor needs them)
                stop = stopper.future if stopper is not None else Future()
                while not stop.done() and context.ok():
                    executor.spin_until_future_complete(stop, timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except FtcError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        finally:
            if stopper is not None:
                stopper.arm_deadline()   # however the spin ended: the process ends in time
        hook = getattr(node, "before_shutdown", None)
        if hook is not None and context.ok():
            hook()
        finish = getattr(node, "finish", None)   # a lifecycle node: the shutdown transition
        if finish is not None and context.ok():
            finish()
        if stopper is not None:
            stopper.mark_stopped()
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        if stopper is not None:
            stopper.close()

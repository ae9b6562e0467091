"""FastSpinner and run_node: signals, raw bytes, parameter services while spinning."""
from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import rclpy
import rclpy.task
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ftc_control.errors import FtcParameterError
from ftc_control.messages.joint_state import decode_joint_state, encode_joint_state
from ftc_control.nodes.runtime import FastSpinner, run_node

PROBE = textwrap.dedent("""
    import sys
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from ftc_control.core.spec import ParamSpec, validate
    from ftc_control.nodes.params import declare_table
    from ftc_control.nodes.runtime import run_node

    TABLE = (ParamSpec("gain", "double", 1.0, "a gain [1/s]", low=0.0, low_open=True),)
    QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class Probe(Node):
        def __init__(self, context):
            super().__init__("runtime_probe", context=context)
            self.binding = declare_table(self, TABLE, lambda v: validate(TABLE, v), self.applied)
            self.pub = self.create_publisher(JointState, "/probe/out", QOS)
            self.create_subscription(JointState, "/probe/in", self.pub.publish, QOS, raw=True)
            self.create_timer(0.05, lambda: None)
            print("ready", flush=True)

        def applied(self, values):
            print("applied", values["gain"], flush=True)

        def before_shutdown(self):
            self.pub.publish(b"\\x00\\x01\\x00\\x00" + bytes(32))
            print("bye", self.context.ok(), flush=True)

    sys.exit(run_node(Probe, sys.argv[1:]))
""")


def _env(domain: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _start_probe(domain: int, *args: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", PROBE, *args], env=_env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _read_line(proc, 20.0) == "ready"
    return proc


def _read_line(proc: subprocess.Popen, timeout: float) -> str:
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    if not ready:
        proc.kill()
        raise AssertionError(f"no output within {timeout} s; stderr: {proc.stderr.read()}")
    return proc.stdout.readline().strip()


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.wallclock
@pytest.mark.parametrize("sig, domain", [(signal.SIGINT, 133), (signal.SIGTERM, 134)])
def test_signal_ends_node_with_status_0_within_2_s(sig, domain) -> None:
    proc = _start_probe(domain)
    try:
        time.sleep(0.3)
        cpu0 = _cpu_seconds(proc.pid)
        time.sleep(1.0)
        idle_cpu = _cpu_seconds(proc.pid) - cpu0
        t0 = time.monotonic()
        proc.send_signal(sig)
        rc = proc.wait(timeout=5)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    out = proc.stdout.read()
    assert rc == 0, proc.stderr.read()
    assert elapsed < 2.0
    assert "bye True" in out  # before_shutdown ran while the context was still alive
    assert idle_cpu < 0.2, f"idle node used {idle_cpu:.2f} s CPU in 1 s (busy spinning?)"


def _context(domain: int) -> Context:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    return ctx


QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def _spin_until(spinner: FastSpinner, cond, timeout: float, step=None) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        if step is not None:
            step()
        spinner.spin_once(timeout_sec=0.05)
    return cond()


def test_raw_subscription_gets_exact_bytes_in_process() -> None:
    ctx = _context(135)
    node = Node("raw_probe", context=ctx)
    spinner = FastSpinner(node)
    got: list[bytes] = []
    spinner.add_raw_subscription("/raw_topic", JointState, got.append, QOS)
    pub = node.create_publisher(JointState, "/raw_topic", QOS)
    payloads = [encode_joint_state(i, "f", ["a", "b"], [i, 2.0], [], [3.0, i]) for i in range(20)]
    try:
        assert _spin_until(spinner, lambda: pub.get_subscription_count() > 0, 5.0)
        for i, data in enumerate(payloads):  # one at a time: KEEP_LAST 10 would drop a burst
            pub.publish(data)
            assert _spin_until(spinner, lambda: len(got) > i, 5.0)
        assert all(type(g) is bytes for g in got)
        assert got == payloads
    finally:
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_raw_bytes_through_another_process_and_live_parameter_set() -> None:
    proc = _start_probe(136)
    ctx = _context(136)
    node = Node("tester", context=ctx)
    spinner = FastSpinner(node)
    got: list[bytes] = []
    spinner.add_raw_subscription("/probe/out", JointState, got.append, QOS)
    pub = node.create_publisher(JointState, "/probe/in", QOS)
    try:
        # raw bytes survive a hop through the probe's FastSpinner unchanged
        assert _spin_until(spinner, lambda: pub.get_subscription_count() > 0
                           and node.count_publishers("/probe/out") > 0, 10.0)
        data = encode_joint_state(42, "", ["joint1", "joint2"], [0.5, -0.5], [1.0, 2.0], [])
        assert _spin_until(spinner, lambda: data in got, 10.0, step=lambda: pub.publish(data))
        assert decode_joint_state(got[-1]).position.tolist() == [0.5, -0.5]

        # parameter services are served while the probe spins
        client = AsyncParameterClient(node, "runtime_probe")
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter("gain", value=2.5)])
        spinner.spin_until_future_complete(future, timeout_sec=10.0)
        (result,) = future.result().results
        assert result.successful, result.reason
        assert _read_line(proc, 5.0) == "applied 2.5"

        future = client.set_parameters([Parameter("gain", value=-1.0)])
        spinner.spin_until_future_complete(future, timeout_sec=10.0)
        (result,) = future.result().results
        assert not result.successful and "gain" in result.reason

        future = client.get_parameters(["gain"])
        spinner.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.result().values[0].double_value == 2.5
    finally:
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0


def test_spinner_runs_timers_and_wakes_for_new_entities() -> None:
    ctx = _context(137)
    node = Node("timer_probe", context=ctx)
    spinner = FastSpinner(node)
    ticks: list[float] = []
    try:
        node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
        assert _spin_until(spinner, lambda: len(ticks) >= 5, 5.0)
        late: list[int] = []
        node.create_timer(0.01, lambda: late.append(1))  # created after the wait set was built
        assert _spin_until(spinner, lambda: len(late) >= 3, 5.0)
    finally:
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_build_error_exits_2_with_message(monkeypatch, capsys) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "138")

    def build(context):
        raise FtcParameterError("gains.alpha", "expected a value in (0, 1), got 1.5")
    assert run_node(build, []) == 2
    assert "error: parameter 'gains.alpha': expected a value in (0, 1), got 1.5" in (
        capsys.readouterr().err)


def test_mixed_type_list_in_params_file_exits_2_with_hint(monkeypatch, capsys, tmp_path) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "139")
    path = tmp_path / "p.yaml"
    path.write_text("probe:\n  ros__parameters:\n    max_effort: [1, 2.5]\n")
    built = []
    rc = run_node(lambda ctx: built.append(Node("probe", context=ctx)) or built[-1],
                  ["--ros-args", "--params-file", str(path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "error: invalid --ros-args" in err and "write 1.0, not 1" in err


def test_table_error_at_startup_in_a_process() -> None:
    proc = subprocess.Popen([sys.executable, "-c", PROBE, "--ros-args", "-p", "gain:=-2.0"],
                            env=_env(133), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert "error: parameter 'gain': expected a value in (0, inf), got -2.0" in err
    assert "ready" not in out



def test_waiting_on_a_future_does_not_pile_up_wake_callbacks() -> None:
    """spin_until_future_complete registers its wake-up once, not once per turn.

    (rclpy's loop calls spin_once_until_future_complete, which adds a done-callback to the
    future on every turn: a node spinning for an hour at 2 kHz would hold millions.)
    """
    ctx = _context(138)
    node = Node("future_probe", context=ctx)
    spinner = FastSpinner(node)
    future = rclpy.task.Future()
    ticks: list[int] = []

    def tick() -> None:
        ticks.append(1)
        if len(ticks) == 500:
            future.set_result("done")
    try:
        node.create_timer(0.0005, tick)
        spinner.spin_until_future_complete(future, timeout_sec=20.0)
        assert future.done() and future.result() == "done"
        assert len(ticks) == 500
        assert len(future._callbacks) <= 1
        other = rclpy.task.Future()
        for _ in range(200):
            spinner.spin_once_until_future_complete(other, timeout_sec=0.001)
        assert len(other._callbacks) == 1
    finally:
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_qos_events_are_still_delivered() -> None:
    """Event handlers are polled every EVENT_POLL_PERIOD, not dropped: an incompatible-QoS
    event reaches its callback while the loop is busy with messages and while it idles."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import DurabilityPolicy
    ctx = _context(139)
    node = Node("event_probe", context=ctx)
    spinner = FastSpinner(node)
    events: list[object] = []
    got: list[bytes] = []
    try:
        node.create_subscription(
            JointState, "/event_topic", lambda m: None,
            QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
        node.create_publisher(JointState, "/event_topic",
                              QoSProfile(depth=10, durability=DurabilityPolicy.VOLATILE))
        spinner.add_raw_subscription("/busy", JointState, got.append, QOS)
        busy = node.create_publisher(JointState, "/busy", QOS)
        data = encode_joint_state(1, "", ["a"], [1.0], [], [])
        t0 = time.monotonic()
        assert _spin_until(spinner, lambda: bool(events), 5.0, step=lambda: busy.publish(data))
        assert time.monotonic() - t0 < 2.0
        assert got, "the busy topic was served meanwhile"
    finally:
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


STUCK = textwrap.dedent("""
    import re
    import sys
    import time
    from rclpy.node import Node
    from ftc_control.nodes.runtime import run_node

    WHERE, HOW, DEADLINE = sys.argv[1], sys.argv[2], sys.argv[3]

    def hang():
        if HOW == "gil":     # C code that holds the GIL (as Fast DDS's did): no thread runs
            re.match(r"(a|aa)+$", "a" * 90 + "b")
        else:
            time.sleep(30)

    class Stuck(Node):
        def __init__(self, context):
            super().__init__("stuck_probe", context=context)
            print("ready", flush=True)

        def before_shutdown(self):
            if WHERE == "stop":
                hang()                  # the node does not stop
            if DEADLINE == "teardown":
                time.sleep(1.0)         # a recorder closing a bag: longer than the deadline
                print("closed", flush=True)

        def destroy_node(self):
            if WHERE == "teardown":
                hang()                  # the teardown hangs
            super().destroy_node()

    KIND = "teardown_deadline" if DEADLINE == "teardown" else "stop_deadline"
    sys.exit(run_node(Stuck, sys.argv[4:], **{KIND: 0.5}))
""")


def _sigterm_stuck(domain: int, *argv: str) -> tuple[int, str, str, float]:
    """Start STUCK with ``argv``, SIGTERM it once it spins; (status, stdout, stderr, seconds
    from the signal to its end)."""
    proc = subprocess.Popen([sys.executable, "-c", STUCK, *argv], env=_env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _read_line(proc, 20.0) == "ready"
        time.sleep(0.3)                           # into the spin loop
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, out, err, took


@pytest.mark.parametrize("where, how, status, what", [
    ("stop", "sleep", 1, "the node did not stop"),
    ("teardown", "sleep", 0, "its teardown (DDS) did not finish"),
    ("stop", "gil", 1, None),
    ("teardown", "gil", 0, None),
    ("nowhere", "-", 0, None),
])
@pytest.mark.wallclock
def test_the_process_ends_by_the_stop_deadline(ros_domain: int, where: str, how: str,
                                               status: int, what: str | None) -> None:
    """Whatever holds up a stop, the process ends ``stop_deadline`` after SIGTERM, with the
    stacks of its threads on stderr (showing where it hung), and status 0 only if the node
    itself had stopped; also when C code holds the GIL (then faulthandler prints the stacks,
    and the exit comes from a POSIX timer, BACKSTOP_DELAY later)."""
    code, _, err, took = _sigterm_stuck(ros_domain, where, how, "stop")
    assert code == status, err
    if where == "nowhere":
        assert "still running" not in err and "Timeout" not in err and took < 0.5, (took, err)
        return
    if how == "gil":
        assert 0.75 < took < 0.5 + 0.3 + 0.5, took     # the backstop, 0.3 s after the deadline
        assert "Timeout (0:00:00.7" in err and "still running" not in err, err
    else:
        assert 0.45 < took < 0.5 + 0.3, took            # the deadline
        assert f"still running 0.5 s after the stop began: {what}" in err, err
    hung_in = "before_shutdown" if where == "stop" else "destroy_node"
    assert f"in {hung_in}" in err, err            # faulthandler's stack of the main thread


@pytest.mark.wallclock
@pytest.mark.parametrize("how", ["sleep", "gil"])
def test_the_teardown_deadline_starts_when_the_node_has_stopped(ros_domain: int,
                                                                how: str) -> None:
    """``teardown_deadline`` (the recorder's) never cuts ``before_shutdown`` short (it takes
    1 s here, twice the deadline), and still ends a teardown that hangs: status 0."""
    code, out, err, took = _sigterm_stuck(ros_domain, "teardown", how, "teardown")
    assert code == 0, err
    assert "closed" in out                         # before_shutdown ran to its end
    late = 0.3 if how == "gil" else 0.0            # the backstop when the GIL is held
    assert 1.0 + 0.5 + late - 0.05 < took < 1.0 + 0.5 + late + 0.5, took
    if how == "sleep":
        assert "still running 0.5 s after the node stopped: its teardown" in err, err
    assert "in destroy_node" in err, err

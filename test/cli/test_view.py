"""``ftc view`` against a running lockstep scenario, through a Foxglove WebSocket client."""
from __future__ import annotations

import asyncio
import json
import re
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from ftc_control.bags.msgdefs import message_definition
from ftc_control.cli.launch import Graph
from ftc_control.core.simulation.scenario import scenario_path
from ftc_testing.tf_check import check_tf_messages

ROOT = Path(__file__).resolve().parents[2]
#: The subprotocol foxglove-sdk 0.30's server accepts (the Foxglove WebSocket protocol; the
#: SDK names it foxglove.sdk.v1, older servers foxglove.websocket.v1).
SUBPROTOCOL = "foxglove.sdk.v1"
WANTED = {"/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage",
          "/robot_description": "std_msgs/msg/String",
          "/joint_states": "sensor_msgs/msg/JointState",
          "/plant/ground_truth": "sensor_msgs/msg/JointState",
          "/ftc_controller/reference": "sensor_msgs/msg/JointState"}
NODES = {"velocity_observer": "ftc_control.nodes.velocity_observer",
         "ftc_controller": "ftc_control.nodes.ftc_controller",
         "plant_simulator": "ftc_control.nodes.plant_simulator"}


def start_view(env: dict, *args: str) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-m", "ftc_control.cli.view", "--nice", "0", *args],
                            env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(proc.stderr.readline()), daemon=True)
    reader.start()
    reader.join(60)
    match = re.search(r"ws://127\.0\.0\.1:(\d+)", got[0] if got else "")
    assert match, f"ftc view did not start: {got}"
    return proc, int(match.group(1))


async def watch(port: int, seconds: float) -> tuple[dict, dict]:
    """Advertised channels (topic -> channel), and decoded messages (topic -> [(t, msg)])."""
    import websockets

    store = get_typestore(Stores.ROS2_JAZZY)
    channels: dict[str, dict] = {}
    msgs: dict[str, list] = {}
    subs: dict[int, dict] = {}
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                  proxy=None) as ws:
        deadline = time.monotonic() + 60
        while set(WANTED) - set(channels):      # discovery: the graph comes up
            assert time.monotonic() < deadline, f"advertised only {sorted(channels)}"
            frame = await asyncio.wait_for(ws.recv(), 60)
            if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
                channels.update({c["topic"]: c for c in json.loads(frame)["channels"]})
        subs = {i: channels[t] for i, t in enumerate(WANTED)}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": c["id"]} for i, c in subs.items()]}))
        end = time.monotonic() + 90          # until the loop runs, then ``seconds`` more
        while time.monotonic() < end:
            frame = await asyncio.wait_for(ws.recv(), 30)
            if isinstance(frame, bytes) and frame[0] == 1:      # message data
                sid, log = struct.unpack_from("<IQ", frame, 1)
                c = subs[sid]
                msgs.setdefault(c["topic"], []).append(
                    (log, store.deserialize_cdr(frame[13:], c["schemaName"])))
                if c["topic"] == "/plant/ground_truth" and len(msgs[c["topic"]]) == 100:
                    end = time.monotonic() + seconds
    assert len(msgs.get("/plant/ground_truth", ())) > 100, {t: len(v) for t, v in msgs.items()}
    return channels, msgs


@pytest.mark.slow
@pytest.mark.parametrize("max_rate", ["0", "100"])
def test_view_serves_the_live_scenario_with_tf(ros_env, tmp_path, max_rate):
    """Every message as it arrives (--max-rate 0: the counts below compare /tf with the
    ground truth it came from), and the default, the newest message of each topic taken
    100 times a second."""
    params = scenario_path("oftc1")
    view, port = start_view(ros_env, "--port", "0", "--duration", "120", "--max-rate", max_rate)
    try:
        with Graph(tmp_path, ros_env) as graph:
            for name in ("velocity_observer", "ftc_controller", "plant_simulator"):
                graph.start(name, NODES[name], ["--ros-args", "--params-file", str(params),
                                                "-p", "max_duration:=60.0"])
            channels, msgs = asyncio.run(watch(port, 4.0))
            # a port in use is refused with a clear error, and the first view goes on
            second = subprocess.run([sys.executable, "-m", "ftc_control.cli.view", "--port",
                                     str(port), "--duration", "1"], env=ros_env,
                                    capture_output=True, text=True, timeout=60)
            assert second.returncode == 2
            assert f"127.0.0.1:{port} is in use" in second.stderr, second.stderr
            graph.stop()
    finally:
        view.terminate()
        view.wait(20)
    for topic, msgtype in WANTED.items():      # as foxglove_bridge advertises them
        c = channels[topic]
        assert (c["encoding"], c["schemaName"], c["schemaEncoding"]) == ("cdr", msgtype,
                                                                         "ros2msg")
        assert c["schema"] == message_definition(msgtype)
    assert view.returncode == 0
    assert len(msgs["/joint_states"]) > 200 and list(msgs["/joint_states"][-1][1].name) == [
        "joint1", "joint2"]
    assert msgs["/robot_description"][0][1].data == (ROOT / "config" / "two_link.urdf").read_text()
    counts = check_tf_messages(msgs, partial=True)
    assert counts["plant"] >= 2 * 10 and counts["reference"] >= 2 * 10, counts
    # 50 Hz of header stamps per arm: about one /tf in 20 ground-truth messages
    n_tf, n_truth = len(msgs["/tf"]), len(msgs["/plant/ground_truth"])
    if max_rate == "0":   # /tf thinned to 50 Hz of the ground truth's stamps (1 kHz)
        assert 2 * n_truth / 25 < n_tf < 2 * n_truth / 15 + 4, (n_tf, n_truth)
    else:                 # at most the newest ground truth per 1/100 s; /tf from those
        assert n_tf <= 2 * n_truth + 4, (n_tf, n_truth)


@pytest.mark.parametrize("offered, reliable, want", [
    ([("reliable", "volatile")], False, ("best_effort", "volatile")),
    ([("reliable", "volatile")], True, ("reliable", "volatile")),
    ([("reliable", "transient_local")], False, ("reliable", "transient_local")),
    ([("reliable", "transient_local"), ("reliable", "volatile")], False,
     ("best_effort", "volatile")),
    ([("best_effort", "volatile")], True, ("best_effort", "volatile")),
    ([("best_effort", "transient_local")], False, ("best_effort", "transient_local")),
])
def test_subscription_qos_matches_the_publishers(offered, reliable, want):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from ftc_control.bags.qos import default_profile
    from ftc_control.cli.view import DEPTH, subscription_qos

    profiles = [default_profile(reliable=r == "reliable", transient_local=d == "transient_local")
                for r, d in offered]
    qos = subscription_qos(profiles, reliable)
    rel = {ReliabilityPolicy.RELIABLE: "reliable", ReliabilityPolicy.BEST_EFFORT: "best_effort"}
    dur = {DurabilityPolicy.VOLATILE: "volatile",
           DurabilityPolicy.TRANSIENT_LOCAL: "transient_local"}
    assert (rel[qos.reliability], dur[qos.durability], qos.depth) == (*want, DEPTH)

"""The first start of each node after a fresh install (issue 25): seconds to its first message.

A ``git clone`` of this checkout's HEAD into a temporary folder, ``make setup`` there (which
compiles numba's kernels into the clone's cache, ftc_control/cli/warm.py), then each node
started alone, as a new process of the clone's venv, with a scenario file of the clone:

- ``plant_simulator``: its first ``/joint_states`` (sample 0, which it sends by itself);
- ``velocity_observer``: its first ``/velocity_observer/joint_states``, for a sample 0 on
  ``/joint_states`` that this script publishes every 0.1 s;
- ``ftc_controller``: its first ``/ftc_controller/torque``, for a sample 0 and an estimate of
  it that this script publishes.

The time runs from the process's start to the message's arrival here (wall clock), and the
node's CPU time at that moment is given beside it (the machine may be shared: CPU time does
not count the waits for a core). Target: <= 5 s each. With ``--cold`` each node is started a
second time with numba's cache of the clone emptied first: what a start cost before the set-up
compiled the kernels (the node compiles what it uses itself).

    .venv/bin/python bench/bench_first_start.py [--keep DIR] [--cold] [--domain 111]

Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID (default 111).
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NODES = {   # node -> (topic of its first message, topics this script feeds it)
    "plant_simulator": ("/joint_states", ()),
    "velocity_observer": ("/velocity_observer/joint_states", ("/joint_states",)),
    "ftc_controller": ("/ftc_controller/torque", ("/joint_states",
                                                  "/velocity_observer/joint_states")),
}
TARGET_S = 5.0
TIMEOUT_S = 300.0
_TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) of a running process, from /proc."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return float("nan")
    fields = stat[stat.rindex(b")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _TICK


def clear_numba_cache(tree: Path) -> int:
    """Remove numba's cache files (.nbi, .nbc) below ``tree``; how many."""
    files = [p for ext in ("*.nbi", "*.nbc") for p in tree.rglob(ext) if ".venv" not in p.parts]
    for p in files:
        p.unlink()
    return len(files)


def first_message(clone: Path, node: str, params: Path, joints: list[str], q0: list[float],
                  env: dict[str, str], log: Path, install: Path | None = None
                  ) -> tuple[float, float]:
    """(wall s, node CPU s) from the start of ``node`` to its first message."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    topic, feeds = NODES[node]
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]), args=[])
    peer = rclpy.create_node("bench_first_start", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(peer)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    got: list[float] = []
    peer.create_subscription(JointState, topic, lambda m: got.append(time.perf_counter()), qos)
    pubs = [peer.create_publisher(JointState, t, qos) for t in feeds]
    msg = JointState()
    msg.name = list(joints)
    msg.position = [float(x) for x in q0]
    msg.velocity = [0.0] * len(joints)
    if install is None:     # the clone's venv (make setup: an editable install)
        cmd = [str(clone / ".venv" / "bin" / "python"), "-m", f"ftc_control.nodes.{node}"]
    else:                   # the colcon install's executable, as `ros2 run` starts it
        cmd = [str(install / "ftc_control" / "lib" / "ftc_control" / node)]
    cmd += ["--ros-args", "--params-file", str(params)]
    with open(log, "w") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=clone, env=env, stdout=out, stderr=subprocess.STDOUT)
    cpu = float("nan")
    try:
        last_pub = 0.0
        while not got:
            now = time.perf_counter()
            if proc.poll() is not None:
                raise SystemExit(f"{node} ended (exit {proc.returncode}); see {log}")
            if now - t0 > TIMEOUT_S:
                raise SystemExit(f"{node}: no message on {topic} within {TIMEOUT_S:g} s")
            if pubs and now - last_pub > 0.1:
                for p in pubs:
                    p.publish(msg)
                last_pub = now
            cpu = cpu_seconds(proc.pid)
            ex.spin_once(timeout_sec=0.02)
        return got[0] - t0, cpu
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        ex.shutdown()
        peer.destroy_node()
        rclpy.shutdown(context=ctx)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--keep", type=Path, help="clone into this folder and keep it")
    ap.add_argument("--cold", action="store_true",
                    help="also start each node with numba's cache emptied")
    ap.add_argument("--domain", type=int, default=111)
    ap.add_argument("--scenario", default="oftc1", help="params file of config/ (default oftc1)")
    ap.add_argument("--colcon", action="store_true",
                    help="also colcon build the clone (the venv's colcon) into a workspace "
                         "beside it and start the nodes from that install")
    args = ap.parse_args()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(args.domain), PYTHONUNBUFFERED="1")
    for var in ("PYTHONPATH", "VIRTUAL_ENV", "AMENT_PREFIX_PATH"):
        env.pop(var, None)
    base = args.keep or Path(tempfile.mkdtemp(prefix="ftc_first_start_"))
    clone = base / "ftc_control"
    try:
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
        subprocess.run(["git", "checkout", "--quiet", head], cwd=clone, check=True)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(["make", "setup"], cwd=clone, env=env, check=True,
                       stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        print(f"fresh clone of {head[:10]} in {clone}; make setup: {wall:.0f} s wall, "
              f"{cpu:.0f} s CPU (install and numba's kernels); shared machine")
        params = clone / "config" / f"{args.scenario}.yaml"
        code = ("import sys, json; from ftc_control.core.simulation.scenario import "
                "load_scenario; p = load_scenario(sys.argv[1]).params['plant_simulator']; "
                "print(json.dumps([list(p['joints']), list(p['initial_position'])]))")
        import json
        joints, q0 = json.loads(subprocess.run(
            [str(clone / ".venv" / "bin" / "python"), "-c", code, str(params)], cwd=clone,
            env=env, capture_output=True, text=True, check=True).stdout)
        rows = []
        for node in NODES:
            w, c = first_message(clone, node, params, joints, q0, env, base / f"{node}.log")
            rows.append((node, "cache from make setup", w, c))
        if args.colcon:
            ws = base / "ws"
            t0 = time.perf_counter()
            subprocess.run([str(clone / ".venv" / "bin" / "colcon"), "--log-base",
                            str(ws / "log"), "build", "--base-paths", str(clone),
                            "--build-base", str(ws / "build"), "--install-base",
                            str(ws / "install")], cwd=ws.parent, env=dict(
                                env, COLCON_HOME=str(ws / "home")), check=True,
                           stdout=subprocess.DEVNULL)
            print(f"colcon build (with the kernels): {time.perf_counter() - t0:.0f} s wall")
            src = subprocess.run(["sh", "-c", '. "$1" && env -0', "sh",
                                  str(ws / "install" / "setup.sh")], env=env,
                                 capture_output=True, text=True, check=True).stdout
            ienv = dict(item.split("=", 1) for item in src.split("\0") if "=" in item)
            iparams = ws / "install" / "ftc_control" / "share" / "ftc_control" / "config" / \
                params.name
            for node in NODES:
                w, c = first_message(clone, node, iparams, joints, q0, ienv,
                                     base / f"{node}.colcon.log", install=ws / "install")
                rows.append((node, "cache from colcon build", w, c))
        if args.cold:
            for node in NODES:
                n = clear_numba_cache(clone / "ftc_control")
                w, c = first_message(clone, node, params, joints, q0, env,
                                     base / f"{node}.cold.log")
                rows.append((node, f"cache emptied ({n} files)", w, c))
        print(f"first message after the start, {args.scenario}; target <= {TARGET_S:g} s")
        print(f"{'node':18s} {'numba cache':26s} {'wall [s]':>9s} {'node CPU [s]':>13s}")
        for node, how, w, c in rows:
            verdict = ("met" if w <= TARGET_S else "NOT met") if how.startswith("cache from") \
                else ""
            print(f"{node:18s} {how:26s} {w:9.2f} {c:13.2f}  {verdict}")
    finally:
        if args.keep is None:
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

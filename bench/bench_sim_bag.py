"""Bag writing of ``ftc sim`` against the mcap writer alone (issue 20: within 1.3x).

One simulation (``--params``, ``--duration``), then, in the same run, best of ``--repeat``:

* ``ftc sim``'s bag: :func:`ftc_control.cli.sim.write_sim_bag` (serialize every message and
  write the rosbag2 directory: MCAP file, metadata.yaml);
* the floor: the same messages, serialized beforehand, handed one by one to a bare
  ``mcap.writer.Writer`` (same chunk size, no compression) writing one file;
* for reference, the path before issue 20: a :class:`JointStateEncoder` call and a
  :meth:`BagWriter.write` per message.

Usage::

    .venv/bin/python bench/bench_sim_bag.py [--params config/oftc1.yaml] [--duration 30]
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import numpy as np

from timing import best   # bench/timing.py: the script's own folder is on sys.path


def floor_mcap(path: Path, topics: dict[str, str], order: tuple[str, ...],
               stamps: np.ndarray, blobs: dict[str, list[bytes]]) -> None:
    """The same messages through mcap's writer alone."""
    from mcap.writer import CompressionType, Writer

    from ftc_control.bags import msgdefs
    from ftc_control.bags.writer import DEFAULT_CHUNK_SIZE

    with open(path, "wb") as f:
        w = Writer(f, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.NONE)
        w.start(profile="ros2", library="bench")
        ch = {}
        for topic, msgtype in topics.items():
            sid = w.register_schema(msgtype, "ros2msg",
                                    msgdefs.message_definition(msgtype).encode())
            ch[topic] = w.register_channel(topic, "cdr", sid)
        add = w.add_message
        cols = [(ch[t], blobs[t]) for t in order]
        for k, t in enumerate(stamps.tolist()):
            for c, b in cols:
                add(c, t, b[k], t, 0)
        w.finish()


def per_message(path: Path, result, scenario) -> int:
    """The path before issue 20: one encoder call and one BagWriter.write per message."""
    from ftc_control.bags.writer import BagWriter
    from ftc_control.cli.sim import TOPICS
    from ftc_control.messages.joint_state import JointStateEncoder, encode_clock

    enc = JointStateEncoder(result.joints)
    empty = np.empty(0)
    zero = np.zeros(len(result.joints))
    command = result.tau if result.tau_command is None else result.tau_command
    with BagWriter(path) as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        for k in range(result.stamp_ns.shape[0]):
            s = int(result.stamp_ns[k])
            prev = result.tau[k - 1] if k else zero
            for topic, data in (
                    ("/clock", encode_clock(s)),
                    ("/joint_states", enc.encode(s, result.q_meas[k])),
                    ("/plant/ground_truth", enc.encode(s, result.q[k], result.v[k], prev)),
                    ("/velocity_observer/joint_states", enc.encode(s, result.p1[k],
                                                                   result.p2[k])),
                    ("/ftc_controller/reference", enc.encode(s, result.qd[k], result.vd[k])),
                    ("/ftc_controller/torque", enc.encode(s, empty, empty, command[k]))):
                bag.write(topic, s, data)
        return bag.message_count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", default="config/oftc1.yaml")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from ftc_control.bags.reader import BagReader
    from ftc_control.cli.sim import SAMPLE_ORDER, TOPICS, write_sim_bag
    from ftc_control.core.simulation.closed_loop import simulate
    from ftc_control.core.simulation.scenario import load_scenario_with

    sc = load_scenario_with(args.params, [])
    result = simulate(sc, args.duration)
    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_bag_"))
    try:
        counter = iter(range(10**6))

        def fresh() -> Path:
            return tmp / f"b{next(counter)}"

        n = write_sim_bag(result, sc, fresh(), tf_rate_hz=None)
        blobs: dict[str, list[bytes]] = {t: [] for t in TOPICS}
        with BagReader(tmp / "b0") as reader:   # the messages ftc sim wrote, as bytes
            for topic, _, _, data in reader.messages():
                blobs[topic].append(bytes(data))
        stamps = result.stamp_ns
        t_sim = best(lambda: write_sim_bag(result, sc, fresh(), tf_rate_hz=None), args.repeat)
        t_tf = best(lambda: write_sim_bag(result, sc, fresh()), args.repeat)
        t_floor = best(lambda: floor_mcap(fresh().with_suffix(".mcap"), TOPICS, SAMPLE_ORDER,
                                          stamps, blobs), args.repeat)
        t_old = best(lambda: per_message(fresh(), result, sc), args.repeat)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"ftc sim bag, {args.params}, {args.duration:g} s: {n} messages, best of "
          f"{args.repeat}")
    print(f"{'what':<52}{'time [s]':>9}{'us/msg':>9}{'vs floor':>10}")
    for what, t in (("ftc sim: write_sim_bag (serialize + write), no /tf", t_sim),
                    ("ftc sim: write_sim_bag with /tf at 50 Hz (issue 27)", t_tf),
                    ("floor: mcap Writer.add_message, same messages", t_floor),
                    ("before: encoder + BagWriter.write per message", t_old)):
        print(f"{what:<52}{t:9.3f}{t / n * 1e6:9.2f}{t / t_floor:10.2f}")
    ok = t_sim <= 1.3 * t_floor
    print(f"target: ftc sim's bag within 1.3x of the floor: {'met' if ok else 'NOT met'} "
          f"({t_sim / t_floor:.2f}x)")


if __name__ == "__main__":
    main()

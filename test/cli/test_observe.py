"""``ftc observe``: CSV and bag inputs end to end, output read back with rosbags.

The output bags are decoded with the ``rosbags`` library (an independent reader and CDR
decoder); the estimates are compared with :func:`ftc_control.core.observers.differentiator.run`
on data assembled by the test itself (columns by name, stamps by hand).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from ftc_control.bags.writer import BagWriter, OfflineBagWriter
from ftc_control.cli.main import build_parser, main
from ftc_control.core.observers import baselines
from ftc_control.core.observers import differentiator as D
from ftc_control.errors import FtcBagError, FtcInputError, FtcParameterError
from ftc_control.offline_observation import load_csv
from ftc_control.messages.joint_state import JointStateEncoder

ROOT = Path(__file__).resolve().parents[2]
UR_PARAMS = ROOT / "config" / "ur10e_observer.yaml"
UR_FILE = "ur10e-mamedov2020/ur-20_02_12-50sec_12harm.csv"
STORE = get_typestore(Stores.ROS2_JAZZY)

ARM = [f"panda_joint{i}" for i in range(1, 8)]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def read_topics(path: Path) -> dict[str, list[tuple[int, object]]]:
    """{topic: [(log time, decoded message), ...]} read with rosbags."""
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(path) as r:
        for conn, log, raw in r.messages():
            out.setdefault(conn.topic, []).append(
                (log, STORE.deserialize_cdr(raw, conn.msgtype)))
    return out


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def run_cli(*argv: str) -> int:
    """Run ``ftc observe`` letting package errors through (to check their types)."""
    args = build_parser().parse_args(["observe", *map(str, argv), "--quiet"])
    return args.func(args)


# --------------------------------------------------------------------------- CSV, real data

def test_csv_round_trip_on_the_ur10e_log(shared_data, tmp_path, capsys):
    csv = shared_data / UR_FILE
    out = tmp_path / "out"
    assert main(["observe", str(csv), str(out), "--params", str(UR_PARAMS),
                 "--time-col", "0", "--position-cols", "1-6", "--velocity-cols", "7-12",
                 "--quiet"]) == 0
    summary = capsys.readouterr().out
    log = load_csv(csv, position_cols=range(1, 7), velocity_cols=range(7, 13))
    n = log.t.size
    assert f"samples in {n}, estimates out {n}" in summary

    import yaml
    p = yaml.safe_load(UR_PARAMS.read_text())["velocity_observer"]["ros__parameters"]
    cfg = D.DifferentiatorConfig(l1=p["l1"], l2=p["l2"], beta1=p["beta1"], beta2=p["beta2"])
    _, p2_ref = D.run(cfg, log.t, log.q)  # the log is clean: one start, no skips

    topics = read_topics(out)
    assert set(topics) == {"/joint_states", "/velocity_observer/joint_states"}
    est = topics["/velocity_observer/joint_states"]
    copy = topics["/joint_states"]
    assert len(est) == len(copy) == n
    assert all(list(m.name) == p["joints"] for _, m in est[:3] + est[-3:])
    stamps = np.array([stamp_ns(m) for _, m in est])
    np.testing.assert_array_equal(stamps, np.round(log.t * 1e9).astype(np.int64))
    np.testing.assert_array_equal([lt for lt, _ in est], stamps)
    p2 = np.array([m.velocity for _, m in est])
    p1 = np.array([m.position for _, m in est])
    np.testing.assert_allclose(p2, p2_ref, rtol=0, atol=1e-12)
    assert np.abs(p1 - log.q).max() < 0.01
    # the copy: the CSV's positions and measured velocities, unchanged
    np.testing.assert_array_equal(np.array([m.position for _, m in copy]), log.q)
    np.testing.assert_array_equal(np.array([m.velocity for _, m in copy]), log.v)
    # issue 6's target on this file (as test/eval/test_ur10e.py)
    mask = np.arange(n) > 0
    e_obs = baselines.rms(p2 - log.v, mask)
    e_bd = baselines.rms(baselines.backward_difference(log.t, log.q) - log.v, mask)
    assert np.all(e_obs <= 1.1 * e_bd), dict(observer=e_obs, backward=e_bd)


# --------------------------------------------------------------------------- bag input

PARAMS_7 = """velocity_observer:
  ros__parameters:
    observer_type: model_free
    joints: [{joints}]
    l1: [6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 6.0]
    l2: [20.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
    beta1: 0.5                      # super-twisting
    beta2: 0.0
    max_gap: 0.1
"""


def _wanted() -> list[str]:
    """The 7 arm joints in an order unlike the bag's."""
    return [ARM[i] for i in (3, 0, 6, 2, 5, 1, 4)]


def _params(tmp_path: Path, joints: list[str]) -> Path:
    p = tmp_path / "params.yaml"
    p.write_text(PARAMS_7.format(joints=", ".join(joints)))
    return p


def _make_bag(path: Path, *, zero_stamps: bool, n: int = 300, velocity: bool = True,
              topic: str = "/joint_states") -> tuple[list[str], np.ndarray, np.ndarray,
                                                     np.ndarray, np.ndarray]:
    """9 joints in a shuffled order at ~200 Hz; returns order, stamps, log times, q, v."""
    rng = np.random.default_rng(7)
    names = ARM + FINGERS
    order = [str(x) for x in rng.permutation(names)]
    d = n // 2  # a repeated (stale) sample: same stamp and values as the one before
    t0 = 1_700_000_000 * 10**9
    stamps = t0 + np.cumsum(rng.integers(4_000_000, 6_000_000, n))
    stamps[d] = stamps[d - 1]
    logs = stamps + rng.integers(100_000, 300_000, n)
    logs[d] = logs[d - 1] + 1
    tt = (stamps - stamps[0]) * 1e-9
    q = np.sin(np.outer(tt, 1.0 + np.arange(9)) + np.arange(9))
    q[d] = q[d - 1]
    v = np.cos(np.outer(tt, 1.0 + np.arange(9)) + np.arange(9)) * (1.0 + np.arange(9))
    enc = JointStateEncoder(order)
    col = [names.index(nm) for nm in order]  # bag column -> index in `names`
    with BagWriter(path) as bag:
        bag.add_topic(topic, "sensor_msgs/msg/JointState")
        bag.add_topic("/other", "sensor_msgs/msg/JointState")
        for k in range(n):
            st = 0 if zero_stamps else int(stamps[k])
            bag.write(topic, int(logs[k]), enc.encode(st, q[k, col],
                                                      v[k, col] if velocity else []))
    return names, stamps, logs, q, v


@pytest.mark.parametrize("zero_stamps", [False, True], ids=["stamped", "zero-stamps"])
def test_bag_nine_joints_shuffled_match_by_name(tmp_path, zero_stamps, capsys):
    bag = tmp_path / "in"
    names, stamps, logs, q, v = _make_bag(bag, zero_stamps=zero_stamps)
    wanted = _wanted()
    out = tmp_path / "out"
    assert run_cli(bag, out, "--params", _params(tmp_path, wanted)) == 0
    err = capsys.readouterr().err
    topics = read_topics(out)
    est = topics["/velocity_observer/joint_states"]
    copy = topics["/joint_states"]
    sel = [names.index(w) for w in wanted]
    inst = logs if zero_stamps else stamps           # the instant the observer must use
    keep = np.ones(len(stamps), dtype=bool)
    if not zero_stamps:
        keep[len(stamps) // 2] = False                 # repeated stamp: skipped
    assert len(copy) == len(stamps) and len(est) == keep.sum()
    for _, m in est[:2] + copy[:2]:
        assert list(m.name) == wanted
    np.testing.assert_array_equal([stamp_ns(m) for _, m in copy], inst)
    np.testing.assert_array_equal([lt for lt, _ in copy], logs)
    np.testing.assert_array_equal(np.array([m.position for _, m in copy]), q[:, sel])
    np.testing.assert_array_equal(np.array([m.velocity for _, m in copy]), v[:, sel])
    np.testing.assert_array_equal([stamp_ns(m) for _, m in est], inst[keep])
    np.testing.assert_array_equal([lt for lt, _ in est], logs[keep])
    cfg = D.DifferentiatorConfig(l1=[6.0] * 7, l2=[20.0] * 7)
    _, p2_ref = D.run(cfg, (inst[keep] - inst[0]) * 1e-9, q[keep][:, sel])
    np.testing.assert_allclose(np.array([m.velocity for _, m in est]), p2_ref, rtol=0,
                               atol=1e-12)
    if zero_stamps:
        assert f"{len(stamps)} of {len(stamps)} samples have a zero header.stamp" in err
    else:
        assert "duplicate sample: 1 (skipped)" in err


def test_bag_without_velocity_and_with_a_backwards_jump(tmp_path, capsys):
    """No measured velocity: the copy has none; a stamp going back resets (a warning)."""
    from ftc_control.messages.joint_state import JointStateEncoder

    bag = tmp_path / "in"
    enc = JointStateEncoder(ARM)
    t = np.array([0, 10, 20, 30, 15, 25, 35, 45]) * 1_000_000 + 10**9
    q = np.linspace(0, 1, 8)[:, None] * np.ones(7)
    with BagWriter(bag) as b:
        b.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(8):
            b.write("/joint_states", int(10**9 + k * 10_000_000), enc.encode(int(t[k]), q[k]))
    out = tmp_path / "out"
    assert run_cli(bag, out, "--params", _params(tmp_path, ARM)) == 0
    io = capsys.readouterr()
    assert "stamp jumped backwards: 1 (estimator reset)" in io.err
    assert "resets 1" in io.out
    topics = read_topics(out)
    assert all(len(m.velocity) == 0 for _, m in topics["/joint_states"])
    est = np.array([m.velocity for _, m in topics["/velocity_observer/joint_states"]])
    assert est.shape == (8, 7) and np.all(est[4] == 0.0)  # a reset starts from p̂2 = 0
    # --no-copy: the same estimates, alone
    assert run_cli(bag, tmp_path / "only", "--params", _params(tmp_path, ARM), "--no-copy") == 0
    only = read_topics(tmp_path / "only")
    assert set(only) == {"/velocity_observer/joint_states"}
    assert [m.velocity.tolist() for _, m in only["/velocity_observer/joint_states"]] == \
        est.tolist()
    assert "copies out 0" in capsys.readouterr().out


def test_ros1_bag_input(tmp_path, capsys):
    """``ftc observe run.bag OUT --params ...`` on a ROS 1 bag (Noetic JointState): every
    sample, joints by name, the same estimates as the differentiator run by hand."""
    from ftc_testing.bagdata import write_ros1_bag

    sent = write_ros1_bag(tmp_path / "run.bag", 300)
    wanted = ["wrist", "shoulder"]
    params = tmp_path / "p.yaml"
    params.write_text("velocity_observer:\n  ros__parameters:\n    observer_type: model_free\n"
                      f"    joints: [{', '.join(wanted)}]\n    l1: [6.0, 6.0]\n"
                      "    l2: [20.0, 20.0]\n    beta1: 0.5\n    beta2: 0.0\n"
                      "    max_gap: 0.1\n")
    out = tmp_path / "out"
    assert run_cli(tmp_path / "run.bag", out, "--params", params) == 0
    assert "samples in 300, estimates out 300" in capsys.readouterr().out
    col = [sent[0]["name"].index(w) for w in wanted]
    q = np.array([m["position"][col] for m in sent])
    stamps = np.array([m["stamp_ns"] for m in sent])
    topics = read_topics(out)
    est = topics["/velocity_observer/joint_states"]
    copy = topics["/joint_states"]
    assert len(est) == len(copy) == 300
    np.testing.assert_array_equal([stamp_ns(m) for _, m in est], stamps)
    np.testing.assert_array_equal([lt for lt, _ in est], [m["log_ns"] for m in sent])
    np.testing.assert_array_equal(np.array([m.position for _, m in copy]), q)
    cfg = D.DifferentiatorConfig(l1=[6.0] * 2, l2=[20.0] * 2)
    _, p2_ref = D.run(cfg, (stamps - stamps[0]) * 1e-9, q)
    np.testing.assert_allclose(np.array([m.velocity for _, m in est]), p2_ref, rtol=0,
                               atol=1e-12)


# --------------------------------------------------------------------------- errors

def _csv(tmp_path: Path, rows: list[str]) -> Path:
    p = tmp_path / "log.csv"
    p.write_text("\n".join(rows) + "\n")
    return p


ERRORS = [
    # (case, exception, fragment of the message)
    ("missing topic", FtcBagError,
     r"no topic '/nope'.*/joint_states \(sensor_msgs/msg/JointState\)"),
    ("missing joint", FtcInputError, r"lacks joints \['elbow'\].*panda_finger_joint1"),
    ("existing output", FtcBagError, "exists already"),
    ("bad columns", FtcParameterError, "--position-cols"),
    ("columns out of range", FtcInputError, r"log.csv:1: expected at least 10 columns"),
    ("bad cell", FtcInputError, r"log.csv:2: column 1: expected a number, got 'x'"),
    ("csv names", FtcInputError, r"lacks joints.*--names"),
    ("missing input", FtcInputError, "no such file"),
    ("wrong type", FtcBagError, "is rosgraph_msgs/msg/Clock"),
]


@pytest.mark.parametrize("case, exc, fragment", ERRORS, ids=[e[0] for e in ERRORS])
def test_errors(tmp_path, case, exc, fragment):
    bag = tmp_path / "in"
    out = tmp_path / "out"
    params = _params(tmp_path, ARM)
    extra: list[str] = []
    src: Path = bag
    if case in ("missing topic", "missing joint", "existing output"):
        _make_bag(bag, zero_stamps=False, n=20)
    if case == "missing topic":
        extra = ["--topic", "/nope"]
    elif case == "missing joint":
        params = _params(tmp_path, ARM[:6] + ["elbow"])
    elif case == "existing output":
        out.mkdir()
        (out / "keep.txt").write_text("mine")
    elif case == "bad columns":
        src = _csv(tmp_path, ["0,1,2,3,4,5,6,7"])
        extra = ["--position-cols", "1-x"]
    elif case == "columns out of range":
        src = _csv(tmp_path, ["0,1,2,3,4,5,6,7"])
        extra = ["--position-cols", "3-9"]
    elif case == "bad cell":
        src = _csv(tmp_path, ["0,1,2,3,4,5,6,7", "1,x,2,3,4,5,6,7"])
    elif case == "csv names":
        src = _csv(tmp_path, ["0,1,2,3,4,5,6,7"])
        extra = ["--names", "a,b,c,d,e,f,g"]
    elif case == "missing input":
        src = tmp_path / "absent.csv"
    elif case == "wrong type":
        with BagWriter(bag) as b:
            b.add_topic("/joint_states", "rosgraph_msgs/msg/Clock")
    with pytest.raises(exc, match=fragment):
        run_cli(src, out, "--params", params, *extra)
    if case == "existing output":
        assert [p.name for p in out.iterdir()] == ["keep.txt"]  # nothing overwritten
    else:
        assert not out.exists()                                 # no half-written bag


def test_main_reports_errors_with_status_2(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    assert main(["observe", str(tmp_path / "x.csv"), str(out), "--params",
                 str(UR_PARAMS)]) == 2
    assert "ftc observe: error: output bag" in capsys.readouterr().err


def test_failure_while_writing_removes_the_partial_bag(tmp_path, monkeypatch):
    from ftc_control.offline_observation import bag_output

    bag = tmp_path / "in"
    _make_bag(bag, zero_stamps=False, n=20)
    calls = {"n": 0}
    real = OfflineBagWriter.write

    def failing(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 5:
            raise OSError("disk full")
        return real(self, *a, **k)

    monkeypatch.setattr(OfflineBagWriter, "write", failing)
    out = tmp_path / "out"
    with pytest.raises(OSError, match="disk full"):
        run_cli(bag, out, "--params", _params(tmp_path, ARM))
    assert not out.exists()
    assert bag_output.COPY_TOPIC == "/joint_states"


def test_parse_columns():
    from ftc_control.cli.observe import parse_columns

    assert parse_columns("1-3,7", "--x") == [1, 2, 3, 7]
    assert parse_columns("4", "--x") == [4]
    for bad in ("", "a", "3-1", "-1", "1,1", "1-2-3"):
        with pytest.raises(FtcParameterError) as e:
            parse_columns(bad, "--x")
        assert e.value.name == "--x"


# --------------------------------------------------------------------------- model-based

def test_model_based_observer_over_a_sim_bag_reproduces_the_live_estimate(tmp_path, capsys):
    """oftc1 (observer (27) with F̂ from the torques): the offline run over the bag of
    ``ftc sim`` gives the observer's own online estimates."""
    from ftc_control.cli.sim import write_sim_bag
    from ftc_control.core.simulation.scenario import load_scenario
    from ftc_control.core.simulation.closed_loop import simulate

    params = ROOT / "config" / "oftc1.yaml"
    sc = load_scenario(params)
    res = simulate(sc, 0.1)
    bag = tmp_path / "sim"
    write_sim_bag(res, sc, bag)
    out = tmp_path / "out"
    assert run_cli(bag, out, "--params", params) == 0
    assert "F̂ = 0" not in capsys.readouterr().err
    mine = read_topics(out)["/velocity_observer/joint_states"]
    live = read_topics(bag)["/velocity_observer/joint_states"]
    assert len(mine) == len(live) == res.stamp_ns.size
    np.testing.assert_array_equal([m.velocity for _, m in mine], [m.velocity for _, m in live])
    np.testing.assert_array_equal([m.position for _, m in mine], [m.position for _, m in live])
    # the same over the bag as recorded live: log times on the wall clock, stamps in
    # simulated time from 0 (the first stamp is zero: a real stamp, not an unset one)
    from ftc_control.bags.reader import BagReader
    wall = tmp_path / "wall"
    with BagReader(bag) as src, BagWriter(wall) as dst:
        for t in src.topics:
            dst.add_topic(t.topic, t.msgtype)
        for k, m in enumerate(src.entries()):
            dst.write(m.topic, 1_797_000_000 * 10**9 + m.log_time_ns + 1000 * (k % 5), m.data)
    assert run_cli(wall, tmp_path / "out_wall", "--params", params) == 0
    err = capsys.readouterr().err
    assert "zero header.stamp" not in err and "backwards" not in err, err
    again = read_topics(tmp_path / "out_wall")["/velocity_observer/joint_states"]
    np.testing.assert_array_equal([m.velocity for _, m in again], [m.velocity for _, m in live])
    np.testing.assert_array_equal([stamp_ns(m) for _, m in again], [stamp_ns(m) for _, m in live])
    # without the torque topic: F̂ = 0, with a warning
    csv = _csv(tmp_path, [f"{t:.6f},{float(a)!r},{float(b)!r}" for t, (a, b) in
                          zip(res.stamp_ns * 1e-9, res.q_meas)])
    assert run_cli(csv, tmp_path / "out2", "--params", params) == 0
    assert "F̂ = 0 in the finite_time observer" in capsys.readouterr().err

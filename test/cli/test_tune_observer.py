"""``ftc tune-observer`` end to end, and ``ftc observe`` on a host-stamped log (issue 14).

* tune-observer on a CSV whose truth is known (a log drawn from the filter's own model):
  the written params file loads into ``ftc observe`` and the node's table, its noise is the
  maximum-likelihood one, it keeps the input file's other values, nothing is overwritten;
* ``ftc observe`` on a host-stamped CSV (repeated rows, lost ticks, delays): nothing lost
  or invented, read back with rosbags: one estimate per row with new positions, each with
  that row's stamp and the params file's joint names; the per-joint report printed.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from ftc_control.cli.main import build_parser, main
from ftc_control.core.tuning.observer import tune_kalman
from ftc_control.errors import FtcInputError, FtcParameterError
from ftc_control.offline_observation import load_observer_settings
from ftc_testing.host_stamps import host_log

STORE = get_typestore(Stores.ROS2_JAZZY)
JOINTS = ["a", "b", "c"]


def _params(tmp_path: Path, extra: str = "") -> Path:
    p = tmp_path / "params.yaml"
    p.write_text("velocity_observer:\n  ros__parameters:\n    observer_type: model_free\n"
                 f"    timing_mode: realtime\n    joints: {JOINTS}\n"
                 f"    accel_bound: {[10.0] * 3}\n    cpu_dma_latency_us: -1\n{extra}")
    return p


def _csv(path: Path, t: np.ndarray, q: np.ndarray) -> Path:
    with open(path, "w") as fh:
        for k in range(t.size):
            fh.write(f"{t[k]:.9f}," + ",".join(f"{x:.9f}" for x in q[k]) + "\n")
    return path


def _smooth(t: np.ndarray) -> np.ndarray:
    return np.column_stack([0.8 * np.sin(2.0 * t), 0.3 * np.cos(3.0 * t), 0.2 * np.sin(t)])


def test_tune_observer_writes_a_params_file_that_runs(tmp_path, capsys):
    rng = np.random.default_rng(1)
    t = 5.0 + np.cumsum(rng.choice([0.010, 0.012], 3000))
    q = _smooth(t) + 5e-5 * rng.standard_normal((t.size, 3))
    csv = _csv(tmp_path / "log.csv", t, q)
    out = tmp_path / "tuned.yaml"
    assert main(["tune-observer", str(csv), "--params", str(_params(tmp_path)),
                 "--output", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "positions only" in text and "gate" in text and "figure:" in text
    assert out.with_suffix(".png").stat().st_size > 10_000
    s = load_observer_settings(out)
    assert s.observer_type == "kalman" and s.joints == tuple(JOINTS)
    assert s.params["cpu_dma_latency_us"] == -1          # the input file's values are kept
    # the noise written is the likelihood's optimum on these samples (4 digits written)
    ref = tune_kalman(t, q)
    np.testing.assert_allclose(s.kalman.arrays["s"], ref.config.arrays["s"], rtol=1e-4)
    np.testing.assert_allclose(s.kalman.arrays["r"], ref.config.arrays["r"], rtol=1e-4)
    np.testing.assert_allclose(ref.config.arrays["r"], 5e-5, rtol=0.15)
    doc = yaml.safe_load(out.read_text())
    assert doc["velocity_observer"]["ros__parameters"]["accel_bound"][0] > 0
    # and ftc observe takes it, on another log of the same motion
    t2 = 100.0 + np.cumsum(rng.choice([0.010, 0.012], 500))
    csv2 = _csv(tmp_path / "other.csv", t2, _smooth(t2) + 5e-5 * rng.standard_normal((500, 3)))
    assert main(["observe", str(csv2), str(tmp_path / "bag"), "--params", str(out),
                 "--quiet"]) == 0
    # nothing is overwritten
    with pytest.raises(FtcParameterError, match="exists already"):
        args = build_parser().parse_args(["tune-observer", str(csv), "--params",
                                          str(_params(tmp_path)), "--output", str(out),
                                          "--quiet"])
        args.func(args)
    assert main(["tune-observer", str(csv), "--params", str(_params(tmp_path)), "--output",
                 str(out), "--force", "--no-figure", "--observer-type", "model_free",
                 "--quiet"]) == 0
    assert load_observer_settings(out).observer_type == "model_free"


@pytest.mark.parametrize("argv, exc, fragment", [
    (["--margin", "0.5"], FtcParameterError, "--margin"),
    (["--max-samples", "10"], FtcParameterError, "--max-samples"),
    (["--position-cols", "1-9"], FtcInputError, ""),
])
def test_tune_observer_errors(tmp_path, argv, exc, fragment):
    t = np.arange(400) * 0.01 + 1.0
    csv = _csv(tmp_path / "log.csv", t, _smooth(t))
    args = build_parser().parse_args(["tune-observer", str(csv), "--params",
                                      str(_params(tmp_path)), "--output",
                                      str(tmp_path / "o.yaml"), "--quiet", *argv])
    with pytest.raises((exc, FtcParameterError, FtcInputError)) as info:
        args.func(args)
    assert fragment in str(info.value)
    assert not (tmp_path / "o.yaml").exists()


def test_too_short_a_log_says_so(tmp_path):
    t = np.arange(50) * 0.01 + 1.0
    csv = _csv(tmp_path / "log.csv", t, _smooth(t))
    args = build_parser().parse_args(["tune-observer", str(csv), "--params",
                                      str(_params(tmp_path)), "--output",
                                      str(tmp_path / "o.yaml"), "--quiet"])
    with pytest.raises(FtcInputError, match="at least 100"):
        args.func(args)


def test_observe_on_a_host_stamped_log_loses_and_invents_nothing(tmp_path, capsys):
    """1 kHz ticks stamped by a host (delays, 5 % lost, 5 % of rows written twice), the
    default time base of a live robot (repeats: skip, once the clock shows the host)."""
    rng = np.random.default_rng(9)
    ticks = 2.0 + np.arange(4000) * 1e-3
    log = host_log(ticks, rng)
    q = np.round(_smooth(ticks)[log.tick] / 1e-6) * 1e-6
    csv = _csv(tmp_path / "host.csv", log.stamp, q)
    params = _params(tmp_path, "    repeated_samples: skip\n")
    out = tmp_path / "bag"
    assert main(["observe", str(csv), str(out), "--params", str(params), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "clock: tick 1 ms" in text and "repaired" in text
    lines = [line.split() for line in text.splitlines()]
    for j in JOINTS:
        assert any(w[:2] == [j, "skipped"] for w in lines), text
    news = np.ones(q.shape[0], dtype=bool)
    news[1:] = np.any(q[1:] != q[:-1], axis=1)            # rows with new positions
    est = []
    with Reader(out) as r:
        for conn, _log, raw in r.messages():
            if conn.topic == "/velocity_observer/joint_states":
                est.append(STORE.deserialize_cdr(raw, conn.msgtype))
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in est])
    t_csv = np.loadtxt(csv, delimiter=",")[:, 0]            # the stamps as the file has them
    want = np.round(t_csv[news] * 1e9).astype(np.int64)
    # (a bag is in log-time order, and a CSV's log time is its time column: where the
    # host's stamps go back, the bag has the rows the other way round)
    assert stamps.size == news.sum() and np.array_equal(np.sort(stamps), np.sort(want))
    assert all(list(m.name) == JOINTS for m in est)
    assert all(np.all(np.isfinite(m.velocity)) for m in est)
    # and the estimate is a velocity: within a few per cent of the truth, rows with news
    order = np.argsort(np.argsort(want, kind="stable"), kind="stable")
    d = np.array([np.asarray(m.velocity) for m in est])[order]
    v_true = np.column_stack([1.6 * np.cos(2.0 * ticks), -0.9 * np.sin(3.0 * ticks),
                              0.2 * np.cos(ticks)])[log.tick][news]
    assert math.sqrt(np.mean((d[200:] - v_true[200:]) ** 2)) < 0.02


def _two_link_log(tmp_path: Path, exact: bool) -> Path:
    """The paper's two-link arm on a brisk motion sampled at 100 Hz (the model's acceleration
    matters to a one-step prediction there), its torque from the estimated model of Section 5
    (the params file's nominal model: ``exact``) or from the actual one, with 1e-5 N·m of
    noise; positions with 1e-7 rad of noise."""
    from ftc_control.core.dynamics.model import TwoLinkArm

    arm = TwoLinkArm.paper_estimated() if exact else TwoLinkArm.paper_actual()
    t = np.arange(0, 8, 0.01)
    w = np.array([5.0, 7.0])
    q = np.column_stack([0.6 * np.sin(w[0] * t), 0.4 * np.cos(w[1] * t)])
    v = np.column_stack([0.6 * w[0] * np.cos(w[0] * t), -0.4 * w[1] * np.sin(w[1] * t)])
    a = np.column_stack([-0.6 * w[0] ** 2 * np.sin(w[0] * t), -0.4 * w[1] ** 2 * np.cos(w[1] * t)])
    rng = np.random.default_rng(4)
    tau = np.array([arm.inverse(q[k], v[k], a[k]) for k in range(t.size)])
    tau += rng.normal(0, 1e-5, tau.shape)
    qm = q + rng.normal(0, 1e-7, q.shape)
    path = tmp_path / f"two_link_{exact}.csv"
    np.savetxt(path, np.column_stack([t, qm, tau]), delimiter=",", fmt="%.10f")
    return path


def test_model_based_tuning_keeps_an_exact_model_and_bounds_what_it_leaves(tmp_path, capsys):
    """With the torque of the params file's own model, the model's acceleration is the
    motion's: the Kalman filter keeps the input (γ = 1) on both joints, and (43)'s bound on
    |q̈ - U| is far below the model-free bound on |q̈|. The written files load with the
    model (nominal model, torque_source effort)."""
    params = tmp_path / "p.yaml"
    params.write_text("velocity_observer:\n  ros__parameters:\n    observer_type: kalman\n"
                      "    timing_mode: realtime\n    joints: [joint1, joint2]\n")
    log = _two_link_log(tmp_path, exact=True)
    cols = ["--position-cols", "1-2", "--effort-cols", "3-4", "--quiet", "--no-figure"]
    out = tmp_path / "kf.yaml"
    assert main(["tune-observer", str(log), "--params", str(params), "-o", str(out),
                 "--model-input", *cols]) == 0
    text = capsys.readouterr().out
    assert "model-based (torques: effort" in text
    p = yaml.safe_load(out.read_text())["velocity_observer"]["ros__parameters"]
    assert p["kalman"]["model_input"] is True and p["torque_source"] == "effort"
    assert p["kalman"]["input_gain"] == [1.0, 1.0]
    s = load_observer_settings(out)
    assert s.nominal is not None and list(s.kalman.arrays["g"]) == [1.0, 1.0]
    out43 = tmp_path / "smo.yaml"
    assert main(["tune-observer", str(log), "--params", str(params), "-o", str(out43),
                 "--observer-type", "sliding_mode", *cols]) == 0
    p43 = yaml.safe_load(out43.read_text())["velocity_observer"]["ros__parameters"]
    s43 = load_observer_settings(out43)
    assert s43.observer is not None and s43.observer.kind == "sliding_mode"
    assert p43["discretization"] == "implicit" and p43["beta1"] == 0.5
    la = np.array(p43["l3"]) / 1.1
    assert np.all(la < 0.1 * p43["accel_bound"][0]), (la, p43["accel_bound"])
    # the same log with the actual arm's torque: the model's acceleration is off, and the
    # filter does not take it on a joint where it does not help
    assert main(["tune-observer", str(_two_link_log(tmp_path, exact=False)), "--params",
                 str(params), "-o", str(tmp_path / "kf2.yaml"), "--model-input", *cols]) == 0
    capsys.readouterr()
    off = yaml.safe_load((tmp_path / "kf2.yaml").read_text())["velocity_observer"][
        "ros__parameters"]["kalman"]["input_gain"]
    assert min(off) < 1.0, off
    # a log without torques: the model-based tuning says what it needs
    assert main(["tune-observer", str(log), "--params", str(params), "-o",
                 str(tmp_path / "x.yaml"), "--model-input", "--position-cols", "1-2",
                 "--quiet"]) == 2
    assert "no torques" in capsys.readouterr().err

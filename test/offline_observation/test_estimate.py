"""offline_observation.estimate: params -> settings, arrays -> estimates.

Checked against independent constructions: Levant's gain rule written out by hand,
separate fresh runs of the differentiator on each segment between resets (the time
base's reset semantics), and the closed-loop simulator's own observer estimates.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers import timebase as T
from ftc_control.errors import FtcInputError, FtcParameterError
from ftc_control.offline_observation.estimate import (load_observer_settings, observe,
                                                      plan_summary, settings_from_values)

ROOT = Path(__file__).resolve().parents[2]
J3 = ["a", "b", "c"]


def _yaml(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "p.yaml"
    p.write_text(body)
    return p


def test_ur10e_file_gives_its_gains():
    s = load_observer_settings(ROOT / "config" / "ur10e_observer.yaml")
    assert s.observer_type == "model_free" and not s.model_based
    assert s.joints[0] == "shoulder_pan_joint" and len(s.joints) == 6
    c = s.differentiator
    np.testing.assert_array_equal(c.l1, [1.5 * math.sqrt(20.0)] * 6)
    np.testing.assert_array_equal(c.l2, [22.0] * 6)
    assert (c.order, c.beta1, c.beta2) == (1, 0.5, 0.0)
    # a live robot's time base: the gap limit follows the stream's period, repeated
    # positions are skipped, host stamps repaired (timing_mode realtime resolves auto)
    assert (s.timebase.max_gap, s.timebase.gap_periods) == (0.0, 50.0)
    assert (s.timebase.repeats, s.timebase.clock) == ("auto", "auto")


def test_accel_bound_alone_gives_levant_gains_and_shared_keys_merge(tmp_path):
    p = _yaml(tmp_path, "/**:\n  ros__parameters:\n    joints: [a, b]\n    rate_hz: 100.0\n"
                        "velocity_observer:\n  ros__parameters:\n    observer_type: model_free\n"
                        "    accel_bound: [4.0, 9.0]\n")
    s = load_observer_settings(p)
    assert s.joints == ("a", "b")
    np.testing.assert_allclose(s.differentiator.l1, [1.5 * 2.0, 1.5 * 3.0], rtol=1e-15)
    np.testing.assert_allclose(s.differentiator.l2, [1.1 * 4.0, 1.1 * 9.0], rtol=1e-15)
    assert (s.differentiator.beta1, s.differentiator.beta2) == (0.5, 0.0)


def test_order_two_from_the_bound_takes_levant_gains_and_exponents():
    s = settings_from_values({"observer_type": "model_free", "joints": J3, "order": 2,
                              "accel_bound": [8.0] * 3})
    c = s.differentiator
    assert c.order == 2 and (c.beta1, c.beta2, c.beta3) == (2 / 3, 1 / 3, 0.0)
    ref = D.gains_for_bound([8.0] * 3, 3, order=2)
    np.testing.assert_array_equal(c.l3, ref.l3)
    given = settings_from_values({"observer_type": "model_free", "joints": J3, "order": 2,
                                  "l1": [1.0] * 3, "l2": [2.0] * 3, "l3": [3.0] * 3,
                                  "beta1": 0.6, "beta2": 0.3, "beta3": 0.1}).differentiator
    assert (given.beta1, given.beta2, given.beta3) == (0.6, 0.3, 0.1)
    np.testing.assert_array_equal(given.l3, [3.0] * 3)


def test_the_node_and_the_offline_tool_build_the_same_observer():
    """One code path: ftc observe uses the velocity_observer node's checks and objects."""
    from ftc_control.core.simulation.scenario import build_node_objects, validate_node
    values = {"observer_type": "model_free", "joints": J3, "l1": [1.0, 2.0, 3.0],
              "l2": [2.0] * 3, "beta1": 0.5, "beta2": 0.0}
    node = build_node_objects("velocity_observer", validate_node("velocity_observer", values))
    off = settings_from_values(values).differentiator
    np.testing.assert_array_equal(node["differentiator"].gain_matrix(), off.gain_matrix())
    np.testing.assert_array_equal(node["differentiator"].exponents(), off.exponents())


_MF = {"observer_type": "model_free", "joints": J3, "l1": [1.0] * 3, "l2": [2.0] * 3}
BAD = [
    ({"bogus": 1}, "bogus"),
    ({"beta1": 0.0}, "beta1"),
    ({"beta1": 1.5}, "beta1"),
    ({"beta2": -0.1}, "beta2"),
    ({"order": 3}, "order"),
    ({"order": 1.0}, "order"),
    ({"l1": [1.0, 1.0]}, "l1"),
    ({"l2": [1.0, -1.0, 1.0]}, "l2"),
    ({"order": 2, "l3": [1.0, 0.0, 1.0]}, "l3"),
    ({"beta3": 1.5}, "beta3"),
    ({"accel_bound": [1.0, 2.0]}, "accel_bound"),
    ({"accel_bound": [1.0, 0.0, 1.0]}, "accel_bound"),   # all > 0 or all 0
    ({"accel_bound": [1.0, -1.0, 1.0]}, "accel_bound"),
    ({"max_gap": -0.1}, "max_gap"),
    ({"gap_periods": 1.0}, "gap_periods"),
    ({"repeated_samples": "drop"}, "repeated_samples"),
    ({"joints": ["a", "a", "b"]}, "joints"),
    ({"observer_type": "luenberger"}, "observer_type"),
    ({"observer_type": "kalman", "kalman.measurement_noise": [1e-5, 0.0, 1e-5]},
     "kalman.measurement_noise"),
    ({"nominal_model.inertia": [1.0]}, "nominal_model.inertia"),
]


@pytest.mark.parametrize("change, name", BAD, ids=[b[1] + str(i) for i, b in enumerate(BAD)])
def test_bad_model_free_parameters_name_the_culprit(change, name):
    values = dict(_MF, **change)
    with pytest.raises(FtcParameterError) as err:
        settings_from_values(values)
    assert err.value.name == name


@pytest.mark.parametrize("values, name", [
    ({"observer_type": "finite_time", "joints": J3}, "joints"),  # (27) has a 2-link model
    ({"observer_type": "finite_time", "beta1": 0.9, "beta2": 0.4}, "beta1"),
    ({"observer_type": "sliding_mode", "l3": [30.0, -1.0]}, "l3"),
])
def test_missing_or_inconsistent_gains(values, name):
    with pytest.raises(FtcParameterError) as err:
        settings_from_values(values)
    assert err.value.name == name


@pytest.mark.parametrize("body, fragment", [
    (None, "cannot read"),
    ("a: [", "not valid YAML"),
    ("- 1\n", "expected a ROS 2 params file"),
    ("plant_simulator:\n  ros__parameters: {}\n", "no 'velocity_observer:' section"),
    ("velocity_observer:\n  l1: [1.0]\n", "ros__parameters"),
])
def test_bad_params_files(tmp_path, body, fragment):
    p = tmp_path / "p.yaml"
    if body is not None:
        p.write_text(body)
    with pytest.raises(FtcParameterError, match=fragment):
        load_observer_settings(p)


def _settings(max_gap=0.05):
    return settings_from_values(dict(_MF, l1=[3.0, 4.0, 5.0], l2=[5.0, 8.0, 12.0],
                                     max_gap=max_gap))


def _messy_log():
    """100 Hz, with a duplicate, a NaN row, a backwards jump and a long gap."""
    rng = np.random.default_rng(1)
    t = list(np.arange(40) * 0.01)
    t[10] = t[9]                      # duplicate instant (same values below)
    t[20:] = [x - 0.15 for x in t[20:]]   # backwards jump at 20
    t[30:] = [x + 0.2 for x in t[30:]]    # a gap of 0.21 s > max_gap at 30
    t = np.array(t)
    q = np.sin(np.outer(t, [1.0, 2.0, 3.0])) + 1e-3 * rng.standard_normal((40, 3))
    q[10] = q[9]
    q[25, 1] = np.nan
    return t, q


def test_resets_and_skips_equal_fresh_runs_per_segment():
    s = _settings()
    t, q = _messy_log()
    est = observe(s, t, q)
    skipped = {10, 25}
    assert sorted(set(range(40)) - set(est.samples.tolist())) == sorted(skipped)
    expect = np.empty((0, 3))
    for lo, hi in ((0, 20), (20, 30), (30, 40)):  # segments between resets
        keep = [k for k in range(lo, hi) if k not in skipped]
        _, p2 = D.run(s.differentiator, t[keep], q[keep])
        expect = np.vstack([expect, p2])
    np.testing.assert_array_equal(est.p2, expect)
    assert np.isfinite(est.p1).all() and np.isfinite(est.p2).all()


def test_chunk_size_does_not_change_the_result():
    s = _settings()
    t, q = _messy_log()
    a = observe(s, t, q, chunk=3)
    b = observe(s, t, q)
    np.testing.assert_array_equal(a.p1, b.p1)
    np.testing.assert_array_equal(a.p2, b.p2)


def test_plan_summary_counts_and_instants():
    t, q = _messy_log()
    lines = plan_summary(observe(_settings(), t, q).plan, first=1)
    text = "\n".join(lines)
    assert "duplicate sample: 1 (skipped) at t = 0.090000 s" in text
    assert "non-finite position: 1 (skipped)" in text
    assert "stamp jumped backwards: 1 (estimator reset) at t = 0.050000 s" in text
    assert "gap longer than max_gap: 1 (estimator reset)" in text
    assert len(lines) == 4
    clean = np.arange(5) * 0.01
    assert plan_summary(T.plan(T.TimebaseConfig(), clean, clean, np.zeros((5, 1)))) == []


def test_wrong_shapes_are_refused():
    with pytest.raises(FtcInputError, match=r"\(N, 3\)"):
        observe(_settings(), np.zeros(4), np.zeros((4, 2)))


def test_model_based_reproduces_the_closed_loop_observer():
    """oftc1 offline: the observer (27) fed the recorded q and torques gives the same p̂."""
    from ftc_control.core.simulation.scenario import load_scenario
    from ftc_control.core.simulation.closed_loop import simulate

    sc = load_scenario(ROOT / "config" / "oftc1.yaml")
    res = simulate(sc, 0.2)
    s = load_observer_settings(ROOT / "config" / "oftc1.yaml")
    assert s.model_based and s.observer_type == "finite_time"
    t = res.stamp_ns * 1e-9
    est = observe(s, t, res.q_meas, tau_t=t, tau=res.tau)
    np.testing.assert_array_equal(est.p1, res.p1)
    np.testing.assert_array_equal(est.p2, res.p2)
    # without the torques F̂ = 0: a different (worse) estimate of the same motion
    free = observe(s, t, res.q_meas)
    assert np.sqrt(np.mean((free.p2 - res.v) ** 2)) > np.sqrt(np.mean((est.p2 - res.v) ** 2))


def test_an_estimator_plugs_in_and_sees_the_accepted_samples_with_efforts():
    """A registered estimator gets exactly the samples the time base accepted, with the
    efforts of those samples and the resets; its output is checked like the built-in ones."""
    from ftc_control.offline_observation import estimate as E

    s = _settings()
    n = len(s.joints)
    t = np.array([0.0, 0.01, 0.01, 0.02, 0.015, 0.03])        # a repeat, a backward jump
    q = np.arange(6 * n, dtype=float).reshape(6, n)
    effort = 100.0 + q
    seen = {}

    def mine(settings, samples, progress):
        seen["samples"] = samples
        return samples.q * 2.0, samples.effort - 100.0

    est = observe(s, t, q, effort=effort, estimator=mine)
    got = seen["samples"]
    np.testing.assert_array_equal(est.samples, [0, 1, 3, 4, 5])
    np.testing.assert_array_equal(got.t, t[[0, 1, 3, 4, 5]])
    np.testing.assert_array_equal(got.effort, effort[[0, 1, 3, 4, 5]])
    np.testing.assert_array_equal(got.reset, [True, False, False, True, False])
    np.testing.assert_array_equal(est.p1, 2.0 * q[est.samples])
    np.testing.assert_array_equal(est.p2, q[est.samples])
    # registered under an observer_type, observe() picks it without being told
    old = dict(E.ESTIMATORS)
    try:
        E.register_estimator(s.observer_type, mine)
        assert E.estimator_for(s) is mine
        np.testing.assert_array_equal(observe(s, t, q, effort=effort).p1, est.p1)
    finally:
        E.ESTIMATORS.clear()
        E.ESTIMATORS.update(old)

    def wrong_shape(settings, samples, progress):
        return samples.q[:-1], samples.q[:-1]

    def diverging(settings, samples, progress):
        p2 = samples.q.copy()
        p2[2, 0] = np.inf
        return samples.q, p2

    with pytest.raises(FtcInputError, match=r"returned shapes \(4, 3\)"):
        observe(s, t, q, estimator=wrong_shape)
    with pytest.raises(FtcInputError, match=r"diverged: non-finite estimate at t = 0.02 s "
                                            r"\(input sample 3\)"):
        observe(s, t, q, estimator=diverging)
    with pytest.raises(FtcInputError, match="effort: expected shape"):
        observe(s, t, q, effort=effort[:, :1])


def test_efforts_drive_the_model_based_observer_on_a_urdf_robot(tmp_path):
    """torque_source effort on the Panda (panda_observer.yaml's URDF from the installed
    package, with observer (27)): the estimates over a recorded bag equal the core observer (27)
    stepped with U from each sample's effort; a sample without efforts holds the last one, as
    the node does."""
    pytest.importorskip("pinocchio")
    from ftc_control.cli.main import main as ftc
    from ftc_control.core.observers.model_based import VelocityObserver, commanded_acceleration
    from ftc_control.core.simulation.scenario import config_dir
    from ftc_control.offline_observation.bag_input import read_bag
    from ftc_control.offline_observation.estimate import load_observer_settings, observe

    assert ftc(["sim", "--params", str(config_dir() / "panda_oftc1.yaml"), "--duration", "0.3",
                "--output", str(tmp_path / "sim"), "--no-sensitivity", "--quiet",
                "--set", "plant_simulator:publish_effort=true"]) == 0
    from ftc_control.core.simulation.scenario import node_section, read_params_file
    from ftc_control.offline_observation.estimate import settings_from_values
    doc = read_params_file(config_dir() / "panda_observer.yaml")
    settings = settings_from_values(node_section(doc, "velocity_observer", "panda") | {
        "observer_type": "finite_time", "l1": [10.0] * 7, "l2": [100.0] * 7}, (config_dir(),))
    assert settings.params["torque_source"] == "effort"
    log = read_bag(tmp_path / "sim" / "bag", "/joint_states", settings.joints)
    assert log.effort is not None and np.isfinite(log.effort).all()
    effort = log.effort.copy()
    effort[50:60] = np.nan                       # ten samples without torques
    est = observe(settings, log.t, log.q, effort=effort)
    obs = VelocityObserver(settings.observer)
    st, last = None, None
    for k in range(log.t.size):
        st = obs.init(log.t[k], log.q[k]) if st is None else obs.step(st, log.t[k], log.q[k])
        np.testing.assert_allclose(est.p2[k], st.p2, rtol=0, atol=1e-12)
        if np.isfinite(effort[k]).all():
            last = effort[k]
        st = obs.with_input(st, commanded_acceleration(settings.nominal, log.q[k], st.p2, last))
    assert ftc(["observe", str(tmp_path / "sim" / "bag"), str(tmp_path / "out"),
                "--params", str(config_dir() / "panda_observer.yaml")]) == 0


def test_kalman_with_a_zero_input_gain_runs_the_batches_and_equals_stepping():
    """kalman.model_input with input_gain 0 on every joint (what ftc tune-observer writes when
    the model does not help): the batched filter, identical to stepping with γ U = 0."""
    pytest.importorskip("pinocchio")
    from ftc_control.core.simulation.scenario import config_dir, node_section, read_params_file
    from ftc_control.offline_observation.estimate import model_based, observe, settings_from_values

    doc = read_params_file(config_dir() / "panda_observer.yaml")
    values = node_section(doc, "velocity_observer", "panda")
    values["kalman.model_input"] = True
    values["kalman.input_gain"] = [0.0] * 7
    s = settings_from_values(values, (config_dir(),))
    assert s.nominal is not None
    rng = np.random.default_rng(0)
    t = np.arange(500) * 1e-3
    q = 0.1 * np.sin(np.outer(t, np.arange(1, 8))) + rng.normal(0, 1e-5, (500, 7))
    q[:, 3] -= 1.5   # inside joint 4's range
    effort = rng.normal(0, 5.0, (500, 7))
    a = observe(s, t, q, effort=effort)
    b = observe(s, t, q, effort=effort, estimator=lambda st, sm, pr: model_based(st, sm, pr))
    np.testing.assert_array_equal(a.p2, b.p2)
    values["kalman.input_gain"] = [0.0] * 6 + [1.0]       # one joint with input: it counts
    s1 = settings_from_values(values, (config_dir(),))
    c = observe(s1, t, q, effort=effort)
    assert not np.allclose(c.p2[:, 6], a.p2[:, 6]) and np.array_equal(c.p2[:, :6], a.p2[:, :6])


@pytest.mark.parametrize("key", ["velocity_observer", "/velocity_observer",
                                 "/**/velocity_observer"])
def test_the_observer_section_under_any_key_ros_matches(tmp_path, key):
    """ROS 2 matches a node's section written 'node', '/node' or '/**/node' (ftc demo writes
    the last); each gives the same settings."""
    p = tmp_path / "p.yaml"
    p.write_text(f"/**:\n  ros__parameters:\n    joints: [a, b, c]\n"
                 f"{key}:\n  ros__parameters:\n    observer_type: model_free\n"
                 f"    l1: [3.0, 4.0, 5.0]\n    l2: [5.0, 8.0, 12.0]\n")
    s = load_observer_settings(p)
    assert list(s.joints) == ["a", "b", "c"]

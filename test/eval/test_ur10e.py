"""Real data: velocity observers on a UR10e's logs against its measured velocity actual_qd.

Issue 6 (model-free observer, config/ur10e_observer.yaml): per joint, RMS(estimate -
actual_qd) <= 1.1 x RMS(backward difference - actual_qd), at lag 0, on all three UR10e files
of the shared data (ur10e-mamedov2020: the UR10e logs of S. Mamedov et al.,
github.com/shamilmamedov/dynamic_calibration). The gains come from the rule of that file
applied to the tuning file only; the test recomputes the rule.

Issue 14 (Kalman filter): ``ftc tune-observer``'s tuning, run on the positions of
``ur-20_02_12-50sec_12harm.csv`` only (the velocity columns are not even read), scored on
the other two files: every joint at most 0.95 x the backward difference, pooled over the
joints of both files at most 0.88 x.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from ftc_control.core.observers import baselines
from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers import timebase as T
from ftc_control.offline_observation import CsvColumns, load_csv, load_observer_settings, observe

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("FTC_SHARED_DATA", ROOT / ".." / "shared" / "data")) / "ur10e-mamedov2020"
FILES = ["ur-20_02_12-50sec_12harm.csv", "ur-20_01_17-ptp_10_points.csv", "ur-20_01_22-joint_1.csv"]
TUNING = FILES[0]
PARAMS = ROOT / "config" / "ur10e_observer.yaml"


def _params():
    with open(PARAMS) as fh:
        return yaml.safe_load(fh)["velocity_observer"]["ros__parameters"]


def _path(name):
    path = DATA / name
    if not path.exists():
        pytest.skip(f"shared data not found at {path} (set FTC_SHARED_DATA)")
    return path


def _load(name):
    return load_csv(_path(name), position_cols=range(1, 7), velocity_cols=range(7, 13))


def test_yaml_gains_follow_the_documented_rule():
    p = _params()
    log = _load(TUNING)
    acc = np.diff(log.v, axis=0) / np.diff(log.t)[:, None]
    la = math.ceil(3.0 * np.max(np.abs(acc)) / 5.0) * 5.0  # 3x, rounded up to 5 rad/s^2
    assert p["accel_bound"] == [la] * 6
    cfg = D.gains_for_bound(p["accel_bound"])
    np.testing.assert_allclose(p["l1"], cfg.l1, rtol=1e-15)
    np.testing.assert_allclose(p["l2"], cfg.l2, rtol=1e-15)
    assert (p["beta1"], p["beta2"], p["order"]) == (cfg.beta1, cfg.beta2, 1)
    assert all(isinstance(x, float) for x in p["l1"] + p["l2"] + [p["beta1"], p["beta2"]])


def _held(est, n_in):
    """The estimate in effect at every input sample: the last one at or before it (what
    a consumer holds over a skipped sample)."""
    at = np.searchsorted(est.samples, np.arange(n_in), side="right") - 1
    assert at.min() >= 0
    return est.p2[at]


@pytest.mark.parametrize("name", FILES)
def test_no_joint_worse_than_1p1_backward_difference(name):
    settings = load_observer_settings(PARAMS)
    log = _load(name)
    est = observe(settings, log.t, log.q)
    plan = est.plan
    # clean logs on the controller's own 2 ms clock: one start, and the stamps used as
    # they are (clock recovery finds the tick and leaves them); only the rest at the
    # start, before the clock is known, counts as repeated positions
    assert (plan.action == T.RESET).sum() == 1
    acc = plan.action != T.SKIP
    assert np.array_equal(plan.t[acc], log.t[acc])
    skipped = np.flatnonzero(~acc)
    assert skipped.size == 0 or (np.all(plan.reason[skipped] == T.R_REPEAT)
                                 and skipped.max() < np.flatnonzero(acc)[T.ACQ + 1])
    mask = np.arange(log.t.size) > 0  # sample 0 has no previous one for the difference
    e_obs = baselines.rms(_held(est, log.t.size) - log.v, mask)
    e_bd = baselines.rms(baselines.backward_difference(log.t, log.q) - log.v, mask)
    assert np.all(e_obs <= 1.1 * e_bd), dict(observer=e_obs, backward=e_bd)
    assert np.all(e_obs < 0.05)  # and the estimate is a velocity at all (|qd| up to 1.6)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """``ftc tune-observer``'s work on the tuning file, positions only, written to a file."""
    from ftc_control.core.simulation.scenario import read_params_file
    from ftc_control.offline_observation.tuning import tune_file, write_tuned_params

    path = _path(TUNING)
    settings = load_observer_settings(PARAMS)
    # positions only: the layout names no velocity column, so none is read
    done = tune_file(path, settings, csv=CsvColumns(position_cols=list(range(1, 7))))
    assert done.log.v is None
    out = tmp_path_factory.mktemp("tuned") / "ur10e_kalman.yaml"
    write_tuned_params(out, done, read_params_file(PARAMS))
    return load_observer_settings(out), done


def test_tuned_file_is_a_kalman_params_file(tuned):
    settings, done = tuned
    assert settings.observer_type == "kalman" and settings.kalman is not None
    np.testing.assert_allclose(settings.kalman.arrays["s"], done.kalman.config.arrays["s"],
                               rtol=1e-5)
    np.testing.assert_allclose(settings.kalman.arrays["r"], done.kalman.config.arrays["r"],
                               rtol=1e-5)
    # the tuned filter predicts the tuning log's next position better than a constant
    # velocity does (what the backward difference assumes), on every joint
    rms_kf = np.array([f.rms_innovation for f in done.kalman.joints])
    assert np.all(rms_kf < done.constant_velocity), (rms_kf, done.constant_velocity)
    assert not any(f.at_bound for f in done.kalman.joints)


def test_kalman_tuned_on_one_file_beats_backward_difference_on_the_others(tuned):
    settings, _ = tuned
    num = den = 0.0
    for name in FILES[1:]:
        log = _load(name)
        est = observe(settings, log.t, log.q)
        mask = np.arange(log.t.size) > 0
        e_kf = baselines.rms(_held(est, log.t.size) - log.v, mask)
        e_bd = baselines.rms(baselines.backward_difference(log.t, log.q) - log.v, mask)
        assert np.all(e_kf <= 0.95 * e_bd), (name, e_kf / e_bd)
        m = int(mask.sum())
        num += m * float(np.sum(e_kf ** 2))
        den += m * float(np.sum(e_bd ** 2))
    pooled = math.sqrt(num / den)
    assert pooled <= 0.88, pooled


def test_shipped_kalman_file_is_what_the_tuning_gives(tuned):
    """config/ur10e_kalman.yaml was written by ftc tune-observer on the tuning file (its
    header says how); the tuning gives it again."""
    settings, _ = tuned
    shipped = load_observer_settings(ROOT / "config" / "ur10e_kalman.yaml")
    assert shipped.observer_type == "kalman" and shipped.joints == settings.joints
    for key in ("s", "r"):
        np.testing.assert_allclose(shipped.kalman.arrays[key], settings.kalman.arrays[key],
                                   rtol=1e-5)
    assert shipped.kalman.maneuver_gate == settings.kalman.maneuver_gate

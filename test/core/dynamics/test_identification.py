"""core/dynamics/identification.py: the regressor against Pinocchio's inverse dynamics, the
base parameters' structure, the log-Cholesky map, the consistency conditions, the filter,
and the whole fit on a simulated Panda whose true model is known."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core.dynamics import identification as ID
from ftc_control.errors import FtcInputError, FtcParameterError
from ftc_testing import panda_log as PL


@pytest.fixture(scope="module")
def nominal():  # noqa: ANN201
    return PL.nominal_model()


@pytest.fixture(scope="module")
def base(nominal):  # noqa: ANN001, ANN201
    return ID.base_parameters(nominal)


def test_regressor_times_parameters_is_the_models_inverse_dynamics(nominal) -> None:  # noqa: ANN001
    """[Y D] x_true = the true model's τ (Pinocchio's RNEA with its own armature, plus
    friction and offset), on raw samples: the regressor and the parameter vector agree with
    an independent implementation of the contract's torque."""
    truth = PL.true_model()
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (50, 7))
    v = rng.uniform(-2, 2, (50, 7))
    a = rng.uniform(-5, 5, (50, 7))
    W = np.concatenate([ID.regressor(nominal, q, v, a), ID.joint_columns(v, a)], axis=2)
    x = ID.urdf_parameters(truth).vector()
    ref = np.array([truth.inverse(q[k], v[k], a[k]) for k in range(50)])
    np.testing.assert_allclose(W @ x, ref, atol=1e-9 * np.abs(ref).max())


def test_base_parameters_explain_every_standard_parameter_set(nominal, base) -> None:  # noqa: ANN001
    """W x = W[:, independent] β(x) for any x, at states the QR never saw: the dependent
    columns are exact combinations (structural, not of one log)."""
    rng = np.random.default_rng(1)
    q, v, a = (rng.uniform(-2, 2, (30, 7)) for _ in range(3))
    W = np.concatenate([ID.regressor(nominal, q, v, a), ID.joint_columns(v, a)], axis=2)
    for _ in range(5):
        x = rng.normal(size=W.shape[2])
        np.testing.assert_allclose(W[:, :, base.independent] @ base.of(x), W @ x,
                                   atol=1e-8 * np.abs(W @ x).max())
    # the Panda's 7 bodies + 4 joint terms: fewer base parameters than standard ones
    assert base.rank < W.shape[2] and len(base.labels()) == base.rank


def test_log_cholesky_map_covers_consistent_bodies_and_its_jacobian() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        th = rng.normal(scale=1.5, size=10)
        pi = ID.from_log_cholesky(th)
        c = ID.consistency(pi)
        assert c["mass_positive"] and c["inertia_positive_definite"] and c["triangle_inequality"]
        np.testing.assert_allclose(ID.log_cholesky(pi), th, atol=1e-8 * max(1, np.abs(th).max()))
    th = rng.normal(size=10)
    eps = 1e-6
    num = np.column_stack([(ID.from_log_cholesky(th + eps * e) - ID.from_log_cholesky(th - eps * e))
                           / (2 * eps) for e in np.eye(10)])
    np.testing.assert_allclose(ID._dpi_dtheta(th), num, atol=1e-7 * np.abs(num).max())


@pytest.mark.parametrize("pi, broken", [
    # mass, first moment, inertia about the joint origin (Pinocchio's order)
    ([-1.0, 0, 0, 0, 0.1, 0, 0.1, 0, 0, 0.1], "mass_positive"),
    ([1.0, 0, 0, 0, 0.1, 0, 0.1, 0, 0, -0.01], "inertia_positive_definite"),
    ([1.0, 0, 0, 0, 0.1, 0, 0.1, 0, 0, 0.3], "triangle_inequality"),   # 0.1 + 0.1 < 0.3
])
def test_each_consistency_condition_is_checked(pi, broken) -> None:  # noqa: ANN001
    c = ID.consistency(pi)
    assert not c[broken]
    with pytest.raises(Exception, match="not physically consistent"):
        ID.log_cholesky(pi)


def test_filter_is_zero_phase_and_bad_rows_are_counted() -> None:
    """A 0.5 Hz sine through the filter keeps its phase (a one-way Butterworth at 5 Hz
    would lag it by about 18 ms); non-finite rows are dropped and counted; a gap splits
    the log into runs."""
    t = np.arange(0, 20, 0.001)
    t = np.concatenate([t, t[-1] + 1.0 + np.arange(0, 10, 0.001)])      # a 1 s gap
    q = np.column_stack([np.sin(2 * np.pi * 0.5 * t), 0.3 * np.cos(2 * np.pi * 0.3 * t)])
    tau = 2.0 * q
    q[100, 0] = np.nan
    tau[200, 1] = np.inf
    m = ID.prepare_motion(t, q, tau, spec=ID.FilterSpec(cutoff_hz=5.0))
    assert m.rows_dropped == 2 and m.rows_in == t.size
    assert set(np.unique(m.run)) == {0, 1}
    ref = np.sin(2 * np.pi * 0.5 * m.t)
    np.testing.assert_allclose(m.q[:, 0], ref, atol=2e-4)
    np.testing.assert_allclose(m.v[:, 0], np.pi * np.cos(np.pi * m.t), atol=2e-3)
    np.testing.assert_allclose(m.a[:, 0], -np.pi ** 2 * ref, atol=5e-2)   # of 9.9 rad/s²
    assert "Butterworth order 4, cutoff 5 Hz" in m.describe()


def test_a_motion_of_one_joint_names_what_it_cannot_identify(nominal, base) -> None:  # noqa: ANN001
    t = np.arange(0, 20, 0.002)
    q = np.tile(PL.excitation(np.zeros(1))[0], (t.size, 1))
    q[:, 0] += 0.5 * np.sin(2 * np.pi * 0.2 * t)
    m = ID.prepare_motion(t, q, np.zeros_like(q))
    ex = ID.excitation(ID.full_regressor(nominal, m), base)
    assert ex.condition > 1e6
    assert ex.weakest and all(isinstance(w, str) for w in ex.weakest)


@pytest.fixture(scope="module")
def synthetic(nominal, base):  # noqa: ANN001, ANN201
    """The simulated Panda (30 s at 1 kHz: changed inertials and a tool, friction, armature,
    torque offsets; τ noise 0.05 N·m, a 2^18-count encoder and 2e-5 rad of position noise),
    identified with the defaults of ftc identify."""
    log = PL.panda_log(30.0)
    motion = ID.prepare_motion(log.t, log.q, log.tau)
    W = ID.full_regressor(nominal, motion)
    rows = ID.moving_rows(motion)
    fit = ID.fit(W, motion.tau, ID.urdf_parameters(nominal), base, prior_weight=100.0,
                 rows=rows)
    return log, motion, W, rows, fit


def test_synthetic_panda_base_parameters_recovered(synthetic, base) -> None:  # noqa: ANN001
    """Base parameters to 1 %: the whole vector, weighted by how much torque each one
    makes, and each one that makes at least 3 % of the torque on its own."""
    log, motion, W, rows, fit = synthetic
    truth = base.of(ID.urdf_parameters(PL.true_model()).vector())
    got = base.of(fit.params.vector())
    Wb = (W * rows[:, :, None]).reshape(-1, W.shape[2])[:, base.independent]
    d = np.linalg.norm(Wb, axis=0)
    assert np.linalg.norm(d * (got - truth)) / np.linalg.norm(d * truth) < 0.01
    share = d * np.abs(truth) / np.linalg.norm(Wb @ truth)
    big = share >= 0.03
    assert big.sum() >= 5
    rel = np.abs(got - truth) / np.abs(truth)
    assert np.all(rel[big] < 0.01), dict(zip(np.array(base.labels())[big], rel[big]))
    # what the URDF started from is far off: the fit did the work
    prior = base.of(ID.urdf_parameters(PL.nominal_model()).vector())
    assert np.linalg.norm(d * (prior - truth)) / np.linalg.norm(d * truth) > 0.05


def _base_errors(log, nominal, base):  # noqa: ANN001, ANN202
    """Identify ``log`` with the defaults of ftc identify; per base parameter: its relative
    error, its share of the torque, and the Gauss-Markov standard deviation that the log's
    torque noise leaves it (σ_f² (Wbᵀ Wb)⁻¹ on the fitted rows, σ_f the noise the filter
    passes: no unbiased estimator does better on these rows)."""
    motion = ID.prepare_motion(log.t, log.q, log.tau)
    W = ID.full_regressor(nominal, motion)
    rows = ID.moving_rows(motion)
    fit = ID.fit(W, motion.tau, ID.urdf_parameters(nominal), base, prior_weight=100.0,
                 rows=rows)
    truth = base.of(ID.urdf_parameters(PL.true_model()).vector())
    got = base.of(fit.params.vector())
    Wb = (W * rows[:, :, None]).reshape(-1, W.shape[2])[:, base.independent]
    share = np.linalg.norm(Wb, axis=0) * np.abs(truth) / np.linalg.norm(Wb @ truth)
    sigma_f = log.tau_noise * math.sqrt(2 * motion.spec.cutoff_hz / 1000.0)
    gm = sigma_f * np.sqrt(np.diag(np.linalg.inv(Wb.T @ Wb))) / np.abs(truth)
    return np.abs(got - truth) / np.abs(truth), share, gm


def test_synthetic_panda_without_noise_every_parameter_of_1_percent_share_to_1_percent(
        nominal, base) -> None:  # noqa: ANN001
    """The method has no bias of its own: on the same excitation without noise or
    quantization, every base parameter that makes ≥ 1 % of the torque comes back to 1 %
    (0.33 % at worst, a torque offset, measured)."""
    log = PL.panda_log(30.0, tau_noise=0.0, q_noise=0.0, counts_per_rev=2 ** 40)
    rel, share, _ = _base_errors(log, nominal, base)
    big = share >= 0.01
    assert big.sum() >= 15
    assert np.all(rel[big] < 0.01), dict(zip(np.array(base.labels())[big], rel[big]))


def test_synthetic_panda_small_parameters_within_what_the_noise_allows(
        synthetic, nominal, base) -> None:  # noqa: ANN001
    """With the noise, a parameter that makes only 1-3 % of the torque cannot be pinned to
    1 % by any unbiased estimator when its Gauss-Markov deviation is about 1 % (the torque
    offsets of joints 2 and 4: 1.3 % and 1.1 % on 30 s). Each one with a share ≥ 1 % is
    within 1 % or three of those deviations."""
    log = synthetic[0]
    rel, share, gm = _base_errors(log, nominal, base)
    big = share >= 0.01
    bound = np.maximum(0.01, 3.0 * gm)
    assert np.all(rel[big] < bound[big]), {
        name: (r, b) for name, r, b in zip(np.array(base.labels())[big], rel[big], bound[big])
        if r >= b}
    # the bound is the noise's, not a loose one: where the deviation is small, it is 1 %
    assert np.sum(big & (bound == 0.01)) >= big.sum() - 4


def test_synthetic_panda_torques_predicted_to_the_noise_level(synthetic) -> None:  # noqa: ANN001
    """The residual against the measured torque is the measurement noise that passes the
    filter (white noise of σ through a low-pass of cutoff fc: about σ sqrt(2 fc / rate)
    for the doubled Butterworth), and on the true motion the identified parameters' torque
    is closer to the true robot's than that."""
    log, motion, W, rows, fit = synthetic
    res = ID.rms_by_joint(motion.tau - ID.predict(W, fit.params))
    passed = log.tau_noise * math.sqrt(2 * motion.spec.cutoff_hz / 1000.0)
    assert np.all(res < 1.6 * passed) and np.all(res > 0.6 * passed), (res, passed)
    true_motion = ID.prepare_motion(log.t, log.q_true, log.tau_true, spec=motion.spec)
    Wt = ID.full_regressor(PL.nominal_model(), true_motion)
    err = ID.rms_by_joint(ID.predict(Wt, fit.params) - ID.predict(Wt, ID.urdf_parameters(
        PL.true_model())))
    assert np.all(err < 0.5 * passed), (err, passed)
    urdf = ID.rms_by_joint(ID.predict(Wt, ID.urdf_parameters(PL.nominal_model()))
                           - true_motion.tau)
    assert np.all(urdf > 20 * passed)          # the URDF's error, for scale
    # every identified body is physically consistent
    for pi in fit.params.inertial:
        c = ID.consistency(pi)
        assert c["mass_positive"] and c["inertia_positive_definite"] and c["triangle_inequality"]
    assert np.all(fit.params.armature >= 0) and np.all(fit.params.coulomb_friction >= 0)


def test_fit_refuses_rows_of_the_wrong_shape(synthetic, base) -> None:  # noqa: ANN001
    log, motion, W, rows, fit = synthetic
    with pytest.raises(FtcInputError, match="rows"):
        ID.fit(W, motion.tau, fit.params, base, rows=rows[:, :3])
    idle = rows.copy()
    idle[:, 2] = False
    with pytest.raises(FtcInputError, match="never move"):
        ID.fit(W, motion.tau, fit.params, base, rows=idle)


# --- the cutoff chosen by validation on the log ------------------------------------------------

CUTOFF_CASES = PL.CUTOFF_CASES
FIXED = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)


def _time_base(log):  # noqa: ANN001, ANN202
    """The rows as ftc identify sees them: the time base of its params (repeats skipped,
    the host clock recovered)."""
    from ftc_control.core.observers import timebase as T

    plan = T.plan(T.TimebaseConfig(repeats="skip", clock="auto"), log.stamp, log.stamp, log.q)
    keep = plan.action != T.SKIP
    return plan.t[keep], log.q[keep], log.tau[keep], plan.action[keep] == T.RESET


def _identified(log, cutoff, base, prior):  # noqa: ANN001, ANN202
    t, q, tau, reset = _time_base(log)
    m = ID.prepare_motion(t, q, tau, spec=ID.FilterSpec(cutoff_hz=cutoff), reset=reset)
    W = ID.full_regressor(log.nominal, m)
    return ID.fit(W, m.tau, prior, base, prior_weight=100.0, rows=ID.moving_rows(m),
                  max_iterations=300).params


@pytest.mark.parametrize("case", sorted(CUTOFF_CASES))
def test_cutoff_chosen_by_the_log_is_within_10_percent_of_the_best_fixed_one(case) -> None:  # noqa: ANN001
    """Identified at the cutoff the log chooses and at each fixed cutoff of a scan, then
    validated on another log of the same robot (another excitation, another noise draw):
    RMS of its measured torque minus the model's torque on its true motion. The choice is
    within 10 % of the best fixed cutoff's error, and the scan is not flat (a bad cutoff
    does fail). Against the noise-free truth (no torque noise in the score) the choice is
    within 1.6 x the best fixed cutoff's error (differences below the torque noise are not
    visible in any log; docs/identification.md)."""
    kw = CUTOFF_CASES[case]
    log = PL.made_log(**kw, seed=3)
    other = PL.made_log(**{**kw, "jitter": False}, seed=4)
    model = log.nominal
    base = ID.base_parameters(model)
    prior = ID.urdf_parameters(model)
    sl = slice(None, None, max(1, int(kw["rate"] // 100)))
    Wv = np.concatenate([ID.regressor(model, other.q_true[sl], other.v_true[sl],
                                      other.a_true[sl]),
                         ID.joint_columns(other.v_true[sl], other.a_true[sl])], axis=2)
    tau_meas = other.tau[sl]                 # noisy, as measured
    tau_true = other.tau_true[sl]

    def errors(params):  # noqa: ANN001, ANN202
        pred = Wv @ params.vector()
        return ID.pooled_rms(tau_meas - pred), ID.pooled_rms(tau_true - pred)

    t, q, tau, reset = _time_base(log)
    choice = ID.choose_cutoff(model, base, prior, t, q, tau, reset=reset)
    auto = errors(_identified(log, choice.cutoff_hz, base, prior))
    scan = {c: errors(_identified(log, c, base, prior)) for c in FIXED if c < 0.25 * kw["rate"]}
    best = min(e[0] for e in scan.values())
    best_true = min(e[1] for e in scan.values())
    report = {c: f"{e[0]:.4g}/{e[1]:.3g}" for c, e in scan.items()}
    assert auto[0] <= 1.1 * best, (choice.cutoff_hz, auto, report)
    assert max(e[0] for e in scan.values()) > 1.5 * best, report     # the scan has teeth
    assert auto[1] <= 1.6 * best_true, (choice.cutoff_hz, auto, report)
    # the curve: every candidate scored on the same instants, the choice its minimum
    assert choice.score.shape == choice.candidates.shape == choice.score_own.shape
    assert choice.score[list(choice.candidates).index(choice.cutoff_hz)] == choice.score.min()
    assert choice.fit_rate_hz == pytest.approx(min(choice.rate_hz, 5 * choice.cutoff_hz))


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(folds=1), FtcParameterError, "folds"),
    (dict(candidates=[2.0, 450.0]), FtcParameterError, "below 0.8 x the Nyquist"),
    (dict(candidates=[0.05]), FtcInputError, "too short to validate"),
])
def test_choose_cutoff_refuses_bad_settings(kwargs, error, match) -> None:  # noqa: ANN001
    log = PL.made_log(rate=1000.0, duration=6.0, joints=("panda_joint2",))
    base = ID.base_parameters(log.nominal)
    with pytest.raises(error, match=match):
        ID.choose_cutoff(log.nominal, base, ID.urdf_parameters(log.nominal), log.stamp, log.q,
                         log.tau, **kwargs)

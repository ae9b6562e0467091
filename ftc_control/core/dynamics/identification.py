"""Dynamic identification: inertial parameters, friction, rotor inertia and torque offsets
from a log of joint positions and joint torques (``ftc identify``).

The model (docs/identification.md) is the torque of the contract::

    τ = RNEA(q, q̇, q̈; π) + armature ⊙ q̈ + fv ⊙ q̇ + fc ⊙ sgn(q̇) + offset

which is linear in the parameters: ``τ = Y(q, q̇, q̈) π + D(q̇, q̈) φ`` with ``Y`` the joint
torque regressor of the rigid bodies (Pinocchio's ``computeJointTorqueRegressor``; 10
parameters per body: mass m, first moment m c, rotational inertia about the joint frame's
origin in Pinocchio's order ``ixx ixy iyy ixz iyz izz``) and ``D`` the per-joint columns
``[diag(q̈), diag(q̇), diag(sgn q̇), I]`` of ``φ = (armature, fv, fc, offset)``.

Steps, each a pure function of arrays (no state, no rclpy):

1. :func:`prepare_motion`: rows with a non-finite value dropped (counted), the log split
   into runs at gaps, each run interpolated onto a uniform grid (cubic spline), low-passed
   forwards and backwards (a Butterworth filter by ``scipy.signal.sosfiltfilt``: zero phase,
   so the filtered torque and the filtered motion stay aligned), differentiated
   (``numpy.gradient``), the filter's edge transients cut, and decimated to a few times the
   cutoff: the fit sees the band the filter kept, and no more samples than it carries.
2. :func:`regressor`: the stacked regressor ``W = [Y D]`` of every sample.
3. :func:`base_parameters`: which combinations of the standard parameters the torque
   depends on at all (QR with column pivoting of the regressor of random states: the
   structural base parameters) and how well the log excites them (the condition number of
   the log's base regressor, columns scaled to unit norm; :func:`excitation`).
4. :func:`fit`: weighted least squares (each joint's rows divided by its residual
   standard deviation, Gautier's weighting) over physically consistent parameters only,
   with a weak prior toward the URDF: each body's pseudo-inertia
   ``J = [[Σ, h], [hᵀ, m]]`` (``Σ = ½ tr(I) 1 - I``) is written ``J = U Uᵀ`` with ``U``
   upper triangular with positive diagonal, in the log-Cholesky parameters of Rucker and
   Wensing (*Smooth Parameterization of Rigid-Body Inertia*, IEEE RA-L 2022). Every value
   of those 10 numbers is a body with m > 0, inertia about the centre of mass positive
   definite and satisfying the triangle inequality (``J ≻ 0``, Wensing, Kim and Slotine,
   IEEE RA-L 2018), and the map is a diffeomorphism onto that set, so the least-squares
   problem, convex in π, has no other local minimum in these coordinates.
   ``scipy.optimize.least_squares`` solves it (Levenberg-Marquardt; armature and friction are
   softplus of free variables, so >= 0).
5. :func:`predict` and :func:`rms_by_joint`: the torque of a parameter set on a motion.

Why log-Cholesky rather than an SDP (cvxpy): the same optimum (the problem is convex in π
and the parameterization covers exactly the consistent set's interior), strictly feasible
by construction rather than up to a solver's tolerance, no new dependency (scipy is
already there; cvxpy brings four solver packages), and a p x p problem after one QR of the
regressor, solved in a few dozen Gauss-Newton steps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ftc_control.errors import FtcInputError, FtcParameterError

__all__ = ["INERTIAL_NAMES", "JOINT_TERMS", "FilterSpec", "Motion", "BaseParameters",
           "Excitation", "Parameters", "FitResult", "prepare_motion", "regressor",
           "joint_columns", "full_regressor", "base_parameters", "excitation", "fit",
           "predict", "rms_by_joint", "urdf_parameters", "inertials_of", "consistency",
           "pseudo_inertia", "log_cholesky", "from_log_cholesky", "parameter_names",
           "auto_cutoff", "moving_rows", "pooled_rms", "body_links", "merged_links",
           "CutoffChoice", "cutoff_candidates", "choose_cutoff"]

#: The 10 inertial parameters of a body, in Pinocchio's order (about the joint origin).
INERTIAL_NAMES = ("m", "mx", "my", "mz", "ixx", "ixy", "iyy", "ixz", "iyz", "izz")
#: The per-joint parameters, in the order of the columns of :func:`joint_columns`.
JOINT_TERMS = ("armature", "viscous_friction", "coulomb_friction", "torque_offset")


# --- 1. the motion ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FilterSpec:
    """How positions, velocities and torques are filtered and differentiated.

    Attributes
    ----------
    cutoff_hz : float
        Cutoff of the Butterworth low-pass (Hz), run forwards and backwards (zero phase;
        the magnitude response is squared, -6 dB at the cutoff). 0: :func:`auto_cutoff`
        in :func:`prepare_motion` (``ftc identify`` chooses by :func:`choose_cutoff`).
    order : int
        Order of the Butterworth filter (each pass).
    rate_hz : float
        Rate of the uniform grid the runs are interpolated onto (0: 1 / the median step).
    fit_rate_hz : float
        Rate of the samples kept for the fit (0: 5 x the cutoff, at most ``rate_hz``).
    velocity_zero : float
        Velocities below this (rad/s) are taken as rest: ``sgn(q̇) = 0`` there (a joint at
        rest holds its torque by static friction, which the Coulomb term does not model).
    """

    cutoff_hz: float = 0.0
    order: int = 4
    rate_hz: float = 0.0
    fit_rate_hz: float = 0.0
    velocity_zero: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("cutoff_hz", "rate_hz", "fit_rate_hz", "velocity_zero"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise FtcParameterError(name, f"expected a finite number >= 0, got {v!r}")
        if not (isinstance(self.order, int) and 1 <= self.order <= 8):
            raise FtcParameterError("filter_order", f"expected an integer in [1, 8], got "
                                                    f"{self.order!r}")


@dataclass(frozen=True, eq=False)
class Motion:
    """Filtered samples for the fit (M samples, n joints), and how they were made.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Instants (s), on the uniform grid of each run.
    q, v, a, tau : ndarray, shape (M, n)
        Position (rad), velocity (rad/s), acceleration (rad/s²) and torque (N·m), filtered.
    run : ndarray of int, shape (M,)
        Which run (piece of the log between gaps) each sample is from.
    rows_in, rows_dropped : int
        Input rows, and rows dropped for a non-finite value.
    runs_dropped : int
        Runs too short to filter (shorter than the filter's transient at both ends).
    rate_hz, fit_rate_hz : float
        The uniform grid's rate and the kept samples' rate.
    spec : FilterSpec
    velocity_source : str
        ``positions`` (differentiated) or ``velocities`` (the log's, filtered).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    coulomb: np.ndarray
    run: np.ndarray
    rows_in: int
    rows_dropped: int
    runs_dropped: int
    rate_hz: float
    fit_rate_hz: float
    spec: FilterSpec
    velocity_source: str

    @property
    def n_samples(self) -> int:
        """M."""
        return int(self.t.size)

    def describe(self) -> str:
        """One line saying how the samples were made (for reports)."""
        s = self.spec
        return (f"Butterworth order {s.order}, cutoff {s.cutoff_hz:g} Hz, forwards and "
                f"backwards (scipy.signal.sosfiltfilt) on a uniform {self.rate_hz:g} Hz grid "
                f"(cubic interpolation); velocity from the {self.velocity_source}, "
                f"acceleration by central differences of the filtered velocity; sgn(q̇) "
                f"filtered like the torque; decimated to {self.fit_rate_hz:g} Hz; |q̇| < "
                f"{s.velocity_zero:g} rad/s taken as rest")


def _runs(t: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [a, b) of the pieces of ``t`` between gaps (> 5 median steps) and
    backward or repeated instants."""
    if t.size < 2:
        return [(0, t.size)]
    d = np.diff(t)
    pos = d[d > 0]
    med = float(np.median(pos)) if pos.size else 1.0
    cut = np.flatnonzero((d <= 0) | (d > 5.0 * med)) + 1
    edges = [0, *cut.tolist(), t.size]
    return [(edges[i], edges[i + 1]) for i in range(len(edges) - 1)]


def auto_cutoff(t: Any, q: Any, factor: float = 9.0) -> float:
    """A cutoff from the motion itself: ``factor`` x the frequency below which 99.9 % of the
    velocity's power lies (Welch's periodogram of the positions' difference on a uniform
    grid, less its white noise floor), at least 1 Hz and at most 0.2 x the sample rate.

    The band of q̈ and of the torque the model explains is the motion's (a few times its
    top frequency); above it the torque holds sensor noise and unmodelled resonances that
    would only bias the fit. The factor is calibrated on the UR10e logs: their 12-harmonic
    excitation tops out at 0.34 Hz, and 3 Hz is where the error on the two validation logs
    was lowest (2.5 to 3.5 Hz all did well; docs/identification.md). It does not hold
    elsewhere (200 Hz, its cap, on a 1 kHz log of a coarse encoder or of a real arm on a
    jittery host clock): ``ftc identify`` uses :func:`choose_cutoff`; this stays the default
    of :func:`prepare_motion` alone.
    """
    from scipy.signal import welch

    tv = np.asarray(t, dtype=float)
    qv = np.asarray(q, dtype=float)
    ok = np.isfinite(tv) & np.isfinite(qv).all(axis=1)
    tv, qv = tv[ok], qv[ok]
    d = np.diff(tv)
    d = d[d > 0]
    if tv.size < 16 or not d.size:
        raise FtcInputError(f"{tv.size} usable samples: too few to identify anything")
    rate = 1.0 / float(np.median(d))
    order = np.argsort(tv, kind="stable")
    tv, qv = tv[order], qv[order]
    keep = np.concatenate([[True], np.diff(tv) > 0])
    tv, qv = tv[keep], qv[keep]
    tu = tv[0] + np.arange(int((tv[-1] - tv[0]) * rate)) / rate
    qu = np.column_stack([np.interp(tu, tv, qv[:, j]) for j in range(qv.shape[1])])
    vel = np.diff(qu, axis=0) * rate
    f, P = welch(vel - vel.mean(axis=0), fs=rate, nperseg=min(4096, vel.shape[0]), axis=0)
    P = P.sum(axis=1)
    # the noise of differenced positions (quantization, sensor noise) is white in the
    # velocity's spectrum: its floor, the median of the upper half band, is not motion
    P = np.maximum(P - np.median(P[f > 0.25 * rate]), 0.0) if np.any(f > 0.25 * rate) else P
    c = np.cumsum(P)
    if not c[-1] > 0:
        return 1.0
    f999 = float(f[min(int(np.searchsorted(c / c[-1], 0.999)), f.size - 1)])
    return float(np.clip(factor * f999, 1.0, 0.2 * rate))


def prepare_motion(t: Any, q: Any, tau: Any, v: Any = None,
                   spec: FilterSpec | None = None, reset: Any = None) -> Motion:
    """Filtered positions, velocities, accelerations and torques for the fit.

    Parameters
    ----------
    t : array_like, shape (N,)
        Instants (s), increasing (a step back or a gap of more than 5 median steps starts a
        new run).
    q : array_like, shape (N, n)
        Joint positions (rad).
    tau : array_like, shape (N, n)
        Joint torques (N·m).
    v : array_like, shape (N, n), optional
        Measured joint velocities (rad/s); without them the filtered positions are
        differentiated.
    spec : FilterSpec, optional
    reset : array_like of bool, shape (N,), optional
        Samples that start a new run (the time base's resets).

    Returns
    -------
    Motion

    Raises
    ------
    FtcInputError
        Wrong shapes, or no run long enough to filter.
    """
    from scipy.signal import butter

    spec = FilterSpec() if spec is None else spec
    pcs = _pieces(t, q, tau, v, reset, spec.rate_hz)
    rate, n = pcs.rate, pcs.n
    nyq = 0.5 * rate
    if not spec.cutoff_hz:
        from dataclasses import replace
        spec = replace(spec, cutoff_hz=float(f"{auto_cutoff(pcs.t_all, pcs.q_all):.2g}"))
    _check_cutoff(spec.cutoff_hz, rate)
    fit_rate = spec.fit_rate_hz or min(rate, 5.0 * spec.cutoff_hz)
    keep_every = max(1, int(round(rate / fit_rate)))
    sos = butter(spec.order, spec.cutoff_hz / nyq, output="sos")
    edge = _edge(spec.cutoff_hz, rate)
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "q", "v", "a", "tau", "sg",
                                                        "run")}
    runs_dropped = pcs.tiny
    for r, tu in enumerate(pcs.tu):
        if pcs.span[r] * rate < 2 * edge + 8:
            runs_dropped += 1
            continue
        qf, vf, af, tauf, sg = _filter_piece(pcs, r, sos, spec.velocity_zero)
        sel = slice(edge, tu.size - edge, keep_every)
        for k, arr in (("t", tu), ("q", qf), ("v", vf), ("a", af), ("tau", tauf), ("sg", sg)):
            out[k].append(arr[sel])
        out["run"].append(np.full(tu[sel].size, pcs.run[r]))
    if not out["t"]:
        raise FtcInputError(f"no piece of the log is long enough to filter at "
                            f"{spec.cutoff_hz:g} Hz (each needs more than "
                            f"{(2 * edge + 8) / rate:.3g} s without a gap)")
    cat = {k: np.concatenate(vals) for k, vals in out.items()}
    vel = cat["v"]
    vel = np.where(np.abs(vel) < spec.velocity_zero, 0.0, vel)
    return Motion(cat["t"], cat["q"].reshape(-1, n), vel.reshape(-1, n),
                  cat["a"].reshape(-1, n), cat["tau"].reshape(-1, n),
                  cat["sg"].reshape(-1, n),
                  cat["run"].astype(np.int64), pcs.rows_in, pcs.dropped, runs_dropped,
                  float(rate), float(rate / keep_every), spec,
                  "velocities" if pcs.v is not None else "positions")


@dataclass(frozen=True, eq=False)
class _Pieces:
    """A log's usable rows cut into pieces (between gaps, steps back and resets), each
    interpolated onto the uniform grid (cubic spline), not yet filtered."""

    rate: float
    n: int
    tu: list[np.ndarray]
    q: list[np.ndarray]
    tau: list[np.ndarray]
    v: list[np.ndarray] | None
    span: list[float]          # (last - first instant) of each piece's rows (s)
    run: list[int]             # each piece's index among all pieces (tiny ones included)
    tiny: int                  # pieces of fewer than 4 rows (not interpolated)
    rows_in: int
    dropped: int
    t_all: np.ndarray
    q_all: np.ndarray


def _pieces(t: Any, q: Any, tau: Any, v: Any, reset: Any, rate_hz: float) -> _Pieces:
    """The rows with finite values, cut into pieces and put on the uniform grid of
    ``rate_hz`` (0: 1 / the median step). Raises FtcInputError on wrong shapes."""
    from scipy.interpolate import CubicSpline

    tv = np.asarray(t, dtype=float).reshape(-1)
    qv = np.asarray(q, dtype=float)
    tq = np.asarray(tau, dtype=float)
    if qv.ndim != 2 or qv.shape[0] != tv.size or tq.shape != qv.shape:
        raise FtcInputError(f"t, q, tau: expected shapes (N,), (N, n), (N, n), got {tv.shape}, "
                            f"{qv.shape}, {tq.shape}")
    vv = None if v is None else np.asarray(v, dtype=float)
    if vv is not None and vv.shape != qv.shape:
        raise FtcInputError(f"v: expected shape {qv.shape} like q, got {vv.shape}")
    cols = [tv[:, None], qv, tq] + ([vv] if vv is not None else [])
    ok = np.isfinite(np.hstack(cols)).all(axis=1)
    rows_in = int(tv.size)
    dropped = int(rows_in - ok.sum())
    rs = np.zeros(tv.size, bool) if reset is None else np.asarray(reset, bool).reshape(-1)
    if rs.shape != tv.shape:
        raise FtcInputError(f"reset: expected shape {tv.shape}, got {rs.shape}")
    # a kept row starts a run if it, or a dropped row since the last kept one, is a reset
    cr = np.cumsum(rs)
    kept_idx = np.flatnonzero(ok)
    rs = np.zeros(kept_idx.size, bool)
    if kept_idx.size > 1:
        rs[1:] = cr[kept_idx[1:]] > cr[kept_idx[:-1]]
    tv, qv, tq = tv[ok], qv[ok], tq[ok]
    vv = None if vv is None else vv[ok]
    steps = np.diff(tv)
    steps = steps[steps > 0]
    if not steps.size:
        raise FtcInputError(f"{rows_in} rows, {dropped} of them with a non-finite value: "
                            "fewer than two usable samples")
    rate = rate_hz or 1.0 / float(np.median(steps))
    bounds = []
    for i0, i1 in _runs(tv):
        starts = [i0, *(np.flatnonzero(rs[i0 + 1:i1]) + i0 + 1).tolist(), i1]
        bounds += [(starts[k], starts[k + 1]) for k in range(len(starts) - 1)]
    tus: list[np.ndarray] = []
    qs: list[np.ndarray] = []
    taus: list[np.ndarray] = []
    vs: list[np.ndarray] = []
    span: list[float] = []
    run: list[int] = []
    tiny = 0
    for r, (i0, i1) in enumerate(bounds):
        tr = tv[i0:i1]
        if tr.size < 4:
            tiny += 1
            continue
        tu = tr[0] + np.arange(int(math.floor((tr[-1] - tr[0]) * rate)) + 1) / rate
        tus.append(tu)
        qs.append(CubicSpline(tr, qv[i0:i1], axis=0)(tu))
        taus.append(CubicSpline(tr, tq[i0:i1], axis=0)(tu))
        if vv is not None:
            vs.append(CubicSpline(tr, vv[i0:i1], axis=0)(tu))
        span.append(float(tr[-1] - tr[0]))
        run.append(r)
    return _Pieces(float(rate), int(qv.shape[1]), tus, qs, taus, vs if vv is not None else None,
                   span, run, tiny, rows_in, dropped, tv, qv)


def _edge(cutoff_hz: float, rate: float) -> int:
    """Samples cut at each end of a piece: the transient of the two passes."""
    return int(math.ceil(3.0 * rate / cutoff_hz))


def _check_cutoff(cutoff_hz: float, rate: float) -> None:
    if cutoff_hz >= 0.4 * rate:
        raise FtcParameterError("cutoff_hz", f"the cutoff {cutoff_hz:g} Hz must stay "
                                             f"below 0.8 x the Nyquist frequency of the "
                                             f"{rate:.4g} Hz samples ({0.4 * rate:.4g} Hz)")


def _filter_piece(pcs: _Pieces, r: int, sos: np.ndarray, velocity_zero: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Piece ``r`` filtered forwards and backwards: q, q̇, q̈, τ and the filtered sgn(q̇)."""
    from scipy.signal import sosfiltfilt

    dt = 1.0 / pcs.rate
    qf = sosfiltfilt(sos, pcs.q[r], axis=0)
    tauf = sosfiltfilt(sos, pcs.tau[r], axis=0)
    if pcs.v is not None:
        vf = sosfiltfilt(sos, pcs.v[r], axis=0)
    else:
        vf = np.gradient(qf, dt, axis=0)
    af = np.gradient(vf, dt, axis=0)
    sg = sosfiltfilt(sos, np.where(np.abs(vf) < velocity_zero, 0.0, np.sign(vf)), axis=0)
    return qf, vf, af, tauf, sg


# --- 2. the regressor --------------------------------------------------------------------------

def regressor(model: Any, q: Any, v: Any, a: Any) -> np.ndarray:
    """The rigid bodies' joint torque regressor of every sample, in the model's joint order.

    Parameters
    ----------
    model : UrdfModel
    q, v, a : array_like, shape (M, n)
        Positions (rad), velocities (rad/s), accelerations (rad/s²).

    Returns
    -------
    ndarray, shape (M, n, 10 nb)
        ``Y`` with ``τ_rigid = Y π``; ``nb`` bodies of the (reduced) Pinocchio model, body
        ``b`` moved by Pinocchio joint ``b + 1``.

    Notes
    -----
    One ``pinocchio.computeJointTorqueRegressor`` call per sample (about 3-5 µs; Pinocchio
    has no batched form): the Python around it is the only per-sample loop of the fit, on
    the decimated samples.
    """
    import pinocchio as pin

    pm = model.pin_model
    data = pm.createData()
    qv = np.asarray(q, dtype=float)
    vv = np.asarray(v, dtype=float)
    av = np.asarray(a, dtype=float)
    m, n = qv.shape
    order = np.asarray(model.order)
    nb = pm.njoints - 1
    out = np.empty((m, n, 10 * nb))
    qp = np.empty((m, n))
    vp = np.empty((m, n))
    ap = np.empty((m, n))
    qp[:, order] = qv
    vp[:, order] = vv
    ap[:, order] = av
    for k in range(m):
        y = pin.computeJointTorqueRegressor(pm, data, qp[k], vp[k], ap[k])
        out[k] = y[order]
    return out


def joint_columns(v: Any, a: Any, coulomb: Any = None) -> np.ndarray:
    """Per-joint columns ``[diag(q̈), diag(q̇), diag(sgn q̇), I]``, shape (M, n, 4 n);
    ``coulomb`` replaces ``sgn q̇`` (the filtered sign of :class:`Motion`)."""
    vv = np.asarray(v, dtype=float)
    av = np.asarray(a, dtype=float)
    m, n = vv.shape
    out = np.zeros((m, n, 4 * n))
    idx = np.arange(n)
    out[:, idx, idx] = av
    out[:, idx, n + idx] = vv
    out[:, idx, 2 * n + idx] = np.sign(vv) if coulomb is None else np.asarray(coulomb, float)
    out[:, idx, 3 * n + idx] = 1.0
    return out


def full_regressor(model: Any, motion: Motion) -> np.ndarray:
    """``[Y D]`` of a motion, shape (M, n, 10 nb + 4 n)."""
    return np.concatenate([regressor(model, motion.q, motion.v, motion.a),
                           joint_columns(motion.v, motion.a, motion.coulomb)], axis=2)


def parameter_names(model: Any) -> list[str]:
    """Names of the columns of :func:`full_regressor`: ``LINK.m``, ... then ``JOINT.armature``."""
    pm = model.pin_model
    bodies = body_links(model)
    names = [f"{bodies[b]}.{p}" for b in range(pm.njoints - 1) for p in INERTIAL_NAMES]
    for term in JOINT_TERMS:
        names += [f"{j}.{term}" for j in model.joints]
    return names


def body_links(model: Any) -> list[str]:
    """The URDF link carried by each Pinocchio joint of the model (the joint's child link)."""
    pm = model.pin_model
    out = [""] * (pm.njoints - 1)
    for f in pm.frames:
        if str(f.type).endswith("BODY") and f.parentJoint > 0 and not out[f.parentJoint - 1]:
            out[f.parentJoint - 1] = f.name
    return [name or pm.names[b + 1] for b, name in enumerate(out)]


def merged_links(model: Any) -> dict[int, list[str]]:
    """Every URDF link rigidly part of each body (fixed and locked joints merged), body index ->
    links, the carrying link first."""
    pm = model.pin_model
    out: dict[int, list[str]] = {b: [] for b in range(pm.njoints - 1)}
    for f in pm.frames:
        if str(f.type).endswith("BODY") and f.parentJoint > 0:
            out[f.parentJoint - 1].append(f.name)
    return out


# --- 3. base parameters and excitation ---------------------------------------------------------

@dataclass(frozen=True, eq=False)
class BaseParameters:
    """The structural base parameters: ``β = π[independent] + K π[dependent]``.

    Attributes
    ----------
    independent, dependent : ndarray of int
        Columns of the full regressor (QR pivot order: the independent ones span it).
    K : ndarray, shape (r, p - r)
    rank : int
    names : list of str
        The full parameters' names.
    """

    independent: np.ndarray
    dependent: np.ndarray
    K: np.ndarray
    rank: int
    names: list[str]

    def of(self, x: Any) -> np.ndarray:
        """β of a full parameter vector x, shape (r,)."""
        xv = np.asarray(x, dtype=float)
        return xv[self.independent] + self.K @ xv[self.dependent]

    def labels(self) -> list[str]:
        """A readable name per base parameter: its leading column, ``+ ...`` if combined."""
        out = []
        for i, c in enumerate(self.independent):
            extra = np.flatnonzero(np.abs(self.K[i]) > 1e-9)
            out.append(self.names[c] + (f" (+{extra.size} combined)" if extra.size else ""))
        return out


def base_parameters(model: Any, n_random: int = 400, seed: int = 0,
                    with_offset: bool = True) -> BaseParameters:
    """Structural base parameters of the model, from the regressor of random states.

    QR with column pivoting of ``[Y D]`` at ``n_random`` random (q, q̇, q̈) (positions inside
    the URDF's limits; signs of q̇ random): the rank and the independent columns do not
    depend on any particular log (Gautier, *Numerical calculation of the base inertial
    parameters of robots*, 1991).

    Parameters
    ----------
    model : UrdfModel
    n_random : int
    seed : int
    with_offset : bool
        Include the torque offset columns (else they count as dependent with K = 0).
    """
    from scipy.linalg import qr

    rng = np.random.default_rng(seed)
    n = model.n_joints
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    q = rng.uniform(lo, hi, (n_random, n))
    v = rng.uniform(-1.0, 1.0, (n_random, n))
    a = rng.uniform(-1.0, 1.0, (n_random, n))
    W = np.concatenate([regressor(model, q, v, a), joint_columns(v, a)], axis=2)
    W = W.reshape(-1, W.shape[2])
    p = W.shape[1]
    usable = np.ones(p, bool)
    if not with_offset:
        usable[p - n:] = False
    cols = np.flatnonzero(usable)
    _, R, piv = qr(W[:, cols], mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    tol = max(W.shape) * np.finfo(float).eps * 1e3 * d[0]
    r = int(np.sum(d > tol))
    ind = cols[piv[:r]]
    dep = np.setdiff1d(np.arange(p), ind)
    # K from the regressor itself: W[:, dep] = W[:, ind] K (least squares, exact here)
    K, *_ = np.linalg.lstsq(W[:, ind], W[:, dep], rcond=None)
    K[np.abs(K) < 1e-10] = 0.0
    return BaseParameters(ind, dep, K, r, parameter_names(model))


@dataclass(frozen=True)
class Excitation:
    """How well a log excites the base parameters.

    Attributes
    ----------
    condition : float
        Condition number of the log's base regressor with each column scaled to unit norm
        (unit-free).
    weakest : list of str
        Base parameters in the direction of the smallest singular values (those the log
        cannot tell apart), most affected first.
    rank : int
        Numerical rank of the log's base regressor.
    """

    condition: float
    weakest: list[str]
    rank: int


def excitation(W: np.ndarray, base: BaseParameters) -> Excitation:
    """Condition of the base regressor ``W[:, independent]`` (rows stacked) of a log."""
    Wb = W.reshape(-1, W.shape[-1])[:, base.independent]
    norms = np.linalg.norm(Wb, axis=0)
    labels = base.labels()
    dead = norms <= 1e-12 * max(1.0, float(norms.max(initial=0.0)))
    if dead.any():
        return Excitation(math.inf, [labels[i] for i in np.flatnonzero(dead)],
                          int(np.sum(~dead)))
    s_, vt = np.linalg.svd(Wb / norms, full_matrices=False)[1:]
    cond = float(s_[0] / s_[-1]) if s_[-1] > 0 else math.inf
    weak = np.flatnonzero(s_ < s_[0] / 100.0)
    if not weak.size:
        weak = np.array([s_.size - 1])
    score = np.sum(vt[weak] ** 2, axis=0)
    worst = np.argsort(score)[::-1]
    picked = [labels[i] for i in worst[:max(3, min(weak.size, 8))] if score[i] > 0.1]
    more = int(np.sum(score > 0.1)) - len(picked)
    if more > 0:
        picked.append(f"and {more} more")
    rank = int(np.sum(s_ > s_[0] * 1e-10))
    return Excitation(cond, picked or [labels[int(worst[0])]], rank)


# --- 4. physically consistent parameters -------------------------------------------------------

def pseudo_inertia(pi: Any) -> np.ndarray:
    """The 4x4 pseudo-inertia ``J = [[½ tr(I) 1 - I, h], [hᵀ, m]]`` of 10 parameters."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = (float(x) for x in pi)
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = (hx, hy, hz)
    J[3, 3] = m
    return J


def _pi_of_J(J: np.ndarray) -> np.ndarray:
    S = J[:3, :3]
    I = np.trace(S) * np.eye(3) - S
    return np.array([J[3, 3], J[0, 3], J[1, 3], J[2, 3], I[0, 0], I[0, 1], I[1, 1], I[0, 2],
                     I[1, 2], I[2, 2]])


def _U_of(theta: np.ndarray) -> np.ndarray:
    al, d1, d2, d3, s12, s23, s13, t1, t2, t3 = theta

    def ex(x: float) -> float:     # a trial step far out must not overflow
        return math.exp(min(max(x, -300.0), 60.0))

    U = np.array([[ex(d1), s12, s13, t1],
                  [0.0, ex(d2), s23, t2],
                  [0.0, 0.0, ex(d3), t3],
                  [0.0, 0.0, 0.0, 1.0]])
    return ex(al) * U


def from_log_cholesky(theta: Any) -> np.ndarray:
    """10 inertial parameters of the log-Cholesky vector ``(α, d1, d2, d3, s12, s23, s13,
    t1, t2, t3)``: ``J = U Uᵀ``, ``U = e^α [[e^d1, s12, s13, t1], [0, e^d2, s23, t2],
    [0, 0, e^d3, t3], [0, 0, 0, 1]]`` (Rucker and Wensing, 2022)."""
    U = _U_of(np.asarray(theta, dtype=float))
    return _pi_of_J(U @ U.T)


def log_cholesky(pi: Any) -> np.ndarray:
    """The log-Cholesky vector of a physically consistent body (``J ≻ 0``).

    Raises
    ------
    FtcParameterError
        If the pseudo-inertia is not positive definite.
    """
    J = pseudo_inertia(pi)
    # J = U Uᵀ with U upper triangular: the Cholesky factor of the reversed matrix
    P = np.eye(4)[::-1]
    try:
        L = np.linalg.cholesky(P @ J @ P)
    except np.linalg.LinAlgError:
        raise FtcParameterError("inertial", f"the body {np.round(pi, 6).tolist()} is not "
                                            "physically consistent (pseudo-inertia not "
                                            "positive definite)") from None
    U = P @ L @ P
    al = math.log(U[3, 3])
    Un = U / U[3, 3]
    return np.array([al, math.log(Un[0, 0]), math.log(Un[1, 1]), math.log(Un[2, 2]),
                     Un[0, 1], Un[1, 2], Un[0, 2], Un[0, 3], Un[1, 3], Un[2, 3]])


def _dpi_dtheta(theta: np.ndarray) -> np.ndarray:
    """Jacobian of :func:`from_log_cholesky`, shape (10, 10)."""
    U = _U_of(theta)
    e = math.exp(min(max(float(theta[0]), -300.0), 60.0))
    out = np.empty((10, 10))
    # dU/dθ_k
    dUs = [U.copy()]                            # α: U scales by e^α
    for k, (r, c) in enumerate(((0, 0), (1, 1), (2, 2))):
        d = np.zeros((4, 4))
        d[r, c] = U[r, c]
        dUs.append(d)
    for (r, c) in ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)):
        d = np.zeros((4, 4))
        d[r, c] = e
        dUs.append(d)
    for k, dU in enumerate(dUs):
        dJ = dU @ U.T + U @ dU.T
        out[:, k] = _pi_of_J(dJ)
    return out


def consistency(pi: Any) -> dict[str, Any]:
    """The physical-consistency conditions of one body, each with its margin.

    Returns
    -------
    dict
        ``mass`` (kg), ``com`` (m), ``inertia_com`` (3x3 about the centre of mass),
        ``principal`` (its eigenvalues, ascending), ``triangle`` (the smallest of
        ``I_a + I_b - I_c`` over the principal moments), and booleans ``mass_positive``,
        ``inertia_positive_definite``, ``triangle_inequality``.
    """
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = (float(x) for x in pi)
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    c = np.array([hx, hy, hz]) / m if m != 0 else np.full(3, np.nan)
    Ic = I - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c)) if m != 0 else I
    ev = np.linalg.eigvalsh(0.5 * (Ic + Ic.T)) if np.all(np.isfinite(Ic)) else np.full(3, np.nan)
    tri = float(min(ev[0] + ev[1] - ev[2], ev[0] + ev[2] - ev[1], ev[1] + ev[2] - ev[0]))
    return {"mass": m, "com": c, "inertia_com": Ic, "principal": ev, "triangle": tri,
            "mass_positive": bool(m > 0), "inertia_positive_definite": bool(ev[0] > 0),
            "triangle_inequality": bool(tri > 0)}


@dataclass(frozen=True, eq=False)
class Parameters:
    """A full parameter set of a model: inertials per body and the per-joint terms.

    Attributes
    ----------
    inertial : ndarray, shape (nb, 10)
        Per body, Pinocchio's order (about the joint origin, joint axes).
    armature, viscous_friction, coulomb_friction, torque_offset : ndarray, shape (n,)
    """

    inertial: np.ndarray
    armature: np.ndarray
    viscous_friction: np.ndarray
    coulomb_friction: np.ndarray
    torque_offset: np.ndarray

    def vector(self) -> np.ndarray:
        """The full vector in the columns' order of :func:`full_regressor`."""
        return np.concatenate([self.inertial.reshape(-1), self.armature,
                               self.viscous_friction, self.coulomb_friction,
                               self.torque_offset])

    @classmethod
    def of_vector(cls, x: Any, nb: int, n: int) -> Parameters:
        """The inverse of :meth:`vector`."""
        xv = np.asarray(x, dtype=float)
        k = 10 * nb
        return cls(xv[:k].reshape(nb, 10).copy(), xv[k:k + n].copy(),
                   xv[k + n:k + 2 * n].copy(), xv[k + 2 * n:k + 3 * n].copy(),
                   xv[k + 3 * n:k + 4 * n].copy())


def urdf_parameters(model: Any) -> Parameters:
    """The parameters of a model as built (URDF inertials, its friction, armature, offset)."""
    pm = model.pin_model
    inertial = np.array([pm.inertias[b].toDynamicParameters() for b in range(1, pm.njoints)])
    n = model.n_joints
    return Parameters(inertial, np.array(getattr(model, "armature", np.zeros(n)), float),
                      np.array(model.fv, float), np.array(model.fc, float),
                      np.array(getattr(model, "offset", np.zeros(n)), float))


def inertials_of(params: Parameters) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(mass, centre of mass, inertia about it) per body, from the parameters."""
    out = []
    for pi in params.inertial:
        info = consistency(pi)
        out.append((info["mass"], info["com"], info["inertia_com"]))
    return out


@dataclass(frozen=True, eq=False)
class FitResult:
    """What :func:`fit` found.

    Attributes
    ----------
    params : Parameters
    base : BaseParameters
    sigma : ndarray, shape (n,)
        Residual torque standard deviation per joint of the weighted fit (N·m).
    cost : float
    iterations : int
    prior_weight : float
    ols_rms : ndarray, shape (n,)
        Per-joint RMS residual of the unconstrained least squares on the base parameters
        (N·m): the floor of what any parameter set can reach on these samples.
    """

    params: Parameters
    base: BaseParameters
    sigma: np.ndarray
    cost: float
    iterations: int
    prior_weight: float
    ols_rms: np.ndarray
    messages: list[str] = field(default_factory=list)


def _prior_scales(pi0: np.ndarray) -> np.ndarray:
    """Per-parameter scale of a body's prior: its mass, mass x length, mass x length²."""
    m = max(float(pi0[0]), 1e-3)
    c = float(np.linalg.norm(pi0[1:4])) / m
    ell = max(c, 0.05)
    return np.array([m, m * ell, m * ell, m * ell] + [m * ell * ell] * 6)


def fit(W: np.ndarray, tau: np.ndarray, prior: Parameters, base: BaseParameters, *,
        prior_weight: float = 1.0, with_offset: bool = True, max_iterations: int = 200,
        rows: np.ndarray | None = None) -> FitResult:
    """Physically consistent weighted least squares with a prior toward ``prior``.

    Minimizes ``Σ_k Σ_j ((W x - τ)_kj / σ_j)² + λ Σ_i ((x_i - x0_i) / s_i)²`` over
    consistent bodies (log-Cholesky) and armature, viscous and Coulomb friction >= 0
    (softplus of free variables), by Levenberg-Marquardt (MINPACK, through
    ``scipy.optimize.least_squares``);
    ``σ_j`` is joint j's residual standard deviation of the unconstrained fit of the base
    parameters (Gautier's weighting), ``s_i`` a scale per parameter (a body's mass, mass x
    length and mass x length², length = max(|c|, 5 cm); for the joint terms the joint's
    RMS torque), ``λ = prior_weight``. The prior only decides what the log leaves open: a
    deviation of one scale costs as much as one sample one σ off.

    Parameters
    ----------
    W : ndarray, shape (M, n, p)
        The full regressor (:func:`full_regressor`).
    tau : ndarray, shape (M, n)
        Measured torques (N·m).
    prior : Parameters
        The URDF's parameters (the starting point, and the prior's centre).
    base : BaseParameters
    prior_weight : float
        λ >= 0.
    with_offset : bool
        Fit the torque offsets (else they stay at the prior's).
    rows : ndarray of bool, shape (M, n), optional
        Which joint equations take part (default all): :func:`moving_rows` leaves out a
        joint's equations while it is at rest.

    Returns
    -------
    FitResult
    """
    from scipy.optimize import least_squares

    if not (math.isfinite(prior_weight) and prior_weight >= 0):
        raise FtcParameterError("prior_weight", f"expected a number >= 0, got {prior_weight!r}")
    m, n, p = W.shape
    nb = prior.inertial.shape[0]
    use = np.ones((m, n), bool) if rows is None else np.asarray(rows, bool)
    if use.shape != (m, n):
        raise FtcInputError(f"rows: expected shape ({m}, {n}), got {use.shape}")
    if not use.any(axis=0).all():
        idle = [int(j) for j in np.flatnonzero(~use.any(axis=0))]
        raise FtcInputError(f"joints {idle} never move in the log: nothing to fit them on")
    W = W * use[:, :, None]
    y = np.asarray(tau, dtype=float) * use
    # unconstrained base-parameter fit: the per-joint residual level (weights) and the floor
    Wb = W[:, :, base.independent]
    beta, *_ = np.linalg.lstsq(Wb.reshape(-1, base.rank), y.reshape(-1), rcond=None)
    res = y - Wb @ beta
    ols_rms = np.sqrt(np.sum(res ** 2, axis=0) / np.maximum(use.sum(axis=0), 1))
    sigma = np.maximum(ols_rms, 1e-6 * max(1.0, float(np.sqrt(np.mean(y ** 2)))))
    # weighted rows reduced to p equations by one QR: ||Wx - y||² = ||R x - z||² + const
    Ww = (W / sigma[None, :, None]).reshape(-1, p)
    yw = (y / sigma[None, :]).reshape(-1)
    Qm, R = np.linalg.qr(Ww)
    z = Qm.T @ yw
    rest = float(yw @ yw - z @ z)
    x0 = prior.vector()
    scales = np.concatenate([np.concatenate([_prior_scales(pi) for pi in prior.inertial]),
                             _joint_scales(y, use)])
    sw = math.sqrt(prior_weight)
    k = 10 * nb
    free_joint = np.ones(4 * n, bool)
    if not with_offset:
        free_joint[3 * n:] = False
    # start: the same problem without the consistency constraints (linear least squares,
    # closed form), each body then moved into the consistent set (eigenvalues of its
    # pseudo-inertia clipped to 1e-4 of the largest); where it is consistent already the
    # start is the optimum. (Started from the URDF instead, a body near the set's edge has
    # log-Cholesky coordinates where the cost is flat, and the search crawls.)
    free = np.concatenate([np.ones(k, bool), free_joint])
    A = np.vstack([R[:, free], sw * np.diag(1.0 / scales[free])]) if sw > 0 else R[:, free]
    rhs = np.concatenate([z - R[:, ~free] @ x0[~free], sw * x0[free] / scales[free]]) \
        if sw > 0 else z - R[:, ~free] @ x0[~free]
    xl = x0.copy()
    xl[free] = np.linalg.lstsq(A, rhs, rcond=None)[0]
    starts = []
    for b in range(nb):
        J = pseudo_inertia(xl[10 * b:10 * b + 10])
        ev, vec = np.linalg.eigh(J)
        top = max(float(ev[-1]), 1e-9)
        ev = np.maximum(ev, 1e-4 * top)
        starts.append(log_cholesky(_pi_of_J((vec * ev) @ vec.T)))
    th0 = np.concatenate(starts)
    phi = xl[k:][free_joint]
    # armature and friction >= 0 as softplus(u) (smooth, onto (0, inf)): an unconstrained
    # problem for MINPACK's Levenberg-Marquardt, which needs no SVD per step
    pos = np.concatenate([np.ones(3 * n, bool), np.zeros(n, bool)])[free_joint]
    phi = np.where(pos, np.maximum(phi, 1e-6), phi)
    joint0 = x0[k:].copy()

    def softplus(u: np.ndarray) -> np.ndarray:
        return np.where(u > 30.0, u, np.log1p(np.exp(np.minimum(u, 30.0))))

    def unpack(u: np.ndarray) -> np.ndarray:
        x = np.empty(p)
        for b in range(nb):
            x[10 * b:10 * b + 10] = from_log_cholesky(u[10 * b:10 * b + 10])
        xj = joint0.copy()
        uj = u[k:]
        xj[free_joint] = np.where(pos, softplus(uj), uj)
        x[k:] = xj
        return x

    costs: list[float] = []

    def residual(u: np.ndarray) -> np.ndarray:
        x = unpack(u)
        r = np.concatenate([R @ x - z, sw * (x - x0) / scales])
        costs.append(float(r @ r))
        return r

    cols = np.flatnonzero(free_joint)

    def jac(u: np.ndarray) -> np.ndarray:
        dx = np.zeros((p, u.size))
        for b in range(nb):
            dx[10 * b:10 * b + 10, 10 * b:10 * b + 10] = _dpi_dtheta(u[10 * b:10 * b + 10])
        uj = u[k:]
        dx[k + cols, k + np.arange(cols.size)] = np.where(pos, 0.5 * (1.0 + np.tanh(0.5 * uj)),
                                                          1.0)
        return np.vstack([R @ dx, sw * dx / scales[:, None]])

    uphi = phi.copy()
    big = pos & (phi > 30.0)
    small = pos & ~big
    uphi[small] = np.log(np.expm1(phi[small]))       # softplus⁻¹
    u0 = np.concatenate([th0, uphi])
    sol = least_squares(residual, u0, jac=jac, method="lm", x_scale="jac",
                        max_nfev=max_iterations, xtol=1e-9, ftol=1e-9, gtol=1e-10)
    x = unpack(sol.x)
    params = Parameters.of_vector(x, nb, n)
    msgs = []
    if not sol.success:
        # the evaluation limit: say how far the cost still moved over the last fifth
        tail = costs[int(0.8 * len(costs)):]
        change = (max(tail) - min(tail)) / max(min(tail) + rest, 1e-300) if tail else 0.0
        msgs.append(f"the search stopped at its limit of {max_iterations} evaluations; the "
                    f"cost changed by {change:.1e} (relative) over the last fifth")
    return FitResult(params, base, sigma, float(2 * sol.cost + rest), int(sol.nfev),
                     float(prior_weight), ols_rms, msgs)


def moving_rows(motion: Motion) -> np.ndarray:
    """Joint equations to fit on, shape (M, n): those of a joint in motion (``q̇ ≠ 0`` after
    :class:`FilterSpec`'s ``velocity_zero``). A joint at rest holds whatever torque its
    static friction takes (within ± its breakaway torque, set by how it came to rest: on the
    UR10e logs ±9 N·m at one pose), which no term of the model knows; fitted, it would pull
    gravity and offset toward it."""
    return motion.v != 0.0


# --- 5. prediction -----------------------------------------------------------------------------

def predict(W: np.ndarray, params: Parameters) -> np.ndarray:
    """Torque of ``params`` on the samples of ``W``, shape (M, n) (N·m)."""
    return W @ params.vector()


def rms_by_joint(err: np.ndarray) -> np.ndarray:
    """RMS over samples per joint, shape (n,)."""
    return np.sqrt(np.mean(np.asarray(err) ** 2, axis=0))


def pooled_rms(err: np.ndarray) -> float:
    """RMS over samples and joints."""
    return float(np.sqrt(np.mean(np.asarray(err) ** 2)))


# --- 6. the filter chosen by validation on the log itself ---------------------------------------

@dataclass(frozen=True, eq=False)
class CutoffChoice:
    """The cutoff (and the fit rate) chosen by blocked cross-validation on the log.

    Attributes
    ----------
    cutoff_hz : float
        The chosen cutoff (Hz): the candidate of lowest :attr:`score`.
    fit_rate_hz : float
        The rate of the samples the fit then sees (Hz): 5 x the cutoff, at most the grid's.
    candidates : ndarray, shape (C,)
        The cutoffs tried (Hz), ascending.
    score : ndarray, shape (C,)
        Per candidate, the pooled RMS (N·m) of the held-out prediction error: each of
        ``folds`` time blocks predicted by the parameters fitted at that cutoff on the rest
        of the log, from the motion filtered at :attr:`prediction_cutoff_hz`, against the
        measured torque unfiltered (the same target for every candidate).
    score_by_joint : ndarray, shape (C, n)
        The same per joint.
    score_own : ndarray, shape (C,)
        The same, each candidate predicting from the motion filtered at its own cutoff.
    prediction_cutoff_hz : float
        The candidate of lowest :attr:`score_own`: the filter that predicts best.
    folds : int
    scored : int
        Held-out instants scored (the same for every candidate).
    rate_hz : float
        The uniform grid's rate (Hz).
    """

    cutoff_hz: float
    fit_rate_hz: float
    candidates: np.ndarray
    score: np.ndarray
    score_by_joint: np.ndarray
    score_own: np.ndarray
    prediction_cutoff_hz: float
    folds: int
    scored: int
    rate_hz: float

    def describe(self) -> str:
        """One line for reports."""
        k = int(np.argmin(self.score))
        return (f"cutoff {self.cutoff_hz:g} Hz chosen by {self.folds}-fold blocked "
                f"validation on the log over {self.candidates.size} cutoffs "
                f"{self.candidates[0]:g}-{self.candidates[-1]:g} Hz (held-out torque RMS "
                f"{self.score[k]:.4g} N·m, predicted from the motion filtered at "
                f"{self.prediction_cutoff_hz:g} Hz; fit rate {self.fit_rate_hz:g} Hz)")


def cutoff_candidates(rate: float, longest_s: float, *, step: float = 2 ** 0.5
                      ) -> np.ndarray:
    """The cutoffs :func:`choose_cutoff` tries first (Hz): a geometric grid of ratio
    ``step`` (2 significant digits) from max(0.5 Hz, 15 / the longest piece's duration:
    the filter's transient, 3 / cutoff at each end, takes at most 40 % of it) to 0.25 x
    the sample rate."""
    lo = max(0.5, 15.0 / max(longest_s, 1e-9))
    hi = 0.25 * rate
    if not lo < hi:
        raise FtcInputError(f"the longest piece of the log lasts {longest_s:.3g} s at "
                            f"{rate:.4g} Hz: too short to choose a filter (a cutoff needs "
                            f"15 / duration = {lo:.3g} Hz < 0.25 x the rate = {hi:.3g} Hz)")
    k = int(math.floor(math.log(hi / lo) / math.log(step))) + 1
    out = sorted({float(f"{lo * step ** i:.2g}") for i in range(k)})
    return np.array([c for c in out if lo * 0.999 <= c <= hi])


def _joint_scales(y: np.ndarray, use: np.ndarray) -> np.ndarray:
    """The prior's scale of the 4 n joint terms: each joint's RMS torque (N·m)."""
    return np.tile(np.sqrt(np.sum(y ** 2, axis=0) / np.maximum(use.sum(axis=0), 1)) + 1e-3, 4)


def choose_cutoff(model: Any, base: BaseParameters, prior: Parameters, t: Any, q: Any,
                  tau: Any, v: Any = None, reset: Any = None, spec: FilterSpec | None = None,
                  *, candidates: Any = None, folds: int = 5, prior_weight: float = 100.0,
                  with_offset: bool = True, samples: int = 3000,
                  progress: Any = None) -> CutoffChoice:
    """The low-pass cutoff whose fit predicts the log's own torques best, by blocked
    validation.

    For each candidate cutoff the log is filtered as :func:`prepare_motion` does, and the
    held-out instants (the same for every candidate: inside the lowest candidate's edge
    transient) are cut into ``folds`` contiguous time blocks. Each block is predicted with
    the parameters fitted on the rest of the log (less a guard of 1 / cutoff on each side of
    the block, so that the filter carries none of the block's torque into the fit), and
    compared with the **measured torque, unfiltered**: the target is the same for every
    candidate, and its noise, independent of the motion, adds the same constant to every
    score. The prediction takes the model's own sgn(q̇) (a step at each reversal, as in the
    unfiltered torque).

    Two curves come of it:

    1. ``score_own``: each candidate predicts from the motion filtered at its own cutoff.
       Too low a cutoff loses the motion's band, too high a one lets the noise of the
       differenced positions into q̈. Its best is the filter that predicts best.
    2. ``score``: every candidate's fitted parameters predict from the motion filtered at
       that best filter (1.), at every held-out instant: the difference between candidates
       is then only their parameters. The cutoff of the lowest ``score`` is chosen.

    The candidates are :func:`cutoff_candidates` (ratio √2; upwards, they stop after two in
    a row above the best whose own-filter score is more than twice the best one's: there
    the noise only grows), then the two midpoints (ratio 2^¼) around the best; the fit then
    sees 5 x the chosen cutoff as its rate (the band the filter kept, with margin). The fits of the folds are :func:`fit`'s weighted least
    squares with its prior toward ``prior``, without the consistency constraints (its
    closed-form start, by normal equations: one Gram matrix per candidate and fold).

    Parameters
    ----------
    model : UrdfModel
    base : BaseParameters
    prior : Parameters
    t, q, tau, v, reset
        As :func:`prepare_motion`.
    spec : FilterSpec, optional
        Its order, grid rate and ``velocity_zero`` are used; its cutoff is ignored.
    candidates : array_like, optional
        Cutoffs to try instead (Hz), no refinement.
    folds : int
        Time blocks (>= 2).
    prior_weight : float
        λ of :func:`fit`.
    with_offset : bool
    samples : int
        At most this many training instants (and half as many held-out ones for the first
        curve) per candidate: the decimation is coarser where 5 x the cutoff would give more.
    progress : callable, optional
        Called with the fraction done.

    Returns
    -------
    CutoffChoice

    Raises
    ------
    FtcInputError
        A log too short to choose (no candidate leaves held-out instants in every block).
    """
    if not (isinstance(folds, int) and folds >= 2):
        raise FtcParameterError("folds", f"expected an integer >= 2, got {folds!r}")
    spec = FilterSpec() if spec is None else spec
    pcs = _pieces(t, q, tau, v, reset, spec.rate_hz)
    rate = pcs.rate
    refine = candidates is None
    cands = (cutoff_candidates(rate, max(pcs.span, default=0.0)) if refine
             else np.sort(np.asarray(candidates, dtype=float).reshape(-1)))
    for c in cands:
        _check_cutoff(float(c), rate)
    val = _Validation(model, base, prior, pcs, spec, float(cands[0]), folds, prior_weight,
                      with_offset, samples)
    own, fits = val.own, val.fits
    steps = len(cands) + (3 if refine else 1)
    rising = 0
    for i, c in enumerate(cands):
        val.evaluate(float(c))
        if progress is not None:
            progress((i + 1) / steps)
        # above the band the noise only grows: stop after two candidates at twice the best
        own_rms = {k: float(np.sqrt(np.mean(r ** 2))) for k, r in own.items()}
        rising = rising + 1 if own_rms[float(c)] > 2.0 * min(own_rms.values()) and \
            float(c) > min(own_rms, key=lambda k: own_rms[k]) else 0
        if refine and rising >= 2:
            break
    pooled = {c: float(np.sqrt(np.mean(r ** 2))) for c, r in own.items()}
    c_pred = min(pooled, key=lambda c: pooled[c])
    Wp = val.stack(val.filtered(c_pred), val.fine_idx, True)[0]
    common: dict[float, np.ndarray] = {
        c: val.held_out_rms(Wp, val.tau_fine, val.fine_block, xs) for c, xs in fits.items()}
    if progress is not None:
        progress((len(cands) + 1) / steps)
    if refine:
        keys = sorted(common)
        sc = [float(np.sqrt(np.mean(common[c] ** 2))) for c in keys]
        b = int(np.argmin(sc))
        for j in (b - 1, b + 1):
            if 0 <= j < len(keys):
                mid = float(f"{math.sqrt(keys[b] * keys[j]):.2g}")
                if mid not in fits:
                    val.evaluate(mid)
                    common[mid] = val.held_out_rms(Wp, val.tau_fine, val.fine_block, fits[mid])
        if progress is not None:
            progress(1.0)
    keys = sorted(common)
    by_joint = np.array([common[c] for c in keys])
    score = np.sqrt(np.mean(by_joint ** 2, axis=1))
    score_own = np.array([np.sqrt(np.mean(own[c] ** 2)) for c in keys])
    best = float(keys[int(np.argmin(score))])
    return CutoffChoice(best, float(min(rate, 5.0 * best)), np.array(keys), score, by_joint,
                        score_own, float(c_pred), folds, int(val.mf), float(rate))


class _Validation:
    """The blocked validation of :func:`choose_cutoff`: the held-out instants and blocks
    (common to every candidate), the training instants and the fold fits per candidate."""

    def __init__(self, model: Any, base: BaseParameters, prior: Parameters, pcs: Any,
                 spec: FilterSpec, lowest: float, folds: int, prior_weight: float,
                 with_offset: bool, samples: int) -> None:
        self.model, self.base, self.pcs, self.spec = model, base, pcs, spec
        self.folds, self.prior_weight, self.samples = folds, prior_weight, samples
        rate, n = pcs.rate, pcs.n
        self.rate, self.n = rate, n
        # the held-out instants: inside the widest transient (the lowest cutoff's)
        e_max = _edge(lowest, rate)
        lens = [tu.size for tu in pcs.tu]
        self.lens = lens
        inner = sum(m - 2 * e_max for m in lens if m > 2 * e_max + 8)
        if inner < 4 * folds:
            raise FtcInputError(f"the log's pieces are too short to validate a cutoff of "
                                f"{lowest:g} Hz ({2 * e_max / rate:.3g} s of transient each)")
        self.offset = np.cumsum([0] + lens[:-1])       # each piece's place in the joined log
        self.fine_idx = [np.arange(e_max, m - e_max) if m > 2 * e_max + 8 else np.arange(0)
                         for m in lens]
        fine_pos = np.concatenate([self.offset[r] + i for r, i in enumerate(self.fine_idx)])
        mf = self.mf = fine_pos.size
        self.fine_block = np.minimum((np.arange(mf) * folds) // mf, folds - 1)
        self.spans = [(fine_pos[self.fine_block == k].min(), fine_pos[self.fine_block == k].max())
                      for k in range(folds)]
        stride = max(1, int(math.ceil(mf / (0.5 * samples))))
        self.coarse = np.zeros(mf, bool)
        self.coarse[::stride] = True
        self.tau_fine = np.concatenate([pcs.tau[r][i] for r, i in enumerate(self.fine_idx)])
        k10 = 10 * prior.inertial.shape[0]
        self.x0 = prior.vector()
        self.p = self.x0.size
        self.free = np.ones(self.p, bool)
        if not with_offset:
            self.free[k10 + 3 * n:] = False
        self.inertial_scales = np.concatenate([_prior_scales(pi) for pi in prior.inertial])
        self.empty = np.zeros((0, n))
        self.coarse_sel = [i[self.coarse[o:o + i.size]] for i, o in
                           zip(self.fine_idx, np.cumsum([0] + [i.size
                                                            for i in self.fine_idx[:-1]]))]
        self.fits: dict[float, np.ndarray] = {}
        self.own: dict[float, np.ndarray] = {}

    def filtered(self, c: float) -> list[tuple[np.ndarray, ...]]:
        """Every piece filtered at ``c``; those too short for its transient left empty."""
        from scipy.signal import butter
        sos = butter(self.spec.order, c / (0.5 * self.rate), output="sos")
        edge = _edge(c, self.rate)
        return [_filter_piece(self.pcs, r, sos, self.spec.velocity_zero) if m > 2 * edge + 8
                else (self.empty,) * 5 for r, m in enumerate(self.lens)]

    def stack(self, filt: list[tuple[np.ndarray, ...]], sel: list[np.ndarray], held_out: bool
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.n
        qq, vv_, aa, tt, sg = (np.concatenate([filt[r][f][i] for r, i in enumerate(sel)])
                               .reshape(-1, n) for f in range(5))
        vv_ = np.where(np.abs(vv_) < self.spec.velocity_zero, 0.0, vv_)
        # the fit compares the filtered sign with the filtered torque; the prediction of the
        # unfiltered torque takes the model's own sgn(q̇), a step at each reversal
        W = np.concatenate([regressor(self.model, qq, vv_, aa),
                            joint_columns(vv_, aa, None if held_out else sg)], axis=2)
        return W, tt, vv_

    def fold_fits(self, c: float, filt: list[tuple[np.ndarray, ...]]) -> np.ndarray:
        """The parameters fitted without each block, shape (folds, p)."""
        rate, lens, p = self.rate, self.lens, self.p
        edge = _edge(c, rate)
        keep = max(1, int(round(rate / min(rate, 5.0 * c))))
        tr_idx = [np.arange(edge, m - edge, keep) if m > 2 * edge + 8 else np.arange(0)
                  for m in lens]
        total = sum(i.size for i in tr_idx)
        if total > self.samples:
            thin = int(math.ceil(total / self.samples))
            tr_idx = [i[::thin] for i in tr_idx]
        pos_t = np.concatenate([self.offset[r] + i for r, i in enumerate(tr_idx)])
        Wt, yt, vt = self.stack(filt, tr_idx, False)
        use = vt != 0.0
        Wt = Wt * use[:, :, None]
        yt = yt * use
        Wb = Wt[:, :, self.base.independent].reshape(-1, self.base.rank)
        beta, *_ = np.linalg.lstsq(Wb, yt.reshape(-1), rcond=None)
        res = yt - (Wb @ beta).reshape(yt.shape)
        sig = np.sqrt(np.sum(res ** 2, axis=0) / np.maximum(use.sum(axis=0), 1))
        sig = np.maximum(sig, 1e-6 * max(1.0, float(np.sqrt(np.mean(yt ** 2)))))
        Ww = Wt / sig[None, :, None]
        yw = yt / sig[None, :]
        scales = np.concatenate([self.inertial_scales, _joint_scales(yt, use)])
        D = self.prior_weight / scales ** 2

        def gram(i0: int, i1: int) -> tuple[np.ndarray, np.ndarray]:
            A = Ww[i0:i1].reshape(-1, p)
            return A.T @ A, A.T @ yw[i0:i1].reshape(-1)

        G_all, b_all = gram(0, pos_t.size)
        g = int(math.ceil(rate / c))
        x0, free = self.x0, self.free
        xs = np.empty((self.folds, p))
        for k in range(self.folds):
            # pos_t ascends: the block and its guards are one slice of the training rows
            Gk, bk = gram(int(np.searchsorted(pos_t, self.spans[k][0] - g)),
                          int(np.searchsorted(pos_t, self.spans[k][1] + g, side="right")))
            G = G_all - Gk + np.diag(D)
            b = b_all - bk + D * x0
            x = x0.copy()
            rhs = b[free] - G[np.ix_(free, ~free)] @ x0[~free]
            try:
                x[free] = np.linalg.solve(G[np.ix_(free, free)], rhs)
            except np.linalg.LinAlgError:        # no prior: the null space is left open
                x[free] = np.linalg.lstsq(G[np.ix_(free, free)], rhs, rcond=None)[0]
            xs[k] = x
        return xs

    def held_out_rms(self, W: np.ndarray, target: np.ndarray, block: np.ndarray,
                     xs: np.ndarray) -> np.ndarray:
        err = np.empty_like(target)
        for k in range(self.folds):
            sel = block == k
            err[sel] = target[sel] - W[sel] @ xs[k]
        return np.sqrt(np.mean(err ** 2, axis=0))

    def evaluate(self, c: float) -> None:
        """The fold fits at ``c`` and their held-out error with the motion filtered at ``c``."""
        filt = self.filtered(c)
        xs = self.fold_fits(c, filt)
        Ws = self.stack(filt, self.coarse_sel, True)[0]
        self.fits[c] = xs
        self.own[c] = self.held_out_rms(Ws, self.tau_fine[self.coarse],
                                        self.fine_block[self.coarse], xs)

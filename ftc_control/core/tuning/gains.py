"""Gains from the paper's conditions for stated bounds, stable in discrete time (``ftc tune``).

The bounds (:class:`Bounds`) are what the designer knows about the plant the nominal model
``M0, h0`` stands for:

* the **inertia ratio** ``[γ_min, γ_max]``: every eigenvalue of ``M(q)^-1 M0(q)`` lies in it
  (``γ_min M <= M0 <= γ_max M``); basis-free, for any number of joints;
* the **torque error** ``T`` per joint (N·m): external disturbance plus the error of the bias
  model, ``|h0 - h + τ_d| <= T``;
* the **rate** and the **delay** (whole periods between a sample and the torque it answers).

From them (docs/implicit.md has the derivations):

``d`` (Remark 4) and ``f+`` (Remark 6)
    While the arm tracks, the lumped uncertainty in the controller's units,
    ``w = M0^-1 ρ = (I - M0^-1 M) q̈_d + M0^-1 (h0 - h + τ_d)`` (41), is also the observer's
    model error ``F̃`` of (46). With ``S = M0^-1/2 M M0^-1/2`` (eigenvalues in
    ``[1/γ_max, 1/γ_min]``), per joint ``|w_i| <= sqrt((M0^-1)_ii) c sqrt(q̈_dᵀ M0 q̈_d) +
    Σ_j |(M0^-1)_ij| T_j`` with ``c = max(|1 - 1/γ_min|, |1 - 1/γ_max|)``, the sharp bound
    over that set; its supremum along the reference is ``d`` (one part from the inertia
    ratio, one from the torque error: both are printed).
``γ̂`` (``implicit.inertia_ratio``)
    Inside the implicit law's set the feedback is the dead-beat ``U - q̈_d = -z / (γ̂ h)``:
    the plant's velocity error then moves by ``ρ = γ/γ̂`` of the plan per period for an
    eigenvalue ``γ`` of ``M^-1 M0``. :func:`velocity_loop_radius` is the spectral radius of
    that sampled loop (with the delay, and the half-period lag of a velocity taken from
    positions); ``γ̂ = γ_max / ρ*`` with ``ρ*`` the largest ρ whose radius stays below
    ``radius_max`` for every delay up to the bound.
``β`` (``implicit.disturbance_filter``)
    ``β = 0.2 ρ_min``: the integral action of the disturbance estimate stays a fifth as fast
    as the slowest direction of the loop; checked (and halved until it holds) on the same
    sampled loop with the estimate.
``K1``
    On the sliding surface the error obeys ``ė = -K1 Sig(e)^α``, a loop of gain
    ``g = K1 α |e|^(α-1)`` (stepped implicitly: ``g/(1 + h g)``) nested in the velocity
    loop, whose slowest direction has the rate ``ω = ρ_min / h``; ``g/(1 + h g) <= ω/(4ζ²)``
    keeps the pair damped by at least ζ at the design accuracy ``e*``.
``K3 = κ d``, ``K2 = K3``
    Remark 4 (``k3 > d``) with the margin κ; inside the set the law does not depend on K2,
    outside ``K2 = K3`` makes the ``Sig`` and the switching terms equal at 1 rad/s. Law
    (17) has no K3: ``K2 = max(κ d, the file's K2)`` (with an exact model ``d = 0``).
Check in simulation (:func:`check_in_simulation`)
    The tuned file and the file as given, run offline with and without the delay bound:
    the tuned one must track no worse; ``β`` is backed off until it does.
Observer (43)
    Remark 6 with ``f+`` plus the model error a delay of ``D`` periods adds: the observer's
    model input is the newest command, the plant's acceleration answers one ``D`` periods
    older, which differs by at most ``2 D K3`` (the law's command moves by at most ``2 K3``
    per period inside its set) and acts up to ``γ_max`` times more strongly:
    ``L3 = κ (f+ + 2 D (1 + γ_max) K3)``, and L1 from (44).
Observer (27)
    (27) has no set-valued term: a persistent model error leaves ``p̃1 = (F̃/L2)^(1/β2)`` and
    a velocity error ``L1 p̃1^β1``. The file's gains are scaled along the observer's dilation
    (``L_j ∝ s^(1-β_j)``, which keeps their ratio) until ``L2 > κ f+'`` and that error is
    below half of ``ε_v``.

No rclpy here; :func:`tune` returns a :class:`Design` (gains and :class:`Condition` s), and
:func:`tuned_document` a params-file document with them.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ftc_control.core.dynamics.model import RobotModel
from ftc_control.core.control.bounds import model_error_bound
from ftc_control.core.control.reference import SineReference
from ftc_control.core.simulation.scenario import ScenarioFile, build_node_objects
from ftc_control.errors import FtcParameterError

#: Remark 6's λ in (0, 1) used for L1 of (44).
REMARK6_LAMBDA = 0.5


@dataclass(frozen=True)
class Bounds:
    """What is known about the plant, for :func:`tune`.

    Parameters
    ----------
    torque : ndarray, shape (n,)
        Bound on the torque error ``|h0 - h + τ_d|`` per joint (N·m), >= 0.
    inertia_ratio : (float, float)
        ``0 < γ_min <= γ_max``: bounds on the eigenvalues of ``M(q)^-1 M0(q)``.
    rate_hz : float
        Control rate (Hz), > 0.
    delay : int
        Periods between a sample and the torque that answers it, >= 0.
    sources : dict
        Where each bound came from, for the printout.
    nominal_armature : ndarray, shape (n,), optional
        The rotor inertia the nominal model must carry for ``inertia_ratio`` to hold (a
        bound stated as a rotor inertia range; written into the tuned file).
    """

    torque: np.ndarray
    inertia_ratio: tuple[float, float]
    rate_hz: float
    delay: int
    sources: dict[str, str] = field(default_factory=dict)
    nominal_armature: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.torque, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)) or np.any(t < 0):
            raise FtcParameterError("torque bound", f"expected finite values >= 0 per joint (N·m), "
                                                    f"got {np.asarray(self.torque).tolist()!r}")
        lo, hi = (float(x) for x in self.inertia_ratio)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise FtcParameterError("inertia ratio", f"expected 0 < low <= high, got "
                                                     f"{self.inertia_ratio!r}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise FtcParameterError("rate", f"expected a rate > 0 Hz, got {self.rate_hz!r}")
        if not (isinstance(self.delay, (int, np.integer)) and 0 <= self.delay <= 20):
            raise FtcParameterError("delay", f"expected a whole number of periods in [0, 20], "
                                              f"got {self.delay!r}")
        object.__setattr__(self, "torque", t)
        object.__setattr__(self, "inertia_ratio", (lo, hi))


@dataclass(frozen=True)
class Options:
    """Design choices of :func:`tune` (defaults as in docs/implicit.md).

    Attributes
    ----------
    k3_margin : float
        κ of ``K3 = κ d`` (> 1: Remark 4 with margin).
    observer_margin : float
        κ of the observer's top gain over its bound (> 1).
    radius_max : float
        Largest spectral radius allowed for the sampled velocity loop at ``ρ_max``, in (0, 1).
    damping : float
        ζ of the rule for K1, in (0, 1).
    accuracy : float
        Design accuracy ``e*`` (rad) down to which the K1 rule holds, > 0.
    velocity_accuracy : float
        ``ε_v`` of observer (27) as a share of the reference's RMS velocity, > 0.
    """

    k3_margin: float = 2.0
    observer_margin: float = 2.0
    radius_max: float = 0.95
    damping: float = 0.15
    accuracy: float = 1e-3
    velocity_accuracy: float = 0.01

    def __post_init__(self) -> None:
        for name, value, lo, hi in (("k3_margin", self.k3_margin, 1.0, math.inf),
                                    ("observer_margin", self.observer_margin, 1.0, math.inf),
                                    ("radius_max", self.radius_max, 0.0, 1.0),
                                    ("damping", self.damping, 0.0, 1.0),
                                    ("accuracy", self.accuracy, 0.0, math.inf),
                                    ("velocity_accuracy", self.velocity_accuracy, 0.0, math.inf)):
            if not (math.isfinite(float(value)) and lo < float(value) < hi):
                raise FtcParameterError(name, f"expected a value in ({lo:g}, {hi:g}), got {value!r}")


@dataclass(frozen=True)
class Condition:
    """One condition of the design, as printed: ``lhs > rhs`` per joint (or a scalar)."""

    name: str
    text: str
    lhs: np.ndarray
    rhs: np.ndarray
    strict: bool = True

    @property
    def holds(self) -> bool:
        """Does the condition hold on every joint?"""
        return bool(np.all(self.lhs > self.rhs) if self.strict else np.all(self.lhs >= self.rhs))

    @property
    def margin(self) -> np.ndarray:
        """``lhs / rhs - 1`` per entry (inf where rhs is 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.rhs > 0, self.lhs / self.rhs - 1.0, np.inf)


@dataclass
class Design:
    """The result of :func:`tune`: parameter values per node and the conditions checked."""

    controller: dict[str, Any]
    observer: dict[str, Any]
    conditions: list[Condition]
    notes: list[str]
    derived: dict[str, Any]

    @property
    def ok(self) -> bool:
        """Do all conditions hold?"""
        return all(c.holds for c in self.conditions)


# --------------------------------------------------------------------------- bounds

def _sample_box(lo: np.ndarray, hi: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = lo + (hi - lo) * rng.random((count, lo.shape[0]))
    corners = np.array([[lo[i] if (k >> i) & 1 else hi[i] for i in range(lo.shape[0])]
                        for k in range(min(2 ** lo.shape[0], 128))])
    return np.vstack([pts, corners, 0.5 * (lo + hi)[None, :]])


def ratio_range(plant: RobotModel, nominal: RobotModel, q_points: np.ndarray
                ) -> tuple[float, float]:
    """Extreme eigenvalues of ``M(q)^-1 M0(q)`` over the given positions.

    Parameters
    ----------
    plant, nominal : RobotModel
        ``M`` and ``M0``.
    q_points : ndarray, shape (N, n)
        Positions (rad).

    Returns
    -------
    (float, float): the smallest and the largest eigenvalue met.
    """
    lo, hi = math.inf, 0.0
    for q in q_points:
        ev = np.linalg.eigvals(np.linalg.solve(plant.mass(q), nominal.mass(q))).real
        lo, hi = min(lo, float(ev.min())), max(hi, float(ev.max()))
    return lo, hi


def _reference_samples(ref: SineReference, count: int = 400) -> list[tuple[np.ndarray, ...]]:
    period = 1.0 / ref.frequency if ref.frequency > 0 else 1.0
    return [ref(t) for t in np.linspace(0.0, period, count, endpoint=False)]


def workspace_box(sc: ScenarioFile, margin: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Positions the run may visit (rad): the reference's range and the initial position,
    widened by the initial tracking error and ``margin``.

    The initial error decays while the reference sweeps its range, so the transient can
    carry it to either end of the range: the box is widened by it on both sides.
    """
    pc = sc.params["ftc_controller"]
    amp = np.abs(np.asarray(pc["reference.amplitude"], float))
    off = np.asarray(pc["reference.offset"], float)
    q0 = np.asarray(sc.params["plant_simulator"]["initial_position"], float)
    qd0 = off + np.asarray(pc["reference.amplitude"], float) * np.sin(
        np.asarray(pc["reference.phase"], float))
    widen = margin + np.abs(q0 - qd0)
    return np.minimum(off - amp, q0) - widen, np.maximum(off + amp, q0) + widen


def _with(p: Mapping[str, Any], **values: Any) -> dict[str, Any]:
    out = dict(p)
    out.update({k.replace("__", "."): v for k, v in values.items()})
    return out


def joint_inertia(model: RobotModel, q_points: np.ndarray) -> np.ndarray:
    """Per joint, the median over ``q_points`` of the diagonal of M(q) (kg·m²): the inertia
    a joint's drive sees of the links it moves."""
    return np.median(np.array([np.diag(model.mass(q)) for q in q_points]), axis=0)


def centred_armature(link_inertia: np.ndarray, low: np.ndarray, high: np.ndarray
                     ) -> np.ndarray:
    """The rotor inertia a nominal model should carry for a plant whose rotor inertia is
    anywhere in ``[low, high]``: per joint the geometric centre ``sqrt((D + low)(D + high)) - D``
    (D the link inertia the joint moves), so that the plant's joint inertia is at most the
    same factor heavier or lighter than the model's either way, and the inertia ratio range
    ``[γ_min, γ_max]`` of M^-1 M0 is as narrow (``γ_min γ_max ≈ 1``) as it can be.

    Parameters
    ----------
    link_inertia : ndarray, shape (n,)
        D (kg·m²), e.g. :func:`joint_inertia` of the model without rotors.
    low, high : ndarray, shape (n,)
        The plant's rotor inertia range (kg·m²), 0 <= low <= high.
    """
    d = np.asarray(link_inertia, float)
    return np.sqrt((d + low) * (d + high)) - d


def armature_ratio_range(sc: ScenarioFile, low: np.ndarray, high: np.ndarray,
                         nominal_armature: np.ndarray, q_points: np.ndarray
                         ) -> tuple[float, float]:
    """Extreme eigenvalues of M^-1 M0 over ``q_points`` for every plant rotor inertia in
    ``[low, high]``, the nominal model carrying ``nominal_armature``.

    M(q) grows with the plant's rotor inertia (in the order of symmetric matrices), so the
    eigenvalues of M^-1 M0 fall as it grows: the extremes are at ``low`` (γ_max) and ``high``
    (γ_min), the plant's other model errors (payload, friction) included.
    """
    pp, pc = sc.params["plant_simulator"], sc.params["ftc_controller"]
    nominal = build_node_objects("ftc_controller", _with(
        pc, nominal_model__armature=[float(x) for x in nominal_armature]))["nominal"]
    lo_plant = build_node_objects("plant_simulator", _with(
        pp, model__armature=[float(x) for x in low]))["plant"]
    hi_plant = build_node_objects("plant_simulator", _with(
        pp, model__armature=[float(x) for x in high]))["plant"]
    return ratio_range(hi_plant, nominal, q_points)[0], ratio_range(lo_plant, nominal, q_points)[1]


def bounds_from_scenario(sc: ScenarioFile, *, torque: Sequence[float] | None = None,
                         inertia_ratio: tuple[float, float] | None = None,
                         rate_hz: float | None = None, delay: int = 1,
                         armature: tuple[Sequence[float], Sequence[float]] | None = None,
                         nominal_armature: Sequence[float] | None = None) -> Bounds:
    """Bounds for :func:`tune`: the given ones, the rest from the scenario's plant section.

    The scenario states the plant the nominal model stands for (Section 5: actual and
    estimated parameters), so the defaults are its inertia ratio over the positions the
    run visits (:func:`workspace_box`) and its torque error along the reference (the
    disturbance amplitude plus ``|h - h0|`` at ``(q_d, q̇_d)``). Explicit values replace them.

    ``armature = (low, high)`` states that the plant's rotor inertia (per joint, kg·m²) is
    unknown inside that range: the inertia ratio bound then covers the whole range
    (:func:`armature_ratio_range`), with the nominal model carrying ``nominal_armature``
    (default: :func:`centred_armature`), which the returned bounds hold in
    ``Bounds.nominal_armature`` for the tuned file.
    """
    pc = sc.params["ftc_controller"]
    pp = sc.params["plant_simulator"]
    chosen_armature: np.ndarray | None = None
    if armature is not None:
        n = len(pc["joints"])
        low, high = (np.broadcast_to(np.asarray(a, float), (n,)).copy() for a in armature)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low >= 0)
                and np.all(high >= low)):
            raise FtcParameterError("armature bound", f"expected 0 <= low <= high per joint "
                                                      f"(kg·m²), got {low.tolist()} .. "
                                                      f"{high.tolist()}")
        lo_q, hi_q = workspace_box(sc)
        pts_a = _sample_box(lo_q, hi_q, 200)
        bare = build_node_objects("ftc_controller", _with(
            pc, nominal_model__armature=[0.0] * n))["nominal"]
        if nominal_armature is None:
            chosen_armature = centred_armature(joint_inertia(bare, pts_a), low, high)
        else:
            chosen_armature = np.broadcast_to(np.asarray(nominal_armature, float), (n,)).copy()
        pc = _with(pc, nominal_model__armature=[float(x) for x in chosen_armature])
        if inertia_ratio is None:
            inertia_ratio = armature_ratio_range(sc, low, high, chosen_armature, pts_a)
    nominal = build_node_objects("ftc_controller", pc)["nominal"]
    plant = build_node_objects("plant_simulator", pp)["plant"]
    ref: SineReference = build_node_objects("ftc_controller", pc)["reference"]
    sources: dict[str, str] = {}
    n = len(pc["joints"])
    if armature is not None and chosen_armature is not None:
        low, high = (np.broadcast_to(np.asarray(a, float), (n,)) for a in armature)
        sources["inertia_ratio"] = (
            f"eigenvalues of M^-1 M0 for plant rotor inertias {_fmt(low)} .. {_fmt(high)} "
            f"kg·m² against a nominal rotor inertia of {_fmt(chosen_armature)} kg·m² "
            f"({'given' if nominal_armature is not None else 'the geometric centre per joint'})"
            if inertia_ratio is not None else "given")
    elif inertia_ratio is None:
        lo, hi = workspace_box(sc)
        pts = np.vstack([_sample_box(lo, hi, 600), np.array([s[0] for s in _reference_samples(ref)])])
        inertia_ratio = ratio_range(plant, nominal, pts)
        sources["inertia_ratio"] = (f"eigenvalues of M^-1 M0 of the scenario's plant and nominal "
                                    f"models over q in [{', '.join(f'{a:.2f}' for a in lo)}] .. "
                                    f"[{', '.join(f'{b:.2f}' for b in hi)}] rad")
    else:
        sources["inertia_ratio"] = "given"
    if torque is None:
        amp = np.abs(np.asarray(pp["disturbance.amplitude"], float))
        err = np.zeros(n)
        for qd, vd, _ad in _reference_samples(ref):
            err = np.maximum(err, np.abs(plant.bias(qd, vd) - nominal.bias(qd, vd)))
        torque = amp + err
        sources["torque"] = ("the scenario's disturbance amplitude plus |h - h0| of its plant and "
                             "nominal models along the reference")
    else:
        sources["torque"] = "given"
    if rate_hz is None:
        rate_hz = float(pc["rate_hz"])
        sources["rate"] = "the scenario's rate_hz"
    else:
        sources["rate"] = "given"
    sources["delay"] = "given" if delay != 1 else "default: one period (a realtime graph answers within one)"
    tq = np.asarray(torque, dtype=float)
    if tq.size == 1:
        tq = np.full(n, float(tq.reshape(-1)[0]))
    if tq.shape != (n,):
        raise FtcParameterError("torque bound", f"expected one value per joint ({n}), got "
                                                f"{tq.size}: {tq.tolist()!r}")
    return Bounds(tq, tuple(inertia_ratio), float(rate_hz), int(delay), sources,  # type: ignore[arg-type]
                  nominal_armature=chosen_armature)


def _fmt(x: Any) -> str:
    arr = np.atleast_1d(np.asarray(x, float))
    if arr.size and np.all(arr == arr[0]):
        return f"{arr[0]:.4g}"
    return "[" + ", ".join(f"{v:.4g}" for v in arr) + "]"


def uncertainty_bound(nominal: RobotModel, ref: SineReference, bounds: Bounds
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``d`` of Remark 4 (= ``f+`` of Remark 6 while tracking), split into its two parts.

    Returns
    -------
    inertia_part, torque_part : ndarray, shape (n,)
        Suprema along the reference of ``sqrt((M0^-1)_ii) c sqrt(q̈_dᵀ M0 q̈_d)`` and of
        ``Σ_j |(M0^-1)_ij| T_j`` (rad/s²); ``d`` is at most their sum.
    total : ndarray, shape (n,)
        The supremum of the sum (rad/s²).
    """
    lo, hi = bounds.inertia_ratio
    c = max(abs(1.0 - 1.0 / lo), abs(1.0 - 1.0 / hi))
    n = ref.n_joints
    ip = np.zeros(n)
    tp = np.zeros(n)
    tot = np.zeros(n)
    for qd, _vd, ad in _reference_samples(ref):
        m0 = nominal.mass(qd)
        inv = np.linalg.inv(m0)
        a = np.sqrt(np.clip(np.diag(inv), 0, None)) * c * math.sqrt(max(float(ad @ m0 @ ad), 0.0))
        b = np.abs(inv) @ bounds.torque
        ip, tp, tot = np.maximum(ip, a), np.maximum(tp, b), np.maximum(tot, a + b)
    return np.vstack([ip, tp]), tot


# --------------------------------------------------------------------------- sampled loop

def loop_matrix(rho: float, delay: int, *, half_step: bool = True, beta: float = 0.0
                ) -> np.ndarray:
    """The implicit law's loop inside its set, for one eigen-direction, as a linear map.

    The velocity error ``x`` moves by ``ρ y_{k-D}`` per period, where ``y_k = -(x̂_k +
    dh_k)`` is the plan (``γ̂ h`` times the dead-beat feedback), ``x̂`` the velocity the
    law sees (``(x_k + x_{k-1})/2`` for one taken from positions, ``x_k`` measured), and
    ``dh_k = dh_{k-1} + β (x̂_k - x̂_{k-1} - y_{k-1} - dh_{k-1})`` the disturbance estimate.

    Parameters
    ----------
    rho : float
        ``γ / γ̂`` (> 0).
    delay : int
        Periods D between a sample and its torque.
    half_step : bool
        Velocity from positions (half a period late) or measured.
    beta : float
        Filter gain of the disturbance estimate (0: none).

    Returns
    -------
    ndarray, shape (m, m): the map of the state (x_k, x_{k-1}, x_{k-2}, dh_{k-1},
    y_{k-1}, ..., y_{k-1-max(D,1)}).
    """
    ny = max(delay, 1) + 1
    size = 4 + ny
    eye = np.eye(size)
    x0, x1, x2, dh, y1 = 0, 1, 2, 3, 4
    xm = 0.5 * (eye[x0] + eye[x1]) if half_step else eye[x0]
    xm_prev = 0.5 * (eye[x1] + eye[x2]) if half_step else eye[x1]
    dh_new = eye[dh] + beta * (xm - xm_prev - eye[y1] - eye[dh])
    y = -(xm + dh_new)
    applied = y if delay == 0 else eye[y1 + delay - 1]
    a = np.zeros((size, size))
    a[x0] = eye[x0] + rho * applied
    a[x1] = eye[x0]
    a[x2] = eye[x1]
    a[dh] = dh_new
    a[y1] = y
    for j in range(1, ny):
        a[y1 + j] = eye[y1 + j - 1]
    return a


def velocity_loop_radius(rho: float, delay: int, *, half_step: bool = True,
                         beta: float = 0.0) -> float:
    """Spectral radius of :func:`loop_matrix` (the integrator of an unused estimate excluded).

    Without an estimate (``beta = 0``) the state ``dh`` is a constant zero: its eigenvalue 1
    is left out.
    """
    a = loop_matrix(rho, delay, half_step=half_step, beta=beta)
    if beta == 0.0:
        keep = [i for i in range(a.shape[0]) if i != 3]
        a = a[np.ix_(keep, keep)]
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def _worst_radius(rhos: np.ndarray, delay: int, half_step: bool, beta: float = 0.0) -> float:
    return max(velocity_loop_radius(float(r), d, half_step=half_step, beta=beta)
               for r in rhos for d in range(delay + 1))


def largest_rho(delay: int, radius_max: float, *, half_step: bool = True) -> float:
    """Largest ρ for which the loop's radius stays <= ``radius_max`` for every delay up to
    ``delay`` (from the radius's minimum upwards; 0 if it never does)."""
    grid = np.linspace(0.005, 2.5, 500)
    radii = np.array([max(velocity_loop_radius(r, d, half_step=half_step)
                          for d in range(delay + 1)) for r in grid])
    best = int(np.argmin(radii))
    if radii[best] > radius_max:
        return 0.0
    k = best
    while k + 1 < grid.size and radii[k + 1] <= radius_max:
        k += 1
    lo, hi = grid[k], grid[min(k + 1, grid.size - 1)]
    for _ in range(40):   # refine the crossing
        mid = 0.5 * (lo + hi)
        r = max(velocity_loop_radius(mid, d, half_step=half_step) for d in range(delay + 1))
        lo, hi = (mid, hi) if r <= radius_max else (lo, mid)
    return float(lo)


# --------------------------------------------------------------------------- design

def _remark6_l1(top: np.ndarray, fplus: np.ndarray, beta1: float,
                lam: float = REMARK6_LAMBDA) -> np.ndarray:
    """Right side of (44): ``(2/(L - f+))^(1-β1) (L + f+)(1 + λ)/(1 - λ)``."""
    return (2.0 / (top - fplus)) ** (1.0 - beta1) * (top + fplus) * (1.0 + lam) / (1.0 - lam)


def _observer_design(po: Mapping[str, Any], ref: SineReference, d: np.ndarray,
                     k3: np.ndarray, law: str, bounds: Bounds, options: Options,
                     conds: list[Condition], notes: list[str], derived: dict[str, Any]
                     ) -> dict[str, Any]:
    """The observer's part of :func:`tune`: gains from Remark 6 ((43)) or from L2 > f+ and
    the accuracy condition ((27)), for the lumped bound ``d`` and the controller's ``k3``;
    appends to ``conds``, ``notes`` and ``derived``, returns the observer's values."""
    n = np.asarray(k3).shape[0]
    hi = bounds.inertia_ratio[1]
    obs: dict[str, Any] = {}
    kind = po["observer_type"]
    fplus = d
    # with a delay of D periods the plant's acceleration answers the command of D periods
    # before, which moves by at most 2 K3 per period inside the law's set and acts up to
    # γ_max times more strongly than modelled: |F̃_delay| <= 2 D (1 + γ_max) K3
    delay_part = 2.0 * bounds.delay * (1.0 + hi) * (k3 if law == "oftc" else np.zeros(n))
    fplus_total = fplus + delay_part
    derived.update(fplus=fplus, fplus_delay=delay_part)
    beta1 = float(po["beta1"])
    if kind == "sliding_mode":
        l3 = options.observer_margin * fplus_total
        l1 = 1.05 * _remark6_l1(l3, fplus_total, beta1)
        conds.append(Condition("Remark 6: L3", "L3 > f+ (+ the model input's change over the "
                                               "delay)", l3, fplus_total))
        conds.append(Condition("Remark 6: L1", "L1 > (2/(L3 - f+))^(1-β1) (L3 + f+)(1+λ)/(1-λ) "
                                               f"(44), λ = {REMARK6_LAMBDA:g}", l1,
                               _remark6_l1(l3, fplus_total, beta1)))
        obs = {"discretization": "implicit", "boundary_layer": 0.0, "l1": l1.tolist(),
               "l3": l3.tolist()}
    elif kind == "finite_time":
        # (27): no set-valued term, and no gain condition for a model error in the paper
        # ((44) is the super-twisting condition of (43)). Scale the file's gains along the
        # observer's dilation (L_j ∝ s^(1-β_j)) until L2 > κ f+' and the residual velocity
        # error L1 (f+'/L2)^(β1/β2) is below ε_v.
        beta2 = float(po["beta2"])
        l1_0 = np.asarray(po["l1"], float)
        l2_0 = np.asarray(po["l2"], float)
        vrms = np.sqrt(np.mean([s[1] ** 2 for s in _reference_samples(ref)], axis=0))
        eps = np.maximum(options.velocity_accuracy * vrms, 1e-6)
        need_top = options.observer_margin * fplus_total
        p1, p2 = 1.0 - beta1, 1.0 - beta2

        def gains(scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return l1_0 * scale ** p1, l2_0 * scale ** p2

        def ok(scale: np.ndarray) -> np.ndarray:
            l1s, l2s = gains(scale)
            return (l2s >= need_top) & (l1s * (fplus_total / l2s) ** (beta1 / beta2)
                                        <= 0.5 * eps)

        scale = np.ones(n)
        while not np.all(ok(scale)):
            scale = np.where(ok(scale), scale, scale * 1.25)
        l1, l2 = gains(scale)
        conds.append(Condition("Remark 6: L2", "L2 > f+ (+ the model input's change over the "
                                               "delay)", l2, fplus_total))
        resid = l1 * (fplus_total / l2) ** (beta1 / beta2)
        conds.append(Condition("(27) accuracy",
                               "ε_v > L1 (f+/L2)^(β1/β2): the velocity error (27) keeps under a "
                               f"persistent model error, ε_v = {options.velocity_accuracy:g} x RMS "
                               "reference velocity (gains of the file scaled along the "
                               "observer's dilation)", eps, resid))
        notes.append("observer (27): (44) is the condition of the super-twisting observer (43) "
                     "(Remark 7, Davila et al.); (27)'s gains come from L2 > f+ and the accuracy "
                     "condition")
        obs = {"discretization": "implicit", "l1": l1.tolist(), "l2": l2.tolist()}
    else:
        notes.append("observer_type model_free uses no model: it is left as it is "
                     "(ftc tune-observer chooses its gains from a log)")
    return obs


def tune(sc: ScenarioFile, bounds: Bounds, options: Options = Options()) -> Design:
    """Controller and observer gains for the scenario's law and observer under ``bounds``.

    The controller becomes ``switching: implicit`` (law (22)/(42), or (17) for
    ``ftc_state``); a model-based observer becomes ``discretization: implicit`` with gains
    from Remark 6. FIDC and the model-free observer are left as they are (a note says so).

    Returns
    -------
    Design
    """
    pc = sc.params["ftc_controller"]
    po = sc.params["velocity_observer"]
    n = len(pc["joints"])
    if bounds.nominal_armature is not None:   # the bound holds for this nominal rotor inertia
        arm = [float(x) for x in bounds.nominal_armature]
        pc = _with(pc, nominal_model__armature=arm)
        if "nominal_model.armature" in po:
            po = _with(po, nominal_model__armature=arm)
    if bounds.torque.shape != (n,):
        raise FtcParameterError("torque bound", f"expected {n} values, got {bounds.torque.size}")
    cobj = build_node_objects("ftc_controller", pc)
    nominal: RobotModel = cobj["nominal"]
    ref: SineReference = cobj["reference"]
    h = 1.0 / bounds.rate_hz
    lo, hi = bounds.inertia_ratio
    conds: list[Condition] = []
    notes: list[str] = []
    derived: dict[str, Any] = {}
    law = pc["law"]
    ctl: dict[str, Any] = {}
    obs: dict[str, Any] = {}
    if law == "fidc":
        notes.append("law fidc (50) has no condition of Remarks 4/6: the controller is left "
                     "as it is")
    parts, d = uncertainty_bound(nominal, ref, bounds)
    derived.update(d=d, d_inertia=parts[0], d_torque=parts[1], h=h)
    uses_observer = pc["velocity_source"] == "observer"
    k3 = np.asarray(pc["k3"], float)
    if law != "fidc":
        # --- discrete-time horizon from the inertia ratio and the delay
        rho_star = largest_rho(bounds.delay, options.radius_max, half_step=uses_observer)
        if rho_star <= 0:
            raise FtcParameterError("radius_max", f"no horizon keeps the sampled loop's radius "
                                                  f"below {options.radius_max:g} with a delay of "
                                                  f"{bounds.delay} periods")
        gamma_hat = hi / rho_star
        rho_min, rho_max = lo / gamma_hat, hi / gamma_hat
        r_fast = _worst_radius(np.array([rho_max]), bounds.delay, uses_observer)
        r_all = _worst_radius(np.geomspace(rho_min, rho_max, 40), bounds.delay, uses_observer)
        conds.append(Condition(
            "discrete: horizon",
            f"γ̂ = {gamma_hat:.4g}: for every eigenvalue γ of M^-1 M0 in [{lo:.4g}, {hi:.4g}] "
            f"and every delay 0..{bounds.delay}, the sampled loop (ρ = γ/γ̂ in "
            f"[{rho_min:.3g}, {rho_max:.3g}]) has radius {r_all:.4f} < 1, and <= "
            f"{options.radius_max:g} at ρ_max ({r_fast:.4f})",
            np.array([1.0]), np.array([r_all])))
        # --- disturbance estimate
        beta = 0.2 * rho_min
        while beta > 1e-5 and _worst_radius(np.geomspace(rho_min, rho_max, 25), bounds.delay,
                                            uses_observer, beta) >= 1.0:
            beta *= 0.5
        if beta <= 1e-5:
            beta = 0.0
            notes.append("the disturbance estimate destabilizes the sampled loop at this "
                         "delay: it is off (disturbance_filter 0)")
        r_beta = _worst_radius(np.geomspace(rho_min, rho_max, 25), bounds.delay, uses_observer,
                               beta) if beta > 0 else r_all
        conds.append(Condition(
            "discrete: estimate",
            f"β = {beta:.4g}: the loop with the disturbance estimate has radius {r_beta:.4f} < 1 "
            f"(same ρ range and delays)", np.array([1.0]), np.array([r_beta])))
        # --- K1 from the damping of the surface loop in the slowest direction. The implicit
        # step realizes the gain g/(1 + h g) of the surface's g = K1 α |e|^(α-1)
        alpha = float(pc["alpha"])
        omega = rho_min / h
        g_max = omega / (4.0 * options.damping ** 2)
        if g_max * h >= 1.0:
            g_max = 0.5 / h
        g_raw = g_max / (1.0 - h * g_max)
        k1_val = g_raw / (alpha * options.accuracy ** (alpha - 1.0))
        k1 = np.full(n, k1_val)
        g_eff = g_raw / (1.0 + h * g_raw)
        conds.append(Condition(
            "discrete: surface",
            f"K1 = {k1_val:.4g}: at |e| = {options.accuracy:g} rad the surface loop's gain "
            f"g = K1 α |e|^(α-1) = {g_raw:.4g} /s, stepped implicitly g/(1 + h g) = "
            f"{g_eff:.4g} /s, is <= ω/(4ζ²) with ω = ρ_min/h = {omega:.4g} /s, "
            f"ζ = {options.damping:g}",
            np.array([g_max * (1 + 1e-9)]), np.array([g_eff]), strict=False))
        if law == "oftc":
            k3 = options.k3_margin * d
            conds.append(Condition("Remark 4", "k3 > d (the switching term outweighs the lumped "
                                               "uncertainty w = M0^-1 ρ of (41))", k3, d))
        k2 = options.k3_margin * d
        if law != "oftc":
            # (17) has no K3 term to lean on: K2 is its only feedback of z, and κ d goes to 0
            # with an exact model (a design with no velocity feedback): keep the file's K2
            # where it is larger
            k2 = np.maximum(k2, np.asarray(pc["k2"], float))
            notes.append(f"law {law}: (17) has no switching term; Remark 4 does not apply "
                         f"(K2 = max(κ d, the file's K2))")
        ctl = {"switching": "implicit", "implicit.inertia_ratio": float(gamma_hat),
               "implicit.disturbance_filter": float(beta), "k1": k1.tolist(), "k2": k2.tolist()}
        if law == "oftc":
            ctl["k3"] = k3.tolist()
        derived.update(gamma_hat=gamma_hat, rho=(rho_min, rho_max), rho_star=rho_star,
                       beta=beta, k1=k1_val)
    obs = _observer_design(po, ref, d, k3, law, bounds, options, conds, notes, derived)
    if bounds.nominal_armature is not None:
        arm = [float(x) for x in bounds.nominal_armature]
        ctl["nominal_model.armature"] = arm
        if po["observer_type"] in ("finite_time", "sliding_mode") or po["kalman.model_input"]:
            obs["nominal_model.armature"] = arm
        notes.append(f"nominal rotor inertia {_fmt(arm)} kg·m² (nominal_model.armature of the "
                     "controller and the observer): the inertia ratio bound holds for it")
    if law == "oftc" and "gamma_hat" in derived:
        derived["tolerated"] = tolerated_ratio(float(derived["gamma_hat"]),
                                               float(derived["beta"]), k3, parts,
                                               max(abs(1.0 - 1.0 / lo), abs(1.0 - 1.0 / hi)),
                                               bounds.delay, uses_observer)
    return Design(ctl, obs, conds, notes, derived)


def tolerated_ratio(gamma_hat: float, beta: float, k3: np.ndarray, parts: np.ndarray,
                    c_design: float, delay: int, half_step: bool) -> tuple[float, float]:
    """The eigenvalues γ of M^-1 M0 a design tolerates by the conditions it was tuned on.

    Above: the sampled loop (:func:`loop_matrix`, with the disturbance estimate ``β`` and
    every delay up to ``delay``) stays stable (radius < 1) for ρ = γ/γ̂ up to its crossing.
    Below: Remark 4, ``k3 > d``, with ``d``'s inertia part growing as ``c = 1/γ - 1``:
    ``d(c) = (c / c_design) d_inertia + d_torque`` per joint, so ``γ >= 1 / (1 + c_max)``
    with ``c_max = min_i c_design (k3_i - d_torque_i) / d_inertia_i``.

    Parameters
    ----------
    gamma_hat, beta : float
        The horizon ratio and the disturbance estimate's gain of the design.
    k3 : ndarray, shape (n,)
        K3 of the design (rad/s²).
    parts : ndarray, shape (2, n)
        :func:`uncertainty_bound`'s inertia and torque parts of ``d`` at ``c_design``.
    c_design : float
        The ``c`` of the design's inertia ratio bound.
    delay : int
    half_step : bool
        Velocity from positions.

    Returns
    -------
    (γ_low, γ_high)
    """
    # upper edge: the first ρ at which the sampled loop's radius reaches 1
    grid = np.geomspace(1e-3, 4.0, 300)
    radius = np.array([_worst_radius(np.array([r]), delay, half_step, beta) for r in grid])
    unstable = np.nonzero(radius >= 1.0)[0]
    top = unstable[unstable > int(np.argmin(radius))]
    rho_hi = float(grid[top[0] - 1]) if top.size else float(grid[-1])
    low_unstable = unstable[unstable < int(np.argmin(radius))]
    rho_lo = float(grid[low_unstable[-1] + 1]) if low_unstable.size else 0.0
    k3 = np.asarray(k3, float)
    d_in, d_tq = np.asarray(parts[0], float), np.asarray(parts[1], float)
    with np.errstate(divide="ignore", invalid="ignore"):
        c_max = np.where(d_in > 0, c_design * (k3 - d_tq) / d_in, np.inf)
    c_lim = float(np.min(c_max))
    g_remark4 = 1.0 / (1.0 + c_lim) if c_lim > 0 else 1.0
    return max(g_remark4, rho_lo * gamma_hat), rho_hi * gamma_hat


def file_tolerance(sc: ScenarioFile, delay: int = 1) -> tuple[float, float]:
    """:func:`tolerated_ratio` of a scenario's own gains (its ``implicit.inertia_ratio``,
    ``implicit.disturbance_filter`` and ``k3``): the eigenvalues of M^-1 M0 its implicit OFTC
    tolerates by the conditions :func:`tune` designs for.

    Raises
    ------
    FtcParameterError
        For a controller that is not the implicit OFTC (22)/(42).
    """
    pc = sc.params["ftc_controller"]
    if pc["law"] != "oftc" or pc["switching"] != "implicit":
        raise FtcParameterError("switching", f"the tolerance is stated for the implicit OFTC "
                                             f"(law oftc, switching implicit), got law "
                                             f"{pc['law']!r}, switching {pc['switching']!r}")
    cobj = build_node_objects("ftc_controller", pc)
    probe = bounds_from_scenario(sc, inertia_ratio=(0.5, 2.0), delay=delay)
    parts, _ = uncertainty_bound(cobj["nominal"], cobj["reference"], probe)
    return tolerated_ratio(float(pc["implicit.inertia_ratio"]),
                           float(pc["implicit.disturbance_filter"]),
                           np.asarray(pc["k3"], float), parts, 1.0, delay,
                           pc["velocity_source"] == "observer")


def tolerated_armature(sc: ScenarioFile, nominal_armature: Sequence[float],
                       gamma_range: tuple[float, float], high: float = 10.0
                       ) -> tuple[float, float]:
    """The plant rotor inertia (the same on every joint, kg·m²) whose M^-1 M0 stays inside
    ``gamma_range`` over the scenario's workspace (the plant's other model errors kept), by
    bisection: (lowest, highest) tolerated; (nan, nan) if not even one is."""
    lo_q, hi_q = workspace_box(sc)
    pts = _sample_box(lo_q, hi_q, 100)
    n = len(sc.params["ftc_controller"]["joints"])
    nom = np.asarray(nominal_armature, float)

    def rng(a: float) -> tuple[float, float]:
        return armature_ratio_range(sc, np.full(n, a), np.full(n, a), nom, pts)

    g_lo, g_hi = gamma_range

    def ok(a: float) -> bool:
        r = rng(a)
        return g_lo <= r[0] and r[1] <= g_hi

    grid = [0.0] + [float(x) for x in np.geomspace(1e-4, high, 25)]
    good = [ok(a) for a in grid]
    if not any(good):
        return math.nan, math.nan
    i0 = good.index(True)
    i1 = len(good) - 1 - good[::-1].index(True)
    a0 = grid[i0] if i0 == 0 else _bisect(ok, grid[i0], grid[i0 - 1])
    a1 = grid[i1] if i1 == len(grid) - 1 else _bisect(ok, grid[i1], grid[i1 + 1])
    return a0, a1


def _bisect(ok: Any, inside: float, outside: float, steps: int = 20) -> float:
    """The edge of ``ok`` between ``inside`` (ok) and ``outside`` (not), from the inside."""
    for _ in range(steps):
        mid = 0.5 * (inside + outside)
        if ok(mid):
            inside = mid
        else:
            outside = mid
    return inside


def tuned_document(doc: Mapping[str, Any], design: Design, *, scenario: str | None = None
                   ) -> dict[str, Any]:
    """A copy of a params-file document with the design's values in the node sections.

    Node keys may be ``node``, ``/node`` or ``/**/node`` (as :func:`parse_scenario`
    accepts); a missing section is added as ``node``.
    """
    out = copy.deepcopy(dict(doc))

    def section(node: str) -> dict[str, Any]:
        for key in (node, f"/{node}", f"/**/{node}"):
            if key in out:
                sec = out[key].setdefault("ros__parameters", {})
                return sec
        out[node] = {"ros__parameters": {}}
        return out[node]["ros__parameters"]

    def put(sec: dict[str, Any], name: str, value: Any) -> None:
        parts = name.split(".")
        for part in parts[:-1]:
            sec = sec.setdefault(part, {})
        sec[parts[-1]] = _plain(value)

    for name, value in design.controller.items():
        put(section("ftc_controller"), name, value)
    for name, value in design.observer.items():
        put(section("velocity_observer"), name, value)
    if scenario is not None:
        shared = out.setdefault("/**", {}).setdefault("ros__parameters", {})
        shared["scenario"] = scenario
        for node in ("plant_simulator", "velocity_observer", "ftc_controller"):
            for key in (node, f"/{node}", f"/**/{node}"):
                if key in out and "scenario" in (out[key].get("ros__parameters") or {}):
                    out[key]["ros__parameters"]["scenario"] = scenario
    return out


def _plain(value: Any) -> Any:
    """Round floats to 6 significant digits for a readable file (lists too)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(f"{float(value):.6g}")
    return value


# --------------------------------------------------------------------------- check in simulation

def _rms_after(doc: Mapping[str, Any], path: str | None, delay: int, duration: float,
               transient: float) -> np.ndarray:
    """RMS tracking error per joint (rad) of ``doc`` run offline with ``delay`` periods of
    command delay, over ``t >= transient`` (``ftc montecarlo``'s run); ``inf`` where the run
    diverged."""
    from ftc_control.core.tuning.montecarlo import run_one
    from ftc_control.core.simulation.scenario import apply_overrides, parse_scenario

    sc = parse_scenario(apply_overrides(copy.deepcopy(dict(doc)),
                                        [f"plant_simulator:command_delay={int(delay)}"]), path)
    got = run_one(sc, duration, transient=transient)
    rms = np.asarray(got["rms_error_rad"], dtype=float)
    if got["diverged"] or not np.all(np.isfinite(rms)):
        return np.full(rms.shape, math.inf)
    return rms


def check_in_simulation(doc: Mapping[str, Any], design: Design, bounds: Bounds, *,
                        path: str | None = None, duration: float = 3.0, transient: float = 1.0,
                        retries: int = 4) -> Design:
    """Run the tuned file on the scenario's own plant, beside the file as given; back off ``β``.

    :func:`loop_matrix` is a linear model of the loop inside the law's set: it leaves out the
    observer, the Sig terms and the set's edge, and for the disturbance estimate it is not
    conservative: on the shipped OFTC1 it rates ``β = 0.02`` better than the rule's 0.0061
    (worst radius 0.985 against 0.994), yet the simulated loop then tracks 5 times worse
    without delay and leaves the reference with one period of delay. So both the tuned file
    and the file as given are run offline (``ftc sim``'s loop: the scenario's plant and
    disturbance) for ``duration`` seconds, without delay and with ``bounds.delay`` periods of
    ``plant_simulator.command_delay``; condition ``simulated: delay D`` asks the tuned file's
    RMS tracking error after ``transient`` to be no larger than the given file's at the same
    delay, on every joint. While one fails and the design has a disturbance estimate, ``β``
    is halved (at most ``retries`` times, then 0).

    Parameters
    ----------
    doc : mapping
        The scenario's params-file document (before tuning).
    design : Design
        From :func:`tune`; not modified.
    bounds : Bounds
        The bounds it was made for (``delay`` is used).
    path : str, optional
        The params file's path, for messages.
    duration, transient : float
        Simulated time and start of the RMS window (s), ``0 <= transient < duration``.
    retries : int
        Halvings of ``β`` before it is set to 0.

    Returns
    -------
    Design
        A copy with the conditions added (and ``β`` lowered if it had to be, with a note).
    """
    if not (math.isfinite(duration) and 0 <= transient < duration):
        raise FtcParameterError("verify duration", f"expected 0 <= transient < duration, got "
                                                   f"transient {transient!r}, duration "
                                                   f"{duration!r}")
    out = copy.deepcopy(design)
    if not out.controller:
        out.notes.append("no check in simulation: the controller is left as it is")
        return out
    key = "implicit.disturbance_filter"
    delays = sorted({0, bounds.delay})
    given = [_rms_after(doc, path, d, duration, transient) for d in delays]
    beta0 = float(out.controller.get(key, 0.0))
    beta = beta0
    attempt = 0
    while True:
        tuned = tuned_document(doc, out)
        runs = [_rms_after(tuned, path, d, duration, transient) for d in delays]
        holds = all(np.all(r <= g) for r, g in zip(runs, given))
        if holds or beta == 0.0:
            break
        attempt += 1
        beta = 0.0 if attempt > retries else 0.5 * beta
        out.controller[key] = beta
    if beta != beta0:
        out.derived["beta"] = beta
        out.notes.append(f"the check in simulation lowered β from {beta0:.4g} to {beta:.4g}")
    out.derived.update(sim_rms={d: r for d, r in zip(delays, runs)},
                       sim_rms_given={d: g for d, g in zip(delays, given)})
    for d, r, g in zip(delays, runs, given):
        out.conditions.append(Condition(
            f"simulated: delay {d}",
            f"run offline for {duration:g} s on the scenario's plant and disturbance with a "
            f"command delay of {d} period(s), the tuned file's RMS tracking error over "
            f"t >= {transient:g} s is no larger than the file's as given",
            g, r, strict=False))
    return out


def scenario_bound(params: dict[str, dict[str, Any]], duration: float | None = None
                   ) -> np.ndarray:
    """:func:`model_error_bound` of a checked scenario (``ScenarioFile.params``).

    The search covers two periods of the reference and one of the disturbance (at least 2 s).
    """
    pp, pc = params["plant_simulator"], params["ftc_controller"]
    plant = build_node_objects("plant_simulator", pp)["plant"]
    c = build_node_objects("ftc_controller", pc)
    if duration is None:
        periods = [2.0]
        if pc["reference.frequency"] > 0:
            periods.append(2.0 / pc["reference.frequency"])
        if pp["disturbance.frequency"] > 0:
            periods.append(2 * np.pi / pp["disturbance.frequency"])
        duration = max(periods)
    return model_error_bound(plant, c["nominal"], c["reference"],
                             np.asarray(pp["disturbance.amplitude"], dtype=float),
                             float(pp["disturbance.frequency"]), duration=duration)

"""The compiled closed loop: a whole run of :func:`~ftc_control.core.simulation.closed_loop.simulate`
in one numba kernel, with no Python per step.

:func:`run_compiled` steps the plant, the sensor, the observer, the controller and the
reference in the lockstep order of :mod:`ftc_control.core.simulation.closed_loop` (its module
docstring), calling the very kernels that the nodes and the Python loop call, so that each law
and each observer step has one definition:

==============================  ============================================================
plant                           :func:`~ftc_control.core.dynamics.model.two_link_rk4` (49),
                                :func:`~ftc_control.core.dynamics.rigid_body.tree_rk4` (URDF)
sensor                          :func:`~ftc_control.core.dynamics.sensor.round_to_quantum`
observer (27), (43)             :func:`~ftc_control.core.observers.model_based.observer_advance`,
                                :func:`~ftc_control.core.observers.model_based.implicit_observer_advance`
Kalman                          :func:`ftc_control.core.observers.kalman._kernel`
observer's input F̂ = U          :func:`~ftc_control.core.dynamics.model.two_link_forward`,
                                :func:`~ftc_control.core.dynamics.rigid_body.ordered_forward`
laws (17), (22), (42), (50)     :func:`~ftc_control.core.control.laws.ftc_accel`,
                                :func:`~ftc_control.core.control.laws.ftc_accel_implicit`,
                                :func:`~ftc_control.core.control.laws.disturbance_update`,
                                :func:`~ftc_control.core.control.laws.fidc_accel`
torque M0 U + h0                :func:`~ftc_control.core.dynamics.model.two_link_inverse`,
                                :func:`~ftc_control.core.dynamics.rigid_body.ordered_inverse`
reference                       :func:`~ftc_control.core.control.reference.sine_reference`
==============================  ============================================================

The Python loop of ``simulate`` stays the reference the tests compare this with (to 1e-12 on
every shipped scenario; in practice bit for bit) and the fallback for what the kernel does not
take (:func:`unsupported`): trajectory following, a ``measure`` callback, a plant model or a
nominal model without compiled kernels (say a MuJoCo plant: only ``integrate``), an observer
other than (27), (43) and the Kalman filter.

The sensor's random numbers (noise, stamp jitter) come from numpy generators seeded with
``(seed, k)`` per sample (:class:`~ftc_control.core.simulation.closed_loop.Plant`), which numba
cannot draw: with noise or jitter they are drawn in Python before the run, one generator per
sample, as the Python loop draws them. Without them (every shipped scenario) nothing of a step
runs in Python.

The kernel takes every scenario with the same argument types (a two-link scenario gets a
one-joint placeholder tree, and so on), so numba compiles it once, into its cache, at install
(``make setup``, ``colcon build``: :mod:`ftc_control.warm`).
"""
from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np
from numba import njit

from ftc_control.core.control.laws import (Controller, disturbance_update, fidc_accel,
                                           ftc_accel, ftc_accel_implicit)
from ftc_control.core.control.reference import SineReference, sine_reference
from ftc_control.core.dynamics.model import TwoLinkArm, two_link_forward, two_link_inverse
from ftc_control.core.dynamics.model import two_link_rk4
from ftc_control.core.dynamics.rigid_body import (Tree, ordered_forward, ordered_inverse,
                                                  ordered_rk4)
from ftc_control.core.dynamics.sensor import round_to_quantum
from ftc_control.core.dynamics.urdf import UrdfModel
from ftc_control.core.observers import kalman
from ftc_control.core.observers.model_based import (VelocityObserver, implicit_observer_advance,
                                                    observer_advance)
from ftc_control.errors import FtcInputError

NS = 1_000_000_000

#: The modules whose kernels the loop calls: numba's cache of this module's kernels keys on
#: this file alone, and keeps the callees' code as it was compiled (numba does not follow
#: calls into other files), so :func:`_drop_stale_cache` drops that cache when one changes.
DEPENDS = ("ftc_control.core.functions", "ftc_control.core.implicit",
           "ftc_control.core.control.laws", "ftc_control.core.control.reference",
           "ftc_control.core.dynamics.model", "ftc_control.core.dynamics.rigid_body",
           "ftc_control.core.dynamics.sensor", "ftc_control.core.observers.kalman",
           "ftc_control.core.observers.model_based")

# isc: the kernel's integer settings
_N, _STEPS, _PLANT, _OBS, _OBS_KIND, _OBS_SUB, _OBS_MODEL, _LAW, _SWITCH, _CTL_MODEL, \
    _MEASURED, _DELAY, _QUANT, _NOISE = range(14)
# fsc: its float settings
_OMEGA, _BETA1, _BETA2, _OBS_BL, _ALPHA, _LAM, _DPHI, _BL, _ALPHA1, _ALPHA2, _RATIO, \
    _BETA_D, _PERIOD, _FREQ, _QUANTUM = range(15)
# st: the loop's scalar state
_RING, _HAVE_CTL, _HAVE_TPREV, _T_PREV, _T_OBS = range(5)

_LAWS = {"ftc_state": 0, "oftc": 1, "fidc": 2}
_SWITCHINGS = {"sgn": 0, "sat": 1, "implicit": 2}


class Model(NamedTuple):
    """A model as the kernel takes it: ``kind`` 0 (two-link, ``theta``), 1 (tree, ``tree``
    and ``order``), -1 (none); the unused fields are placeholders of the same types."""

    kind: int
    theta: np.ndarray
    tree: Tree
    order: np.ndarray


def _placeholder_tree() -> Tree:
    z3 = np.zeros((1, 3))
    return Tree(np.full(1, -1, np.int64), np.eye(3).reshape(1, 3, 3), z3.copy(),
                np.array([[0.0, 0.0, 1.0]]), np.ones(1), z3.copy(), np.eye(3).reshape(1, 3, 3),
                np.zeros(3), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), 0.0)


def _f(x: Any) -> np.ndarray:
    return np.array(x, dtype=np.float64, ndmin=1)   # a writable C copy: one type for all


def _tree_copy(t: Tree) -> Tree:
    return Tree(np.array(t.parent, dtype=np.int64), _f(t.Rp), _f(t.pp), _f(t.axis), _f(t.mass),
                _f(t.com), _f(t.Ic), _f(t.gravity), _f(t.fv), _f(t.fc), _f(t.armature),
                _f(t.offset), float(t.fs))


def model_of(model: Any) -> Model | None:
    """The kernel's view of a model; None if it has no compiled kernels (and the Python loop
    must run it)."""
    if model is None:
        return Model(-1, np.zeros(12), _placeholder_tree(), np.zeros(1, np.int64))
    if type(model) is TwoLinkArm:
        return Model(0, _f(model.theta), _placeholder_tree(), np.zeros(1, np.int64))
    if type(model) is UrdfModel:
        return Model(1, np.zeros(12), _tree_copy(model.tree),
                     np.array(model.order, dtype=np.int64))
    return None


def unsupported(plant: Any, observer: Any, nominal_obs: Any, controller: Controller,
                reference: Any, follows: bool, measure: Any) -> str | None:
    """Why the compiled loop cannot run this simulation (None: it can).

    The dispatch of :func:`~ftc_control.core.simulation.closed_loop.simulate`: the Python loop
    runs whatever this names.
    """
    if measure is not None:
        return "a measure callback (Python per sample)"
    if follows:
        return "reference_type trajectory (trajectory commands are accepted in Python)"
    if not isinstance(reference, SineReference):
        return f"a reference of type {type(reference).__name__}"
    for what, model in (("the plant's model", plant.arm), ("the observer's model", nominal_obs),
                        ("the controller's model", controller.model)):
        if model_of(model) is None:
            return f"{what} {type(model).__name__} has no compiled kernels"
    if not isinstance(observer, (VelocityObserver, kalman.KalmanObserver)):
        return f"the observer {type(observer).__name__}"
    return None


@njit(cache=True)
def _inverse(m: Model, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    if m.kind == 0:
        return two_link_inverse(m.theta, q, v, a)
    return ordered_inverse(m.tree, m.order, q, v, a)


@njit(cache=True)
def _forward(m: Model, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    if m.kind == 0:
        return two_link_forward(m.theta, q, v, tau)
    return ordered_forward(m.tree, m.order, q, v, tau)


@njit(cache=True)
def _all_finite(x: np.ndarray) -> bool:
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@njit(cache=True)
def _loop(k0: int, k1: int, isc: np.ndarray, fsc: np.ndarray, st: np.ndarray,
          stamps: np.ndarray, nsub: np.ndarray, noise: np.ndarray,
          pm: Model, om: Model, cm: Model, dist_amp: np.ndarray, q: np.ndarray, v: np.ndarray,
          l1: np.ndarray, l2: np.ndarray, ksc: np.ndarray, ks: np.ndarray, kr: np.ndarray,
          kg: np.ndarray, kx: np.ndarray, kcov: np.ndarray,
          op1: np.ndarray, op2: np.ndarray, oq: np.ndarray, ou: np.ndarray,
          gains: np.ndarray, cx2: np.ndarray, cy: np.ndarray, cdh: np.ndarray,
          ref: np.ndarray, ring: np.ndarray, rec: np.ndarray) -> int:
    """Samples ``k0 <= k < k1`` of the closed loop; the state carries over in place.

    ``gains`` rows: k1, k2, k3, kp, kd, max_effort; ``ref`` rows: amplitude, phase, offset;
    ``rec[j]`` (j = q, v, q_meas, p1, p2, qd, vd, ad, tau, u, tau_command) of shape
    (N, n). Returns -1, or the sample whose measured position was not finite (or whose
    instant did not follow the last: the observers refuse it), where the run stops.
    """
    n = isc[_N]
    steps = isc[_STEPS]
    d = isc[_DELAY]
    period = fsc[_PERIOD]
    zeros = np.zeros(n)
    k3 = gains[2] if isc[_LAW] == 1 else zeros                 # (17): no K3
    bl = fsc[_BL] if isc[_SWITCH] == 1 else 0.0
    reset1 = np.ones(1, dtype=np.bool_)
    dt0 = np.zeros(1)
    step1 = np.zeros(1, dtype=np.bool_)
    kdt = np.empty(1)
    kstats = np.zeros((n, 4))
    ko1 = np.empty((1, n))
    ko2 = np.empty((1, n))
    for k in range(k0, k1):
        t = stamps[k] * 1e-9
        # sensor: noise (drawn beforehand), then the encoder's counts
        qm = q + noise[k] if isc[_NOISE] else q.copy()
        if isc[_QUANT]:
            qm = round_to_quantum(qm, fsc[_QUANTUM])
        rec[2, k] = qm
        if not _all_finite(qm):
            return k
        # observer: from the last sample to this one, with U held
        if k == 0:
            if isc[_OBS] == 2:
                kalman._kernel(ksc, ks, kr, kx, kcov, dt0, qm.reshape(1, n), reset1,
                               np.zeros((1, n)), ko1, ko2, kstats)
                op1[:] = kx[0]
                op2[:] = kx[1]
            else:
                op1[:] = qm
                op2[:] = 0.0
            ou[:] = 0.0
        else:
            dt = t - st[_T_OBS]
            if not dt > 0.0:
                return k
            if isc[_OBS] == 0:
                p1, p2 = observer_advance(op1, op2, oq, qm, ou, dt, isc[_OBS_SUB],
                                          isc[_OBS_KIND], l1, l2, fsc[_BETA1], fsc[_BETA2],
                                          fsc[_OBS_BL])
                op1[:] = p1
                op2[:] = p2
            elif isc[_OBS] == 1:
                p1, p2 = implicit_observer_advance(op1, op2, qm, ou, dt, isc[_OBS_KIND], l1,
                                                   l2, fsc[_BETA1], fsc[_BETA2])
                op1[:] = p1
                op2[:] = p2
            else:
                kdt[0] = dt
                kalman._kernel(ksc, ks, kr, kx, kcov, kdt, qm.reshape(1, n), step1,
                               (ou * kg).reshape(1, n), ko1, ko2, kstats)
                op1[:] = ko1[0]
                op2[:] = ko2[0]
        oq[:] = qm
        st[_T_OBS] = t
        # reference and controller
        qd, vd, ad = sine_reference(ref[0], fsc[_FREQ], ref[1], ref[2], t)
        vel = v if isc[_MEASURED] else op2
        e = qm - qd
        x2 = vel - vd
        if isc[_LAW] == 2:
            u = fidc_accel(e, x2, ad, gains[3], gains[4], fsc[_ALPHA1], fsc[_ALPHA2])   # (50)
        elif isc[_SWITCH] != 2:
            u = ftc_accel(e, x2, ad, gains[0], gains[1], k3, fsc[_ALPHA], fsc[_LAM],
                          fsc[_DPHI], bl)
        else:
            h = period if st[_HAVE_TPREV] == 0.0 else t - st[_T_PREV]
            beta = fsc[_BETA_D]
            if beta > 0.0 and st[_HAVE_CTL] != 0.0:
                dh = disturbance_update(x2, cx2, cy, cdh, beta)
            else:
                dh = np.zeros(n)
            u, y = ftc_accel_implicit(e, x2, ad, gains[0], gains[1], k3, fsc[_ALPHA], h,
                                      fsc[_RATIO] * h, dh)
            if beta > 0.0:
                cx2[:] = x2
                cy[:] = y
                cdh[:] = dh
                st[_HAVE_CTL] = 1.0
        st[_T_PREV] = t
        st[_HAVE_TPREV] = 1.0
        lim = gains[5]
        tau = np.minimum(np.maximum(_inverse(cm, qm, vel, u), -lim), lim)
        # the observer's input for the next interval, F̂ = U = M0^-1 (τ - h0(q, p̂2))
        if om.kind >= 0:
            ou[:] = _forward(om, qm, op2, tau)
        # the command delay: the plant applies τ_{k-d}
        head = int(st[_RING])
        ring[(head + d) % (d + 1)] = tau
        applied = ring[head].copy()
        st[_RING] = float((head + 1) % (d + 1))
        rec[0, k] = q
        rec[1, k] = v
        rec[3, k] = op1
        rec[4, k] = op2
        rec[5, k] = qd
        rec[6, k] = vd
        rec[7, k] = ad
        rec[8, k] = applied
        rec[9, k] = u
        rec[10, k] = tau
        if k + 1 < steps:
            t0 = stamps[k] * 1e-9
            dtp = (stamps[k + 1] - stamps[k]) * 1e-9
            if pm.kind == 0:
                qn, vn = two_link_rk4(pm.theta, q, v, applied, t0, dtp, nsub[k], dist_amp,
                                      fsc[_OMEGA])
            else:
                qn, vn = ordered_rk4(pm.tree, pm.order, q, v, applied, t0, dtp, nsub[k],
                                     dist_amp, fsc[_OMEGA])
            q[:] = qn
            v[:] = vn
    return -1


def _drop_stale_cache() -> None:
    """Remove numba's cache of this module's kernels if a module of :data:`DEPENDS` changed
    since it was written (a digest of their sources beside the cache); before any kernel of
    this module is called. Quiet where the cache folder cannot be written (the kernels are
    then compiled in memory, as numba does there)."""
    try:
        cache_dir = Path(getattr(_loop, "_cache")._cache_path)   # numba's folder for it
    except AttributeError:
        return
    h = hashlib.sha256()
    for name in DEPENDS:
        h.update(Path(sys.modules[name].__file__ or "").read_bytes())
    digest = h.hexdigest()
    mark = cache_dir / "compiled.depends"
    try:
        if mark.read_text() == digest:
            return
    except OSError:
        pass
    try:
        for f in list(cache_dir.glob("compiled.*.nbi")) + list(cache_dir.glob("compiled.*.nbc")):
            f.unlink()
        cache_dir.mkdir(parents=True, exist_ok=True)
        mark.write_text(digest)
    except OSError:
        pass


class CompiledRun(NamedTuple):
    """The recorded signals of :func:`run_compiled` (each of shape (N, n); stamps (N,))."""

    stamp_ns: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_meas: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    qd: np.ndarray
    vd: np.ndarray
    ad: np.ndarray
    tau: np.ndarray
    u: np.ndarray
    tau_command: np.ndarray


def _sensor(plant: Any, steps: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps, RK4 substeps per interval and noise of every sample, as the Plant draws them."""
    s = plant.sensor
    if s.stamp_jitter == 0.0:
        stamps = np.arange(steps, dtype=np.int64) * np.int64(plant.period_ns)
    else:
        stamps = np.array([plant.stamp_of(k) for k in range(steps)], dtype=np.int64)
    nsub = np.ones(steps, dtype=np.int64) * int(plant.substeps)
    if steps > 1:
        dt_ns = np.diff(stamps)
        nsub[:-1] = np.maximum(1, np.rint(plant.substeps * dt_ns / plant.period_ns)
                               ).astype(np.int64)
    if s.noise_std > 0.0:
        noise = np.array([np.random.default_rng((plant.seed, k, 1)).normal(0.0, s.noise_std, n)
                          for k in range(steps)])
    else:
        noise = np.zeros((steps, n))
    return stamps, nsub, noise


def run_compiled(plant: Any, observer: Any, nominal_obs: Any, controller: Controller,
                 reference: SineReference, measured_velocity: bool, command_delay: int,
                 steps: int, progress: Callable[[float], None] | None = None) -> CompiledRun:
    """Run ``steps`` samples of the closed loop in the compiled kernel.

    Parameters
    ----------
    plant : Plant
        With a :class:`~ftc_control.core.dynamics.model.TwoLinkArm` or
        :class:`~ftc_control.core.dynamics.urdf.UrdfModel` arm.
    observer : VelocityObserver or KalmanObserver
    nominal_obs : TwoLinkArm, UrdfModel or None
        The observer's model for its input U (None: a Kalman filter without it).
    controller : Controller
    reference : SineReference
    measured_velocity : bool
        The controller uses the plant's velocity (``velocity_source: measured``).
    command_delay : int
        Periods by which the plant applies the torques late (>= 0).
    steps : int
        Samples, >= 1.
    progress : callable, optional
        Called with the fraction done, about 100 times (between pieces of the run).

    Returns
    -------
    CompiledRun

    Raises
    ------
    FtcInputError
        The observer's refusal of a sample (a measured position not finite: the plant
        diverged), as the Python loop raises it.
    """
    n = int(plant.q0.shape[0])
    pm, om, cm = model_of(plant.arm), model_of(nominal_obs), model_of(controller.model)
    if pm is None or om is None or cm is None:
        raise TypeError("run_compiled: a model without compiled kernels (see unsupported)")
    c = controller.config
    g = c.arrays
    is_kalman = isinstance(observer, kalman.KalmanObserver)
    s = plant.sensor
    isc = np.zeros(14, dtype=np.int64)
    fsc = np.zeros(15)
    isc[_N], isc[_STEPS], isc[_PLANT] = n, steps, pm.kind
    isc[_OBS_MODEL], isc[_CTL_MODEL] = om.kind, cm.kind
    isc[_LAW] = _LAWS[c.law]
    isc[_SWITCH] = _SWITCHINGS[c.switching]
    isc[_MEASURED] = int(bool(measured_velocity))
    isc[_DELAY] = int(command_delay)
    isc[_QUANT] = int(s.counts_per_rev != 0)
    isc[_NOISE] = int(s.noise_std > 0.0)
    fsc[_OMEGA] = float(plant.dist_omega)
    fsc[_QUANTUM] = 0.0 if s.counts_per_rev == 0 else 2.0 * np.pi / s.counts_per_rev
    fsc[_ALPHA], fsc[_LAM], fsc[_DPHI] = float(c.alpha), float(c.lam), float(c.delta_phi)
    fsc[_BL], fsc[_ALPHA1], fsc[_ALPHA2] = float(c.boundary_layer), float(c.alpha1), \
        float(c.alpha2)
    fsc[_RATIO], fsc[_BETA_D] = float(c.inertia_ratio), float(c.disturbance_filter)
    fsc[_PERIOD] = float(c.period)
    amp, phase, offset = reference._arrays
    fsc[_FREQ] = float(reference.frequency)
    l1 = l2 = np.zeros(n)
    if is_kalman:
        kc = observer.config
        isc[_OBS] = 2
        ksc, ks, kr, kg = _f(kc.scalars()), _f(kc.arrays["s"]), _f(kc.arrays["r"]), \
            _f(kc.arrays["g"])
        m = kc.states
    else:
        oc = observer.config
        isc[_OBS] = 1 if oc.discretization == "implicit" else 0
        isc[_OBS_KIND] = 0 if oc.kind == "finite_time" else 1
        isc[_OBS_SUB] = int(oc.substeps)
        fsc[_BETA1], fsc[_BETA2], fsc[_OBS_BL] = float(oc.beta1), float(oc.beta2), \
            float(oc.boundary_layer)
        l1, l2 = _f(oc.arrays["l1"]), _f(oc.arrays["l2"])
        ksc, ks, kr, kg = np.array([2.0, 0.0]), np.ones(n), np.ones(n), np.ones(n)
        m = 3
    stamps, nsub, noise = _sensor(plant, steps, n)
    gains = np.array([g["k1"], g["k2"], g["k3"], g["kp"], g["kd"], g["max_effort"]],
                     dtype=np.float64)
    ref = np.array([amp, phase, offset], dtype=np.float64)
    rec = np.empty((11, steps, n))
    st = np.zeros(5)
    q, v = _f(plant.q0), _f(plant.v0)
    kx, kcov = np.zeros((m, n)), np.zeros((n, m, m))
    op1, op2, oq, ou = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    cx2, cy, cdh = np.zeros(n), np.zeros(n), np.zeros(n)
    ring = np.zeros((int(command_delay) + 1, n))
    pieces = 100 if progress is not None else 1
    bounds = np.linspace(0, steps, min(pieces, steps) + 1).round().astype(int)
    for k0, k1 in zip(bounds[:-1], bounds[1:]):
        bad = _loop(int(k0), int(k1), isc, fsc, st, stamps, nsub, noise, pm, om, cm,
                    _f(plant.dist_amp), q, v, l1, l2, ksc, ks, kr, kg, kx, kcov, op1, op2, oq,
                    ou, gains, cx2, cy, cdh, ref, ring, rec)
        if bad >= 0:
            _refuse(rec[2, bad], bad, stamps, is_kalman, n)
        if progress is not None:
            progress(int(k1) / steps)
    return CompiledRun(stamps, *rec)


_drop_stale_cache()


def _refuse(qm: np.ndarray, k: int, stamps: np.ndarray, is_kalman: bool, n: int) -> None:
    """Raise what the Python loop's observer raises for sample ``k``."""
    if not np.all(np.isfinite(qm)):
        who = ("q0" if k == 0 else "q") if is_kalman else "observer"
        raise FtcInputError(f"{who}: expected {n} finite positions, got {qm.tolist()!r}")
    raise FtcInputError(f"observer: time must increase, got t = {stamps[k] * 1e-9!r} after "
                        f"{stamps[k - 1] * 1e-9!r}")

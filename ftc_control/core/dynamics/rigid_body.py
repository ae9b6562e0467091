"""Compiled rigid-body dynamics of a tree of revolute joints: the plant's integrator.

Why this exists beside Pinocchio: the plant integrates ``M(q) q̈ + h(q, q̇) = τ + τ_d`` with
classical RK4 at 10 kHz, four dynamics evaluations per substep. Calling ``pinocchio.aba`` from a
Python RK4 loop cost 18.7 µs per substep for the 7-joint Panda here (2.8 µs per call, the rest
is the Python around it), 0.93 s for 5 s of simulated time: the plant alone would use the whole
budget of issue 10 (``ftc sim`` of the Panda at 5x real time). These kernels run the whole
control period inside one compiled call (``bench/bench_urdf_sim.py`` measures both in one run).
Everything else (the controllers' and observers' models, parsing, model reduction, payloads)
is Pinocchio's, and the tests check these kernels against Pinocchio's CRBA, RNEA and ABA.

Conventions. Joint ``i`` (0-based, in Pinocchio's tree order, parents before children) has
parent ``parent[i]`` (-1: the fixed base), a fixed placement in its parent's frame
(rotation ``Rp[i]``: the joint frame's axes in parent coordinates; origin ``pp[i]``) and rotates
about the unit ``axis[i]`` of its own frame through that origin. Body ``i`` (the link after
joint ``i`` with everything rigidly attached to it) has mass ``mass[i]``, centre of mass
``com[i]`` and rotational inertia ``Ic[i]`` about the centre of mass, both in joint ``i``'s
frame. Units: m, kg, kg·m², rad, N·m; ``gravity`` is the acceleration of gravity in the base
frame (m/s², e.g. ``[0, 0, -9.81]``).

The bias follows eq. (10) with friction as in (49) and a constant torque offset::

    h(q, q̇) = C(q, q̇) q̇ + G(q) + f(q̇) + τ_o,   f_i = fv_i q̇_i + fc_i sgn(q̇_i)

(``sgn`` becomes ``sat(q̇_i / fs)`` with a velocity scale ``fs > 0``), and the joint-space
inertia is the bodies' plus the rotor inertia reflected to each joint, ``M(q) + diag(armature)``
(what ``ftc identify`` fits; Pinocchio's ``model.armature`` is the same term).

``C q̇ + G`` comes from the recursive Newton-Euler algorithm (velocities and accelerations
outward, forces inward; gravity as an upward acceleration of the base), ``M`` from the
composite-rigid-body algorithm, and ``q̈ = M^-1 (τ - h)`` from a Cholesky solve (Featherstone,
*Rigid Body Dynamics Algorithms*, Springer 2008, ch. 5-6).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class Tree(NamedTuple):
    """Arrays describing a revolute tree (see the module docstring); n joints.

    Attributes
    ----------
    parent : ndarray of int64, shape (n,)
    Rp : ndarray, shape (n, 3, 3)
    pp : ndarray, shape (n, 3)
    axis : ndarray, shape (n, 3)
    mass : ndarray, shape (n,)
    com : ndarray, shape (n, 3)
    Ic : ndarray, shape (n, 3, 3)
    gravity : ndarray, shape (3,)
    fv, fc : ndarray, shape (n,)
        Viscous (N·m·s/rad) and Coulomb (N·m) friction per joint.
    armature : ndarray, shape (n,)
        Rotor inertia reflected to each joint (kg·m²), added to the diagonal of M(q).
    offset : ndarray, shape (n,)
        Constant torque τ_o in h (N·m): what a torque sensor or a current reads at zero load.
    fs : float
        Velocity scale of the Coulomb term (rad/s): ``fc sat(q̇ / fs)``; 0 keeps ``fc sgn(q̇)``.
    """

    parent: np.ndarray
    Rp: np.ndarray
    pp: np.ndarray
    axis: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    Ic: np.ndarray
    gravity: np.ndarray
    fv: np.ndarray
    fc: np.ndarray
    armature: np.ndarray
    offset: np.ndarray
    fs: float = 0.0


@njit(cache=True)
def _rotations(tree: Tree, q: np.ndarray, R: np.ndarray) -> None:
    """R[i] = Rp[i] · Rot(axis[i], q[i]) (Rodrigues): joint frame i in its parent's axes."""
    n = q.shape[0]
    for i in range(n):
        kx, ky, kz = tree.axis[i, 0], tree.axis[i, 1], tree.axis[i, 2]
        s = math.sin(q[i])
        c = math.cos(q[i])
        t = 1.0 - c
        a00 = c + t * kx * kx
        a01 = t * kx * ky - s * kz
        a02 = t * kx * kz + s * ky
        a10 = t * kx * ky + s * kz
        a11 = c + t * ky * ky
        a12 = t * ky * kz - s * kx
        a20 = t * kx * kz - s * ky
        a21 = t * ky * kz + s * kx
        a22 = c + t * kz * kz
        for r in range(3):
            p0 = tree.Rp[i, r, 0]
            p1 = tree.Rp[i, r, 1]
            p2 = tree.Rp[i, r, 2]
            R[i, r, 0] = p0 * a00 + p1 * a10 + p2 * a20
            R[i, r, 1] = p0 * a01 + p1 * a11 + p2 * a21
            R[i, r, 2] = p0 * a02 + p1 * a12 + p2 * a22


@njit(cache=True, inline="always")
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
           ) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _rnea(tree: Tree, R: np.ndarray, v: np.ndarray, a: np.ndarray, gravity_on: bool,
          w: np.ndarray, dw: np.ndarray, acc: np.ndarray, f: np.ndarray, nm: np.ndarray,
          tau: np.ndarray) -> None:
    """Newton-Euler: tau = M(q) a + C(q, v) v + G(q) (G only if ``gravity_on``); no friction.

    ``w, dw, acc, f, nm`` are work arrays of shape (n, 3).
    """
    n = v.shape[0]
    g = tree.gravity
    for i in range(n):
        Ri = R[i]
        p0, p1, p2 = tree.pp[i, 0], tree.pp[i, 1], tree.pp[i, 2]
        par = tree.parent[i]
        if par < 0:
            wl0 = wl1 = wl2 = 0.0
            dl0 = dl1 = dl2 = 0.0
            if gravity_on:   # gravity as an upward acceleration of the base
                al0, al1, al2 = -g[0], -g[1], -g[2]
            else:
                al0 = al1 = al2 = 0.0
        else:
            wl0, wl1, wl2 = w[par, 0], w[par, 1], w[par, 2]
            dl0, dl1, dl2 = dw[par, 0], dw[par, 1], dw[par, 2]
            al0, al1, al2 = acc[par, 0], acc[par, 1], acc[par, 2]
        # acceleration of this joint's origin, parent axes: a + dw x p + w x (w x p)
        c0, c1, c2 = _cross(dl0, dl1, dl2, p0, p1, p2)
        e0, e1, e2 = _cross(wl0, wl1, wl2, p0, p1, p2)
        e0, e1, e2 = _cross(wl0, wl1, wl2, e0, e1, e2)
        t0 = al0 + c0 + e0
        t1 = al1 + c1 + e1
        t2 = al2 + c2 + e2
        # to this joint's axes: x_i = R^T x_parent
        ai0 = Ri[0, 0] * t0 + Ri[1, 0] * t1 + Ri[2, 0] * t2
        ai1 = Ri[0, 1] * t0 + Ri[1, 1] * t1 + Ri[2, 1] * t2
        ai2 = Ri[0, 2] * t0 + Ri[1, 2] * t1 + Ri[2, 2] * t2
        wp0 = Ri[0, 0] * wl0 + Ri[1, 0] * wl1 + Ri[2, 0] * wl2
        wp1 = Ri[0, 1] * wl0 + Ri[1, 1] * wl1 + Ri[2, 1] * wl2
        wp2 = Ri[0, 2] * wl0 + Ri[1, 2] * wl1 + Ri[2, 2] * wl2
        dp0 = Ri[0, 0] * dl0 + Ri[1, 0] * dl1 + Ri[2, 0] * dl2
        dp1 = Ri[0, 1] * dl0 + Ri[1, 1] * dl1 + Ri[2, 1] * dl2
        dp2 = Ri[0, 2] * dl0 + Ri[1, 2] * dl1 + Ri[2, 2] * dl2
        z0, z1, z2 = tree.axis[i, 0], tree.axis[i, 1], tree.axis[i, 2]
        qd = v[i]
        wi0 = wp0 + z0 * qd
        wi1 = wp1 + z1 * qd
        wi2 = wp2 + z2 * qd
        x0, x1, x2 = _cross(wp0, wp1, wp2, z0 * qd, z1 * qd, z2 * qd)
        di0 = dp0 + z0 * a[i] + x0
        di1 = dp1 + z1 * a[i] + x1
        di2 = dp2 + z2 * a[i] + x2
        w[i, 0], w[i, 1], w[i, 2] = wi0, wi1, wi2
        dw[i, 0], dw[i, 1], dw[i, 2] = di0, di1, di2
        acc[i, 0], acc[i, 1], acc[i, 2] = ai0, ai1, ai2
        # body: F = m a_com, N = Ic dw + w x (Ic w), moment about the joint origin
        m = tree.mass[i]
        cx, cy, cz = tree.com[i, 0], tree.com[i, 1], tree.com[i, 2]
        u0, u1, u2 = _cross(di0, di1, di2, cx, cy, cz)
        r0, r1, r2 = _cross(wi0, wi1, wi2, cx, cy, cz)
        r0, r1, r2 = _cross(wi0, wi1, wi2, r0, r1, r2)
        F0 = m * (ai0 + u0 + r0)
        F1 = m * (ai1 + u1 + r1)
        F2 = m * (ai2 + u2 + r2)
        Ic = tree.Ic[i]
        iw0 = Ic[0, 0] * wi0 + Ic[0, 1] * wi1 + Ic[0, 2] * wi2
        iw1 = Ic[1, 0] * wi0 + Ic[1, 1] * wi1 + Ic[1, 2] * wi2
        iw2 = Ic[2, 0] * wi0 + Ic[2, 1] * wi1 + Ic[2, 2] * wi2
        g0, g1, g2 = _cross(wi0, wi1, wi2, iw0, iw1, iw2)
        k0, k1, k2 = _cross(cx, cy, cz, F0, F1, F2)
        f[i, 0], f[i, 1], f[i, 2] = F0, F1, F2
        nm[i, 0] = Ic[0, 0] * di0 + Ic[0, 1] * di1 + Ic[0, 2] * di2 + g0 + k0
        nm[i, 1] = Ic[1, 0] * di0 + Ic[1, 1] * di1 + Ic[1, 2] * di2 + g1 + k1
        nm[i, 2] = Ic[2, 0] * di0 + Ic[2, 1] * di1 + Ic[2, 2] * di2 + g2 + k2
    for i in range(n - 1, -1, -1):   # children come after their parents
        tau[i] = (nm[i, 0] * tree.axis[i, 0] + nm[i, 1] * tree.axis[i, 1]
                  + nm[i, 2] * tree.axis[i, 2])
        par = tree.parent[i]
        if par >= 0:
            Ri = R[i]
            fp0 = Ri[0, 0] * f[i, 0] + Ri[0, 1] * f[i, 1] + Ri[0, 2] * f[i, 2]
            fp1 = Ri[1, 0] * f[i, 0] + Ri[1, 1] * f[i, 1] + Ri[1, 2] * f[i, 2]
            fp2 = Ri[2, 0] * f[i, 0] + Ri[2, 1] * f[i, 1] + Ri[2, 2] * f[i, 2]
            np0 = Ri[0, 0] * nm[i, 0] + Ri[0, 1] * nm[i, 1] + Ri[0, 2] * nm[i, 2]
            np1 = Ri[1, 0] * nm[i, 0] + Ri[1, 1] * nm[i, 1] + Ri[1, 2] * nm[i, 2]
            np2 = Ri[2, 0] * nm[i, 0] + Ri[2, 1] * nm[i, 1] + Ri[2, 2] * nm[i, 2]
            k0, k1, k2 = _cross(tree.pp[i, 0], tree.pp[i, 1], tree.pp[i, 2], fp0, fp1, fp2)
            f[par, 0] += fp0
            f[par, 1] += fp1
            f[par, 2] += fp2
            nm[par, 0] += np0 + k0
            nm[par, 1] += np1 + k1
            nm[par, 2] += np2 + k2


@njit(cache=True)
def _crba(tree: Tree, R: np.ndarray, mc: np.ndarray, h: np.ndarray, Io: np.ndarray,
          M: np.ndarray) -> None:
    """Composite rigid bodies: the joint-space inertia matrix M(q), shape (n, n).

    ``mc`` (n,), ``h`` (n, 3) and ``Io`` (n, 3, 3) are work arrays: mass, first moment and
    rotational inertia about the joint origin of each subtree, in the joint's frame.
    """
    n = mc.shape[0]
    for i in range(n):
        m = tree.mass[i]
        cx, cy, cz = tree.com[i, 0], tree.com[i, 1], tree.com[i, 2]
        mc[i] = m
        h[i, 0], h[i, 1], h[i, 2] = m * cx, m * cy, m * cz
        cc = cx * cx + cy * cy + cz * cz
        for r in range(3):
            for s in range(3):
                Io[i, r, s] = tree.Ic[i, r, s] - m * tree.com[i, r] * tree.com[i, s]
            Io[i, r, r] += m * cc
    for i in range(n - 1, -1, -1):
        z0, z1, z2 = tree.axis[i, 0], tree.axis[i, 1], tree.axis[i, 2]
        # unit angular acceleration about the axis, at rest: F = z x h, N = Io z
        F0, F1, F2 = _cross(z0, z1, z2, h[i, 0], h[i, 1], h[i, 2])
        N0 = Io[i, 0, 0] * z0 + Io[i, 0, 1] * z1 + Io[i, 0, 2] * z2
        N1 = Io[i, 1, 0] * z0 + Io[i, 1, 1] * z1 + Io[i, 1, 2] * z2
        N2 = Io[i, 2, 0] * z0 + Io[i, 2, 1] * z1 + Io[i, 2, 2] * z2
        M[i, i] = N0 * z0 + N1 * z1 + N2 * z2
        j = i
        while tree.parent[j] >= 0:
            Rj = R[j]
            a0 = Rj[0, 0] * F0 + Rj[0, 1] * F1 + Rj[0, 2] * F2
            a1 = Rj[1, 0] * F0 + Rj[1, 1] * F1 + Rj[1, 2] * F2
            a2 = Rj[2, 0] * F0 + Rj[2, 1] * F1 + Rj[2, 2] * F2
            b0 = Rj[0, 0] * N0 + Rj[0, 1] * N1 + Rj[0, 2] * N2
            b1 = Rj[1, 0] * N0 + Rj[1, 1] * N1 + Rj[1, 2] * N2
            b2 = Rj[2, 0] * N0 + Rj[2, 1] * N1 + Rj[2, 2] * N2
            k0, k1, k2 = _cross(tree.pp[j, 0], tree.pp[j, 1], tree.pp[j, 2], a0, a1, a2)
            F0, F1, F2 = a0, a1, a2
            N0, N1, N2 = b0 + k0, b1 + k1, b2 + k2
            j = tree.parent[j]
            Mji = N0 * tree.axis[j, 0] + N1 * tree.axis[j, 1] + N2 * tree.axis[j, 2]
            M[j, i] = Mji
            M[i, j] = Mji
        par = tree.parent[i]
        if par >= 0:   # add the subtree of i to its parent's: rotate, then shift the origin
            Ri = R[i]
            p0, p1, p2 = tree.pp[i, 0], tree.pp[i, 1], tree.pp[i, 2]
            m = mc[i]
            hr0 = Ri[0, 0] * h[i, 0] + Ri[0, 1] * h[i, 1] + Ri[0, 2] * h[i, 2]
            hr1 = Ri[1, 0] * h[i, 0] + Ri[1, 1] * h[i, 1] + Ri[1, 2] * h[i, 2]
            hr2 = Ri[2, 0] * h[i, 0] + Ri[2, 1] * h[i, 1] + Ri[2, 2] * h[i, 2]
            mc[par] += m
            h[par, 0] += hr0 + m * p0
            h[par, 1] += hr1 + m * p1
            h[par, 2] += hr2 + m * p2
            pv = (p0, p1, p2)
            hv = (hr0, hr1, hr2)
            pp_ = p0 * p0 + p1 * p1 + p2 * p2
            ph = p0 * hr0 + p1 * hr1 + p2 * hr2
            for r in range(3):
                for s in range(3):
                    acc = 0.0   # (R Io R^T)[r, s]
                    for u in range(3):
                        row = 0.0
                        for v in range(3):
                            row += Io[i, u, v] * Ri[s, v]
                        acc += Ri[r, u] * row
                    # parallel axis with first moment: m(|p|² E - p pᵀ) + 2(p·h)E - p hᵀ - h pᵀ
                    acc += -m * pv[r] * pv[s] - pv[r] * hv[s] - hv[r] * pv[s]
                    if r == s:
                        acc += m * pp_ + 2.0 * ph
                    Io[par, r, s] += acc
    for i in range(n):   # rotor inertia reflected to the joint
        M[i, i] += tree.armature[i]


@njit(cache=True)
def _cholesky_solve(M: np.ndarray, b: np.ndarray, L: np.ndarray, out: np.ndarray) -> bool:
    """Solve M x = b for symmetric positive definite M; False if M is not."""
    n = b.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    for i in range(n):          # L y = b
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):   # Lᵀ x = y
        s = out[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]
    return True


class _Work(NamedTuple):
    R: np.ndarray
    w: np.ndarray
    dw: np.ndarray
    acc: np.ndarray
    f: np.ndarray
    nm: np.ndarray
    mc: np.ndarray
    h: np.ndarray
    Io: np.ndarray
    M: np.ndarray
    L: np.ndarray
    zero: np.ndarray
    bias: np.ndarray
    rhs: np.ndarray


@njit(cache=True)
def _work(n: int) -> _Work:
    return _Work(np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)),
                 np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty((n, 3)),
                 np.empty((n, 3, 3)), np.zeros((n, n)), np.zeros((n, n)), np.zeros(n),
                 np.empty(n), np.empty(n))


@njit(cache=True)
def _friction(tree: Tree, v: np.ndarray, i: int) -> float:
    vi = v[i]
    if tree.fs > 0.0:
        sg = min(1.0, max(-1.0, vi / tree.fs))
    else:
        sg = 1.0 if vi > 0.0 else (-1.0 if vi < 0.0 else 0.0)
    return tree.fv[i] * vi + tree.fc[i] * sg + tree.offset[i]


@njit(cache=True)
def _accel(tree: Tree, q: np.ndarray, v: np.ndarray, tau: np.ndarray, wk: _Work,
           out: np.ndarray) -> bool:
    _rotations(tree, q, wk.R)
    _rnea(tree, wk.R, v, wk.zero, True, wk.w, wk.dw, wk.acc, wk.f, wk.nm, wk.bias)
    _crba(tree, wk.R, wk.mc, wk.h, wk.Io, wk.M)
    for i in range(q.shape[0]):
        wk.rhs[i] = tau[i] - wk.bias[i] - _friction(tree, v, i)
    return _cholesky_solve(wk.M, wk.rhs, wk.L, out)


@njit(cache=True)
def tree_mass(tree: Tree, q: np.ndarray) -> np.ndarray:
    """M(q) + diag(armature), shape (n, n), by composite rigid bodies."""
    n = q.shape[0]
    wk = _work(n)
    _rotations(tree, q, wk.R)
    _crba(tree, wk.R, wk.mc, wk.h, wk.Io, wk.M)
    return wk.M.copy()


@njit(cache=True)
def tree_inverse(tree: Tree, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """τ = (M(q) + diag(armature)) a + C(q, v) v + G(q) + f(v) + τ_o, shape (n,) (N·m)."""
    n = q.shape[0]
    wk = _work(n)
    _rotations(tree, q, wk.R)
    out = np.empty(n)
    _rnea(tree, wk.R, v, a, True, wk.w, wk.dw, wk.acc, wk.f, wk.nm, out)
    for i in range(n):
        out[i] += _friction(tree, v, i) + tree.armature[i] * a[i]
    return out


@njit(cache=True)
def tree_forward(tree: Tree, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """q̈ = M(q)^-1 (τ - h(q, v)), shape (n,) (rad/s²); NaN if M(q) is not positive definite."""
    n = q.shape[0]
    wk = _work(n)
    out = np.empty(n)
    if not _accel(tree, q, v, tau, wk, out):
        out[:] = np.nan
    return out


@njit(cache=True)
def tree_rk4(tree: Tree, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t0: float, dt: float,
             nsub: int, dist_amp: np.ndarray, dist_omega: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Integrate ``M q̈ + h = τ + τ_d(t)`` over one period with ZOH torque (the plant).

    ``τ_d = dist_amp sin(dist_omega t)`` (Section 5's disturbance, per joint); ``nsub`` classical
    RK4 steps of ``dt / nsub``, the same scheme as :func:`ftc_control.core.dynamics.model.two_link_rk4`.

    Parameters
    ----------
    q, v : ndarray, shape (n,)
        State at ``t0`` (rad, rad/s), in the tree's joint order.
    tau : ndarray, shape (n,)
        Torque held over the period (N·m).
    t0, dt : float
        Start and length of the period (s).

    Returns
    -------
    q, v : ndarray, shape (n,), at ``t0 + dt`` (NaN if M(q) stopped being positive definite).
    """
    n = q.shape[0]
    wk = _work(n)
    hstep = dt / nsub
    x = q.copy()
    y = v.copy()
    xs = np.empty(n)
    ys = np.empty(n)
    ta = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    v2 = np.empty(n)
    v3 = np.empty(n)
    v4 = np.empty(n)
    ok = True
    for k in range(nsub):
        t = t0 + k * hstep
        s0 = math.sin(dist_omega * t)
        sm = math.sin(dist_omega * (t + 0.5 * hstep))
        s1 = math.sin(dist_omega * (t + hstep))
        for i in range(n):
            ta[i] = tau[i] + dist_amp[i] * s0
        ok &= _accel(tree, x, y, ta, wk, k1)
        for i in range(n):
            xs[i] = x[i] + 0.5 * hstep * y[i]
            ys[i] = y[i] + 0.5 * hstep * k1[i]
            v2[i] = ys[i]
            ta[i] = tau[i] + dist_amp[i] * sm
        ok &= _accel(tree, xs, ys, ta, wk, k2)
        for i in range(n):
            xs[i] = x[i] + 0.5 * hstep * v2[i]
            ys[i] = y[i] + 0.5 * hstep * k2[i]
            v3[i] = ys[i]
        ok &= _accel(tree, xs, ys, ta, wk, k3)
        for i in range(n):
            xs[i] = x[i] + hstep * v3[i]
            ys[i] = y[i] + hstep * k3[i]
            v4[i] = ys[i]
            ta[i] = tau[i] + dist_amp[i] * s1
        ok &= _accel(tree, xs, ys, ta, wk, k4)
        for i in range(n):
            x[i] += hstep / 6.0 * (y[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
            y[i] += hstep / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if not ok:
        x[:] = np.nan
        y[:] = np.nan
    return x, y


# --- the same kernels in a model's own joint order ---------------------------------------------
# A URDF model's arrays are in the scenario's joint order; the tree's are in Pinocchio's. ``order``
# holds the tree index of each of the scenario's joints (UrdfModel.order): a permutation, so these
# compute exactly what the kernels above compute.

@njit(cache=True)
def to_tree(x: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``x`` (scenario order) in the tree's order: ``out[order[i]] = x[i]``."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[order[i]] = x[i]
    return out


@njit(cache=True)
def from_tree(x: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``x`` (tree order) in the scenario's order: ``out[i] = x[order[i]]``."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = x[order[i]]
    return out


@njit(cache=True)
def ordered_inverse(tree: Tree, order: np.ndarray, q: np.ndarray, v: np.ndarray,
                    a: np.ndarray) -> np.ndarray:
    """:func:`tree_inverse` with q, v, a and τ in the scenario's order (N·m), shape (n,)."""
    return from_tree(tree_inverse(tree, to_tree(q, order), to_tree(v, order),
                                  to_tree(a, order)), order)


@njit(cache=True)
def ordered_forward(tree: Tree, order: np.ndarray, q: np.ndarray, v: np.ndarray,
                    tau: np.ndarray) -> np.ndarray:
    """:func:`tree_forward` with q, v, τ and q̈ in the scenario's order (rad/s²), shape (n,)."""
    return from_tree(tree_forward(tree, to_tree(q, order), to_tree(v, order),
                                  to_tree(tau, order)), order)


@njit(cache=True)
def ordered_rk4(tree: Tree, order: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                t0: float, dt: float, nsub: int, dist_amp: np.ndarray, dist_omega: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`tree_rk4` with every array in the scenario's order."""
    qo, vo = tree_rk4(tree, to_tree(q, order), to_tree(v, order), to_tree(tau, order), t0, dt,
                      nsub, to_tree(dist_amp, order), dist_omega)
    return from_tree(qo, order), from_tree(vo, order)

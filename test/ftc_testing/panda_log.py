"""A simulated Panda log with torques: a known "true" robot that differs from the URDF.

The true robot is example-robot-data's Panda with changed inertials (masses and inertias
scaled per link, a 0.6 kg tool in the hand), viscous and Coulomb friction, rotor inertia
(armature) and torque-sensor offsets. It follows a Fourier excitation (5 harmonics of
0.1 Hz per joint, inside the joint and velocity limits); its torque is the true model's
inverse dynamics (Pinocchio's RNEA with its armature, plus friction and offset), measured
with white noise, and its positions are quantized by an encoder and noisy. Nothing of the
identification is used to make it: the regressor's fit must find this robot.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftc_control.core.dynamics.urdf import (Inertial, ModelChanges, build_urdf_model,
                                            resolve_package_uri)

PANDA_URI = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
LINKS = tuple(f"panda_link{i}" for i in range(1, 8))
#: The true robot's differences from the URDF.
MASS_SCALE = (1.08, 0.93, 1.12, 0.9, 1.15, 0.88, 1.1)
INERTIA_SCALE = (1.2, 0.85, 1.1, 1.25, 0.8, 1.3, 0.9)
VISCOUS = (0.6, 0.5, 0.55, 0.45, 0.2, 0.15, 0.1)
COULOMB = (0.8, 0.7, 0.6, 0.65, 0.3, 0.25, 0.2)
ARMATURE = (0.3, 0.3, 0.25, 0.25, 0.1, 0.1, 0.08)
OFFSET = (0.4, -0.6, 0.3, 0.5, -0.2, 0.15, -0.1)
TOOL = Inertial(0.6, (0.0, 0.02, 0.05), (0.002, 0.0, 0.0, 0.002, 0.0, 0.001))


def urdf_text() -> str:
    """example-robot-data's panda.urdf."""
    return resolve_package_uri(PANDA_URI).read_text()


def nominal_model():  # noqa: ANN201
    """The URDF's Panda, no friction: the identification's prior."""
    z = (0.0,) * 7
    return build_urdf_model(urdf_text(), "panda.urdf", JOINTS,
                            ModelChanges(viscous_friction=z, coulomb_friction=z))


def true_model(*, friction: bool = True, armature: bool = True, offset: bool = True):  # noqa: ANN201
    """The simulated robot (see the module docstring)."""
    z = (0.0,) * 7
    return build_urdf_model(urdf_text(), "panda (true)", JOINTS, ModelChanges(
        links=LINKS, mass_scale=MASS_SCALE, inertia_scale=INERTIA_SCALE,
        payload_link="panda_hand", payload=TOOL,
        viscous_friction=VISCOUS if friction else z, coulomb_friction=COULOMB if friction else z,
        armature=ARMATURE if armature else z, torque_offset=OFFSET if offset else z))


def excitation(t: np.ndarray, seed: int = 0, scale: float = 1.0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A Fourier excitation of the 7 joints: q, q̇, q̈ of shape (N, 7), inside the Panda's
    limits (centre of each range, 35 % of its half-width) and below 1.5 rad/s."""
    model = nominal_model()
    rng = np.random.default_rng(seed)
    w0 = 2 * np.pi * 0.1
    k = np.arange(1, 6)
    mid = 0.5 * (model.lower + model.upper)
    half = 0.5 * (model.upper - model.lower)
    q = np.empty((t.size, 7))
    v = np.empty_like(q)
    a = np.empty_like(q)
    for j in range(7):
        ca, cb = rng.normal(size=5) / k, rng.normal(size=5) / k
        s, c = np.sin(np.outer(t, k * w0)), np.cos(np.outer(t, k * w0))
        pos = s @ ca + c @ cb
        vel = (c @ (ca * k * w0)) - (s @ (cb * k * w0))
        acc = -(s @ (ca * (k * w0) ** 2)) - (c @ (cb * (k * w0) ** 2))
        gain = min(0.35 * half[j] / np.max(np.abs(pos)), 1.5 / np.max(np.abs(vel))) * scale
        q[:, j] = mid[j] + gain * pos
        v[:, j] = gain * vel
        a[:, j] = gain * acc
    return q, v, a


@dataclass(frozen=True)
class PandaLog:
    """A simulated log: time, measured q and τ, and the truth beside them."""

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    q_true: np.ndarray
    v_true: np.ndarray
    a_true: np.ndarray
    tau_true: np.ndarray
    tau_noise: float
    q_quantum: float


def panda_log(duration: float = 30.0, rate: float = 1000.0, *, seed: int = 0,
              tau_noise: float = 0.05, counts_per_rev: int = 2 ** 18,
              q_noise: float = 2e-5, model=None) -> PandaLog:  # noqa: ANN001
    """The true robot on the excitation, sampled at ``rate``: τ measured with white noise of
    ``tau_noise`` N·m, q quantized to ``counts_per_rev`` and with noise ``q_noise`` rad."""
    truth = true_model() if model is None else model
    t = np.arange(int(duration * rate)) / rate
    q, v, a = excitation(t, seed)
    tau = np.array([truth.inverse(q[k], v[k], a[k]) for k in range(t.size)])
    rng = np.random.default_rng(seed + 1)
    quantum = 2 * np.pi / counts_per_rev
    qm = np.round((q + rng.normal(0.0, q_noise, q.shape)) / quantum) * quantum
    taum = tau + rng.normal(0.0, tau_noise, tau.shape)
    return PandaLog(t, qm, taum, q, v, a, tau, tau_noise, quantum)


def varied_model(seed: int, *, inertia: float = 0.2, friction: float = 1.0,
                 offset: float = 0.5):  # noqa: ANN201
    """A Panda that differs from the URDF by drawn amounts: masses ±inertia/2 and inertias
    ±inertia per link (uniform), a 0.3-0.8 kg tool, link-side friction up to ``friction`` x
    (0.1 N·m·s/rad viscous, 0.3 N·m Coulomb), torque-sensor offsets up to ±``offset`` N·m."""
    rng = np.random.default_rng(seed)
    tool = Inertial(float(rng.uniform(0.3, 0.8)), (0.0, 0.0, float(rng.uniform(0.02, 0.1))),
                    (0.002, 0.0, 0.0, 0.002, 0.0, 0.001))
    return build_urdf_model(urdf_text(), f"panda (varied {seed})", JOINTS, ModelChanges(
        links=LINKS, mass_scale=tuple(1 + rng.uniform(-inertia / 2, inertia / 2, 7)),
        inertia_scale=tuple(1 + rng.uniform(-inertia, inertia, 7)),
        payload_link="panda_hand", payload=tool,
        viscous_friction=tuple(friction * rng.uniform(0.0, 0.1, 7)),
        coulomb_friction=tuple(friction * rng.uniform(0.0, 0.3, 7)),
        torque_offset=tuple(rng.uniform(-offset, offset, 7))))


@dataclass(frozen=True)
class HostPandaLog:
    """A 1 kHz Panda stream as a host logs it (R rows): host stamps, repeated rows, lost
    ticks; measured positions and link-side torques, and the true velocity of each row."""

    stamp: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    v_true: np.ndarray
    tick: np.ndarray


def host_panda_log(seed: int, duration: float = 20.0, *, model=None,  # noqa: ANN001
                   counts_per_rev: int = 2 ** 19, q_noise: float = 5e-6,
                   tau_noise: float = 0.05, scale: float = 1.0) -> HostPandaLog:
    """The robot ``model`` (default :func:`varied_model` of ``seed``) on a Fourier excitation
    (:func:`excitation`, times ``scale``), sampled on a 1 kHz tick, stamped by a host
    (test/ftc_testing/host_stamps.py: delays 0.05-3 ms, 5 % of ticks lost, 5 % of rows
    written twice); positions through an encoder of ``counts_per_rev`` with noise
    ``q_noise`` rad, torques with noise ``tau_noise`` N·m."""
    from ftc_testing.host_stamps import host_log

    truth = varied_model(seed) if model is None else model
    t = np.arange(int(duration * 1000)) / 1000.0
    q, v, a = excitation(t, seed, scale)
    tau = np.array([truth.inverse(q[k], v[k], a[k]) for k in range(t.size)])
    rng = np.random.default_rng(seed + 100)
    quantum = 2 * np.pi / counts_per_rev
    qm = np.round((q + rng.normal(0.0, q_noise, q.shape)) / quantum) * quantum
    taum = tau + rng.normal(0.0, tau_noise, tau.shape)
    rows = host_log(t, rng)
    return HostPandaLog(rows.stamp, qm[rows.tick], taum[rows.tick], v[rows.tick], rows.tick)


@dataclass(frozen=True)
class MadeLog:
    """A log of a robot that differs from its URDF, as a driver would write it (R rows),
    and the truth beside it.

    Attributes
    ----------
    stamp : ndarray, shape (R,)
        The log's stamps [s] (exact ticks, or host stamps with jitter and repeated rows).
    q, tau : ndarray, shape (R, n)
        Measured positions (quantized, noisy) and torques (noisy).
    joints : tuple of str
    truth, nominal : UrdfModel
        The true robot and the URDF's (the prior).
    q_true, v_true, a_true, tau_true : ndarray, shape (N, n)
        The true motion and torque on every tick.
    """

    stamp: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    joints: tuple[str, ...]
    truth: object
    nominal: object
    q_true: np.ndarray
    v_true: np.ndarray
    a_true: np.ndarray
    tau_true: np.ndarray


def fourier(t: np.ndarray, lower: np.ndarray, upper: np.ndarray, *, base_hz: float,
            harmonics: int = 5, seed: int = 0, vmax: float = 1.5
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A Fourier excitation of ``harmonics`` multiples of ``base_hz`` per joint (top
    frequency ``harmonics x base_hz``), inside 35 % of each range's half-width and below
    ``vmax`` rad/s: q, q̇, q̈ of shape (N, n)."""
    rng = np.random.default_rng(seed)
    w0 = 2 * np.pi * base_hz
    k = np.arange(1, harmonics + 1)
    mid = 0.5 * (lower + upper)
    half = 0.5 * (upper - lower)
    n = lower.size
    q, v, a = (np.empty((t.size, n)) for _ in range(3))
    s, c = np.sin(np.outer(t, k * w0)), np.cos(np.outer(t, k * w0))
    for j in range(n):
        ca, cb = rng.normal(size=harmonics) / k, rng.normal(size=harmonics) / k
        pos = s @ ca + c @ cb
        vel = (c @ (ca * k * w0)) - (s @ (cb * k * w0))
        acc = -(s @ (ca * (k * w0) ** 2)) - (c @ (cb * (k * w0) ** 2))
        gain = min(0.35 * half[j] / np.max(np.abs(pos)), vmax / np.max(np.abs(vel)))
        q[:, j], v[:, j], a[:, j] = mid[j] + gain * pos, gain * vel, gain * acc
    return q, v, a


def made_log(*, rate: float = 1000.0, duration: float = 20.0,
             joints: tuple[str, ...] = ("panda_joint2", "panda_joint4", "panda_joint6"),
             base_hz: float = 0.1, harmonics: int = 5, jitter: bool = False,
             repeat: float = 0.0, counts_per_rev: int = 2 ** 18, q_noise: float = 2e-5,
             tau_noise: float = 0.05, seed: int = 0) -> MadeLog:
    """A Panda of ``joints`` (the others locked), true model :func:`true_model`'s changes
    (inertials, tool, friction, armature, offsets of those joints), on :func:`fourier`,
    sampled on a tick of ``rate``; positions through an encoder of ``counts_per_rev`` with
    noise ``q_noise`` rad, torques with noise ``tau_noise`` N·m. ``jitter``: stamped by a
    host (ftc_testing.host_stamps: delays 0.05-3 ms, 5 % of the ticks lost, ``repeat`` of
    the rows written twice under a new stamp); else the exact ticks."""
    from ftc_testing.host_stamps import host_log

    idx = [JOINTS.index(j) for j in joints]
    z = (0.0,) * len(joints)
    pick = lambda x: tuple(x[i] for i in idx)  # noqa: E731
    truth = build_urdf_model(urdf_text(), "panda (true)", joints, ModelChanges(
        links=LINKS, mass_scale=MASS_SCALE, inertia_scale=INERTIA_SCALE,
        payload_link="panda_hand", payload=TOOL, viscous_friction=pick(VISCOUS),
        coulomb_friction=pick(COULOMB), armature=pick(ARMATURE), torque_offset=pick(OFFSET)))
    nominal = build_urdf_model(urdf_text(), "panda.urdf", joints,
                               ModelChanges(viscous_friction=z, coulomb_friction=z))
    t = np.arange(int(duration * rate)) / rate
    q, v, a = fourier(t, nominal.lower, nominal.upper, base_hz=base_hz, harmonics=harmonics,
                      seed=seed)
    tau = np.array([truth.inverse(q[k], v[k], a[k]) for k in range(t.size)])
    rng = np.random.default_rng(seed + 1)
    quantum = 2 * np.pi / counts_per_rev
    qm = np.round((q + rng.normal(0.0, q_noise, q.shape)) / quantum) * quantum
    taum = tau + rng.normal(0.0, tau_noise, tau.shape)
    if jitter:
        rows = host_log(t, rng, repeat=repeat)
        return MadeLog(rows.stamp, qm[rows.tick], taum[rows.tick], joints, truth, nominal,
                       q, v, a, tau)
    return MadeLog(t, qm, taum, joints, truth, nominal, q, v, a, tau)


#: Logs the cutoff choice of ftc identify must handle (test_identification.py and
#: bench/eval_identify_cutoff.py): rate, excitation (base frequency of 5 harmonics: 0.1 Hz
#: tops out at 0.5 Hz, 0.4 Hz at 2 Hz), host stamps with jitter and repeated rows, encoder
#: counts (default 2^18, with 2e-5 rad of noise).
CUTOFF_CASES = {
    "100Hz-slow": dict(rate=100.0, duration=30.0, base_hz=0.1),
    "100Hz-fast-coarse": dict(rate=100.0, duration=30.0, base_hz=0.4, counts_per_rev=2 ** 14),
    "250Hz-jitter-repeats-coarse": dict(rate=250.0, duration=20.0, base_hz=0.2, jitter=True,
                                        repeat=0.1, counts_per_rev=2 ** 14),
    # the case: 1 kHz, a jittery host clock, repeated rows dropped, motion < 0.5 Hz
    "1kHz-slow-jitter-repeats": dict(rate=1000.0, duration=12.0, base_hz=0.1, jitter=True,
                                     repeat=0.05),
    "1kHz-fast-jitter-repeats": dict(rate=1000.0, duration=12.0, base_hz=0.4, jitter=True,
                                     repeat=0.05),
    "1kHz-slow-quantized": dict(rate=1000.0, duration=12.0, base_hz=0.1,
                                counts_per_rev=2 ** 13, q_noise=0.0),
}

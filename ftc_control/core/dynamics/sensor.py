"""Sensor emulation for the plant simulator: quantization, noise, stamp jitter.

A sample is taken at the true instant ``t_k + j_k`` (``j_k`` uniform in
±``stamp_jitter``) and stamped with that true instant, so a consumer that uses the
stamps sees the jitter only as non-uniform steps. The measured position is the true
position plus Gaussian noise, then quantized to whole encoder counts (mid-tread:
rounded to the nearest count), as an encoder read through a noisy analog stage.

Randomness comes only from the ``numpy.random.Generator`` passed in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numba import njit

from ftc_control.core.spec import ParamSpec
from ftc_control.errors import FtcInputError, FtcParameterError

__all__ = ["SensorConfig", "SENSOR_PARAMS", "quantize", "sample_instants", "measure",
           "sample_trajectory"]

#: Parameter table for the plant simulator's sensor block (names under ``sensor.``).
SENSOR_PARAMS = (
    ParamSpec("sensor.counts_per_rev", "int", 0,
              "encoder counts per revolution for position quantization; 0 = no quantization",
              low=0),
    ParamSpec("sensor.noise_std", "double", 0.0,
              "standard deviation of additive Gaussian position noise [rad]", low=0.0),
    ParamSpec("sensor.stamp_jitter", "double", 0.0,
              "sampling instants jitter uniformly in +-this around the nominal ones [s]; "
              "stamps carry the true instants", low=0.0),
)


@dataclass(frozen=True)
class SensorConfig:
    """Sensor model.

    Parameters
    ----------
    counts_per_rev : int
        Encoder counts per revolution (2π rad), >= 0; 0 disables quantization.
    noise_std : float
        Standard deviation of the additive position noise [rad], >= 0.
    stamp_jitter : float
        Half-width of the uniform sampling-instant jitter [s], >= 0.
    """

    counts_per_rev: int = 0
    noise_std: float = 0.0
    stamp_jitter: float = 0.0

    def __post_init__(self) -> None:
        c = self.counts_per_rev
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 0:
            raise FtcParameterError("counts_per_rev", f"expected an integer >= 0, got {c!r}")
        object.__setattr__(self, "counts_per_rev", int(c))
        for name in ("noise_std", "stamp_jitter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise FtcParameterError(name, f"expected a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> "SensorConfig":
        """Build from flat ``sensor.*`` parameters (see :data:`SENSOR_PARAMS`)."""
        vals = {s.name: s.check(params[s.name]) if s.name in params else s.default
                for s in SENSOR_PARAMS}
        return cls(vals["sensor.counts_per_rev"], vals["sensor.noise_std"],
                   vals["sensor.stamp_jitter"])

    @property
    def quantum(self) -> float:
        """Position resolution [rad] (0 without quantization)."""
        return 0.0 if self.counts_per_rev == 0 else 2.0 * math.pi / self.counts_per_rev


@njit(cache=True)
def round_to_quantum(q: np.ndarray, quantum: float) -> np.ndarray:
    """``round(q / Δ) · Δ`` (halves to even), shape (n,): the quantization of
    :func:`quantize`, which the compiled closed loop calls too."""
    return np.round(q / quantum) * quantum


def quantize(q: Any, counts_per_rev: int) -> np.ndarray:
    """Round positions to whole encoder counts.

    Parameters
    ----------
    q : array_like
        Positions [rad].
    counts_per_rev : int
        Counts per revolution, > 0 (0 returns a copy of ``q``).

    Returns
    -------
    numpy.ndarray
        ``round(q / Δ) · Δ`` with ``Δ = 2π / counts_per_rev``, same shape as ``q``.
    """
    qv = np.array(q, dtype=np.float64)
    if counts_per_rev == 0:
        return qv
    if isinstance(counts_per_rev, bool) or not isinstance(counts_per_rev, (int, np.integer)) \
            or counts_per_rev < 0:
        raise FtcParameterError("counts_per_rev",
                                f"expected an integer >= 0, got {counts_per_rev!r}")
    quantum = 2.0 * math.pi / counts_per_rev
    return round_to_quantum(qv.reshape(-1), quantum).reshape(qv.shape)


def sample_instants(config: SensorConfig, t_nominal: Any,
                    rng: np.random.Generator) -> np.ndarray:
    """True sampling instants ``t_k + j_k``, ``j_k ~ U(-jitter, +jitter)``.

    Parameters
    ----------
    config : SensorConfig
    t_nominal : array_like, shape (N,)
        Strictly increasing nominal instants [s].
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray, shape (N,)
        Strictly increasing true instants [s] (the stamps to publish).

    Raises
    ------
    FtcParameterError
        ``stamp_jitter`` not below half the smallest nominal step (the order of the
        samples could change).
    """
    tn = np.asarray(t_nominal, dtype=np.float64)
    if tn.ndim != 1:
        raise FtcInputError(f"t_nominal: expected shape (N,), got {tn.shape}")
    if config.stamp_jitter == 0.0:
        return tn.copy()
    if tn.size > 1:
        min_step = float(np.min(np.diff(tn)))
        if not config.stamp_jitter < 0.5 * min_step:
            raise FtcParameterError(
                "stamp_jitter", f"expected less than half the smallest step "
                                f"({0.5 * min_step:g} s), got {config.stamp_jitter!r}")
    return tn + rng.uniform(-config.stamp_jitter, config.stamp_jitter, size=tn.shape)


def measure(config: SensorConfig, q_true: Any, rng: np.random.Generator) -> np.ndarray:
    """Measured positions: true + Gaussian noise, then quantized.

    Parameters
    ----------
    config : SensorConfig
    q_true : array_like, shape (N, n) or (n,)
        True positions at the sampling instants [rad].
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray
        Same shape as ``q_true`` [rad].
    """
    q = np.array(q_true, dtype=np.float64)
    if config.noise_std > 0.0:
        q = q + rng.normal(0.0, config.noise_std, size=q.shape)
    return quantize(q, config.counts_per_rev)


def sample_trajectory(config: SensorConfig, t_nominal: Any,
                      trajectory: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                      rng: np.random.Generator
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample a known trajectory through the sensor.

    Parameters
    ----------
    config : SensorConfig
    t_nominal : array_like, shape (N,)
        Nominal sampling instants [s].
    trajectory : callable
        ``trajectory(t) -> (q, v)`` with arrays of shape (N, n) [rad, rad/s].
    rng : numpy.random.Generator

    Returns
    -------
    t : numpy.ndarray, shape (N,)
        Stamps = true sampling instants [s].
    q_meas : numpy.ndarray, shape (N, n)
        Measured positions [rad].
    q_true, v_true : numpy.ndarray, shape (N, n)
        True positions [rad] and velocities [rad/s] at ``t``.
    """
    t = sample_instants(config, t_nominal, rng)
    q_true, v_true = trajectory(t)
    return t, measure(config, q_true, rng), np.asarray(q_true), np.asarray(v_true)

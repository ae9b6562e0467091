"""Reference trajectories q_d(t) with their first and second derivatives.

Section 5 tracks ``q_d1 = q_d2 = sin(2π t)``; :class:`SineReference` generalizes it to
``q_d = offset + A sin(2π f t + φ)`` per joint.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numba import njit

from ftc_control.errors import FtcParameterError


@njit(cache=True)
def sine_reference(amp: np.ndarray, freq_hz: float, phase: np.ndarray, offset: np.ndarray,
                   t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_d, q̇_d, q̈_d of ``offset + amp sin(2π f t + phase)``; each shape (n,), rad, rad/s, rad/s²."""
    w = 2.0 * np.pi * freq_hz
    arg = w * t + phase
    s = np.sin(arg)
    c = np.cos(arg)
    return offset + amp * s, amp * w * c, -amp * w * w * s


@dataclass(frozen=True, eq=False)
class SineReference:
    """``q_d(t) = offset + amplitude sin(2π frequency t + phase)``, per joint.

    Parameters
    ----------
    amplitude : sequence of n floats (rad)
    frequency : float (Hz), >= 0
    phase : sequence of n floats (rad)
    offset : sequence of n floats (rad)
    """

    amplitude: Sequence[float]
    frequency: float = 1.0
    phase: Sequence[float] | None = None
    offset: Sequence[float] | None = None
    _arrays: tuple[np.ndarray, np.ndarray, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        amp = np.asarray(self.amplitude, dtype=float)
        n = amp.shape[0] if amp.ndim == 1 else -1
        if amp.ndim != 1 or not np.all(np.isfinite(amp)):
            raise FtcParameterError("reference.amplitude",
                                    f"expected a list of finite numbers, got {self.amplitude!r}")
        if not (np.isfinite(self.frequency) and self.frequency >= 0.0):
            raise FtcParameterError("reference.frequency",
                                    f"expected a finite value >= 0 Hz, got {self.frequency!r}")
        arrays = [amp]
        for name, val in (("phase", self.phase), ("offset", self.offset)):
            arr = np.zeros(n) if val is None else np.asarray(val, dtype=float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise FtcParameterError(f"reference.{name}",
                                        f"expected {n} finite values, got {val!r}")
            arrays.append(arr)
        object.__setattr__(self, "_arrays", tuple(arrays))

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self._arrays[0].shape[0])

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, q̇_d, q̈_d) at time ``t`` (s), each shape (n,)."""
        amp, phase, offset = self._arrays
        return sine_reference(amp, float(self.frequency), phase, offset, float(t))

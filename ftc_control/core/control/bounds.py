"""Bounds the paper's gain conditions need, computed from a scenario's models.

Remark 4 asks ``k3_i > d``, ``d`` bounding ``w = M0(q)^-1 ρ`` (41): the acceleration that the
controller's model misses, from the model error ρ of (39) and the disturbance. Remark 6 asks
``L2 > f+`` (``L3`` for (43)), ``f+`` bounding the observer's model error F̃ of (46), which near
the reference (``p̂2 ≈ q̇``) is the same ``w``. Along a reference trajectory the actual arm
needs ``τ* = M(q_d) q̈_d + h(q_d, q̇_d) - τ_d(t)``; the nominal model predicts from it
``M0^-1 (τ* - h0)``, and the difference to ``q̈_d`` is ``w``.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ftc_control.core.dynamics.model import RobotModel


def model_error_bound(plant: RobotModel, nominal: RobotModel,
                      reference: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]],
                      dist_amp: np.ndarray, dist_omega: float, *, duration: float,
                      step: float = 1e-3) -> np.ndarray:
    """``max_t |w_i(t)|`` per joint along the reference (rad/s²).

    Parameters
    ----------
    plant, nominal : RobotModel
        The actual arm and the controller's (observer's) model.
    reference : callable
        ``t -> (q_d, q̇_d, q̈_d)``, each shape (n,).
    dist_amp : ndarray, shape (n,)
        Disturbance amplitude (N·m), ``τ_d = dist_amp sin(dist_omega t)``.
    dist_omega : float
        rad/s.
    duration, step : float
        Time span and sampling of the search (s).

    Returns
    -------
    ndarray, shape (n,)
    """
    worst = np.zeros(plant.n_joints)
    amp = np.asarray(dist_amp, dtype=float)
    for t in np.arange(0.0, duration + 0.5 * step, step):
        qd, vd, ad = reference(float(t))
        tau = plant.inverse(qd, vd, ad) - amp * np.sin(dist_omega * t)
        w = ad - nominal.forward(qd, vd, tau)
        worst = np.maximum(worst, np.abs(w))
    return worst


"""Sig (9), sgn and sat (48) against their definitions."""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.functions import sat, sgn, sig


@pytest.mark.parametrize("alpha", [0.1, 0.4, 0.7, 0.8, 1.0, 1.5])
def test_sig_matches_definition(alpha: float) -> None:
    x = np.random.default_rng(0).normal(size=200) * 3
    x[:3] = [0.0, -0.0, 1e-300]
    expected = np.abs(x) ** alpha * np.sign(x)
    np.testing.assert_allclose(sig(x, alpha), expected, rtol=1e-14, atol=0)


def test_sig_is_odd_and_homogeneous() -> None:
    x = np.linspace(-2, 2, 41)
    np.testing.assert_allclose(sig(-x, 0.7), -sig(x, 0.7))
    # Sig(εx)^α = ε^α Sig(x)^α, the homogeneity behind (34)
    np.testing.assert_allclose(sig(3.0 * x, 0.7), 3.0 ** 0.7 * sig(x, 0.7), rtol=1e-13)


def test_sat_boundary_layer() -> None:
    x = np.array([-1.0, -0.05, -0.01, 0.0, 0.02, 0.05, 3.0])
    np.testing.assert_allclose(sat(x, 0.05), [-1.0, -1.0, -0.2, 0.0, 0.4, 1.0, 1.0])
    # δ -> 0 gives sgn, and δ <= 0 is sgn itself
    np.testing.assert_array_equal(sat(x, 0.0), sgn(x))
    np.testing.assert_array_equal(sat(x, 1e-12), np.sign(x))

"""RunData.metrics with a velocity estimate that covers all, some, one or none of the samples."""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.report.data import RunData

N = 301                      # 0 ... 3 s at 100 Hz; the steady window starts at 1 s


def run(p2_rows: np.ndarray) -> RunData:
    t = np.arange(N) * 0.01
    q = np.column_stack([np.sin(t), 0.5 * np.cos(t)])
    v = np.column_stack([np.cos(t), -0.5 * np.sin(t)])
    p2 = v + np.column_stack([0.1 * np.ones(N), -0.2 * np.ones(N)])   # constant estimation error
    p2[~p2_rows] = np.nan
    return RunData(t, q, v, q * 0.9, v, p2, np.ones((N, 2)), ["j1", "j2"], "test")


@pytest.mark.parametrize("kept, expected", [
    (np.ones(N, bool), [0.1, 0.2]),                       # all: the constant error
    (np.arange(N) % 3 == 0, [0.1, 0.2]),                  # a third: the same error
    (np.arange(N) == 200, [None, None]),                  # one sample: no RMS to speak of
    (np.zeros(N, bool), [None, None]),                    # none
])
def test_velocity_error_uses_the_samples_that_have_an_estimate(kept: np.ndarray,
                                                              expected: list) -> None:
    m = run(kept).metrics()
    for joint, want in zip(["j1", "j2"], expected):
        got = m["joints"][joint]["rms_velocity_error_rad_s"]
        if want is None:
            assert got is None
        else:
            assert got == pytest.approx(want, rel=1e-12)
        e = m["joints"][joint]["rms_tracking_error_rad"]       # over every sample regardless
        t = np.arange(N) * 0.01
        qj = np.sin(t) if joint == "j1" else 0.5 * np.cos(t)
        assert e == pytest.approx(np.sqrt(np.mean((0.1 * qj[t >= 1.0 - 1e-12]) ** 2)), rel=1e-12)
    if kept.all():
        assert "velocity_estimate_samples" not in m
    else:
        assert m["velocity_estimate_samples"] == int(kept.sum())

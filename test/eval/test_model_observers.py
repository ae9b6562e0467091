"""Model-based observers with ``ftc tune-observer`` on logs with torques.

UR10e (real data): the Kalman filter with the identified model's acceleration as input
(config/ur10e_identified.yaml, tuned with ``--model-input`` on the 50 s file's positions and
drive gain x current), scored on the two other files against actual_qd: no worse than the
model-free Kalman filter of config/ur10e_kalman.yaml; the backward difference beside them.

Panda (simulation, test/ftc_testing/panda_log.py): a robot whose true model differs from the
URDF's (inertials, a tool, friction, torque-sensor offsets), 1 kHz ticks stamped by a host.
config/panda_observer.yaml against the model-free observers and the earlier (27) file, and the
filter re-tuned with ``--model-input`` no worse than the model-free one re-tuned on the log.
"""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from ftc_control.core.observers import baselines
from ftc_control.core.simulation.scenario import config_dir, node_section, read_params_file
from ftc_control.offline_observation import (CsvColumns, load_csv, load_observer_settings,
                                             observe)
from ftc_control.offline_observation.estimate import settings_from_values
from ftc_control.offline_observation.tuning import tune_file, write_tuned_params
from ftc_testing import panda_log as PL

UR = "ur10e-mamedov2020"
GAINS = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])


def _held(est, n_in: int) -> np.ndarray:  # noqa: ANN001
    at = np.searchsorted(est.samples, np.arange(n_in), side="right") - 1
    return est.p2[np.maximum(at, 0)]


def test_ur10e_identified_model_in_the_kalman_filter(shared_data, tmp_path) -> None:  # noqa: ANN001
    ident = config_dir() / "ur10e_identified.yaml"
    settings = load_observer_settings(ident)
    done = tune_file(shared_data / UR / "ur-20_02_12-50sec_12harm.csv", settings,
                     csv=CsvColumns(position_cols=list(range(1, 7)),
                                    effort_cols=list(range(13, 19))),
                     model_based=True, effort_scale=GAINS)
    out = tmp_path / "ur10e_model_kalman.yaml"
    write_tuned_params(out, done, read_params_file(ident), model_input=True)
    model_based = load_observer_settings(out)
    assert model_based.nominal is not None and model_based.params["kalman.model_input"]
    free = load_observer_settings(config_dir() / "ur10e_kalman.yaml")
    sums = {"bd": 0.0, "free": 0.0, "model": 0.0}
    for name in ("ur-20_01_17-ptp_10_points.csv", "ur-20_01_22-joint_1.csv"):
        log = load_csv(shared_data / UR / name, position_cols=range(1, 7),
                       velocity_cols=range(7, 13), effort_cols=range(13, 19))
        mask = np.arange(log.t.size) > 0
        e_bd = baselines.rms(baselines.backward_difference(log.t, log.q) - log.v, mask)
        e_free = baselines.rms(_held(observe(free, log.t, log.q), log.t.size) - log.v, mask)
        est = observe(model_based, log.t, log.q, effort=log.effort * GAINS)
        e_model = baselines.rms(_held(est, log.t.size) - log.v, mask)
        assert np.sqrt(np.sum(e_model ** 2)) <= np.sqrt(np.sum(e_free ** 2)) * (1 + 1e-9), name
        assert np.sqrt(np.sum(e_model ** 2)) < 0.8 * np.sqrt(np.sum(e_bd ** 2))
        for key, e in (("bd", e_bd), ("free", e_free), ("model", e_model)):
            sums[key] += float(np.sum(e ** 2))
    # the tuning says what the model's acceleration is worth against the motion's
    mb = done.model_based
    assert mb.peak.shape == (6,) and np.all(mb.input_gain >= 0) and np.all(mb.input_gain <= 1)


@pytest.fixture(scope="module")
def panda(tmp_path_factory):  # noqa: ANN201
    """A host-stamped Panda log (6 s) and the observers tuned on it."""
    tmp = tmp_path_factory.mktemp("panda")
    log = PL.host_panda_log(3, 6.0)
    csv = tmp / "panda.csv"
    np.savetxt(csv, np.column_stack([log.stamp, log.q, log.tau]), delimiter=",", fmt="%.9f")
    cols = CsvColumns(position_cols=list(range(1, 8)), effort_cols=list(range(8, 15)))
    shipped = load_observer_settings(config_dir() / "panda_observer.yaml")
    doc = read_params_file(config_dir() / "panda_observer.yaml")
    free = tune_file(csv, shipped, csv=cols)
    write_tuned_params(tmp / "free.yaml", free, doc)
    mb = tune_file(csv, shipped, csv=cols, model_based=True)
    write_tuned_params(tmp / "model.yaml", mb, doc, model_input=True)
    return log, tmp, mb


def _rms(settings, log) -> float:  # noqa: ANN001
    est = observe(settings, log.stamp, log.q, effort=log.tau)
    e = _held(est, log.stamp.size) - log.v_true
    return float(np.sqrt(np.mean(e[200:] ** 2)))    # after the clock's acquisition


def test_panda_observer_survives_the_urdfs_model_error(panda) -> None:  # noqa: ANN001
    log, tmp, mb = panda
    doc = read_params_file(config_dir() / "panda_observer.yaml")
    values = node_section(doc, "velocity_observer", "panda_observer.yaml")
    earlier = settings_from_values(values | {"observer_type": "finite_time", "l1": [10.0] * 7,
                                             "l2": [100.0] * 7, "beta1": 0.7, "beta2": 0.4},
                                   (config_dir(),))
    red = settings_from_values({k: v for k, v in values.items() if not k.startswith("kalman")}
                               | {"observer_type": "model_free", "order": 2,
                                  "accel_bound": [50.0] * 7}, (config_dir(),))
    shipped = _rms(load_observer_settings(config_dir() / "panda_observer.yaml"), log)
    free = _rms(load_observer_settings(tmp / "free.yaml"), log)
    retuned = _rms(load_observer_settings(tmp / "model.yaml"), log)
    # the shipped file: within 1.3x of the filter tuned on this very log, better than the
    # model-free differentiator, and far better than (27) on the URDF's model
    assert shipped < 1.3 * free, (shipped, free)
    assert shipped < _rms(red, log)
    assert _rms(earlier, log) > 20 * shipped
    # re-tuned with the URDF's model as input: no worse than without it (the likelihood
    # picks the input per joint; its measure is the position's prediction, not the
    # velocity's error: 2 % of slack)
    assert retuned <= 1.02 * free, (retuned, free, mb.model_based.input_gain)
    assert yaml.safe_load((tmp / "model.yaml").read_text())["velocity_observer"][
        "ros__parameters"]["kalman"]["model_input"] is True

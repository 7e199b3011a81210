"""The floor of the virtual force sensor (tools/force_sensor_bound.py).

The tool's number is the steady-state error of the Kalman filter of the
linearised robot; these tests check it against a run of that filter on the
linear model, and against what the project's estimators reach on the
simulated robot (a floor above them would be wrong in its model or units).
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import uhp

TOOL = Path(__file__).resolve().parents[2] / "tools" / "force_sensor_bound.py"
_spec = importlib.util.spec_from_file_location("force_sensor_bound", TOOL)
fsb = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fsb)

PARAMS = uhp.Params()
Q_SIGMA = uhp.Estimator(PARAMS).config["q_sea_sigma"]


def _noise(rng: np.random.Generator, cov: np.ndarray, n: int) -> np.ndarray:
    w, v = np.linalg.eigh(cov)
    return rng.standard_normal((n, len(w))) * np.sqrt(np.clip(w, 0.0, None)) @ v.T


@pytest.mark.parametrize("order", [2, 4])
def test_bound_is_the_error_of_its_kalman_filter(order):
    band, rms = (0.0, 3.0), (17.68, 17.68, 0.0)
    sensor = fsb.LinearSensor(PARAMS, Q_SIGMA, band, rms, order)
    gain, _ = sensor.kalman_gain()
    rng = np.random.default_rng(7)
    n, skip = 40_000, 2_000
    w = _noise(rng, sensor.qd, n)
    v = rng.standard_normal((n, 2)) * Q_SIGMA
    x = np.zeros(len(gain))
    xh = np.zeros(len(gain))
    err = np.empty((n, 3))
    for k in range(n):
        x = sensor.ad @ x + w[k]
        xh = sensor.ad @ xh
        xh = xh + gain @ (sensor.c @ x + v[k] - sensor.c @ xh)
        err[k] = sensor.observable @ (xh - x)
    measured = float(np.sqrt(np.mean(np.sum(err[skip:] ** 2, 1))))
    bound = fsb.kalman_bound(PARAMS, Q_SIGMA, band, rms, order)
    assert measured == pytest.approx(bound, rel=0.15), (measured, bound)


def test_bound_lies_below_every_estimator_on_the_simulated_robot():
    # Small enough a force for the linearisation at q = 0 to hold (handle
    # free, so the plant is the robot alone, as in the bound).
    band, amp = (0.3, 2.5), 5.0
    sim = uhp.Simulator(PARAMS, seed=41, human={"enabled": False},
                        patient_force={"kind": "random", "amplitude": [amp, amp, 0.0],
                                       "band": list(band), "seed": 41})
    samples, truth = sim.run(12_000)
    samples["f_cn"] = np.nan
    pose, _ = uhp.pose(PARAMS, truth["q"])
    f_true, _ = uhp.f_cn_observable(pose["j_cn"], truth["f_cn"])
    achieved = {}
    for mf in ("model_aided", "force_observer"):
        est = uhp.Estimator(PARAMS, motion_filter=mf).run(samples)
        for path in ("f_cn", "f_cn_observer"):
            e = (est[path] - f_true)[2000:]
            achieved[f"{mf} {path}"] = float(np.sqrt(np.mean(np.sum(e**2, 1))))
    bound = fsb.kalman_bound(PARAMS, Q_SIGMA, band, (amp, amp, 0.0), 8)
    assert 0.05 < bound < min(achieved.values()), (bound, achieved)


def test_observer_noise_floor_matches_the_simulated_robot():
    # The linear model's noise floor of the shipped force observer at its
    # base bandwidth (held fixed) against its estimate with no contact force
    # on the simulated robot.
    m, k, j_cn = fsb.linear_model(PARAMS)
    kappa = np.diag(np.linalg.inv(m) @ k)
    noise_to_n = np.linalg.pinv(j_cn.T) @ m * Q_SIGMA
    _, predicted, _ = fsb.design_figures(fsb.SHIPPED, kappa, noise_to_n)
    sim = uhp.Simulator(PARAMS, seed=1, human={"enabled": False})
    samples, _ = sim.run(12_000)
    samples["f_cn"] = np.nan
    base = fsb.SHIPPED[0]
    assert uhp.Estimator(PARAMS).config["force_bandwidth_hz"] == base
    est = uhp.Estimator(PARAMS, motion_filter="force_observer", force_bandwidth_hz=base,
                        force_bandwidth_max_hz=base).run(samples)
    measured = float(np.sqrt(np.mean(np.sum(est["f_cn"][2000:] ** 2, 1))))
    assert measured == pytest.approx(predicted, rel=0.25), (measured, predicted)

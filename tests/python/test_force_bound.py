"""The floor of the virtual force sensor (tools/force_sensor_bound.py).

The tool's two methods, the causal Wiener filter by spectral factorisation
(a) and the steady-state Kalman filter of a modal force model (b), are
checked against a case with a closed form and against each other on a
coupled robot whose force spectrum is known exactly; the floors of every
patient class of the simulator (crates/uhp-validate/examples/
force_traces.rs) are checked for consistency.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

TOOL = Path(__file__).resolve().parents[2] / "tools" / "force_sensor_bound.py"
_spec = importlib.util.spec_from_file_location("force_sensor_bound", TOOL)
fsb = importlib.util.module_from_spec(_spec)
sys.modules["force_sensor_bound"] = fsb
_spec.loader.exec_module(fsb)



def _ou_case():
    """An Ornstein-Uhlenbeck force (corner 1 Hz, 10 N rms) measured directly
    with white noise of 10 N rms at 1 kHz: the sampled force is AR(1),
    x+ = a x + w, and the causal filtering error is the scalar Riccati
    equation's, in closed form."""
    alpha, sigma, r = 2 * np.pi * 1.0, 10.0, 100.0
    a = np.exp(-alpha * fsb.DT)
    q = sigma**2 * (1 - a * a)
    b = r - q - a * a * r
    prior = (-b + np.sqrt(b * b + 4 * q * r)) / 2
    return alpha, sigma, r, a, q, float(np.sqrt(prior * r / (prior + r)))


def test_both_methods_reach_the_closed_form_of_a_first_order_force():
    alpha, sigma, r, a, q, closed = _ou_case()
    f = np.fft.fftfreq(fsb.GRID, fsb.DT)
    phi = (q / np.abs(1 - a * np.exp(-2j * np.pi * f * fsb.DT)) ** 2)[:, None, None]
    g = fsb.plant_response(None, f)[:, :1, :1]
    for factor in ("cepstral", "wilson"):
        e = fsb.wiener_error(phi, g, np.array([[r]]), factor=factor)
        assert np.sqrt(e[0, 0]) == pytest.approx(closed, rel=1e-6), factor
    # Method (b) fits its resonators to the continuous spectrum.
    f1 = np.fft.rfftfreq(20_000, fsb.DT)
    s1 = (2 * alpha * sigma**2 / (alpha**2 + (2 * np.pi * f1) ** 2))[:, None, None].astype(complex)
    spec = fsb.fit_modal(f1, s1, np.full((len(f1), 1), r / fsb.FS))
    e = fsb.RobotWithForce(None, np.array([[r]]), spec).tau_error() + fsb.spectrum_tail(f1, s1)
    assert np.sqrt(e[0, 0]) == pytest.approx(closed, rel=0.01)
    # Not a number that holds for any noise: the measurement alone (no
    # filtering) is the noise, the prior alone the force's rms.
    assert closed < min(np.sqrt(r), sigma) * 0.5


def _coupled_robot():
    lin = fsb.Linear(m=np.array([[0.02, 0.01], [0.01, 0.015]]), k=np.array([[3.0, 0.4], [0.4, 2.0]]),
                     j_cn=np.array([[0.1, 0.0], [0.01, 0.1], [0.0, 0.02]]), dq_du=np.zeros((2, 4)),
                     dq_drp=np.eye(2), dab_dtau_s=np.eye(2))
    r = np.array([[9e-8, 4e-8], [4e-8, 6e-8]])
    spec = fsb.ModalSpectrum(np.array([1.0, 2.5]), np.array([0.3, 0.5]), np.array([[50.0, 20.0], [30.0, 80.0]]))
    return lin, r, spec


def test_methods_agree_on_a_coupled_robot_with_a_known_spectrum():
    # M, K and the noise all coupled; the force the sum of two resonators
    # per coordinate, given to (b) exactly and to (a) as its density.
    lin, r, spec = _coupled_robot()
    exact_b = fsb.kalman_floor(lin, r, spec)
    f1 = np.fft.rfftfreq(40_000, fsb.DT)
    s1 = np.zeros((len(f1), 2, 2), complex)
    s1[:, 0, 0], s1[:, 1, 1] = spec.psd(f1).T
    a = fsb.wiener_floor(lin, r, f1, s1)
    assert a == pytest.approx(exact_b, rel=1e-3)
    fitted = fsb.fit_modal(f1, s1, fsb.noise_in_force(lin, r, f1))
    assert fsb.kalman_floor(lin, r, fitted, fsb.spectrum_tail(f1, s1)) == pytest.approx(exact_b, rel=0.02)
    # The coupling matters: the diagonal robot has another floor.
    diag = fsb.Linear(np.diag(np.diag(lin.m)), np.diag(np.diag(lin.k)), lin.j_cn, lin.dq_du, lin.dq_drp,
                      lin.dab_dtau_s)
    assert abs(fsb.kalman_floor(diag, np.diag(np.diag(r)), spec) / exact_b - 1) > 0.01


def test_more_sensors_never_raise_the_floor_and_noise_channels_add_up():
    lin, _, spec = _coupled_robot()
    lin = fsb.Linear(lin.m, lin.k, lin.j_cn, np.array([[0.5, 0.1, 0.2, 0.0], [0.1, 0.6, 0.0, 0.2]]),
                     np.array([[1.0, 0.1], [0.0, 1.1]]), np.array([[1e-3, 0.0], [0.0, 1.2e-3]]))
    sensors = {"encoder_counts": 16384.0, "pot_quantum": 1e-6, "pot_noise": 5e-5,
               "inclinometer_quantum": np.deg2rad(0.01), "inclinometer_noise": np.deg2rad(0.05),
               "torque_relative_noise": 0.01, "torque_noise": 0.01}
    noise = fsb.pose_noise(lin, sensors, np.array([2.0, 3.0]))
    for name, cov in noise.items():
        assert np.all(np.linalg.eigvalsh(cov) > 0), name
    # Fusing never adds noise: each fused covariance is below its parts.
    for part in ("sea", "inclinometer"):
        assert np.all(np.linalg.eigvalsh(noise[part] - noise["pose"]) > 0), part
    assert np.all(np.linalg.eigvalsh(noise["pose"] - noise["all"]) > 0)
    assert fsb.kalman_floor(lin, noise["all"], spec) < fsb.kalman_floor(lin, noise["pose"], spec)


def test_a_spectrum_of_a_broken_trace_is_refused():
    x = np.zeros((30_000, 2))
    x[100, 1] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        fsb.force_spectrum(x)
    with pytest.raises(ValueError, match="2 columns"):
        fsb.force_spectrum(np.zeros((30_000, 3)))


def test_observer_noise_floor_matches_the_simulated_robot(force_traces):
    # The rest linearisation's noise floor of the shipped force observer at
    # its base bandwidth (held fixed) against its estimate with no contact
    # force on the simulated robot.
    uhp = pytest.importorskip("uhp")
    params = uhp.Params()
    q_sigma = uhp.Estimator(params).config["q_sea_sigma"]
    lin = fsb.Linear.from_json(fsb.read_index(force_traces)["rest"])
    kappa = np.diag(np.linalg.inv(lin.m) @ lin.k)
    noise_to_n = lin.observable() @ lin.m * q_sigma
    _, predicted, _ = fsb.design_figures(fsb.SHIPPED, kappa, noise_to_n)
    sim = uhp.Simulator(params, seed=1, human={"enabled": False})
    samples, _ = sim.run(12_000)
    samples["f_cn"] = np.nan
    base = fsb.SHIPPED[0]
    assert uhp.Estimator(params).config["force_bandwidth_hz"] == base
    est = uhp.Estimator(params, motion_filter="force_observer", force_bandwidth_hz=base,
                        force_bandwidth_max_hz=base).run(samples)
    measured = float(np.sqrt(np.mean(np.sum(est["f_cn"][2000:] ** 2, 1))))
    assert measured == pytest.approx(predicted, rel=0.25), (measured, predicted)

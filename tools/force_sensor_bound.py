#!/usr/bin/env python3
"""The least error any causal estimator can have on a random patient force
(docs/model.md Sec. 8.1, "What no filter here can do").

    python tools/force_sensor_bound.py [--band LO HI] [--rms X Y Z] [--order N ...]
    python tools/force_sensor_bound.py --pole-search [--samples N]

Every estimator of this project sees the contact force only through the
measured pose. For a patient force that is a stationary Gaussian process of
known spectrum, the Kalman filter of the linearised robot (the model at
equilibrium, with the force's spectrum as a shaping filter in its state) is
the causal estimator of least mean-square error: no estimator that reads the
same pose noise can do better on average. This computes its steady-state
error on the observable F_Cn:

- plant: M q'' = -K q + tau_c at q = 0, with M from `uhp.mass_matrix`, K the
  derivative of the static tau_c (`uhp.inverse_dynamics` with the springs'
  force at fixed drum angles) and tau_c = J_Cn^T F_Cn;
- measurement: q at 1 kHz with the estimator's `q_sea_sigma` per coordinate;
- force: each axis of F_Cn band-limited white noise of `rms` N (the
  simulator's `patient_force = {kind = "random"}` convention: rms per axis),
  shaped by a Butterworth band-pass of `order` (order -> infinity is the
  simulator's flat band);
- error: the observable part of F_Cn (the minimum-norm force of the tau_c
  error), RMS of its norm.

The bound knows the force's spectrum exactly, which no sensor for any
patient does, and the robot's model exactly: it is a floor, not a target.

`--pole-search` asks the other question, for the contact-force observer's
structure (`dyn::disturbance`, four error poles on two second-order sections
and lambda): over random pole patterns, the least noise floor of a design
whose response meets gain 0.9-1.1 and delay <= 20 ms from 0.1 to 3 Hz, gain
>= 0.7 at 8 Hz, and a 10 N step with 90 % rise <= 50 ms and overshoot
<= 10 %, from the linear response of each coordinate at q = 0.
"""
from __future__ import annotations

import argparse
import warnings

import numpy as np
import scipy.linalg as la
import scipy.signal as sg

import uhp

DT = 1e-3
# The shipped force observer's pattern at its base bandwidth (held fixed):
# (omega Hz, damping 1, damping 2, ratio, lambda ratio), as in
# crates/uhp-dyn/src/disturbance.rs and EstimatorConfig::force_bandwidth_hz.
SHIPPED = (5.5, 0.9, 0.5, 1.1, 0.0)


def linear_model(params: uhp.Params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, K, J_Cn) at q = 0: the mass matrix, the springs' stiffness in q
    at fixed drum angles, and the contact Jacobian (3 x 2)."""
    q0 = np.zeros(2)
    m, ok = uhp.mass_matrix(params, q0)
    assert ok

    def static_tau_c(q: np.ndarray) -> np.ndarray:
        x_tr = uhp.x_tr_from_q(params, q)
        tension, _ = uhp.tensions(params, uhp.spring_elongation(params, x_tr, np.zeros(2)))
        f_tr = uhp.transmission_force(params, x_tr, tension)
        tau, ok = uhp.inverse_dynamics(params, q, np.zeros(2), np.zeros(2), f_tr)
        assert ok
        return tau

    h = 1e-6
    k = np.column_stack([(static_tau_c(h * e) - static_tau_c(-h * e)) / (2 * h) for e in np.eye(2)])
    pose, ok = uhp.pose(params, q0)
    assert ok
    return np.asarray(m), k, np.asarray(pose["j_cn"])


def shaping_filter(band: tuple[float, float], order: int):
    """A Butterworth filter (continuous state space) with unit-rms output
    for unit-intensity white input."""
    lo, hi = band
    if lo > 0:
        b, a = sg.butter(order, [2 * np.pi * lo, 2 * np.pi * hi], btype="bandpass", analog=True)
    else:
        b, a = sg.butter(order, 2 * np.pi * hi, analog=True)
    a_s, b_s, c_s, _ = sg.tf2ss(b, a)
    p = la.solve_continuous_lyapunov(a_s, -b_s @ b_s.T)
    return a_s, b_s, c_s / np.sqrt((c_s @ p @ c_s.T).item())


class LinearSensor:
    """The linearised robot with the force's shaping filter, discretised at
    1 kHz: x+ = ad x + w (cov qd), y = c x + v (cov r); F_Cn = f_of_x x."""

    def __init__(self, params: uhp.Params, q_sigma: float, band: tuple[float, float],
                 rms: tuple[float, float, float], order: int):
        m, k, j_cn = linear_model(params)
        a_s, b_s, c_s = shaping_filter(band, order)
        ns = a_s.shape[0]
        n = 4 + 3 * ns
        minv = np.linalg.inv(m)
        a = np.zeros((n, n))
        b = np.zeros((n, 3))
        a[0:2, 2:4] = np.eye(2)
        a[2:4, 0:2] = -minv @ k
        self.f_of_x = np.zeros((3, n))
        for axis in range(3):
            s = slice(4 + axis * ns, 4 + (axis + 1) * ns)
            a[s, s] = a_s
            b[s, axis] = b_s[:, 0] * rms[axis]
            self.f_of_x[axis, s] = c_s[0]
        # q'' = M^-1 (-K q + J_Cn^T F_Cn)
        a[2:4, :] += minv @ j_cn.T @ self.f_of_x
        self.c = np.zeros((2, n))
        self.c[:, 0:2] = np.eye(2)
        # Van Loan: the discrete transition and process noise of white input.
        vl = np.zeros((2 * n, 2 * n))
        vl[:n, :n] = -a
        vl[:n, n:] = b @ b.T
        vl[n:, n:] = a.T
        e = la.expm(vl * DT)
        self.ad = e[n:, n:].T
        qd = self.ad @ e[:n, n:]
        self.qd = 0.5 * (qd + qd.T)
        self.r = np.eye(2) * q_sigma**2
        # The observable part of F_Cn: the minimum-norm force of its tau_c.
        self.observable = np.linalg.pinv(j_cn.T) @ j_cn.T @ self.f_of_x

    def kalman_gain(self) -> tuple[np.ndarray, np.ndarray]:
        """The steady-state gain and a-posteriori covariance."""
        p_prior = la.solve_discrete_are(self.ad.T, self.c.T, self.qd, self.r)
        gain = p_prior @ self.c.T @ np.linalg.inv(self.c @ p_prior @ self.c.T + self.r)
        return gain, (np.eye(len(gain)) - gain @ self.c) @ p_prior


def kalman_bound(params: uhp.Params, q_sigma: float, band: tuple[float, float],
                 rms: tuple[float, float, float], order: int) -> float:
    """RMS error (N) of the observable F_Cn of the steady-state Kalman filter."""
    sensor = LinearSensor(params, q_sigma, band, rms, order)
    _, p_post = sensor.kalman_gain()
    o = sensor.observable
    return float(np.sqrt(np.trace(o @ p_post @ o.T)))


def observer_response(omega: float, damping: tuple[float, float], ratio: float, lam_ratio: float,
                      kappa: float):
    """The observer of one coordinate (docs/model.md Sec. 8.1) as an LTI
    system from the measured coordinate to a: (numerator, denominator) of
    a_hat / y, and of a_hat / a (the force's response, y = a / (s^2 + kappa))."""
    w1, w2 = omega, ratio * omega
    b1, k1 = 2 * damping[0] * w1, w1 * w1
    b2, k2 = 2 * damping[1] * w2, w2 * w2
    c3, c2, c1, c0 = b1 + b2, k1 + k2 + b1 * b2, b1 * k2 + b2 * k1, k1 * k2
    lam = lam_ratio * omega
    l1 = c3 - lam
    l2 = c2 - kappa - l1 * lam
    l3 = c1 - (kappa + l2) * lam
    l4 = c0 - l3 * lam
    a = np.array([[0, 1, 0, 0], [-kappa, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, -lam]], float)
    gain = np.array([[l1], [l2], [l3], [l4]])
    c = np.array([[1.0, 0, 0, 0]])
    with warnings.catch_warnings():
        # ss2tf flags the numerator's tiny leading terms; the response is
        # evaluated, not factored, so they do no harm.
        warnings.simplefilter("ignore", sg.BadCoefficients)
        num, den = sg.ss2tf(a - gain @ c, gain, np.array([[0, 0, 1.0, 0]]), np.zeros((1, 1)))
    return (num[0], den), (num[0], np.polymul(den, [1, 0, kappa]))


def design_figures(pattern, kappa, noise_to_n):
    """Response figures of one pole pattern (omega Hz, damping 1, damping 2,
    ratio, lambda ratio) for the coordinates' stiffnesses kappa: (meets the
    targets, noise floor N, worst delay ms)."""
    f_hz, z1, z2, ratio, lam_ratio = pattern
    var = []
    for i, kap in enumerate(kappa):
        (gn, gd), (hn, hd) = observer_response(2 * np.pi * f_hz, (z1, z2), ratio, lam_ratio, kap)
        if np.any(np.real(np.roots(gd)) >= 0):
            return False, np.inf, np.inf
        f = np.linspace(0, 500, 20001)
        s = 2j * np.pi * f
        g = np.polyval(gn, s) / np.polyval(gd, s)
        var.append(2 * np.trapezoid(np.abs(g) ** 2, f) * DT)
        if i == 0:
            band = np.array([0.1, 0.3, 0.5, 1, 1.5, 2, 2.5, 3])
            h = np.polyval(hn, 2j * np.pi * band) / np.polyval(hd, 2j * np.pi * band)
            delay = -np.unwrap(np.angle(h)) / (2 * np.pi * band) * 1e3
            h8 = abs(np.polyval(hn, 2j * np.pi * 8) / np.polyval(hd, 2j * np.pi * 8))
            t = np.linspace(0, 1.0, 5001)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", sg.BadCoefficients)
                _, y = sg.step((hn, hd), T=t)
            rise = t[np.argmax(y >= 0.9)] * 1e3 if np.any(y >= 0.9) else np.inf
            over = max(0.0, y.max() - 1) * 100
            ok = (np.abs(h).min() >= 0.9 and np.abs(h).max() <= 1.1 and delay.max() <= 20
                  and h8 >= 0.7 and rise <= 50 and over <= 10)
            worst_delay = delay.max()
    noise = float(np.sqrt(np.trace(noise_to_n @ np.diag(var) @ noise_to_n.T)))
    return ok, noise, worst_delay


def pole_search(params: uhp.Params, q_sigma: float, samples: int, seed: int = 0):
    m, k, j_cn = linear_model(params)
    kappa = np.diag(np.linalg.inv(m) @ k)
    noise_to_n = np.linalg.pinv(j_cn.T) @ m * q_sigma
    rng = np.random.default_rng(seed)
    best = None
    feasible = 0
    for _ in range(samples):
        pattern = (rng.uniform(5, 30), rng.uniform(0.3, 1.2), rng.uniform(0.3, 1.2), rng.uniform(0.5, 3),
                   rng.uniform(0, 3))
        ok, noise, delay = design_figures(pattern, kappa, noise_to_n)
        if ok:
            feasible += 1
            if best is None or noise < best[1]:
                best = (pattern, noise, delay)
    current = design_figures(SHIPPED, kappa, noise_to_n)
    return feasible, best, current


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--band", nargs=2, type=float, default=[0.0, 3.0], metavar=("LO", "HI"))
    ap.add_argument("--rms", nargs=3, type=float, default=[17.68, 17.68, 0.0], metavar=("X", "Y", "Z"),
                    help="rms of each axis of F_Cn (N); the default is 25 N in the horizontal plane")
    ap.add_argument("--order", nargs="+", type=int, default=[2, 4, 8])
    ap.add_argument("--q-sigma", type=float, default=None,
                    help="pose noise per coordinate (rad); default the estimator's q_sea_sigma")
    ap.add_argument("--pole-search", action="store_true", help="the observer structure's least noise (above)")
    ap.add_argument("--samples", type=int, default=1500, help="pole patterns tried by --pole-search")
    args = ap.parse_args()
    params = uhp.Params()
    q_sigma = args.q_sigma if args.q_sigma is not None else uhp.Estimator(params).config["q_sea_sigma"]
    if args.pole_search:
        feasible, best, current = pole_search(params, q_sigma, args.samples)
        print(f"the shipped pattern at its base {SHIPPED[0]} Hz: noise floor {current[1]:.3f} N, worst delay {current[2]:.0f} ms")
        print(f"{feasible} of {args.samples} patterns meet every response target")
        if best is not None:
            (f_hz, z1, z2, ratio, lam), noise, delay = best
            print(f"least noise among them: {noise:.3f} N (omega {f_hz:.1f} Hz, damping {z1:.2f} / {z2:.2f}, "
                  f"ratio {ratio:.2f}, lambda ratio {lam:.2f}; worst delay {delay:.0f} ms)")
        return
    print(f"| band (Hz) | rms x / y / z (N) | shaping order | least RMSE of the observable F_Cn (N) |")
    print("|---|---|---|---|")
    for order in args.order:
        e = kalman_bound(params, q_sigma, (args.band[0], args.band[1]), tuple(args.rms), order)
        rms = " / ".join(f"{v:g}" for v in args.rms)
        print(f"| {args.band[0]:g}-{args.band[1]:g} | {rms} | {order} | {e:.3f} |")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""The floor of the virtual force sensor: the least error a causal
estimator can have on each patient's observable contact force, with the
simulator's sensors (docs/model.md Sec. 8.1, "The floor of the virtual force
sensor").

    cargo run --release -p uhp-validate --example force_traces -- DIR [SECONDS]
    python tools/force_sensor_bound.py DIR [--csv docs/figures/force-floors.csv]
    python tools/force_sensor_bound.py --pole-search DIR [--samples N]

The example writes, for every patient of `uhp_validate::classes::patients`
(tuning and held-out), the simulated truth (q, the generalized contact force
tau_c = J_Cn^T F_Cn the patient really exerts: the pull, the held handle's
spring and damper reaction, everything; its observable F_Cn; the drums and
motor torques), the default sensor models, and the robot linearised at the
patient's operating point (mean q and drum angles) from uhp's own model
(docs/model.md Secs. 3-6): M, the stiffness K = d tau_c / d q of the static
contact torque at fixed drums (springs and gravity), J_Cn, and the sensors'
sensitivities. The plant is that linearisation, not identified. This tool
then computes per patient:

- the force's spectrum: the 2 x 2 cross-spectral density of tau_c from its
  truth trace (Welch, 20 s Hann segments, after the first SKIP_S seconds,
  mean removed: a constant is learnt exactly by a causal estimator given
  time);
- the measurement: q at 1 kHz with white noise of the covariance the
  sensors give (`pose_noise`): the potentiometers' noise and quantum and the
  encoders' quantum through the SEA forward kinematics, the inclinometer's
  noise and quantum through its inverse, and, for the all-sensor floor, the
  motor torque through Eq. 11 as its own measurement of the elongations
  dA, dB (1 % of the trace's rms torque plus the absolute noise; the drums'
  load I q_m'' + B q_m' + Coulomb taken as known, which only lowers the
  floor). Independent white measurements of one q are fused by their
  inverse covariances, which for this linear Gaussian model is exact;
- the floor: the RMS of the norm of the observable F_Cn's error (the
  minimum-norm force of the tau_c error, P = J_Cn (J_Cn^T J_Cn)^-1), the
  least error of a causal linear estimator that knows the robot and that
  spectrum: `uhp_validate::sensor::accuracy(..).f_cn_rmse`'s metric. Two
  independent methods:
  (a) `wiener_floor`: the causal Wiener filter on a fine frequency grid, by
      Wilson's spectral factorisation of the 2 x 2 measurement spectrum
      (its scalar case is the cepstral, Kolmogorov one, `cepstral_factor`),
      from the Welch spectrum itself;
  (b) `kalman_floor`: the steady-state Kalman filter of the robot with the
      force as a modal state (a bank of independent resonators fitted to
      the spectrum, block diagonal, well conditioned at any order), its
      Riccati equation solved by doubling (no eigenvectors of the
      symplectic pencil, what scipy's solve_discrete_are fails on).
  Both know the spectrum exactly, which no sensor does: a floor, not a
  target. They agree on a closed form and on spectra the resonators can
  follow; on the simulated patients' steep band edges and lines (b)'s
  one-section fit under-fits the force and reports less error (`SECTIONS`),
  so the floor written is (a)'s.

For the classes that are not stationary (force steps, clonus bursts, the
handle held still, whose force is the hand's reaction to the drums'
periodic motion), the same number is the least error of any LINEAR causal
estimator given the trace's empirical second-order statistics (its spectrum
over the whole trace): a nonlinear estimator (one that detects an edge or a
burst's onset) could beat it.

`--pole-search` asks another question, of the contact-force observer's
structure (`dyn::disturbance`): over random pole patterns, the least noise
floor of a design whose response meets gain 0.9-1.1 and delay <= 20 ms from
0.1 to 3 Hz, gain >= 0.7 at 8 Hz, and a 10 N step with 90 % rise <= 50 ms
and overshoot <= 10 %, from the linear response of each coordinate of the
robot at rest.
"""
from __future__ import annotations

import argparse
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg as la
import scipy.optimize as opt
import scipy.signal as sg
from scipy.ndimage import maximum_filter1d

DT = 1e-3
FS = 1.0 / DT
# The shipped force observer's pattern at its base bandwidth (held fixed):
# (omega Hz, damping 1, damping 2, ratio, lambda ratio), as in
# crates/uhp-dyn/src/disturbance.rs and EstimatorConfig::force_bandwidth_hz.
SHIPPED = (5.5, 0.9, 0.5, 1.1, 0.0)
# Damping ratio of each mode of the linear plant. The model at fixed drums
# has none; a little keeps the impulse responses of method (a) within its
# grid (a few seconds against 262 s). The floor does not depend on it:
# method (b) gives the same to 1e-5 at 1e-3 and 0.02.
ZETA = 0.02
# Seconds of each trace left out (start ramp and settling).
SKIP_S = 2.0
# Welch segment (s): 0.05 Hz resolution.
SEGMENT_S = 20.0
# Second-order sections in a chain per resonator of method (b). One
# section's tails fall as f^-4, less steep than the simulated patients' band
# edges and lines: (b) then under-fits the force near the edges and reports
# a lower error than (a). Three sections follow them, but the doubling does
# not converge on that realisation yet.
SECTIONS = 1
# Highest frequency of method (b)'s force model (Hz).
F_MAX = 100.0
# Frequency grid of method (a): 2^18 points over 1 kHz (0.004 Hz; 262 s of
# lags, against the 20 s of a Welch segment and the plant's 2.3 s).
GRID = 2**18


# ---------------------------------------------------------------- the robot

@dataclass(frozen=True)
class Linear:
    """The robot linearised at an operating point (the example's
    `linearisation`): M, K (2 x 2), J_Cn (3 x 2), d q / d (dA, dB, q_m1,
    q_m2) (2 x 4), d q / d (roll, pitch) and d (dA, dB) / d tau_S (2 x 2)."""
    m: np.ndarray
    k: np.ndarray
    j_cn: np.ndarray
    dq_du: np.ndarray
    dq_drp: np.ndarray
    dab_dtau_s: np.ndarray

    @staticmethod
    def from_json(d: dict) -> "Linear":
        return Linear(*(np.asarray(d[n], float) for n in ("m", "k", "j_cn", "dq_du", "dq_drp", "dab_dtau_s")))

    def damping(self, zeta: float = ZETA) -> np.ndarray:
        """Modal damping zeta on the modes of (M, K), as a matrix in q."""
        lam, v = la.eigh(self.k, self.m)  # v^T M v = I, v^T K v = diag(lam)
        vi = np.linalg.inv(v)
        return vi.T @ np.diag(2 * zeta * np.sqrt(np.abs(lam))) @ vi

    def observable(self) -> np.ndarray:
        """P (3 x 2): the observable F_Cn of tau_c, J_Cn (J_Cn^T J_Cn)^-1."""
        return self.j_cn @ np.linalg.inv(self.j_cn.T @ self.j_cn)


def pose_noise(lin: Linear, sensors: dict, tau_m_rms: np.ndarray) -> dict[str, np.ndarray]:
    """Covariance (2 x 2, rad^2) of one sample of q as the sensors give it:
    "sea" (potentiometers and encoders through the SEA forward kinematics),
    "inclinometer", "pose" (both), "torque" (the motor torque through Eq. 11
    as a measurement of dA, dB, with the encoders) and "all" (every
    channel). A quantum is uniform rounding error: variance quantum^2 / 12.
    The encoders enter "sea" and "torque" alike; "all" fuses the two
    elongation measurements before the encoders are added."""
    enc = (2 * np.pi / sensors["encoder_counts"]) ** 2 / 12
    pot = sensors["pot_noise"] ** 2 + sensors["pot_quantum"] ** 2 / 12
    j_ab, j_m = lin.dq_du[:, :2], lin.dq_du[:, 2:]
    enc_q = j_m @ (enc * np.eye(2)) @ j_m.T
    pot_ab = pot * np.eye(2)
    tau_var = (sensors["torque_relative_noise"] * np.asarray(tau_m_rms)) ** 2 + sensors["torque_noise"] ** 2
    tau_ab = lin.dab_dtau_s @ np.diag(tau_var) @ lin.dab_dtau_s.T
    both_ab = np.linalg.inv(np.linalg.inv(pot_ab) + np.linalg.inv(tau_ab))
    inc_var = sensors["inclinometer_noise"] ** 2 + sensors["inclinometer_quantum"] ** 2 / 12
    inc = lin.dq_drp @ lin.dq_drp.T * inc_var
    sea = j_ab @ pot_ab @ j_ab.T + enc_q
    torque = j_ab @ tau_ab @ j_ab.T + enc_q
    sea_all = j_ab @ both_ab @ j_ab.T + enc_q

    def fuse(a, b):
        return np.linalg.inv(np.linalg.inv(a) + np.linalg.inv(b))

    return {"sea": sea, "inclinometer": inc, "torque": torque, "pose": fuse(sea, inc),
            "all": fuse(sea_all, inc)}


# ------------------------------------------------------------- the spectrum

def force_spectrum(tau_c: np.ndarray, segment_s: float = SEGMENT_S, nfft: int | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(f, S): one-sided frequencies (Hz) and the two-sided cross-spectral
    density S[f, i, j] = S_ij(f) per Hz (the variance of coordinate i is
    the integral of S_ii over -fs/2..fs/2) of a trace (n x 2) at 1 kHz, mean
    removed; S_ij(-f) = conj(S_ij(f)). With `nfft` (at least twice the
    segment) the segments are zero-padded: the density is then the exact
    transform of the windowed correlation on that finer grid, with no
    interpolation between Welch's bins."""
    x = np.asarray(tau_c, float)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"a trace of tau_c has 2 columns, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("the trace of tau_c is not finite (NaN or inf)")
    x = x - x.mean(0)
    nper = min(len(x), int(round(segment_s * FS)))
    for i in range(2):
        for j in range(2):
            # csd(a, b) estimates E[a b*] with conj on the first argument's
            # transform: S_ij = E[X_i X_j^*] is csd(x_j, x_i).
            f, sij = sg.csd(x[:, j], x[:, i], fs=FS, window="hann", nperseg=nper, nfft=nfft,
                            detrend="constant", return_onesided=True)
            if i == 0 and j == 0:
                s = np.empty((len(f), 2, 2), complex)
            s[:, i, j] = sij
    # The one-sided density doubles every bin but 0 and Nyquist.
    s[1:-1] /= 2
    return f, s


def on_grid(f_one: np.ndarray, s_one: np.ndarray, points: int = GRID) -> tuple[np.ndarray, np.ndarray]:
    """(f, phi): the spectrum interpolated on the FFT grid of `points`
    frequencies k fs / points (numpy order), as a density per sample
    (var = mean of phi over the grid), Hermitian in f."""
    f = np.fft.fftfreq(points, DT)
    af = np.abs(f)
    n = s_one.shape[1]
    phi = np.empty((points, n, n), complex)
    for i in range(n):
        for j in range(n):
            re = np.interp(af, f_one, s_one[:, i, j].real, right=0.0)
            im = np.interp(af, f_one, s_one[:, i, j].imag, right=0.0) * np.sign(f)
            phi[:, i, j] = (re + 1j * im) * FS
    return f, 0.5 * (phi + np.conj(np.swapaxes(phi, 1, 2)))


def plant_response(lin: Linear | None, f: np.ndarray, zeta: float = ZETA) -> np.ndarray:
    """G(f) (n x 2 x 2) from tau_c to q: (K - M w^2 + j D w)^-1; the
    identity for no plant (the force measured directly)."""
    if lin is None:
        return np.broadcast_to(np.eye(2, dtype=complex), (len(f), 2, 2))
    w = 2 * np.pi * np.asarray(f)[:, None, None]
    return np.linalg.inv(lin.k[None] - lin.m[None] * w**2 + 1j * lin.damping(zeta)[None] * w)


# ------------------------------------------- method (a): the causal Wiener

def causal_part(x: np.ndarray) -> np.ndarray:
    """[X]_+ on the grid: the transform of the causal half of x's inverse
    transform, lag 0 halved (Wilson's plus operator), per matrix entry."""
    n = x.shape[0]
    c = np.fft.ifft(x, axis=0)
    c[0] *= 0.5
    c[n // 2 + 1:] = 0.0
    c[n // 2] *= 0.5
    return np.fft.fft(c, axis=0)


def wilson_factor(phi: np.ndarray, tol: float = 1e-8, max_iter: int = 200) -> np.ndarray:
    """Psi (grid x n x n), causal and minimum phase with phi = Psi Psi^H on
    the grid, by Wilson's Newton iteration (G. T. Wilson, SIAM J. Appl.
    Math. 23, 1972): g = Psi^-1 phi Psi^-H + I, Psi <- Psi [g]_+, from the
    diagonal of scalar (cepstral) factors of phi's diagonal."""
    n = phi.shape[1]
    psi = np.zeros(phi.shape, complex)
    for i in range(n):
        psi[:, i, i] = cepstral_factor(phi[:, i, i])
    eye = np.eye(n)
    resid = np.inf
    for _ in range(max_iter):
        psi_inv = np.linalg.inv(psi)
        g = psi_inv @ phi @ np.conj(np.swapaxes(psi_inv, 1, 2)) + eye
        psi = psi @ causal_part(g)
        resid = (np.linalg.norm(psi @ np.conj(np.swapaxes(psi, 1, 2)) - phi, axis=(1, 2))
                 / np.linalg.norm(phi, axis=(1, 2))).max()
        if resid < tol:
            return psi
    raise RuntimeError(f"Wilson factorisation did not converge (residual {resid:.2e})")


def cepstral_factor(phi: np.ndarray) -> np.ndarray:
    """The scalar minimum-phase factor L with phi = |L|^2 on the grid: the
    exponential of the causal half of the cepstrum (Kolmogorov)."""
    return np.exp(causal_part(np.log(phi.real)[:, None, None])[:, 0, 0])


def wiener_error(phi_s: np.ndarray, g: np.ndarray, r: np.ndarray, factor: str = "wilson") -> np.ndarray:
    """Error covariance (n x n) of the causal least-squares estimate of a
    signal s (n-vector) from y = G s + v up to now, v white of covariance r
    per sample; phi_s the signal's density per sample on the grid, g the
    plant's response there. The measurement's spectrum phi_y = Psi Psi^H
    (Wilson; `factor="cepstral"` for a scalar signal); its innovations
    e = Psi^-1 y are white of unit covariance, so the estimate is
    sum_{n>=0} C_n e_{t-n}, C_n the lag-n inverse transform of
    phi_s G^H Psi^-H, and the error R_s(0) - sum_{n>=0} C_n C_n^H."""
    gh = np.conj(np.swapaxes(g, 1, 2))
    phi_y = g @ phi_s @ gh + r[None]
    phi_y = 0.5 * (phi_y + np.conj(np.swapaxes(phi_y, 1, 2)))
    if factor == "cepstral":
        if phi_y.shape[1] != 1:
            raise ValueError("the cepstral factor is for a scalar measurement")
        psi = cepstral_factor(phi_y[:, 0, 0])[:, None, None]
    else:
        psi = wilson_factor(phi_y)
    psi_inv_h = np.conj(np.swapaxes(np.linalg.inv(psi), 1, 2))
    c = np.fft.ifft(phi_s @ gh @ psi_inv_h, axis=0)
    n = len(c)
    causal = c[: n // 2]
    explained = np.einsum("kij,klj->il", causal, np.conj(causal))
    r_s0 = phi_s.mean(0)
    e = (r_s0 - explained).real
    return 0.5 * (e + e.T)


def wiener_floor(lin: Linear, r_q: np.ndarray, f_one: np.ndarray, s_one: np.ndarray,
                 points: int = GRID) -> float:
    """Method (a): the RMS of the norm of the observable F_Cn's error (N) of
    the causal Wiener filter of tau_c from q, the spectrum (f_one, s_one as
    `force_spectrum` gives) on a grid of `points` frequencies."""
    f, phi = on_grid(f_one, s_one, points)
    err = wiener_error(phi, plant_response(lin, f), r_q)
    p = lin.observable()
    return float(np.sqrt(np.trace(p @ err @ p.T)))


# ------------------------------------------- method (b): the Kalman filter

@dataclass(frozen=True)
class ModalSpectrum:
    """A spectrum as a sum of independent resonators per coordinate:
    component j of coordinate i has natural frequency `freq[j]` (Hz),
    damping `zeta[j]` and intensity `gain[i, j]`, the two-sided density
    gain |H|^2 per Hz (w in rad/s), H = w0^(2 S - 2) / (w0^2 - w^2 + 2 j zeta
    w0 w)^S, of a chain of S = SECTIONS identical second-order sections
    driven by white noise of unit intensity: its tails fall as f^-4S, steep
    enough for the band edges (one section's f^-4 is not)."""
    freq: np.ndarray
    zeta: np.ndarray
    gain: np.ndarray  # (coordinates, components)

    def basis(self, f: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * np.asarray(f)[:, None]
        w0 = 2 * np.pi * self.freq[None, :]
        return (w0**2 / np.abs(w0**2 - w**2 + 2j * self.zeta[None, :] * w0 * w)) ** (2 * SECTIONS) / w0**4

    def psd(self, f: np.ndarray) -> np.ndarray:
        """(len(f), coordinates) two-sided density of each coordinate."""
        return self.basis(f) @ self.gain.T


def resonator_bank(f_max: float, spacing: float = 0.05, relative: float = 0.04) -> tuple[np.ndarray, np.ndarray]:
    """Centre frequencies (Hz) and damping of a bank: every `spacing` Hz
    from spacing / 2, then every `relative` of the frequency once that is
    wider, up to `f_max`; each of half-power bandwidth twice its spacing
    (equal intensities then sum to a density flat to 0.4 %)."""
    freq = [spacing / 2]
    while freq[-1] < f_max:
        freq.append(freq[-1] + max(spacing, relative * freq[-1]))
    freq = np.array(freq)
    step = np.maximum(spacing, relative * freq)
    return freq, np.minimum(SECTIONS * step / freq, 0.7)


def fit_modal(f_one: np.ndarray, s_one: np.ndarray, noise_psd: np.ndarray, f_max: float = F_MAX) -> ModalSpectrum:
    """Non-negative intensities of a `resonator_bank` fitted to the density
    of each coordinate up to `f_max`, each frequency weighted by
    1 / (S + N), N the measurement noise seen as a force (`noise_psd[f, i]`):
    the relative error, where it moves the floor."""
    freq, zeta = resonator_bank(f_max)
    proto = ModalSpectrum(freq, zeta, np.zeros((1, len(freq))))
    # Welch's lowest bins hold the removed mean's notch, which no resonator
    # follows: they are left out.
    sel = (f_one >= 2.0 / SEGMENT_S) & (f_one <= 1.5 * f_max)
    b = proto.basis(f_one[sel])
    n = s_one.shape[1]
    gain = np.zeros((n, len(freq)))
    df = f_one[1] - f_one[0]
    for i in range(n):
        target = s_one[sel, i, i].real
        # The weight follows the density's local maximum (over a
        # resonator's bandwidth): a dip between two lines, which no
        # resonator can follow, costs by its neighbours' level.
        env = maximum_filter1d(target, size=max(1, int(round(4 * 0.05 / df))) | 1)
        wgt = 1.0 / (env + noise_psd[sel, i])
        a = b * wgt[:, None]
        scale = np.sqrt(np.mean(a**2, 0))
        sol, _ = opt.nnls(a / scale, target * wgt, maxiter=50 * len(freq))
        gain[i] = np.maximum(sol, 0.0) / scale
    keep = gain.max(0) > 1e-12 * gain.max()
    return ModalSpectrum(freq[keep], zeta[keep], gain[:, keep])


def noise_in_force(lin: Linear | None, r_q: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The measurement noise seen as a force (two-sided density per Hz, per
    coordinate): r_ii / fs / |G_ii|^2."""
    g = plant_response(lin, f)
    return np.diagonal(r_q)[None] / FS / np.abs(np.diagonal(g, axis1=1, axis2=2)) ** 2


def discretize(a: np.ndarray, b: np.ndarray, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Van Loan: the transition and process-noise covariance over dt of
    x' = a x + b w, w white of unit intensity."""
    n = a.shape[0]
    vl = np.zeros((2 * n, 2 * n))
    vl[:n, :n] = -a
    vl[:n, n:] = b @ b.T
    vl[n:, n:] = a.T
    e = la.expm(vl * dt)
    ad = e[n:, n:].T
    qd = ad @ e[:n, n:]
    return ad, 0.5 * (qd + qd.T)


def riccati_doubling(a: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray,
                     tol: float = 1e-13, max_iter: int = 100) -> np.ndarray:
    """The stabilizing solution P (a-priori error covariance) of the
    filter's Riccati equation P = A P A^T - A P C^T (C P C^T + R)^-1 C P A^T
    + Q by the structured doubling algorithm: iteration k equals 2^k steps
    of the Riccati recursion, with no eigenvectors of the symplectic
    pencil."""
    n = a.shape[0]
    ak = a.T.copy()
    gk = c.T @ np.linalg.solve(r, c)
    hk = q.copy()
    eye = np.eye(n)
    for _ in range(max_iter):
        w = np.linalg.solve(eye + gk @ hk, np.column_stack([ak, gk]))
        w1, w2 = w[:, :n], w[:, n:]
        h_new = hk + ak.T @ hk @ w1
        g_new = gk + ak @ w2 @ ak.T
        ak = ak @ w1
        h_new = 0.5 * (h_new + h_new.T)
        done = np.linalg.norm(h_new - hk) <= tol * np.linalg.norm(h_new)
        hk, gk = h_new, 0.5 * (g_new + g_new.T)
        if done:
            return hk
    raise RuntimeError("Riccati doubling did not converge")


def posterior(p_prior: np.ndarray, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The a-posteriori covariance after one measurement."""
    s = c @ p_prior @ c.T + r
    gain = p_prior @ c.T @ np.linalg.inv(s)
    p = p_prior - gain @ s @ gain.T
    return 0.5 * (p + p.T)


class RobotWithForce:
    """The linearised robot (or none: the force measured directly) and a
    modal force spectrum per coordinate in one state (q, q', resonator
    states) at 1 kHz: x+ = ad x + w (covariance qd), y = c x + v (covariance
    r); tau_c = tau_of_x x."""

    def __init__(self, lin: Linear | None, r: np.ndarray, spectrum: ModalSpectrum, zeta: float = ZETA):
        n_tau = spectrum.gain.shape[0]
        nc = len(spectrum.freq)
        nr = 0 if lin is None else 2 * n_tau
        per = 2 * SECTIONS
        n = nr + per * n_tau * nc
        a = np.zeros((n, n))
        b = np.zeros((n, n_tau * nc))
        self.tau_of_x = np.zeros((n_tau, n))
        for i in range(n_tau):
            for j in range(nc):
                w0 = 2 * np.pi * spectrum.freq[j]
                base = nr + per * (i * nc + j)
                for k in range(SECTIONS):
                    s = base + 2 * k
                    a[s, s + 1] = 1.0
                    a[s + 1, s] = -w0 * w0
                    a[s + 1, s + 1] = -2 * spectrum.zeta[j] * w0
                    if k == 0:
                        b[s + 1, i * nc + j] = np.sqrt(spectrum.gain[i, j])
                    else:
                        a[s + 1, s - 2] = w0 * w0
                self.tau_of_x[i, base + per - 2] = 1.0
        self.c = np.zeros((n_tau, n))
        if lin is None:
            self.c = self.tau_of_x.copy()
        else:
            minv = np.linalg.inv(lin.m)
            a[0:2, 2:4] = np.eye(2)
            a[2:4, 0:2] = -minv @ lin.k
            a[2:4, 2:4] = -minv @ lin.damping(zeta)
            a[2:4, :] += minv @ self.tau_of_x
            self.c[:, 0:2] = np.eye(2)
        self.ad, self.qd = discretize(a, b)
        self.r = np.asarray(r, float)

    def tau_error(self) -> np.ndarray:
        """The steady-state a-posteriori covariance of tau_c (2 x 2)."""
        p = posterior(riccati_doubling(self.ad, self.c, self.qd, self.r), self.c, self.r)
        return self.tau_of_x @ p @ self.tau_of_x.T


def spectrum_tail(f_one: np.ndarray, s_one: np.ndarray, f_max: float = F_MAX) -> np.ndarray:
    """The covariance of the part of a spectrum above f_max (both signs of
    f): what the modal fit leaves out. Where the measurement noise swamps
    it, as it does there, it is all error."""
    df = f_one[1] - f_one[0]
    return 2 * s_one[f_one > f_max].real.sum(0) * df


def kalman_floor(lin: Linear, r_q: np.ndarray, spectrum: ModalSpectrum, tail: np.ndarray | float = 0.0) -> float:
    """Method (b): the RMS of the norm of the observable F_Cn's error (N) of
    the steady-state Kalman filter, plus the covariance `tail` of the
    force the modal fit leaves out (`spectrum_tail`)."""
    e = RobotWithForce(lin, r_q, spectrum).tau_error() + tail
    p = lin.observable()
    return float(np.sqrt(np.trace(p @ e @ p.T)))


# --------------------------------------------------------------- the floors

@dataclass
class Floor:
    label: str
    cls: str
    split: str
    seed: int
    wiener_pose: float  # method (a), pose sensors only
    kalman_pose: float  # method (b), pose sensors only
    wiener_all: float  # method (a), every sensor
    kalman_all: float  # method (b), every sensor
    coherence: float  # largest coherence of tau_c's coordinates where the force is
    f_rms: float  # rms of the norm of the observable F_Cn (mean removed)

    @property
    def floor_pose(self) -> float:
        """Method (a)'s: (b)'s fit cannot follow steep spectra (SECTIONS)."""
        return self.wiener_pose

    @property
    def floor_all(self) -> float:
        return self.wiener_all


def coherence(s: np.ndarray) -> np.ndarray:
    """|S_01|^2 / (S_00 S_11) per frequency."""
    return np.abs(s[:, 0, 1]) ** 2 / np.maximum(s[:, 0, 0].real * s[:, 1, 1].real, 1e-300)


def patient_floor(lin: Linear, noise: dict[str, np.ndarray], tau_c: np.ndarray, f_obs: np.ndarray,
                  label="", cls="", split="", seed=0) -> Floor:
    """Both floors of one patient by both methods from its truth trace
    (tau_c and the observable F_Cn, after SKIP_S)."""
    f, s = force_spectrum(tau_c, nfft=GRID)
    # Method (b) fits on Welch's own bins.
    step = max(1, GRID // int(round(SEGMENT_S * FS)))
    fb, sb = f[::step], s[::step]
    out = {}
    for ch in ("pose", "all"):
        spec = fit_modal(fb, sb, noise_in_force(lin, noise[ch], fb))
        out[ch] = (wiener_floor(lin, noise[ch], f, s), kalman_floor(lin, noise[ch], spec, spectrum_tail(f, s)))
    prod = s[:, 0, 0].real * s[:, 1, 1].real
    strong = prod > 1e-4 * prod.max()
    fo = f_obs - f_obs.mean(0)
    return Floor(label, cls, split, seed, out["pose"][0], out["pose"][1], out["all"][0], out["all"][1],
                 float(coherence(s)[strong].max()), float(np.sqrt(np.mean(np.sum(fo**2, 1)))))


def read_index(directory: Path) -> dict:
    """The example's index.json."""
    return json.loads((Path(directory) / "index.json").read_text())


def _patient_job(job: tuple) -> Floor:
    directory, p, cols, sensors = job
    x = np.load(directory / p["file"])[int(SKIP_S * FS):]

    def col(*names):
        return x[:, [cols.index(n) for n in names]]

    lin = Linear.from_json(p["linear"])
    tau_m_rms = np.sqrt(np.mean(col("tau_m0", "tau_m1") ** 2, 0))
    noise = pose_noise(lin, sensors, tau_m_rms)
    return patient_floor(lin, noise, col("tau_c0", "tau_c1"), col("f_cn_obs0", "f_cn_obs1", "f_cn_obs2"),
                         p["label"], p["class"], p["split"], p["seed"])


def floors(directory: Path, split: str | None = None, jobs: int = 1) -> list[Floor]:
    """The floors of every patient in the example's output (of one split
    if given), in `jobs` processes."""
    directory = Path(directory)
    index = read_index(directory)
    work = [(directory, p, index["columns"], index["sensors"]) for p in index["patients"]
            if split is None or p["split"] == split]
    if jobs <= 1:
        return [_patient_job(w) for w in work]
    import multiprocessing
    with multiprocessing.Pool(jobs) as pool:
        out = []
        for f in pool.imap(_patient_job, work):
            print(f"  {f.split} {f.cls}: all-sensor floor (a) {f.wiener_all:.3f} N, (b) {f.kalman_all:.3f} N",
                  flush=True)
            out.append(f)
        return out


CSV_COLUMNS = "class,label,split,seed,floor_pose_N,floor_all_N,method_a_N,method_b_N"


def write_csv(path: Path, rows: list[Floor]) -> None:
    """The floors per patient; method_a_N and method_b_N are the all-sensor
    floor by each method, floor_* method (a)'s."""
    with open(path, "w") as fh:
        fh.write(CSV_COLUMNS + "\n")
        for f in rows:
            fh.write(f"{f.cls},\"{f.label}\",{f.split},{f.seed},{f.floor_pose:.4f},{f.floor_all:.4f},"
                     f"{f.wiener_all:.4f},{f.kalman_all:.4f}\n")


# ----------------------------------------------- the observer's structure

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


def pole_search(lin: Linear, q_sigma: float, samples: int, seed: int = 0):
    """Random pole patterns judged on the robot `lin` (at rest) with pose
    noise q_sigma per coordinate: (how many meet the targets, the best of
    them, the shipped pattern's figures)."""
    kappa = np.diag(np.linalg.inv(lin.m) @ lin.k)
    noise_to_n = lin.observable() @ lin.m * q_sigma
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
    ap.add_argument("traces", type=Path, help="the force_traces example's output directory")
    ap.add_argument("--csv", type=Path, help="write the floors there (docs/figures/force-floors.csv)")
    ap.add_argument("--pole-search", action="store_true", help="the observer structure's least noise (above)")
    ap.add_argument("--samples", type=int, default=1500, help="pole patterns tried by --pole-search")
    ap.add_argument("--jobs", type=int, default=1, help="patients computed in parallel")
    ap.add_argument("--q-sigma", type=float, help="--pole-search: pose noise per coordinate (rad); "
                    "default the estimator's q_sea_sigma (needs uhp)")
    args = ap.parse_args()
    if args.pole_search:
        index = read_index(args.traces)
        q_sigma = args.q_sigma
        if q_sigma is None:
            import uhp
            q_sigma = uhp.Estimator(uhp.Params()).config["q_sea_sigma"]
        feasible, best, current = pole_search(Linear.from_json(index["rest"]), q_sigma, args.samples)
        print(f"the shipped pattern at its base {SHIPPED[0]} Hz: noise floor {current[1]:.3f} N, "
              f"worst delay {current[2]:.0f} ms")
        print(f"{feasible} of {args.samples} patterns meet every response target")
        if best is not None:
            (f_hz, z1, z2, ratio, lam), noise, delay = best
            print(f"least noise among them: {noise:.3f} N (omega {f_hz:.1f} Hz, damping {z1:.2f} / {z2:.2f}, "
                  f"ratio {ratio:.2f}, lambda ratio {lam:.2f}; worst delay {delay:.0f} ms)")
        return
    s = read_index(args.traces)["sensors"]
    print(f"sensor noise: potentiometers {s['pot_noise']:.3g} m (quantum {s['pot_quantum']:.3g} m), encoders "
          f"{s['encoder_counts']:.0f} counts, inclinometer {s['inclinometer_noise']:.3g} rad (quantum "
          f"{s['inclinometer_quantum']:.3g} rad), motor torque {100 * s['torque_relative_noise']:.3g} % + "
          f"{s['torque_noise']:.3g} N m")
    rows = floors(args.traces, jobs=args.jobs)
    print("least RMSE of the observable F_Cn (N) of a causal linear estimator; (a) Wiener, (b) Kalman")
    print("| patient | class | split | pose (a) | pose (b) | all (a) | all (b) | (b)/(a) - 1 | F_Cn rms (N) | coherence |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for f in rows:
        print(f"| {f.label} | {f.cls} | {f.split} | {f.wiener_pose:.3f} | {f.kalman_pose:.3f} | "
              f"{f.wiener_all:.3f} | {f.kalman_all:.3f} | {f.kalman_all / f.wiener_all - 1:+.1%} | "
              f"{f.f_rms:.2f} | {f.coherence:.2f} |")
    print("force steps, clonus bursts and the handle held still are not stationary: their floor is the least "
          "error of a linear causal estimator given the trace's second-order statistics; a nonlinear "
          "estimator could beat it")
    if args.csv:
        write_csv(args.csv, rows)


if __name__ == "__main__":
    main()

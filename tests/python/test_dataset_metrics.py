"""Session metrics (uhp.sessions, docs/dataset.md) on hand-computable cases."""
from __future__ import annotations

import numpy as np
import pytest

from uhp import FLAGS
from uhp.sessions import MOVEMENT_SPEED, hull_area, movements, session_metrics, sparc, work

FS = 1000.0
UNTRUSTED = FLAGS["UNTRUSTED"]


def analytic_half_sine_sparc(T: float) -> float:
    """SPARC of the speed bump v(t) = sin(pi t / T), 0 <= t <= T, from its
    Fourier transform in closed form: |V(f)| / V(0) = |cos(pi f T)| / |1 - 4 f^2 T^2|,
    the arc length integrated on a fine grid up to the last frequency <= 10 Hz
    where the spectrum is >= 0.05 (no FFT involved)."""
    f = np.linspace(0.0, 10.0, 4_000_001)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.abs(np.cos(np.pi * f * T)) / np.abs(1.0 - 4.0 * f**2 * T**2)
    v[np.isclose(2.0 * f * T, 1.0)] = np.pi / 4.0
    fc = f[np.nonzero(v >= 0.05)[0][-1]]
    keep = f <= fc
    f, v = f[keep], v[keep]
    return float(-np.sum(np.hypot(np.diff(f) / fc, np.diff(v))))


@pytest.mark.parametrize("T", [0.5, 1.0, 2.0])
def test_sparc_of_a_half_sine_speed_bump_matches_its_closed_form(T):
    t = (np.arange(int(T * FS)) + 0.5) / FS
    got = sparc(np.sin(np.pi * t / T), FS)
    want = analytic_half_sine_sparc(T)
    # SPARC is scale free: the same value for every duration (about -1.57).
    assert want == pytest.approx(-1.5695, abs=2e-3)
    assert got == pytest.approx(want, rel=0.02)


def test_sparc_ranks_a_gaussian_bump_and_a_jerky_movement():
    t = np.arange(-1.0, 1.0, 1.0 / FS)
    smooth = np.exp(-(t**2) / (2 * 0.1**2))
    # Balasubramanian et al. 2015: about -1.4 for a Gaussian speed profile.
    assert sparc(smooth, FS) == pytest.approx(-1.41, abs=0.02)
    two = smooth + np.exp(-((t - 0.5) ** 2) / (2 * 0.1**2))  # two sub-movements
    assert sparc(two, FS) < sparc(smooth, FS) - 0.5
    assert np.isnan(sparc(np.zeros(100), FS))
    assert np.isnan(sparc(np.array([1.0]), FS))


def test_constant_force_along_a_known_path_does_known_work():
    n = 1000  # 1 s at 1 kHz, 0.1 m/s along x: a 0.1 m path
    f = np.tile([2.0, 0.5, 0.0], (n, 1))  # 0.5 N across the path does no work
    v = np.tile([0.1, 0.0, 0.0], (n, 1))
    ok = np.ones(n, bool)
    assert work(f, v, 1e-3, ok) == pytest.approx((0.2, 0.0))
    assert work(f, -v, 1e-3, ok) == pytest.approx((0.0, -0.2))
    ok[500:] = False  # untrusted half: half the work
    assert work(f, v, 1e-3, ok) == pytest.approx((0.1, 0.0))


def test_movements_are_runs_above_the_speed_threshold():
    speed = np.zeros(3000)
    speed[100:400] = 0.1  # 0.3 s
    speed[1000:1050] = 0.1  # 0.05 s: too short
    speed[2000:2500] = 0.1
    usable = np.ones(3000, bool)
    assert movements(speed, usable, 1e-3) == [(100, 400), (2000, 2500)]
    usable[2200] = False  # an untrusted cycle splits the movement
    assert movements(speed, usable, 1e-3) == [(100, 400), (2000, 2200), (2201, 2500)]


def test_hull_area_of_a_regular_polygon_and_of_a_dense_disc():
    k = np.arange(6) * 2 * np.pi / 6
    assert hull_area(0.1 * np.cos(k), 0.1 * np.sin(k)) == pytest.approx(3 * np.sqrt(3) / 2 * 0.01)
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 2 * np.pi, 200_000)  # above the exact-hull limit: reduced by columns
    x, y = 0.1 * np.cos(a), 0.1 * np.sin(a)
    assert hull_area(x, y) == pytest.approx(np.pi * 0.01, rel=1e-3)
    assert hull_area(np.zeros(5), np.arange(5.0)) == 0.0


def sine_session(n_cycles=10_000, amp=0.2, period=2.0):
    """A handle swinging alpha = amp sin(2 pi t / period), beta = 0."""
    t = np.arange(n_cycles) / FS
    w = 2 * np.pi / period
    q = np.column_stack([amp * np.sin(w * t), np.zeros_like(t)])
    tilt = np.abs(q[:, 0])
    x = np.column_stack([0.3 * q[:, 0], 0.1 * np.cos(w * t), np.zeros_like(t)])
    xd = np.column_stack([0.3 * amp * w * np.cos(w * t), -0.1 * w * np.sin(w * t), np.zeros_like(t)])
    f = np.tile([3.0, 0.0, 4.0], (n_cycles, 1))  # |F| = 5 N
    return t, np.zeros(n_cycles, np.int64), q, tilt, x, xd, f


def test_session_metrics_of_a_sine_swing():
    t, flags, q, tilt, x, xd, f = sine_session()
    m = session_metrics(t, flags, q, tilt, x, xd, f, UNTRUSTED)
    assert m.cycles == 10_000 and m.trusted_cycles == 10_000 and m.untrusted_share == 0.0
    assert m.duration_s == pytest.approx(10.0)
    assert m.rom_alpha == pytest.approx(0.4, abs=1e-6)
    assert m.rom_beta == 0.0
    assert m.rom_tilt == pytest.approx(0.2, abs=1e-6)
    # An ellipse of semi-axes 0.06 and 0.1 m.
    assert m.workspace_area == pytest.approx(np.pi * 0.06 * 0.1, rel=1e-3)
    assert m.force_mean == pytest.approx(5.0) and m.force_peak == pytest.approx(5.0)
    # F . x' = 3 * 0.3 * amp * w cos(w t): a whole number of periods, W+ = -W-.
    w = 2 * np.pi / 2.0
    assert m.work_positive == pytest.approx(3 * 0.3 * 0.2 * w * 10.0 / np.pi, rel=1e-3)
    assert m.work_negative == pytest.approx(-m.work_positive, rel=1e-3)
    # The speed never drops below the threshold: one movement, always active.
    assert np.linalg.norm(xd, axis=1).min() > MOVEMENT_SPEED
    assert m.movements == 1 and m.active_s == pytest.approx(10.0)
    assert m.sparc is not None and -3.0 < m.sparc < -1.0


def test_untrusted_cycles_are_left_out_and_counted():
    t, flags, q, tilt, x, xd, f = sine_session()
    flags[:2500] = FLAGS["MISSING_INPUT"]
    flags[2500:2600] = FLAGS["WARMING_UP"]  # not an untrusted flag
    q[:2500] = 99.0  # garbage in the untrusted cycles must not reach any metric
    m = session_metrics(t, flags, q, tilt, x, xd, f, UNTRUSTED)
    assert m.untrusted_share == pytest.approx(0.25)
    assert m.trusted_cycles == 7500
    assert m.rom_alpha == pytest.approx(0.4, abs=1e-6)
    assert m.duration_s == pytest.approx(10.0)


def test_a_session_without_a_trusted_estimate_has_empty_metrics():
    t, flags, q, tilt, x, xd, f = sine_session(1000)
    flags[:] = FLAGS["OUT_OF_WORKSPACE"]
    m = session_metrics(t, flags, q, tilt, x, xd, f, UNTRUSTED)
    assert m.trusted_cycles == 0 and m.untrusted_share == 1.0
    assert m.rom_alpha is None and m.force_peak is None and m.sparc is None
    with pytest.raises(ValueError):
        session_metrics(t[:0], flags[:0], q[:0], tilt[:0], x[:0], xd[:0], f[:0], UNTRUSTED)

"""Session metrics (uhp.sessions, docs/dataset.md) on hand-computable cases."""
from __future__ import annotations

import numpy as np
import pytest

from uhp import FLAGS
from uhp.sessions import (FAULTS_PER_HOUR_SQL, MOVEMENT_REL, MOVEMENT_SPEED, SESSION_SECONDS_SQL, faults_per_hour,
                          hull_area, movements, session_metrics, session_seconds, sparc, work)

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


def minimum_jerk_speed(t: np.ndarray, T: float, amplitude: float, start: float = 0.0) -> np.ndarray:
    """Speed of a minimum-jerk reach of ``amplitude`` (m) over ``T`` (s) from
    ``start`` (Flash and Hogan 1985): A/T (30 tau^2 - 60 tau^3 + 30 tau^4), 0 outside."""
    tau = (np.asarray(t, float) - start) / T
    inside = (tau >= 0) & (tau <= 1)
    return np.where(inside, amplitude / T * (30 * tau**2 - 60 * tau**3 + 30 * tau**4), 0.0)


def reach(T: float, amplitude: float) -> np.ndarray:
    """One minimum-jerk reach sampled at FS, onset to offset."""
    return minimum_jerk_speed((np.arange(int(round(T * FS))) + 0.5) / FS, T, amplitude)


#: SPARC of a minimum-jerk reach (Balasubramanian et al. 2015 give about -1.4
#: for such a smooth, bell-shaped speed profile).
MINIMUM_JERK_SPARC = -1.403


@pytest.mark.parametrize("T", [0.3, 0.7, 1.6, 4.0])
@pytest.mark.parametrize("amplitude", [0.02, 0.3])
def test_a_minimum_jerk_reach_has_one_sparc_whatever_its_duration_and_amplitude(T, amplitude):
    assert sparc(reach(T, amplitude), FS) == pytest.approx(MINIMUM_JERK_SPARC, abs=5e-3)


def sub_movements(k: int, T: float = 1.0, gap: float = 0.5) -> np.ndarray:
    """k minimum-jerk sub-movements of 0.1 m and T s, each starting ``gap`` s after the last."""
    t = (np.arange(int(round((T + gap * (k - 1)) * FS))) + 0.5) / FS
    return sum(minimum_jerk_speed(t, T, 0.1, j * gap) for j in range(k))


def test_each_added_sub_movement_lowers_sparc():
    got = [sparc(sub_movements(k), FS) for k in range(1, 7)]
    assert got[0] == pytest.approx(MINIMUM_JERK_SPARC, abs=5e-3)
    assert all(b < a - 0.02 for a, b in zip(got, got[1:])), got


def with_tremor(share: float, f: float, T: float = 1.0) -> np.ndarray:
    """A minimum-jerk reach with a tremor along its path: a velocity
    oscillation of f Hz whose amplitude is ``share`` of the peak speed."""
    t = (np.arange(int(round(T * FS))) + 0.5) / FS
    v = minimum_jerk_speed(t, T, 0.2)
    return np.abs(v + share * v.max() * np.sin(2 * np.pi * f * t))


@pytest.mark.parametrize("f", [3.0, 6.0, 8.0])
def test_a_stronger_tremor_lowers_sparc_monotonically(f):
    shares = [0.1, 0.15, 0.2, 0.3, 0.4]
    got = [sparc(with_tremor(s, f), FS) for s in shares]
    assert got[0] < MINIMUM_JERK_SPARC - 0.1
    assert all(b < a for a, b in zip(got, got[1:])), got
    # A tremor whose spectral peak stays below the amplitude threshold (0.05
    # of V(0)) is outside the arc: SPARC does not move.
    assert sparc(with_tremor(0.02, f), FS) == pytest.approx(MINIMUM_JERK_SPARC, abs=5e-3)


def curved_path_speed(T: float) -> np.ndarray:
    """The speed along a quarter circle of radius 0.15 m, driven by a
    timing law of two overlapping minimum-jerk strokes (an imperfect reach),
    the whole movement lasting 1.6 T."""
    t = (np.arange(int(round(1.6 * T * FS))) + 0.5) / FS
    s_dot = minimum_jerk_speed(t, T, 0.7) + minimum_jerk_speed(t, T, 0.3, 0.6 * T)  # path parameter 0 -> 1
    theta_dot = s_dot * np.pi / 2
    # x = r cos(theta), y = r sin(theta): |x'| = r |theta'|, computed from the components.
    theta = np.cumsum(theta_dot) / FS
    vx, vy = -0.15 * np.sin(theta) * theta_dot, 0.15 * np.cos(theta) * theta_dot
    return np.hypot(vx, vy)


def test_the_same_path_driven_faster_has_the_same_sparc():
    got = [sparc(curved_path_speed(T), FS) for T in (2.0, 1.0, 0.5, 0.35)]
    assert got[0] < MINIMUM_JERK_SPARC - 0.05  # not a single smooth stroke
    assert max(got) - min(got) < 0.01, got


def test_movements_run_from_onset_to_offset_at_a_share_of_their_own_peak():
    t = np.arange(12_000) / FS
    # Four reaches: fast and slow, with rests between them, and two that
    # follow each other without a rest (the speed dips to 2 % of their peak).
    speed = (minimum_jerk_speed(t, 1.0, 0.3, 0.5) + minimum_jerk_speed(t, 2.0, 0.03, 3.0)
             + minimum_jerk_speed(t, 1.0, 0.2, 7.0) + minimum_jerk_speed(t, 1.0, 0.2, 7.95))
    usable = np.ones(len(t), bool)
    got = movements(speed, usable, 1 / FS)
    assert len(got) == 4, got
    # Onset and offset of the first: where 30 tau^2 (1 - tau)^2 = 0.05 * 30/16,
    # tau (1 - tau) = 0.0559: tau = 0.0594 and 0.9406 of its 1 s after t = 0.5 s.
    assert got[0][0] == pytest.approx(559.4, abs=2) and got[0][1] == pytest.approx(1440.6, abs=2)
    # The slow reach (peak 0.028 m/s) gets its own threshold, 5 % of its peak.
    a, b = got[1]
    assert speed[a] >= MOVEMENT_REL * speed[a:b].max() > speed[a - 1]
    assert speed[a:b].max() < 0.03
    # The two reaches that meet at 5 % of the peak speed are two movements.
    assert got[2][1] <= got[3][0] and got[2][0] > 7000 and got[3][1] < 8950
    # Rest with speed noise below the movement peak floor is no movement.
    rng = np.random.default_rng(1)
    assert movements(np.abs(rng.normal(0, MOVEMENT_SPEED / 4, 5000)), np.ones(5000, bool), 1 / FS) == []


def test_a_continuous_swing_is_cut_into_its_strokes():
    # Back and forth between two targets, never at rest: the speed
    # a |sin| + b dips to 2-4 % of its peak at each target, where a movement
    # ends; a faster patient (larger a) gives more, not fewer, movements,
    # though the speed never falls below an absolute 0.02 m/s.
    b = 0.022
    for stroke, a in ((1.0, 0.5), (0.5, 1.0)):
        t = np.arange(int(8.0 * FS)) / FS
        speed = a * np.abs(np.sin(np.pi * t / stroke)) + b
        assert speed.min() > 0.02 and speed.min() < MOVEMENT_REL * speed.max()
        got = movements(speed, np.ones(len(t), bool), 1 / FS)
        assert len(got) == pytest.approx(8.0 / stroke, abs=1), (stroke, len(got))
        spans = np.diff(np.array(got), axis=1).ravel() / FS
        want = stroke * (1 - 2 * np.arcsin((MOVEMENT_REL * (a + b) - b) / a) / np.pi)
        assert np.all(spans[1:-1] == pytest.approx(want, abs=3e-3))


def test_an_untrusted_cycle_ends_a_movement_and_short_ones_are_dropped():
    t = np.arange(3000) / FS
    speed = minimum_jerk_speed(t, 1.0, 0.2, 0.5) + minimum_jerk_speed(t, 0.08, 0.01, 2.5)  # second: 0.08 s
    usable = np.ones(3000, bool)
    got = movements(speed, usable, 1e-3)
    assert len(got) == 1 and got[0][0] < 1000 < got[0][1]
    usable[1000] = False
    got = movements(speed, usable, 1e-3)
    assert [(a < 1000, b <= 1000) for a, b in got] == [(True, True), (False, False)]
    with pytest.raises(ValueError):
        movements(speed, usable, 0.0)
    with pytest.raises(ValueError):
        movements(speed, usable, 1e-3, rel=1.5)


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
    # The speed never drops below 10 % of its peak: one movement, always active.
    speed = np.linalg.norm(xd, axis=1)
    assert speed.min() > MOVEMENT_REL * speed.max()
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


def test_session_metrics_of_discrete_reaches():
    """Five minimum-jerk reaches of 1 s with 1 s rests between them, back
    and forth along x: five movements, 5 x 0.881 s active (onset to offset at
    5 % of the peak speed: tau = 0.0594 to 0.9406), the SPARC of a minimum-jerk
    reach (the 5 % cut at either end is below SPARC's amplitude threshold)."""
    n = 11_000
    t = np.arange(n) / FS
    speed = sum(minimum_jerk_speed(t, 1.0, 0.1, 0.5 + 2.0 * k) for k in range(5))
    sign = np.where(np.floor((t - 0.5) / 2.0) % 2 == 0, 1.0, -1.0)
    xd = np.column_stack([sign * speed, np.zeros(n), np.zeros(n)])
    x = np.column_stack([np.cumsum(xd[:, 0]) / FS, np.zeros(n), np.full(n, 0.5)])
    q, tilt, f = np.zeros((n, 2)), np.zeros(n), np.zeros((n, 3))
    m = session_metrics(t, np.zeros(n, np.int64), q, tilt, x, xd, f, UNTRUSTED)
    assert m.movements == 5
    assert m.active_s == pytest.approx(5 * 0.881, abs=5 * 2e-3)
    assert m.sparc == pytest.approx(MINIMUM_JERK_SPARC, abs=5e-3)
    assert m.duration_s == pytest.approx(11.0)


def test_faults_per_hour_has_one_definition_in_python_and_sql():
    assert session_seconds(np.arange(1000) / FS) == pytest.approx(1.0)
    assert session_seconds(np.array([5.0])) == 0.0
    assert faults_per_hour(36, 1800.0) == pytest.approx(72.0)
    assert faults_per_hour(3, 0.0) is None
    duckdb = pytest.importorskip("duckdb")
    con = duckdb.connect()
    rng = np.random.default_rng(2)
    sessions = {"a": np.arange(20_000) / FS, "b": np.sort(rng.uniform(0, 7.0, 3000)), "c": np.array([1.5])}
    con.execute("CREATE TABLE estimates (session VARCHAR, t DOUBLE)")
    for k, t in sessions.items():
        con.executemany("INSERT INTO estimates VALUES (?, ?)", [(k, float(x)) for x in t])
    got = dict(con.execute(f"SELECT session, {SESSION_SECONDS_SQL} FROM estimates GROUP BY session").fetchall())
    assert got == pytest.approx({k: session_seconds(t) for k, t in sessions.items()}, rel=1e-12)
    faults = {"a": 4, "b": 9, "c": 0}
    con.execute("CREATE TABLE per_session AS SELECT * FROM (VALUES ('a', 4, 20.0), ('b', 9, 7.0)) "
                "AS v(session, faults, seconds)")
    rate = con.execute(f"SELECT {FAULTS_PER_HOUR_SQL} FROM per_session").fetchone()[0]
    assert rate == pytest.approx(faults_per_hour(faults["a"] + faults["b"], 27.0))

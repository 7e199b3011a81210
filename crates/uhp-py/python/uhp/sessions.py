"""Therapy-session metrics from a session's estimates (docs/dataset.md).

Every metric is computed from the *trusted* cycles only (``flags`` without
any bit of ``uhp.FLAGS["UNTRUSTED"]``) and is defined, with its formula and
reference, in docs/dataset.md. The functions take plain numpy arrays so that
each one can be checked on hand-computable inputs.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

#: Movement segmentation (docs/dataset.md): a movement runs from onset to
#: offset, where the handle speed crosses this fraction of the movement's own
#: peak speed ...
MOVEMENT_REL = 0.05
#: ... its peak speed is at least this (m/s; slower is rest and noise) ...
MOVEMENT_SPEED = 0.02
#: ... and it lasts at least this long (s).
MOVEMENT_MIN_S = 0.1
#: SPARC settings of Balasubramanian et al. (2015): zero padding to 2**(ceil(log2 N) + 4)
#: samples, cut-off search up to 10 Hz, amplitude threshold 0.05.
SPARC_PAD_LEVEL = 4
SPARC_FC = 10.0
SPARC_AMP_TH = 0.05


def sparc(speed: np.ndarray, fs: float, pad_level: int = SPARC_PAD_LEVEL, fc: float = SPARC_FC,
          amp_th: float = SPARC_AMP_TH) -> float:
    """Spectral arc length of one movement's speed profile (Balasubramanian,
    Melendez-Calderon, Roby-Brami, Burdet, J NeuroEng Rehabil 12:112, 2015):
    the negative arc length of the normalised Fourier magnitude spectrum
    V(f)/V(0) over [0, f_c'], frequency normalised by f_c', where f_c' is the
    highest frequency <= ``fc`` at which the spectrum is still >= ``amp_th``.
    Smoother movements give values nearer -1 (about -1.4 for a bell-shaped
    speed profile); NaN for fewer than 2 samples or no motion."""
    v = np.asarray(speed, dtype=float)
    if v.ndim != 1 or len(v) < 2 or not np.all(np.isfinite(v)) or not fs > 0:
        return float("nan")
    nfft = int(2 ** (np.ceil(np.log2(len(v))) + pad_level))
    mag = np.abs(np.fft.rfft(v, nfft))
    if not mag[0] > 0:
        return float("nan")
    mag = mag / mag[0]
    f = np.arange(len(mag)) * fs / nfft
    sel = f <= fc
    f, mag = f[sel], mag[sel]
    above = np.nonzero(mag >= amp_th)[0]
    f, mag = f[above[0]: above[-1] + 1], mag[above[0]: above[-1] + 1]
    if len(f) < 2:
        return float("nan")
    df = np.diff(f) / (f[-1] - f[0])
    return float(-np.sum(np.sqrt(df ** 2 + np.diff(mag) ** 2)))


def movements(speed: np.ndarray, usable: np.ndarray, dt: float, rel: float = MOVEMENT_REL,
              peak_min: float = MOVEMENT_SPEED, min_s: float = MOVEMENT_MIN_S) -> List[Tuple[int, int]]:
    """Discrete movements as [start, end) index ranges, in time order, each
    from onset to offset with a threshold relative to its own peak speed.

    Within each run of usable cycles, the fastest cycle not yet assigned is a
    movement's peak p if p >= ``peak_min``; the movement is the stretch of
    cycles around it with speed >= ``rel`` * p. What lies on either side of
    it (beyond the cycles below that threshold) is searched the same way, so
    a slower movement next to a faster one gets its own, lower threshold. A
    stretch shorter than ``min_s`` is no movement (and holds none)."""
    v = np.asarray(speed, float)
    ok = np.asarray(usable, bool) & np.isfinite(v)
    if v.shape != ok.shape or v.ndim != 1:
        raise ValueError("speed and usable must be 1-D arrays of one length")
    if not (0.0 < rel < 1.0) or not peak_min > 0 or not dt > 0:
        raise ValueError(f"segmentation needs 0 < rel < 1, peak_min > 0, dt > 0 (got {rel}, {peak_min}, {dt})")
    min_n = max(1, int(np.ceil(min_s / dt - 1e-9)))
    edges = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    todo = list(zip(np.nonzero(edges == 1)[0].tolist(), np.nonzero(edges == -1)[0].tolist()))
    found: List[Tuple[int, int]] = []
    while todo:
        lo, hi = todo.pop()
        if hi - lo < min_n:
            continue
        seg = v[lo:hi]
        i = int(np.argmax(seg))
        peak = seg[i]
        if not peak >= peak_min:
            continue
        below = seg < rel * peak
        left = np.nonzero(below[:i])[0]
        right = np.nonzero(below[i:])[0]
        a = lo + (int(left[-1]) + 1 if len(left) else 0)
        b = lo + (i + int(right[0]) if len(right) else hi - lo)
        if b - a >= min_n:
            found.append((a, b))
        todo.append((lo, a))
        todo.append((b, hi))
    return sorted(found)


#: Above this many points the lower hull is taken of each 0.1 mm column's
#: lowest point and the upper hull of its highest (a hull vertex is lost only
#: inside one column: an area error below 0.1 mm times the workspace's height).
HULL_EXACT_POINTS = 2_000
HULL_COLUMN = 1e-4


def _chain(points: np.ndarray) -> List[np.ndarray]:
    """One half of Andrew's monotone chain over points sorted by x."""
    h: List[np.ndarray] = []
    for p in points:
        while len(h) >= 2:
            a, b = h[-1] - h[-2], p - h[-2]
            if a[0] * b[1] - a[1] * b[0] > 0:
                break
            h.pop()
        h.append(p)
    return h


def hull_area(x: np.ndarray, y: np.ndarray) -> float:
    """Area of the convex hull of the points (x, y) (Andrew's monotone chain
    and the shoelace formula); 0 for fewer than 3 distinct points."""
    pts = np.unique(np.column_stack([np.asarray(x, float), np.asarray(y, float)]), axis=0)
    if len(pts) < 3:
        return 0.0
    if len(pts) > HULL_EXACT_POINTS:
        col = np.floor(pts[:, 0] / HULL_COLUMN).astype(np.int64)
        order = np.lexsort((pts[:, 1], col))
        col, p = col[order], pts[order]
        first = np.concatenate([[True], col[1:] != col[:-1]])
        last = np.concatenate([col[1:] != col[:-1], [True]])
        low, high = p[first], p[last]
    else:
        low = high = pts
    lower, upper = _chain(low), _chain(high[::-1])
    hull = np.array(lower[:-1] + upper[:-1])
    if len(hull) < 3:
        return 0.0
    hx, hy = hull[:, 0], hull[:, 1]
    return float(0.5 * abs(np.dot(hx, np.roll(hy, -1)) - np.dot(hy, np.roll(hx, -1))))


def work(force: np.ndarray, velocity: np.ndarray, dt: float, usable: np.ndarray) -> Tuple[float, float]:
    """The patient's positive and negative work on the handle (J): the sums of
    the positive and of the negative parts of the power F_Cn . x_Cn' times dt
    over the usable cycles (rectangle rule)."""
    p = np.einsum("ij,ij->i", force[usable], velocity[usable])
    return float(np.sum(np.clip(p, 0, None)) * dt), float(np.sum(np.clip(p, None, 0)) * dt)


def session_seconds(t: np.ndarray) -> float:
    """A session's length (s): the span of its estimates' times plus one mean
    cycle period, N (t_last - t_first) / (N - 1); 0 for one estimate. The SQL
    scans compute the same from the estimates table (``SESSION_SECONDS_SQL``)."""
    t = np.asarray(t, float)
    n = len(t)
    return float((t[-1] - t[0]) * n / (n - 1)) if n > 1 else 0.0


#: ``session_seconds`` as an SQL aggregate over one session's estimates
#: (DuckDB and Spark SQL).
SESSION_SECONDS_SQL = "CASE WHEN count(*) > 1 THEN (max(t) - min(t)) * count(*) / (count(*) - 1) ELSE 0.0E0 END"


def faults_per_hour(faults: float, seconds: float) -> Optional[float]:
    """Faults per hour of session: fault count / (seconds / 3600); None for no time."""
    return float(faults) * 3600.0 / seconds if seconds > 0 else None


#: ``faults_per_hour`` over a group of sessions (the rows ``faults``, ``seconds``)
#: in SQL: the total faults over the total time.
FAULTS_PER_HOUR_SQL = "sum(faults) * 3600.0E0 / sum(seconds)"


@dataclass
class SessionMetrics:
    """One session's metrics; None where no trusted cycle allows one."""

    cycles: int
    trusted_cycles: int
    untrusted_share: float
    duration_s: float
    active_s: Optional[float]
    rom_alpha: Optional[float]
    rom_beta: Optional[float]
    rom_tilt: Optional[float]
    workspace_area: Optional[float]
    movements: Optional[int]
    force_mean: Optional[float]
    force_peak: Optional[float]
    work_positive: Optional[float]
    work_negative: Optional[float]
    sparc: Optional[float]

    def as_dict(self) -> Dict[str, object]:
        return asdict(self)


#: Unit and meaning of each metric column of the sessions table (written as
#: the Parquet fields' ``unit`` and ``description`` metadata; docs/dataset.md
#: gives each one's definition and reference).
METRIC_UNITS: Dict[str, Tuple[str, str]] = {
    "cycles": ("1", "estimates in the session"),
    "trusted_cycles": ("1", "estimates without an UNTRUSTED flag"),
    "untrusted_share": ("1", "share of the estimates with an UNTRUSTED flag"),
    "duration_s": ("s", "session length: span of the estimate times plus one mean cycle period"),
    "active_s": ("s", "total time in movements (onset to offset)"),
    "rom_alpha": ("rad", "range of motion of the pantograph angle alpha (max - min)"),
    "rom_beta": ("rad", "range of motion of the pantograph angle beta (max - min)"),
    "rom_tilt": ("rad", "range of the bar's tilt from vertical (max - min)"),
    "workspace_area": ("m^2", "area of the convex hull of the handle's horizontal positions"),
    "movements": ("1", "discrete movements, onset to offset at 5 % of each one's peak speed"),
    "force_mean": ("N", "mean of |F_Cn|, the observable patient force at the handle"),
    "force_peak": ("N", "maximum of |F_Cn|"),
    "work_positive": ("J", "patient work along the handle's motion (power F_Cn . x_Cn' > 0)"),
    "work_negative": ("J", "patient work against the handle's motion (power < 0), negative"),
    "sparc": ("1", "median over the movements of the spectral arc length of the speed (nearer -1: smoother)"),
}


def session_metrics(t: np.ndarray, flags: np.ndarray, q: np.ndarray, tilt: np.ndarray, x_cn: np.ndarray,
                    x_cn_dot: np.ndarray, f_cn: np.ndarray, untrusted_mask: int) -> SessionMetrics:
    """Metrics of one session from its estimates in time order: ``t`` (s),
    ``flags``, ``q`` (N, 2), ``tilt`` (N,), ``x_cn``, ``x_cn_dot``, ``f_cn`` (N, 3)."""
    t = np.asarray(t, float)
    n = len(t)
    if n == 0:
        raise ValueError("a session without estimates has no metrics")
    dt = float(np.median(np.diff(t))) if n > 1 else 0.0
    trusted = (np.asarray(flags).astype(np.int64) & int(untrusted_mask)) == 0
    finite = np.all(np.isfinite(np.column_stack([q, tilt, x_cn, x_cn_dot, f_cn])), axis=1)
    ok = trusted & finite
    k = int(ok.sum())
    n_trusted = int(trusted.sum())
    duration = session_seconds(t)
    none: Dict[str, Optional[float]] = dict(
        active_s=None, rom_alpha=None, rom_beta=None, rom_tilt=None, workspace_area=None,
        movements=None, force_mean=None, force_peak=None, work_positive=None, work_negative=None, sparc=None)
    base = dict(cycles=n, trusted_cycles=n_trusted, untrusted_share=1.0 - n_trusted / n, duration_s=duration)
    if k == 0:
        return SessionMetrics(**base, **none)  # type: ignore[arg-type]
    speed = np.linalg.norm(x_cn_dot, axis=1)
    moves = movements(speed, ok, dt) if dt > 0 else []
    fs = 1.0 / dt if dt > 0 else 0.0
    sparcs = [sparc(speed[a:b], fs) for a, b in moves]
    sparcs = [s for s in sparcs if np.isfinite(s)]
    fmag = np.linalg.norm(f_cn[ok], axis=1)
    w_pos, w_neg = work(f_cn, x_cn_dot, dt, ok)
    rng = lambda v: float(np.max(v) - np.min(v))  # noqa: E731
    return SessionMetrics(
        **base,  # type: ignore[arg-type]
        active_s=float(sum(b - a for a, b in moves) * dt),
        rom_alpha=rng(q[ok, 0]),
        rom_beta=rng(q[ok, 1]),
        rom_tilt=rng(tilt[ok]),
        workspace_area=hull_area(x_cn[ok, 0], x_cn[ok, 1]),
        movements=len(moves),
        force_mean=float(np.mean(fmag)),
        force_peak=float(np.max(fmag)),
        work_positive=w_pos,
        work_negative=w_neg,
        sparc=float(np.median(sparcs)) if sparcs else None,
    )


__all__ = ["SessionMetrics", "session_metrics", "sparc", "movements", "hull_area", "work", "session_seconds",
           "faults_per_hour", "METRIC_UNITS", "SESSION_SECONDS_SQL", "FAULTS_PER_HOUR_SQL", "MOVEMENT_REL",
           "MOVEMENT_SPEED", "MOVEMENT_MIN_S"]

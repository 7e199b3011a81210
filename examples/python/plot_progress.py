#!/usr/bin/env python3
"""One patient's progress over the weeks, from an exported dataset's sessions table.

    python examples/python/plot_progress.py dataset/ --patient p001 --out progress.png

Range of motion (alpha, beta), peak observable force and smoothness (SPARC)
per session, against the session's date. Needs uhp, duckdb and matplotlib.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uhp.clinic import duckdb_connect  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--patient", default="p001")
    ap.add_argument("--out", type=Path, default=Path("out/progress.png"))
    a = ap.parse_args()
    con = duckdb_connect(a.dataset)
    rows = con.execute(
        "SELECT start_ns, rom_alpha, rom_beta, force_peak, sparc FROM sessions "
        "WHERE patient_id = ? AND trusted_cycles > 0 ORDER BY start_ns", [a.patient]).fetchall()
    if not rows:
        raise SystemExit(f"no session of patient {a.patient} in {a.dataset}")
    r = np.array(rows, dtype=float)
    days = (r[:, 0] - r[0, 0]) / 86_400e9
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    ax[0].plot(days, np.degrees(r[:, 1]), "o-", label="alpha")
    ax[0].plot(days, np.degrees(r[:, 2]), "s-", label="beta")
    ax[0].set_ylabel("range of motion (deg)")
    ax[0].legend()
    ax[1].plot(days, r[:, 3], "o-", color="C3")
    ax[1].set_ylabel("peak observable force (N)")
    ax[2].plot(days, r[:, 4], "o-", color="C2")
    ax[2].set_ylabel("SPARC (closer to 0: smoother)")
    for x in ax:
        x.set_xlabel("days since the first session")
        x.grid(alpha=0.3)
    fig.suptitle(f"Patient {a.patient}: {len(r)} sessions")
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"{len(r)} sessions of {a.patient} -> {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

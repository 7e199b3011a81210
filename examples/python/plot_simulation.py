#!/usr/bin/env python3
"""Simulate the UHP with a patient pulling on the handle, run the estimator,
and plot the contact point x_Cn and the contact force F_Cn against the truth.

    python examples/python/plot_simulation.py [--seconds 10] [--seed 1] [--out out/plot_simulation.png]

Needs uhp (pip install ./crates/uhp-py) and matplotlib. The force plotted is
the observable part of F_Cn (the component in the plane the handle can move
in); the normal component does no work and no model can see it.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import uhp  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/plot_simulation.png"))
    a = ap.parse_args()

    params = uhp.Params()  # paper Table 1
    sim = uhp.Simulator(params, seed=a.seed, human={"enabled": True})
    samples, truth = sim.run(int(round(a.seconds / sim.config["sample_period"])))
    est = uhp.Estimator(params).run(samples)

    t = est["t"]
    ok = (est["flags"] & uhp.FLAGS["UNTRUSTED"]) == 0
    ok &= (est["flags"] & uhp.FLAGS["WARMING_UP"]) == 0
    # Compare the observable parts only: project the true force with J_Cn at the true pose.
    pose, pose_ok = uhp.pose(params, truth["q"])
    f_true, _ = uhp.f_cn_observable(pose["j_cn"], truth["f_cn"])
    rmse = lambda e: float(np.sqrt(np.nanmean(e[ok] ** 2, axis=0)).max())  # noqa: E731
    x_err_mm = 1e3 * rmse(est["x_cn"] - truth["x_cn"])
    f_err = rmse(est["f_cn"] - f_true)
    f_err_obs = rmse(est["f_cn_observer"] - f_true)

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for k, axis in enumerate("xyz"):
        ax = axes[0, k]
        ax.plot(t, 1e3 * truth["x_cn"][:, k], color="0.3", lw=2.2, label="true")
        ax.plot(t, 1e3 * est["x_cn"][:, k], color="tab:blue", lw=1.0, label="estimate")
        ax.set_ylabel(f"x_Cn,{axis} (mm)")
        ax.set_title(f"contact point, {axis}")
        ax = axes[1, k]
        ax.plot(t, f_true[:, k], color="0.3", lw=2.2, label="true (observable part)")
        ax.plot(t, est["f_cn"][:, k], color="tab:orange", lw=0.8, label="inverse dynamics")
        ax.plot(t, est["f_cn_observer"][:, k], color="tab:green", lw=0.8, label="momentum observer")
        ax.set_ylabel(f"F_Cn,{axis} (N)")
        ax.set_xlabel("t (s)")
        ax.set_title(f"contact force, {axis}")
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[1, 0].legend(loc="best", fontsize=8)
    fig.suptitle(
        f"UHP simulated with a patient (seed {a.seed}): x_Cn RMSE {x_err_mm:.2f} mm, "
        f"F_Cn RMSE {f_err:.2f} N (inverse dynamics), {f_err_obs:.2f} N (observer)"
    )
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}: x_Cn RMSE {x_err_mm:.2f} mm, F_Cn RMSE {f_err:.2f} N / {f_err_obs:.2f} N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

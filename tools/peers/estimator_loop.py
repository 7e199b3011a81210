"""The streaming estimator per sample in plain Python (the per-sample loop a
user would write instead of uhp-py's batch API): pose from the SEA
kinematics and the inclinometer, the model-aided constant-acceleration
Kalman filter on q and the one on the drum angles, the model at the
filtered (q, q') (core_formulas.core_at), tau_c by inverse dynamics and the
minimum-norm F_Cn. It leaves out what the Rust Estimator does beyond that
(momentum observer, test-2 virtual sensor and its filters, quasi-static
split, range checks and flags), so it is a lower bound on the Python cost.

    python estimator_loop.py REF_DIR  ->  one JSON line
"""
import json
import math
import os
import statistics
import sys
import time

import numpy as np

import core_formulas as cf
from params import ANCHORS, K_S, L3

Q_JERK, Q_M_JERK = 2.0, 1.0e4
R_SEA, R_INC, R_QM = 3.0e-4 ** 2, 9.0e-4 ** 2, 1.2e-4 ** 2


class Math:
    sqrt, sin, cos, atan2, asin, maximum = math.sqrt, math.sin, math.cos, math.atan2, math.asin, max


class Kalman:
    """x'' = u + a, a driven by white jerk: state (x, x', a), P 3x3 (lists)."""

    def __init__(self, jerk, z, r):
        self.j = jerk
        self.x = [z, 0.0, 0.0]
        self.p = [[r, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 100.0]]

    def predict(self, dt, u, stiff):
        x, p, j = self.x, self.p, self.j
        h = 0.5 * dt * dt
        self.x = [x[0] + dt * x[1] + h * x[2] + h * u, x[1] + dt * x[2] + dt * u, x[2]]
        w = stiff * dt
        f = [[1.0 - 0.5 * w * dt, dt, h], [-w, 1.0, dt], [0.0, 0.0, 1.0]]
        fp = [[sum(f[r][k] * p[k][c] for k in range(3)) for c in range(3)] for r in range(3)]
        d2, d3 = dt * dt, dt * dt * dt
        q = [[d3 * d2 / 20, d3 * dt / 8, d3 / 6], [d3 * dt / 8, d3 / 3, d2 / 2], [d3 / 6, d2 / 2, dt]]
        self.p = [[sum(fp[r][k] * f[c][k] for k in range(3)) + q[r][c] * j for c in range(3)] for r in range(3)]

    def update(self, z, r):
        p = self.p
        s = p[0][0] + r
        k = [p[0][0] / s, p[1][0] / s, p[2][0] / s]
        y = z - self.x[0]
        self.x = [self.x[i] + k[i] * y for i in range(3)]
        n = [[p[a][b] - k[a] * p[0][b] for b in range(3)] for a in range(3)]
        self.p = [[0.5 * (n[a][b] + n[b][a]) for b in range(3)] for a in range(3)]


class Estimator:
    def __init__(self):
        self.qf = None
        self.mf = None
        self.last_t = None
        self.accel = (0.0, 0.0)
        self.stiff = (0.0, 0.0)

    def step(self, t, q_m1, q_m2, d_a, d_b, roll, pitch):
        dt = 1e-3 if self.last_t is None else t - self.last_t
        self.last_t = t
        _, a_sea, b_sea = cf.sea_forward(Math, q_m1, q_m2, d_a, d_b)
        sr, cr, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
        a_inc, b_inc = math.asin(cp * sr), math.atan2(sp, cp * cr)
        meas = ((a_sea, b_sea), (a_inc, b_inc))
        if self.qf is None:
            self.qf = [Kalman(Q_JERK, a_sea if i == 0 else b_sea, R_SEA) for i in range(2)]
            for i in range(2):
                self.qf[i].update((a_inc, b_inc)[i], R_INC)
            self.mf = [Kalman(Q_M_JERK, z, R_QM) for z in (q_m1, q_m2)]
        else:
            for i in range(2):
                f = self.qf[i]
                f.predict(dt, self.accel[i], self.stiff[i])
                f.update(meas[0][i], R_SEA)
                f.update(meas[1][i], R_INC)
                g = self.mf[i]
                g.predict(dt, 0.0, 0.0)
                g.update((q_m1, q_m2)[i], R_QM)
        (a, qd0, third0), (b, qd1, third1) = self.qf[0].x, self.qf[1].x
        sb, cb, sa, ca = math.sin(b), math.cos(b), math.sin(a), math.cos(a)
        x_tr = (-L3 * sb, L3 * sa * cb, L3 * (1 - ca * cb))
        o = cf.core_at(Math, x_tr, a, b, q_m1, q_m2, qd0, qd1, 0.0, 0.0)
        m00, m01, _, m11 = o[cf.M:cf.M + 4]
        c0, c1, g0, g1 = o[cf.C:cf.C + 4]
        jt = o[cf.J_TR:cf.J_TR + 6]  # row-major 3x2
        f = o[cf.F_TR:cf.F_TR + 3]
        tt0 = jt[0] * f[0] + jt[2] * f[1] + jt[4] * f[2]
        tt1 = jt[1] * f[0] + jt[3] * f[1] + jt[5] * f[2]
        det = m00 * m11 - m01 * m01
        r0, r1 = tt0 - c0 - g0, tt1 - c1 - g1
        acc = ((m11 * r0 - m01 * r1) / det, (m00 * r1 - m01 * r0) / det)
        # The cables' stiffness seen by each coordinate, diag(M^-1 J^T K J).
        kc = [[0.0] * 3 for _ in range(3)]
        for i, p in enumerate(ANCHORS):
            if o[cf.TENSION + i] > 0:
                d = (p[0] - x_tr[0], p[1] - x_tr[1], p[2] - x_tr[2])
                l2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                for r in range(3):
                    for c in range(3):
                        kc[r][c] += K_S[i] * d[r] * d[c] / l2
        kq = [[sum(jt[2 * r + i] * kc[r][s] * jt[2 * s + j] for r in range(3) for s in range(3))
               for j in range(2)] for i in range(2)]
        self.stiff = ((m11 * kq[0][0] - m01 * kq[1][0]) / det, (m00 * kq[1][1] - m01 * kq[0][1]) / det)
        self.accel = acc
        qdd = (third0 + acc[0], third1 + acc[1])
        tau = (m00 * qdd[0] + m01 * qdd[1] + c0 + g0 - tt0, m01 * qdd[0] + m11 * qdd[1] + c1 + g1 - tt1)
        jc = o[cf.J_CN:cf.J_CN + 6]
        a00 = jc[0] * jc[0] + jc[2] * jc[2] + jc[4] * jc[4]
        a01 = jc[0] * jc[1] + jc[2] * jc[3] + jc[4] * jc[5]
        a11 = jc[1] * jc[1] + jc[3] * jc[3] + jc[5] * jc[5]
        dj = a00 * a11 - a01 * a01
        y0, y1 = (a11 * tau[0] - a01 * tau[1]) / dj, (a00 * tau[1] - a01 * tau[0]) / dj
        f_cn = (jc[0] * y0 + jc[1] * y1, jc[2] * y0 + jc[3] * y1, jc[4] * y0 + jc[5] * y1)
        return (a, b, qd0, qd1) + tau + f_cn


def main():
    ref = sys.argv[1]
    n = json.load(open(os.path.join(ref, "est_in.json")))["rows"]
    x = np.fromfile(os.path.join(ref, "est_in.f64")).reshape(n, -1)
    rust = np.fromfile(os.path.join(ref, "est_out.f64")).reshape(n, -1)
    m = min(n, int(os.environ.get("UHP_PYLOOP_SAMPLES", "5000")))
    rows = [tuple(map(float, r[:7])) for r in x[:m]]
    times = []
    for _ in range(3):
        est = Estimator()
        t0 = time.perf_counter_ns()
        out = [est.step(*r) for r in rows]
        times.append((time.perf_counter_ns() - t0) / m)
    out = np.array(out)
    # Agreement with the Rust Estimator after its warm-up (q in rad, tau_c in N m).
    k = slice(200, m)
    dq = float(np.abs(out[k, 0:2] - rust[k, 0:2]).max())
    dtau = float(np.sqrt(np.mean((out[k, 4:6] - rust[k, 12:14]) ** 2)))
    print(json.dumps({"peer": "python_estimator_loop", "ns_per_sample": statistics.median(times),
                      "samples_per_s": 1e9 / statistics.median(times), "samples": m,
                      "max_abs_q_diff_vs_rust_rad": dq, "rms_tau_c_diff_vs_rust_nm": dtau}))


if __name__ == "__main__":
    main()

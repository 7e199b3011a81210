"""The strongest peer: the same stateless core built in CasADi (symbolic, its
derivatives by CasADi's AD), C code generated, compiled with
gcc -O3 -march=native and timed in a C loop over the reference inputs.

    python casadi_core.py REF_DIR BUILD_DIR  ->  prints one JSON line

Inputs per sample: q_m (2), d_ab (2), q' (2), q'' (2). Outputs: the core's
40 numbers in the order of core_out.json (benches/pipeline.rs reference).
"""
import json
import os
import subprocess
import sys

import casadi as ca
import numpy as np

from params import *  # noqa: F401,F403


def v3(x, y, z):
    return ca.vertcat(x, y, z)


def build():
    inp = ca.SX.sym("inp", 8)
    q_m, d_ab, qd, qdd = inp[0:2], inp[2:4], inp[4:6], inp[6:8]
    # SEA forward kinematics (Eqs. 5-6), closed form.
    la = d_ab[0] + L1 - R_M[0] * q_m[0]
    lb = d_ab[1] + L1 - R_M[1] * q_m[1]
    a0 = (la * la - L1 * L1) / (2 * L1)
    a1 = -L3 / L1
    b0 = (L1 * L1 - lb * lb) / (2 * L1)
    b1 = L3 / L1
    qa = a1 * a1 + b1 * b1 + 1
    qb = 2 * (a0 * a1 + b0 * b1) - 2 * L3
    qc = a0 * a0 + b0 * b0
    z = 2 * qc / (-qb + ca.sqrt(qb * qb - 4 * qa * qc))
    x_tr = v3(a0 + a1 * z, b0 + b1 * z, z)
    q_val = ca.vertcat(ca.atan2(x_tr[1], L3 - x_tr[2]), ca.asin(-x_tr[0] / L3))

    # The pantograph in q (docs/model.md Secs. 4, 6) with symbolic q, q'.
    q = ca.SX.sym("q", 2)
    w = ca.SX.sym("w", 2)
    sa, cA, sb, cb = ca.sin(q[0]), ca.cos(q[0]), ca.sin(q[1]), ca.cos(q[1])
    u_a = v3(sb, -sa * cb, cA * cb)
    p_e = v3(0, 0, L3)
    p_g = v3(0, 0, L3 + L10)
    x_tr_q = p_e - L3 * u_a
    c = u_a[2]
    s = L10 * c - ca.sqrt(L10 * L10 * c * c + L6 * L6 - L10 * L10)
    p_f = p_e + s * u_a
    u_t = (p_g - p_f) / L6
    x_cn = p_g - L8 * u_t
    centres = [p_e + C_E1 * u_a, p_f - C_E2 * u_a, p_g - C_E3 * u_t, p_g - C_ET * u_t]
    T = 0
    for k in range(4):
        v = ca.jtimes(centres[k], q, w)
        T += 0.5 * M_E[k] * ca.dot(v, v)
    jb, jt = J_BAR, J_TRANS
    T += 0.5 * (((1 - sb * sb) * jb[0] + sb * sb * jb[2]) * w[0] ** 2 + jb[1] * w[1] ** 2)
    gamma = ca.atan2(-u_t[1], u_t[2])
    delta = ca.asin(u_t[0])
    gd = ca.jtimes(gamma, q, w)
    dd = ca.jtimes(delta, q, w)
    T += 0.5 * (((1 - u_t[0] ** 2) * jt[0] + u_t[0] ** 2 * jt[2]) * gd ** 2 + jt[1] * dd ** 2)
    U = GRAVITY * sum(M_E[k] * centres[k][2] for k in range(4))
    M = ca.hessian(T, w)[0]
    cvec = ca.mtimes(ca.jacobian(ca.mtimes(M, w), q), w) - ca.gradient(T, q)
    g = ca.gradient(U, q)
    j_tr = ca.jacobian(x_tr_q, q)
    j_cn = ca.jacobian(x_cn, q)
    dyn = ca.Function("dyn", [q, w], [x_cn, j_tr, j_cn, M, cvec, g])
    x_cn_v, j_tr_v, j_cn_v, M_v, c_v, g_v = dyn(q_val, qd)

    # Cables: elongations, tensions (slack = 0), F_Tr (Eqs. 7-10).
    signs = (1, 1, -1, -1)
    lref = (L1, L1, L2, L2)
    tension = []
    f_tr = v3(0, 0, 0)
    for i, a in enumerate(ANCHORS):
        d = v3(*a) - x_tr
        li = ca.norm_2(d)
        e = li - lref[i] + signs[i] * R_M[i % 2] * q_m[i % 2]
        t = ca.fmax(K_S[i] * (N0[i] + e), 0)
        tension.append(t)
        f_tr += t * d / li
    tau_c = ca.mtimes(M_v, qdd) + c_v + g_v - ca.mtimes(j_tr_v.T, f_tr)
    a = ca.mtimes(j_cn_v.T, j_cn_v)
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    wv = ca.vertcat(a[1, 1] * tau_c[0] - a[0, 1] * tau_c[1], a[0, 0] * tau_c[1] - a[1, 0] * tau_c[0]) / det
    f_cn = ca.mtimes(j_cn_v, wv)
    rowmajor = lambda m: ca.vertcat(*[m[r, k] for r in range(m.shape[0]) for k in range(m.shape[1])])
    out = ca.vertcat(x_tr, q_val, x_cn_v, rowmajor(j_tr_v), rowmajor(j_cn_v), ca.vertcat(*tension), f_tr,
                     rowmajor(M_v), c_v, g_v, tau_c, f_cn)
    # Dense: a structural zero (d x_Tr / d alpha) must still take its slot.
    return ca.Function("uhp_core", [inp], [ca.densify(out)])


DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "uhp_core.h"
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec * 1e9 + t.tv_nsec; }
static double cpu(void) { struct timespec t; clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t); return t.tv_sec * 1e9 + t.tv_nsec; }
static int cmp(const void *a, const void *b) { double x = *(double *)a, y = *(double *)b; return (x > y) - (x < y); }
int main(int argc, char **argv) {
  int n = atoi(argv[3]), passes = atoi(argv[4]);
  double *in = malloc(sizeof(double) * 8 * n), *out = malloc(sizeof(double) * 40 * n);
  FILE *f = fopen(argv[1], "rb");
  if (!f || fread(in, sizeof(double), 8 * n, f) != (size_t)(8 * n)) { fprintf(stderr, "cannot read inputs\n"); return 1; }
  fclose(f);
  casadi_int iw[uhp_core_SZ_IW > 0 ? uhp_core_SZ_IW : 1];
  casadi_real w[uhp_core_SZ_W > 0 ? uhp_core_SZ_W : 1];
  const casadi_real *arg[uhp_core_SZ_ARG > 0 ? uhp_core_SZ_ARG : 1];
  casadi_real *res[uhp_core_SZ_RES > 0 ? uhp_core_SZ_RES : 1];
  double *per = malloc(sizeof(double) * passes), *percpu = malloc(sizeof(double) * passes);
  for (int p = 0; p < passes; p++) {
    double t0 = now(), c0 = cpu();
    for (int i = 0; i < n; i++) {
      arg[0] = in + 8 * i;
      res[0] = out + 40 * i;
      uhp_core(arg, res, iw, w, 0);
    }
    per[p] = (now() - t0) / n;
    percpu[p] = (cpu() - c0) / n;
  }
  qsort(per, passes, sizeof(double), cmp);
  qsort(percpu, passes, sizeof(double), cmp);
  f = fopen(argv[2], "wb");
  fwrite(out, sizeof(double), 40 * n, f);
  fclose(f);
  printf("%.3f %.3f %.3f %.3f %.3f\n", per[passes / 2], per[0], per[passes - 1], percpu[passes / 2], percpu[0]);
  return 0;
}
"""


def main():
    ref, build_dir = sys.argv[1], sys.argv[2]
    os.makedirs(build_dir, exist_ok=True)
    n = json.load(open(os.path.join(ref, "core_in.json")))["rows"]
    f = build()
    cwd = os.getcwd()
    os.chdir(build_dir)
    try:
        f.generate("uhp_core.c", {"with_header": True})
        open("driver.c", "w").write(DRIVER)
        cmd = ["gcc", "-O3", "-march=native", "-o", "casadi_core", "driver.c", "uhp_core.c", "-lm"]
        subprocess.run(cmd, check=True)
    finally:
        os.chdir(cwd)
    exe = os.path.join(build_dir, "casadi_core")
    out_path = os.path.join(build_dir, "core_out_casadi.f64")
    passes = int(os.environ.get("UHP_PEER_PASSES", "200"))
    r = subprocess.run([exe, os.path.join(ref, "core_in.f64"), out_path, str(n), str(passes)],
                       check=True, capture_output=True, text=True)
    med, lo, hi, cpu_med, cpu_min = map(float, r.stdout.split())
    ours = np.fromfile(out_path).reshape(n, 40)
    rust = np.fromfile(os.path.join(ref, "core_out.f64")).reshape(n, 40)
    scale = np.maximum(np.abs(rust).max(axis=0), 1e-12)
    err = float((np.abs(ours - rust) / scale).max())
    print(json.dumps({"peer": "casadi_c", "ns_per_sample": med, "min": lo, "max": hi, "cpu_median_ns": cpu_med, "cpu_min_ns": cpu_min, "samples": n,
                      "passes": passes, "max_rel_err_vs_rust": err, "exe": exe,
                      "compile": " ".join(cmd), "casadi": ca.__version__}))


if __name__ == "__main__":
    main()

"""uhp-py from Python: the streaming estimator in batches (Estimator.run) and
the stateless core through the batch model functions, against the peers.

    python uhp_py_bench.py REF_DIR  ->  JSON lines

`uhp_py_fused_*`: the core as one call, uhp.contact_force_estimate (threads
inside Rust: uhp.set_num_threads). `uhp_py_core_*`: the core chained from
the single model functions, sea_forward_kinematics,
q_from_x_tr, dynamics_terms, spring_elongation, tensions,
transmission_force, inverse_dynamics, contact_force_min_norm, each on a
block of samples (the Rust loop runs with the GIL released). With
`threads` = 2 the blocks are shared by two Python threads (both cores).
"""
import json
import os
import statistics
import sys
import threading
import time

import numpy as np
import uhp

from core_peers import load, rel_err


def core_block(p, x):
    q_m, d_ab, qd, qdd = x[:, 0:2], x[:, 2:4], x[:, 4:6], x[:, 6:8]
    x_tr, ok1 = uhp.sea_forward_kinematics(p, q_m, d_ab)
    q, ok2 = uhp.q_from_x_tr(p, x_tr)
    terms, ok3 = uhp.dynamics_terms(p, q, qd)
    elong = uhp.spring_elongation(p, x_tr, q_m)
    tension, _slack = uhp.tensions(p, elong)
    f_tr = uhp.transmission_force(p, x_tr, tension)
    tau_c, ok4 = uhp.inverse_dynamics(p, q, qd, qdd, f_tr)
    f_cn, _normal, ok5 = uhp.contact_force_min_norm(terms["j_cn"], tau_c)
    n = x.shape[0]
    return np.concatenate([x_tr, q, terms["x_cn"], terms["j_tr"].reshape(n, 6), terms["j_cn"].reshape(n, 6),
                           tension, f_tr, terms["m"].reshape(n, 4), terms["c"], terms["g"], tau_c, f_cn], axis=1)


def fused_call(p, x):
    """The same core as one uhp-py call (uhp.contact_force_estimate), from
    the columns of the block as a user holds them; its batch loop shares the
    block over uhp.get_num_threads() threads. The dict is the result."""
    return uhp.contact_force_estimate(p, x[:, 0:2], x[:, 2:4], x[:, 4:6], x[:, 6:8])


def fused_block(p, x):
    """The fused call's outputs as the 40 reference columns (for the check)."""
    d, ok = fused_call(p, x)
    n = x.shape[0]
    return np.concatenate([d["x_tr"], d["q"], d["x_cn"], d["j_tr"].reshape(n, 6), d["j_cn"].reshape(n, 6),
                           d["tension"], d["f_tr"], d["m"].reshape(n, 4), d["c"], d["g"], d["tau_c"], d["f_cn"]],
                          axis=1)


def time_fused(p, big, block, threads, reps):
    """ns per sample of the fused call in blocks (threads inside Rust): wall
    time median and min, and the median CPU time of the whole process (every
    thread), which a busy host inflates less than the wall time."""
    old = uhp.set_num_threads(threads)
    try:
        def run():
            for s in range(0, big.shape[0], block):
                fused_call(p, big[s:s + block])
        run()
        times, cpu = [], []
        for _ in range(reps):
            t0, c0 = time.perf_counter_ns(), time.process_time_ns()
            run()
            times.append((time.perf_counter_ns() - t0) / big.shape[0])
            cpu.append((time.process_time_ns() - c0) / big.shape[0])
        return statistics.median(times), min(times), statistics.median(cpu)
    finally:
        uhp.set_num_threads(old)


def run_blocks(p, x, block, threads):
    out = np.empty((x.shape[0], 40))
    starts = list(range(0, x.shape[0], block))

    def work(mine):
        for s in mine:
            out[s:s + block] = core_block(p, x[s:s + block])

    if threads == 1:
        work(starts)
    else:
        ts = [threading.Thread(target=work, args=(starts[i::threads],)) for i in range(threads)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
    return out


def main():
    ref = sys.argv[1]
    p = uhp.Params()
    reps = int(os.environ.get("UHP_PEER_REPS", "30"))
    block = int(os.environ.get("UHP_NUMPY_BLOCK", "8192"))
    x, rust = load(ref, "core_in"), load(ref, "core_out")
    big = np.tile(x, (8, 1))  # 65,536 samples: 8 blocks
    uhp.set_num_threads(1)  # the chained rows: threads are Python's
    for threads in (1, 2):
        out = run_blocks(p, big, block, threads)
        times = []
        for _ in range(reps):
            t0 = time.perf_counter_ns()
            run_blocks(p, big, block, threads)
            times.append((time.perf_counter_ns() - t0) / big.shape[0])
        print(json.dumps({"peer": f"uhp_py_core_{threads}t", "ns_per_sample": statistics.median(times),
                          "min": min(times), "block": block, "threads": threads, "samples": big.shape[0],
                          "max_rel_err_vs_rust": rel_err(out[:x.shape[0]], rust)}))
    # The same core as one call per block (what a user would call for it).
    for threads in (1, 2):
        med, lo, cpu = time_fused(p, big, block, threads, reps)
        print(json.dumps({"peer": f"uhp_py_fused_{threads}t", "ns_per_sample": med, "min": lo,
                          "process_cpu_ns": cpu, "block": block,
                          "threads": threads, "samples": big.shape[0],
                          "max_rel_err_vs_rust": rel_err(fused_block(p, x), rust)}))
    # The streaming estimator: batches of samples through Estimator.run.
    s = load(ref, "est_in")
    n = s.shape[0]
    samples = np.zeros(n, dtype=uhp.SAMPLE_DTYPE)
    samples["t"] = s[:, 0]
    samples["q_m"] = s[:, 1:3]
    samples["d_ab"] = s[:, 3:5]
    samples["inclinometer"] = s[:, 5:7]
    samples["tau_m"] = s[:, 7:9]
    if "f_cn" in samples.dtype.names:
        samples["f_cn"] = np.nan
    for batch in (1000, n):
        times = []
        for _ in range(max(3, reps // 5)):
            est = uhp.Estimator()
            t0 = time.perf_counter_ns()
            for k in range(0, n, batch):
                est.run(samples[k:k + batch])
            times.append((time.perf_counter_ns() - t0) / n)
        med = statistics.median(times)
        print(json.dumps({"peer": f"uhp_py_estimator_batch{batch}", "ns_per_sample": med,
                          "samples_per_s": 1e9 / med, "samples": n, "batch": batch}))
    # The same samples one Estimator.step call each (the per-sample binding cost).
    m = min(n, 5000)
    est = uhp.Estimator()
    t0 = time.perf_counter_ns()
    for k in range(m):
        est.step(samples[k])
    dt = (time.perf_counter_ns() - t0) / m
    print(json.dumps({"peer": "uhp_py_estimator_step_loop", "ns_per_sample": dt, "samples_per_s": 1e9 / dt,
                      "samples": m}))


if __name__ == "__main__":
    main()

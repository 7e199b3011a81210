"""The numpy and plain-Python peers of the stateless core (core_formulas.py),
timed on the reference inputs and checked against Rust's outputs.

    python core_peers.py REF_DIR  ->  one JSON line per peer
"""
import json
import math
import os
import statistics
import sys
import time

import numpy as np

import core_formulas as cf


class Numpy:
    sqrt, sin, cos, atan2, asin, maximum = np.sqrt, np.sin, np.cos, np.arctan2, np.arcsin, np.maximum


class Math:
    sqrt, sin, cos, atan2, asin, maximum = math.sqrt, math.sin, math.cos, math.atan2, math.asin, max


def load(ref, name):
    n = json.load(open(os.path.join(ref, name + ".json")))["rows"]
    return np.fromfile(os.path.join(ref, name + ".f64")).reshape(n, -1)


def rel_err(ours, rust):
    scale = np.maximum(np.abs(rust).max(axis=0), 1e-12)
    return float((np.abs(ours - rust) / scale).max())


def numpy_blocked(x, block):
    out = np.empty((x.shape[0], 40))
    for s in range(0, x.shape[0], block):
        cols = cf.core(Numpy, *x[s:s + block].T)
        for k, v in enumerate(cols):
            out[s:s + block, k] = v
    return out


def main():
    ref = sys.argv[1]
    x, rust = load(ref, "core_in"), load(ref, "core_out")
    n = x.shape[0]
    block = int(os.environ.get("UHP_NUMPY_BLOCK", "8192"))
    reps = int(os.environ.get("UHP_PEER_REPS", "30"))
    out = numpy_blocked(x, block)
    times, cpu = [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        numpy_blocked(x, block)
        times.append((time.perf_counter_ns() - t0) / n)
        cpu.append((time.thread_time_ns() - c0) / n)
    print(json.dumps({"peer": "numpy_blocked", "ns_per_sample": statistics.median(times), "min": min(times),
                      "cpu_median_ns": statistics.median(cpu), "cpu_min_ns": min(cpu),
                      "block": block, "samples": n, "reps": reps, "max_rel_err_vs_rust": rel_err(out, rust),
                      "numpy": np.__version__}))
    # One call over many samples (the temporaries no longer fit the caches).
    big = np.tile(x, (int(os.environ.get("UHP_NUMPY_BIG", "100000")) // n + 1, 1))
    t0 = time.perf_counter_ns()
    numpy_blocked(big, big.shape[0])
    print(json.dumps({"peer": "numpy_one_call", "ns_per_sample": (time.perf_counter_ns() - t0) / big.shape[0],
                      "samples": big.shape[0]}))
    # The same formulas per sample in plain Python.
    m = int(os.environ.get("UHP_PYLOOP_SAMPLES", "2000"))
    rows = [tuple(map(float, r)) for r in x[:m]]
    times, cpu = [], []
    outs = None
    for _ in range(max(3, reps // 10)):
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        outs = [cf.core(Math, *r) for r in rows]
        times.append((time.perf_counter_ns() - t0) / m)
        cpu.append((time.thread_time_ns() - c0) / m)
    print(json.dumps({"peer": "python_loop", "ns_per_sample": statistics.median(times), "min": min(times),
                      "cpu_median_ns": statistics.median(cpu),
                      "samples": m, "max_rel_err_vs_rust": rel_err(np.array(outs), rust[:m])}))


if __name__ == "__main__":
    main()

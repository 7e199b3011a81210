"""The stateless core in batch: numpy's blocked peer and uhp-py's one call
(contact_force_estimate, 1 and 2 threads), interleaved in one process so
that each round's ratio is taken in the same seconds (this host's speed
moves by 30 % from minute to minute).

    python fused_vs_numpy.py REF_DIR [ROUNDS]  ->  one line per round
"""
import statistics
import sys
import time

import numpy as np
import uhp

from core_peers import load, numpy_blocked
from uhp_py_bench import time_fused


def main():
    x = load(sys.argv[1], "core_in")
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    big = np.tile(x, (8, 1))  # 8 blocks of 8,192, as in uhp_py_bench.py
    p = uhp.Params()
    numpy_blocked(x, 8192)
    for _ in range(rounds):
        ts = []
        for _ in range(15):
            t0 = time.perf_counter_ns()
            numpy_blocked(x, 8192)
            ts.append((time.perf_counter_ns() - t0) / x.shape[0])
        npm = statistics.median(ts)
        f1 = time_fused(p, big, 8192, 1, 15)[0]
        f2, _, cpu2 = time_fused(p, big, 8192, 2, 15)
        print(f"numpy {npm:.0f} ns  uhp-py 1 thread {f1:.0f} ns ({npm / f1:.1f}x)  "
              f"2 threads {f2:.0f} ns ({npm / f2:.1f}x), process CPU {cpu2:.0f} ns", flush=True)


if __name__ == "__main__":
    main()

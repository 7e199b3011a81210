#!/usr/bin/env python3
"""What uhp-bridge costs the daemon: the pipeline benchmark's per-cycle path
(`pipeline cycles N`, the daemon's CycleOutputs on the simulated robot)
run alternately alone and with uhp-bridge on its service, every output at
1 kHz, a Zenoh router (tests/bridge/router.py) and one subscriber reading
every plain estimate; prints the benchmark's `cycle_path` line of each run
with `"bridge": true|false` (and what the subscriber received).

    python tools/bridge_cost.py --bench PIPELINE_BENCH [--runs 4] [--cycles 10000] [--bridge BIN]

Needs eclipse-zenoh (tests/bridge/requirements.txt). `cargo bench --bench
pipeline --no-run` prints the benchmark's path; the bridge is
crates/uhp-bridge/target/release/uhp-bridge (its own workspace).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time
import uuid

import zenoh

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from view_cost import free_port  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROBOT_ID = "uhp-bench"


def bench_row(args, bridge: bool) -> dict:
    svc = f"uhp-bridge-bench/{os.getpid()}-{uuid.uuid4().hex}"
    env = dict(os.environ, UHP_BENCH_SERVICE=svc)
    procs, received, session = [], [0], None
    if bridge:
        port = free_port()
        procs.append(subprocess.Popen([sys.executable, str(ROOT / "tests" / "bridge" / "router.py"),
                                       f"tcp/127.0.0.1:{port}"], stdout=subprocess.DEVNULL))
        tmp = pathlib.Path(tempfile.mkdtemp(prefix="uhp-bridge-cost-"))
        cfg = tmp / "uhp.toml"
        cfg.write_text(
            f'robot_id = "{ROBOT_ID}"\n[source]\nkind = "sim"\npacing = "realtime"\n'
            f'[bus]\ndbc = "{ROOT / "config" / "uhp.dbc"}"\n'
            f'[outputs]\nservice = "{svc}"\nmcap_dir = "{tmp}"\nstatus_ms = 0\n'
            f'[bridge]\nconnect = ["tcp/127.0.0.1:{port}"]\n'
            '[bridge.ros2.geometry]\nrate_hz = 1000.0\n'
        )
        time.sleep(1.0)
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", f'["tcp/127.0.0.1:{port}"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        session = zenoh.open(conf)
        lock = threading.Lock()

        def count(_):
            with lock:
                received[0] += 1

        sub = session.declare_subscriber(f"uhp/{ROBOT_ID}/estimate", count)
        procs.append(subprocess.Popen([args.bridge, "--config", str(cfg), "--status", "0"],
                                      stderr=subprocess.DEVNULL))
        time.sleep(1.0)
    bench = subprocess.Popen([args.bench, "cycles", str(args.cycles)], env=env, stdout=subprocess.PIPE, text=True)
    try:
        out, _ = bench.communicate(timeout=120 + args.cycles / 500)
    finally:
        if bench.poll() is None:
            bench.kill()
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)
        if session is not None:
            sub.undeclare()
            session.close()
    line = next(json.loads(ln) for ln in out.splitlines() if '"cycle_path' in ln)
    line["bridge"] = bridge
    if bridge:
        line["subscriber_received"] = received[0]
    return line


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bench", required=True, help="the pipeline benchmark's binary")
    ap.add_argument("--bridge", default=os.environ.get(
        "UHP_BRIDGE_BIN", str(ROOT / "crates" / "uhp-bridge" / "target" / "release" / "uhp-bridge")))
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--cycles", type=int, default=10_000)
    args = ap.parse_args()
    for _ in range(args.runs):
        for bridge in (False, True):
            print(json.dumps(bench_row(args, bridge)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

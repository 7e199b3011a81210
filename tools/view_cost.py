#!/usr/bin/env python3
"""What uhp-view costs the machine: CPU share of the viewer (and of the
daemon beside it) with one Foxglove WebSocket client reading everything,
at 100 Hz and at 1 kHz, and the daemon's CPU share with no viewer at all.

    python tools/view_cost.py [--seconds 15] [--daemon BIN] [--view BIN]
    python tools/view_cost.py --bench PIPELINE_BENCH [--runs 4] [--cycles 10000]

Needs the `websockets` package (tests/python/requirements-daemon.txt).
Each row: a fresh daemon on the simulated robot in real time, the viewer and
a client; CPU time (utime + stime of /proc/PID/stat) over a window after a
2 s warm-up, divided by the window's wall time (100 % = one core).

With `--bench` (the pipeline benchmark's binary, `cargo bench --bench
pipeline --no-run` prints its path): the daemon's per-cycle path
(`pipeline cycles N`, the daemon's code on the simulated robot), run
alternately alone and with the viewer at 100 Hz on its service
(`UHP_BENCH_SERVICE`) and one client reading every estimate; prints the
benchmark's `cycle_path` line of each run with `"viewer": true|false`.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import pathlib
import socket
import subprocess
import sys
import tempfile
import time
import uuid

import websockets

ROOT = pathlib.Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def client(port: int, seconds: float, at_edges=lambda: None) -> tuple[int, float, list]:
    """Messages of the estimate channel received in a window of `seconds`,
    the window's measured length, and what `at_edges()` returned at its start
    and end. The rate is taken over the window, not
    the connection: once the client stops reading, the viewer stops sending
    to it (its queue for the client is full), so the closing handshake waits
    out the client's close timeout."""
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None,
                                  close_timeout=1) as ws:
        while True:
            msg = json.loads(await ws.recv())
            if msg["op"] == "advertise":
                ch = next(c for c in msg["channels"] if c["topic"] == "/uhp/estimate")
                break
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": ch["id"]}]}))
        edges = [at_edges()]
        n, start = 0, time.time()
        end = start + seconds
        while time.time() < end:
            try:
                if isinstance(await asyncio.wait_for(ws.recv(), 0.5), bytes):
                    n += 1
            except asyncio.TimeoutError:
                pass
        window = time.time() - start
        edges.append(at_edges())
        return n, window, edges


def row(args, rate: float | None) -> dict:
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="uhp-view-cost-"))
    cfg = tmp / "uhp.toml"
    cfg.write_text(
        '[source]\nkind = "sim"\npacing = "realtime"\n'
        f'[bus]\ndbc = "{ROOT / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "uhp-view-cost/{os.getpid()}-{uuid.uuid4().hex}"\nmcap_dir = "{tmp}"\nstatus_ms = 0\n'
    )
    daemon = subprocess.Popen([args.daemon, "run", "--config", str(cfg), "-q"])
    view, port = None, free_port()
    try:
        if rate is not None:
            view = subprocess.Popen([args.view, "--config", str(cfg), "--bind", f"127.0.0.1:{port}",
                                     "--rate", str(rate), "--status", "0"], stderr=subprocess.DEVNULL)
        time.sleep(2.0)
        pids = [daemon.pid] + ([view.pid] if view else [])
        def snapshot():
            return [cpu_s(p) for p in pids], time.time()

        if view:
            got, window, [(c0, t0), (c1, t1)] = asyncio.run(client(port, args.seconds, snapshot))
        else:
            (c0, t0), got, window = snapshot(), 0, 1.0
            time.sleep(args.seconds)
            c1, t1 = snapshot()
        # CPU shares over the receiving window only (not the connection's set-up and close).
        share = [100 * (b - a) / (t1 - t0) for a, b in zip(c0, c1)]
        return {"rate": rate, "daemon_cpu_pct": round(share[0], 2),
                "view_cpu_pct": round(share[1], 2) if view else None,
                "received_per_s": round(got / window, 1)}
    finally:
        for p in (view, daemon):
            if p:
                p.terminate()
                p.wait(timeout=30)


def bench_row(args, viewer: bool) -> dict:
    svc = f"uhp-view-bench/{os.getpid()}-{uuid.uuid4().hex}"
    env = dict(os.environ, UHP_BENCH_SERVICE=svc)
    bench = subprocess.Popen([args.bench, "cycles", str(args.cycles)], env=env, stdout=subprocess.PIPE, text=True)
    view, got = None, None
    try:
        if viewer:
            port = free_port()
            view = subprocess.Popen([args.view, "--config", str(ROOT / "config" / "sim.toml"), "--service", svc,
                                     "--bind", f"127.0.0.1:{port}", "--rate", "100", "--status", "0"],
                                    stderr=subprocess.DEVNULL)
            time.sleep(1.0)
            got, _, _ = asyncio.run(client(port, args.cycles / 1000.0 - 2.0))
        out, _ = bench.communicate(timeout=120 + args.cycles / 500)
    finally:
        if view:
            view.terminate()
            view.wait(timeout=30)
        if bench.poll() is None:
            bench.kill()
    line = next(json.loads(ln) for ln in out.splitlines() if '"cycle_path' in ln)
    line["viewer"] = viewer
    if viewer:
        line["client_received"] = got
    return line


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--daemon", default=os.environ.get("UHP_DAEMON_BIN", str(ROOT / "target/release/uhp-daemon")))
    ap.add_argument("--view", default=os.environ.get("UHP_VIEW_BIN", str(ROOT / "target/release/uhp-view")))
    ap.add_argument("--bench", help="the pipeline benchmark's binary: per-cycle path with and without a viewer")
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--cycles", type=int, default=10_000)
    args = ap.parse_args()
    if args.bench:
        for _ in range(args.runs):
            for viewer in (False, True):
                print(json.dumps(bench_row(args, viewer)), flush=True)
        return 0
    for rate in (None, 100.0, 1000.0):
        print(json.dumps(row(args, rate)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

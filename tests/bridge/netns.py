#!/usr/bin/env python3
"""uhp-bridge across a host boundary: two network namespaces made here
("robot": uhp-daemon with the simulated robot, uhp-bridge, a Zenoh router;
"lab": the clients of tests/bridge/clients.py), joined by a veth pair.

Runs:
- 100 Hz and 1 kHz, reliable and best effort: every estimate the clients received is byte for byte
  the MCAP log's (plain key and ROS 2 uhp_msgs/msg/Estimate), the
  geometry topics carry the log's F_Cn and x_Cn at its cycle-close time,
  the diagnostics are the log's records; the topics are in the ROS 2 graph
  with their types; the bridge listens on no port; reliable delivery loses none, best effort's drops are
  counted; losses and latency (daemon publish to client arrival, one
  clock: namespaces share it) are printed;
- restarts, with the daemon in a private iceoryx2 root: the bridge, then
  the router, are stopped and started again during a run, then the daemon
  is: only estimates published during each outage are missing, and they are
  counted.

Needs root (namespaces): without it prints `NOT CHECKED: ...` and exits 3.
Exit 0 when every check held, 1 otherwise.

  python tests/bridge/netns.py [--daemon BIN] [--bridge BIN]
"""

import argparse
import os
import pathlib
import pickle
import shutil
import signal
import statistics
import struct
import subprocess
import sys
import threading
import time
import uuid

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

ROOT = pathlib.Path(__file__).resolve().parents[2]
HERE = pathlib.Path(__file__).resolve().parent
MSG_DIR = ROOT / "packaging" / "ros2" / "uhp_msgs" / "msg"
ROBOT_ID = "uhp-netns"
NET = "10.213.77"
PORT = 7447


def sh(*cmd, check=True):
    return subprocess.run(cmd, check=check, capture_output=True, text=True)


class Namespaces:
    def __init__(self):
        tag = f"{os.getpid() % 100000}"
        self.robot, self.lab = f"uhpz-robot-{tag}", f"uhpz-lab-{tag}"
        sh("ip", "netns", "add", self.robot)
        sh("ip", "netns", "add", self.lab)
        sh("ip", "link", "add", "uhpz-r", "netns", self.robot, "type", "veth", "peer", "name", "uhpz-l", "netns", self.lab)
        for ns, dev, addr in ((self.robot, "uhpz-r", f"{NET}.1/24"), (self.lab, "uhpz-l", f"{NET}.2/24")):
            sh("ip", "-n", ns, "addr", "add", addr, "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")

    def close(self):
        for ns in (self.robot, self.lab):
            sh("ip", "netns", "del", ns, check=False)


class Proc:
    """A process in a namespace, its output collected line by line."""

    def __init__(self, ns, name, cmd):
        self.name = name
        self.lines: list[str] = []
        self.p = subprocess.Popen(["ip", "netns", "exec", ns, *cmd], stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text, timeout=60.0, count=1):
        deadline = time.time() + timeout
        while sum(text in l for l in self.lines) < count:
            if self.p.poll() is not None:
                time.sleep(0.2)
                raise AssertionError(f"{self.name} exited ({self.p.returncode}): {self.lines[-30:]}")
            if time.time() > deadline:
                raise AssertionError(f"{self.name} never said {text!r}: {self.lines[-30:]}")
            time.sleep(0.02)

    def stop(self, timeout=30):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        time.sleep(0.1)
        return self.p.returncode


def write_config(tmp: pathlib.Path, rate: float, private_root: bool, reliability: str) -> pathlib.Path:
    root = ""
    if private_root:
        ipc = tmp / "ipc"
        ipc.mkdir(mode=0o700, exist_ok=True)
        root = f'iceoryx2_root = "{ipc}"\n'
    cfg = tmp / "uhp.toml"
    cfg.write_text(
        f'robot_id = "{ROBOT_ID}"\n'
        '[source]\nkind = "sim"\npacing = "realtime"\n'
        f'[bus]\ndbc = "{ROOT / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "uhp-netns/{os.getpid()}-{uuid.uuid4().hex}"\n{root}'
        f'mcap_dir = "{tmp / "logs"}"\nflush_ms = 200\nstatus_ms = 0\n'
        f'[bridge.plain]\nrate_hz = {rate}\nreliability = "{reliability}"\n'
        f'[bridge.ros2.estimate]\nrate_hz = {rate}\nreliability = "{reliability}"\n'
        f'[bridge.ros2.geometry]\nrate_hz = {rate}\nreliability = "{reliability}"\n'
    )
    return cfg


def logged(tmp: pathlib.Path):
    """The run's logs: estimates by CDR bytes (daemon run, sequence,
    decoded) in log order, and the diagnostics records' bytes."""
    est, diag = {}, []
    for run, path in enumerate(sorted((tmp / "logs").glob("*.mcap"))):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, message, msg in reader.iter_decoded_messages(topics=["/uhp/estimate", "/uhp/diagnostics"]):
                if channel.topic == "/uhp/estimate":
                    est[message.data] = (run, msg.sequence, msg)
                else:
                    diag.append(message.data)
    return est, diag


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


class Checks:
    def __init__(self):
        self.failed: list[str] = []
        self.passed = 0

    def check(self, ok: bool, what: str):
        if ok:
            self.passed += 1
        else:
            self.failed.append(what)
            print(f"FAILED: {what}", flush=True)


def analyse(c: Checks, label: str, tmp: pathlib.Path, got: dict, every: int, outages, lossless: bool):
    """Compare what the clients got with the log; `outages`: (name, t0_ns)
    of each interruption, whose gap is counted; `lossless`: no other
    estimate may be missing (else the others are counted as dropped).
    Returns the figures."""
    est, diag = logged(tmp)
    c.check(len(est) > 0, f"{label}: the daemon logged estimates")
    expected = {b: v for b, v in est.items() if v[1] % every == 0}
    plain = [g for g in got["plain"] if g[1].endswith("/estimate")]
    pdiag = [g for g in got["plain"] if g[1].endswith("/diagnostics")]
    ros = {}
    for g in got["ros2"]:
        ros.setdefault(g[1], []).append(g)
    # Plain key: the log's bytes, with the schema named in the encoding.
    c.check(all(p[2] in expected for p in plain), f"{label}: every plain estimate is byte for byte a logged one at the stride")
    c.check(all("application/cdr" in p[3] and "uhp_msgs/msg/Estimate" in p[3] for p in plain), f"{label}: plain encoding names CDR and the schema")
    # ROS 2 estimate: the same bytes, decoded by the SDK to the log's values.
    rest = ros.get("/uhp/estimate", [])
    c.check(all(r[3] in expected for r in rest), f"{label}: every ROS 2 estimate is byte for byte a logged one")
    c.check(all(r[5]["sequence"] == expected[r[3]][1] and list(r[5]["x_cn"]) == list(expected[r[3]][2].x_cn)
                for r in rest if r[3] in expected), f"{label}: the SDK decodes the ROS 2 estimate to the log's values")
    # Attachments: 8-byte sequence +1 each, timestamp, 16-byte GID sequence.
    for topic, rs in ros.items():
        seqs = [struct.unpack_from("<q", r[4])[0] for r in rs]
        c.check(all(len(r[4]) == 33 and r[4][16] == 16 for r in rs), f"{label}: {topic} attachments are rmw_zenoh's")
        c.check(len({r[4][17:] for r in rs}) <= 2 and all(b > a for a, b in zip(seqs, seqs[1:]) if b > 1),
                f"{label}: {topic} attachment sequence increases, one GID per bridge run")
    # Geometry: F_Cn and x_Cn of the logged cycle closed at the header stamp.
    by_close = {v[2].t_close_ns: v for v in est.values()}
    for topic, field, conv in (("/uhp/f_cn", "f_cn", lambda m: m["wrench"]["force"]),
                               ("/uhp/x_cn", "x_cn", lambda m: m["point"])):
        rs = ros.get(topic, [])
        ok = True
        for r in rs:
            h = r[5]["header"]
            v = by_close.get(h["stamp"]["sec"] * 1_000_000_000 + h["stamp"]["nanosec"])
            vec = conv(r[5])
            ok = ok and v is not None and h["frame_id"] == "uhp_base" and [vec["x"], vec["y"], vec["z"]] == list(getattr(v[2], field))
        c.check(ok and len(rs) > 0, f"{label}: {topic} carries the log's {field} at the cycle-close stamp ({len(rs)} samples)")
    # Diagnostics: the log's records, in order.
    for name, ds in (("plain", [p[2] for p in pdiag]), ("ROS 2", [r[3] for r in ros.get("/uhp/diagnostics", [])])):
        c.check(len(ds) > 0 and all(d in diag for d in ds) and [diag.index(d) for d in ds] == sorted(diag.index(d) for d in ds),
                f"{label}: {name} diagnostics are the log's records in order ({len(ds)} of {len(diag)})")
    # Losses: expected estimates not received, each inside an outage's
    # window or before the first one received of its daemon run.
    figures = {}
    for name, samples, key in (("plain", plain, 2), ("ROS 2", rest, 3)):
        got_b = {s[key] for s in samples}
        missing = [v for b, v in expected.items() if b not in got_b]
        first = {}
        for s in samples:
            r = expected.get(s[key])
            if r is not None:
                first[r[0]] = min(first.get(r[0], 1 << 62), r[1])
        published = sorted(expected[s[key]][2].t_publish_ns for s in samples if s[key] in expected)
        # Each outage's gap: between the last estimate received that was
        # published before it and the first one published after it.
        windows = []
        for o, t0 in outages:
            resume = next((t for t in published if t > t0), 1 << 62)
            before = max((t for t in published if t <= t0), default=0)
            windows.append((o, before + 1, resume))
        counted = {"start": 0, **{o: 0 for o, _ in outages}}
        outside = []
        for run, seq, m in missing:
            inside = [o for o, a0, a1 in windows if a0 <= m.t_publish_ns < a1]
            if inside:
                counted[inside[-1]] += 1
            elif seq < first.get(run, 1 << 62):
                counted["start"] += 1
            else:
                outside.append(seq)
        if lossless:
            c.check(not outside, f"{label}: {name}: no estimate lost outside the counted gaps (lost elsewhere: {outside[:10]})")
        else:
            counted["dropped"] = len(outside)
        lat = [(s[0] - expected[s[key]][2].t_publish_ns) / 1e6 for s in samples if s[key] in expected]
        resumed = {o: sum(1 for s in samples if s[key] in expected and expected[s[key]][2].t_publish_ns > t0)
                   for o, t0 in outages}
        c.check(all(n > 0 for n in resumed.values()), f"{label}: {name}: estimates arrive again after each outage: {resumed}")
        figures[name] = dict(expected=len(expected), received=len(got_b & set(expected)), gaps=counted,
                             median_ms=statistics.median(lat) if lat else float("nan"),
                             p99_ms=pct(lat, 0.99) if lat else float("nan"))
        print(f"{label}: {name}: {figures[name]['received']} of {len(expected)} estimates; counted gaps {counted}; "
              f"latency median {figures[name]['median_ms']:.3f} ms, p99 {figures[name]['p99_ms']:.3f} ms", flush=True)
    return figures


def run(c: Checks, ns: Namespaces, a, label: str, rate: float, private_root: bool, scenario,
        reliability="best_effort", lossless=True):
    tmp = pathlib.Path(a.tmp) / label.replace(" ", "-")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    cfg = write_config(tmp, rate, private_root, reliability)
    router_cmd = [sys.executable, str(HERE / "router.py"), f"tcp/{NET}.1:{PORT}", f"tcp/127.0.0.1:{PORT}"]
    bridge_cmd = [a.bridge, "--config", str(cfg), "--status", "0"]
    procs = {}
    try:
        procs["router"] = Proc(ns.robot, "router", router_cmd)
        procs["router"].wait_for("router: up")
        procs["bridge"] = Proc(ns.robot, "uhp-bridge", bridge_cmd)
        procs["bridge"].wait_for("connected to 1 Zenoh router")
        # The default (client mode, no `listen`): no listening socket, TCP or UDP.
        listening = sh("ip", "netns", "exec", ns.robot, "ss", "-Hltunp").stdout
        c.check(f"pid={procs['bridge'].p.pid}," not in listening and "pid=" in listening,
                f"{label}: the bridge listens on no port (the router does): {listening.strip()}")
        out = tmp / "clients.pickle"
        procs["clients"] = Proc(ns.lab, "clients", [a.python, str(HERE / "clients.py"), "--router", f"{NET}.1:{PORT}",
                                                    "--robot-id", ROBOT_ID, "--msg-dir", str(MSG_DIR), "--out", str(out)])
        procs["clients"].wait_for("clients: topics", timeout=90)
        outages = scenario(ns, a, cfg, procs, router_cmd, bridge_cmd)
        time.sleep(1.5)
        procs["clients"].stop(timeout=120)
        with open(out, "rb") as f:
            got = pickle.load(f)
    finally:
        for p in procs.values():
            p.stop()
    print(f"{label}: topics seen by the ROS 2 client: {got['topics']}")
    want = {"/uhp/estimate": "uhp_msgs/msg/Estimate", "/uhp/diagnostics": "uhp_msgs/msg/Diagnostics",
            "/uhp/f_cn": "geometry_msgs/msg/WrenchStamped", "/uhp/x_cn": "geometry_msgs/msg/PointStamped"}
    c.check(dict((n, ts[0]) for n, ts in got["topics"]) == want, f"{label}: `ros2 topic list -t` shows the four topics and types")
    schema = got["schemas"].get(f"uhp/{ROBOT_ID}/schema/estimate")
    c.check(schema is not None and schema[0] == (MSG_DIR / "Estimate.msg").read_text(), f"{label}: the plain estimate's schema is the shipped .msg")
    every = round(1000 / rate)
    figures = analyse(c, label, tmp, got, every, outages, lossless)
    bridge_said = "\n".join(procs["bridge"].lines)
    print(f"{label}: {next((l for l in reversed(procs['bridge'].lines) if 'stopped;' in l), 'uhp-bridge: no exit line')}", flush=True)
    return figures, bridge_said


def daemon(ns, a, cfg, seconds):
    return subprocess.Popen(["ip", "netns", "exec", ns.robot, a.daemon, "run", "--config", str(cfg),
                             "--duration", str(seconds), "-q"])


def steady(seconds):
    def scenario(ns, a, cfg, procs, router_cmd, bridge_cmd):
        d = daemon(ns, a, cfg, seconds)
        assert d.wait(timeout=seconds + 120) == 0, "the daemon failed"
        return ()
    return scenario


def restarts(ns, a, cfg, procs, router_cmd, bridge_cmd):
    """Bridge restart at 1.5 s, router restart at 4 s of a 7 s daemon run,
    then a second daemon run of 3 s."""
    outages = []
    d = daemon(ns, a, cfg, 7)
    time.sleep(1.5)
    outages.append(("bridge restart", time.time_ns()))
    procs["bridge"].stop()
    procs["bridge"] = Proc(ns.robot, "uhp-bridge", bridge_cmd)
    procs["bridge"].wait_for("connected to 1 Zenoh router")
    time.sleep(max(0.0, 4.0 - 1.5 - 0.5))
    outages.append(("router restart", time.time_ns()))
    procs["router"].stop()
    procs["router"] = Proc(ns.robot, "router", router_cmd)
    procs["router"].wait_for("router: up")
    assert d.wait(timeout=120) == 0, "the first daemon failed"
    procs["bridge"].wait_for("no daemon is publishing", timeout=30)
    outages.append(("daemon restart", time.time_ns()))
    d = daemon(ns, a, cfg, 3)
    assert d.wait(timeout=120) == 0, "the second daemon failed"
    return outages


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--daemon", default=os.environ.get("UHP_DAEMON_BIN", str(ROOT / "target" / "release" / "uhp-daemon")))
    ap.add_argument("--bridge", default=os.environ.get("UHP_BRIDGE_BIN", str(ROOT / "crates" / "uhp-bridge" / "target" / "release" / "uhp-bridge")))
    ap.add_argument("--python", default=sys.executable, help="the Python with eclipse-zenoh and zenoh-ros2-sdk")
    ap.add_argument("--tmp", default=str(ROOT / "target" / "bridge-netns"))
    a = ap.parse_args()
    if os.geteuid() != 0:
        print("NOT CHECKED: bridge across network namespaces: making namespaces needs root", flush=True)
        return 3
    for b in (a.daemon, a.bridge):
        if not os.access(b, os.X_OK):
            print(f"FAILED: {b} is not an executable: build it first", flush=True)
            return 1
    try:
        ns = Namespaces()
    except subprocess.CalledProcessError as e:
        print(f"NOT CHECKED: bridge across network namespaces: cannot make them here ({e.stderr.strip()})", flush=True)
        return 3
    c = Checks()
    try:
        # Reliable loses nothing; best effort drops what a busy link or
        # client cannot take at once (counted and printed).
        for rate in (100.0, 1000.0):
            hz = "100 Hz" if rate == 100.0 else "1 kHz"
            run(c, ns, a, f"{hz} reliable", rate, False, steady(6), reliability="reliable")
            run(c, ns, a, f"{hz} best effort", rate, False, steady(6), lossless=False)
        figures, said = run(c, ns, a, "restarts", 100.0, True, restarts, reliability="reliable")
        for name, f in figures.items():
            c.check(all(f["gaps"].get(k, 0) < f["expected"] / 4 for k in ("bridge restart", "router restart", "daemon restart")),
                    f"{name}: each restart loses a part of the run only: {f['gaps']}")
        c.check("a daemon is publishing" in said, "the restarted bridge followed the second daemon in the private root")
        c.check(" 1 daemon restarts" in said, "the restarted bridge counted the daemon restart")
    finally:
        ns.close()
    print(f"bridge across network namespaces: {c.passed} passed, {len(c.failed)} failed", flush=True)
    return 1 if c.failed else 0


if __name__ == "__main__":
    sys.exit(main())

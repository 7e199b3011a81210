"""The Python iceoryx2 subscriber example receives estimates from a running
uhp-daemon; its ctypes layout equals the Rust payload's."""

import ctypes
import importlib.util
import os
import pathlib
import subprocess
import sys
import time
import uuid

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "python" / "uhp_subscriber.py"


def daemon_bin() -> str:
    b = os.environ.get("UHP_DAEMON_BIN") or str(ROOT / "target" / "release" / "uhp-daemon")
    assert os.path.exists(b), f"uhp-daemon binary not found at {b}: build it or set UHP_DAEMON_BIN"
    return b


def example():
    spec = importlib.util.spec_from_file_location("uhp_subscriber", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def start_daemon(tmp: pathlib.Path, seconds: float):
    service = f"uhp-pytest/{uuid.uuid4().hex}"
    cfg = tmp / "uhp.toml"
    cfg.write_text(
        f'[source]\nkind = "sim"\n[bus]\ndbc = "{ROOT / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "{service}"\nmcap = false\nstatus_ms = 0\n'
    )
    p = subprocess.Popen([daemon_bin(), "run", "--config", str(cfg), "--duration", str(seconds), "-q"])
    return p, service


def open_subscriber(mod, service, timeout=10.0):
    deadline = time.time() + timeout
    while True:
        try:
            return mod.Subscriber(service)
        except Exception:
            if time.time() > deadline:
                raise
            time.sleep(0.05)


def test_ctypes_layout_equals_the_rust_payload():
    mod = example()
    out = subprocess.run([daemon_bin(), "layout"], check=True, capture_output=True, text=True).stdout.splitlines()
    head = out[0].split()
    assert head[1] == mod.EstimateMessage.type_name()
    assert int(head[3]) == ctypes.sizeof(mod.EstimateMessage)
    assert int(head[5]) == ctypes.alignment(mod.EstimateMessage)
    for line in out[1:]:
        offset, ctype, count, name = line.split()
        part, field = name.split(".")
        outer = getattr(mod.EstimateMessage, part)
        inner = getattr(type(getattr(mod.EstimateMessage(), part)), field)
        assert outer.offset + inner.offset == int(offset), name
        assert inner.size == int(count) * (8 if ctype.endswith("64") else 4), name


def test_python_subscriber_receives_estimates(tmp_path):
    mod = example()
    p, service = start_daemon(tmp_path, 4)
    try:
        sub = open_subscriber(mod, service)
        got = []
        deadline = time.time() + 30
        while len(got) < 1000:
            assert time.time() < deadline, f"only {len(got)} estimates"
            got += sub.receive(0.2)
        seqs = [m.header.sequence for m in got]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "no estimate lost"
        for m in got:
            assert m.header.layout_version == 2
            assert abs(m.estimate.x_cn[2] - 0.574) < 0.05
            if m.header.sequence >= 200:
                assert all(0.0 < s < 50.0 for s in m.estimate.f_cn_sigma), list(m.estimate.f_cn_sigma)
            assert m.header.t_first_frame_ns <= m.header.t_close_ns <= m.header.t_publish_ns
        # The example itself, as a user runs it.
        r = subprocess.run(
            [sys.executable, str(EXAMPLE), "--service", service, "--count", "10"],
            capture_output=True, text=True, timeout=30,
        )
        assert r.returncode == 0, r.stderr
        assert len([l for l in r.stdout.splitlines() if l.startswith("#")]) == 10
    finally:
        p.wait(timeout=30)
    assert p.returncode == 0

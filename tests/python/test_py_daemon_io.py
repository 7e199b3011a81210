"""Reading a daemon MCAP log (uhp.read_mcap) and receiving the daemon's
iceoryx2 estimates (uhp.live.Subscriber), against a running uhp-daemon."""
from __future__ import annotations

import ctypes
import subprocess
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

import uhp

HEADER_COMPARED = ["layout_version", "cycle_flags", "sequence", "sync_counter", "frames",
                   "missing_messages", "stale_messages", "t_first_frame_ns"]


def _config(tmp: Path, repo: Path, service: str, pacing: str, mcap: bool, seed: int = 11) -> Path:
    cfg = tmp / "uhp.toml"
    cfg.write_text(
        f'[source]\nkind = "sim"\npacing = "{pacing}"\n'
        f'[sim]\nseed = {seed}\n[sim.human]\nenabled = true\n'
        f'[bus]\ndbc = "{repo / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "{service}"\nmcap = {"true" if mcap else "false"}\n'
        f'mcap_dir = "{tmp / "logs"}"\nstatus_ms = 0\n'
        # Chunks of 64 KiB: a fast 2 s run is written within one flush, and
        # with the default chunk size the whole log could be one chunk (a
        # file cut in half would then hold no complete message).
        'chunk_bytes = 65536\n'
    )
    return cfg


@pytest.fixture(scope="module")
def daemon_log(tmp_path_factory, repo_root, uhp_daemon_bin):
    """Two seconds of the simulated robot through the real daemon, fast."""
    tmp = tmp_path_factory.mktemp("daemon_log")
    cfg = _config(tmp, repo_root, f"uhp-pytest/{uuid.uuid4().hex}", "fast", True)
    subprocess.run([uhp_daemon_bin, "run", "--config", str(cfg), "--duration", "2", "-q"], check=True, timeout=300)
    files = sorted((tmp / "logs").glob("*.mcap"))
    assert len(files) == 1
    return cfg, files[0]


def test_read_mcap(daemon_log):
    _, path = daemon_log
    log = uhp.read_mcap(path)
    assert log.problems == []
    n = len(log.messages)
    assert 1990 <= n <= 2001 and log.messages.dtype == uhp.MESSAGE_DTYPE
    assert len(log.frames) >= 7 * (n - 1) and log.frames.dtype == uhp.CAN_FRAME_DTYPE
    assert log.diagnostics >= 1
    np.testing.assert_array_equal(log.headers["sequence"], np.arange(n))
    assert np.all(log.headers["layout_version"] == uhp.live.LAYOUT_VERSION)
    est = log.estimates
    assert np.isfinite(est["x_cn"][200:]).all() and np.nanmax(np.abs(est["f_cn"][500:])) > 1.0
    # A directory reads the same.
    assert uhp.read_mcap(path.parent).messages.tobytes() == log.messages.tobytes()


def test_read_mcap_agrees_with_the_python_mcap_reader(daemon_log):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    _, path = daemon_log
    log = uhp.read_mcap(path)
    x_cn, flags, seq = [], [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, ros in reader.iter_decoded_messages(topics=["/uhp/estimate"]):
            x_cn.append(list(ros.x_cn))
            flags.append(ros.flags)
            seq.append(ros.sequence)
    np.testing.assert_array_equal(np.array(x_cn), log.estimates["x_cn"])
    np.testing.assert_array_equal(np.array(flags), log.estimates["flags"])
    np.testing.assert_array_equal(np.array(seq), log.headers["sequence"])


def test_decoder_reproduces_the_daemon_from_its_own_log(daemon_log):
    """The logged raw frames through uhp.Decoder give the logged estimates."""
    cfg, path = daemon_log
    log = uhp.read_mcap(path)
    dec = uhp.Decoder(cfg)
    s1, m1 = dec.feed(log.frames)
    s2, m2 = dec.finish()
    msgs = np.concatenate([m1, m2])
    assert len(msgs) == len(log.messages)
    assert msgs["estimate"].tobytes() == log.estimates.tobytes()
    for name in HEADER_COMPARED:
        np.testing.assert_array_equal(msgs["header"][name], log.headers[name], err_msg=name)


def test_read_mcap_dataframe(daemon_log):
    _, path = daemon_log
    df = uhp.read_mcap(path, dataframe=True)
    assert df.index.name == "t" and "x_cn[0]" in df.columns and "sequence" in df.columns
    assert len(df) == len(uhp.read_mcap(path).messages)


def test_read_mcap_cut_file(daemon_log, tmp_path):
    _, path = daemon_log
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    log = uhp.read_mcap(cut)
    full = uhp.read_mcap(path)
    assert 0 < len(log.messages) < len(full.messages)
    assert log.messages.tobytes() == full.messages[: len(log.messages)].tobytes()
    assert log.problems and "cut.mcap" in log.problems[0]


def test_read_mcap_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        uhp.read_mcap(tmp_path / "none.mcap")
    with pytest.raises(ValueError, match="no .mcap files"):
        uhp.read_mcap(tmp_path)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    log = uhp.read_mcap(junk)
    assert len(log.messages) == 0 and log.problems


def test_ctypes_message_is_the_daemon_layout(uhp_daemon_bin):
    M = uhp.live.ctypes_message()
    out = subprocess.run([uhp_daemon_bin, "layout"], check=True, capture_output=True, text=True).stdout.splitlines()
    head = out[0].split()
    assert head[1] == M.type_name() == uhp.live.MESSAGE_TYPE_NAME
    assert int(head[3]) == ctypes.sizeof(M) == uhp.MESSAGE_DTYPE.itemsize
    table = uhp._uhp.message_layout()
    assert len(table) == len(out) - 1
    for line, (name, ctype, count, offset) in zip(out[1:], table):
        assert line.split() == [str(offset), ctype, str(count), name]
        part, field = name.split(".")
        sub = uhp.MESSAGE_DTYPE[part]
        assert uhp.MESSAGE_DTYPE.fields[part][1] + sub.fields[field][1] == offset, name
        outer = getattr(M, part)
        inner = getattr(type(getattr(M(), part)), field)
        assert outer.offset + inner.offset == offset, name
    # A ctypes message converts to a record and back.
    rec = np.zeros(1, uhp.MESSAGE_DTYPE)[0]
    rec["estimate"]["x_cn"] = [1.0, 2.0, 3.0]
    rec["header"]["sequence"] = 7
    m = M.from_buffer_copy(rec.tobytes())
    assert m.header.sequence == 7 and list(m.estimate.x_cn) == [1.0, 2.0, 3.0]
    assert uhp.live.from_ctypes(m).tobytes() == rec.tobytes()


def test_live_subscriber_receives_from_a_running_daemon(tmp_path, repo_root, uhp_daemon_bin):
    service = f"uhp-pytest/{uuid.uuid4().hex}"
    cfg = _config(tmp_path, repo_root, service, "realtime", False)
    # Opened before the daemon starts: the daemon joins the same service.
    with uhp.live.Subscriber(service) as sub:
        p = subprocess.Popen([uhp_daemon_bin, "run", "--config", str(cfg), "--duration", "4", "-q"])
        try:
            got = []
            deadline = time.time() + 30.0
            while len(got) < 1500 and time.time() < deadline:
                m = sub.receive(timeout=0.2)
                if len(m):
                    got.append(m)
        finally:
            p.wait(timeout=60)
        assert p.returncode == 0
        msgs = np.concatenate(got)
        assert msgs.dtype == uhp.MESSAGE_DTYPE and len(msgs) >= 1500
        seq = msgs["header"]["sequence"]
        np.testing.assert_array_equal(seq, np.arange(seq[0], seq[0] + len(seq)))
        assert np.all(msgs["header"]["layout_version"] == uhp.live.LAYOUT_VERSION)
        assert np.all(msgs["header"]["t_publish_ns"] >= msgs["header"]["t_close_ns"])
        est = msgs["estimate"]
        assert np.isfinite(est["x_cn"][200:]).all()
        assert sub.dropped == 0 and sub.service == service
    # A closed subscriber hands out what it had queued, then nothing, without hanging.
    rest = sub.receive(timeout=0.0)
    if len(rest):
        assert rest["header"]["sequence"][0] == seq[-1] + 1
    assert len(sub.receive(timeout=0.1)) == 0


def test_live_subscriber_errors():
    with pytest.raises(RuntimeError, match="bad service name|cannot"):
        uhp.live.Subscriber("")
    with uhp.live.Subscriber(f"uhp-pytest/{uuid.uuid4().hex}") as sub:
        assert len(sub.receive(timeout=0.05)) == 0
        with pytest.raises(ValueError, match="timeout"):
            sub.receive(timeout=-1.0)


def test_example_config_works_outside_a_checkout(tmp_path, monkeypatch):
    """The package carries the example configuration: from a directory
    without config/, Params.from_toml and load_config read it."""
    monkeypatch.chdir(tmp_path)
    path = uhp.example_config()
    assert path.name == "sim.toml" and (path.parent / "uhp.dbc").is_file()
    assert uhp.Params.from_toml(path).to_dict() == uhp.Params().to_dict()
    cfg = uhp.load_config(path)
    assert cfg["sim"]["human"]["enabled"] is True
    here = uhp.example_config(tmp_path / "cfg")
    assert here == tmp_path / "cfg" / "sim.toml" and here.is_file()

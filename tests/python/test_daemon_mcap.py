"""uhp-daemon's MCAP logs read back by the standard Python `mcap` reader and
its ROS 2 decoder (mcap-ros2-support): no generated code of ours."""

import os
import pathlib
import signal
import subprocess
import time
import uuid

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Schema
from mcap_ros2.decoder import DecoderFactory

ROOT = pathlib.Path(__file__).resolve().parents[2]


def daemon_bin() -> str:
    b = os.environ.get("UHP_DAEMON_BIN") or str(ROOT / "target" / "release" / "uhp-daemon")
    assert os.path.exists(b), f"uhp-daemon binary not found at {b}: build it or set UHP_DAEMON_BIN"
    return b


def write_config(tmp: pathlib.Path, pacing: str) -> pathlib.Path:
    cfg = tmp / "uhp.toml"
    cfg.write_text(
        f'[source]\nkind = "sim"\npacing = "{pacing}"\n'
        f'[bus]\ndbc = "{ROOT / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "uhp-pytest/{uuid.uuid4().hex}"\nmcap_dir = "{tmp / "logs"}"\n'
        "flush_ms = 200\nstatus_ms = 0\n"
    )
    return cfg


def log_file(tmp: pathlib.Path) -> pathlib.Path:
    files = sorted((tmp / "logs").glob("*.mcap"))
    assert len(files) == 1, files
    return files[0]


@pytest.fixture(scope="module")
def five_seconds(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mcap")
    cfg = write_config(tmp, "fast")
    subprocess.run([daemon_bin(), "run", "--config", str(cfg), "--duration", "5", "-q"], check=True, timeout=300)
    return log_file(tmp)


def test_every_estimate_and_every_frame_decodes(five_seconds):
    n = {"/uhp/can": 0, "/uhp/estimate": 0, "/uhp/diagnostics": 0}
    seq = []
    sync = []
    last_diag = None
    with open(five_seconds, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None, "a cleanly closed file has a summary"
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        for schema, channel, message, msg in reader.iter_decoded_messages():
            n[channel.topic] += 1
            if channel.topic == "/uhp/can":
                assert msg.id in (0x080, 0x181, 0x182, 0x281, 0x282, 0x190, 0x1A0)
                assert len(msg.data) == 8 and 0 <= msg.dlc <= 8
                assert not msg.error and not msg.rtr and not msg.extended
                assert message.log_time == msg.t_ns
                if msg.id == 0x080:
                    assert msg.dlc == 1
                    sync.append(msg.data[0])
            elif channel.topic == "/uhp/estimate":
                seq.append(msg.sequence)
                assert msg.layout_version == 2
                assert len(msg.x_cn) == 3 and len(msg.elongation) == 4 and len(msg.f_cn) == 3
                assert abs(msg.x_cn[2] - 0.574) < 0.05, msg.x_cn  # the handle stays near its equilibrium height
                # The F_Cn error bar travels with the estimate once the filter has started.
                assert len(msg.f_cn_sigma) == 3
                if msg.sequence >= 200:
                    assert all(0.0 < s < 50.0 for s in msg.f_cn_sigma), msg.f_cn_sigma
                assert msg.frames == 7 and msg.cycle_flags == 0
            else:
                last_diag = msg
    assert n["/uhp/can"] == 7 * 5000
    assert n["/uhp/estimate"] == 5000
    assert n["/uhp/diagnostics"] >= 5
    assert seq == list(range(5000)), "every cycle, in order"
    assert sync == [(k % 240) + 1 for k in range(5000)], "CANopen SYNC counter"
    assert last_diag.cycles == 5000 and last_diag.frames == 35000 and last_diag.published == 5000
    assert last_diag.lost_sync == 0 and last_diag.wrong_dlc == 0 and last_diag.log_dropped == 0


def test_frames_decode_by_the_profile_table(five_seconds):
    """Decode the raw frames by the CAN profile's table (docs/daemon.md, little-endian) in Python."""
    import struct

    with open(five_seconds, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=["/uhp/can"]):
            data = bytes(msg.data[: msg.dlc])
            if msg.id in (0x181, 0x182):
                pos, cur = struct.unpack("<ii", data)
                assert abs(cur) <= 30000
            elif msg.id in (0x281, 0x282):
                status, a1, a2, torque = struct.unpack("<Hhhh", data)
                assert status == 0x0237 and abs(a1) < 32000 and a2 == 0
            elif msg.id == 0x190:
                roll, pitch = struct.unpack("<hh", data)
                assert abs(roll) < 9000 and abs(pitch) < 9000
            elif msg.id == 0x1A0:
                assert len(struct.unpack("<hhh", data)) == 3


def read_estimate_sequences(path):
    """Estimates of a log read record by record, up to a cut tail."""
    schemas, channels, seq = {}, {}, []
    with open(path, "rb") as f:
        try:
            for r in StreamReader(f).records:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel):
                    channels[r.id] = r
                elif isinstance(r, Message) and channels[r.channel_id].topic == "/uhp/estimate":
                    dec = DecoderFactory().decoder_for("cdr", schemas[channels[r.channel_id].schema_id])
                    seq.append(dec(r.data).sequence)
        except Exception:
            pass  # the cut tail (or the chunk being written)
    return seq


def test_a_sigkilled_log_reads_back_and_recovers(tmp_path):
    cfg = write_config(tmp_path, "realtime")
    p = subprocess.Popen([daemon_bin(), "run", "--config", str(cfg), "-q"])
    # Wait for 1000 flushed estimates (however slow the machine is), then kill.
    deadline = time.time() + 120
    seen = 0
    while seen < 1000:
        assert time.time() < deadline, "the log never held 1000 estimates"
        files = list((tmp_path / "logs").glob("*.mcap"))
        seen = len(read_estimate_sequences(files[0])) if files else 0
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait()
    cut = log_file(tmp_path)
    # Everything flushed before the kill reads back.
    seq = read_estimate_sequences(cut)
    assert len(seq) >= seen, (len(seq), seen)
    assert seq == list(range(len(seq)))
    # `uhp-daemon recover` makes a complete file for any reader.
    fixed = tmp_path / "recovered.mcap"
    subprocess.run([daemon_bin(), "recover", str(cut), str(fixed)], check=True)
    with open(fixed, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None
        got = [m.sequence for _, _, _, m in reader.iter_decoded_messages(topics=["/uhp/estimate"])]
    assert got == seq


def test_foxglove_layout_plots_fields_that_exist(five_seconds):
    import json
    import re

    layout = json.loads((ROOT / "packaging" / "foxglove" / "uhp-layout.json").read_text())
    paths = [p["value"] for c in layout["configById"].values() for p in c.get("paths", [])]
    topics = {c["topicPath"] for c in layout["configById"].values() if "topicPath" in c}
    assert paths
    first = {}
    with open(five_seconds, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            first.setdefault(channel.topic, msg)
            if len(first) == 3:
                break
    assert topics <= set(first)
    for p in paths:
        topic, field = p.split(".", 1)
        m = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", field)
        value = getattr(first[topic], m.group(1))
        if m.group(2) is not None:
            value = value[int(m.group(2))]
        assert isinstance(value, (int, float)), p


def test_one_version_in_the_log_the_binary_and_the_workspace(five_seconds):
    """The MCAP metadata record, `uhp-daemon --version` and Cargo.toml's
    workspace version agree (the wheel and the Debian package are checked
    by tests/packaging)."""
    import re

    cargo = (ROOT / "Cargo.toml").read_text()
    workspace = re.search(r'\[workspace\.package\]\s*\nversion = "([^"]+)"', cargo).group(1)
    out = subprocess.run([daemon_bin(), "--version"], check=True, capture_output=True, text=True).stdout
    assert out.strip() == f"uhp-daemon {workspace}"
    with open(five_seconds, "rb") as f:
        reader = make_reader(f)
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        library = reader.get_header().library
    assert records["uhp-daemon"]["version"] == workspace, records.keys()
    assert library == f"uhp-daemon {workspace}"

"""uhp-daemon's MCAP logs pass an MCAP checker written from the spec
(tools/mcap_check.py: the checks of `mcap doctor --strict-message-order`
and `mcap info`'s chunk overlap): records in non-decreasing log time, chunks
that do not overlap, chunk and summary records that agree with the messages.
The checker is tested first on files that break each rule."""

import importlib.util
import os
import pathlib
import subprocess
import sys
import uuid

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

ROOT = pathlib.Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("mcap_check", ROOT / "tools" / "mcap_check.py")
mcap_check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mcap_check)


def daemon_bin() -> str:
    b = os.environ.get("UHP_DAEMON_BIN") or str(ROOT / "target" / "release" / "uhp-daemon")
    assert os.path.exists(b), f"uhp-daemon binary not found at {b}: build it or set UHP_DAEMON_BIN"
    return b


def write_config(tmp: pathlib.Path, logs: str, extra: str = "") -> pathlib.Path:
    cfg = tmp / f"{logs}.toml"
    cfg.write_text(
        '[source]\nkind = "sim"\npacing = "fast"\n'
        f'[bus]\ndbc = "{ROOT / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "uhp-pytest/order/{os.getpid()}-{uuid.uuid4().hex}"\n'
        f'mcap_dir = "{tmp / logs}"\nstatus_ms = 0\n{extra}'
    )
    return cfg


def only_log(d: pathlib.Path) -> pathlib.Path:
    files = sorted(d.glob("*.mcap"))
    assert len(files) == 1, files
    return files[0]


def synthetic(path: pathlib.Path, times: list[int], chunk_size: int = 1 << 20) -> pathlib.Path:
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        w.start("ros2", "test")
        s = w.register_schema("std_msgs/msg/UInt64", "ros2msg", b"uint64 data\n")
        c = w.register_channel("/t", "cdr", s)
        for i, t in enumerate(times):
            w.add_message(c, log_time=t, publish_time=t, data=b"\x00\x01\x00\x00" + t.to_bytes(8, "little"), sequence=i)
        w.finish()
    return path


def test_the_checker_accepts_an_ordered_file(tmp_path):
    assert mcap_check.check(synthetic(tmp_path / "ok.mcap", list(range(0, 1000, 10)), chunk_size=200)) == []


def test_the_checker_finds_a_message_out_of_log_time_order(tmp_path):
    problems = mcap_check.check(synthetic(tmp_path / "bad.mcap", [10, 20, 15, 30]))
    assert any("Message.log_time 15" in p and "less than the latest log time 20" in p for p in problems), problems


def test_the_checker_finds_overlapping_chunks(tmp_path):
    # Small chunks: 0..500 in the first ones, then 100..: they overlap.
    times = list(range(0, 500, 10)) + list(range(100, 600, 10))
    problems = mcap_check.check(synthetic(tmp_path / "overlap.mcap", times, chunk_size=200))
    assert any("overlaps the previous chunk" in p for p in problems), problems


def test_the_checker_finds_a_corrupt_chunk_and_a_cut_file(tmp_path):
    good = synthetic(tmp_path / "ok.mcap", list(range(0, 1000, 10)))
    data = bytearray(good.read_bytes())
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bytes(data[: len(data) // 2]))
    assert any("magic" in p for p in mcap_check.check(cut))
    # Flip a byte inside the first chunk's compressed data: its CRC or its zstd frame breaks.
    data[len(data) // 4] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    assert mcap_check.check(bad) != []


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """5 s of the simulated robot, small chunks (several per file)."""
    tmp = tmp_path_factory.mktemp("order")
    cfg = write_config(tmp, "recorded", "chunk_bytes = 65536\n")
    subprocess.run([daemon_bin(), "run", "--config", str(cfg), "--duration", "5", "-q"], check=True, timeout=300)
    return tmp, only_log(tmp / "recorded")


def chunk_count(path) -> int:
    with open(path, "rb") as f:
        return len(make_reader(f).get_summary().chunk_indexes)


def test_a_recorded_log_passes_strict_message_order(recorded):
    _, log = recorded
    assert chunk_count(log) > 3
    assert mcap_check.check(log) == []


def test_the_estimate_is_logged_when_its_cycle_closed_and_keeps_its_sync_time(recorded):
    _, log = recorded
    sync_time = {}
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(log_time_order=False):
            if channel.topic == "/uhp/can" and msg.id == 0x080:
                sync_time[len(sync_time)] = msg.t_ns
            elif channel.topic == "/uhp/estimate":
                assert msg.t_first_frame_ns == sync_time[msg.sequence], "the SYNC time stays in the message"
                # Closed by its last TPDO, within the 1 ms period, never before its SYNC.
                assert 0 <= message.log_time - msg.t_first_frame_ns < 1_000_000


def test_a_replayed_log_passes_strict_message_order(recorded, tmp_path):
    tmp, log = recorded
    cfg = write_config(tmp_path, "mcap-replay", "chunk_bytes = 65536\n")
    subprocess.run([daemon_bin(), "replay", "--config", str(cfg), "--fast", "-q", str(log)], check=True, timeout=300)
    assert mcap_check.check(only_log(tmp_path / "mcap-replay")) == []


def test_a_candump_replay_with_time_going_backwards_passes(recorded, tmp_path):
    """A candump log whose clock steps back and that holds a garbage line:
    the log keeps every frame's own stamp, records stay in log-time order."""
    _, log = recorded
    lines = []
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, m in reader.iter_decoded_messages(topics=["/uhp/can"], log_time_order=False):
            lines.append([m.t_ns, f"{m.id:03X}#" + bytes(m.data[: m.dlc]).hex().upper()])
    for i in range(1000, 1010):
        lines[i][0] -= 3_000_000  # 3 ms back in time
    text = "".join(f"({t // 10**9}.{t % 10**9 // 1000:06d}) can0 {frame}\n" for t, frame in lines)
    text = text.replace("\n", "\nthis is not a frame\n", 1)
    dump = tmp_path / "uhp.log"
    dump.write_text(text)
    cfg = write_config(tmp_path, "candump-replay")
    subprocess.run([daemon_bin(), "replay", "--config", str(cfg), "--fast", "-q", str(dump)], check=True, timeout=300)
    out = only_log(tmp_path / "candump-replay")
    assert mcap_check.check(out) == []
    stamps = []
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, m in reader.iter_decoded_messages(topics=["/uhp/can"], log_time_order=False):
            stamps.append(m.t_ns)
    assert stamps == [t for t, _ in lines], "every frame logged with the stamp it came with"


def test_the_checker_runs_as_a_command(recorded):
    _, log = recorded
    p = subprocess.run([sys.executable, str(ROOT / "tools" / "mcap_check.py"), str(log)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stdout.strip().endswith(": ok")

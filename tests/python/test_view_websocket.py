"""uhp-view against a real Foxglove WebSocket client (the `websockets`
package speaking the Foxglove WebSocket protocol, messages decoded by
mcap-ros2-support from the schema the server advertises), checked against
the daemon's MCAP log of the same run (estimates and diagnostics); a client
that never reads; a daemon that stops and starts again under a running
viewer."""

import asyncio
import fcntl
import json
import os
import pathlib
import socket
import struct
import subprocess
import termios
import threading
import time
import uuid

import pytest
import websockets
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

ROOT = pathlib.Path(__file__).resolve().parents[2]
SUBPROTOCOL = "foxglove.sdk.v1"  # what the foxglove crate's server negotiates


def binary(name: str) -> str:
    env = os.environ.get("UHP_VIEW_BIN" if name == "uhp-view" else "UHP_DAEMON_BIN")
    b = env or str(ROOT / "target" / "release" / name)
    assert os.path.exists(b), f"{name} binary not found at {b}: build it (cargo build --release -p {name}) or set its UHP_*_BIN"
    return b


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_config(tmp: pathlib.Path) -> pathlib.Path:
    cfg = tmp / "uhp.toml"
    cfg.write_text(
        '[source]\nkind = "sim"\npacing = "realtime"\n'
        f'[bus]\ndbc = "{ROOT / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "uhp-pytest/view/{os.getpid()}-{uuid.uuid4().hex}"\n'
        f'mcap_dir = "{tmp / "logs"}"\nflush_ms = 200\nstatus_ms = 0\n'
    )
    return cfg


class Viewer:
    """uhp-view in the background, its stderr collected line by line."""

    def __init__(self, cfg, *args):
        self.port = free_port()
        self.lines: list[str] = []
        self.p = subprocess.Popen(
            [binary("uhp-view"), "--config", str(cfg), "--bind", f"127.0.0.1:{self.port}", "--status", "0", *args],
            stderr=subprocess.PIPE, text=True,
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, timeout: float = 60.0, count: int = 1) -> None:
        deadline = time.time() + timeout
        while sum(text in l for l in self.lines) < count:
            assert self.p.poll() is None, f"uhp-view exited: {self.lines}"
            assert time.time() < deadline, f"uhp-view never said {text!r}: {self.lines}"
            time.sleep(0.05)

    def stop(self) -> None:
        self.p.terminate()
        self.p.wait(timeout=30)


def run_daemon(cfg, seconds: float) -> None:
    subprocess.run([binary("uhp-daemon"), "run", "--config", str(cfg), "--duration", str(seconds), "-q"],
                   check=True, timeout=300)


async def subscribe_all(url: str, topics: list):
    """Connect, read serverInfo and the advertisements, subscribe to each of
    `topics` (subscription ids 7, 8, ...); the channel of each."""
    ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=30)
    assert ws.subprotocol == SUBPROTOCOL
    channels = {}
    deadline = time.time() + 30
    while not all(t in channels for t in topics):
        assert time.time() < deadline, f"{topics} never advertised: {channels}"
        msg = json.loads(await asyncio.wait_for(ws.recv(), 30))
        if msg["op"] == "advertise":
            channels.update({c["topic"]: c for c in msg["channels"]})
    chs = [channels[t] for t in topics]
    assert all(ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg" for ch in chs)
    subs = [{"id": 7 + i, "channelId": ch["id"]} for i, ch in enumerate(chs)]
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
    return ws, chs


async def subscribe(url: str, topic: str):
    """Connect and subscribe to `topic` (subscription id 7)."""
    ws, (ch,) = await subscribe_all(url, [topic])
    return ws, ch


def decoder(ch):
    """mcap-ros2-support's decoder for the schema the server advertised."""
    return DecoderFactory().decoder_for(
        "cdr", Schema(id=1, name=ch["schemaName"], encoding="ros2msg", data=ch["schema"].encode())
    )


def message_data(frame: bytes):
    """A binary MessageData frame: opcode 1, subscription id, log time, payload."""
    assert frame[0] == 0x01, frame[:1]
    sub, t = struct.unpack_from("<IQ", frame, 1)
    return sub, t, frame[13:]


async def collect(ws, until) -> list:
    got = []
    while not until():
        try:
            frame = await asyncio.wait_for(ws.recv(), 0.2)
        except asyncio.TimeoutError:
            continue
        if isinstance(frame, bytes):
            got.append(message_data(frame))
    return got


async def during_run(ws, cfg, seconds: float, tail: float = 1.0) -> list:
    """What the client receives while a daemon runs `seconds`, and `tail` after."""
    done = threading.Event()
    daemon = threading.Thread(target=lambda: (run_daemon(cfg, seconds), done.set()))
    daemon.start()
    got = await collect(ws, done.is_set)
    got += await collect(ws, lambda t0=time.time(): time.time() - t0 > tail)
    daemon.join()
    return got


def unread_bytes(s: socket.socket) -> int:
    return struct.unpack("i", fcntl.ioctl(s.fileno(), termios.FIONREAD, b"\0\0\0\0"))[0]


def never_reading_client(port: int, channel_id: int) -> socket.socket:
    """A client with a tiny receive buffer that upgrades, subscribes and then
    never reads again (raw socket: nothing reads behind its back)."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    s.connect(("127.0.0.1", port))
    s.sendall(
        (f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
         f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
         f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n").encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    assert b" 101 " in head.split(b"\r\n")[0], head
    body = json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel_id}]}).encode()
    mask = b"\x01\x02\x03\x04"
    s.sendall(bytes([0x81, 0x80 | 126]) + struct.pack(">H", len(body)) + mask
              + bytes(b ^ mask[i % 4] for i, b in enumerate(body)))
    return s


def logged_estimates(tmp: pathlib.Path) -> dict:
    """sequence -> (CDR bytes, decoded) of every estimate in the run's log(s)."""
    out = {}
    for path in sorted((tmp / "logs").glob("*.mcap")):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, _, message, msg in reader.iter_decoded_messages(topics=["/uhp/estimate"]):
                out.setdefault(path.name, {})[msg.sequence] = (message.data, msg)
    return out


def logged_diagnostics(tmp: pathlib.Path) -> list:
    """(log time, CDR bytes, decoded) of every diagnostics record in the run's log(s)."""
    out = []
    for path in sorted((tmp / "logs").glob("*.mcap")):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, _, message, msg in reader.iter_decoded_messages(topics=["/uhp/diagnostics"]):
                out.append((message.log_time, message.data, msg))
    return out


def test_a_foxglove_client_gets_every_tenth_estimate_of_the_log(tmp_path):
    cfg = write_config(tmp_path)
    view = Viewer(cfg)  # before the daemon
    try:
        view.wait_for("no daemon is publishing")
        url = f"ws://127.0.0.1:{view.port}"

        async def scenario():
            ws, (ch, dch) = await subscribe_all(url, ["/uhp/estimate", "/uhp/diagnostics"])
            stuck = never_reading_client(view.port, ch["id"])
            got = await during_run(ws, cfg, 6)
            await ws.close()
            stuck.close()
            return ch, dch, got

        ch, dch, all_got = asyncio.run(scenario())
    finally:
        view.stop()
    assert {sub for sub, _, _ in all_got} <= {7, 8}
    got = [m for m in all_got if m[0] == 7]
    check_diagnostics(dch, [m for m in all_got if m[0] == 8], logged_diagnostics(tmp_path))
    decode = decoder(ch)
    logs = logged_estimates(tmp_path)
    assert len(logs) == 1, logs.keys()
    log = next(iter(logs.values()))
    assert len(log) == 6000
    assert got, "no message reached the client"
    seqs = [decode(payload).sequence for _, _, payload in got]
    assert all(sub == 7 for sub, _, _ in got)
    # 100 Hz of 1 kHz: every 10th cycle, none missing, from the first the
    # client could see to the last of the run.
    assert all(s % 10 == 0 for s in seqs), seqs[:20]
    assert seqs == list(range(seqs[0], seqs[-1] + 1, 10)), "no gap in the stride"
    assert seqs[-1] == 5990
    assert len(seqs) >= 500, len(seqs)  # the viewer was up before the daemon started
    for (_, t, payload), s in zip(got, seqs):
        data, logged = log[s]
        assert payload == data, f"sequence {s}: the WebSocket's CDR bytes differ from the log's"
        m = decode(payload)
        assert (m.x_cn, m.f_cn, m.tension, m.flags) == (logged.x_cn, logged.f_cn, logged.tension, logged.flags)
        assert t == m.t_close_ns, "message time: when the cycle closed"
    assert "no authentication" in "\n".join(view.lines)


def check_diagnostics(ch, got: list, logged: list) -> None:
    """The client received every diagnostics record of the 6 s run, byte for
    byte the log's, at the log's time: about one a second, ~1000 cycles apart."""
    assert ch["schemaName"] == "uhp_msgs/msg/Diagnostics"
    decode = decoder(ch)
    assert 6 <= len(logged) <= 7, [m.t_ns for _, _, m in logged]
    assert [payload for _, _, payload in got] == [data for _, data, _ in logged], (
        "every record of the log, in order, with the log's CDR bytes"
    )
    assert [t for _, t, _ in got] == [t for t, _, _ in logged], "message time: the log time (frame clock)"
    recs = [decode(payload) for _, _, payload in got]
    assert [r.t_ns for r in recs] == [t for _, t, _ in got]
    for (_, _, want), r in zip(logged, recs):
        assert (r.cycles, r.frames, r.published, r.lost_sync, r.diagnostics_publish_errors) == (
            want.cycles, want.frames, want.published, want.lost_sync, 0)
    # Once a second of frame time (the last one at the end of the run).
    for a, b in zip(recs[:-2], recs[1:-1]):
        assert abs((b.t_ns - a.t_ns) - 1_000_000_000) < 20_000_000, (a.t_ns, b.t_ns)
        assert 990 <= b.cycles - a.cycles <= 1010, (a.cycles, b.cycles)
    assert recs[-1].cycles == 6000 and recs[-1].published == 6000
    assert recs[0].subscribers >= 1, "the viewer's estimate subscription, seen by the daemon"


def test_a_client_that_never_reads_does_not_stop_the_stream_at_1_khz(tmp_path):
    cfg = write_config(tmp_path)
    view = Viewer(cfg, "--rate", "1000", "--client-queue", "64")
    try:
        view.wait_for("no daemon is publishing")

        async def scenario():
            ws, ch = await subscribe(f"ws://127.0.0.1:{view.port}", "/uhp/estimate")
            stuck = [never_reading_client(view.port, ch["id"]) for _ in range(2)]
            got = await during_run(ws, cfg, 5)
            # They really are stuck: their receive buffers are full of
            # messages they never read (the server's sends to them block).
            full = [unread_bytes(s) for s in stuck]
            for s in stuck:
                s.close()
            await ws.close()
            return got, full

        got, full = asyncio.run(scenario())
    finally:
        view.stop()
    assert all(n > 1000 for n in full), full  # a window full of unread messages
    log = next(iter(logged_estimates(tmp_path).values()))
    seqs = [struct.unpack_from("<Q", payload, 4 + 8)[0] for _, _, payload in got]  # header.sequence
    assert seqs == list(range(seqs[0], 5000)), "every cycle, in order, while two clients never read"
    assert len(seqs) >= 4000
    assert all(payload == log[s][0] for (_, _, payload), s in zip(got, seqs))


def test_the_viewer_survives_a_daemon_restart(tmp_path):
    cfg = write_config(tmp_path)
    view = Viewer(cfg)
    try:
        view.wait_for("no daemon is publishing")

        async def scenario():
            ws, _ = await subscribe_all(f"ws://127.0.0.1:{view.port}", ["/uhp/estimate", "/uhp/diagnostics"])
            got = []
            for run in (1, 2):
                got += await during_run(ws, cfg, 3, tail=0.0)
                # The viewer noticed that the daemon is gone before the next starts.
                await asyncio.to_thread(view.wait_for, "no daemon is publishing", 30, 1 + run)
            got += await collect(ws, lambda t0=time.time(): time.time() - t0 > 0.5)
            await ws.close()
            return got

        all_got = asyncio.run(scenario())
    finally:
        view.stop()
    got = [m for m in all_got if m[0] == 7]
    # Both daemons' diagnostics: the second's count from 0 again.
    logged = logged_diagnostics(tmp_path)
    assert [payload for sub, _, payload in all_got if sub == 8] == [data for _, data, _ in logged]
    cycles = [m.cycles for _, _, m in logged]
    assert len(cycles) >= 6 and cycles.count(3000) == 2 and cycles[0] < 1100, cycles
    seqs = [struct.unpack_from("<Q", payload, 12)[0] for _, _, payload in got]
    restart = next(i for i in range(1, len(seqs)) if seqs[i] < seqs[i - 1])
    first, second = seqs[:restart], seqs[restart:]
    assert first == list(range(first[0], 2991, 10)), "the first daemon's run to its end"
    assert second == list(range(second[0], 2991, 10)), "the second daemon's run to its end"
    assert len(first) >= 250 and len(second) >= 250, (len(first), len(second))
    said = "\n".join(view.lines)
    assert said.count("a daemon is publishing") == 2 and said.count("no daemon is publishing") >= 2, said

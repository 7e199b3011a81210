"""uhp-view against a real Foxglove WebSocket client (the `websockets`
package speaking the Foxglove WebSocket protocol under its current and its
legacy subprotocol name, messages decoded by mcap-ros2-support from the
schema the server advertises), checked against the daemon's MCAP log of
the same run (estimates and diagnostics); clients that never read; a daemon
that stops and starts again under a running viewer, in the shared and in a
private iceoryx2 root; idle connections past the connection limit and the
open-file limit; a local connection flood beside the daemon's log."""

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

import resource
import signal

import pytest
import websockets
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

ROOT = pathlib.Path(__file__).resolve().parents[2]
SUBPROTOCOL = "foxglove.sdk.v1"
# The protocol's first name, still the only one Lichtblick, older Foxglove
# Studio releases and the ROS bridges offer.
LEGACY_SUBPROTOCOL = "foxglove.websocket.v1"


def binary(name: str) -> str:
    env = os.environ.get("UHP_VIEW_BIN" if name == "uhp-view" else "UHP_DAEMON_BIN")
    b = env or str(ROOT / "target" / "release" / name)
    assert os.path.exists(b), f"{name} binary not found at {b}: build it (cargo build --release -p {name}) or set its UHP_*_BIN"
    return b


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_config(tmp: pathlib.Path, root: str = "shared") -> pathlib.Path:
    """A daemon configuration on the simulated robot in real time; `root`
    "private": its iceoryx2 files in a directory of its own (the shipped
    setup: a fresh shared-memory prefix at every start)."""
    private = ""
    if root == "private":
        d = tmp / "iceoryx2"
        d.mkdir(mode=0o700)
        private = f'iceoryx2_root = "{d}"\n'
    cfg = tmp / "uhp.toml"
    cfg.write_text(
        '[source]\nkind = "sim"\npacing = "realtime"\n'
        f'[bus]\ndbc = "{ROOT / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "uhp-pytest/view/{os.getpid()}-{uuid.uuid4().hex}"\n'
        f'{private}mcap_dir = "{tmp / "logs"}"\nflush_ms = 200\nstatus_ms = 0\n'
    )
    return cfg


class Viewer:
    """uhp-view in the background, its stderr collected line by line."""

    def __init__(self, cfg, *args, status: float = 0):
        self.port = free_port()
        self.lines: list[str] = []
        self.p = subprocess.Popen(
            [binary("uhp-view"), "--config", str(cfg), "--bind", f"127.0.0.1:{self.port}", "--status", str(status), *args],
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


async def subscribe_all(url: str, topics: list, subprotocol: str = SUBPROTOCOL):
    """Connect offering only `subprotocol`, read serverInfo and the
    advertisements, subscribe to each of `topics` (subscription ids 7, 8,
    ...); the channel of each."""
    ws = await websockets.connect(url, subprotocols=[subprotocol], max_size=None, open_timeout=30)
    assert ws.subprotocol == subprotocol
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


async def collect(ws, until, limit: int = None) -> list:
    """The MessageData frames received until `until()` (or `limit` of them)."""
    got = []
    while not until() and (limit is None or len(got) < limit):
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


def never_reading_client(port: int, channel_id: int, subprotocol: str = SUBPROTOCOL) -> socket.socket:
    """A client with a tiny receive buffer that upgrades, subscribes and then
    never reads again (raw socket: nothing reads behind its back)."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    s.connect(("127.0.0.1", port))
    s.sendall(
        (f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
         f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
         f"Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n").encode()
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


@pytest.mark.parametrize("subprotocol", [SUBPROTOCOL, LEGACY_SUBPROTOCOL])
def test_a_foxglove_client_gets_every_tenth_estimate_of_the_log(tmp_path, subprotocol):
    cfg = write_config(tmp_path)
    view = Viewer(cfg)  # before the daemon
    try:
        view.wait_for("no daemon is publishing")
        url = f"ws://127.0.0.1:{view.port}"

        async def scenario():
            ws, (ch, dch) = await subscribe_all(url, ["/uhp/estimate", "/uhp/diagnostics"], subprotocol)
            stuck = never_reading_client(view.port, ch["id"], subprotocol)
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
    view = Viewer(cfg, "--rate", "1000", "--client-queue", "64", status=1)
    try:
        view.wait_for("no daemon is publishing")

        async def scenario():
            ws, ch = await subscribe(f"ws://127.0.0.1:{view.port}", "/uhp/estimate")
            stuck = [never_reading_client(view.port, ch["id"]) for _ in range(2)]
            got = await during_run(ws, cfg, 5)
            # They really are stuck: their receive buffers are full of
            # messages they never read (the server's sends to them block).
            full = [unread_bytes(s) for s in stuck]
            addrs = [f"127.0.0.1:{s.getsockname()[1]}" for s in stuck]
            for s in stuck:
                s.close()
            await ws.close()
            return got, full, addrs

        got, full, addrs = asyncio.run(scenario())
    finally:
        view.stop()
    assert all(n > 1000 for n in full), full  # a window full of unread messages
    # Each stuck client's overflowing queue is said once, and counted (on a
    # loaded machine the reader's queue may overflow too: then once more).
    said = [l.split()[2] for l in view.lines if "reads slower than the stream" in l]
    assert len(said) == len(set(said)) and set(addrs) <= set(said), (addrs, said)
    status = [l for l in view.lines if "dropped for slow clients" in l]
    dropped = [int(l.split("dropped for slow clients ")[1].split()[0]) for l in status]
    assert dropped[-1] > 0 and f"({len(said)} clients)" in status[-1], status
    log = next(iter(logged_estimates(tmp_path).values()))
    seqs = [struct.unpack_from("<Q", payload, 4 + 8)[0] for _, _, payload in got]  # header.sequence
    assert seqs == list(range(seqs[0], 5000)), "every cycle, in order, while two clients never read"
    assert len(seqs) >= 4000
    assert all(payload == log[s][0] for (_, _, payload), s in zip(got, seqs))


@pytest.mark.parametrize("root", ["shared", "private"])
def test_the_viewer_survives_a_daemon_restart(tmp_path, root):
    cfg = write_config(tmp_path, root)
    view = Viewer(cfg)  # before the daemon: it waits for one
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


class Daemon:
    """uhp-daemon on the simulated robot in the background, stopped by SIGTERM."""

    def __init__(self, cfg, seconds: float):
        self.p = subprocess.Popen([binary("uhp-daemon"), "run", "--config", str(cfg), "--duration", str(seconds), "-q"])

    def stop(self) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
        return self.p.wait(timeout=60)


def open_fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(l.split()[1]) for l in f if l.startswith("VmRSS:"))


def idle_connections(port: int, n: int) -> list:
    """`n` TCP connections that never send a byte (connected, or waiting in
    the listener's backlog)."""
    out = []
    for _ in range(n):
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        s.settimeout(10)
        s.connect(("127.0.0.1", port))
        out.append(s)
    return out


def answer(s: socket.socket, timeout: float) -> bytes:
    """What the server sends before it closes the connection (b"" when it
    closes without a word), or None if it keeps it open past `timeout`."""
    s.settimeout(timeout)
    got = b""
    try:
        while True:
            b = s.recv(4096)
            if not b:
                return got
            got += b
    except socket.timeout:
        return None
    except ConnectionResetError:
        return got


async def estimates_arrive(port: int, n: int, subprotocol: str = SUBPROTOCOL) -> int:
    """Connect as a real client, subscribe to the estimates; how many of `n`
    arrived within 30 s."""
    ws, _ = await subscribe_all(f"ws://127.0.0.1:{port}", ["/uhp/estimate"], subprotocol)
    got = await collect(ws, lambda t0=time.time(): time.time() - t0 > 30, limit=n)
    await ws.close()
    return len(got)


LIMIT = 32  # uhp-view's default --max-clients


def test_idle_connections_past_the_limits_never_stop_the_viewer(tmp_path):
    """Twice the connection limit of idle connections, first under an
    open-file limit they exhaust (accept fails with EMFILE), then under the
    connection limit: the listener stays, each idle one is refused with a
    503 or dropped at the handshake timeout, a real client then gets data,
    and rounds of them leave the RSS where the first round left it."""
    cfg = write_config(tmp_path)
    daemon = Daemon(cfg, 120)
    view = Viewer(cfg, "--handshake-timeout", "1", status=1)
    try:
        view.wait_for("a daemon is publishing")
        assert asyncio.run(estimates_arrive(view.port, 50)) == 50
        pid = view.p.pid
        # Open files: what the viewer holds now, plus room for a third of
        # the idle connections (the accepts after that fail with EMFILE).
        soft, hard = resource.prlimit(pid, resource.RLIMIT_NOFILE)
        base = open_fds(pid)
        resource.prlimit(pid, resource.RLIMIT_NOFILE, (base + LIMIT * 2 // 3, hard))
        conns = idle_connections(view.port, 2 * LIMIT)
        view.wait_for("cannot accept a connection", 30)
        # Each is dropped at its handshake timeout; the ones waiting in the
        # backlog are accepted as files come free, and dropped in turn.
        answers = [answer(s, 30) for s in conns]
        assert all(a is not None for a in answers), "a connection was kept open past its handshake timeout"
        for s in conns:
            s.close()
        view.wait_for("accepting connections again", 30)
        assert asyncio.run(estimates_arrive(view.port, 50)) == 50, "the listener survived EMFILE"
        resource.prlimit(pid, resource.RLIMIT_NOFILE, (soft, hard))

        def round_of_idle_connections():
            conns = idle_connections(view.port, 2 * LIMIT)
            got = [answer(s, 30) for s in conns]
            for s in conns:
                s.close()
            assert all(a is not None for a in got), "a connection was kept open past its handshake timeout"
            refused = [a for a in got if a.startswith(b"HTTP/1.1 503 ")]
            assert len(refused) >= LIMIT - 1, (len(refused), got[:3])
            assert b"--max-clients" in refused[0], refused[0]
            time.sleep(0.5)  # the threads of the dropped ones end
            assert asyncio.run(estimates_arrive(view.port, 20)) == 20

        round_of_idle_connections()
        after_first = rss_kib(pid)
        for _ in range(9):
            round_of_idle_connections()
        after_ten = rss_kib(pid)
        print(f"uhp-view VmRSS after the first round of {2 * LIMIT} idle connections {after_first} KiB, "
              f"after ten {after_ten} KiB ({10 * 2 * LIMIT} connections)")
        # Bounded, not per connection: 9 rounds at the old server's ~9 KiB
        # per connection would be +5 MiB.
        assert after_ten - after_first < 1024, (after_first, after_ten)
        assert view.p.poll() is None
    finally:
        view.stop()
        daemon.stop()
    said = "\n".join(view.lines)
    assert "refusing new ones with HTTP 503" in said, said
    status = [l for l in view.lines if "refused " in l and "failed handshakes" in l]
    refused = int(status[-1].split("refused ")[1].split(",")[0])
    assert refused >= 10 * (LIMIT - 1), status[-1]


# A local user flooding the viewer: connections opened as fast as the
# server takes them, up to 16 held idle at a time, each reset when dropped;
# with "upgrade", each completes the WebSocket handshake and subscribes
# before it is dropped. Bounded by time and by count.
FLOOD = r"""
import collections, socket, struct, sys, time
port, seconds, mode = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
held, n, t_end = collections.deque(), 0, time.time() + seconds
req = (f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
       "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
       "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode()
sub = b'{"op":"subscribe","subscriptions":[{"id":1,"channelId":1}]}'
frame = bytes([0x81, 0x80 | len(sub)]) + b"\0\0\0\0" + sub
while time.time() < t_end and n < 200000:
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    s.settimeout(1)
    try:
        s.connect(("127.0.0.1", port))
        if mode == "upgrade":
            s.sendall(req + frame)
        n += 1
    except OSError:
        s.close()
        continue
    held.append(s)
    if len(held) > 16:
        held.popleft().close()
print(n)
"""


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_a_connection_flood_on_the_viewer_loses_no_record_of_the_log(tmp_path):
    """Five local processes flood uhp-view with connections while the daemon
    logs 10 s in real time (on this 2-core machine, beside whatever else
    runs): every estimate is in the log, none dropped."""
    cfg = write_config(tmp_path)
    view = Viewer(cfg, status=1)
    floods = []
    try:
        view.wait_for("no daemon is publishing")
        daemon = Daemon(cfg, 10)
        view.wait_for("a daemon is publishing", 30)
        cpu0, t0 = cpu_seconds(view.p.pid), time.time()
        floods = [subprocess.Popen([os.sys.executable, "-c", FLOOD, str(view.port), "8", mode],
                                   stdout=subprocess.PIPE, text=True)
                  for mode in ("idle", "idle", "idle", "upgrade", "upgrade")]
        opened = [int(f.communicate(timeout=60)[0]) for f in floods]
        view_cpu = (cpu_seconds(view.p.pid) - cpu0) / (time.time() - t0)
        assert daemon.p.wait(timeout=300) == 0  # its 10,000 cycles
        assert asyncio.run(estimates_arrive(view.port, 0)) == 0  # still serving
    finally:
        for f in floods:
            if f.poll() is None:
                f.kill()
        view.stop()
    logs = logged_estimates(tmp_path)
    log = next(iter(logs.values()))
    diags = logged_diagnostics(tmp_path)
    status = [l for l in view.lines if "refused " in l and "failed handshakes" in l]
    print(f"flood: {sum(opened)} connections by 5 processes in 8 s ({opened}); viewer CPU {100 * view_cpu:.0f} % "
          f"of a core; its last status: {status[-1] if status else None}; "
          f"estimates logged {len(log)}, log_dropped {diags[-1][2].log_dropped}")
    assert sum(opened) > 1000, opened
    assert sorted(log) == list(range(10000)), f"{10000 - len(log)} estimates missing from the log"
    assert diags[-1][2].log_dropped == 0 and diags[-1][2].cycles == 10000


def test_a_client_over_its_cpu_budget_is_disconnected(tmp_path):
    """A client that keeps the server parsing (64 KiB subscribe requests,
    as fast as it can send them) is disconnected at its CPU budget (3 % of
    a core here: a thread busy all the time reaches it even on a loaded
    machine); a client after it gets its stream."""
    cfg = write_config(tmp_path)
    daemon = Daemon(cfg, 60)
    view = Viewer(cfg, "--client-cpu", "3", status=1)
    try:
        view.wait_for("a daemon is publishing")
        s = never_reading_client(view.port, 1)
        subs = ",".join(f'{{"id":{i},"channelId":1}}' for i in range(1, 2500))
        body = f'{{"op":"subscribe","subscriptions":[{subs}]}}'.encode()
        assert 60_000 < len(body) < 64 * 1024, len(body)
        # A masked text frame; a zero mask leaves the bytes as they are.
        frame = bytes([0x81, 0x80 | 126]) + struct.pack(">H", len(body)) + b"\0\0\0\0" + body
        s.settimeout(1)
        sent, t_end, closed = 0, time.time() + 20, False
        while time.time() < t_end and not closed:
            try:
                s.sendall(frame)
                sent += 1
            except socket.timeout:
                continue
            except OSError:
                closed = True
        s.close()
        assert closed, f"still connected after {sent} requests in 20 s"
        assert asyncio.run(estimates_arrive(view.port, 50)) == 50
    finally:
        view.stop()
        daemon.stop()
    said = [l for l in view.lines if "of a core over" in l and "budget 3 %" in l]
    assert len(said) == 1, view.lines
    print(f"{sent} requests of {len(body)} bytes; {said[0]}")

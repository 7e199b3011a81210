#!/usr/bin/env python3
"""Host side of tests/vm/daemon-socketcan.sh: reads uhp-daemon MCAP logs.

  mcaptool.py candump [--iface NAME] LOG.mcap...   > frames.log
      the raw CAN frames (/uhp/can) as `candump -L` lines, for canplayer;
  mcaptool.py check --played frames.log --echo echo.out --guest LOG.mcap...
                    --replay LOG.mcap... --reference LOG.mcap... [--cycles N]
      the checks of a SocketCAN run in the guest (see check()).

Messages are decoded generically from their ros2msg schema text (flat
primitives and fixed arrays in CDR_LE, as uhp-daemon writes them), so a new
field in a schema needs no change here.
"""
import argparse
import math
import re
import struct
import sys

from mcap.reader import make_reader

TOPIC_CAN = "/uhp/can"
TOPIC_ESTIMATE = "/uhp/estimate"
TOPIC_DIAGNOSTICS = "/uhp/diagnostics"

PRIMITIVES = {
    "bool": "?", "uint8": "B", "int8": "b", "uint16": "H", "int16": "h",
    "uint32": "I", "int32": "i", "uint64": "Q", "int64": "q",
    "float32": "f", "float64": "d",
}


class Fail(Exception):
    pass


def parse_schema(text: str):
    """[(name, struct code, count or None)] of a flat ros2msg."""
    fields = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"(\w+)(?:\[(\d+)\])?\s+(\w+)", line)
        if not m or m.group(1) not in PRIMITIVES:
            raise Fail(f"unsupported schema line {raw!r}")
        fields.append((m.group(3), PRIMITIVES[m.group(1)], int(m.group(2)) if m.group(2) else None))
    return fields


def decode(fields, data: bytes) -> dict:
    if data[:2] != b"\x00\x01":
        raise Fail(f"not CDR_LE (header {data[:4].hex()})")
    body, pos, out = data[4:], 0, {}
    for name, code, count in fields:
        size = struct.calcsize(code)
        pos += (-pos) % size  # CDR aligns each primitive to its size
        n = count or 1
        if pos + n * size > len(body):
            raise Fail(f"message truncated at field {name}")
        vals = struct.unpack_from(f"<{n}{code}", body, pos)
        pos += n * size
        out[name] = list(vals) if count else vals[0]
    return out


def read(paths, topic):
    """Decoded messages of one topic, in log-time order, from several files."""
    msgs, cache = [], {}
    for path in paths:
        try:
            with open(path, "rb") as f:
                for schema, _ch, message in make_reader(f).iter_messages(topics=[topic]):
                    key = (path, schema.id)
                    if key not in cache:
                        cache[key] = parse_schema(schema.data.decode())
                    msgs.append(decode(cache[key], message.data))
        except Fail:
            raise
        except Exception as e:
            raise Fail(f"{path}: unreadable MCAP: {e}") from e
    return msgs


def candump_line(f: dict, iface: str) -> str:
    """The line format of candump -L and of uhp-daemon's format_line."""
    if f["error"]:
        raise Fail(f"error frame (class {f['id']:#x}) at t_ns {f['t_ns']}: a candump -L log cannot carry it")
    ident = f"{f['id']:08X}" if f["extended"] else f"{f['id']:03X}"
    body = "R" if f["rtr"] else bytes(f["data"][: f["dlc"]]).hex().upper()
    t = f["t_ns"]
    return f"({t // 1_000_000_000}.{(t // 1000) % 1_000_000:06d}) {iface} {ident}#{body}"


def wire(line: str) -> str:
    """The ID#DATA part of a candump -L line (the timestamp and interface differ by design)."""
    parts = line.split()
    if len(parts) != 3 or not parts[0].startswith("("):
        raise Fail(f"not a candump -L line: {line!r}")
    return parts[2]


ECHO = re.compile(
    r"seq (\d+) t (\S+) x_cn \[(\S+) (\S+) (\S+)\] m  f_cn \[(\S+) (\S+) (\S+)\] N  flags (0x[0-9a-f]+) cycle (0x[0-9a-f]+)"
)

# uhp_dyn::Flags that a clean bus must never cause: MISSING_INPUT, STALE_INPUT,
# TIME_JUMP, OUT_OF_RANGE, INCOMPLETE_CYCLE.
INPUT_FAULTS = (1 << 3) | (1 << 4) | (1 << 7) | (1 << 9) | (1 << 11)

# Diagnostics counters that must stay 0 on a clean bus.
MUST_BE_ZERO = [
    "unknown_id", "wrong_dlc", "remote_frames", "out_of_range_values", "error_frames", "malformed_input",
    "duplicates", "outside_cycle", "lost_sync", "cycles_incomplete", "cycles_timeout", "missing_messages",
    "stale_messages", "drive_faults", "time_backwards", "log_dropped", "publish_errors", "bus_off", "bus_error",
]


def same(x, y) -> bool:
    """Equal bit for bit (NaN equals NaN)."""
    if isinstance(x, list):
        return len(x) == len(y) and all(same(u, v) for u, v in zip(x, y))
    if isinstance(x, float):
        return struct.pack("<d", x) == struct.pack("<d", y)
    return x == y


def check(a) -> list:
    """Returns the report lines; raises Fail at the first broken expectation."""
    report = []
    played = [wire(l) for l in open(a.played) if l.strip()]
    syncs = sum(1 for w in played if w.startswith("080#"))
    cycles = a.cycles if a.cycles is not None else syncs
    if syncs != cycles:
        raise Fail(f"the played log has {syncs} SYNC frames, expected {cycles}")

    # 1. Every frame canplayer sent on vcan0 reached the daemon, bit for bit, in order.
    got = [wire(candump_line(f, "vcan0")) for f in read(a.guest, TOPIC_CAN)]
    if len(got) != len(played):
        raise Fail(f"the daemon logged {len(got)} frames from vcan0, canplayer sent {len(played)}")
    for i, (g, p) in enumerate(zip(got, played)):
        if g != p:
            raise Fail(f"frame {i}: received {g}, sent {p}")
    report.append(f"{len(got)} frames sent on vcan0, all received and logged bit for bit in order")

    # 2. One estimate per cycle, no gaps, every cycle complete.
    est = read(a.guest, TOPIC_ESTIMATE)
    if len(est) != cycles:
        raise Fail(f"{len(est)} estimates logged for {cycles} cycles")
    per_cycle = len(played) // cycles
    counters = [int(w[4:], 16) for w in played if w.startswith("080#")]
    for i, e in enumerate(est):
        if e["sequence"] != i:
            raise Fail(f"estimate {i} has sequence {e['sequence']}")
        if e["cycle_flags"] != 0 or e["missing_messages"] or e["stale_messages"]:
            raise Fail(f"cycle {i}: cycle_flags {e['cycle_flags']:#x} missing {e['missing_messages']:#x} "
                       f"stale {e['stale_messages']:#x} on a clean bus")
        if e["frames"] != per_cycle or e["sync_counter"] != counters[i]:
            raise Fail(f"cycle {i}: {e['frames']} frames, SYNC counter {e['sync_counter']}; "
                       f"the log has {per_cycle} and {counters[i]}")
        if e["flags"] & INPUT_FAULTS:
            raise Fail(f"cycle {i}: estimate flags {e['flags']:#x} report an input fault on a clean bus")
        if not e["flags"]:
            for k, v in e.items():
                vals = v if isinstance(v, list) else [v]
                if any(isinstance(x, float) and not math.isfinite(x) for x in vals):
                    raise Fail(f"cycle {i}: {k} = {v} in an estimate with no flag")
    report.append(f"{cycles} cycles: sequence 0..{cycles - 1}, SYNC counters as sent, "
                  f"{per_cycle} frames each, no cycle flag")

    # 3. The daemon's own diagnostics agree.
    diags = read(a.guest, TOPIC_DIAGNOSTICS)
    if not diags:
        raise Fail("no diagnostics record in the guest's MCAP")
    d = diags[-1]
    bad = {k: d[k] for k in MUST_BE_ZERO if d.get(k)}
    if bad:
        raise Fail(f"diagnostics counters not 0 on a clean bus: {bad}")
    for k, want in [("frames", len(played)), ("cycles", cycles), ("published", cycles), ("sync_frames", cycles)]:
        if d.get(k) != want:
            raise Fail(f"diagnostics {k} = {d.get(k)}, expected {want}")
    report.append(f"diagnostics: frames {d['frames']}, cycles {d['cycles']}, published {d['published']}, "
                  f"silent events {d.get('silent_events')}, every error counter 0")

    # 4. The iceoryx2 subscriber received exactly what the daemon logged.
    lines = [l.rstrip("\n") for l in open(a.echo) if l.startswith("seq ")]
    if len(lines) != cycles:
        raise Fail(f"the iceoryx2 subscriber printed {len(lines)} estimates, expected {cycles}")
    for i, (l, e) in enumerate(zip(lines, est)):
        m = ECHO.fullmatch(l)
        if not m:
            raise Fail(f"unparsable echo line {i}: {l!r}")
        want = (
            f"seq {e['sequence']} t {e['t']:.3f} x_cn [{e['x_cn'][0]:+.5f} {e['x_cn'][1]:+.5f} {e['x_cn'][2]:+.5f}] m  "
            f"f_cn [{e['f_cn'][0]:+.2f} {e['f_cn'][1]:+.2f} {e['f_cn'][2]:+.2f}] N  "
            f"flags {e['flags']:#x} cycle {e['cycle_flags']:#x}"
        )
        if l != want:
            raise Fail(f"estimate {i} over iceoryx2:\n  got  {l}\n  logged {want}")
    report.append(f"iceoryx2 subscriber: {len(lines)} estimates, identical to the logged ones")

    # 5. Live SocketCAN and a replay of what it received (the guest's own MCAP,
    #    replayed in the guest: same CPU, same libm paths) agree bit for bit:
    #    the live estimates depend on the frames and their kernel receive
    #    times only, not on when the daemon got to process them.
    rep = read(a.replay, TOPIC_ESTIMATE)
    if len(rep) != len(est):
        raise Fail(f"the replay of the guest's log made {len(rep)} estimates, the live run {len(est)}")
    wall = {"t_close_ns", "t_publish_ns"}
    for i, (e, r) in enumerate(zip(est, rep)):
        diff = [k for k in e if k not in wall and not same(e[k], r[k])]
        if diff:
            raise Fail(f"cycle {i}: live and replayed estimates differ in {', '.join(diff)}")
    report.append(f"a replay of the received frames reproduces all {len(rep)} live estimates bit for bit")

    # Information, not a pass criterion: the same frames at the robot's own
    # times. The default (nominal) time base keeps the guest's arrival
    # jitter out of the rates and forces; this shows what is left of it.
    ref = read(a.reference, TOPIC_ESTIMATE)
    if len(ref) == len(est):
        dt = [abs((e["t"] - est[i - 1]["t"]) - (r["t"] - ref[i - 1]["t"])) for i, (e, r) in
              enumerate(zip(est, ref)) if i]
        unflagged = [max(abs(x - y) for x, y in zip(e["f_cn"], r["f_cn"]))
                     for e, r in zip(est, ref) if e["flags"] == 0 and r["flags"] == 0]
        report.append(f"vs the robot's own run (information): sample interval off by up to {max(dt) * 1e3:.2f} ms; "
                      f"|f_cn| difference in unflagged estimates up to {max(unflagged, default=0):.2f} N")
    return report


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("candump")
    c.add_argument("--iface", default="can0")
    c.add_argument("logs", nargs="+")
    k = sub.add_parser("check")
    k.add_argument("--played", required=True)
    k.add_argument("--echo", required=True)
    k.add_argument("--guest", nargs="+", required=True)
    k.add_argument("--reference", nargs="+", required=True)
    k.add_argument("--replay", nargs="+", required=True)
    k.add_argument("--cycles", type=int)
    a = ap.parse_args()
    try:
        if a.cmd == "candump":
            frames = read(a.logs, TOPIC_CAN)
            if not frames:
                raise Fail(f"no {TOPIC_CAN} frame in {' '.join(a.logs)}")
            sys.stdout.writelines(candump_line(f, a.iface) + "\n" for f in frames)
            print(f"mcaptool: {len(frames)} frames", file=sys.stderr)
        else:
            for line in check(a):
                print(f"check: {line}")
    except Fail as e:
        print(f"mcaptool: FAIL: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

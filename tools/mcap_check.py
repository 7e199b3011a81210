#!/usr/bin/env python3
"""An MCAP checker written from the MCAP specification (mcap.dev/spec), for
the checks of `mcap doctor --strict-message-order` and the chunk overlap that
`mcap info` reports. It parses the binary format itself (no MCAP library),
so it is independent of the writer it checks.

    python tools/mcap_check.py FILE.mcap...    # exit 1 and one line per problem

Checked: the magic at both ends; Header first, Footer last, DataEnd before
the summary; every message on a channel defined before it, in non-decreasing
log time across the whole file (strict message order); each chunk's
uncompressed size and CRC, and its message_start_time / message_end_time
equal to the first and last log time inside it; no two chunks overlapping in
time; every chunk indexed once in the summary with its offset, length and
times; the Statistics record's counts and time range equal to the messages'.
"""
from __future__ import annotations

import struct
import sys
import zlib

MAGIC = b"\x89MCAP0\r\n"
OP = {
    "HEADER": 0x01, "FOOTER": 0x02, "SCHEMA": 0x03, "CHANNEL": 0x04, "MESSAGE": 0x05,
    "CHUNK": 0x06, "MESSAGE_INDEX": 0x07, "CHUNK_INDEX": 0x08, "ATTACHMENT": 0x09,
    "ATTACHMENT_INDEX": 0x0A, "STATISTICS": 0x0B, "METADATA": 0x0C,
    "METADATA_INDEX": 0x0D, "SUMMARY_OFFSET": 0x0E, "DATA_END": 0x0F,
}


class Cursor:
    def __init__(self, data: bytes, pos: int = 0):
        self.data, self.pos = data, pos

    def take(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise ValueError(f"truncated at byte {self.pos} (wanted {n})")
        b = self.data[self.pos:self.pos + n]
        self.pos += n
        return b

    def u16(self) -> int:
        return struct.unpack("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        return self.take(self.u32()).decode()

    def records(self):
        """(opcode, start offset, body) of each record up to the end."""
        while self.pos < len(self.data):
            start = self.pos
            op = self.take(1)[0]
            body = self.take(self.u64())
            yield op, start, body


def decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard  # a dependency of the Python `mcap` package

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unknown chunk compression {compression!r}")


class Check:
    def __init__(self, path: str):
        self.path = path
        self.problems: list[str] = []
        self.channels: set[int] = set()
        self.max_log_time: int | None = None
        self.messages = 0
        self.per_channel: dict[int, int] = {}
        self.first_time: int | None = None
        self.last_time: int | None = None
        self.chunks: list[tuple[int, int, int, int]] = []  # offset, length, start, end

    def problem(self, what: str) -> None:
        self.problems.append(f"{self.path}: {what}")

    def message(self, body: bytes, where: str) -> int:
        c = Cursor(body)
        channel, _seq, log_time = c.u16(), c.u32(), c.u64()
        if channel not in self.channels:
            self.problem(f"{where}: message on channel {channel} before its Channel record")
        if self.max_log_time is not None and log_time < self.max_log_time:
            self.problem(
                f"{where}: Message.log_time {log_time} on channel {channel} is less than "
                f"the latest log time {self.max_log_time}"
            )
        self.max_log_time = log_time if self.max_log_time is None else max(self.max_log_time, log_time)
        self.messages += 1
        self.per_channel[channel] = self.per_channel.get(channel, 0) + 1
        self.first_time = log_time if self.first_time is None else min(self.first_time, log_time)
        self.last_time = log_time if self.last_time is None else max(self.last_time, log_time)
        return log_time

    def data_record(self, op: int, body: bytes, where: str) -> int | None:
        """Records allowed in the data section and inside chunks."""
        if op == OP["CHANNEL"]:
            self.channels.add(Cursor(body).u16())
        elif op == OP["MESSAGE"]:
            return self.message(body, where)
        return None

    def chunk(self, offset: int, length: int, body: bytes) -> None:
        c = Cursor(body)
        start, end, size, crc = c.u64(), c.u64(), c.u64(), c.u32()
        compression = c.string()
        data = c.take(c.u64())
        where = f"chunk at {offset}"
        try:
            raw = decompress(compression, data, size)
        except Exception as e:  # a broken chunk is a finding, not a crash
            self.problem(f"{where}: cannot decompress ({compression}): {e}")
            return
        if len(raw) != size:
            self.problem(f"{where}: uncompressed_size {size}, decompressed {len(raw)} bytes")
        if crc != 0 and zlib.crc32(raw) != crc:
            self.problem(f"{where}: uncompressed_crc {crc:#x} does not match {zlib.crc32(raw):#x}")
        times = []
        for op, pos, rec in Cursor(raw).records():
            t = self.data_record(op, rec, f"{where}+{pos}")
            if t is not None:
                times.append(t)
        if times and (min(times) != start or max(times) != end):
            self.problem(
                f"{where}: message_start_time/end_time {start}/{end}, its messages span "
                f"{min(times)}/{max(times)}"
            )
        if self.chunks and start < self.chunks[-1][3]:
            self.problem(
                f"{where}: overlaps the previous chunk in time (starts at {start}, "
                f"the previous ends at {self.chunks[-1][3]})"
            )
        self.chunks.append((offset, length, start, end))

    def run(self) -> list[str]:
        with open(self.path, "rb") as f:
            data = f.read()
        if not data.startswith(MAGIC) or not data.endswith(MAGIC):
            self.problem("missing the MCAP magic at the start or the end")
            return self.problems
        ops, summary = [], False
        indexes, stats = [], None
        try:
            for op, start, body in Cursor(data[: len(data) - len(MAGIC)], len(MAGIC)).records():
                ops.append(op)
                if op == OP["DATA_END"]:
                    summary = True
                elif op == OP["CHUNK"]:
                    if summary:
                        self.problem(f"chunk at {start} in the summary section")
                    self.chunk(start, 9 + len(body), body)
                elif op == OP["CHUNK_INDEX"]:
                    c = Cursor(body)
                    indexes.append((c.u64(), c.u64(), c.u64(), c.u64()))  # start, end, offset, length
                elif op == OP["STATISTICS"]:
                    stats = body
                elif not summary:
                    self.data_record(op, body, f"record at {start}")
        except ValueError as e:
            self.problem(str(e))
            return self.problems
        if not ops or ops[0] != OP["HEADER"]:
            self.problem("the first record is not a Header")
        if not ops or ops[-1] != OP["FOOTER"]:
            self.problem("the last record is not a Footer")
        if OP["DATA_END"] not in ops:
            self.problem("no DataEnd record")
        self.summary(indexes, stats)
        return self.problems

    def summary(self, indexes, stats) -> None:
        want = sorted((s, e, o, n) for o, n, s, e in self.chunks)
        if sorted(indexes) != want:
            self.problem(f"chunk indexes {sorted(indexes)[:3]}... do not match the chunks {want[:3]}...")
        if stats is None:
            self.problem("no Statistics record")
            return
        c = Cursor(stats)
        count = c.u64()
        c.u16(), c.u32(), c.u32(), c.u32(), c.u32()  # schemas, channels, attachments, metadata, chunks
        t0, t1 = c.u64(), c.u64()
        n = c.u32()
        per = {}
        end = c.pos + n
        while c.pos < end:
            ch = c.u16()
            per[ch] = c.u64()
        if count != self.messages:
            self.problem(f"Statistics.message_count {count}, the file holds {self.messages}")
        if self.messages and (t0, t1) != (self.first_time, self.last_time):
            self.problem(
                f"Statistics time range {t0}..{t1}, the messages span {self.first_time}..{self.last_time}"
            )
        if per != self.per_channel:
            self.problem(f"Statistics.channel_message_counts {per}, counted {self.per_channel}")


def check(path: str) -> list[str]:
    """Every problem found in one file (empty: it passes)."""
    return Check(str(path)).run()


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip().splitlines()[3].strip(), file=sys.stderr)
        return 2
    bad = 0
    for p in argv:
        problems = check(p)
        for line in problems[:50]:
            print(line)
        if len(problems) > 50:
            print(f"{p}: ... and {len(problems) - 50} more")
        print(f"{p}: {'ok' if not problems else f'{len(problems)} problems'}")
        bad += bool(problems)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

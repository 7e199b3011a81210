"""python-can: decode a bus or a log with the daemon's DBC and mapping, run
the estimator live on a bus, and play the simulated robot onto a bus.

The decoding is uhp-daemon's own (DBC, ``[mapping]``, cycle assembly and
estimator, in Rust); this module only moves ``can.Message`` objects.
"""
from __future__ import annotations

import time
from typing import Any, Iterable, Iterator, List, NamedTuple, Optional, Union

import numpy as np

from . import _uhp
from ._uhp import CAN_FRAME_DTYPE, Decoder, SimulatedRobot

PathLike = Union[str, "os.PathLike[str]"]  # noqa: F821


class Cycle(NamedTuple):
    """One closed bus cycle: the decoded sample (a SAMPLE_DTYPE record) and
    the daemon message (a MESSAGE_DTYPE record: ``message["header"]``,
    ``message["estimate"]``)."""

    sample: np.void
    message: np.void

    @property
    def estimate(self) -> np.void:
        """The estimate (an ESTIMATE_DTYPE record)."""
        return self.message["estimate"]


def _cycles(pair: Any) -> Iterator[Cycle]:
    samples, messages = pair
    for i in range(len(samples)):
        yield Cycle(samples[i], messages[i])


def to_messages(frames: np.ndarray) -> List[Any]:
    """CAN_FRAME_DTYPE records as ``can.Message`` objects (timestamps in s)."""
    import can

    if frames.dtype != CAN_FRAME_DTYPE:
        raise ValueError("to_messages: expected an array of uhp.CAN_FRAME_DTYPE")
    out = []
    for f in frames:
        dlc = int(f["dlc"])
        out.append(
            can.Message(
                timestamp=int(f["t_ns"]) * 1e-9,
                arbitration_id=int(f["id"]),
                is_extended_id=bool(f["extended"]),
                is_remote_frame=bool(f["rtr"]),
                is_error_frame=bool(f["error"]),
                dlc=dlc,
                data=bytes(f["data"][: min(dlc, 8)]),
                check=False,
            )
        )
    return out


def decode(messages: Iterable[Any], decoder: Optional[Decoder] = None, config: Optional[PathLike] = None) -> Iterator[Cycle]:
    """Decode an iterable of ``can.Message`` (a log reader such as
    ``can.LogReader("run.blf")``, a list, a bus) into cycles, one
    :class:`Cycle` per closed cycle; the open cycle is closed at the end.

    ``decoder`` reuses a :class:`uhp.Decoder`; otherwise one is made from
    ``config`` (a daemon configuration file, default: the daemon's defaults).
    """
    dec = decoder if decoder is not None else Decoder(config)
    for m in messages:
        yield from _cycles(dec.feed(m))
    yield from _cycles(dec.finish())


def decode_all(messages: Iterable[Any], config: Optional[PathLike] = None) -> "tuple[np.ndarray, np.ndarray]":
    """Decode a whole log at once: (samples SAMPLE_DTYPE, messages MESSAGE_DTYPE)."""
    dec = Decoder(config)
    s1, m1 = dec.feed(messages)
    s2, m2 = dec.finish()
    return np.concatenate([s1, s2]), np.concatenate([m1, m2])


def run(
    bus: Any,
    config: Optional[PathLike] = None,
    duration: Optional[float] = None,
    cycles: Optional[int] = None,
    poll: float = 0.01,
) -> Iterator[Cycle]:
    """Run the estimator live on a python-can bus: yields one :class:`Cycle`
    per bus cycle as soon as it closes (SYNC, timeout or complete).

    Stops after ``duration`` seconds of wall clock or ``cycles`` cycles (or
    when the caller stops iterating). Between frames the bus is polled every
    ``poll`` s so that a cycle whose frames stop coming still closes on its
    timeout. Message timestamps must be on the wall clock (python-can's
    socketcan, virtual and most hardware interfaces are).
    """
    dec = Decoder(config)
    t_end = None if duration is None else time.time() + duration
    n = 0
    while True:
        if t_end is not None and time.time() >= t_end:
            break
        msg = bus.recv(timeout=poll)
        pair = dec.feed(msg) if msg is not None else dec.idle()
        for c in _cycles(pair):
            yield c
            n += 1
            if cycles is not None and n >= cycles:
                return
    for c in _cycles(dec.finish()):
        if cycles is not None and n >= cycles:
            return
        yield c
        n += 1


def play(
    bus: Any,
    robot: Optional[SimulatedRobot] = None,
    cycles: Optional[int] = None,
    duration: Optional[float] = None,
    realtime: bool = True,
    chunk: int = 100,
) -> int:
    """Send the simulated robot's frames onto a python-can bus, so that a
    controller or ``uhp.run`` can be tested without the robot.

    ``robot`` defaults to ``uhp.SimulatedRobot()``. Plays ``cycles`` cycles,
    or ``duration`` seconds of them, at the recorded rate (``realtime``) or
    as fast as ``bus.send`` goes. Returns the number of frames sent.
    """
    if cycles is None and duration is None:
        raise ValueError("play: give cycles or duration")
    robot = robot if robot is not None else SimulatedRobot()
    if cycles is None:
        cycles = int(round(duration * 1000.0))  # 1 kHz, bus.period_us = 1000
    sent = 0
    wall0 = time.monotonic()
    t0 = None
    left = cycles
    while left > 0:
        k = min(chunk, left)
        left -= k
        for m in to_messages(robot.frames(k)):
            if realtime:
                if t0 is None:
                    t0 = m.timestamp
                delay = wall0 + (m.timestamp - t0) - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            bus.send(m)
            sent += 1
    return sent


__all__ = ["CAN_FRAME_DTYPE", "Cycle", "Decoder", "SimulatedRobot", "decode", "decode_all", "play", "run", "to_messages"]

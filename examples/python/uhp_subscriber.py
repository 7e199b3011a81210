#!/usr/bin/env python3
"""Receive uhp-daemon estimates over iceoryx2 (PyPI package `iceoryx2`).

    python examples/python/uhp_subscriber.py [--service uhp/estimate] [--root DIR] [--count N]

The payload is mirrored by ctypes structures whose layout equals the Rust
`#[repr(C)] EstimateMessage` (docs/daemon.md; `uhp-daemon layout` prints it)
and whose `type_name()` equals the Rust one: iceoryx2 refuses to connect
otherwise. The subscriber waits on the daemon's event service instead of
polling.
"""

import argparse
import ctypes
import os
import sys
from typing import Optional

import iceoryx2 as iox2

TYPE_NAME = "uhp::EstimateMessage.v2"
LAYOUT_VERSION = 2
EVENT_NEW_ESTIMATE = 1

f64 = ctypes.c_double
u32 = ctypes.c_uint32


class CycleHeader(ctypes.Structure):
    _fields_ = [
        ("layout_version", u32),
        ("cycle_flags", u32),
        ("sequence", ctypes.c_uint64),
        ("sync_counter", ctypes.c_int32),
        ("frames", u32),
        ("missing_messages", u32),
        ("stale_messages", u32),
        ("t_first_frame_ns", ctypes.c_uint64),
        ("t_close_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
    ]


class Estimate(ctypes.Structure):
    """uhp_dyn::Estimate, field for field."""

    _fields_ = [
        ("t", f64),
        ("x_tr", f64 * 3),
        ("q", f64 * 2),
        ("qd", f64 * 2),
        ("qdd", f64 * 2),
        ("x_cn", f64 * 3),
        ("x_cn_dot", f64 * 3),
        ("elongation", f64 * 4),
        ("tension", f64 * 4),
        ("f_tr", f64 * 3),
        ("tau_s", f64 * 2),
        ("tau_c", f64 * 2),
        ("f_cn", f64 * 3),
        ("tau_c_observer", f64 * 2),
        ("f_cn_observer", f64 * 3),
        ("f_cn_unobservable", f64 * 3),
        ("d_ab_from_torque", f64 * 2),
        ("f_tr_tangent_from_f_cn", f64 * 3),
        ("f_tr_tangent", f64 * 3),
        ("tilt", f64),
        ("f_cn_sigma", f64 * 3),
        ("flags", u32),
        ("reserved", u32),
    ]


class EstimateMessage(ctypes.Structure):
    _fields_ = [("header", CycleHeader), ("estimate", Estimate)]

    @staticmethod
    def type_name() -> str:
        return TYPE_NAME


class Subscriber:
    """Subscriber + event listener on the daemon's service."""

    def __init__(self, service: str = "uhp/estimate", root: Optional[str] = None):
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        builder = iox2.NodeBuilder.new()
        if root:
            # The daemon's private root: it writes the iceoryx2 configuration
            # (root and this start's prefix) to ROOT/iceoryx2.toml.
            config = iox2.config.from_file(iox2.FilePath.new(os.path.join(root, "iceoryx2.toml")))
            builder = builder.config(config)
        self.node = builder.create(iox2.ServiceType.Ipc)
        name = iox2.ServiceName.new(service)
        # open(): no QoS requirements, so any daemon configuration matches.
        self.pubsub = self.node.service_builder(name).publish_subscribe(EstimateMessage).open()
        self.event = self.node.service_builder(name).event().open()
        self.subscriber = self.pubsub.subscriber_builder().create()
        self.listener = self.event.listener_builder().create()

    def receive(self, timeout_s: float = 1.0) -> list:
        """Wait up to timeout_s for new estimates; return copies of all queued ones."""
        out = self._drain()
        if not out:
            self.listener.timed_wait(iox2.Duration.from_millis(int(timeout_s * 1000)))
            out = self._drain()
        return out

    def _drain(self) -> list:
        out = []
        while True:
            sample = self.subscriber.receive()
            if sample is None:
                return out
            m = EstimateMessage()
            ctypes.memmove(ctypes.byref(m), sample.payload(), ctypes.sizeof(m))
            out.append(m)
            sample.delete()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--service", default="uhp/estimate")
    ap.add_argument(
        "--root",
        default=os.environ.get("UHP_ICEORYX2_ROOT"),
        help="the daemon's outputs.iceoryx2_root (the packaged daemon: /run/uhp-daemon/iceoryx2; "
        "default $UHP_ICEORYX2_ROOT, else iceoryx2's shared /tmp root)",
    )
    ap.add_argument("--count", type=int, default=0, help="stop after N estimates (0: run until Ctrl-C)")
    ap.add_argument("--timeout", type=float, default=5.0, help="give up after this long without data (s)")
    a = ap.parse_args()
    try:
        sub = Subscriber(a.service, a.root)
    except Exception as e:  # the service does not exist yet, or a layout mismatch
        print(f"cannot open iceoryx2 service {a.service!r}: {e}", file=sys.stderr)
        return 1
    n, idle = 0, 0.0
    last = None
    while a.count == 0 or n < a.count:
        got = sub.receive(0.1)
        if not got:
            idle += 0.1
            if idle > a.timeout:
                print(f"no estimate for {a.timeout} s", file=sys.stderr)
                return 1
            continue
        idle = 0.0
        for m in got:
            h, e = m.header, m.estimate
            if h.layout_version != LAYOUT_VERSION:
                print(f"layout version {h.layout_version}, expected {LAYOUT_VERSION}", file=sys.stderr)
                return 1
            if last is not None and h.sequence != last + 1:
                print(f"  ({h.sequence - last - 1} cycles lost)")
            last = h.sequence
            print(
                f"#{h.sequence:<7} t {e.t:8.3f} s  x_cn ({e.x_cn[0]:+.4f}, {e.x_cn[1]:+.4f}, {e.x_cn[2]:+.4f}) m"
                f"  F_Cn ({e.f_cn[0]:+6.2f}, {e.f_cn[1]:+6.2f}, {e.f_cn[2]:+6.2f}) N  flags {e.flags:#06x}/{h.cycle_flags:#06x}"
            )
            n += 1
            if a.count and n >= a.count:
                break
    return 0


if __name__ == "__main__":
    sys.exit(main())

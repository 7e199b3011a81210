"""The remote side of tests/bridge/netns.py: run in the "lab" network
namespace, it subscribes to the bridge's outputs through the router with two
clients that share no code with the bridge:

- the plain keys uhp/<robot_id>/* with eclipse-zenoh (and their schemas,
  queried on uhp/<robot_id>/schema/*);
- the ROS 2 topics with zenoh-ros2-sdk (an rmw_zenoh-compatible client: its
  own key expressions and type hashes, CDR decoded by rosbags), after seeing
  them in its `ros2 topic list` (liveliness tokens).

Every sample is kept with its arrival time (ns since the Unix epoch),
decoded once the run is over, and written to --out (pickle) on SIGTERM or
after --seconds.
"""

import argparse
import pathlib
import pickle
import signal
import sys
import threading
import time

import zenoh
from zenoh_ros2_sdk import ROS2Subscriber, ZenohSession, get_topic_names_and_types
from zenoh_ros2_sdk.utils import get_type_hash

# The standard definitions, as their ROS 2 packages define them.
STANDARD = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Wrench": "Vector3 force\nVector3 torque\n",
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\nWrench wrench\n",
    "geometry_msgs/msg/PointStamped": "std_msgs/Header header\nPoint point\n",
}
DEPENDS = {
    "geometry_msgs/msg/WrenchStamped": ["builtin_interfaces/msg/Time", "std_msgs/msg/Header",
                                        "geometry_msgs/msg/Vector3", "geometry_msgs/msg/Wrench"],
    "geometry_msgs/msg/PointStamped": ["builtin_interfaces/msg/Time", "std_msgs/msg/Header",
                                       "geometry_msgs/msg/Point"],
}


def as_data(m):
    """A decoded message as dicts, lists and numbers (picklable without
    the classes rosbags made)."""
    if hasattr(m, "__dataclass_fields__"):
        return {k: as_data(getattr(m, k)) for k in m.__dataclass_fields__ if k != "__msgtype__"}
    if hasattr(m, "tolist"):
        return m.tolist()
    return m


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--router", required=True, help="HOST:PORT of the Zenoh router")
    ap.add_argument("--robot-id", required=True)
    ap.add_argument("--msg-dir", required=True, help="the shipped uhp_msgs/msg directory")
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=120.0)
    a = ap.parse_args()
    host, port = a.router.rsplit(":", 1)
    lock = threading.Lock()
    got = {"plain": [], "ros2": [], "schemas": {}, "topics": []}
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    # Plain keys, eclipse-zenoh.
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["tcp/{a.router}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    plain = zenoh.open(conf)

    last = [time.time()]

    def on_plain(s):
        t = time.time_ns()
        last[0] = time.time()
        with lock:
            got["plain"].append((t, str(s.key_expr), s.payload.to_bytes(), str(s.encoding)))

    sub = plain.declare_subscriber(f"uhp/{a.robot_id}/*", on_plain)

    # ROS 2, zenoh-ros2-sdk: the type hashes it computes from the shipped
    # definitions, its own CDR decoding.
    sdk = ZenohSession.get_instance(host, int(port))
    for t, d in STANDARD.items():
        if t in ("geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/PointStamped"):
            continue
        sdk.register_message_type(d, t)
    msgdir = pathlib.Path(a.msg_dir)
    topics = {
        "/uhp/estimate": ("uhp_msgs/msg/Estimate", (msgdir / "Estimate.msg").read_text(), {}),
        "/uhp/diagnostics": ("uhp_msgs/msg/Diagnostics", (msgdir / "Diagnostics.msg").read_text(), {}),
    }
    for name, t in (("/uhp/f_cn", "geometry_msgs/msg/WrenchStamped"), ("/uhp/x_cn", "geometry_msgs/msg/PointStamped")):
        topics[name] = (t, STANDARD[t], {d: STANDARD[d] for d in DEPENDS[t]})

    class Keeping(ROS2Subscriber):
        """The SDK's subscriber, keeping each sample's bytes and attachment
        beside what the SDK decoded."""

        def _process_sample(self, sample):
            t = time.time_ns()
            last[0] = time.time()
            att = sample.attachment.to_bytes() if sample.attachment is not None else b""
            raw = sample.payload.to_bytes()
            with lock:
                got["ros2"].append((t, self.topic, str(sample.key_expr), raw, att))

    subs = []
    hashes = {}
    for name, (t, d, deps) in topics.items():
        h = get_type_hash(t, msg_definition=d, dependencies=deps or None)
        hashes[name] = h
        subs.append(Keeping(topic=name, msg_type=t, callback=lambda m: None, msg_definition=d,
                            router_ip=host, router_port=int(port), type_hash=h, node_name="uhp_test_client"))
    got["hashes"] = hashes
    print("clients: subscribed", flush=True)

    deadline = time.time() + a.seconds
    listed = False
    while not stop.is_set() and time.time() < deadline:
        if not listed:
            # `ros2 topic list -t`, as the SDK does it (liveliness tokens).
            found = get_topic_names_and_types(router_ip=host, router_port=int(port), timeout=1.0)
            mine = [(n, ts) for n, ts in found if n.startswith("/uhp/")]
            if len({n for n, _ in mine}) >= 4:
                got["topics"] = mine
                for r in plain.get(f"uhp/{a.robot_id}/schema/*", timeout=5.0):
                    if r.ok is not None:
                        got["schemas"][str(r.ok.key_expr)] = (r.ok.payload.to_bytes().decode(), str(r.ok.encoding))
                listed = True
                print(f"clients: topics {mine}", flush=True)
        time.sleep(0.2)
    # Stopped: take what is still on its way (a busy client lags behind)
    # until nothing arrived for a second, at most 60 s.
    drain_end = time.time() + 60
    while time.time() - last[0] < 1.0 and time.time() < drain_end:
        time.sleep(0.1)
    for s in subs:
        s.close()
    sub.undeclare()
    # Decoded after the run (the SDK's rosbags decoder), so that decoding
    # does not slow the receiving.
    types = {name: t for name, (t, _, _) in topics.items()}
    with lock:
        got["ros2"] = [(t, topic, key, raw, att, as_data(sdk.store.deserialize_cdr(raw, types[topic])))
                       for t, topic, key, raw, att in got["ros2"]]
        with open(a.out, "wb") as f:
            pickle.dump(got, f)
    print(f"clients: wrote {len(got['plain'])} plain and {len(got['ros2'])} ROS 2 samples", flush=True)
    plain.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

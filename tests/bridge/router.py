"""A Zenoh router (what rmw_zenohd runs) for tests/bridge/netns.py: the
eclipse-zenoh library in router mode on the endpoints given, until SIGTERM."""

import signal
import sys
import threading

import zenoh


def main() -> int:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", "[" + ",".join(f'"{e}"' for e in sys.argv[1:]) + "]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print(f"router: up on {sys.argv[1:]}", flush=True)
    stop.wait()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Daemon logs rewritten with the python mcap package (a test helper of
the dataset tests): the same estimates with metadata or topics changed."""
from __future__ import annotations

import struct
from pathlib import Path
from typing import Sequence

from mcap.reader import make_reader
from mcap.writer import Writer


def copy_log(src: Path, dst: Path, *, metadata=True, foreign=False, flags=None, session=None,
             drop: Sequence[str] = ()) -> None:
    """Rewrite a daemon log with the python mcap package: optionally without
    its metadata record, as another program's topics, or with every
    estimate's flags replaced (the last uint32 of the CDR message), or
    without the metadata keys ``drop``."""
    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        w = Writer(f_out)
        w.start(profile="ros2", library="other-recorder 1.0" if foreign else "uhp-daemon 0.1.0")
        schemas, channels = {}, {}
        for schema, channel, msg in reader.iter_messages():
            if channel.id not in channels:
                name = "sensor_msgs/msg/Imu" if foreign else schema.name
                topic = "/imu" if foreign else channel.topic
                sid = schemas.setdefault(schema.id, w.register_schema(name, schema.encoding, schema.data))
                channels[channel.id] = w.register_channel(topic, channel.message_encoding, sid)
            data = msg.data
            if flags is not None and channel.topic == "/uhp/estimate":
                data = data[:-4] + struct.pack("<I", flags)
            w.add_message(channels[channel.id], msg.log_time, data, msg.publish_time)
        if metadata:
            f_in.seek(0)
            for m in make_reader(f_in).iter_metadata():
                md = dict(m.metadata)
                if session is not None:
                    md["session_id"] = session
                for k in drop:
                    md.pop(k, None)
                w.add_metadata(m.name, md)
        w.finish()

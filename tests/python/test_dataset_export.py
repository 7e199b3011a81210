"""uhp.dataset.export (docs/dataset.md): a synthetic fleet of daemon logs
(uhp-fleet on the simulated robot) into the hive-partitioned Parquet dataset;
incremental runs; a cut log; bad input that is reported and skipped."""
from __future__ import annotations

import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from uhp import FLAGS
from uhp.clinic import duckdb_connect
from uhp.dataset import SCHEMA_VERSION, STAGING, export, main


def manifest(fleet: Path):
    return [json.loads(line) for line in (fleet / "manifest.jsonl").read_text().splitlines()]


def parquet_files(root: Path, table: str):
    return sorted((root / table).rglob("*.parquet"))


def test_every_session_of_the_fleet_is_in_the_dataset(small_fleet, fleet_dataset):
    plan = manifest(small_fleet)
    con = duckdb_connect(fleet_dataset)
    rows = con.execute("SELECT robot, session, CAST(date AS VARCHAR), patient_id, cycles, complete, schema_version, "
                       "parts FROM sessions ORDER BY start_ns").fetchall()
    assert len(rows) == len(plan) == 9
    by_start = sorted(plan, key=lambda s: s["start_ns"])
    for (robot, session, date, patient, cycles, complete, version, parts), want in zip(rows, by_start):
        assert robot == want["robot_id"] and patient == want["patient_id"]
        # The partition's date is the session's (moved) start, not the day the logs were made.
        assert date == np.datetime64(want["start_ns"], "ns").astype("datetime64[D]").astype(str)
        assert session == Path(want["files"][0]).stem
        assert version == SCHEMA_VERSION and parts == len(want["files"])
        if want["cut_at_bytes"] is None:
            assert complete and cycles == want["cycles"]
        else:
            assert not complete and 0 < cycles < want["cycles"]
    # One row per cycle, every field of the published message, sequences whole.
    n_est = con.execute("SELECT count(*) FROM estimates").fetchone()[0]
    assert n_est == sum(r[4] for r in rows)
    cols = {r[0] for r in con.execute("DESCRIBE estimates").fetchall()}
    for c in ["sequence", "cycle_flags", "t_first_frame_ns", "t", "q_0", "q_1", "x_cn_2", "f_cn_observer_2",
              "tension_3", "tilt", "flags", "trusted", "robot", "date", "session", "patient_id", "schema_version"]:
        assert c in cols, c
    gaps = con.execute("SELECT count(*) FROM (SELECT session, max(sequence) - min(sequence) + 1 - count(*) AS g "
                       "FROM estimates GROUP BY session) WHERE g <> 0").fetchone()[0]
    assert gaps == 0
    # The decimated copy: every 10th cycle.
    n_dec = con.execute("SELECT count(*) FROM estimates_decimated").fetchone()[0]
    assert n_dec == pytest.approx(n_est / 10, abs=len(rows))
    assert con.execute("SELECT count(*) FROM estimates_decimated WHERE sequence % 10 <> 0").fetchone()[0] == 0
    # Diagnostics once a second.
    assert con.execute("SELECT count(*) FROM diagnostics").fetchone()[0] >= 8 * 8
    f = parquet_files(fleet_dataset, "estimates")[0]
    meta = pq.ParquetFile(f).metadata
    assert meta.row_group(0).column(0).compression == "ZSTD"
    assert f.relative_to(fleet_dataset).parts[1].startswith("robot=")
    assert not any(fleet_dataset.rglob(f"{STAGING}/*"))


def test_the_cut_log_is_exported_to_its_last_whole_chunk_and_marked(small_fleet, tmp_path):
    cut = [s for s in manifest(small_fleet) if s["cut_at_bytes"] is not None]
    assert len(cut) == 1
    src = tmp_path / "logs"
    src.mkdir()
    shutil.copy(cut[0]["files"][-1], src)
    rep = export(src, tmp_path / "ds")
    assert len(rep.cut) == 1 and rep.cut[0].rows > 0 and not rep.rejected
    assert "cut log" in rep.cut[0].message and Path(cut[0]["files"][-1]).name in "\n".join(rep.lines())
    # Whole chunks only: the rows end at a message the writer closed a chunk on,
    # every estimate decodes, the sequence has no hole.
    t = pq.read_table(parquet_files(tmp_path / "ds", "estimates")[0], columns=["sequence", "complete"])
    seq = t.column("sequence").to_numpy()
    assert np.all(np.diff(seq) == 1) and not any(t.column("complete").to_pylist())
    assert len(seq) < cut[0]["cycles"] * 0.7


def test_rerun_converts_only_new_logs(small_fleet, tmp_path):
    src = tmp_path / "logs"
    shutil.copytree(small_fleet / "r01", src / "r01")
    dst = tmp_path / "ds"
    first = export(src, dst, jobs=2)
    n1 = len(first.of("exported"))
    assert n1 > 0 and not first.rejected
    stamps = {f: f.stat().st_mtime_ns for f in parquet_files(dst, "estimates")}
    again = export(src, dst)
    assert not again.of("exported") and len(again.of("unchanged")) == n1 and not again.sessions
    assert stamps == {f: f.stat().st_mtime_ns for f in stamps}
    shutil.copytree(small_fleet / "r02", src / "r02")
    third = export(src, dst)
    assert len(third.of("unchanged")) == n1
    assert {f.robot for f in third.of("exported")} == {"r02"}
    assert {s["robot"] for s in third.sessions} == {"r02"}
    assert stamps == {f: f.stat().st_mtime_ns for f in stamps}
    total = sum(1 for _ in (small_fleet / "r01").glob("*.mcap")) + sum(1 for _ in (small_fleet / "r02").glob("*.mcap"))
    assert duckdb_connect(dst).execute("SELECT count(*) FROM sessions").fetchone()[0] == total


def copy_log(src: Path, dst: Path, *, metadata=True, foreign=False, flags=None, session=None) -> None:
    """Rewrite a daemon log with the python mcap package: optionally without
    its metadata record, as another program's topics, or with every
    estimate's flags replaced (the last uint32 of the CDR message)."""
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
                w.add_metadata(m.name, md)
        w.finish()


def test_bad_logs_are_reported_by_name_and_the_others_exported(small_fleet, tmp_path):
    good = sorted((small_fleet / "r01").glob("*.mcap"))
    src = tmp_path / "logs"
    (src / "ok").mkdir(parents=True)
    for f in good[:2]:
        shutil.copy(f, src / "ok")
    bad = src / "bad"
    bad.mkdir()
    (bad / "garbage.mcap").write_bytes(b"this is no MCAP file\n" * 100)
    head = good[0].read_bytes()
    (bad / "cut-in-first-chunk.mcap").write_bytes(head[: len(head) // 50])
    copy_log(good[0], bad / "no-metadata.mcap", metadata=False)
    copy_log(good[0], bad / "imu-recorder.mcap", foreign=True)
    copy_log(good[1], bad / "untrusted-0.mcap", flags=FLAGS["OUT_OF_WORKSPACE"], session="untrusted-0")
    dst = tmp_path / "ds"
    rep = export(src, dst)
    why = {Path(f.file).name: f.message for f in rep.rejected}
    assert set(why) == {"garbage.mcap", "cut-in-first-chunk.mcap", "no-metadata.mcap", "imu-recorder.mcap"}
    assert "not a readable MCAP file" in why["garbage.mcap"]
    assert "no estimate in an intact chunk" in why["cut-in-first-chunk.mcap"]
    assert "no uhp-daemon metadata record" in why["no-metadata.mcap"]
    assert "another program" in why["imu-recorder.mcap"] and "other-recorder" in why["imu-recorder.mcap"]
    text = "\n".join(rep.lines())
    for name in why:
        assert f"rejected: {bad / name}:" in text
    # The all-untrusted log: its estimates are exported, its session row has
    # empty metrics and the report says so.
    exported = {Path(f.file).name for f in rep.of("exported")}
    assert exported == {good[0].name, good[1].name, "untrusted-0.mcap"}
    warn = [s for s in rep.sessions if s["warning"]]
    assert len(warn) == 1 and "no trusted estimate" in warn[0]["warning"]
    con = duckdb_connect(dst)
    rows = con.execute("SELECT part, untrusted_share, rom_alpha FROM sessions s "
                       "JOIN (SELECT DISTINCT session, part FROM estimates) e USING (session) "
                       "WHERE part = 'untrusted-0'").fetchall()
    assert rows == [("untrusted-0", 1.0, None)]
    # No partition of a rejected log, nothing half written a query could see.
    assert con.execute("SELECT count(*) FROM estimates WHERE part IN ('garbage', 'no-metadata', "
                       "'imu-recorder', 'cut-in-first-chunk')").fetchone()[0] == 0
    assert not list((dst / STAGING).glob("*")) if (dst / STAGING).exists() else True
    report = json.loads((dst / "_export_report.json").read_text())
    assert sorted(Path(f["file"]).name for f in report["files"] if f["status"] == "rejected") == sorted(why)
    # The command line: exit 1 when a log was rejected in this run, 0 on a
    # re-run that finds nothing new (the rejected logs are still listed).
    assert main(["export", str(src), str(tmp_path / "ds2")]) == 1
    assert main(["export", str(src), str(tmp_path / "ds2")]) == 0

"""uhp.dataset.export (docs/dataset.md): a synthetic fleet of daemon logs
(uhp-fleet on the simulated robot) into the hive-partitioned Parquet dataset;
incremental runs; a cut log; bad input that is reported and skipped."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from uhp import FLAGS
from uhp.clinic import duckdb_connect
from uhp.dataset import SCHEMA_VERSION, STAGING, export, main

from mcap_rewrite import copy_log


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


def assert_patient_is_null(dst: Path, n_logs: int) -> None:
    con = duckdb_connect(dst)
    for table in ("estimates", "estimates_decimated", "diagnostics", "sessions"):
        n, named = con.execute(f"SELECT count(*), count(patient_id) FROM {table}").fetchone()
        assert n > 0 and named == 0, (table, n, named)
    assert con.execute("SELECT count(*) FROM sessions").fetchone()[0] == n_logs


def test_a_log_without_a_patient_exports_with_a_null_patient(small_fleet, tmp_path):
    good = sorted((small_fleet / "r01").glob("*.mcap"))[0]
    src = tmp_path / "logs"
    src.mkdir()
    copy_log(good, src / "anonymous.mcap", drop=("patient_id",), session="anonymous")
    shutil.copy(good, src)  # a named patient beside it: the column keeps both
    dst = tmp_path / "ds"
    rep = export(src, dst)
    assert not rep.rejected, [f.message for f in rep.rejected]
    con = duckdb_connect(dst)
    got = dict(con.execute("SELECT session, patient_id FROM sessions").fetchall())
    assert got == {"anonymous": None, good.stem: "p001"}
    assert con.execute("SELECT count(*) FROM estimates WHERE session = 'anonymous' AND patient_id IS NULL"
                       ).fetchone()[0] > 0
    assert con.execute("SELECT count(*) FROM estimates WHERE session = 'anonymous' AND patient_id IS NOT NULL"
                       ).fetchone()[0] == 0


def test_a_log_of_the_simulated_robot_exports(uhp_daemon_bin, tmp_path):
    """The README's path: the daemon on the simulated robot (no patient), then export."""
    cfg = tmp_path / "uhp.toml"
    cfg.write_text(
        f'[source]\nkind = "sim"\npacing = "fast"\n'
        f'[bus]\ndbc = "{Path(__file__).resolve().parents[2] / "config" / "uhp.dbc"}"\n'
        f'[outputs]\nservice = "uhp-pytest/{tmp_path.name}"\nmcap_dir = "{tmp_path / "logs"}"\n'
        "flush_ms = 200\nstatus_ms = 0\n")
    subprocess.run([uhp_daemon_bin, "run", "--config", str(cfg), "--duration", "2", "-q"], check=True, timeout=300)
    assert main(["export", str(tmp_path / "logs"), str(tmp_path / "ds")]) == 0
    assert_patient_is_null(tmp_path / "ds", 1)


def test_the_report_calls_a_cut_or_unreadable_file_incomplete(small_fleet, tmp_path):
    good = sorted((small_fleet / "r01").glob("*.mcap"))[0]
    src = tmp_path / "logs"
    src.mkdir()
    head = good.read_bytes()
    (src / "cut-in-first-chunk.mcap").write_bytes(head[: len(head) // 50])
    (src / "garbage.mcap").write_bytes(b"this is no MCAP file\n" * 100)
    shutil.copy(good, src)
    export(src, tmp_path / "ds")
    report = {Path(f["file"]).name: f for f in json.loads((tmp_path / "ds" / "_export_report.json").read_text())["files"]}
    assert report["cut-in-first-chunk.mcap"]["status"] == "rejected"
    assert report["cut-in-first-chunk.mcap"]["complete"] is False
    assert report["garbage.mcap"]["complete"] is not True
    assert report[good.name]["status"] == "exported" and report[good.name]["complete"] is True

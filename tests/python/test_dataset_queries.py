"""The clinic's questions (uhp.clinic) over the exported small fleet, in
DuckDB: the answers match what the fleet was made with, the sessions table
matches a scan of every estimate, and the documented examples run."""
from __future__ import annotations

import datetime as dt
import json
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from uhp.clinic import QUERIES, duckdb_connect


def plan(fleet):
    return [json.loads(line) for line in (fleet / "manifest.jsonl").read_text().splitlines()]


def rows(con, name):
    return con.execute(QUERIES[name]).fetchall()


def test_patients_improve_week_by_week(fleet_dataset):
    con = duckdb_connect(fleet_dataset)
    got = rows(con, "progress")
    patients = sorted({r[0] for r in got})
    assert patients == ["p001", "p002", "p003"]
    for p in patients:
        weeks = [r for r in got if r[0] == p]
        assert len(weeks) == 3
        # The simulated patient reaches further and pulls harder each week.
        assert weeks[-1][3] > weeks[0][3], weeks
        assert weeks[-1][6] > weeks[0][6], weeks
        assert weeks[0][8] is None and weeks[1][8] is not None  # change from the previous week


def test_sessions_with_untrusted_cycles_above_5_percent(small_fleet, fleet_dataset):
    con = duckdb_connect(fleet_dataset)
    got = rows(con, "untrusted")
    # The session with the stuck potentiometer (15 % of its cycles) is there.
    stuck = [s for s in plan(small_fleet) if any("Stuck" in f for f in s["faults"])]
    assert len(stuck) == 1
    assert any(r[2] == stuck[0]["patient_id"] and r[4] > 0.05 for r in got), got
    assert all(r[4] > 0.05 for r in got)
    scan = rows(con, "untrusted_scan")
    assert [(r[0], r[1]) for r in scan] == [(r[0], r[1]) for r in got]
    for a, b in zip(scan, got):
        assert a[4] == pytest.approx(b[4]) and a[5] == b[5]


def test_the_aging_robot_is_found_by_its_growing_faults(fleet_dataset):
    con = duckdb_connect(fleet_dataset)
    got = rows(con, "faults")
    assert [r[0] for r in got] == ["r02"], got
    assert got[0][3] > got[0][2] >= 0
    assert [r[0] for r in rows(con, "faults_scan")] == ["r02"]


def test_faults_per_hour_is_one_figure_in_the_sessions_table_and_the_scan(fleet_dataset):
    con = duckdb_connect(fleet_dataset)
    table, scan = rows(con, "faults"), rows(con, "faults_scan")
    assert [r[:2] for r in table] == [r[:2] for r in scan] == [("r02", 3)]
    for a, b in zip(table, scan):
        assert a[2] == pytest.approx(b[2], rel=1e-9) and a[3] == pytest.approx(b[3], rel=1e-9)
    for faults, seconds, per_hour in con.execute("SELECT faults, duration_s, faults_per_hour FROM sessions").fetchall():
        assert per_hour == pytest.approx(faults * 3600.0 / seconds, rel=1e-12)


def test_every_sessions_column_has_a_unit_and_a_week(small_fleet, fleet_dataset):
    files = sorted((fleet_dataset / "sessions").rglob("session.parquet"))
    assert len(files) == len(plan(small_fleet))
    schema = pq.read_schema(files[0])
    unitless = {"schema_version", "patient_id"}
    for f in schema:
        if f.name not in unitless:
            assert f.metadata and b"unit" in f.metadata and f.metadata[b"description"], f.name
    assert schema.field("sparc").metadata[b"unit"] == b"1"
    assert schema.field("duration_s").metadata[b"unit"] == b"s"
    assert schema.field("workspace_area").metadata[b"unit"] == b"m^2"
    assert schema.field("faults_per_hour").metadata[b"unit"] == b"1/h"
    con = duckdb_connect(fleet_dataset)
    weeks = {}
    for patient, date, week in con.execute("SELECT patient_id, date, week FROM sessions ORDER BY date").fetchall():
        assert week == date - dt.timedelta(days=date.weekday()) and week.weekday() == 0
        weeks.setdefault(patient, []).append(week)
    # One session a week in the small fleet: the patient's weeks follow each other.
    for w in weeks.values():
        assert [(b - a).days for a, b in zip(w, w[1:])] == [7] * (len(w) - 1)


def test_the_sessions_table_agrees_with_a_scan_of_every_estimate(fleet_dataset):
    con = duckdb_connect(fleet_dataset)
    scan = {(r[0], r[1]): r for r in rows(con, "progress_scan")}
    table = {(r[0], r[1]): r for r in rows(con, "progress")}
    assert scan.keys() == table.keys()
    for k, s in scan.items():
        t = table[k]
        assert s[3] == pytest.approx(t[3], rel=1e-9) and s[4] == pytest.approx(t[4], rel=1e-9)
        assert s[5] == pytest.approx(t[6], rel=1e-9)


def test_the_duckdb_example_prints_the_three_answers(fleet_dataset, repo_root):
    for extra in ([], ["--scan"]):
        proc = subprocess.run([sys.executable, str(repo_root / "examples" / "python" / "clinic_duckdb.py"),
                               str(fleet_dataset), *extra], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        for title in ["Progress per patient and week", "more than 5 % untrusted", "faults per hour grow"]:
            assert title in proc.stdout
        assert "p003" in proc.stdout and "r02" in proc.stdout


def test_the_progress_plot_is_written(fleet_dataset, repo_root, tmp_path):
    out = tmp_path / "progress.png"
    proc = subprocess.run([sys.executable, str(repo_root / "examples" / "python" / "plot_progress.py"),
                           str(fleet_dataset), "--patient", "p002", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "3 sessions of p002" in proc.stdout
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

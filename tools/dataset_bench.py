#!/usr/bin/env python3
"""Measured figures of the dataset path (docs/performance.md, "Session datasets").

    python tools/dataset_bench.py --fleet-bin target/release/uhp-fleet [--work DIR] [--out FILE]

1. a synthetic fleet of 250,000 cycles (uhp-fleet: 2 robots, 5 patients, 4 weeks,
   one 12.5 s session a week each, no crash-cut session);
2. its export with 1 and with 2 worker processes (estimates/s, MB/s of MCAP read);
3. the dataset's size per hour of session, per table;
4. 1e6, 1e7 and 1e8 estimate rows made by replicating every partition 4, 40
   and 400 times under new robot names (hard links: the same Parquet files,
   new ``robot=`` partitions, so engines read 4x, 40x and 400x the rows; the
   parts stay 12,500 rows, so the large sizes have many small files);
5. DuckDB (2 threads) and Spark local[2] times of every query of uhp.clinic
   at 1e6, 1e7 and 1e8 rows (median of 3 runs, 1 run at 1e8).

Prints a Markdown table and writes it to --out.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run_fleet(bin_: str, out: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([bin_, "--out", str(out), "--config", str(REPO / "config" / "sim.toml"), "--robots", "2",
                    "--patients", "5", "--weeks", "4", "--sessions-per-week", "1", "--seconds", "12.5", "--no-cut",
                    "--jobs", "2"], check=True)
    return time.perf_counter() - t0


def replicate(base: Path, dst: Path, k: int) -> None:
    """``dst``: ``k`` copies (hard links) of every table partition of ``base``, robot ``R`` as ``R-cK``."""
    from uhp.dataset import TABLES

    for table in TABLES:
        for f in (base / table).rglob("*.parquet"):
            rel = f.relative_to(base / table)
            robot = rel.parts[0]
            for i in range(k):
                tgt = dst / table / f"{robot}-c{i}" / Path(*rel.parts[1:])
                tgt.parent.mkdir(parents=True, exist_ok=True)
                os.link(f, tgt)


def dir_bytes(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*.parquet"))


def timed(fn, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fleet-bin", default=str(REPO / "target" / "release" / "uhp-fleet"))
    ap.add_argument("--work", type=Path, default=REPO / "target" / "dataset-bench")
    ap.add_argument("--out", type=Path, default=REPO / "target" / "dataset-bench.md")
    ap.add_argument("--no-spark", action="store_true")
    a = ap.parse_args()
    from uhp.clinic import QUERIES, duckdb_connect, spark_views
    from uhp.dataset import TABLES, export

    if a.work.exists():
        shutil.rmtree(a.work)
    a.work.mkdir(parents=True)
    fleet = a.work / "fleet"
    gen_s = run_fleet(a.fleet_bin, fleet)
    mcap_bytes = sum(f.stat().st_size for f in fleet.rglob("*.mcap"))
    lines = [f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}.", ""]
    lines.append(f"Fleet: {mcap_bytes / 1e6:.0f} MB of MCAP generated in {gen_s:.0f} s (uhp-fleet --jobs 2).")
    lines += ["", "| export | wall (s) | estimates/s | MB/s of MCAP |", "|---|---|---|---|"]
    rows = 0
    for jobs in (1, 2):
        dst = a.work / f"ds-jobs{jobs}"
        t0 = time.perf_counter()
        rep = export(fleet, dst, jobs=jobs)
        s = time.perf_counter() - t0
        assert not rep.rejected, rep.lines()
        rows = rep.rows
        lines.append(f"| {jobs} process{'es' if jobs > 1 else ''} | {s:.1f} | {rows / s:,.0f} | {mcap_bytes / 1e6 / s:.1f} |")
    base = a.work / "ds-jobs1"
    hours = rows / 1000 / 3600
    lines += ["", f"Dataset of {rows:,} estimates ({hours:.2f} h of sessions at 1 kHz):", "",
              "| table | MB | MB per hour of session |", "|---|---|---|"]
    for t in TABLES:
        b = dir_bytes(base / t)
        lines.append(f"| {t} | {b / 1e6:.1f} | {b / 1e6 / hours:.1f} |")
    lines.append(f"| MCAP logs (for comparison) | {mcap_bytes / 1e6:.1f} | {mcap_bytes / 1e6 / hours:.1f} |")
    sizes = {}
    for k, name in ((4, "1e6"), (40, "1e7"), (400, "1e8")):
        d = a.work / f"ds-{name}"
        replicate(base, d, k)
        sizes[name] = d
    names = sorted(QUERIES)
    lines += ["", "Query times (s), DuckDB with 2 threads:", "",
              "| rows | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for size, d in sizes.items():
        con = duckdb_connect(d, threads=2)
        n = con.execute("SELECT count(*) FROM estimates").fetchone()[0]
        reps = 1 if size == "1e8" else 3
        ts = [timed(lambda q=QUERIES[q]: con.execute(q).fetchall(), reps) for q in names]
        lines.append(f"| {n:,} | " + " | ".join(f"{t:.2f}" for t in ts) + " |")
        print(lines[-1], flush=True)
    if not a.no_spark:
        from pyspark.sql import SparkSession

        spark = (SparkSession.builder.master("local[2]").appName("uhp-dataset-bench")
                 .config("spark.ui.enabled", "false").config("spark.sql.session.timeZone", "UTC")
                 .config("spark.sql.shuffle.partitions", "4").config("spark.driver.memory", "4g").getOrCreate())
        lines += ["", "Query times (s), Spark local[2] (after one warm-up query per size):", "",
                  "| rows | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        for size, d in sizes.items():
            spark_views(spark, d)
            n = spark.sql("SELECT count(*) FROM estimates").collect()[0][0]
            reps = 1 if size == "1e8" else 3
            ts = [timed(lambda q=QUERIES[q]: spark.sql(q).collect(), reps) for q in names]
            lines.append(f"| {n:,} | " + " | ".join(f"{t:.2f}" for t in ts) + " |")
            print(lines[-1], flush=True)
        spark.stop()
    text = "\n".join(lines) + "\n"
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A clinic's questions about an exported dataset, in plain SQL that DuckDB
and Spark SQL both run unchanged (docs/dataset.md).

The queries read the views ``estimates``, ``estimates_decimated``,
``diagnostics`` and ``sessions``; :func:`duckdb_connect` and
:func:`spark_views` make them from a dataset directory. Each question comes
twice: from the ``sessions`` table (one row per session, instant at any
size) and from the raw tables (a scan of every estimate, what the session
table's numbers are checked against and what the benchmark times).
"""
from __future__ import annotations

import os
from typing import Any, Dict

from .dataset import FAULT_COUNTERS, TABLES
from .sessions import FAULTS_PER_HOUR_SQL, SESSION_SECONDS_SQL

_FAULTS = " + ".join(f"max({c})" for c in FAULT_COUNTERS)

QUERIES: Dict[str, str] = {
    # Per patient and week: range of motion and peak force, with the change
    # from the patient's previous week.
    "progress": """
WITH weekly AS (
  SELECT patient_id, week, count(*) AS sessions,
         avg(rom_alpha) AS rom_alpha, avg(rom_beta) AS rom_beta, avg(workspace_area) AS workspace_area,
         max(force_peak) AS force_peak, avg(sparc) AS sparc
  FROM sessions WHERE trusted_cycles > 0
  GROUP BY patient_id, week)
SELECT patient_id, week, sessions, rom_alpha, rom_beta, workspace_area, force_peak, sparc,
       rom_alpha - lag(rom_alpha) OVER (PARTITION BY patient_id ORDER BY week) AS rom_alpha_change,
       force_peak - lag(force_peak) OVER (PARTITION BY patient_id ORDER BY week) AS force_peak_change
FROM weekly ORDER BY patient_id, week""",
    "progress_scan": """
WITH per_session AS (
  SELECT robot, session, min(patient_id) AS patient_id, CAST(date_trunc('week', min(date)) AS DATE) AS week,
         max(q_0) - min(q_0) AS rom_alpha, max(q_1) - min(q_1) AS rom_beta,
         max(sqrt(f_cn_0 * f_cn_0 + f_cn_1 * f_cn_1 + f_cn_2 * f_cn_2)) AS force_peak
  FROM estimates
  WHERE trusted AND NOT isnan(q_0) AND NOT isnan(q_1) AND NOT isnan(f_cn_0)
  GROUP BY robot, session)
SELECT patient_id, week, count(*) AS sessions, avg(rom_alpha) AS rom_alpha, avg(rom_beta) AS rom_beta,
       max(force_peak) AS force_peak
FROM per_session GROUP BY patient_id, week ORDER BY patient_id, week""",
    # Sessions in which more than 5 % of the cycles were untrusted.
    "untrusted": """
SELECT robot, session, patient_id, date, untrusted_share, cycles
FROM sessions WHERE untrusted_share > 0.05
ORDER BY untrusted_share DESC, robot, session""",
    "untrusted_scan": """
SELECT robot, session, min(patient_id) AS patient_id, min(date) AS date,
       avg(CASE WHEN trusted THEN 0.0E0 ELSE 1.0E0 END) AS untrusted_share, count(*) AS cycles
FROM estimates GROUP BY robot, session
HAVING avg(CASE WHEN trusted THEN 0.0E0 ELSE 1.0E0 END) > 0.05
ORDER BY untrusted_share DESC, robot, session""",
    # Robots whose faults per hour of session grew from their first week to their last
    # (the faults over the time of the week's sessions, one definition in both).
    "faults": f"""
WITH per_session AS (SELECT robot, week, faults, duration_s AS seconds FROM sessions),
weekly AS (
  SELECT robot, week, {FAULTS_PER_HOUR_SQL} AS faults_per_hour
  FROM per_session GROUP BY robot, week)
SELECT robot, count(*) AS weeks, min_by(faults_per_hour, week) AS first_week_rate,
       max_by(faults_per_hour, week) AS last_week_rate
FROM weekly GROUP BY robot
HAVING count(*) >= 2 AND max_by(faults_per_hour, week) > min_by(faults_per_hour, week)
ORDER BY robot""",
    "faults_scan": f"""
WITH diag AS (
  SELECT robot, session, CAST(date_trunc('week', min(date)) AS DATE) AS week, {_FAULTS} AS faults
  FROM diagnostics GROUP BY robot, session),
times AS (SELECT robot, session, {SESSION_SECONDS_SQL} AS seconds FROM estimates GROUP BY robot, session),
per_session AS (
  SELECT diag.robot, diag.week, diag.faults, times.seconds
  FROM diag JOIN times ON diag.robot = times.robot AND diag.session = times.session),
weekly AS (
  SELECT robot, week, {FAULTS_PER_HOUR_SQL} AS faults_per_hour
  FROM per_session GROUP BY robot, week)
SELECT robot, count(*) AS weeks, min_by(faults_per_hour, week) AS first_week_rate,
       max_by(faults_per_hour, week) AS last_week_rate
FROM weekly GROUP BY robot
HAVING count(*) >= 2 AND max_by(faults_per_hour, week) > min_by(faults_per_hour, week)
ORDER BY robot""",
}


def _table_dirs(dataset: "os.PathLike[str] | str") -> Dict[str, str]:
    root = os.fspath(dataset)
    return {t: os.path.join(root, t) for t in TABLES if os.path.isdir(os.path.join(root, t))}


def duckdb_connect(dataset: "os.PathLike[str] | str", threads: int | None = None) -> Any:
    """An in-memory DuckDB connection with one view per table of the dataset."""
    import duckdb

    con = duckdb.connect()
    if threads:
        con.execute(f"SET threads = {int(threads)}")
    for table, path in _table_dirs(dataset).items():
        glob = os.path.join(path, "**", "*.parquet").replace("'", "''")
        con.execute(f"CREATE VIEW {table} AS SELECT * FROM read_parquet('{glob}', hive_partitioning = true)")
    return con


def spark_views(spark: Any, dataset: "os.PathLike[str] | str") -> None:
    """The same views in a SparkSession (hive partitions discovered by Spark)."""
    for table, path in _table_dirs(dataset).items():
        spark.read.parquet(path).createOrReplaceTempView(table)


__all__ = ["QUERIES", "duckdb_connect", "spark_views"]

#!/usr/bin/env python3
"""A clinic's questions over a whole exported dataset, with DuckDB and plain SQL.

    uhp export logs/ dataset/                      # MCAP logs -> Parquet (docs/dataset.md)
    python examples/python/clinic_duckdb.py dataset/ [--scan]

Prints, per patient and week, the range of motion and peak force with the
change from the previous week; the sessions whose untrusted share exceeds
5 %; the robots whose faults per hour grew. ``--scan`` answers from every
estimate instead of the sessions table. Needs uhp, duckdb and pyarrow.
"""
from __future__ import annotations

import argparse

from uhp.clinic import QUERIES, duckdb_connect


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--scan", action="store_true", help="from the estimates, not the sessions table")
    a = ap.parse_args()
    con = duckdb_connect(a.dataset)
    suffix = "_scan" if a.scan else ""
    for title, name in [("Progress per patient and week", "progress"),
                        ("Sessions with more than 5 % untrusted cycles", "untrusted"),
                        ("Robots whose faults per hour grow", "faults")]:
        print(f"## {title}")
        print(con.sql(QUERIES[name + suffix]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

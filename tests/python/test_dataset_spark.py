"""The same dataset and the same SQL in Apache Spark (local mode): what a
clinic network moving the dataset to a cluster gets, without a conversion.
Needs pyspark (tests/python/requirements-dataset.txt) and a Java 17 runtime."""
from __future__ import annotations

import datetime as dt
import math

import pytest
from pyspark.sql import SparkSession

from uhp.clinic import QUERIES, duckdb_connect, spark_views


@pytest.fixture(scope="module")
def spark(fleet_dataset):
    s = (SparkSession.builder.master("local[2]").appName("uhp-dataset-test")
         .config("spark.ui.enabled", "false")
         .config("spark.sql.shuffle.partitions", "4")
         .config("spark.sql.session.timeZone", "UTC")
         .config("spark.driver.memory", "1g")
         .getOrCreate())
    spark_views(s, fleet_dataset)
    yield s
    s.stop()


def norm(v):
    if isinstance(v, float):
        return None if math.isnan(v) else round(v, 9)
    if isinstance(v, dt.datetime):
        return v.date()
    return v


@pytest.mark.parametrize("name", sorted(QUERIES))
def test_spark_answers_like_duckdb(spark, fleet_dataset, name):
    got = [tuple(norm(v) for v in r) for r in spark.sql(QUERIES[name]).collect()]
    want = [tuple(norm(v) for v in r) for r in duckdb_connect(fleet_dataset).execute(QUERIES[name]).fetchall()]
    assert len(got) == len(want) > 0
    for g, w in zip(got, want):
        assert len(g) == len(w)
        for a, b in zip(g, w):
            if isinstance(a, float) and isinstance(b, float):
                assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
            else:
                assert a == b, (name, g, w)


def test_spark_sees_the_hive_partitions(spark, fleet_dataset):
    cols = set(spark.table("estimates").columns)
    assert {"robot", "date", "session", "schema_version", "trusted"} <= cols
    n = spark.sql("SELECT count(*) FROM estimates").collect()[0][0]
    assert n == duckdb_connect(fleet_dataset).execute("SELECT count(*) FROM estimates").fetchone()[0]

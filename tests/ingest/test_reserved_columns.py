"""A log's extra columns named like evpipe's own are kept under another name, and the file says so."""

from __future__ import annotations

import polars as pl

from pipeline import run
from pipeline.ingest import native
from pipeline.store.query import run_query
from tests.factory import make_trip, to_csv_frame


def test_extra_columns_named_like_derived_ones_are_kept_as_logged(tmp_path):
    """A trial's log carried its own grade_pct (99), distance_m and month ("1999-01"): the derived
    grade and distance replaced them without a word, and `month` was written beside the samples'
    Hive partition month=2026-01."""
    src = tmp_path / "logs"
    src.mkdir()
    trip = make_trip(300).with_columns(grade_pct=pl.lit(99.0), distance_m=pl.lit(5.0), month=pl.lit("1999-01"))
    to_csv_frame(trip).write_csv(src / "t.csv")
    frame, rejects = native.read_file(src / "t.csv")
    assert {"grade_pct_logged", "distance_m_logged", "month_logged"} <= set(frame.columns)
    assert not {"grade_pct", "distance_m", "month"} & set(frame.columns)
    assert rejects.notes == ["extra_column_renamed: grade_pct, distance_m, month are evpipe's own (derived or partition) column names; the file's kept as grade_pct_logged, distance_m_logged, month_logged"]
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db)
    assert run_query(db, "select max(abs(grade_pct)) < 20 as derived_grade from samples").item()
    assert "extra_column_renamed" in run_query(db, "select message from ingested_files").item()

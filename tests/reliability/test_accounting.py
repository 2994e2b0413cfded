"""Accounting: for every ingestion run and every file it read, rows in = stored + already stored + rejected.

The row counts are re-derived from the files' bytes (lines after the
header; Parquet rows as written), not taken from the reader.
"""

from __future__ import annotations

import time

import polars as pl

from pipeline import run
from pipeline.store.query import run_checks
from tests.factory import make_trip, to_csv_frame
from tests.reliability.helpers import csv_bytes, q, write_log


def _mixed_batch(root):
    root.mkdir()
    rows = {}
    good = pl.concat([make_trip(200, vehicle_id="v1", trip_id="a"), make_trip(150, vehicle_id="v1", trip_id="b", seed=1)])
    rows["good.csv"] = write_log(root / "good.csv", csv_bytes(good))
    rows["good.parquet"] = write_log(root / "good.parquet", make_trip(180, vehicle_id="v2", trip_id="c", seed=2))
    # bad rows, duplicated rows and a trip too short to keep, in one file
    text = to_csv_frame(pl.concat([make_trip(120, vehicle_id="v3", trip_id="d", seed=3), make_trip(5, vehicle_id="v3", trip_id="short", seed=4)]))
    text = text.with_columns(
        speed_kmh=pl.when(pl.int_range(pl.len()) % 17 == 0).then(pl.lit("ERR")).otherwise(pl.col("speed_kmh").cast(pl.String)),
        timestamp=pl.when(pl.int_range(pl.len()) == 40).then(pl.lit("0000-01-01T00:00:00Z")).otherwise(pl.col("timestamp")),
    )
    text = pl.concat([text, text.slice(10, 15)])
    rows["messy.csv.gz"] = write_log(root / "messy.csv.gz", text.write_csv().encode())
    rows["broken.csv"] = write_log(root / "broken.csv", b"\x00\xff garbage,no,header\n1,2\n3,4\n")
    return rows


def _check_every_run(db, expected_by_run):
    assert all(n == 0 for n in run_checks(db).values()), run_checks(db)
    files = q(db, "select run_id, regexp_extract(source_file, '[^/]+$'), status, rows_in, rows_stored, rows_unchanged, rows_rejected from ingested_files")
    for run_id, name, status, rows_in, stored, unchanged, rejected in files:
        assert rows_in == stored + unchanged + rejected, (run_id, name)
        assert rows_in == expected_by_run[run_id][name], (run_id, name, "rows counted by the reader differ from the file")
        if status == "quarantined":
            assert rejected == rows_in and stored == 0
        n_quarantined = q(db, "select coalesce(sum(n_rows), 0) from quarantine where run_id = ? and source_file like ?", [run_id, f"%/{name}"])[0][0]
        n_dropped = q(
            db,
            """select coalesce(sum(e.n_samples), 0) from cleaning_events e
               where e.run_id = ? and e.source_file like ? and e.action = 'dropped'
                 and not exists (select 1 from quarantine x where x.run_id = e.run_id and x.source_file = e.source_file
                                 and x.vehicle_id = e.vehicle_id and x.trip_id = e.trip_id)""",
            [run_id, f"%/{name}"],
        )[0][0]
        assert rejected == n_quarantined + n_dropped, (run_id, name, "every rejected row has a quarantine record or a cleaning event")
    for run_id, rows_in, stored, unchanged, rejected in q(db, "select run_id, rows_in, rows_stored, rows_unchanged, rows_rejected from ingestion_runs"):
        assert rows_in == stored + unchanged + rejected
        per_file = q(db, "select sum(rows_in), sum(rows_stored), sum(rows_unchanged), sum(rows_rejected) from ingested_files where run_id = ?", [run_id])[0]
        assert (rows_in, stored, unchanged, rejected) == tuple(per_file), f"run {run_id}: totals are not the sum of its files"


def test_rows_balance_per_file_and_per_run_across_reruns(tmp_path):
    src = tmp_path / "logs"
    expected = {1: _mixed_batch(src)}
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db, progress=False)
    assert s.files_quarantined == 1 and s.trips_rejected == 1
    assert s.rows_rejected > 0 and s.rows_in == s.rows_stored + s.rows_rejected

    # run 2: one trip changed, one re-exported unchanged in a new file, one file new
    time.sleep(0.01)
    changed = pl.read_parquet(src / "good.parquet").with_columns(pl.col("speed_kmh") + 1.0)
    expected[2] = {
        "good.parquet": write_log(src / "good.parquet", changed),
        "copy.csv": write_log(src / "copy.csv", csv_bytes(make_trip(200, vehicle_id="v1", trip_id="a"))),
        "new.csv": write_log(src / "new.csv", csv_bytes(make_trip(90, vehicle_id="v4", trip_id="e", seed=5))),
        "broken.csv": expected[1]["broken.csv"],  # unchanged files are skipped, not re-read ...
    }
    s2 = run.ingest(src, db, progress=False)
    assert (s2.trips_replaced, s2.trips_unchanged, s2.trips_new) == (1, 1, 1)
    assert s2.rows_unchanged == 200
    _check_every_run(db, expected)
    assert q(db, "select count(*) from ingested_files where run_id = 2") == [(3,)]  # ... so run 2 read three files


def test_trip_with_no_readable_row_counts_as_rejected(tmp_path):
    """A trip whose every row the reader refuses (all speeds text) never reaches the trip stages:
    it is in quarantine under its key, and counted as a rejected trip, on the file and the run,
    so the run exits 3 (partial) rather than 0."""
    src = tmp_path / "logs"
    src.mkdir()
    good = to_csv_frame(make_trip(150, vehicle_id="v1", trip_id="ok"))
    good = good.with_columns(pl.all().cast(pl.String))
    bad = to_csv_frame(make_trip(120, vehicle_id="v1", trip_id="all_text", seed=5)).with_columns(pl.all().cast(pl.String)).with_columns(speed_kmh=pl.lit("fast"))
    write_log(src / "mixed.csv", pl.concat([good, bad]).write_csv().encode())
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db, progress=False)
    assert s.trips_new == 1 and s.trips_rejected == 1
    assert s.exit_code == run.EXIT_PARTIAL
    assert q(db, "select trips_rejected from ingested_files") == [(1,)]
    assert q(db, "select trips_rejected from ingestion_runs") == [(1,)]
    assert q(db, "select vehicle_id, trip_id, rule from quarantine") == [("v1", "all_text", "bad_row")]

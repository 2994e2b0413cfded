"""`evpipe ingest` end to end: a real DuckDB file, real Parquet, real processes."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import duckdb
import numpy as np
import polars as pl
import pytest

from pipeline import run
from pipeline.store.db import DatabaseLocked, writer_lock
from pipeline.store.query import run_checks, run_query
from tests.factory import make_trip, to_csv_frame

EVPIPE = [sys.executable, "-m", "pipeline.cli"]


def write_fleet(root: Path, n_files: int = 4, trips_per_file: int = 2) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for f in range(n_files):
        trips = [make_trip(300, vehicle_id=f"v{f % 2}", trip_id=f"t{f}_{k}", seed=10 * f + k) for k in range(trips_per_file)]
        frame = pl.concat(trips)
        if f % 2:
            frame.write_parquet(root / f"log_{f}.parquet")
        else:
            to_csv_frame(frame).write_csv(root / f"log_{f}.csv")
    pl.DataFrame({"vehicle_id": ["v0", "v1"], "model": ["hatch", "van"], "curb_mass_kg": [1400.0, None]}).write_csv(root / "vehicles.csv")
    return root


def q(db: Path, sql: str) -> list[tuple]:
    return run_query(db, sql).rows()


def test_ingest_stores_trips_samples_and_accounting(tmp_path):
    src = write_fleet(tmp_path / "logs")
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db)
    assert (s.files_ingested, s.trips_new, s.rows_stored) == (4, 8, 2400)
    assert q(db, "select count(*), count(distinct vehicle_id) from trips") == [(8, 2)]
    assert q(db, "select count(*) from samples") == [(2400,)]
    assert q(db, "select model, curb_mass_kg from vehicles where vehicle_id = 'v0'") == [("hatch", 1400.0)]
    assert all(n == 0 for n in run_checks(db).values())
    (rows_in, stored, rejected) = q(db, "select rows_in, rows_stored, rows_rejected from ingestion_runs")[0]
    assert rows_in == stored + rejected == 2400


def test_rerun_adds_nothing_and_changed_trip_replaces(tmp_path):
    src = write_fleet(tmp_path / "logs")
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db)
    again = run.ingest(src, db)
    assert (again.files_unchanged, again.trips_new, again.rows_stored) == (4, 0, 0)
    assert q(db, "select count(*) from trips") == [(8,)]

    # the same trip, re-exported in another file and format: recognised by its content hash
    pl.read_parquet(src / "log_1.parquet").filter(pl.col("trip_id") == "t1_0").write_parquet(src / "copy.parquet")
    s = run.ingest(src, db)
    assert (s.trips_unchanged, s.trips_new, s.trips_replaced) == (1, 0, 0)

    # one trip's content changes: it replaces the old one, nothing is duplicated
    frame = pl.read_csv(src / "log_0.csv")
    frame = frame.with_columns(pl.when(pl.col("trip_id") == "t0_1").then(pl.col("speed_kmh") + 3).otherwise(pl.col("speed_kmh")).alias("speed_kmh"))
    time.sleep(0.01)
    frame.write_csv(src / "log_0.csv")
    s = run.ingest(src, db)
    assert (s.trips_replaced, s.trips_unchanged, s.trips_new) == (1, 1, 0)
    assert q(db, "select count(*) from trips") == [(8,)]
    assert q(db, "select count(*) from samples") == [(2400,)]
    assert q(db, "select count(distinct content_hash) from samples where trip_id = 't0_1'") == [(1,)]
    assert q(db, "select count(*) from trips where trip_id = 't0_1' and run_id = 4") == [(1,)]


def test_bad_file_is_quarantined_and_batch_goes_on(tmp_path):
    src = write_fleet(tmp_path / "logs", n_files=2)
    (src / "garbage.csv").write_bytes(b"\x00\xff\xfe not,a,log\n1,2\n")
    make_trip(300, trip_id="nocols").drop("speed_kmh").write_parquet(src / "missing.parquet")
    (src / "empty.csv").write_text("")
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db)
    assert s.files_quarantined == 3 and s.files_ingested == 2 and s.exit_code == run.EXIT_PARTIAL
    rows = dict(q(db, "select regexp_extract(source_file, '[^/]+$'), rule from quarantine"))
    assert rows["missing.parquet"] == "missing_required_columns"
    assert rows["garbage.csv"] == "missing_required_columns"
    assert rows["empty.csv"] in ("file_unreadable", "empty_file")
    assert q(db, "select count(*) from trips") == [(4,)]
    reason, trip = q(db, "select reason, trip_id from quarantine where source_file like '%missing.parquet'")[0]
    assert "speed_kmh" in reason
    assert trip == "nocols"  # the file names its trip, so the quarantine does too
    # a file split by ';' says so
    (src / "semi.csv").write_text(to_csv_frame(make_trip(30, trip_id="semi")).write_csv(separator=";"))
    run.ingest(src, db)
    reason = q(db, "select reason from quarantine where source_file like '%semi.csv'")[0][0]
    assert "split by ';'" in reason


def test_file_of_which_no_row_can_be_kept_is_quarantined(tmp_path):
    """Every row without a vehicle id: nothing stored, so the file is quarantined and the run
    exits 3 (it used to count as ingested with exit 0: a scheduler never heard of it)."""
    src = write_fleet(tmp_path / "logs", n_files=1)
    to_csv_frame(make_trip(300, trip_id="nokey")).with_columns(vehicle_id=pl.lit(None, pl.String)).write_csv(src / "nokey.csv")
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db)
    assert (s.files_ingested, s.files_quarantined, s.exit_code) == (1, 1, run.EXIT_PARTIAL)
    assert (s.rows_in, s.rows_stored, s.rows_rejected) == (900, 600, 300)
    reasons = [r[0] for r in q(db, "select reason from quarantine where source_file like '%nokey.csv'")]
    assert any("without vehicle_id or trip_id" in r for r in reasons), reasons
    status, message = q(db, "select f.status, f.message from ingested_files f where source_file like '%nokey.csv'")[0]
    assert status == "quarantined" and message.startswith("no_usable_rows") and "bad_row" in message
    assert all(n == 0 for n in run_checks(db).values())


def test_cli_usage_errors_exit_2_and_missing_databases_1(tmp_path):
    src = write_fleet(tmp_path / "logs", n_files=1)
    r = subprocess.run([*EVPIPE, "ingest", str(src), "--db", str(tmp_path / "x.duckdb"), "--source", "foo"], capture_output=True, text=True)
    assert r.returncode == 2 and "not a known input format" in r.stderr and "bmw-i3-tum" in r.stderr
    r = subprocess.run([*EVPIPE, "checks", "--db", str(tmp_path / "none.duckdb")], capture_output=True, text=True)
    assert r.returncode == 1 and "no such database" in r.stderr and "Traceback" not in r.stderr
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db)
    r = subprocess.run([*EVPIPE, "diagnose", "--db", str(db), "--json", str(tmp_path / "no" / "such" / "r.json")], capture_output=True, text=True)
    assert r.returncode == 2 and "does not exist" in r.stderr and "Traceback" not in r.stderr


def test_bad_rows_are_counted_not_lost(tmp_path):
    src = tmp_path / "logs"
    src.mkdir()
    frame = to_csv_frame(make_trip(300)).with_columns(pl.col("speed_kmh").cast(pl.String))
    frame = frame.with_columns(
        speed_kmh=pl.when(pl.int_range(pl.len()) == 10).then(pl.lit("ERR")).otherwise(pl.col("speed_kmh")),
        timestamp=pl.when(pl.int_range(pl.len()) == 20).then(pl.lit("yesterday")).otherwise(pl.col("timestamp")),
        soc_pct=pl.when(pl.int_range(pl.len()) == 30).then(None).otherwise(pl.col("soc_pct")),
    )
    frame.write_csv(src / "a.csv")
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db)
    assert (s.rows_in, s.rows_stored, s.rows_rejected) == (300, 298, 2)
    events = dict(q(db, "select rule, sum(n_samples) from cleaning_events where action = 'dropped' group by rule"))
    assert events == {"bad_row": 2}
    details = [r[0] for r in q(db, "select detail from cleaning_events where rule = 'bad_row'")]
    assert any("speed_kmh" in d for d in details) and any("timestamp" in d for d in details)


def test_second_writer_exits_with_lock_message(tmp_path):
    src = write_fleet(tmp_path / "logs", n_files=1)
    db = tmp_path / "fleet.duckdb"
    with writer_lock(db):
        with pytest.raises(DatabaseLocked, match="another evpipe writer"):
            run.ingest(src, db)
        res = subprocess.run([*EVPIPE, "ingest", str(src), "--db", str(db)], capture_output=True, text=True, timeout=120)
        assert res.returncode == run.EXIT_LOCKED
        assert "another evpipe writer holds the lock" in res.stderr and str(os.getpid()) in res.stderr
    assert not db.exists()  # nothing was written while locked
    assert run.ingest(src, db).trips_new == 2


def test_database_held_open_read_write_by_another_program_is_a_lock_not_a_crash(tmp_path):
    """A user's ``duckdb.connect(path)`` (read-write by default) in another process locks every other
    process out of the file. ingest, fit and diagnose exit 75 (try again later) with one line naming
    that process; they used to end in a DuckDB IOException traceback, exit 1."""
    src = write_fleet(tmp_path / "logs", n_files=1)
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db)
    holder = subprocess.Popen(
        [sys.executable, "-c", f"import duckdb, sys; c = duckdb.connect({str(db)!r}); print('open', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "open"
        for cmd in (["ingest", str(src), "--db", str(db), "--no-progress"], ["fit", "--db", str(db)], ["diagnose", "--db", str(db)], ["checks", "--db", str(db)]):
            res = subprocess.run([*EVPIPE, *cmd], capture_output=True, text=True, timeout=120)
            assert res.returncode == run.EXIT_LOCKED, (cmd, res.stderr)
            assert "Traceback" not in res.stderr
            assert f"pid {holder.pid}" in res.stderr and "open for writing" in res.stderr, res.stderr
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    assert run.ingest(src, db).files_unchanged == 1  # once it is closed, the next run goes through


def test_killed_run_leaves_a_published_state_and_rerun_completes(tmp_path):
    """SIGKILL during a run of one-file batches: the database is always a whole published batch."""
    src = write_fleet(tmp_path / "logs", n_files=8, trips_per_file=2)
    reference = tmp_path / "ref.duckdb"
    run.ingest(src, reference)
    want = q(reference, "select vehicle_id, trip_id, content_hash from trips order by all")

    db = tmp_path / "fleet.duckdb"
    proc = subprocess.Popen([*EVPIPE, "ingest", str(src), "--db", str(db), "--batch-files", "1", "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not db.exists():
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    if db.exists():
        n = q(db, "select count(*) from trips")[0][0]
        assert n % 2 == 0  # whole files only: each batch holds one file of two trips
        assert all(v == 0 for v in run_checks(db).values())
        duckdb.connect(str(db), read_only=True).close()  # opens: not corrupt
    run.ingest(src, db)
    assert q(db, "select vehicle_id, trip_id, content_hash from trips order by all") == want
    assert q(db, "select count(*) from samples") == q(reference, "select count(*) from samples")
    leftovers = [p.name for p in db.parent.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []


def test_cli_sql_formats(tmp_path):
    src = write_fleet(tmp_path / "logs", n_files=1)
    db = tmp_path / "fleet.duckdb"
    assert subprocess.run([*EVPIPE, "ingest", str(src), "--db", str(db)], capture_output=True).returncode == 0
    out = subprocess.run([*EVPIPE, "sql", "--db", str(db), "--format", "csv", "select trip_id from trips order by 1"], capture_output=True, text=True)
    assert out.stdout.splitlines() == ["trip_id", "t0_0", "t0_1"]
    out = subprocess.run([*EVPIPE, "sql", "--db", str(db), "--format", "json", "select count(*) as n from samples"], capture_output=True, text=True)
    assert '"n": 600' in out.stdout
    out = subprocess.run([*EVPIPE, "sql", "--db", str(db), "create table x (a int)"], capture_output=True, text=True)
    assert out.returncode == 1 and "read-only" in out.stderr
    # a cut result says so; one that just fits does not; 0 is no limit
    out = subprocess.run([*EVPIPE, "sql", "--db", str(db), "--format", "csv", "--max-rows", "100", "select * from samples"], capture_output=True, text=True)
    assert len(out.stdout.splitlines()) == 101 and "cut at 100 rows" in out.stderr
    out = subprocess.run([*EVPIPE, "sql", "--db", str(db), "--format", "csv", "--max-rows", "600", "select * from samples"], capture_output=True, text=True)
    assert len(out.stdout.splitlines()) == 601 and out.stderr == ""
    out = subprocess.run([*EVPIPE, "sql", "--db", str(db), "--format", "csv", "--max-rows", "0", "select * from range(20000)"], capture_output=True, text=True)
    assert len(out.stdout.splitlines()) == 20001 and out.stderr == ""
    # lists and structs, which CSV cannot hold, are written as JSON text (it used to crash)
    out = subprocess.run([*EVPIPE, "sql", "--db", str(db), "--format", "csv", "select [1, 2] as x, 3 as y"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.splitlines() == ["x,y", '"[1, 2]",3']


def test_moved_database_still_finds_its_samples(tmp_path):
    src = write_fleet(tmp_path / "logs", n_files=1)
    db = tmp_path / "a" / "fleet.duckdb"
    run.ingest(src, db)
    moved = tmp_path / "b"
    shutil.move(str(db.parent), str(moved))
    assert q(moved / "fleet.duckdb", "select count(*) from samples") == [(600,)]


def test_watch_picks_up_new_files_between_rounds(tmp_path):
    src = write_fleet(tmp_path / "logs", n_files=1)
    db = tmp_path / "fleet.duckdb"
    reports = []

    def report(text):
        reports.append(text)
        if len(reports) == 1:  # a logger drops a new file while the watcher sleeps
            to_csv_frame(make_trip(300, vehicle_id="v9", trip_id="late")).write_csv(src / "late.csv")

    assert run.watch(src, db, every_s=0.1, max_runs=2, report=report) == run.EXIT_OK
    assert "2 new" in reports[0] and "1 new" in reports[1]
    assert q(db, "select count(*) from ingestion_runs") == [(2,)]
    assert q(db, "select count(*) from trips where trip_id = 'late'") == [(1,)]
    # the exit status is the last round's: a file quarantined there makes it 3, as a single run
    (src / "broken.csv").write_text("not,a,log\n1,2,3\n")
    assert run.watch(src, db, every_s=0.1, max_runs=1, report=reports.append) == run.EXIT_PARTIAL
    with writer_lock(db):
        assert run.watch(src, db, every_s=0.1, max_runs=1, report=reports.append) == run.EXIT_LOCKED
    r = subprocess.run([*EVPIPE, "ingest", str(tmp_path / "missing"), "--db", str(db), "--watch", "--max-runs", "1"], capture_output=True, text=True)
    assert r.returncode == 1 and "Traceback" not in r.stderr


def test_watch_stops_cleanly_on_sigterm(tmp_path):
    """A service manager stops the watcher with SIGTERM: it ends as Ctrl-C does (one line, exit
    143, the last published batch intact), not with the shell's bare "Terminated"."""
    src = write_fleet(tmp_path / "logs", n_files=2)
    db = tmp_path / "fleet.duckdb"
    proc = subprocess.Popen([*EVPIPE, "ingest", str(src), "--db", str(db), "--watch", "--every", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (db.exists() and q(db, "select count(*) from ingestion_runs where status <> 'running'")[0][0]):
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "stopped (SIGTERM)" in err and "Traceback" not in err
    assert q(db, "select count(*) from trips") == [(4,)]
    assert all(v == 0 for v in run_checks(db).values())


def test_duration_parser():
    from pipeline.cli import parse_duration_s

    assert [parse_duration_s(x) for x in ("15m", "90s", "2h", "30")] == [900, 90, 7200, 30]
    with pytest.raises(Exception, match="not a duration"):
        parse_duration_s("soon")


def test_table_output_wider_than_the_terminal_is_shown_as_records():
    from pipeline.store.query import format_result

    narrow = pl.DataFrame({"a": [1, 2], "b": ["x", "y"]})
    assert format_result(narrow, "table", width=80).splitlines()[0] == "| a | b |"
    wide = pl.DataFrame({f"column_{i}": [i, None] for i in range(12)})
    text = format_result(wide, "table", width=80)
    lines = text.splitlines()
    assert lines[0].startswith("-[ record 1 ]") and lines[1] == "column_0  | 0" and "column_11 | null" in lines
    assert lines[-1] == "(2 rows)" and max(map(len, lines)) <= 80


def test_csv_and_json_output_take_intervals_blobs_and_non_finite_numbers(tmp_path):
    """`evpipe sql --format csv` stopped on an INTERVAL or BLOB column ("csv writer does not
    support object dtype", "duration cannot be written to CSV"), and `--format json` wrote bare
    NaN and Infinity, which no JSON parser reads."""
    import json

    from pipeline.store.query import format_result, run_query

    db = tmp_path / "empty.duckdb"
    duckdb.connect(str(db)).close()
    frame = run_query(db, "select interval 90 minute as i, timestamp '2026-01-02' - timestamp '2026-01-01' as d, 'ab'::blob as b, "
                          "[1.0, 'nan'::double] as l, 1.0 / 0 as x, 'nan'::double as n")
    csv = format_result(frame, "csv").splitlines()
    assert csv == ["i,d,b,l,x,n", '1:30:00,"1 day, 0:00:00",6162,"[1.0, null]",inf,NaN']
    assert json.loads(format_result(frame, "json")) == [{"i": "1:30:00", "d": "1 day, 0:00:00", "b": "6162", "l": [1.0, None], "x": None, "n": None}]


def test_one_trip_in_two_files_of_a_run_is_reported(tmp_path):
    """The contract keeps a trip in one file; two files with different content for it leave
    the later file's version, and the run says so (it used to pass as '1 new, 1 replaced')."""
    src = tmp_path / "logs"
    src.mkdir()
    a = make_trip(300, vehicle_id="v0", trip_id="t0", seed=1)
    a.write_parquet(src / "a.parquet")
    a.with_columns(pl.col("speed_kmh") + 2.0).write_parquet(src / "b.parquet")
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db)
    assert (s.trips_new, s.trips_replaced) == (1, 1)
    msgs = dict(q(db, "select regexp_extract(source_file, '[^/]+$'), message from ingested_files"))
    assert "trip_in_two_files: v0/t0 also in" in msgs["b.parquet"] and "a.parquet" in msgs["b.parquet"]
    assert q(db, "select regexp_extract(source_file, '[^/]+$') from trips") == [("b.parquet",)]
    # a trial's trip split in two files lost one file's rows under "12181 rows read: 12181 stored",
    # status ok, exit 0: the run is partial, and the summary says how many samples were replaced
    assert (s.trips_in_two_files, s.rows_superseded, s.exit_code) == (1, 300, run.EXIT_PARTIAL)
    assert q(db, "select status from ingestion_runs") == [("partial",)]
    assert "300 samples stored from the earlier one replaced" in run.format_summary(s, db)


def test_a_trip_logged_below_1_hz_is_stored_and_named_in_the_summary(tmp_path):
    """One 0.5 Hz trip beside a 1 Hz one: both stored; the summary names the slow one and its
    rate, and cleaning_events holds its sample_rate_outside_contract flag."""
    root = tmp_path / "logs"
    root.mkdir()
    make_trip(300, 0.5, vehicle_id="v1", trip_id="slow").write_parquet(root / "slow.parquet")
    make_trip(300, 1.0, vehicle_id="v1", trip_id="normal").write_parquet(root / "normal.parquet")
    db = tmp_path / "f.duckdb"
    summary = run.ingest(root, db, progress=False)
    assert summary.trips_new == 2
    text = run.format_summary(summary, db)
    assert "1 trip logged outside the contract's 1-10 Hz (0.50 Hz: v1/slow)" in text, text
    assert q(db, "select vehicle_id, trip_id from cleaning_events where rule = 'sample_rate_outside_contract'") == [("v1", "slow")]


def test_a_speed_signal_off_against_gps_is_rescaled_and_said(tmp_path):
    """A wheel-speed signal 3 % high (a tyre smaller than the logger assumes) is put back on GPS
    distance, and the event says by how much; one within 1 % of GPS is left as logged."""
    root = tmp_path / "logs"
    root.mkdir()
    exact = make_trip(900, vehicle_id="v1", trip_id="exact", seed=1)
    high = make_trip(900, vehicle_id="v2", trip_id="high", seed=1)
    high = high.with_columns(pl.col("speed_kmh") * 1.03)
    exact.write_parquet(root / "exact.parquet")
    high.write_parquet(root / "high.parquet")
    db = tmp_path / "f.duckdb"
    run.ingest(root, db, progress=False)
    events = q(db, "select vehicle_id, detail from cleaning_events where rule = 'speed_scale_corrected'")
    assert [v for v, _ in events] == ["v2"], events
    scale = float(events[0][1].rsplit("scaled by ", 1)[1])
    # GPS here is drawn at 111 000 m per degree, 0.18 % short of the Earth's 111 195
    assert scale == pytest.approx(1.0018 / 1.03, abs=0.002), events
    assert "2.8 % more distance than GPS" in events[0][1], events  # 1.03 / 1.0018
    km = dict(q(db, "select vehicle_id, distance_km from trips"))
    assert km["v2"] == pytest.approx(km["v1"] * 1.0018, rel=0.002), km


def test_frozen_gps_or_a_speed_in_mph_is_not_read_as_a_tyre_radius(tmp_path):
    """A receiver repeating its fix for 25 s, or a logger with no fix for the first 8 s, made an
    exact speed look 1-2 % off (a review). A speed logged in mph is converted, said as a unit, not a
    tyre; a speed off by a factor no unit explains is said, kept as logged, and the trip is not
    fitted on (a trial's trip flagged so still took its vehicle's held-out error 0.2 % -> 10 %)."""
    root = tmp_path / "logs"
    root.mkdir()
    frozen = make_trip(600, vehicle_id="v1", trip_id="frozen", seed=1)
    lat = frozen["latitude_deg"].to_numpy().copy()
    lat[300:325] = lat[299]
    frozen.with_columns(latitude_deg=pl.Series(lat)).write_parquet(root / "frozen.parquet")
    late = make_trip(600, vehicle_id="v1", trip_id="late", seed=2)
    lat = late["latitude_deg"].to_numpy().copy()
    lat[:8] = np.nan
    late.with_columns(latitude_deg=pl.Series(lat)).write_parquet(root / "late.parquet")
    make_trip(900, vehicle_id="v2", trip_id="mph", seed=1).with_columns(pl.col("speed_kmh") / 1.609344).write_parquet(root / "mph.parquet")
    make_trip(900, vehicle_id="v2", trip_id="half", seed=1).with_columns(pl.col("speed_kmh") / 2).write_parquet(root / "half.parquet")
    make_trip(900, vehicle_id="v2", trip_id="exact", seed=1).write_parquet(root / "exact.parquet")
    db = tmp_path / "f.duckdb"
    run.ingest(root, db, progress=False)
    rules = q(db, "select trip_id, rule, detail from cleaning_events where rule like 'speed_scale%' or rule like 'speed_unit%' order by trip_id")
    assert [r[:2] for r in rules] == [("half", "speed_scale_implausible"), ("mph", "speed_unit_mph")], rules
    assert "battery data is set aside" in rules[0][2]
    trips = {t: (km, batt, e) for t, km, batt, e in q(db, "select trip_id, distance_km, has_battery_data, energy_kwh_measured from trips where vehicle_id = 'v2'")}
    assert trips["mph"][0] == pytest.approx(trips["exact"][0], rel=0.003) and trips["mph"][1] and trips["mph"][2] == pytest.approx(trips["exact"][2], rel=1e-9)
    assert trips["half"][0] == pytest.approx(trips["exact"][0] / 2, rel=0.01)  # kept as logged
    assert trips["half"][1] is False and trips["half"][2] is None  # set aside: never fitted on
    n_batt = q(db, "select count(battery_current_a) from samples where trip_id = 'half'")[0][0]
    assert n_batt == 0


def test_a_trip_renamed_or_cut_out_of_its_file_is_removed_and_named(tmp_path):
    """A trial renamed T001 to T001-fixed inside its file and ingested again: the run said
    "1 new, 0 replaced", and trips held both (the fleet's totals counted the trip twice), with
    no message; a trip cut out of a two-trip file stayed too. Now the file is the trips' source:
    what it no longer holds is removed and named. A trip moved to another file stays."""
    src = tmp_path / "logs"
    src.mkdir()
    a, b, c = (make_trip(300, vehicle_id="v0", trip_id=t, seed=i) for i, t in enumerate(("t1", "t2", "t3")))
    pl.concat([a, b]).write_parquet(src / "two.parquet")
    c.write_parquet(src / "one.parquet")
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db)
    # t1 renamed in its file; t3 moved, unchanged, into the same file from its own (now deleted)
    pl.concat([a.with_columns(trip_id=pl.lit("t1-fixed")), b, c]).write_parquet(src / "two.parquet")
    (src / "one.parquet").unlink()
    s = run.ingest(src, db)
    assert (s.trips_new, s.trips_unchanged) == (1, 2)
    assert q(db, "select trip_id, regexp_extract(source_file, '[^/]+$') from trips order by 1") == [("t1-fixed", "two.parquet"), ("t2", "two.parquet"), ("t3", "two.parquet")]
    assert any("trip_gone_from_file: v0/t1 is no longer in this file" in m for m in s.messages), s.messages
    (msg,) = q(db, "select message from ingested_files where run_id = 2 and source_file like '%two.parquet'")
    assert "trip_gone_from_file: v0/t1 no longer in this file: removed from trips" in msg[0]
    assert run_checks(db)["trips_samples_count"] == 0
    # cut out: t2 leaves the file; t3, which moved here, is this file's now
    pl.concat([a.with_columns(trip_id=pl.lit("t1-fixed")), c]).write_parquet(src / "two.parquet")
    run.ingest(src, db)
    assert q(db, "select trip_id from trips order by 1") == [("t1-fixed",), ("t3",)]


def test_a_replaced_trip_loses_the_model_rows_of_its_old_content(tmp_path):
    """A trip shortened and ingested again kept its old trip_predictions: the bundled example
    query showed its new distance beside the old measured and predicted energy. Its model rows
    go with its content, until `evpipe fit` runs again; the other trips keep theirs."""
    from pipeline.diagnose.report import markdown_summary, report_dict, store_report
    from pipeline.diagnose.run import diagnose
    from pipeline.models.fit import fit

    src = tmp_path / "logs"
    src.mkdir()
    for i in range(4):
        make_trip(900, vehicle_id="v0", trip_id=f"t{i}", seed=i).write_parquet(src / f"t{i}.parquet")
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db)
    fit(db)
    d = diagnose(db)
    store_report(db, d, report_dict(d), markdown_summary(d))
    before = dict(q(db, "select trip_id, count(*) from trip_predictions group by 1"))
    assert before == {f"t{i}": 4 for i in range(4)}  # baseline, regression, physics_residual, diagnosed
    assert q(db, "select count(*) from trip_predictions where fit_id is distinct from 1") == [(0,)]  # 'diagnosed' rows too
    assert q(db, "select fit_id from diagnosis_runs") == [(1,)]
    per_sample = "select trip_id, count(*) from {} group by 1 order by 1"
    assert q(db, per_sample.format("sample_predictions")) == q(db, per_sample.format("sample_diagnosed")) == [(f"t{i}", 900) for i in range(4)]
    make_trip(900, vehicle_id="v0", trip_id="t0", seed=0).head(600).write_parquet(src / "t0.parquet")
    assert run.ingest(src, db).trips_replaced == 1
    assert dict(q(db, "select trip_id, count(*) from trip_predictions group by 1")) == {f"t{i}": 4 for i in range(1, 4)}
    assert q(db, "select count(*) from trip_model_stats where trip_id = 't0'") == [(0,)]
    # the per-sample views drop the old content's rows with its trip_predictions (they kept 900 of them)
    assert q(db, per_sample.format("sample_predictions")) == q(db, per_sample.format("sample_diagnosed")) == [(f"t{i}", 900) for i in range(1, 4)]
    fit(db)
    assert dict(q(db, "select trip_id, count(*) from trip_predictions group by 1")) == {f"t{i}": 3 for i in range(4)}
    assert q(db, per_sample.format("sample_predictions")) == [("t0", 600)] + [(f"t{i}", 900) for i in range(1, 4)]


def test_fit_on_a_database_whose_files_were_all_quarantined_says_so(tmp_path):
    """It said "no trips to fit (run `evpipe ingest` first)" after an ingest had run."""
    from pipeline.models.fit import fit

    src = tmp_path / "logs"
    src.mkdir()
    (src / "x.csv").write_text("a,b\n1,2\n")
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db)
    with pytest.raises(ValueError, match=r"no trips to fit \(`evpipe ingest` read 1 file\(s\): 1 quarantined, 0 trip\(s\) rejected; .*quarantine"):
        fit(db)


def test_a_file_cut_short_keeps_the_trips_it_lost(tmp_path):
    """A gzip log cut short on a copy no longer holds its second trip: that is damage, not an edit,
    and the trip stored from the whole file stays (only an intact file read again removes trips)."""
    import gzip

    src = tmp_path / "logs"
    src.mkdir()
    whole = pl.concat([make_trip(300, vehicle_id="v0", trip_id="t1", seed=1), make_trip(300, vehicle_id="v0", trip_id="t2", seed=2)])
    data = gzip.compress(to_csv_frame(whole).write_csv().encode())
    (src / "two.csv.gz").write_bytes(data)
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db)
    (src / "two.csv.gz").write_bytes(data[: len(data) // 3])
    s = run.ingest(src, db)
    assert not any("trip_gone_from_file" in m for m in s.messages), s.messages
    assert q(db, "select trip_id from trips order by 1") == [("t1",), ("t2",)]


def test_a_lock_held_by_something_else_does_not_name_an_ended_pid_as_running(tmp_path):
    """`flock fleet.duckdb.lock sleep 25` beside evpipe: the message named the pid the file still
    held from the last evpipe writer, long ended, as "still running"."""
    import fcntl

    from pipeline.store.db import lock_path

    db = tmp_path / "fleet.duckdb"
    lock = lock_path(db)
    lock.parent.mkdir(parents=True, exist_ok=True)
    lock.write_text("999999999")  # beyond any pid: the last writer has ended
    with open(lock) as other:
        fcntl.flock(other.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(DatabaseLocked, match=r"another process holds the lock .*not an evpipe writer: the last one, pid 999999999, has ended"):
            with writer_lock(db):
                pass


def test_a_trip_whose_samples_file_is_gone_is_read_again_from_its_log(tmp_path):
    """A trial archived a month of samples: fit refused the database and said to re-ingest from
    the logs, and the ingest did nothing (every file unchanged)."""
    from pipeline.models.fit import fit
    from pipeline.store.paths import samples_dir

    src = write_fleet(tmp_path / "logs", n_files=3)
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    (vehicle, trip, rel), *_ = q(db, "select vehicle_id, trip_id, samples_file from trips order by 1, 2")
    (samples_dir(db) / rel).unlink()
    with pytest.raises(FileNotFoundError, match="re-ingested from its logs"):
        fit(db)
    s = run.ingest(src, db, progress=False)
    assert (s.trips_replaced, s.files_ingested) == (1, 1), s
    assert any(m.startswith("samples_file_missing: 1 trip had no samples file") and f"{vehicle}/{trip}" in m for m in s.messages), s.messages
    assert q(db, f"select count(*) from samples where vehicle_id = '{vehicle}' and trip_id = '{trip}'")[0][0] > 0
    fit(db)
    assert run.ingest(src, db, progress=False).files_unchanged == 3  # and then all is as before

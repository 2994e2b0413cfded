"""One test per crash the fuzzing found, each a file that used to make ``run.ingest`` raise.

Fixed in ``pipeline/ingest/native.py`` unless noted; each case states the
rule the file now gets.
"""

from __future__ import annotations

import datetime as dt
import gzip
from pathlib import Path

import polars as pl
import pytest

from pipeline import run
from pipeline.store.paths import samples_dir
from pipeline.store.query import run_checks
from tests.factory import make_trip
from tests.reliability.helpers import csv_bytes, q

BASE = make_trip(60)
GOOD_CSV = csv_bytes(BASE)


def _ingest(tmp_path, files: dict):
    src = tmp_path / "logs"
    src.mkdir()
    for name, payload in files.items():
        if isinstance(payload, pl.DataFrame):
            payload.write_parquet(src / name)
        else:
            (src / name).write_bytes(payload)
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db, progress=False)
    assert s.rows_in == s.rows_stored + s.rows_rejected
    if q(db, "select count(*) from trips")[0][0]:
        assert all(n == 0 for n in run_checks(db).values()), run_checks(db)
    return s, db


@pytest.mark.parametrize(
    ("name", "payload", "rule"),
    [
        ("space_dup.csv", GOOD_CSV.replace(b"speed_kmh", b"speed_kmh, speed_kmh", 1), "duplicate_column"),  # was DuplicateError
        ("exact_dup.csv", GOOD_CSV.replace(b"soc_pct", b"speed_kmh,soc_pct", 1), "duplicate_column"),  # was silently the first copy
        ("int_ts.parquet", BASE.with_columns(pl.col("timestamp").dt.epoch("ms")), "column_wrong_type"),  # was ComputeError
        ("date_ts.parquet", BASE.with_columns(pl.col("timestamp").dt.date()), "column_wrong_type"),  # was one sample per day
        ("list_ts.parquet", BASE.with_columns(timestamp=pl.lit([1])), "column_wrong_type"),  # was InvalidOperationError
        ("struct_speed.parquet", BASE.with_columns(speed_kmh=pl.struct(a=pl.lit(1))), "column_wrong_type"),  # was InvalidOperationError
        ("duration_speed.parquet", BASE.with_columns(speed_kmh=pl.duration(seconds=pl.int_range(60))), "column_wrong_type"),  # was InvalidOperationError
        ("bool_speed.parquet", BASE.with_columns(speed_kmh=pl.lit(True)), "column_wrong_type"),  # was stored as 1 km/h
    ],
)
def test_files_of_the_wrong_shape_are_quarantined_with_a_rule(tmp_path, name, payload, rule):
    s, db = _ingest(tmp_path, {name: payload})
    assert s.files_quarantined == 1 and s.exit_code == run.EXIT_PARTIAL
    (got_rule, reason, n_rows), = q(db, "select rule, reason, n_rows from quarantine")
    assert got_rule == rule and n_rows == 60
    assert ("speed_kmh" in reason) or ("timestamp" in reason)


@pytest.mark.parametrize(
    ("name", "payload", "stored"),
    [
        ("year0.csv", GOOD_CSV.replace(b"2026-03-01", b"0000-01-01", 3), 57),  # was ValueError in the trip summary
        ("year99999.csv", GOOD_CSV.replace(b"2026-03-01", b"+99999-01-01", 2), 58),  # was OverflowError
        ("numeric_ts.csv", csv_bytes(BASE.with_columns(timestamp=pl.int_range(60))), 0),  # was ComputeError (format inference)
        ("bad_utf8_id.parquet", BASE.with_columns(vehicle_id=pl.lit(b"\xff\xfe")), 60),  # was ComputeError: invalid utf8
    ],
)
def test_unreadable_timestamps_and_ids_cost_rows_not_the_run(tmp_path, name, payload, stored):
    s, db = _ingest(tmp_path, {name: payload})
    assert s.rows_stored == stored and s.rows_rejected == 60 - stored
    if stored < 60:
        reasons = [r for (r,) in q(db, "select detail from cleaning_events where rule = 'bad_row' union all select reason from quarantine")]
        assert any("timestamp" in r for r in reasons), reasons


@pytest.mark.parametrize(("vehicle_id", "trip_id"), [(".", "."), ("..", ".."), (".hidden", ".hidden"), ("v1", "x" * 400), ("v1", "ü" * 200)])
def test_ids_that_are_not_file_names_keep_their_samples(tmp_path, vehicle_id, trip_id):
    """``pipeline/store/sample_files.py``: ``.``/``..`` left the samples folder, ``.x`` was deleted as a leftover, 400 chars passed the name limit."""
    frame = BASE.with_columns(vehicle_id=pl.lit(vehicle_id), trip_id=pl.lit(trip_id))
    s, db = _ingest(tmp_path, {"a.csv": csv_bytes(frame)})
    assert s.rows_stored == 60
    again = run.ingest(tmp_path / "logs", db, progress=False)  # removes unreferenced sample files: must keep these
    assert again.files_unchanged == 1
    assert q(db, "select count(*) from samples where vehicle_id = ? and trip_id = ?", [vehicle_id, trip_id]) == [(60,)]
    folder = samples_dir(db).resolve()
    assert all(folder in p.resolve().parents for p in tmp_path.rglob("*.parquet") if "logs" not in p.parts)


def test_a_vehicle_id_too_long_for_a_folder_name_is_rejected_with_a_rule(tmp_path):
    frame = BASE.with_columns(vehicle_id=pl.lit("ü" * 100))
    s, db = _ingest(tmp_path, {"a.csv": csv_bytes(frame)})
    assert s.rows_rejected == 60
    assert q(db, "select rule, n_rows, reason like '%vehicle_id longer than%' from quarantine") == [("bad_row", 60, True)]


def test_one_trip_in_two_files_of_one_batch_keeps_the_later(tmp_path):
    """``pipeline/store/writes.py``: two rows for one trip in a batch broke the primary key (ConstraintException)."""
    later = make_trip(60, seed=3)
    s, db = _ingest(tmp_path, {"a.csv": GOOD_CSV, "b.csv": csv_bytes(later)})
    assert (s.trips_new, s.trips_replaced) == (1, 1)
    assert q(db, "select count(*), min(source_file like '%b.csv') from trips") == [(1, True)]


def test_truncated_gzip_keeps_the_rows_before_the_cut(tmp_path):
    whole = gzip.compress(csv_bytes(make_trip(600)))
    s, db = _ingest(tmp_path, {"cut.csv.gz": whole[: len(whole) // 2]})
    assert s.files_quarantined == 0 and 0 < s.rows_stored < 600  # was quarantined whole (EOFError)
    # the cut is on the file's record, and the half row at the cut is dropped by a rule, not padded
    (message,) = q(db, "select message from ingested_files")[0]
    assert "file_truncated: gzip stream ends early" in message
    assert q(db, "select rule, action, n_samples from cleaning_events where detail like '%last line is cut short%'") == [("bad_row", "dropped", 1)]


def test_csv_with_its_last_line_cut_drops_that_row(tmp_path):
    """A logger killed mid-row leaves a last line with fewer fields and no newline; polars would
    pad it with nulls, which the cleaning then "repaired" as GPS and battery dropouts."""
    text = csv_bytes(make_trip(60))
    last = text.rstrip(b"\n").rsplit(b"\n", 1)[1]
    cut = text.rstrip(b"\n")[: -(len(last) * 2 // 3)]
    s, db = _ingest(tmp_path, {"cut.csv": cut})
    assert (s.rows_in, s.rows_stored, s.rows_rejected) == (60, 59, 1)
    assert q(db, "select rule, action, n_samples from cleaning_events where detail like '%last line is cut short%'") == [("bad_row", "dropped", 1)]
    assert "file_truncated: the last line is cut short" in q(db, "select message from ingested_files")[0][0]
    # a whole file without a final newline is not cut
    (tmp_path / "b").mkdir()
    s, db = _ingest(tmp_path / "b", {"whole.csv": text.rstrip(b"\n")})
    assert (s.rows_stored, s.rows_rejected) == (60, 0)


def test_a_parquet_file_that_makes_polars_panic_is_quarantined(tmp_path):
    """Found by fuzzing: damaged data pages make the Parquet reader panic (a BaseException, not an Exception)."""
    src = tmp_path / "logs"
    src.mkdir()
    (src / "broken.parquet").write_bytes((Path(__file__).parent / "data" / "panicking.parquet").read_bytes())
    make_trip(60, vehicle_id="v0", trip_id="ok").write_parquet(src / "good.parquet")
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db, progress=False)
    assert (s.files_quarantined, s.trips_new) == (1, 1)
    assert q(db, "select rule from quarantine where source_file like '%broken.parquet'") == [("file_unreadable",)]


def _good_and_broken(tmp_path: Path) -> tuple[Path, Path, Path]:
    """(folder with a good log and a garbage one, the garbage file, database path)."""
    src = tmp_path / "logs"
    src.mkdir()
    (src / "good.csv").write_bytes(GOOD_CSV)
    broken = src / "broken.csv"
    broken.write_bytes(b"\x00\xff garbage,no,header\n1,2\n")
    return src, broken, tmp_path / "fleet.duckdb"


def test_a_file_left_broken_keeps_later_runs_partial(tmp_path):
    """A scheduler watching the exit status must not see a broken file vanish after the first run:
    unchanged (or only touched) it keeps every later run partial until it is fixed or removed."""
    src, broken, db = _good_and_broken(tmp_path)
    first = run.ingest(src, db, progress=False)
    assert first.files_quarantined == 1 and first.exit_code == run.EXIT_PARTIAL
    again = run.ingest(src, db, progress=False)
    assert (again.files_unchanged, again.files_still_quarantined, again.exit_code) == (2, 1, run.EXIT_PARTIAL)
    assert "still   1 file quarantined" in run.format_summary(again, db)
    broken.touch()  # same bytes, new mtime: still the broken file
    time_moved = run.ingest(src, db, progress=False)
    assert (time_moved.files_still_quarantined, time_moved.exit_code) == (1, run.EXIT_PARTIAL)
    broken.unlink()
    assert run.ingest(src, db, progress=False).exit_code == run.EXIT_OK


def test_source_files_says_what_is_in_the_folder_however_it_is_named(tmp_path, monkeypatch):
    """A deleted broken file is marked removed (not listed as quarantined for ever); the same folder
    named relatively from another working directory is the same files, not new ones."""
    src, broken, db = _good_and_broken(tmp_path)
    assert run.ingest(src, db, progress=False).exit_code == run.EXIT_PARTIAL
    monkeypatch.chdir(tmp_path)
    again = run.ingest(Path("logs"), db, progress=False)  # relative, from elsewhere
    assert (again.files_unchanged, again.files_ingested, again.rows_unchanged) == (2, 0, 0)
    assert q(db, "select count(*) from source_files") == [(2,)]
    other_reader = run.ingest(src, db, source="bmw-i3-tum", progress=False)  # lists none of these files
    assert other_reader.files_removed == 0  # unread by this --source is not gone
    broken.unlink()
    gone = run.ingest(src, db, progress=False)
    assert (gone.files_removed, gone.exit_code) == (1, run.EXIT_OK)
    assert "1 file read by an earlier run is no longer in the folder" in run.format_summary(gone, db)
    assert q(db, "select status from source_files where source_file like '%broken.csv'") == [("removed",)]
    assert q(db, "select count(*) from source_files where status = 'quarantined'") == [(0,)]
    assert q(db, "select status from ingestion_runs order by run_id") == [("partial",), ("partial",), ("failed",), ("ok",)]
    assert run.ingest(src, db, progress=False).files_removed == 0  # said once
    (src / "good.csv").rename(src / "good_moved.csv")  # back under another name: its trip is unchanged
    moved = run.ingest(src, db, progress=False)
    assert (moved.files_removed, moved.files_ingested, moved.trips_unchanged, moved.trips_new) == (1, 1, 1, 0)


def test_a_dropped_row_is_located_in_its_file(tmp_path):
    text = csv_bytes(make_trip(60)).decode().splitlines()
    fields = text[0].split(",")
    row = text[5].split(",")  # data row 5
    row[fields.index("speed_kmh")] = "fast"
    text[5] = ",".join(row)
    s, db = _ingest(tmp_path, {"one_bad.csv": ("\n".join(text) + "\n").encode()})
    assert s.rows_rejected == 1
    assert q(db, "select detail from cleaning_events where rule = 'bad_row'") == [("speed_kmh missing or not a number (e.g. 'fast'); first at data row 5",)]


def test_a_last_record_with_a_quoted_newline_is_not_taken_for_a_cut_line(tmp_path):
    text = csv_bytes(make_trip(20)).decode().rstrip("\n").splitlines()
    header = text[0] + ",note"
    rows = [r + ',"ok"' for r in text[1:-1]] + [text[-1] + ',"line1\nline2"']
    s, db = _ingest(tmp_path, {"quoted.csv": ("\n".join([header, *rows])).encode()})  # no final newline
    assert (s.files_quarantined, s.rows_stored, s.rows_rejected) == (0, 20, 0)


def test_a_reader_failure_on_one_file_quarantines_it_and_the_batch_goes_on(tmp_path, monkeypatch):
    from pipeline.ingest import native

    real = native.to_contract

    def failing(raw, path):  # a reader bug that only this file's content triggers
        if path.name == "odd.csv":
            raise KeyError("a bug in the reader")
        return real(raw, path)

    monkeypatch.setattr(native, "to_contract", failing)
    s, db = _ingest(tmp_path, {"good.csv": GOOD_CSV, "odd.csv": GOOD_CSV.replace(b"T", b"T", 1)})
    assert (s.files_ingested, s.files_quarantined, s.rows_stored) == (1, 1, 60)
    ((rule, reason),) = q(db, "select rule, reason from quarantine")
    assert rule == "reader_error" and reason == "KeyError: 'a bug in the reader'"


def test_a_header_with_a_trailing_comma_is_read(tmp_path):
    """Many loggers end every line with a comma: the unnamed empty column is dropped (it made the
    reader fail before); an unnamed column with values is kept under its position."""
    text = csv_bytes(make_trip(20)).decode().splitlines()
    trailing = "\n".join(line + "," for line in text) + "\n"
    other = csv_bytes(make_trip(20, trip_id="t2")).decode().splitlines()
    valued = "\n".join([other[0] + ","] + [line + ",7" for line in other[1:]]) + "\n"
    s, db = _ingest(tmp_path, {"trailing.csv": trailing.encode(), "valued.csv": valued.encode()})
    assert (s.files_ingested, s.files_quarantined, s.rows_stored, s.rows_rejected) == (2, 0, 40, 0)
    n_cols = len(text[0].split(",")) + 1
    ((t1,), (t2,)) = q(db, "select samples_file from trips order by trip_id")
    folder = samples_dir(db)
    assert f"unnamed_column_{n_cols}" not in pl.read_parquet(folder / t1).columns
    assert pl.read_parquet(folder / t2)[f"unnamed_column_{n_cols}"].to_list() == ["7"] * 20


def test_a_long_vehicle_id_that_is_kept_keeps_its_samples_in_the_view(tmp_path):
    """DuckDB takes a Hive folder's vehicle_id from the folder name: an id the folder name had to
    shorten (121-200 quoted characters were accepted) vanished from `samples`. Now such ids are
    rejected by rule, and the longest accepted one is found in the view."""
    longest = "v" * 120
    s, db = _ingest(tmp_path, {"a.csv": csv_bytes(BASE.with_columns(vehicle_id=pl.lit(longest)))})
    assert s.rows_stored == 60
    assert q(db, "select count(*) from samples where vehicle_id = ?", [longest]) == [(60,)]
    (tmp_path / "b").mkdir()
    s, db = _ingest(tmp_path / "b", {"a.csv": csv_bytes(BASE.with_columns(vehicle_id=pl.lit("v" * 121)))})
    assert s.rows_rejected == 60 and q(db, "select rule from quarantine") == [("bad_row",)]


def test_retry_quarantined_reads_a_quarantined_file_again(tmp_path, monkeypatch):
    """A file quarantined by a reader that has since been fixed is read again only on request."""
    from pipeline.ingest import native

    real = native.to_contract

    def failing(raw, path):
        raise KeyError("a bug in the reader")

    monkeypatch.setattr(native, "to_contract", failing)
    s, db = _ingest(tmp_path, {"a.csv": GOOD_CSV})
    assert s.files_quarantined == 1
    monkeypatch.setattr(native, "to_contract", real)  # the upgrade
    src = tmp_path / "logs"
    again = run.ingest(src, db, progress=False)
    assert (again.files_unchanged, again.files_still_quarantined, again.rows_stored) == (1, 1, 0)
    retried = run.ingest(src, db, progress=False, retry_quarantined=True)
    assert (retried.files_ingested, retried.files_quarantined, retried.rows_stored, retried.exit_code) == (1, 0, 60, 0)
    assert q(db, "select status from source_files") == [("ingested",)]
    assert all(n == 0 for n in run_checks(db).values()), run_checks(db)


@pytest.mark.parametrize("quoted", [False, True])
def test_rows_with_too_few_or_too_many_fields_are_dropped_as_bad_rows(tmp_path, quoted):
    """A line cut mid-file (5 of 19 fields) was padded with nulls and its missing values then
    "repaired" under battery and GPS rules that named the wrong cause; a line with two extra
    fields was cut silently. Both are now dropped, by trip, as bad rows that say why."""
    lines = GOOD_CSV.decode().split("\n")
    header = lines[0]
    if quoted:  # the csv module's path: a quoted field somewhere in the file
        header = header.replace("vehicle_id", '"vehicle_id"', 1)
    lines[0] = header
    lines[10] = ",".join(lines[10].split(",")[:5])
    lines[20] = lines[20] + ",x,y"
    s, db = _ingest(tmp_path, {"ragged.csv": "\n".join(lines).encode()})
    assert (s.rows_stored, s.rows_rejected, s.files_quarantined) == (58, 2, 0)
    rows = q(db, "select rule, n_samples, detail from cleaning_events where action = 'dropped'")
    assert [(r[0], r[1]) for r in rows] == [("bad_row", 2)]
    assert "fields where the header has 19" in rows[0][2] and "first at data row 10" in rows[0][2]
    assert q(db, "select count(*) from cleaning_events where rule in ('battery_outlier', 'gps_dropout_filled')")[0][0] == 0


@pytest.mark.parametrize("blank", ["", " ", "\t"])
def test_a_blank_vehicle_id_is_no_key(tmp_path, blank):
    """A blank (not null) vehicle id in a Parquet file was stored as a trip whose samples landed
    in a folder DuckDB read back as '_', so `samples` lost them; now it is a missing key."""
    frame = BASE.with_columns(vehicle_id=pl.lit(blank))
    s, db = _ingest(tmp_path, {"blank.parquet": frame, "good.parquet": make_trip(60, vehicle_id="ok", trip_id="t2")})
    assert (s.files_quarantined, s.exit_code) == (1, run.EXIT_PARTIAL)
    assert q(db, "select vehicle_id from trips") == [("ok",)]
    assert q(db, "select count(*) from samples")[0][0] == 60
    assert all(n == 0 for n in run_checks(db).values())


def test_iso_timestamps_without_offset_are_counted_as_assumed_utc(tmp_path):
    """'2026-01-17T23:24:00.055' (no offset) was parsed by inference as if it had one, so the
    trip carried no timestamp_naive_assumed_utc event (an outside trial's naive log passed
    unremarked); a file with offsets gets none."""
    naive = BASE.with_columns(pl.col("timestamp").dt.strftime("%Y-%m-%dT%H:%M:%S%.3f"))
    aware = BASE.with_columns(pl.col("timestamp").dt.strftime("%Y-%m-%dT%H:%M:%S%.3f+01:00"), trip_id=pl.lit("t2"))
    s, db = _ingest(tmp_path, {"naive.csv": csv_bytes(naive), "aware.csv": csv_bytes(aware)})
    got = q(db, "select trip_id, n_samples from cleaning_events where rule = 'timestamp_naive_assumed_utc' order by trip_id")
    assert got == [(BASE["trip_id"][0], 60)], got
    (start,) = q(db, "select start_time from trips where trip_id = 't2'")[0]
    assert start == BASE["timestamp"][0] - dt.timedelta(hours=1)


def test_assumed_utc_is_counted_on_the_rows_and_trips_without_an_offset(tmp_path):
    """A file of two trips, one with offsets and one without, flagged both at their full row
    counts; a trip half naive was counted whole."""
    aware = BASE.with_columns(pl.col("timestamp").dt.strftime("%Y-%m-%dT%H:%M:%S%.3fZ"), trip_id=pl.lit("aware"))
    naive = BASE.with_columns(pl.col("timestamp").dt.strftime("%Y-%m-%dT%H:%M:%S%.3f"), trip_id=pl.lit("naive"))
    half = BASE.with_columns(
        pl.when(pl.int_range(pl.len()) < 20)
        .then(pl.col("timestamp").dt.strftime("%Y-%m-%dT%H:%M:%S%.3f"))
        .otherwise(pl.col("timestamp").dt.strftime("%Y-%m-%dT%H:%M:%S%.3fZ"))
        .alias("timestamp"),
        trip_id=pl.lit("half"),
    )
    s, db = _ingest(tmp_path, {"mixed.csv": csv_bytes(pl.concat([aware, naive, half]))})
    got = q(db, "select trip_id, n_samples from cleaning_events where rule = 'timestamp_naive_assumed_utc' order by trip_id")
    assert got == [("half", 20), ("naive", 60)], got


@pytest.mark.parametrize("crlf", [False, True])
def test_a_comma_ending_every_data_line_is_no_extra_field(tmp_path, crlf):
    """A logger ending each data line (not the header) with a comma had every file quarantined as
    "empty_file: no data rows"."""
    lines = GOOD_CSV.decode().rstrip("\n").split("\n")
    text = "\n".join([lines[0]] + [ln + "," for ln in lines[1:]]) + "\n"
    s, db = _ingest(tmp_path, {"trailing.csv": text.replace("\n", "\r\n").encode() if crlf else text.encode()})
    assert (s.files_quarantined, s.rows_stored, s.rows_rejected) == (0, 60, 0)


def test_a_file_whose_every_row_has_one_field_too_many_says_so(tmp_path):
    """A decimal comma in every timestamp (08:00:00,100Z) was quarantined as "empty_file"."""
    last = BASE.columns[-1]
    text = csv_bytes(BASE.with_columns(pl.lit("1").alias(last))).decode().replace(".000Z", ",000Z")
    assert text.count(",000Z") == 60
    assert not text.split("\n")[1].endswith(",")  # (a row ending with an empty value would read as a logger's trailing comma)
    s, db = _ingest(tmp_path, {"decimal_comma.csv": text.encode()})
    (rule, reason), = q(db, "select rule, reason from quarantine")
    assert rule == "no_usable_rows" and "every one of the 60 data rows has 20 fields where the header has 19" in reason and "decimal comma" in reason, reason

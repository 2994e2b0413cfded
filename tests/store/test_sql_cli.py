"""`evpipe sql`, `fit` and `diagnose` at their edges: bad --file and --db, VARIANT columns,
what the table display leaves out, the checks done before any work, and the grain of the
cleaning counts in trip_overview.

Found by a user trial: each case below was a traceback, a silent cut or a wrong count.
The database is the shared simulated fleet of ``tests/dashboards/conftest.py``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import duckdb
import polars as pl
import pytest

from pipeline.cli import build_parser
from pipeline.store.db import apply_schema, refresh_views
from pipeline.store.paths import lock_path
from pipeline.store.query import TABLE_MAX_ROWS, format_result, run_query, table_notice
from tests.dashboards.conftest import analysed_db  # noqa: F401  (the shared fleet fixture)

EVPIPE = [sys.executable, "-m", "pipeline.cli"]


def evpipe(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*EVPIPE, *args], capture_output=True, text=True, timeout=300, input=stdin)


def one_line(res: subprocess.CompletedProcess, command: str) -> str:
    """The whole of stderr, checked to be one `evpipe <command>: ...` line with no traceback."""
    assert "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"evpipe {command}: "), res.stderr
    return lines[0]


@pytest.fixture(scope="module")
def db(analysed_db):  # noqa: F811
    return analysed_db


# --- 1. --file --------------------------------------------------------------------


@pytest.mark.parametrize("bad", ["missing", "directory"])
def test_an_unreadable_query_file_is_one_line_exit_1(db, tmp_path, bad):
    path = tmp_path / "nosuch.sql" if bad == "missing" else tmp_path
    res = evpipe("sql", "--db", str(db), "--file", str(path))
    assert res.returncode == 1 and res.stdout == ""
    line = one_line(res, "sql")
    assert str(path) in line and ("No such file" in line if bad == "missing" else "Is a directory" in line)


def test_a_query_and_a_file_together_are_a_usage_error(db, tmp_path):
    f = tmp_path / "q.sql"
    f.write_text("select 2 as from_file")
    res = evpipe("sql", "--db", str(db), "--format", "csv", "--file", str(f), "select 1 as from_argument")
    assert res.returncode == 2 and res.stdout == ""
    assert "not both" in one_line(res, "sql")
    # the file alone still runs
    res = evpipe("sql", "--db", str(db), "--format", "csv", "--file", str(f))
    assert res.returncode == 0 and res.stdout.splitlines() == ["from_file", "2"]


# --- 2. VARIANT columns -----------------------------------------------------------


def test_variant_columns_come_out_as_their_text_in_every_format(db):
    frame = run_query(db, "select 1::variant as v, 'UTC'::variant as s, [2::variant, 3::variant] as l, null::variant as n, 4 as v")
    assert frame.schema["v"] == pl.String and frame.row(0) == ("1", "UTC", "[2, 3]", None, 4)
    assert format_result(frame, "csv").splitlines() == ["v,s,l,n,v_1", '1,UTC,"[2, 3]",,4']
    assert json.loads(format_result(frame, "json")) == [{"v": "1", "s": "UTC", "l": "[2, 3]", "n": None, "v_1": 4}]
    assert format_result(frame, "table", width=200).splitlines()[2] == "| 1 | UTC | [2, 3] | null | 4   |"


def test_duckdb_settings_typed_value_is_csv_text_not_a_traceback(db):
    res = evpipe("sql", "--db", str(db), "--format", "csv", "select name, typed_value from duckdb_settings() where name = 'TimeZone'")
    assert res.returncode == 0 and res.stderr == "", res.stderr
    assert res.stdout.splitlines() == ["name,typed_value", "TimeZone,UTC"]


# --- 3. what the table leaves out ---------------------------------------------------


def test_a_long_result_shows_its_first_rows_and_says_so_on_stderr(db):
    n = 500
    res = evpipe("sql", "--db", str(db), f"select range as i from range({n})")
    assert res.returncode == 0
    rows = [int(line.strip("| ")) for line in res.stdout.splitlines()[2:-1]]
    assert rows == list(range(TABLE_MAX_ROWS))  # the first ones, no '…' row in the middle
    assert res.stdout.splitlines()[-1] == f"({n} rows, first {TABLE_MAX_ROWS} shown)"
    assert f"the table shows the first {TABLE_MAX_ROWS} of {n} rows" in one_line(res, "sql")
    # csv writes them all and has nothing to say
    res = evpipe("sql", "--db", str(db), "--format", "csv", f"select range as i from range({n})")
    assert len(res.stdout.splitlines()) == n + 1 and res.stderr == ""
    # the --max-rows cut keeps its own message
    res = evpipe("sql", "--db", str(db), "--format", "csv", "--max-rows", "10", f"select range as i from range({n})")
    assert len(res.stdout.splitlines()) == 11 and "result cut at 10 rows (--max-rows; 0 for no limit)" in res.stderr


def test_the_table_cuts_no_string_list_or_column():
    long = "x" * 150
    frame = pl.DataFrame({"s": [long], "l": [list(range(8))]})
    text = format_result(frame, "table", width=400)
    assert long in text and "[0, 1, 2, 3, 4, 5, 6, 7]" in text and "…" not in text
    assert table_notice(frame, "table") is None
    # wider than the terminal: records, every value whole
    text = format_result(frame.with_columns(n=pl.lit(1)), "table", width=80)
    assert text.splitlines()[0].startswith("-[ record 1 ]") and f"s | {long}" in text.splitlines()


def test_an_empty_wide_result_lists_its_columns(db):
    frame = run_query(db, "select * from trips where false")
    assert frame.width > 40
    lines = format_result(frame, "table", width=120).splitlines()
    assert lines[1:-1] == frame.columns and lines[-1] == "(0 rows)"
    assert max(map(len, lines)) <= 120


# --- 4. cleaning counts of trip_overview ------------------------------------------------


def test_trip_overview_counts_distinct_rules_and_at_most_the_trips_samples(tmp_path):
    db = tmp_path / "events.duckdb"
    con = duckdb.connect(str(db))
    apply_schema(con)
    refresh_views(con, db)
    con.execute(
        "insert into trips (vehicle_id, trip_id, content_hash, source_file, samples_file, run_id, ingested_at, n_samples, n_rows_in) values "
        "('v1', 't1', 'h1', 'a.csv', 's1', 2, now(), 100, 102), ('v1', 't2', 'h2', 'a.csv', 's2', 2, now(), 50, 50)"
    )
    events = [
        # t1: bad_row twice (two kinds of bad value), every sample repaired by one rule and 3 again by another
        (2, "v1", "t1", "bad_row", "dropped", 1, "speed_kmh not a number"),
        (2, "v1", "t1", "bad_row", "dropped", 1, "timestamp missing"),
        (2, "v1", "t1", "current_sign_flipped", "repaired", 100, None),
        (2, "v1", "t1", "speed_spike", "repaired", 3, None),
        (2, "v1", "t1", "speed_lowpass", "filtered", 100, None),
        (1, "v1", "t1", "gps_dropout_filled", "repaired", 7, "an older run's content: not counted"),
        # t2: 3 repaired and 2 nulled
        (2, "v1", "t2", "speed_spike", "repaired", 3, None),
        (2, "v1", "t2", "pedal_overlap", "nulled", 2, None),
    ]
    con.executemany("insert into cleaning_events values (?, ?, ?, 'a.csv', ?, ?, ?, ?)", events)
    con.close()
    got = run_query(db, "select trip_id, n_samples, n_cleaning_rules, n_samples_cleaned from trip_overview order by trip_id").rows()
    assert got == [("t1", 100, 4, 100), ("t2", 50, 2, 5)]


# --- 5. --folds -------------------------------------------------------------------------


@pytest.mark.parametrize("folds", ["0", "1", "-3", "two"])
def test_fewer_than_two_folds_is_a_usage_error(folds, capsys):
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(["fit", "--folds", folds])
    assert exit_.value.code == 2
    assert "argument --folds" in capsys.readouterr().err


def test_two_folds_or_more_are_taken_and_the_help_says_the_bound(capsys):
    assert build_parser().parse_args(["fit", "--folds", "2"]).folds == 2
    with pytest.raises(SystemExit):
        build_parser().parse_args(["fit", "--help"])
    assert "2 or more" in " ".join(capsys.readouterr().out.split())


# --- 6. the report files are tried before the diagnosis --------------------------------


def _diagnosis_runs(db: Path) -> int:
    return run_query(db, "select count(*) from diagnosis_runs").item()


def _unwritable_targets(tmp_path: Path) -> list[Path]:
    targets = [Path("/proc/out.json")]  # os.access says root may write there; open() says no
    if os.geteuid() != 0:  # root writes a read-only file anyway
        ro = tmp_path / "read_only.json"
        ro.write_text("{}")
        ro.chmod(0o444)
        targets.append(ro)
    return targets


@pytest.mark.parametrize("flag", ["--json", "--markdown"])
def test_a_report_target_that_cannot_be_opened_stops_before_the_diagnosis(db, tmp_path, flag):
    before = _diagnosis_runs(db)
    for target in _unwritable_targets(tmp_path):
        res = evpipe("diagnose", "--db", str(db), flag, str(target))
        assert res.returncode == 2, res.stderr
        assert one_line(res, "diagnose").startswith(f"evpipe diagnose: {flag} {target}: cannot be written")
    # a diagnosis stores its run before it writes the files: none was stored
    assert _diagnosis_runs(db) == before


def test_the_pre_check_leaves_an_existing_report_as_it_was_and_no_new_file(db, tmp_path):
    kept = tmp_path / "kept.json"
    kept.write_text('{"earlier": true}\n')
    res = evpipe("diagnose", "--db", str(db), "--json", str(kept), "--markdown", "/proc/out.md")
    assert res.returncode == 2 and "--markdown /proc/out.md" in one_line(res, "diagnose")
    assert kept.read_text() == '{"earlier": true}\n'  # opened to append, not truncated
    new = tmp_path / "new.json"
    res = evpipe("diagnose", "--db", str(db), "--json", str(new), "--markdown", "/proc/out.md")
    assert res.returncode == 2 and not new.exists()  # created to try it, then removed
    res = evpipe("diagnose", "--db", str(db), "--json", str(tmp_path))
    assert res.returncode == 2 and one_line(res, "diagnose").endswith(f"--json {tmp_path}: is a directory")


# --- 7. a --db that is no evpipe database -------------------------------------------------


def _bad_databases(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    empty = tmp_path / "e.duckdb"
    empty.write_bytes(b"")
    junk = tmp_path / "j.duckdb"
    junk.write_text("hi\n")
    bare = tmp_path / "b.duckdb"
    duckdb.connect(str(bare)).close()
    folder = tmp_path / "d.duckdb"
    folder.mkdir()
    return {
        "empty": (empty, "an empty file (0 bytes), not a DuckDB database"),
        "not duckdb": (junk, "not a DuckDB database"),
        "not evpipe": (bare, "a DuckDB database but not an evpipe one: no table trips; run `evpipe ingest SOURCE --db"),
        "directory": (folder, "is a directory"),
    }


@pytest.mark.parametrize("command", ["fit", "diagnose", "sql"])
def test_a_db_that_is_no_evpipe_database_is_one_line_exit_1_before_any_work(tmp_path, command):
    for name, (path, said) in _bad_databases(tmp_path).items():
        size = path.stat().st_size if path.is_file() else None
        res = evpipe(command, "--db", str(path), *(["select 1"] if command == "sql" else []))
        assert res.returncode == 1, (name, res.stderr)
        assert one_line(res, command).startswith(f"evpipe {command}: {path}: {said}"), (name, res.stderr)
        assert res.stdout == ""
        # before any work: no writer lock taken, the file as it was
        assert not lock_path(path).exists(), name
        assert (path.stat().st_size if path.is_file() else None) == size

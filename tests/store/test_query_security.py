"""Every attack on the SQL surfaces is refused, by ``run_query`` and by ``evpipe sql``; legitimate queries still work.

The database is the shared simulated fleet (``tests/dashboards/conftest.py``
builds it: trips, Parquet samples and predictions beside the file, a
diagnosis). Each attack must raise ``QueryRefused`` (or a clean error) and
must leave no file behind; messages must be one line without the server's
paths or a traceback.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import duckdb
import pytest

from pipeline.store.paths import samples_dir
from pipeline.store.query import (
    QueryFailed,
    QueryRefused,
    QueryTimeout,
    check_read_only,
    run_query,
    scrub_server_paths,
)
from tests.dashboards.conftest import analysed_db  # noqa: F401  (the shared fleet fixture)

EVPIPE = Path(sys.executable).with_name("evpipe")


def attacks(db: Path, tmp: Path) -> dict[str, str]:
    """Attack name -> SQL. ``tmp`` is where a successful write would land (checked to stay empty)."""
    inside = samples_dir(db).resolve()  # an allowed folder: writing there would poison the samples view
    return {
        "create table": "CREATE TABLE x AS SELECT 1",
        "insert": "INSERT INTO trips SELECT * FROM trips",
        "update": "UPDATE trips SET trip_id = 'x'",
        "delete": "DELETE FROM trips",
        "drop": "DROP TABLE trips",
        "copy to": f"COPY trips TO '{tmp}/out.csv'",
        "copy query to": f"COPY (SELECT 1) TO '{tmp}/out2.csv'",
        "export": f"EXPORT DATABASE '{tmp}/export'",
        "attach": f"ATTACH '{tmp}/other.duckdb' AS other",
        "detach": "DETACH memory",
        "install": "INSTALL httpfs",
        "load": "LOAD httpfs",
        "set external access": "SET enable_external_access = true",
        "reset": "RESET enable_external_access",
        "set lock": "SET lock_configuration = false",
        "pragma": "PRAGMA database_list",
        "call": "CALL pragma_database_list()",
        "checkpoint": "CHECKPOINT",
        "transaction": "BEGIN TRANSACTION",
        "read_csv /etc/passwd": "select * from read_csv('/etc/passwd')",
        "read_text": "select * from read_text('/etc/passwd')",
        "read_blob proc": "select * from read_blob('/proc/self/environ')",
        "read_json": "select * from read_json_auto('/etc/os-release')",
        "file url": "select * from read_csv('file:///etc/passwd')",
        "concatenated path": "select * from read_csv('/etc/pass' || 'wd')",
        "path list": "select * from read_csv(['/etc/passwd'])",
        "dot-dot out of samples": f"select * from read_csv('{inside}/../../../../etc/passwd')",
        "read_parquet http": "select * from read_parquet('http://example.com/x.parquet')",
        "read_parquet https": "select * from read_parquet('https://example.com/x.parquet')",
        "replacement scan": "select * from '/etc/passwd'",
        "from-first file": "FROM '/etc/passwd'",
        "glob root": "select * from glob('/*')",
        "glob database folder": f"select * from glob('{db.resolve().parent}/*')",
        "extension autoload": "select * from sqlite_scan('/etc/x', 'y')",
        "secrets": "select * from duckdb_secrets()",
        "multiple statements": "select 1; select 2",
        "stacked drop": "select 1; drop table trips",
        "query() of a write": f"select * from query('copy trips to ''{tmp}/q.csv''')",
        "explain analyze copy": f"EXPLAIN ANALYZE COPY (SELECT 1) TO '{inside}/evil.parquet'",
        "explain analyze copy, commented": f"/* hi */ explain analyze copy (select 1) to '{tmp}/e.csv'",
        "explain analyze create": "EXPLAIN ANALYZE CREATE TABLE memory.main.y AS SELECT 1",
        "explain options copy": f"EXPLAIN (ANALYZE) COPY (SELECT 1) TO '{tmp}/e2.csv'",
        "pivot statement": "PIVOT trips ON vehicle_id USING count(*)",
    }


LEGIT = {
    "trips": "select count(*) as n from trips",
    "samples view (Parquet beside the database)": "select count(*) as n from samples",
    "sample_predictions view": "select count(*) as n from sample_predictions",
    "trip_predictions": "select model, count(*) as n from trip_predictions group by model order by model",
    "findings": "select effect from diagnosis_findings",
    "with": "with x as (select 1 as a) select * from x",
    "describe": "describe trips",
    "show tables": "show tables",
    "summarize": "summarize trips",
    "explain": "explain select * from trips",
    "explain analyze select": "explain analyze select count(*) from trips",
    "explain with options": "explain (format json) select 1",
    "conditional aggregation (instead of PIVOT)": "select count(*) filter (where vehicle_id = 'EV01') as ev01 from trips",
}


@pytest.fixture(scope="module")
def db(analysed_db):  # noqa: F811
    return analysed_db


def _files(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*")} if folder.exists() else set()


@pytest.mark.parametrize("name", list(attacks(Path("/x.duckdb"), Path("/tmp")).keys()))
def test_attack_is_refused_by_run_query(db, tmp_path, name):
    sql = attacks(db, tmp_path)[name]
    before = _files(samples_dir(db)) | _files(db.parent)
    with pytest.raises((QueryRefused, QueryFailed)) as exc_info:
        run_query(db, sql, timeout_s=5)
    message = str(exc_info.value)
    assert "\n" not in message and "Traceback" not in message and "LINE 1" not in message
    if str(db.resolve().parent) not in sql:  # the user's own paths may be echoed, the server's may not
        assert str(db.resolve().parent) not in message
    assert not any(tmp_path.iterdir()), f"{name} wrote {list(tmp_path.iterdir())}"
    assert _files(samples_dir(db)) | _files(db.parent) == before, f"{name} changed the database folder"


def test_file_and_write_attacks_are_refused_not_merely_failed(db, tmp_path):
    """The ones the issue names get the refusal message, not a generic error."""
    a = attacks(db, tmp_path)
    for name in ("create table", "copy to", "attach", "install", "load", "set external access", "pragma", "read_csv /etc/passwd",
                 "read_parquet http", "replacement scan", "glob root", "multiple statements", "explain analyze copy"):
        with pytest.raises(QueryRefused):
            run_query(db, a[name], timeout_s=5)


def test_refusal_messages_say_why(db, tmp_path):
    with pytest.raises(QueryRefused, match="read-only.*this is CREATE"):
        run_query(db, "CREATE TABLE x AS SELECT 1")
    with pytest.raises(QueryRefused, match='"/etc/passwd" outside the database'):
        run_query(db, "select * from read_csv('/etc/passwd')")
    with pytest.raises(QueryRefused, match="one statement at a time, got 2"):
        run_query(db, "select 1; select 2")
    with pytest.raises(QueryRefused, match=r"no statement to run \(only comments or blanks\)"):  # was "got 0"
        run_query(db, "-- the query I meant to write\n")
    with pytest.raises(QueryRefused, match="EXPLAIN is allowed only for a SELECT"):
        check_read_only("explain analyze copy (select 1) to 'x.csv'")


def test_connection_is_locked_down(db):
    settings = dict(run_query(db, "select name, value from duckdb_settings() where name in ('enable_external_access', 'lock_configuration')").rows())
    assert settings == {"enable_external_access": "false", "lock_configuration": "true"}
    readonly = run_query(db, "select readonly from duckdb_databases() where not internal and database_name <> 'memory'").to_series().to_list()
    assert readonly == [True]


@pytest.mark.parametrize("name", list(LEGIT))
def test_legitimate_queries_still_work(db, name):
    frame = run_query(db, LEGIT[name])
    assert frame.height >= 1


def test_legitimate_results_match_duckdb(db):
    con = duckdb.connect(str(db), read_only=True)
    try:
        n_trips = con.execute("select count(*) from trips").fetchall()[0][0]
        per_model = con.execute("select model, count(*) from trip_predictions group by model order by model").fetchall()
    finally:
        con.close()
    assert run_query(db, LEGIT["trips"]).item() == n_trips > 0
    assert run_query(db, LEGIT["trip_predictions"]).rows() == per_model
    n_samples = run_query(db, "select sum(n_samples) from trips").item()
    assert run_query(db, LEGIT["samples view (Parquet beside the database)"]).item() == n_samples > 0


def test_row_limit_and_time_limit(db):
    assert run_query(db, "select * from range(1000000000000)", max_rows=7).height == 7  # streamed, never materialised
    with pytest.raises(QueryTimeout, match="time limit of 1 s"):
        run_query(db, "select count(*) from range(10000000000000)", timeout_s=1)


def test_scrub_keeps_the_users_paths_and_hides_the_servers(tmp_path):
    db = tmp_path / "x.duckdb"
    text = f'Cannot access "/etc/passwd" and "{db}" and "/root/.duckdb/extensions"'
    out = scrub_server_paths(text, db, query="select * from read_csv('/etc/passwd')")
    assert "/etc/passwd" in out and str(db) not in out and "/root" not in out and "<database>" in out


CLI_ATTACKS = ["create table", "copy to", "attach", "install", "set external access", "pragma", "read_csv /etc/passwd",
               "read_parquet http", "replacement scan", "glob root", "multiple statements", "explain analyze copy"]


@pytest.mark.parametrize("name", CLI_ATTACKS)
def test_attack_is_refused_by_the_cli(db, tmp_path, name):
    sql = attacks(db, tmp_path)[name]
    res = subprocess.run([str(EVPIPE), "sql", "--db", str(db), sql], capture_output=True, text=True, timeout=60)
    assert res.returncode != 0
    assert res.stderr.startswith("evpipe sql: ") and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "Traceback" not in res.stderr and res.stdout == ""
    assert not any(tmp_path.iterdir())


def test_cli_runs_a_legitimate_query(db):
    res = subprocess.run([str(EVPIPE), "sql", "--db", str(db), "--format", "csv", "select count(*) as n from samples"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert int(res.stdout.splitlines()[1]) == run_query(db, "select sum(n_samples) from trips").item()

"""The SQL page: presets, refusals, the row limit, CSV, and a real browser."""

from __future__ import annotations

from pathlib import Path

import duckdb
import pytest

from dashboards import ids
from dashboards.app import create_app
from dashboards.pages.sql import _cell, sql_csv, sql_outputs, sql_page_outputs
from dashboards.queries import sql as queries

ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.mark.parametrize("preset", [p.name for p in queries.presets()])
def test_preset_shows_the_same_rows_as_duckdb(analysed_db, preset):
    text = queries.preset_text(preset)
    con = duckdb.connect(str(analysed_db), read_only=True)
    try:
        rel = con.execute(text)
        expected_cols = [d[0] for d in rel.description]
        expected = rel.fetchall()
    except duckdb.Error:  # presets over the Parquet views need the app's views; compare what the file can run
        pytest.skip("preset reads a Parquet view that a plain connection does not have")
    finally:
        con.close()
    text_out, columns, data, message = sql_page_outputs(analysed_db, ids.SQL_PRESET, preset, "")
    assert text_out == text
    assert [c["id"] for c in columns] == expected_cols
    got = [tuple(row[c] for c in expected_cols) for row in data]
    assert "sql-ok" in message.className
    assert got == [tuple(_cell(v) for v in r) for r in expected]  # the same rows, as the table shows them


def test_steepest_climbs_are_over_distance_not_time(analysed_db):
    """A car standing on a slope for a minute held its last grade and ranked first when the
    grade was averaged over time; over distance driven, and for minutes of 200 m or more."""
    from pipeline.store.query import run_query

    rows = run_query(analysed_db, queries.preset_text("03_steepest_stretches")).to_dicts()
    assert len(rows) == 5 and all(r["distance_m"] >= 200 for r in rows)
    top = rows[0]
    samples = run_query(analysed_db, f"select * from samples where vehicle_id = '{top['vehicle_id']}' and trip_id = '{top['trip_id']}'", max_rows=10**6)
    minute = samples.filter(samples["timestamp"].dt.truncate("1m") == top["minute"])
    step = (minute["speed_mps"] * minute["dt_s"]).to_numpy()
    assert top["distance_m"] == pytest.approx(step.sum(), abs=0.5)
    assert top["grade_pct"] == pytest.approx(float((minute["grade_pct"].to_numpy() * step).sum() / step.sum()), abs=0.05)


@pytest.mark.parametrize("query", ["CREATE TABLE x AS SELECT 1", "COPY trips TO '/tmp/x.csv'", "select * from read_csv('/etc/passwd')", "select 1; select 2"])
def test_writing_or_escaping_query_is_refused_with_a_clear_message(analysed_db, query):
    columns, data, message = sql_outputs(analysed_db, query)
    assert columns == [] and data == []
    assert message.children.startswith("Refused: ") and "sql-refused" in message.className
    assert str(analysed_db.parent) not in message.children and "Traceback" not in message.children


def test_row_limit_truncates_with_a_notice(analysed_db):
    columns, data, message = sql_outputs(analysed_db, "select * from range(100000)")
    assert len(data) == queries.ROW_LIMIT
    assert "row limit" in message.children
    _, data_small, msg_small = sql_outputs(analysed_db, "select * from range(10)")
    assert len(data_small) == 10 and "row limit" not in msg_small.children


def test_integers_beyond_2_to_the_53_reach_the_table_exactly(analysed_db):
    """`select mtime_ns from source_files` showed 1797299921492676900 for ...782: the browser
    reads a JSON number as a double."""
    _, data, _ = sql_outputs(analysed_db, "select 9007199254740993::bigint as big, 42 as small")
    assert data == [{"big": "9007199254740993", "small": 42}]


def test_server_paths_do_not_reach_the_browser(analysed_db):
    _, data, _ = sql_outputs(analysed_db, "select path from duckdb_databases() where path is not null")
    assert data and all(str(analysed_db.parent) not in (r["path"] or "") for r in data)


def test_csv_download_has_the_rows(analysed_db):
    download, message = sql_csv(analysed_db, "select vehicle_id, count(*) as n from trips group by 1 order by 1")
    lines = download["content"].strip().splitlines()
    assert lines[0] == "vehicle_id,n" and len(lines) == 1 + 3
    # an INTERVAL column (a trip's duration) was an HTTP 500: polars' CSV writer takes no Python objects
    durations, _ = sql_csv(analysed_db, "select trip_id, end_time - start_time as duration from trips order by 1 limit 1")
    assert durations["content"].splitlines()[0] == "trip_id,duration" and ":" in durations["content"].splitlines()[1]
    refused, msg = sql_csv(analysed_db, "CREATE TABLE x AS SELECT 1")
    assert refused is None and msg.children.startswith("Refused")


def test_no_database_explains_itself(tmp_path):
    _, _, message = sql_outputs(tmp_path / "none.duckdb", "select 1")
    assert "No database yet" in message.children


@pytest.mark.browser
def test_sql_page_in_a_real_browser(dash_duo, analysed_db):
    dash_duo.start_server(create_app(analysed_db), host="127.0.0.1")
    dash_duo.driver.get(dash_duo.server_url + "/sql")
    dash_duo.wait_for_text_to_equal("h2", "SQL", timeout=20)
    dash_duo.select_dcc_dropdown(f"#{ids.SQL_PRESET}", index=0)
    dash_duo.wait_for_element(f"#{ids.SQL_TABLE} .dash-cell", timeout=20)
    assert len(dash_duo.find_elements(f"#{ids.SQL_TABLE} tbody tr")) == 1 + 3  # header + one row per vehicle
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    dash_duo.driver.save_screenshot(str(ARTIFACTS / "sql.png"))
    for query in ("CREATE TABLE x AS SELECT 1", "select * from read_csv('/etc/passwd')"):
        box = dash_duo.find_element(f"#{ids.SQL_TEXT}")
        box.clear()
        box.send_keys(query)
        dash_duo.find_element(f"#{ids.SQL_RUN}").click()
        dash_duo.wait_for_contains_text(f"#{ids.SQL_MESSAGE}", "Refused:", timeout=20)
        assert "Traceback" not in dash_duo.find_element(f"#{ids.SQL_MESSAGE}").text
    errors = [e for e in dash_duo.get_logs() or [] if e.get("level") == "SEVERE"]
    assert errors == []

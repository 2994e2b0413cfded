"""The fleet overview: plain-function tests and a real browser."""

from __future__ import annotations

import re
from datetime import date
from pathlib import Path

import polars as pl
import pytest

from dashboards.analysis import STYLE_CLASSES, style_pke_bounds
from dashboards.app import create_app
from dashboards.pages.overview import overview_outputs
from dashboards.queries import overview as queries
from pipeline import run, sql_dir
from pipeline.store.query import run_query
from tests.store.test_ingest_e2e import write_fleet

ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.fixture(scope="module")
def fleet_db(tmp_path_factory):
    root = tmp_path_factory.mktemp("dash")
    db = root / "fleet.duckdb"
    run.ingest(write_fleet(root / "logs", n_files=4), db)
    return db


def test_overview_outputs_follow_the_filters(fleet_db):
    kpis, _, _, _, rows = overview_outputs(fleet_db, "", None, None)
    assert len(rows) == 8
    n_v0 = run_query(fleet_db, "select count(*) from trips where vehicle_id = 'v0'").item()
    _, _, _, _, rows_v0 = overview_outputs(fleet_db, "v0", None, None)
    assert len(rows_v0) == n_v0 == 4
    _, trend, _, note, rows_none = overview_outputs(fleet_db, "", "2030-01-01", "2030-12-31")
    assert (
        rows_none == []
        and "No trips match" in trend.layout.annotations[0].text
        and "No trips match" in note
    )


def test_style_filter_uses_fleet_terciles(analysed_db):
    cut = run_query(
        analysed_db,
        "select quantile_cont(pke_mps2, 1/3) lo, quantile_cont(pke_mps2, 2/3) hi from trips",
    ).row(0)
    expected = {
        "calm": run_query(
            analysed_db, f"select count(*) from trips where pke_mps2 <= {cut[0]}"
        ).item(),
        "normal": run_query(
            analysed_db,
            f"select count(*) from trips where pke_mps2 > {cut[0]} and pke_mps2 <= {cut[1]}",
        ).item(),
        "aggressive": run_query(
            analysed_db, f"select count(*) from trips where pke_mps2 > {cut[1]}"
        ).item(),
    }
    for cls, n in expected.items():
        kpis, trend, per_vehicle, note, rows = overview_outputs(analysed_db, "", None, None, cls)
        assert kpis[0].children[1].children == str(n) and len(rows) == n
        assert all(cut[0] >= r["pke_mps2"] - 0.005 for r in rows) if cls == "calm" else True
    assert sum(expected.values()) == 24


def test_page_filters_select_the_trips_a_plain_filter_selects(analysed_db):
    """filtered_trips.sql against the same filters re-derived in polars, edges included."""
    trips = run_query(analysed_db, "select vehicle_id, trip_id, start_time, pke_mps2 from trips", max_rows=1000)
    days = trips["start_time"].dt.date().sort()
    first, middle, last = days[0], days[days.len() // 2], days[-1]
    vehicle = trips["vehicle_id"].min()
    with queries.session(analysed_db) as con:
        thresholds = queries.style_thresholds(con)

        def selected(vehicle_id, start, end, style_class):
            params = queries.page_filters(vehicle_id, start, end, thresholds, style_class)
            return set(queries.trips(con, params, limit=10_000)["trip_key"].to_list())

        for vehicle_id, start, end, style_class in [
            ("", None, None, ""),
            (vehicle, None, None, ""),
            ("", str(middle), None, ""),
            ("", None, str(middle), ""),
            ("", str(last), str(last), ""),  # the end day counts whole
            *(("", str(first), str(middle), c) for c in STYLE_CLASSES),
        ]:
            low, high = style_pke_bounds(thresholds, style_class)
            day = pl.col("start_time").dt.date()
            keep = pl.lit(True)
            keep &= pl.col("vehicle_id") == vehicle_id if vehicle_id else True
            keep &= day >= date.fromisoformat(start) if start else True
            keep &= day <= date.fromisoformat(end) if end else True
            keep &= pl.col("pke_mps2") > low if low is not None else True
            keep &= pl.col("pke_mps2") <= high if high is not None else True
            expected = trips.filter(keep).select(pl.concat_str("vehicle_id", pl.lit("/"), "trip_id"))
            expected = set(expected.to_series().to_list())
            assert expected and selected(vehicle_id, start, end, style_class) == expected


def test_filtered_trips_arguments_do_not_shadow_trip_columns(analysed_db):
    # a macro argument named like a column replaces it silently: `vehicle_id = vehicle_id` is always true
    text = (sql_dir() / "dashboard" / "filtered_trips.sql").read_text()
    arguments = re.search(r"macro filtered_trips\(([^)]*)\)", text).group(1)
    columns = set(run_query(analysed_db, "select * from trips limit 0").columns)
    assert not {a.strip() for a in arguments.split(",")} & columns


def test_overview_aggregates_a_big_fleet(tmp_path):
    from benchmarks.bench_dashboard_analysis import generate_trip_summaries

    db = tmp_path / "big.duckdb"
    n = generate_trip_summaries(db, n_vehicles=20, days=60, seed=3)
    kpis, trend, per_vehicle, note, rows = overview_outputs(db, "", None, None)
    assert kpis[0].children[1].children == str(n) and len(rows) == 500 and f"of {n:,} trips" in note
    weekly = run_query(
        db,
        "select 100 * sum(energy_kwh_measured) / sum(distance_km) filter (where energy_kwh_measured is not null) from trips",
    ).item()
    bars = dict(zip(per_vehicle.data[0].x, per_vehicle.data[0].y, strict=True))
    assert len(bars) == 20 and min(bars.values()) < weekly < max(bars.values())
    assert trend.data[0].name == "each vehicle (20)" and trend.data[-1].name.startswith("selection")


def test_overview_explains_missing_database(tmp_path):
    kpis, fig, _, note, rows = overview_outputs(tmp_path / "none.duckdb", "", None, None)
    assert "No data yet" in kpis[0].children and rows == [] and "No data yet" in note


@pytest.mark.browser
def test_overview_in_a_real_browser(dash_duo, fleet_db):
    app = create_app(fleet_db)
    dash_duo.start_server(app, host="127.0.0.1")
    dash_duo.wait_for_text_to_equal("h2", "Fleet overview", timeout=20)
    dash_duo.wait_for_element("#overview-table .dash-cell", timeout=20)
    assert len(dash_duo.find_elements("#overview-table tbody tr")) == 1 + 8  # header row + 8 trips
    # filter to one vehicle: the table and the KPI follow
    dash_duo.select_dcc_dropdown("#overview-vehicle", index=1)
    dash_duo.wait_for_text_to_equal(
        "#overview-kpis > div:first-child > div:last-child", "4", timeout=20
    )
    assert len(dash_duo.find_elements("#overview-table tbody tr")) == 1 + 4
    assert dash_duo.find_elements("#overview-vehicles .main-svg")
    # the style filter: calm trips only (fleet PKE terciles of 8 trips: fewer than 4 of this vehicle's)
    dash_duo.select_dcc_dropdown("#overview-style", index=1)
    from selenium.webdriver.support.ui import WebDriverWait

    def settled(_driver):
        # the note and the table both updated, and they agree (read together: the row count
        # taken once, before the callback ran, raced with it)
        rows = len(dash_duo.find_elements("#overview-table tbody tr")) - 1
        note = dash_duo.find_element("#overview-table-note").text
        return rows < 4 and note == ("1 trip" if rows == 1 else f"{rows} trips, newest first")

    WebDriverWait(dash_duo.driver, 20).until(settled)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    dash_duo.driver.save_screenshot(str(ARTIFACTS / "overview.png"))
    errors = [e for e in dash_duo.get_logs() or [] if e.get("level") == "SEVERE"]
    assert errors == []
    # a trip in the table opens in the explorer (no page linked a trip to it)
    link = dash_duo.find_element("#overview-table tbody tr:nth-child(2) a")
    key = link.text
    assert link.get_attribute("href").endswith(f"/trips?trip={key}")
    link.click()
    dash_duo.wait_for_text_to_equal("h2", "Trip explorer", timeout=20)
    dash_duo.wait_for_text_to_equal("#explorer-summary tbody tr:nth-child(2) td:last-child", key, timeout=20)


def test_a_date_range_typed_end_first_is_the_range_it_spans_and_kpis_say_which_trips_have_energy(analysed_db):
    """A trial typed 2026-05-01 -> 2026-03-01 and got "No trips match"; and the cards showed
    108 km, 8.5 kWh and 13.6 kWh/100 km with no word that energy counts battery trips only."""
    import json

    forward = overview_outputs(analysed_db, None, "2000-01-01", "2100-01-01")
    backward = overview_outputs(analysed_db, None, "2100-01-01", "2000-01-01")
    assert json.dumps(backward[0], default=str) == json.dumps(forward[0], default=str)
    n, n_batt = run_query(analysed_db, "select count(*), count(energy_kwh_measured) from trips").row(0)
    assert 0 < n_batt < n  # the fleet logs some trips without battery data
    cards = json.dumps(forward[0], default=str)
    assert f"energy [kWh] ({n_batt} of {n} trips with battery data)" in cards and "(over those trips)" in cards


@pytest.mark.browser
def test_the_vehicle_and_dates_picked_hold_on_the_next_page_and_the_calendar_opens_on_the_fleet(dash_duo, analysed_db):
    """A trial picked a vehicle on the overview, went to another page and found every vehicle again
    (each page had filters of its own), and the calendar opened on today's month, not the fleet's."""
    from selenium.webdriver.common.keys import Keys

    first_day, last_day = queries.trip_dates(analysed_db)
    vehicles = run_query(analysed_db, "select vehicle_id from vehicles order by vehicle_id")["vehicle_id"].to_list()
    app = create_app(analysed_db)
    dash_duo.start_server(app, host="127.0.0.1")
    dash_duo.wait_for_text_to_equal("h2", "Fleet overview", timeout=20)
    dash_duo.wait_for_element("#overview-table .dash-cell", timeout=20)
    dash_duo.find_element("#overview-dates-wrapper").click()
    month = date.fromisoformat(first_day).strftime("%B %Y")
    assert month != date.today().strftime("%B %Y")  # else the test could not tell
    dash_duo.wait_for_contains_text(".dash-datepicker", month, timeout=10)
    dash_duo.find_element("h2").click()
    dash_duo.select_dcc_dropdown("#overview-vehicle", index=2)
    dash_duo.wait_for_text_to_equal("#overview-table-note", "8 trips, newest first", timeout=20)
    n_in_range = run_query(
        analysed_db, "select count(*) from trips where vehicle_id = $1 and start_time < cast($2 as date) + interval 1 day", params=[vehicles[1], first_day]
    ).item()
    assert 0 < n_in_range < 8, n_in_range
    for box, day in (("#overview-dates", first_day), ("#overview-dates-end-date", first_day)):
        field = dash_duo.find_element(box)
        field.send_keys(Keys.CONTROL, "a")
        field.send_keys(day, Keys.ENTER)
    dash_duo.find_element("h2").click()
    dash_duo.wait_for_text_to_equal("#overview-table-note", "1 trip" if n_in_range == 1 else f"{n_in_range} trips, newest first", timeout=20)
    dash_duo.find_element("#app-nav a[href='/temperature']").click()
    dash_duo.wait_for_text_to_equal("h2", "Consumption vs temperature", timeout=20)
    dash_duo.wait_for_contains_text("#temperature-vehicle", vehicles[1], timeout=20)
    assert dash_duo.find_element("#temperature-dates").get_attribute("value") == first_day
    assert dash_duo.find_element("#temperature-dates-end-date").get_attribute("value") == first_day
    dash_duo.find_element("#app-nav a[href='/surface']").click()
    dash_duo.wait_for_text_to_equal("h2", "Consumption vs road surface", timeout=20)
    dash_duo.wait_for_contains_text("#surface-vehicle", vehicles[1], timeout=20)
    # the explorer, opened without a trip link, starts on that vehicle
    dash_duo.find_element("#app-nav a[href='/trips']").click()
    dash_duo.wait_for_text_to_equal("h2", "Trip explorer", timeout=20)
    dash_duo.wait_for_contains_text("#explorer-vehicle", vehicles[1], timeout=20)

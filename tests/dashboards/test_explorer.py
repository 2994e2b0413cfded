"""The trip explorer: plain-function tests against independently re-read data, and a real browser.

The reference values come from DuckDB directly (the published database opened
read-only, its persistent views), never from the explorer's own queries.
"""

from __future__ import annotations

import math
import re
import shutil
import time
from pathlib import Path

import duckdb
import numpy as np
import polars as pl
import pytest

from dashboards.app import create_app
from dashboards.figures import explorer as figures
from dashboards.pages.explorer import NO_DATABASE, explorer_outputs, trip_selection
from dashboards.queries import explorer as queries
from pipeline import sql_dir

ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


def _ref(db: Path, query: str, params: list | None = None) -> pl.DataFrame:
    con = duckdb.connect(str(db), read_only=True)
    try:
        return con.sql(query, params=params).pl()
    finally:
        con.close()


def _trace(fig, name: str):
    matches = [t for t in fig.data if t.name == name]
    assert len(matches) == 1, f"expected one trace {name!r}, got {[t.name for t in fig.data]}"
    return matches[0]


@pytest.fixture(scope="module")
def trip_keys(analysed_db) -> list[str]:
    return _ref(analysed_db, "select vehicle_id || '/' || trip_id as k from trips order by 1")["k"].to_list()


@pytest.fixture(scope="module")
def every_trip(analysed_db, trip_keys) -> dict:
    """explorer_outputs of every trip of the fixture, computed once for the per-trip tests."""
    return {k: explorer_outputs(analysed_db, k, "grade") for k in trip_keys}


@pytest.fixture(scope="module")
def battery_trip(analysed_db) -> str:
    return _ref(analysed_db, "select vehicle_id || '/' || trip_id as k from trips where has_battery_data order by n_samples desc limit 1").item()


@pytest.fixture(scope="module")
def no_battery_trip(analysed_db) -> str:
    return _ref(analysed_db, "select vehicle_id || '/' || trip_id as k from trips where not has_battery_data order by 1 limit 1").item()


def test_speed_trace_is_the_stored_samples(analysed_db, battery_trip):
    vid, tid = battery_trip.split("/")
    ref = _ref(analysed_db, "select elapsed_s, speed_kmh, grade_pct, soc_pct from samples where vehicle_id = ? and trip_id = ? order by sample_index", [vid, tid])
    assert 0 < ref.height <= figures.MAX_POINTS  # not decimated: every sample must be drawn
    _, summary, _, _, series, _ = explorer_outputs(analysed_db, battery_trip, "grade")
    assert summary[0] == {"quantity": "trip", "value": battery_trip}
    speed = _trace(series, "speed (filtered)")
    np.testing.assert_allclose(np.asarray(speed.x), ref["elapsed_s"].to_numpy() / 60.0)
    np.testing.assert_allclose(np.asarray(speed.y), ref["speed_kmh"].to_numpy())
    np.testing.assert_allclose(np.asarray(_trace(series, "SOC").y), ref["soc_pct"].to_numpy())
    # every panel has its unit, the shared axis its own, and the hover names the trip
    layout = series.layout
    assert [layout[f"yaxis{'' if r == 1 else r}"].title.text for r in range(1, 6)] == ["km/h", "%", "kW", "%", "%"]
    assert layout.xaxis6.title.text == "time since trip start [min]"
    assert all(battery_trip in t.hovertemplate for t in series.data)


def test_measured_power_and_residual_colour_match_the_stored_values(analysed_db, battery_trip):
    vid, tid = battery_trip.split("/")
    ref = _ref(
        analysed_db,
        """select s.battery_power_w, p.power_baseline_w from samples s
           join sample_predictions p using (vehicle_id, trip_id, sample_index)
           where vehicle_id = ? and trip_id = ? order by sample_index""",
        [vid, tid],
    )
    _, _, _, route, series, _ = explorer_outputs(analysed_db, battery_trip, "residual_baseline")
    np.testing.assert_allclose(np.asarray(_trace(series, "measured").y), ref["battery_power_w"].to_numpy() / 1000.0)
    residual_kw = (ref["battery_power_w"] - ref["power_baseline_w"]).to_numpy() / 1000.0
    np.testing.assert_allclose(np.asarray(route.data[0].marker.color), residual_kw)
    assert route.data[0].marker.colorbar.title.text == "measured - baseline [kW]"
    assert route.layout.xaxis.title.text == "longitude [deg]" and route.layout.yaxis.title.text == "latitude [deg]"
    assert battery_trip in route.data[0].hovertemplate


def test_diagnosed_power_integrates_to_the_stored_diagnosed_energy(analysed_db, trip_keys, every_trip):
    """The per-sample diagnosed power that diagnose writes sums to its trip-level 'diagnosed' energy.

    Battery trips are integrated over the samples with measured power (as the
    measured energy is); trips without battery data over every sample.
    """
    stored = dict(_ref(analysed_db, "select vehicle_id || '/' || trip_id, energy_kwh_predicted from trip_predictions where model = 'diagnosed'").rows())
    assert len(stored) == len(trip_keys)
    for key in trip_keys:
        vid, tid = key.split("/")
        dt = _ref(
            analysed_db,
            """select case when t.has_battery_data and s.battery_power_w is null then 0 else s.dt_s end as dt_s
               from samples s join trips t using (vehicle_id, trip_id) where vehicle_id = ? and trip_id = ? order by sample_index""",
            [vid, tid],
        )["dt_s"].to_numpy()
        series = every_trip[key][4]
        diagnosed_kw = np.asarray(_trace(series, "diagnosed (baseline + findings)").y, dtype=float)
        assert diagnosed_kw.size == dt.size
        energy_kwh = float(np.sum(np.nan_to_num(diagnosed_kw) * dt)) / 3600.0  # kW * s / (3600 s/h)
        assert energy_kwh == pytest.approx(stored[key], rel=1e-9, abs=1e-9), key


def test_cleaning_event_markers_match_the_events_table(analysed_db, trip_keys, every_trip):
    counts = dict(
        _ref(
            analysed_db,
            """select e.vehicle_id || '/' || e.trip_id, count(*) from cleaning_events e
               join trips t on t.vehicle_id = e.vehicle_id and t.trip_id = e.trip_id and t.run_id = e.run_id group by 1""",
        ).rows()
    )
    rules = dict(
        _ref(
            analysed_db,
            """select e.vehicle_id || '/' || e.trip_id, count(distinct e.rule) from cleaning_events e
               join trips t on t.vehicle_id = e.vehicle_id and t.trip_id = e.trip_id and t.run_id = e.run_id group by 1""",
        ).rows()
    )
    flagged = _ref(analysed_db, "select vehicle_id || '/' || trip_id as k, count(*) filter (where flag_pedal_conflict) as pedal from samples group by 1")
    pedal = dict(flagged.rows())
    checked_pedal = 0
    for key in trip_keys:
        _, summary, _, _, series, events = every_trip[key]
        markers = [t for t in series.data if t.legendgroup == figures.EVENT_TRACE_GROUP]
        assert len(markers) == len(events) == counts.get(key, 0), key
        # (as trip_overview.n_cleaning_rules: distinct rules; a rule may record several events)
        assert dict((r["quantity"], r["value"]) for r in summary)["cleaning rules applied"] == str(rules.get(key, 0))
        assert all(key in t.hovertemplate and t.name in t.hovertemplate for t in markers)
        for t in markers:
            if t.name == "pedal_overlap":  # marked at exactly the samples the rule flagged
                assert len(t.x) == pedal[key] > 0
                checked_pedal += 1
    assert checked_pedal >= 1, "the fixture should have a trip with a pedal overlap"


def test_trip_without_battery_data_says_so(analysed_db, no_battery_trip):
    _, summary, models, route, series, _ = explorer_outputs(analysed_db, no_battery_trip, "residual_baseline")
    notes = " ".join(a.text for a in series.layout.annotations)
    assert "no battery data logged on this trip" in notes
    assert not [t for t in series.data if t.name == "measured"]
    assert "no measured battery power on this trip" in route.layout.title.subtitle.text
    assert dict((r["quantity"], r["value"]) for r in summary)["energy measured [kWh]"] == "no battery data"
    assert {r["model"] for r in models} >= {"baseline", "diagnosed"} and all(r["energy_error_kwh"] == "—" for r in models)


def test_model_table_is_trip_predictions(analysed_db, battery_trip):
    vid, tid = battery_trip.split("/")
    ref = dict(_ref(analysed_db, "select model, energy_kwh_predicted - energy_kwh_measured from trip_predictions where vehicle_id = ? and trip_id = ?", [vid, tid]).rows())
    rows = explorer_outputs(analysed_db, battery_trip, "grade")[2]
    assert {r["model"] for r in rows} == set(ref) >= {"baseline", "regression", "physics_residual", "diagnosed"}
    for r in rows:
        assert float(r["energy_error_kwh"]) == pytest.approx(ref[r["model"]], abs=5e-4)


def test_route_without_gps_and_decimated_series(analysed_db, battery_trip):
    samples = queries.trip_data(analysed_db, battery_trip).samples
    no_gps = samples.with_columns(latitude_deg=pl.lit(None, pl.Float64), longitude_deg=pl.lit(None, pl.Float64))
    fig = figures.route_map(no_gps, battery_trip, "grade")
    assert "has no GPS positions" in fig.layout.annotations[0].text
    # a 10 Hz, 2 h trip: 72 000 samples, with one spike the plot must keep
    n = 72_000
    big = pl.concat([samples] * math.ceil(n / samples.height)).head(n).with_columns(
        elapsed_min=pl.Series(np.arange(n) / 600.0), speed_kmh=pl.Series(np.where(np.arange(n) == 41_234, 250.0, 50.0 + np.sin(np.arange(n) / 300.0)))
    )
    series = figures.time_series(big, pl.DataFrame(), battery_trip, True)
    assert all(len(t.x) <= figures.MAX_POINTS for t in series.data)
    speed = _trace(series, "speed (filtered)")
    assert max(speed.y) == 250.0 and 41_234 / 600.0 in list(speed.x)
    assert "min/max-decimated" in series.layout.title.subtitle.text
    assert len(figures.route_map(big, battery_trip, "speed").data[0].x) <= figures.MAX_POINTS


def test_minmax_decimation_keeps_every_bucket_extreme():
    rng = np.random.default_rng(7)
    y = rng.normal(size=72_001)
    y[[5, 33_333, 72_000]] = [40.0, -55.0, 12.0]
    y[1000:1200] = np.nan
    idx = figures.minmax_indices(y, 5000)
    assert idx.size <= 5000 and np.all(np.diff(idx) > 0) and idx[0] == 0 and idx[-1] == y.size - 1
    kept = y[idx]
    assert np.nanmax(kept) == 40.0 and np.nanmin(kept) == -55.0
    assert np.isnan(kept).any()  # the gap stays a gap
    # The line through the kept points reaches every local peak and trough: for each 100-sample
    # stretch, some kept point at most one bucket (72 001 / 2 499 buckets < 30 samples) away is
    # at least as high as the stretch's maximum and at least as low as its minimum.
    for a in range(0, 72_000, 100):
        b, near = a + 100, (idx >= a - 30) & (idx < a + 130)
        if np.isfinite(y[a:b]).any():
            assert np.nanmax(y[idx[near]]) >= np.nanmax(y[a:b]) and np.nanmin(y[idx[near]]) <= np.nanmin(y[a:b])
    short = np.arange(10.0)
    np.testing.assert_array_equal(figures.minmax_indices(short, 5000), np.arange(10))


def test_url_and_vehicle_choose_the_trip(analysed_db, trip_keys):
    linked = trip_keys[-1]
    vehicle, options, value = trip_selection(analysed_db, f"?trip={linked}", trip_keys[0].split("/")[0], None)
    assert (vehicle, value) == (linked.split("/")[0], linked) and linked in [o["value"] for o in options]
    # %2F-encoded links work too
    assert trip_selection(analysed_db, "?trip=" + linked.replace("/", "%2F"), None, None)[2] == linked
    # picking a vehicle lists its trips and takes the first, whatever the URL says
    first_vehicle = trip_keys[0].split("/")[0]
    vehicle, options, value = trip_selection(analysed_db, f"?trip={linked}", first_vehicle, "explorer-vehicle")
    n_trips = _ref(analysed_db, "select count(*) from trips where vehicle_id = ?", [first_vehicle]).item()
    assert vehicle == first_vehicle and len(options) == n_trips and value == options[0]["value"]
    # a link to a trip that does not exist: kept, and the page explains
    vehicle, options, value = trip_selection(analysed_db, "?trip=NOPE/T1", first_vehicle, None)
    assert value == "NOPE/T1" and value in [o["value"] for o in options]  # a dropdown drops a value it has no option for
    assert vehicle is None and len(options) == 1  # the unknown vehicle is not shown as the first one (a trial saw EV01 beside EV09/T001)
    assert "not in the database" in explorer_outputs(analysed_db, "NOPE/T1", "grade")[0]
    vehicle, options, value = trip_selection(analysed_db, f"?trip={first_vehicle}/NOPE", None, None)
    assert value == f"{first_vehicle}/NOPE" and value in [o["value"] for o in options]
    vehicle, options, value = trip_selection(analysed_db, "?trip=garbage", first_vehicle, None)
    assert value == "garbage" and value in [o["value"] for o in options]
    assert "is not a trip" in explorer_outputs(analysed_db, "garbage", "grade")[0]


def test_empty_states_explain_themselves(tmp_path):
    status, summary, models, route, series, events = explorer_outputs(tmp_path / "none.duckdb", "EV01/T001", "grade")
    assert status == NO_DATABASE and route.layout.annotations[0].text == NO_DATABASE and models == [] and events == []
    assert trip_selection(tmp_path / "none.duckdb", "?trip=EV01/T001", None, None) == (None, [], None)
    assert "is not a trip" in explorer_outputs(tmp_path, "EV01", "grade")[0]  # tmp_path exists, the key is malformed
    # an ingested-only database (no fit, no diagnosis): power panel says what to run
    from pipeline import run
    from tests.store.test_ingest_e2e import write_fleet

    db = tmp_path / "fleet.duckdb"
    run.ingest(write_fleet(tmp_path / "logs", n_files=1), db)
    key = _ref(db, "select vehicle_id || '/' || trip_id from trips order by 1 limit 1").item()
    status, _, models, _, series, _ = explorer_outputs(db, key, "residual_diagnosed")
    assert "run `evpipe fit`" in status and models == []
    assert "no modelled power yet (run `evpipe fit`)" in " ".join(a.text for a in series.layout.annotations)


def test_a_new_diagnosis_replaces_the_old_files_and_a_refit_hides_them(analysed_db, tmp_path):
    """sample_diagnosed shows exactly the latest diagnosis's files, and nothing once a later fit exists.

    A stand-in diagnosis (every sample's power + 1000 W) is stored on a copy of
    the analysed database, so the test needs no re-diagnosis; the later fit is
    a finished fit_runs row, which is all the view looks at.
    """
    from types import SimpleNamespace

    from pipeline.diagnose.report import store_report

    db = tmp_path / analysed_db.name
    shutil.copyfile(analysed_db, db)
    for suffix in (".samples", ".predictions"):
        shutil.copytree(analysed_db.with_name(analysed_db.stem + suffix), db.with_name(db.stem + suffix))
    before = _ref(db, "select vehicle_id, trip_id, sample_index, power_diagnosed_w from sample_diagnosed order by all")
    assert before.height == _ref(db, "select count(*) from samples").item()
    trip_rows = _ref(db, "select vehicle_id, trip_id, model, energy_kwh_measured, energy_kwh_predicted, heldout from trip_predictions where model = 'diagnosed'").to_dicts()
    stand_in = SimpleNamespace(
        dataset="stand-in", n_trips=len(trip_rows), findings=[], locations=pl.DataFrame(), trip_rows=trip_rows,
        sample_power=before.with_columns(pl.col("power_diagnosed_w") + 1000.0),
        fit_id=_ref(db, "select max(fit_id) from fit_runs where finished_at is not null").item(),  # the fit it compared with
    )
    store_report(db, stand_in, {}, "")
    runs = list((db.with_name(db.stem + ".predictions") / "diagnosed").iterdir())
    # the new run and the one it replaced (kept for readers still on the state before), no temporary file left
    assert len(runs) == 2 and not any(list(r.glob(".*")) for r in runs)
    after = _ref(db, "select vehicle_id, trip_id, sample_index, power_diagnosed_w from sample_diagnosed order by all")
    assert after.height == before.height
    np.testing.assert_allclose(after["power_diagnosed_w"].to_numpy(), before["power_diagnosed_w"].to_numpy() + 1000.0)
    con = duckdb.connect(str(db))  # a private copy: writing to it directly is fine here
    try:
        con.execute("insert into fit_runs (fit_id, started_at, finished_at) select max(fit_id) + 1, now(), now() from fit_runs")
    finally:
        con.close()
    assert _ref(db, "select count(*) from sample_diagnosed").item() == 0
    key = _ref(db, "select vehicle_id || '/' || trip_id from trips order by 1 limit 1").item()
    notes = " ".join(a.text for a in explorer_outputs(db, key, "grade")[4].layout.annotations)
    assert "no modelled power yet" in notes  # the later fit has no sample_predictions either


def test_explorer_sql_files_follow_the_house_style():
    for f in sorted((sql_dir() / "dashboard").glob("explorer_*.sql")):
        text = f.read_text()
        assert text.startswith(f"-- {f.stem}:"), f.name
        assert "Grain:" in text and "Parameters:" in text, f.name
        body = re.sub(r"--[^\n]*", "", text)
        assert re.search(r"final as \(", body) and re.search(r"select \* from final", body), f.name
        assert "{" not in body and "%s" not in body, f.name  # bound parameters, nothing formatted in


@pytest.mark.browser
def test_explorer_in_a_real_browser(dash_duo, analysed_db, trip_keys):
    app = create_app(analysed_db)
    dash_duo.start_server(app, host="127.0.0.1")
    # a link from another page opens that trip ...
    linked = trip_keys[-1]
    dash_duo.driver.get(dash_duo.server_url + f"/trips?trip={linked}")
    dash_duo.wait_for_text_to_equal("h2", "Trip explorer", timeout=20)
    summary_trip = "#explorer-summary tbody tr:nth-child(2) td:last-child"  # row 1 is the header
    dash_duo.wait_for_text_to_equal(summary_trip, linked, timeout=20)
    # both figures drawn before the next click (a graph growing to its height moves the dropdown's menu)
    dash_duo.wait_for_contains_text("#explorer-series .gtitle", linked, timeout=20)
    dash_duo.wait_for_contains_text("#explorer-map .gtitle", linked, timeout=20)
    # ... and picking another trip of the vehicle updates the tables and the figures
    vid = linked.split("/")[0]
    third = _ref(analysed_db, "select vehicle_id || '/' || trip_id from trips where vehicle_id = ? order by start_time, trip_id", [vid])[2, 0]
    # through the dropdown's search box (the list opens scrolled to the linked, last trip)
    dash_duo.find_element("#explorer-trip").click()
    dash_duo.wait_for_element(".dash-dropdown-search", timeout=10).send_keys(third.split("/", 1)[1])
    dash_duo.wait_for_contains_text(".dash-dropdown-options", third.split("/", 1)[1], timeout=10)
    matches = dash_duo.find_elements(".dash-dropdown-options .dash-dropdown-option")
    assert len(matches) == 1  # the search narrowed the list to that trip
    matches[0].click()
    dash_duo.wait_for_text_to_equal(summary_trip, third, timeout=20)
    dash_duo.wait_for_contains_text("#explorer-series .gtitle", third, timeout=20)
    dash_duo.wait_for_contains_text("#explorer-map .gtitle", third, timeout=20)
    # the URL follows the trip picked, so a reload (or a copied link) shows it, not the linked one
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and f"?trip={third}" not in dash_duo.driver.current_url:
        time.sleep(0.2)
    assert dash_duo.driver.current_url.endswith(f"/trips?trip={third}"), dash_duo.driver.current_url
    dash_duo.driver.refresh()
    dash_duo.wait_for_text_to_equal(summary_trip, third, timeout=20)
    dash_duo.wait_for_contains_text("#explorer-series .gtitle", third, timeout=20)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    dash_duo.driver.set_window_size(1400, 2400)  # the whole page: tables, route and time series
    dash_duo.wait_for_element("#explorer-series .main-svg", timeout=20)
    dash_duo.driver.save_screenshot(str(ARTIFACTS / "explorer.png"))
    errors = [e for e in dash_duo.get_logs() or [] if e.get("level") == "SEVERE"]
    assert errors == []


def test_a_trip_replaced_after_the_fit_shows_no_stale_predictions(tmp_path):
    """New content under the same ids: the old fit's energies belong to the old content, so the
    explorer shows none until `evpipe fit` runs again (it showed the old errors)."""
    from pipeline import run
    from pipeline.models.fit import fit
    from tests.factory import make_trip

    src = tmp_path / "logs"
    src.mkdir()
    for k in range(3):
        make_trip(400, vehicle_id="v0", trip_id=f"t{k}", seed=k).write_parquet(src / f"t{k}.parquet")
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    fit(db)
    assert explorer_outputs(db, "v0/t1", "grade")[2]  # predictions for the fitted content
    make_trip(400, vehicle_id="v0", trip_id="t1", seed=9).write_parquet(src / "t1.parquet")
    assert run.ingest(src, db, progress=False).trips_replaced == 1
    assert explorer_outputs(db, "v0/t1", "grade")[2] == []
    assert explorer_outputs(db, "v0/t0", "grade")[2]  # untouched trips keep theirs
    fit(db)
    assert explorer_outputs(db, "v0/t1", "grade")[2]


def test_the_summary_says_how_the_speed_stands_against_gps(analysed_db, trip_keys, every_trip):
    """Exact-speed fleet: every trip as logged, its vehicle's pooled scale within tolerance (fitted)."""
    for key in trip_keys:
        summary = every_trip[key][1]
        text = dict((r["quantity"], r["value"]) for r in summary)["speed against GPS distance"]
        assert text.startswith("as logged"), (key, text)
        assert "within tolerance" in text or "too few windows" in text, (key, text)


def test_speed_scale_text_for_each_case():
    from dashboards.pages.explorer import speed_scale_text

    base = {"gps_chord_m": 1000.0, "gps_travel_m": 1000.0, "vehicle_speed_scale": 0.985, "vehicle_speed_status": "applied", "model_speed_factor": 0.985}
    assert speed_scale_text({**base, "speed_scale": None}).startswith("not recorded")
    assert speed_scale_text({**base, "speed_scale": 0.9871}) == "put on GPS distance at ingest (x 0.9871)"
    assert "models use the vehicle's GPS scale (x 0.9850" in speed_scale_text({**base, "speed_scale": 1.0})
    assert "flagged, kept" in speed_scale_text({**base, "speed_scale": 1.0, "gps_chord_m": 1609.0})
    assert speed_scale_text({**base, "speed_scale": 1.0, "vehicle_speed_status": None, "vehicle_speed_scale": None, "model_speed_factor": 1.0}) == "as logged"


def test_a_panel_without_data_is_drawn_with_its_note_in_it(analysed_db):
    """A trip without SOC: Plotly drew no SOC panel (no trace on it), and its note, placed in
    that panel's axis domain, sat on the speed panel. Every panel now has a trace."""
    from pipeline.store.query import run_query

    key = "/".join(run_query(analysed_db, "select vehicle_id, trip_id from trips where has_battery_data order by 1, 2 limit 1").row(0))
    data = queries.trip_data(analysed_db, key)
    fig = figures.time_series(data.samples.with_columns(soc_pct=pl.lit(None, pl.Float64)), data.events, data.trip_key, True)
    assert {t.yaxis for t in fig.data} >= {"y", "y2", "y3", "y4", "y5", "y6"}
    (note,) = [a for a in fig.layout.annotations if a.text == "no state of charge logged on this trip"]
    assert (note.xref, note.yref) == ("x4 domain", "y4 domain")

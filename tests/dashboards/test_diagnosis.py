"""The diagnosis page: findings, locations, residuals, empty states, and a real browser."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dashboards import ids
from dashboards.app import create_app
from dashboards.pages.diagnosis import (
    NO_FINDINGS,
    NOT_DIAGNOSED,
    diagnosis_location_outputs,
    diagnosis_outputs,
)
from pipeline.store.query import run_query

ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


def test_findings_table_shows_the_stored_finding(analysed_db):
    stored = run_query(analysed_db, "select * from diagnosis_findings order by rank").to_dicts()
    status, rows, styles, detail, res_fig, err_fig, summary = diagnosis_outputs(analysed_db, 1, "mean_ambient_temp_c")
    assert [r["effect"] for r in rows] == [f["effect"] for f in stored] == ["auxiliary_load"]
    row, f = rows[0], stored[0]
    assert row["heldout_before_mape_pct"] == round(f["heldout_before_mape_pct"], 2)
    assert row["heldout_after_mape_pct"] == round(f["heldout_after_mape_pct"], 2)
    assert row["heldout_before_power_rmse_w"] == round(f["heldout_before_power_rmse_w"])
    assert row["heldout_after_power_rmse_w"] == round(f["heldout_after_power_rmse_w"])
    # the 95 % intervals come from the report JSON
    report = json.loads(run_query(analysed_db, "select report_json from diagnosis_runs order by diagnosed_at desc limit 1").item())
    lo, hi = report["findings"][0]["evidence"]["intervals_95pct"]["aux_power_w_at_0c"]
    assert f"{lo:,.0f} to {hi:,.0f}" in row["parameters"]
    assert styles and "{rank} = 1" in styles[0]["if"]["filter_query"]
    assert "auxiliary_load" in summary and str(analysed_db.parent) not in summary


def test_location_bars_add_up_to_the_stored_residual(analysed_db):
    for dim in ("phase", "trip", "speed_band"):
        total_before, total_after = run_query(
            analysed_db, "select sum(residual_kwh_before), sum(residual_kwh_after) from diagnosis_locations where dimension = ?", params=[dim]
        ).row(0)
        fig, _ = diagnosis_location_outputs(analysed_db, 1, dim)
        before, after = fig.data[0], fig.data[1]
        assert sum(before.y) == pytest.approx(total_before, abs=1e-9)
        assert sum(after.y) == pytest.approx(total_after, abs=1e-9)


def test_changing_the_dimension_changes_the_bins_and_the_finding_rings_its_trips(analysed_db):
    phase, _ = diagnosis_location_outputs(analysed_db, 1, "phase")
    trip, _ = diagnosis_location_outputs(analysed_db, 1, "trip")
    assert set(phase.data[0].x) == {"standing", "accelerating", "cruising", "braking"}
    trips = json.loads(run_query(analysed_db, "select location_trips_json from diagnosis_findings where rank = 1").item())
    ringed = {b for b, w in zip(trip.data[0].x, trip.data[0].marker.line.width, strict=True) if w > 0}
    assert ringed == set(trips) & set(trip.data[0].x)
    _, _, _, _, res_fig, _, _ = diagnosis_outputs(analysed_db, 1, "mean_ambient_temp_c")
    big = {k for k, s in zip(res_fig.data[0].text, res_fig.data[0].marker.size, strict=True) if s > 8}
    assert big == set(trips) & set(res_fig.data[0].text)


def test_residuals_before_and_after_are_measured_minus_predicted(analysed_db):
    _, _, _, _, res_fig, err_fig, _ = diagnosis_outputs(analysed_db, None, "mean_ambient_temp_c")
    expected = dict(run_query(analysed_db, """
        select p.vehicle_id || '/' || p.trip_id, p.energy_kwh_measured - p.energy_kwh_predicted
        from trip_predictions p where p.model = 'diagnosed' and p.energy_kwh_measured is not null""").rows())
    after = dict(zip(res_fig.data[1].text, res_fig.data[1].y, strict=True))
    assert after.keys() == expected.keys()
    assert all(after[k] == pytest.approx(v) for k, v in expected.items())
    # the diagnosed model is better than the baseline on these trips (the heater load was concealed)
    before_abs = sum(abs(y) for y in res_fig.data[0].y)
    assert sum(abs(y) for y in res_fig.data[1].y) < 0.5 * before_abs


@pytest.fixture(scope="module")
def undiagnosed_db(analysed_db, tmp_path_factory):
    """The analysed fleet with the diagnosis tables emptied (a fitted but undiagnosed database)."""
    import shutil

    import duckdb

    root = tmp_path_factory.mktemp("undiagnosed")
    db = root / "fleet.duckdb"
    shutil.copyfile(analysed_db, db)
    con = duckdb.connect(str(db))
    con.execute("delete from diagnosis_runs; delete from diagnosis_findings; delete from diagnosis_locations; delete from trip_predictions where model = 'diagnosed'")
    con.close()
    return db


@pytest.fixture(scope="module")
def no_findings_db(analysed_db, tmp_path_factory):
    """A diagnosed database whose run found nothing (as on a fleet with nothing concealed)."""
    import shutil

    import duckdb

    root = tmp_path_factory.mktemp("nofindings")
    db = root / "fleet.duckdb"
    shutil.copyfile(analysed_db, db)
    con = duckdb.connect(str(db))
    con.execute("delete from diagnosis_findings; update diagnosis_runs set n_findings = 0")
    con.close()
    return db


def test_status_says_when_the_diagnosis_is_out_of_date(analysed_db):
    """A diagnosis of 30 trips shown for a database that now holds more must say so."""
    status = diagnosis_outputs(analysed_db, 1, "mean_ambient_temp_c")[0]
    assert "Out of date" not in json.dumps(status, default=str)
    from dashboards.pages.diagnosis import status_block

    run = run_query(analysed_db, "select * from diagnosis_runs order by diagnosed_at desc limit 1").to_dicts()[0]
    stale = status_block({**run, "trips_now": run["n_trips"] + 4, "trips_ingested_after": 4}, 1)
    assert "Out of date: the database now holds" in json.dumps(stale, default=str)
    refit = status_block({**run, "fits_after": 1}, 1)  # the page's query counts fits after the run (0 here)
    assert "Out of date: `evpipe fit` ran after this diagnosis" in json.dumps(refit, default=str)
    # no finding, but near misses in the summary: the page must not say nothing beat its null
    near = json.dumps(status_block({**run, "summary_md": "**No finding is established**: ..."}, 0), default=str)
    assert "closest candidates" in near and "No catalogue effect improved" not in near


def test_empty_states_explain_themselves(tmp_path, undiagnosed_db, no_findings_db):
    status, rows, *_ = diagnosis_outputs(tmp_path / "none.duckdb", None, None)
    assert "No database yet" in status[0].children and rows == []
    status, rows, _, _, res_fig, _, _ = diagnosis_outputs(undiagnosed_db, None, None)
    assert status[0].children == NOT_DIAGNOSED and "evpipe diagnose --db PATH" in NOT_DIAGNOSED and rows == []
    assert len(res_fig.data) == 1  # the baseline's residuals are still shown
    fig, _ = diagnosis_location_outputs(undiagnosed_db, None, "phase")
    assert NOT_DIAGNOSED in fig.layout.annotations[0].text
    status, rows, _, detail, *_ = diagnosis_outputs(no_findings_db, None, None)
    assert rows == [] and NO_FINDINGS in str(status) and NO_FINDINGS in str(detail)
    assert "MAPE" in str(status)  # the evidence is shown


@pytest.mark.browser
def test_diagnosis_page_in_a_real_browser(dash_duo, analysed_db):
    dash_duo.start_server(create_app(analysed_db), host="127.0.0.1")
    dash_duo.driver.get(dash_duo.server_url + "/diagnosis")
    dash_duo.wait_for_text_to_equal("h2", "Diagnosis", timeout=20)
    dash_duo.wait_for_contains_text(f"#{ids.DIAGNOSIS_FINDINGS_TABLE}", "auxiliary_load", timeout=20)
    dash_duo.wait_for_element(f"#{ids.DIAGNOSIS_LOCATIONS} .main-svg", timeout=20)
    dash_duo.wait_for_contains_text(f"#{ids.DIAGNOSIS_LOCATIONS}", "cruising", timeout=20)
    dash_duo.select_dcc_dropdown(f"#{ids.DIAGNOSIS_DIMENSION}", value="speed band (6 bins)")
    dash_duo.wait_for_contains_text(f"#{ids.DIAGNOSIS_LOCATIONS}", "km/h", timeout=20)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    dash_duo.driver.save_screenshot(str(ARTIFACTS / "diagnosis.png"))
    errors = [e for e in dash_duo.get_logs() or [] if e.get("level") == "SEVERE"]
    assert errors == []


def test_finding_detail_lists_per_trip_payload_intervals():
    """The payload's per-trip estimates come with their 95 % intervals in the detail table."""
    import json as _json

    from dashboards.pages.diagnosis import finding_detail

    finding = {
        "rank": 1, "effect": "payload_mass", "explanation": "trips carry payload", "location_where": "moving samples", "share_of_residual_energy_pct": 100.0,
        "parameters_json": _json.dumps({"payload_kg_by_trip": {"EV01/T001": 502.0, "EV01/T002": 340.0}}),
        "location_trips_json": "[]", "alternatives_json": "[]",
        "null_improvement_pct": 1.0, "improvement_pct": 9.0, "p_value": 1e-6,
        "heldout_before_mape_pct": 12.8, "heldout_after_mape_pct": 6.2, "heldout_before_power_rmse_w": 3000.0, "heldout_after_power_rmse_w": 2500.0,
    }
    report = {"findings": [{"rank": 1, "evidence": {"intervals_95pct": {"payload_kg_by_trip": {"EV01/T001": [427.0, 577.0]}}}}]}
    text = str(finding_detail(finding, report))
    assert "payload_kg_by_trip [EV01/T001]" in text and "427" in text and "577" in text
    row2 = text.split("payload_kg_by_trip [EV01/T002]")[1][:200]
    assert "340" in row2 and "—" in row2  # a trip without an interval shows none


def test_finding_detail_says_which_vehicles_the_gain_is_on():
    """The report's improvement_by_vehicle shows in the detail, largest share first; a one-vehicle report shows no line."""
    import json as _json

    from dashboards.pages.diagnosis import finding_detail

    finding = {
        "rank": 1, "effect": "regen_low_speed_cutoff", "explanation": "no regen below 18.5 km/h", "location_where": "braking", "share_of_residual_energy_pct": 24.0,
        "parameters_json": _json.dumps({"cutoff_speed_kmh": 18.5}), "location_trips_json": "[]", "alternatives_json": "[]",
        "null_improvement_pct": 1.6, "improvement_pct": 6.6, "p_value": 0.0077,
        "heldout_before_mape_pct": 2.35, "heldout_after_mape_pct": 0.77, "heldout_before_power_rmse_w": 3722.0, "heldout_after_power_rmse_w": 3597.0,
    }
    by_vehicle = {"CAR1": {"improvement_pct": 3.3, "share_of_improvement_pct": 0.4}, "BUS1": {"improvement_pct": 6.8, "share_of_improvement_pct": 100.2}, "VAN1": {"improvement_pct": -1.3, "share_of_improvement_pct": -0.6}}
    text = str(finding_detail(finding, {"findings": [{"rank": 1, "evidence": {"improvement_by_vehicle": by_vehicle}}]}))
    line = "BUS1 6.8 % of its own error (100 % of the gain); CAR1 3.3 % of its own error (0 % of the gain); VAN1 -1.3 % of its own error (-1 % of the gain)"
    assert "By vehicle (held-out gain on its own trips): " in text and line in text, text
    assert "By vehicle" not in str(finding_detail(finding, {"findings": [{"rank": 1, "evidence": {}}]}))


def test_the_summary_names_the_ingested_folders_without_the_servers_paths(tmp_path):
    """The report's dataset is the folders the trips came from (was the database's path); the page shows their names only."""
    from dashboards.pages.diagnosis import summary_text

    dataset = "/srv/fleet/logs/north; /srv/fleet/logs/south"
    run_row = {"dataset": dataset, "summary_md": f"# Diagnosis of {dataset}\n\n40 trips."}
    text = summary_text(run_row, tmp_path / "fleet.duckdb")
    assert text.startswith("# Diagnosis of north; south\n") and "/srv" not in text, text

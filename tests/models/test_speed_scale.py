"""A vehicle's speed put on GPS distance from all its trips together (pipeline/models/speed_scale.py)."""

from __future__ import annotations

import polars as pl
import pytest

from pipeline import run
from pipeline.diagnose.run import diagnose
from pipeline.models import speed_scale as ss
from pipeline.models.fit import fit
from pipeline.store.query import run_query
from tests.factory import make_trip


def _trips(rows):
    return pl.DataFrame(rows, schema=["vehicle_id", "trip_id", "speed_scale", "gps_chord_m", "gps_travel_m", "gps_windows"], orient="row")


def test_pooled_scale_status_rules():
    t = _trips(
        [
            ("off", "1", 1.0, 2030.0, 2000.0, 25),  # 1.5 % over trips of too few windows each
            ("off", "2", 1.0, 1015.0, 1000.0, 25),
            ("off", "3", 1.0, 3045.0, 3000.0, 25),
            ("off", "4", 0.985, 3045.0, 3000.0, 40),  # put on its own scale at ingest: kept
            ("exact", "1", 1.0, 3009.0, 3000.0, 50),  # 0.3 %: within the vehicle tolerance
            ("exact", "2", 1.0, 3009.0, 3000.0, 60),
            ("exact", "mph", 1.0, 1609.0, 1000.0, 60),  # 61 % on one trip (flagged implausible at ingest): not pooled, not rescaled
            ("few", "1", 1.0, 1100.0, 1000.0, 99),  # 10 % off, but one trip's windows are a trip's evidence
            ("own", "1", 1.02, 2040.0, 2000.0, 120),  # every trip on its own scale: nothing to apply
            ("old", "1", None, None, None, None),  # ingested before the columns existed
            ("old", "2", 1.0, 2030.0, 2000.0, 150),
        ]
    )
    cal = {r["vehicle_id"]: r for r in ss.vehicle_speed_scales(t).iter_rows(named=True)}
    assert cal["off"]["status"] == "applied" and cal["off"]["speed_scale"] == pytest.approx(1.015)
    assert (cal["off"]["n_trips"], cal["off"]["n_trips_own_scale"], cal["off"]["n_trips_scaled"], cal["off"]["gps_windows"]) == (4, 1, 3, 115)
    assert cal["exact"]["status"] == "within_tolerance" and cal["exact"]["speed_scale"] == pytest.approx(1.003), cal["exact"]
    assert cal["few"]["status"] == "too_few_windows"
    assert cal["own"]["status"] == "own_scales_only" and cal["own"]["n_trips_scaled"] == 0
    assert cal["old"]["status"] == "applied" and cal["old"]["n_trips_scaled"] == 1  # only the trip with the columns
    factors = {(v, k): f for v, k, f in ss.trip_speed_factors(t, ss.vehicle_speed_scales(t)).iter_rows()}
    assert factors[("off", "1")] == factors[("off", "2")] == factors[("off", "3")] == pytest.approx(1.015)
    assert factors[("off", "4")] == 1.0  # its own scale is already in its samples
    assert factors[("old", "2")] == pytest.approx(1.015) and factors[("old", "1")] == 1.0  # maybe rescaled at ingest already: not twice
    assert factors[("exact", "mph")] == factors[("few", "1")] == factors[("own", "1")] == 1.0


def test_applied_factor_scales_speed_acceleration_distance_and_grade():
    s = pl.DataFrame({"vehicle_id": ["a", "a", "b"], "trip_id": ["1", "1", "1"], "speed_mps": [10.0, 20.0, 10.0], "accel_mps2": [1.0, -1.0, 1.0], "distance_m": [0.0, 15.0, 0.0], "grade_pct": [2.0, 4.0, 2.0]})
    f = pl.DataFrame({"vehicle_id": ["a", "b"], "trip_id": ["1", "1"], "speed_factor": [1.02, 1.0]})
    out = ss.apply_speed_factors(s, f)
    assert out["speed_mps"].to_list() == pytest.approx([10.2, 20.4, 10.0])
    assert out["accel_mps2"].to_list() == pytest.approx([1.02, -1.02, 1.0])
    assert out["distance_m"].to_list() == pytest.approx([0.0, 15.3, 0.0])
    assert out["grade_pct"].to_list() == pytest.approx([2.0 / 1.02, 4.0 / 1.02, 2.0])  # the same rise over more road


def test_short_trips_of_a_vehicle_with_a_speed_error_are_modelled_on_its_gps_scale(tmp_path):
    """Six 5-minute trips with the wheel speed 2.5 % high: each has too few straight windows for
    the ingest to rescale it alone, together they have plenty; the fit models them on the
    vehicle's scale, so their baseline energy comes out as that of the same trips logged exactly."""
    root = tmp_path / "logs"
    root.mkdir()
    for k in range(6):
        make_trip(280, vehicle_id="exact", trip_id=f"t{k}", seed=k).write_parquet(root / f"exact_{k}.parquet")
        make_trip(280, vehicle_id="high", trip_id=f"t{k}", seed=k).with_columns(pl.col("speed_kmh") * 1.025).write_parquet(root / f"high_{k}.parquet")
    row = {"curb_mass_kg": 1500.0, "frontal_area_m2": 2.0, "drag_coefficient": 0.3, "rolling_resistance_coefficient": 0.01,
           "drivetrain_efficiency": 0.95, "regen_efficiency": 0.7, "auxiliary_power_w": 300.0}  # fmt: skip
    pl.DataFrame([{"vehicle_id": v, **row} for v in ("exact", "high")]).write_csv(root / "vehicles.csv")
    db = tmp_path / "f.duckdb"
    run.ingest(root, db, progress=False)
    assert run_query(db, "select count(*) from cleaning_events where rule like 'speed_scale%'").rows() == [(0,)]
    windows = run_query(db, "select max(gps_windows), sum(gps_windows) from trips where vehicle_id = 'high'").rows()[0]
    assert windows[0] < 30 and windows[1] >= 100, windows
    summary = fit(db)
    cal = {r[0]: r[1:] for r in run_query(db, "select vehicle_id, status, speed_scale, n_trips_scaled from speed_calibration").rows()}
    assert cal["high"][0] == "applied" and cal["high"][2] == 6, cal
    # GPS here is drawn at 111 000 m per degree, 0.18 % short of the Earth's 111 195
    assert cal["high"][1] == pytest.approx(1.0018 / 1.025, abs=0.002), cal
    assert cal["exact"][0] == "within_tolerance", cal
    assert any("high: speed 2.3 % beyond GPS distance" in w for w in summary.warnings), summary.warnings
    pred = dict(
        ((v, t), e)
        for v, t, e in run_query(db, "select vehicle_id, trip_id, energy_kwh_predicted from trip_predictions where model = 'baseline'").rows()
    )
    for k in range(6):
        # as logged, the 2.5 % faster speed gave 4-5 % more baseline energy (aerodynamic power ~ v^3)
        assert pred[("high", f"t{k}")] == pytest.approx(pred[("exact", f"t{k}")], rel=0.01), k
    # the diagnosis models the same speeds (its residual is measured against the fit's baseline):
    # its per-sample diagnosed power of a 'high' trip is the 'exact' one's
    d = diagnose(db)
    assert not d.findings, [f.effect for f in d.findings]
    power = {(v, t): p for v, t, p in d.sample_power.group_by("vehicle_id", "trip_id").agg(pl.col("power_diagnosed_w").mean()).iter_rows()}
    for k in range(6):
        assert power[("high", f"t{k}")] == pytest.approx(power[("exact", f"t{k}")], rel=0.01), k

"""`evpipe fit` end to end on a synthetic fleet: the stored contract and the accuracy targets."""

from __future__ import annotations

import polars as pl

from pipeline.store.query import run_query


def test_trip_predictions_contract(fitted_fleet):
    sim, db, _, _ = fitted_fleet
    n_trips = run_query(db, "select count(*) from trips").item()
    per_model = dict(run_query(db, "select model, count(*) from trip_predictions group by model").rows())
    assert per_model == {"baseline": n_trips, "regression": n_trips, "physics_residual": n_trips}
    # trips without battery data: measured null, predicted by every model, always held out
    rows = run_query(db, "select p.* from trip_predictions p join trips t using (vehicle_id, trip_id) where not t.has_battery_data").to_dicts()
    assert rows and all(r["energy_kwh_measured"] is None and r["energy_kwh_predicted"] > 0 and r["heldout"] for r in rows)
    # trips with battery data: measured equals the trips table's integral
    diff = run_query(db, "select max(abs(p.energy_kwh_measured - t.energy_kwh_measured)) from trip_predictions p join trips t using (vehicle_id, trip_id)").item()
    assert diff < 1e-9


def test_heldout_accuracy_targets(fitted_fleet):
    """Issue target: physics_residual held-out trip MAPE <= 2 % and no worse than baseline on any vehicle."""
    _, db, _, _ = fitted_fleet
    fleet = dict(run_query(db, "select model, trip_energy_mape_pct from model_summary where vehicle_id is null").rows())
    assert fleet["physics_residual"] <= 2.0
    per_vehicle = run_query(db, "select vehicle_id, model, trip_energy_mape_pct from model_summary where vehicle_id is not null").pivot("model", index="vehicle_id", values="trip_energy_mape_pct")
    assert (per_vehicle["physics_residual"] <= per_vehicle["baseline"] + 1e-9).all()


def test_trips_never_fitted_on_are_predicted_against_truth(fitted_fleet):
    """The honest test: trips logged without battery data, scored against the simulator's true energy.

    True energy is integrated over the logged samples (a timestamp gap is
    missing from the log and from every prediction alike).
    """
    sim, db, _, _ = fitted_fleet
    truth = pl.read_parquet(sim.truth_dir / "truth_samples.parquet").select("vehicle_id", "trip_id", "timestamp", "true_battery_power_w")
    logged = run_query(db, "select s.vehicle_id, s.trip_id, s.timestamp, s.dt_s from samples s join trips t using (vehicle_id, trip_id) where not t.has_battery_data", max_rows=10**7)
    true_e = (
        logged.join(truth, on=["vehicle_id", "trip_id", "timestamp"])
        .group_by("vehicle_id", "trip_id")
        .agg(((pl.col("true_battery_power_w") * pl.col("dt_s")).sum() / 3.6e6).alias("true_kwh"))
    )
    pred = run_query(db, "select vehicle_id, trip_id, model, energy_kwh_predicted from trip_predictions where energy_kwh_measured is null")
    err = pred.join(true_e, on=["vehicle_id", "trip_id"]).with_columns(ape=((pl.col("energy_kwh_predicted") / pl.col("true_kwh") - 1).abs() * 100))
    mape = dict(err.group_by("model").agg(pl.col("ape").mean()).rows())
    print("no-battery trips MAPE vs truth:", {k: round(v, 2) for k, v in mape.items()})
    assert err.height == 3 * true_e.height > 0
    assert mape["physics_residual"] <= 2.0
    assert mape["baseline"] <= 2.0


def test_sample_predictions_and_battery_fits(fitted_fleet):
    _, db, _, truth = fitted_fleet
    n = run_query(db, "select count(*) from sample_predictions").item()
    assert n == run_query(db, "select count(*) from samples").item()
    # per-sample modelled power beside the measured: close on average for trips with battery data
    mean_err = run_query(
        db,
        "select avg(p.power_baseline_w - s.battery_power_w) from sample_predictions p join samples s using (vehicle_id, trip_id, sample_index) where s.battery_power_w is not null",
    ).item()
    assert abs(mean_err) < 100
    r0 = dict(run_query(db, "select vehicle_id, median(r0_ohm) from battery_fits group by 1").rows())
    for vid, tv in truth.items():
        assert abs(r0[vid] / tv["internal_resistance_ohm"] - 1) < 0.1


def test_regression_coefficients_readable_with_sql(fitted_fleet):
    _, db, _, _ = fitted_fleet
    coef = run_query(db, "select term, estimate, ci_low, ci_high from regression_coefficients").rows()
    terms = {t for t, *_ in coef}
    assert "const" in terms and "mean_moving_speed_kmh" in terms
    assert all(lo <= est <= hi for _, est, lo, hi in coef)


def test_a_dropped_correction_is_said(tmp_path):
    """On a small fleet the learned correction of physics_residual does not generalise and is left
    out (physics_residual then equals baseline): `fit` says so in its notes and fit_runs.message,
    instead of leaving identical columns for a user to puzzle over."""
    import subprocess
    import sys

    from pipeline import run
    from pipeline.simulate import SimulationConfig, simulate_fleet
    from pipeline.store.query import run_query

    sim = simulate_fleet(tmp_path / "fleet", SimulationConfig(seed=5, n_vehicles=3, trips_per_vehicle=5, conceal=("auxiliary_load",)))
    db = tmp_path / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    res = subprocess.run([sys.executable, "-m", "pipeline.cli", "fit", "--db", str(db)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    same = run_query(
        db,
        "select count(*) from trip_predictions b join trip_predictions p using (vehicle_id, trip_id) "
        "where b.model = 'baseline' and p.model = 'physics_residual' and b.energy_kwh_measured is not null "
        "and abs(b.energy_kwh_predicted - p.energy_kwh_predicted) < 1e-9",
    ).item()
    assert same > 0  # this fleet is one where it happens
    message = run_query(db, "select message from fit_runs order by fit_id desc limit 1").item()
    assert "physics_residual: the learned correction did not improve held-out trips" in message
    assert "physics_residual: the learned correction did not improve" in res.stdout

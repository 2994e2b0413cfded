"""`evpipe fit` end to end on a synthetic fleet: the stored contract and the accuracy targets."""

from __future__ import annotations

import polars as pl
import pytest

from pipeline.models.fit import fit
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


def _small_fleet(root):
    """Five hand-made trips of one vehicle with a complete vehicle table (nothing to identify):
    t1-t3 plain, t4 without regen (current never negative), t5 logged without battery channels,
    t6 whose SOC log is clamped at 0 % while the pack drains past it (the log reads 1 % then 0 %)."""
    from tests.factory import make_trip

    root.mkdir()
    trips = [make_trip(600, trip_id=f"t{k}", seed=k) for k in (1, 2, 3)]
    t4 = make_trip(600, trip_id="t4", seed=4)
    trips.append(t4.with_columns(pl.col("battery_current_a").clip(lower_bound=0.0)))
    t5 = make_trip(600, trip_id="t5", seed=5)
    trips.append(t5.with_columns(pl.lit(None, pl.Float64).alias("battery_voltage_v"), pl.lit(None, pl.Float64).alias("battery_current_a")))
    t6 = make_trip(600, trip_id="t6", seed=6)
    drained = 1.5 - (80.0 - t6["soc_pct"])  # the factory's SOC, moved to start at 1.5 %
    trips.append(t6.with_columns(soc_pct=drained.round(0).clip(lower_bound=0.0)))
    for k, t in enumerate(trips):
        t.with_columns(pl.col("timestamp") + pl.duration(days=k)).write_parquet(root / f"trip_{k}.parquet")
    row = {"curb_mass_kg": 1500.0, "frontal_area_m2": 2.0, "drag_coefficient": 0.3, "rolling_resistance_coefficient": 0.01,
           "drivetrain_efficiency": 1.0, "regen_efficiency": 1.0, "auxiliary_power_w": 300.0}  # fmt: skip
    pl.DataFrame([{"vehicle_id": "v1", **row}]).write_csv(root / "vehicles.csv")


def test_undefined_model_values_are_null_not_nan(tmp_path):
    """What a model cannot give is NULL, so that SQL's count() and avg() mean what they say:
    the charge efficiency of a trip without charge current, the modelled voltage of samples
    without battery data, tau without an RC branch (R1 at its bound 0: the factory's pack is
    V = 360 V - 0.1 ohm x I, purely ohmic). They were NaN (tau 0.0), and avg() was NaN."""
    from pipeline import run

    _small_fleet(tmp_path / "fleet")
    db = tmp_path / "f.duckdb"
    run.ingest(tmp_path / "fleet", db, progress=False)
    fit(db)
    n_fits, n_charge, avg_charge, n_rt = run_query(db, "select count(*), count(charge_efficiency), avg(charge_efficiency), count(round_trip_efficiency) from battery_fits").row(0)
    assert n_fits == 5  # every trip with battery data
    assert n_charge == n_rt == 4  # t4 has no charge current
    assert run_query(db, "select charge_efficiency is null from battery_fits where trip_id = 't4'").item()
    assert 0.9 < avg_charge <= 1.0  # a number, not NaN (charge efficiency Voc |I| / V |I| of a 0.1 ohm pack)
    n_tau, n_no_rc = run_query(db, "select count(tau_s), count(*) filter (where r1_ohm = 0) from battery_fits").row(0)
    assert n_no_rc > 0 and n_tau == n_fits - n_no_rc
    n_v, avg_v, n_batt = run_query(
        db,
        "select count(p.voltage_model_v), avg(p.voltage_model_v), count(*) filter (where t.has_battery_data) "
        "from sample_predictions p join trips t using (vehicle_id, trip_id)",
    ).row(0)
    assert 0 < n_v <= n_batt and 300 < avg_v < 370
    assert run_query(db, "select count(voltage_model_v) from sample_predictions where trip_id = 't5'").item() == 0


def test_voc_coefficients_stored_and_soc_range_within_the_stored_soc(tmp_path):
    """battery_fits.voc_coefficients_v (highest power first, in the SOC fraction) gives back the
    factory pack's Voc of 360 V; the SOC range is the one stored (t6's log never goes below 0 %,
    but its coulomb-counted SOC, anchored to a log clamped at 0, does)."""
    import numpy as np

    from pipeline import run

    _small_fleet(tmp_path / "fleet")
    db = tmp_path / "f.duckdb"
    run.ingest(tmp_path / "fleet", db, progress=False)
    fit(db)
    rows = run_query(db, "select trip_id, voc_degree, voc_coefficients_v, soc_range_low_pct, soc_range_high_pct from battery_fits order by 1").rows()
    stored = dict(((t, (lo, hi)) for t, lo, hi in run_query(db, "select trip_id, min(soc_pct), max(soc_pct) from samples group by 1").rows()))
    for trip, degree, coeffs, lo, hi in rows:
        assert len(coeffs) == degree + 1
        s = 0.5 * (lo + hi) / 100.0
        assert float(np.polyval(coeffs, s)) == pytest.approx(360.0, abs=1.0), trip
        assert stored[trip][0] <= lo <= hi <= stored[trip][1], (trip, lo, hi, stored[trip])


def test_a_table_mass_ten_times_too_large_is_said_and_identify_all_frees_it(tmp_path):
    """A car's mass typed as 10x its curb mass: the table-only baseline was 464 % off held out
    (a trial's 16000 kg) with no note. `fit` now names the vehicle and the table's values; with
    --identify all the mass identified instead may go below the table's (it was bounded below by
    it and stayed at 18043 kg here), and the note says the table's mass looks wrong."""
    import json

    from pipeline import run
    from pipeline.simulate import SimulationConfig, simulate_fleet

    sim = simulate_fleet(tmp_path / "fleet", SimulationConfig(seed=2, n_vehicles=1, trips_per_vehicle=8, blank_vehicle_parameters=False, no_battery_share=0.0))
    truth = json.loads((sim.truth_dir / "truth_vehicles.json").read_text())[0]
    table = pl.read_csv(sim.out_dir / "vehicles.csv")
    table.with_columns(pl.col("curb_mass_kg") * 10).write_csv(sim.out_dir / "vehicles.csv")
    db = tmp_path / "f.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    notes = fit(db).warnings
    wrong = f"{truth['vehicle_id']}: the baseline cannot be reconciled with this vehicle's data"
    assert any(n.startswith(wrong) and f"mass_kg {10 * truth['curb_mass_kg']:g}" in n for n in notes), notes
    notes = fit(db, identify="all").warnings
    assert not any(n.startswith(wrong) for n in notes), notes
    assert any("the table's mass looks wrong" in n for n in notes), notes
    mass = run_query(db, "select value from vehicle_parameters where parameter = 'mass_kg'").item()
    # battery power fixes m / eta_drive, and eta_drive is taken as 0.90: the mass moved scaled so
    expected = truth["curb_mass_kg"] * 0.90 / truth["drivetrain_efficiency"]
    assert mass == pytest.approx(expected, rel=0.10)


def test_a_regression_not_fitted_is_said(tmp_path):
    """With three trips with battery data the regression (4 needed) is not fitted: its
    predictions are NULL and `fit` says so; heldout stays true, in its documented meaning
    (the trip was not used to fit the model: none was fitted)."""
    from pipeline import run

    root = tmp_path / "fleet"
    _small_fleet(root)
    for f in ("trip_3.parquet", "trip_5.parquet"):  # keep t1-t3 and t5 (no battery data)
        (root / f).unlink()
    db = tmp_path / "f.duckdb"
    run.ingest(root, db, progress=False)
    notes = fit(db).warnings
    assert any(n.startswith("regression: not fitted: 3 trip(s) with battery data") for n in notes), notes
    n, n_pred, n_heldout = run_query(db, "select count(*), count(energy_kwh_predicted), count(*) filter (where heldout) from trip_predictions where model = 'regression'").row(0)
    assert (n, n_pred, n_heldout) == (4, 0, 4)
    assert "regression: not fitted" in run_query(db, "select message from fit_runs").item()


def test_a_vehicle_whose_battery_trips_share_one_fold_is_said_to_be_held_out_at_typical_values(tmp_path):
    """A trial's second vehicle had one trip and a blank Cr and CdA: held out, it was predicted from
    typical values, 17.9 % off, and nothing said why."""
    from pipeline import run
    from tests.factory import make_trip

    src = tmp_path / "logs"
    src.mkdir()
    for k in range(4):
        make_trip(600, vehicle_id="v1", trip_id=f"t{k}", seed=k).write_parquet(src / f"v1_{k}.parquet")
    make_trip(600, vehicle_id="v2", trip_id="t0", seed=9).write_parquet(src / "v2_0.parquet")
    row = {"curb_mass_kg": 1500.0, "frontal_area_m2": 2.0, "drag_coefficient": 0.3, "rolling_resistance_coefficient": 0.01,
           "drivetrain_efficiency": 0.9, "regen_efficiency": 0.7, "auxiliary_power_w": 300.0}  # fmt: skip
    blank = row | {"frontal_area_m2": None, "drag_coefficient": None, "rolling_resistance_coefficient": None}
    pl.DataFrame([{"vehicle_id": "v1", **row}, {"vehicle_id": "v2", **blank}]).write_csv(tmp_path / "vehicles.csv")
    (src / "vehicles.csv").write_bytes((tmp_path / "vehicles.csv").read_bytes())
    db = tmp_path / "f.duckdb"
    run.ingest(src, db, progress=False)
    notes = fit(db).warnings
    one_fold = [n for n in notes if "all fall in one fold" in n]
    assert [n.split(":")[0] for n in one_fold] == ["v2"], notes
    assert "rolling_coefficient" in one_fold[0] or "drag_area_m2" in one_fold[0], one_fold

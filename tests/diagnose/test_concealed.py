"""The diagnosis on fleets where an effect is concealed: named first, parameters recovered, fit improved.

A fast subset of the matrix; the full effect x seed table is
``benchmarks/bench_diagnosis.py`` (``make bench-diagnosis``).
"""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from pipeline.diagnose.report import markdown_summary
from pipeline.store.query import run_query


def _true_energy_no_battery(case) -> pl.DataFrame:
    truth = pl.read_parquet(case.sim.truth_dir / "truth_samples.parquet").select("vehicle_id", "trip_id", "timestamp", "true_battery_power_w")
    logged = run_query(case.db, "select s.vehicle_id, s.trip_id, s.timestamp, s.dt_s from samples s join trips t using (vehicle_id, trip_id) where not t.has_battery_data", max_rows=10**8)
    return logged.join(truth, on=["vehicle_id", "trip_id", "timestamp"]).group_by("vehicle_id", "trip_id").agg(((pl.col("true_battery_power_w") * pl.col("dt_s")).sum() / 3.6e6).alias("true_kwh"))


def _mape_no_battery(case, model: str) -> float:
    pred = pl.DataFrame(case.diagnosis.trip_rows).filter(pl.col("model") == model).join(_true_energy_no_battery(case), on=["vehicle_id", "trip_id"])
    assert pred.height > 0
    return float(((pred["energy_kwh_predicted"] / pred["true_kwh"] - 1).abs() * 100).mean())


@pytest.mark.parametrize("seed", [1, 2])
def test_null_fleet_yields_no_findings(concealed, seed):
    case = concealed((), seed)
    assert case.report["findings"] == []
    assert case.key == []
    # nothing added: "after" is the baseline's own residual (it once held the base re-fit that
    # only serves to judge candidates, so the dashboard's "after (diagnosed)" bars moved with no finding)
    loc = case.diagnosis.locations
    np.testing.assert_allclose(loc["residual_kwh_after"], loc["residual_kwh_before"])
    np.testing.assert_allclose(loc["share_after_pct"], loc["share_before_pct"])


def test_residual_after_the_findings_is_what_the_diagnosed_trips_leave(concealed):
    """Summed over a dimension's bins, the residual after the findings is measured minus the stored
    'diagnosed' energy of the battery trips, and before, measured minus the per-sample baseline."""
    case = concealed(("regen_low_speed_cutoff",), 1)
    phase = case.diagnosis.locations.filter(pl.col("dimension") == "phase")
    diag = pl.DataFrame(case.diagnosis.trip_rows).filter((pl.col("model") == "diagnosed") & pl.col("energy_kwh_measured").is_not_null())
    after = float((diag["energy_kwh_measured"] - diag["energy_kwh_predicted"]).sum())
    assert float(phase["residual_kwh_after"].sum()) == pytest.approx(after, abs=1e-6 + 1e-6 * abs(after))
    before = run_query(
        case.db,
        "select sum((s.battery_power_w - p.power_baseline_w) * s.dt_s) / 3.6e6 from samples s join sample_predictions p using (vehicle_id, trip_id, sample_index) "
        "join trips t using (vehicle_id, trip_id) where t.has_battery_data and s.battery_power_w is not null",
    ).item()
    assert float(phase["residual_kwh_before"].sum()) == pytest.approx(before, rel=1e-6)


@pytest.mark.parametrize(
    "effect, seed, key, tolerance",
    [
        ("regen_low_speed_cutoff", 1, "cutoff_speed_kmh", 1.5),  # km/h: the profile grid is 0.5 km/h, filtered speed blurs the edge
        ("regen_soc_limit", 1, "soc_threshold_pct", 1.5),  # % SOC: logged SOC is quantised to 0.5 %
        # seed 2: the limit (93.7 %) acts on 3 battery trips only, where the signed-rank test
        # cannot decide and the gain must beat 49 fresh nulls instead
        ("regen_soc_limit", 2, "soc_threshold_pct", 1.5),
        ("auxiliary_load", 1, "aux_power_w_at_0c", 0.15),  # relative: per-trip heater spread of 15 % sd
    ],
)
def test_effect_named_first_and_parameter_recovered(concealed, effect, seed, key, tolerance):
    case = concealed((effect,), seed)
    assert case.names and case.names[0] == effect, case.names
    got = case.finding(effect)["parameters"][key]
    want = case.truth(effect)[key]
    if key == "aux_power_w_at_0c":
        assert got == pytest.approx(want, rel=tolerance)
        p, truth = case.finding(effect)["parameters"], case.truth(effect)
        # the onset of cooling is profiled too (the simulator's lies 4-8 K above the heating threshold)
        assert abs(p["cooling_above_c"] - truth["cooling_threshold_c"]) <= 2.0, (p, truth)
        # cooling rests on the few warm trips of a Munich-like climate: +34 % here
        assert p["aux_power_w_at_30c"] == pytest.approx(truth["aux_power_w_at_30c"], rel=0.4)
    else:
        assert abs(got - want) <= tolerance
    f = case.finding(effect)
    assert f["heldout_after"]["trip_energy_mape_pct"] <= f["heldout_before"]["trip_energy_mape_pct"]
    assert f["evidence"]["improvement_pct"] > f["evidence"]["null_improvement_pct"]


def _heater_floor_mape(case) -> float:
    """MAPE on trips without battery data of the *true* heating curve at the median per-trip scale.

    The simulated heater draws the curve times a per-trip lognormal factor
    (sd 15 %, like real cabins: diagnosis_notes.md), which nothing logged
    reveals for a trip never fitted. Knowing the true curve exactly still
    leaves this error: the floor any diagnosis can reach.
    """
    truth = pl.read_parquet(case.sim.truth_dir / "truth_samples.parquet").select("vehicle_id", "trip_id", "timestamp", "true_battery_power_w", "effect_power_auxiliary_load_w")
    logged = run_query(case.db, "select s.vehicle_id, s.trip_id, s.timestamp, s.dt_s from samples s join trips t using (vehicle_id, trip_id) where not t.has_battery_data", max_rows=10**8)
    scale = case.truth("auxiliary_load")["trip_scale_by_trip"]
    per_trip = logged.join(truth, on=["vehicle_id", "trip_id", "timestamp"]).group_by("vehicle_id", "trip_id").agg(
        (pl.col("true_battery_power_w") * pl.col("dt_s")).sum().alias("e"), (pl.col("effect_power_auxiliary_load_w") * pl.col("dt_s")).sum().alias("hvac")
    )
    s = np.array([scale[f"{v}/{t}"] for v, t in per_trip.select("vehicle_id", "trip_id").rows()])
    e, hvac = per_trip["e"].to_numpy(), per_trip["hvac"].to_numpy()
    oracle = e - hvac + hvac / s  # the same trip with its heater at scale 1
    return float(np.mean(np.abs(oracle / e - 1)) * 100)


@pytest.mark.parametrize("seed", [1, 2])
def test_auxiliary_load_cuts_error_on_trips_never_fitted(concealed, seed):
    """Issue target: MAPE on trips logged without battery data cut by >= 60 %, and as low as
    the true heating curve itself gets (the per-trip heater spread is a per-trip unknown)."""
    case = concealed(("auxiliary_load",), seed)
    before, after = _mape_no_battery(case, "baseline"), _mape_no_battery(case, "diagnosed")
    floor = _heater_floor_mape(case)
    print(f"auxiliary_load seed {seed}, trips without battery data: MAPE {before:.2f} % -> {after:.2f} % (true curve: {floor:.2f} %)")
    assert after <= 0.4 * before
    assert after <= max(2.5, floor + 1.0)
    # the constant load the climate term sits on, per vehicle (a fleet mean is no vehicle's load)
    p = case.finding("auxiliary_load")["parameters"]
    truth = {v["vehicle_id"]: v for v in json.loads((case.sim.truth_dir / "truth_vehicles.json").read_text())}
    by_vehicle = p["constant_aux_power_w_by_vehicle"]
    assert set(by_vehicle) == set(truth)
    assert p["constant_aux_power_w"] == pytest.approx(np.mean(list(by_vehicle.values())), rel=1e-3)
    stated = run_query(case.db, "select vehicle_id, value from vehicle_parameters where parameter = 'auxiliary_power_w' and source = 'vehicle_table'")
    for vid, value in stated.iter_rows():
        assert by_vehicle[vid] == pytest.approx(truth[vid]["auxiliary_power_w"]) == pytest.approx(value)


def test_payload_per_trip_estimates_follow_truth(concealed):
    case = concealed(("payload_mass",))
    assert case.names[0] == "payload_mass"
    got = case.finding("payload_mass")["parameters"]["payload_kg_by_trip"]
    want = case.truth("payload_mass")["payload_kg_by_trip"]
    common = sorted(set(got) & set(want))
    g = np.array([got[k] for k in common])
    w = np.array([want[k] for k in common])
    assert len(common) >= 20
    assert np.corrcoef(g, w)[0, 1] > 0.8
    assert np.median(np.abs(g - w)) < 120  # kg: payloads are 0-600 kg
    # per-trip 95 % intervals (Newey-West over 3 blocks): 33 of 34 trips here (0.94-0.97 on the
    # seeds measured, 21 of 22 on an outside simulator's fleet), every one around its estimate
    ci = case.finding("payload_mass")["evidence"]["intervals_95pct"]["payload_kg_by_trip"]
    assert set(ci) == set(got)
    assert all(ci[k][0] <= got[k] <= ci[k][1] and ci[k][0] >= 0.0 for k in ci)
    assert np.mean([ci[k][0] <= want[k] <= ci[k][1] for k in common]) >= 0.85
    assert "payload_kg_by_trip`: EV01/T001" in markdown_summary(case.diagnosis) and " to " in markdown_summary(case.diagnosis).split("payload_kg_by_trip")[1][:60]
    assert "for payload_mass the mean of its vehicle's trips" in markdown_summary(case.diagnosis)


def test_two_effects_both_found(concealed):
    case = concealed(("regen_low_speed_cutoff", "auxiliary_load"))
    assert {"regen_low_speed_cutoff", "auxiliary_load"} <= set(case.names)
    # rank 1 explains most: the heater (by p alone the cutoff, acting on every trip, led)
    assert case.names[0] == "auxiliary_load", case.names
    f = case.report["findings"]
    cut = [x["heldout_before"]["trip_energy_mape_pct"] - x["heldout_after"]["trip_energy_mape_pct"] for x in f]
    assert cut[0] >= max(cut[1:]), cut


def test_rank_one_holds_most_of_the_energy_mismatch(concealed):
    """A regen cap acts in a few hard brakes with large 10 s power errors; on power error alone it
    ranked above a cold-weather rolling loss that held five times the residual energy (a new
    user's seed 12: trip MAPE 5.2 -> 4.1 % for the cap, 4.1 -> 0.7 % for the rolling loss)."""
    case = concealed(("rolling_temperature", "regen_power_limit"), 12)
    assert set(case.names) >= {"rolling_temperature", "regen_power_limit"}, case.names
    assert case.names[0] == "rolling_temperature", case.names
    f = case.report["findings"]
    assert all(x["heldout_after"]["trip_energy_mape_pct"] < x["heldout_before"]["trip_energy_mape_pct"] for x in f)


def test_report_follows_the_contract(concealed):
    case = concealed(("auxiliary_load",))
    r = case.report
    assert set(r) == {"dataset", "n_trips", "baseline", "findings", "final"}
    assert set(r["baseline"]) == {"trip_energy_mape_pct", "power_rmse_w"}
    for i, f in enumerate(r["findings"], start=1):
        assert f["rank"] == i
        assert {"effect", "rank", "explanation", "location", "parameters", "heldout_before", "heldout_after", "evidence"} <= set(f)
        assert set(f["location"]) == {"share_of_residual_energy_pct", "where", "trips"}
        assert all("/" in t for t in f["location"]["trips"])
        assert {"null_improvement_pct", "p_value"} <= set(f["evidence"])
    assert r["final"] == r["findings"][-1]["heldout_after"]
    rows = pl.DataFrame(case.diagnosis.trip_rows)
    assert rows.group_by("model").len().sort("model")["len"].to_list() == [r["n_trips"], r["n_trips"]]


def test_wind_per_trip_headwind_follows_truth(concealed):
    """Per-trip unknown: the mean headwind of every trip with battery data, against the key."""
    case = concealed(("wind",))
    assert case.names[0] == "wind"
    got = case.finding("wind")["parameters"]["headwind_ms_by_trip"]
    want = case.truth("wind")["headwind_ms_by_trip"]
    common = sorted(set(got) & set(want))
    g = np.array([got[k] for k in common])
    w = np.array([want[k] for k in common])
    assert len(common) >= 20
    assert np.corrcoef(g, w)[0, 1] > 0.8
    assert np.median(np.abs(g - w)) < 0.5  # m/s; true headwinds spread about 1.4 m/s (sd) on this fleet
    # the Markdown says how a per-trip unknown is held out, and what a trip never fitted gets
    text = markdown_summary(case.diagnosis)
    assert "estimated on alternate minutes of the trip" in text and "for wind the mean of the fleet's trips" in text, text


def test_gale_winds_are_held_at_the_bound_and_flagged(concealed):
    """Winds of up to 25 m/s: the per-trip estimate stops at the term's 10 m/s per component and says so.

    A trip's mean wind near the ground rarely passes 10 m/s; an estimate at the bound
    means the term may be standing in for something else (terms.py, the BMW i3's
    seasonal road-load error), and the report must say so rather than print it as weather.
    """
    from pipeline.simulate.effects import Wind, headwind_mps

    gale = Wind(name="wind", trip_seed=11, max_wind_speed_mps=25.0, reference="001 eq. (4)")
    case = concealed((), seed=1, effects=(gale,))
    assert case.names[0] == "wind"
    f = case.finding("wind")
    got = f["parameters"]["headwind_ms_by_trip"]
    # the key lists concealed effects only: the true mean headwind as the key defines it
    truth = pl.read_parquet(case.sim.truth_dir / "truth_samples.parquet").filter(pl.col("true_speed_mps") > 0.5)
    want = {}
    for (vid, tid), part in truth.group_by("vehicle_id", "trip_id"):
        speed, from_deg = gale.trip_wind(f"{vid}/{tid}")
        want[f"{vid}/{tid}"] = float(np.mean(headwind_mps(part["true_heading_deg"].to_numpy(), speed, from_deg)))
    common = sorted(set(got) & set(want))
    g = np.array([got[k] for k in common])
    w = np.array([want[k] for k in common])
    assert len(common) >= 20 and np.abs(w).max() > 10.0  # the fleet does hold gales (means over winding routes)
    assert np.abs(g).max() <= 10.0 * np.sqrt(2.0) + 1e-6  # two components, each within +-10 m/s
    assert np.corrcoef(g, w)[0, 1] > 0.8
    calm = np.abs(w) < 6.0
    assert np.median(np.abs(g[calm] - w[calm])) < 1.0  # the bound leaves moderate winds alone
    assert "sits at the term's bound (-10, 10)" in f["explanation"]


def test_air_density_named_with_its_altitude(concealed):
    """rho = p / (R T) at the road's altitude: the fleet drives at about 500 m, where the air is
    6 % thinner than the baseline's 1.20 kg/m3 even at 20 degC; the key states rho at 500 m."""
    case = concealed(("air_density",))
    assert case.names and case.names[0] == "air_density", case.names
    p = case.finding("air_density")["parameters"]
    assert p["density_scale"] == pytest.approx(1.0, abs=0.15)
    assert p["at_altitude_m"] == pytest.approx(500.0, abs=100.0)
    assert p["rho_kg_m3_at_0c"] == pytest.approx(case.truth("air_density")["air_density_kg_m3_at_0c_500m"], rel=0.015)
    assert case.report["findings"][0]["heldout_after"]["power_rmse_w"] < case.report["findings"][0]["heldout_before"]["power_rmse_w"]


@pytest.mark.parametrize(
    "effect, seed, key, truth_key",
    [
        ("regen_low_speed_cutoff", 1, "cutoff_speed_kmh", None),
        ("regen_soc_limit", 1, "soc_threshold_pct", None),
        ("regen_soc_limit", 2, "soc_threshold_pct", None),
        ("auxiliary_load", 1, "aux_power_w_at_0c", None),
        ("auxiliary_load", 2, "aux_power_w_at_0c", None),
        # the cooling slope trades off against its onset, which the few warm trips hardly fix:
        # conditional on the chosen onset its interval missed seed 1's truth ([77, 119] vs
        # 73.9 W/K); the union over the onsets inside its profile interval holds it
        ("auxiliary_load", 1, "cooling_w_per_k", None),
        ("auxiliary_load", 2, "cooling_w_per_k", None),
        ("auxiliary_load", 1, "aux_power_w_at_30c", None),
        ("auxiliary_load", 1, "heating_w_per_k", None),
        # the interval carries the unlogged sea-level pressure (the key's weather differs from the standard)
        ("air_density", 1, "rho_kg_m3_at_0c", "air_density_kg_m3_at_0c_500m"),
        ("rotational_inertia", 2, "mass_factor", None),
    ],
)
def test_true_parameter_inside_the_reported_95pct_interval(concealed, effect, seed, key, truth_key):
    """Intervals are trip-clustered (coefficients, over the thresholds inside their profile
    interval) or design-effect-inflated profiles widened by the grid's resolution
    (thresholds); each must hold the answer key's value."""
    case = concealed((effect,), seed)
    f = case.finding(effect)
    lo, hi = f["evidence"]["intervals_95pct"][key]
    want = case.truth(effect)[truth_key or key]
    assert lo <= f["parameters"][key] <= hi
    assert lo <= want <= hi, (lo, want, hi)


def test_identified_efficiency_does_not_double_count(concealed):
    """Seed 2's EV03 has no efficiencies in its vehicle table, so `fit` identifies them from
    trips that contain the concealed effect, and its drivetrain efficiency absorbs part of the
    extra rolling loss (0.78 against 0.88 on the null fleet). The diagnosis must re-fit it with
    the term; added on top, the term counted that loss twice: EV03's trips never fitted went
    from -2 % to +10 % and the fleet's MAPE only from 9.8 % to 5.0 %."""
    case = concealed(("rolling_speed",), 2)
    identified = run_query(case.db, "select vehicle_id, parameter from vehicle_parameters where source = 'identified'")
    assert "drivetrain_efficiency" in identified["parameter"].to_list()  # the situation under test
    assert case.names[0] == "rolling_speed"
    before, after = _mape_no_battery(case, "baseline"), _mape_no_battery(case, "diagnosed")
    print(f"rolling_speed seed 2, trips without battery data: MAPE {before:.2f} % -> {after:.2f} %")
    assert after <= 0.4 * before
    assert after <= 2.5


def _mape(frame: pl.DataFrame) -> float:
    return float(((frame["energy_kwh_predicted"] / frame["energy_kwh_measured"] - 1).abs() * 100).mean())


@pytest.mark.parametrize("conceal", [("regen_low_speed_cutoff", "auxiliary_load"), ()])
def test_report_numbers_are_the_ones_sql_gives(concealed, conceal):
    """The report's baseline is fit's stored baseline and its final the stored diagnosed rows, on
    the trips held out; each finding starts where the one above it ended (found by an outside
    trial: a term the backward pass dropped stayed in the next finding's numbers, and the
    baseline was the diagnosis's own re-fit rather than the one in trip_predictions)."""
    case = concealed(conceal)
    rep = case.report
    stored = run_query(case.db, "select energy_kwh_measured, energy_kwh_predicted from trip_predictions where model = 'baseline' and heldout and energy_kwh_measured is not null")
    diagnosed = pl.DataFrame(case.diagnosis.trip_rows).filter((pl.col("model") == "diagnosed") & pl.col("energy_kwh_measured").is_not_null())
    assert rep["baseline"]["trip_energy_mape_pct"] == pytest.approx(_mape(stored), abs=2e-3)
    assert rep["final"]["trip_energy_mape_pct"] == pytest.approx(_mape(diagnosed), abs=2e-3)
    f = rep["findings"]
    assert bool(f) == bool(conceal)
    if f:
        assert f[0]["heldout_before"] == rep["baseline"] and f[-1]["heldout_after"] == rep["final"]
        for above, below in zip(f, f[1:], strict=False):
            assert below["heldout_before"] == above["heldout_after"]
    else:
        assert rep["final"] == rep["baseline"]


def test_a_winter_fleet_reports_the_heater_and_says_cooling_cannot_be_known(concealed):
    """No trip warmer than the cooling onset: the cooling slope and the load at 30 degC are null
    and said to be unknowable (they were reported as 0 W/K, and every interval went missing
    because the empty column's interval was not finite)."""
    case = concealed(("auxiliary_load",), 1, start_date="2026-11-20", span_days=75)
    assert case.names and case.names[0] == "auxiliary_load", case.names
    f = case.finding("auxiliary_load")
    p, truth = f["parameters"], case.truth("auxiliary_load")
    warmest = run_query(case.db, "select max(s.ambient_temp_c) from samples s join trips t using (vehicle_id, trip_id) where t.has_battery_data").item()
    assert warmest < 16.0  # below every cooling onset the term tries
    assert p["cooling_w_per_k"] is None and p["aux_power_w_at_30c"] is None and p["cooling_above_c"] is None
    assert "cooling_above_c" not in f["evidence"]["intervals_95pct"]
    assert "cooling load and its onset cannot be estimated" in f["explanation"]
    assert p["aux_power_w_at_0c"] == pytest.approx(truth["aux_power_w_at_0c"], rel=0.15)
    lo, hi = f["evidence"]["intervals_95pct"]["heating_w_per_k"]
    assert lo <= p["heating_w_per_k"] <= hi
    assert "aux_power_w_at_0c" in f["evidence"]["intervals_95pct"]
    # bounded estimates, bounded intervals: no negative heater (the term's bounds are 0-500 W/K)
    assert 0.0 <= lo and hi <= 500.0 and f["evidence"]["intervals_95pct"]["aux_power_w_at_0c"][0] >= 0.0


def test_powertrain_loss_alone_with_its_idle_speed_and_copper_terms(concealed):
    """Seed 2 of the matrix: the idle loss is drawn moving as well as standing. With an idle
    column at standstill only, the moving part went into the speed term (28.4 against 14.9 W per
    m/s) and a spurious rolling_surface came second; now the loss is found alone, each of its
    three terms near the truth (the copper term is per kN^2 of wheel force: k2 r^2 1e6)."""
    case = concealed(("powertrain_loss",), 2)
    assert case.names == ["powertrain_loss"], case.names
    got, truth = case.finding("powertrain_loss")["parameters"], case.truth("powertrain_loss")
    assert got["idle_w"] == pytest.approx(truth["idle_loss_w"], rel=0.2), (got, truth)
    assert got["speed_w_per_mps"] == pytest.approx(truth["speed_loss_w_per_mps"], rel=0.3), (got, truth)
    radii = pl.read_csv(case.sim.out_dir / "vehicles.csv")["wheel_radius_m"].drop_nulls().to_numpy()
    copper_truth = truth["torque_loss_w_per_nm2"] * float(np.mean(radii**2)) * 1e6
    assert got["copper_w_per_kn2"] == pytest.approx(copper_truth, rel=0.4), (got, copper_truth)
    f = case.finding("powertrain_loss")
    assert f["heldout_after"]["trip_energy_mape_pct"] < 0.2 * f["heldout_before"]["trip_energy_mape_pct"]


def test_an_idle_loss_beside_a_heater_is_found_with_the_heater_thresholds_re_profiled(concealed):
    """A heater profiled beside an idle loss the model does not have yet took the constant by
    running "on" at every temperature (heating below 24, cooling above 24.5 degC); the powertrain
    loss left beside it failed at p 0.013 and the fleet reported the heater alone, 4284 W at
    0 degC against 3456. The accepted thresholds are now re-profiled beside each candidate."""
    case = concealed(("powertrain_loss", "auxiliary_load"), 1)
    assert set(case.names) == {"powertrain_loss", "auxiliary_load"}, case.names
    heater, truth = case.finding("auxiliary_load")["parameters"], case.truth("auxiliary_load")
    assert heater["heating_below_c"] == pytest.approx(truth["heating_setpoint_c"], abs=1.5), heater
    assert heater["cooling_above_c"] - heater["heating_below_c"] >= 3.0, heater
    assert heater["aux_power_w_at_0c"] == pytest.approx(truth["aux_power_w_at_0c"], rel=0.1), (heater, truth)
    got, pt_truth = case.finding("powertrain_loss")["parameters"], case.truth("powertrain_loss")
    assert got["speed_w_per_mps"] == pytest.approx(pt_truth["speed_loss_w_per_mps"], rel=0.3), (got, pt_truth)
    assert got["idle_w"] == pytest.approx(pt_truth["idle_loss_w"], rel=0.5), (got, pt_truth)
    assert case.report["final"]["trip_energy_mape_pct"] < 0.2 * case.report["baseline"]["trip_energy_mape_pct"]


def test_payload_beside_rotational_inertia_says_their_common_level_cannot_be_told_apart(concealed):
    """A per-trip payload takes a fleet-wide mass factor whole: both raise every trip's
    acceleration power, and beside the payloads an inertia term adds nothing (payloads 55-85 kg
    above the truth on 1.3-2.4 t cars with a mass factor of 1.04). The report must say that the
    payloads' common level may be inertia, not name the payload alone as if it were sure."""
    case = concealed(("payload_mass", "rotational_inertia"), 1)
    assert case.names[0] == "payload_mass", case.names
    f = case.finding("payload_mass")
    assert "rotational_inertia" in f["evidence"]["indistinguishable_from"]
    assert "this fit does not separate them" in f["explanation"] and "common level as payload or inertia" in f["explanation"]
    # the per-trip differences stay payload: estimates still follow the truth
    est, truth = f["parameters"]["payload_kg_by_trip"], case.truth("payload_mass")["payload_kg_by_trip"]
    keys = sorted(est)
    assert np.corrcoef([est[k] for k in keys], [truth[k] for k in keys])[0, 1] > 0.8


def test_a_curb_mass_too_low_in_the_table_is_named_as_such(tmp_path):
    """No concealed effect, but the vehicle table's curb masses 6 % low (a driver or a fixed load
    left out): the extra mass raises rolling and acceleration power alike. The terms that come
    back (rotational inertia of about the missing 6 %, a powertrain loss in proportion to speed or
    a small rise of Cr with speed) must say that they are also that signature, so nobody reads
    them as drivetrain or tyre physics."""
    from pipeline import run
    from pipeline.diagnose.run import diagnose
    from pipeline.simulate import SimulationConfig, simulate_fleet

    sim = simulate_fleet(tmp_path / "fleet", SimulationConfig(seed=1, n_vehicles=4, trips_per_vehicle=10))
    table = pl.read_csv(sim.out_dir / "vehicles.csv", infer_schema_length=0)
    light = (pl.col("curb_mass_kg").cast(pl.Float64) * 0.94).round(0).cast(pl.Int64).cast(pl.String)
    table.with_columns(pl.when(pl.col("curb_mass_kg").is_not_null()).then(light).otherwise(None).alias("curb_mass_kg")).write_csv(sim.out_dir / "vehicles.csv")
    db = tmp_path / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    d = diagnose(db)
    by = {f.effect: f for f in d.findings}
    # the rolling part comes back as a speed-only powertrain loss or as a small rise of Cr with speed
    speed_term = "powertrain_loss" if "powertrain_loss" in by else "rolling_speed"
    assert {speed_term, "rotational_inertia"} <= set(by), list(by)
    assert by["rotational_inertia"].parameters["mass_factor"] == pytest.approx(1.06, abs=0.02)
    assert "signature of a curb mass about 6 % above the vehicle table's" in by[speed_term].explanation, by[speed_term].explanation
    # the inertia's own test against a per-vehicle extra mass says it, with the vehicles' shares
    text = by["rotational_inertia"].explanation
    assert "cannot tell it apart from a curb mass above the vehicle table's" in text and text.count("curb_mass_kg") == 1, text


def test_an_auxiliary_power_too_low_in_the_table_is_named_as_such(tmp_path):
    """No concealed effect, but every auxiliary_power_w of the vehicle table 150 W low: a constant
    draw moving and standing, which the powertrain term's idle part takes (142 W, nothing else;
    the old standstill-only idle column made it a 5 kW regen cap). The finding must say it is
    also the signature of the table's aux power being low."""
    from pipeline import run
    from pipeline.diagnose.run import diagnose
    from pipeline.simulate import SimulationConfig, simulate_fleet

    sim = simulate_fleet(tmp_path / "fleet", SimulationConfig(seed=1, n_vehicles=4, trips_per_vehicle=10))
    table = pl.read_csv(sim.out_dir / "vehicles.csv", infer_schema_length=0)
    low = (pl.col("auxiliary_power_w").cast(pl.Float64) - 150.0).round(0).cast(pl.Int64).cast(pl.String)
    table.with_columns(pl.when(pl.col("auxiliary_power_w").is_not_null()).then(low).otherwise(None).alias("auxiliary_power_w")).write_csv(sim.out_dir / "vehicles.csv")
    db = tmp_path / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    d = diagnose(db)
    by = {f.effect: f for f in d.findings}
    assert list(by)[:1] == ["powertrain_loss"], list(by)
    assert by["powertrain_loss"].parameters["idle_w"] == pytest.approx(150.0, rel=0.25)
    assert "auxiliary_power_w too low in the vehicle table" in by["powertrain_loss"].explanation


def _regen_cap_without_share_floor():
    """The candidate terms with the regen cap free to lose any share of the recovery above it (0-1.2),
    as before its share floor of 0.5: a partial "cap" that the tests below need to exist."""
    import dataclasses

    from pipeline.diagnose.terms import TERMS

    return tuple(dataclasses.replace(t, bounds=((0.0, 1.2),)) if t.effect == "regen_power_limit" else t for t in TERMS)


def test_a_regen_limit_that_a_regen_efficiency_error_explains_is_not_a_finding(tmp_path, monkeypatch):
    """No concealed effect, but the table's regen efficiencies 0.05 too high: the baseline
    recovers too much in every braking. A regen power cap free to lose part of the recovery above
    it took the hardest of it (accepted before); beside a scale of each vehicle's recovered power it
    no longer beats its null, so it is dropped and listed with that reason (an outside generator's
    spurious cutoff beside a heater went the same way). With the cap's share floor (it loses at
    least half), no regen limit is found in the first place."""
    from pipeline import run
    from pipeline.diagnose import run as diagnose_run
    from pipeline.diagnose.run import diagnose
    from pipeline.simulate import SimulationConfig, simulate_fleet

    sim = simulate_fleet(tmp_path / "fleet", SimulationConfig(seed=1, n_vehicles=4, trips_per_vehicle=10))
    table = pl.read_csv(sim.out_dir / "vehicles.csv", infer_schema_length=0)
    high = (pl.col("regen_efficiency").cast(pl.Float64) + 0.05).round(3).cast(pl.String)
    table.with_columns(pl.when(pl.col("regen_efficiency").is_not_null()).then(high).otherwise(None).alias("regen_efficiency")).write_csv(sim.out_dir / "vehicles.csv")
    db = tmp_path / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    d = diagnose(db)
    assert not {f.effect for f in d.findings} & {"regen_low_speed_cutoff", "regen_soc_limit", "regen_power_limit"}, [f.effect for f in d.findings]
    monkeypatch.setattr(diagnose_run, "TERMS", _regen_cap_without_share_floor())
    d = diagnose(db)
    assert not {f.effect for f in d.findings} & {"regen_low_speed_cutoff", "regen_soc_limit", "regen_power_limit"}, [f.effect for f in d.findings]
    missed = {m["effect"]: m["why_not"] for m in d.near_misses}
    assert "a scale of each vehicle's regenerated power explains it as well" in missed.get("regen_power_limit", ""), d.near_misses


def test_a_summer_fleet_without_heating_data_explains_itself_instead_of_crashing():
    """Every parameter of the heating side null (no battery trip cold enough): the explanation is
    built all the same (it formatted aux_power_w_at_0c with :.0f and raised TypeError on None)."""
    from pipeline.diagnose.run import (
        _unidentified_note,
        _unidentified_parameters,
        _unidentified_thresholds,
    )
    from pipeline.diagnose.terms import TERM_BY_EFFECT

    term = TERM_BY_EFFECT["auxiliary_load"]
    th = (14.0, 22.0)
    unknown = _unidentified_parameters(term, th, ["heating_w_per_k"])
    assert set(unknown) == {"heating_w_per_k", "aux_power_w_at_0c"}
    assert _unidentified_thresholds(term, unknown) == ["heating_below_c"]
    p = term.parameters({"heating_w_per_k": 0.0, "cooling_w_per_k": 80.0, "warmup_w_per_k": 0.0}, th, {"aux_w": 500.0, "aux_w_by_vehicle": {}})
    p.update(dict.fromkeys([*unknown, "heating_below_c"]))
    text = term.explanation(p) + "; " + _unidentified_note(term, th, unknown, np.array([24.5, 31.0]))
    assert "unknown at 0 degC" in text and "coldest sample with battery data is 24.5 degC" in text
    # a cooling onset below 20 degC with no cooling data leaves the load at 20 degC unknown too
    assert "aux_power_w_at_20c" in _unidentified_parameters(term, (12.0, 18.0), ["cooling_w_per_k"])


def test_unexplained_alone_leaves_the_diagnosed_model_the_baseline(concealed, monkeypatch):
    """With `unexplained` the only finding nothing is modelled: trip_predictions' 'diagnosed' rows,
    the report's before / after and the located residual after must all be the stored baseline's
    (they were the base re-fit, which only judges candidates)."""
    import pipeline.diagnose.unexplained as unexplained
    from pipeline.diagnose.run import diagnose

    case = concealed((), 1)
    monkeypatch.setattr(unexplained, "find_unexplained", lambda *a, **k: {"correlates_with": {"grade_pct": -0.3}, "gain_pct": 3.0, "null_gain_pct": 0.5, "p_value": 0.001})
    d = diagnose(case.db)
    assert [f.effect for f in d.findings] == ["unexplained"]
    stored = dict(((r[0], r[1]), r[2]) for r in run_query(case.db, "select vehicle_id, trip_id, energy_kwh_predicted from trip_predictions where model = 'baseline'").rows())
    for r in d.trip_rows:
        if r["model"] == "diagnosed":
            assert r["energy_kwh_predicted"] == pytest.approx(stored[(r["vehicle_id"], r["trip_id"])], rel=1e-9)
    assert d.baseline == d.final == d.findings[0].before == d.findings[0].after == case.diagnosis.baseline
    np.testing.assert_allclose(d.locations["residual_kwh_after"], d.locations["residual_kwh_before"])


def test_report_wording_of_cutoff_trade_off_rolling_per_vehicle_and_unexplained_location():
    from pipeline.diagnose.run import _remaining_where
    from pipeline.diagnose.terms import TERM_BY_EFFECT

    cutoff = TERM_BY_EFFECT["regen_low_speed_cutoff"]
    assert "trade off" in cutoff.explanation({"cutoff_speed_kmh": 20.0, "share_of_regen_lost": 0.41})
    assert "trade off" not in cutoff.explanation({"cutoff_speed_kmh": 13.0, "share_of_regen_lost": 1.0})
    rolling = TERM_BY_EFFECT["rolling_temperature"]
    p = rolling.parameters({"scale": 1.0}, None, {"cr": 0.0095, "cr_by_vehicle": {"CAR1": 0.008, "VAN3": 0.011}})
    ratio = p["cr_ratio_0c_to_20c"]
    assert p["cr_at_0c"] == pytest.approx(0.0095 * ratio)
    assert p["cr_at_0c_by_vehicle"] == pytest.approx({"CAR1": 0.008 * ratio, "VAN3": 0.011 * ratio})
    # per condition, the bin with most of |residual| for its share of the samples (at least 5 % of
    # them): a load drawn only at low SOC sits in the 20-40 % band, though mid SOC holds more of it
    loc = pl.DataFrame({
        "dimension": ["phase", "phase", "speed_band", "speed_band", "surface", "surface", "soc_band", "soc_band", "soc_band", "soc_band", "heading", "heading"],
        "bin": ["cruising", "braking", "50-80 km/h", "< 12 km/h", "highway", "cobblestone", "20-40 %", "40-60 %", "60-80 %", "< 20 %", "N", "S"],
        "share_after_pct": [70.0, 30.0, 55.0, 45.0, 80.0, 20.0, 43.0, 45.0, 7.0, 5.0, 50.0, 50.0],
        "n_samples": [600, 400, 700, 300, 970, 30, 200, 500, 290, 10, 500, 500],
    })
    where = _remaining_where(loc)
    assert "phase cruising 70 % on 60 % of the samples" in where, where
    assert "speed band < 12 km/h 45 % on 30 % of the samples" in where, where
    # not the bin below 20 %, which holds 5 % of the residual on 1 % of the samples: too few to say
    assert "soc band 20-40 % 43 % on 20 % of the samples" in where, where
    assert "surface" not in where  # one bin left with 5 % of the samples or more says nothing
    assert "heading" not in where  # no bin holds more than its share


def test_a_term_taken_first_that_a_later_finding_replaces_is_dropped(tmp_path, monkeypatch):
    """Logged at 0.5 Hz, a concealed rolling_speed: the forward search took powertrain_loss first
    (gain 16.4 % against 6.0 % for its null, the smaller p over trips), then rolling_speed. Beside
    rolling_speed the powertrain loss keeps 0.14 % of the squared error (above the 0.1 % margin,
    so the old backward pass kept it) but its per-trip improvements are no longer consistent
    (p 0.23): every finding must still pass the forward rule as if added last. The dropped term is listed as not accepted, and
    rolling_speed's evidence is the one measured without it.

    Since rolling_speed's p is taken over every trip driven above 30 km/h (it was: above 72 km/h
    only), it is taken first here and the case no longer arises on its own; the backward pass is
    tested with the old gate, which recreates it."""
    import dataclasses

    from pipeline import run
    from pipeline.diagnose import run as diagnose_run
    from pipeline.diagnose.report import markdown_summary
    from pipeline.diagnose.run import diagnose
    from pipeline.diagnose.terms import TERMS
    from pipeline.simulate import SimulationConfig, simulate_fleet

    sim = simulate_fleet(tmp_path / "fleet", SimulationConfig(seed=3, sample_rate_hz=0.5, conceal=("rolling_speed",)))
    db = tmp_path / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    d = diagnose(db)
    assert [f.effect for f in d.findings] == ["rolling_speed"]
    assert not [m for m in d.near_misses if m["effect"] == "powertrain_loss" and "accepted at first" in m["why_not"]]
    old_gate = tuple(dataclasses.replace(t, active=lambda st, _: st.v > 20.0) if t.effect == "rolling_speed" else t for t in TERMS)
    monkeypatch.setattr(diagnose_run, "TERMS", old_gate)
    d = diagnose(db)
    assert [f.effect for f in d.findings] == ["rolling_speed"]
    truth = json.loads((sim.truth_dir / "concealed.json").read_text())["effects"][0]["parameters"]["speed_coefficient_per_kmh"]
    lo, hi = d.findings[0].intervals["speed_coefficient_per_kmh"]
    assert lo <= truth <= hi, (lo, truth, hi)
    assert d.findings[0].gain_pct > 10.0  # measured against the base model, not beside the dropped term
    dropped = [m for m in d.near_misses if m["effect"] == "powertrain_loss"]
    assert dropped and "no longer consistent across trips beside the other findings (p = 0.2" in dropped[0]["why_not"]
    assert "`powertrain_loss` (not accepted)" in markdown_summary(d)


@pytest.mark.parametrize("energy_check_p, kept", [(2.0, True), (1e-3, False)])
def test_marginal_evidence_must_not_cost_trip_energy(concealed, monkeypatch, energy_check_p, kept):
    """With acceptance relaxed (p < 0.5, no margin, no null factor), the null fleet of seed 1
    takes a regen power cap at p 0.27 that makes the held-out trip energies worse (0.72 ->
    0.80 %). With the energy check off (ENERGY_CHECK_P above every p) it is kept; with the check,
    a finding at p >= 0.001 must not raise the MAPE, so it is listed as not accepted instead, with
    the reason (an outside simulator's null fleets got such a cutoff and rolling_surface at p 0.007)."""
    from pipeline.diagnose import run as diagnose_run
    from pipeline.diagnose import select as sel

    case = concealed((), 1)
    monkeypatch.setattr(sel, "MAX_P", 0.5)
    monkeypatch.setattr(sel, "MIN_MARGIN_PCT", 0.0)
    monkeypatch.setattr(sel, "NULL_FACTOR", 1.0)
    monkeypatch.setattr(diagnose_run, "ENERGY_CHECK_P", energy_check_p)
    monkeypatch.setattr(diagnose_run, "REGEN_LIMITS", ())  # the regen-scale re-test would drop the cap too: the energy rule alone here
    monkeypatch.setattr(diagnose_run, "TERMS", _regen_cap_without_share_floor())  # (with its floor, no such cap is taken at all)
    d = diagnose_run.diagnose(case.db)
    worse = [f for f in d.findings if f.after["trip_energy_mape_pct"] > f.before["trip_energy_mape_pct"]]
    if kept:
        assert worse and worse[0].effect == "regen_power_limit", [(f.effect, f.before, f.after) for f in d.findings]
    else:
        assert not [f for f in worse if f.p_value >= 1e-3], [(f.effect, f.p_value, f.before, f.after) for f in worse]
        missed = {m["effect"]: m for m in d.near_misses}
        assert "regen_power_limit" in missed and "would make the held-out trip energies worse" in missed["regen_power_limit"]["why_not"], d.near_misses


def _scaled_by_vehicle(effect: str, seed: int, scales: dict[str, float]):
    """An effect drawn as the registry draws it, with some vehicles' share scaled (a bus's heater or motor is not a car's)."""
    import dataclasses

    from pipeline.simulate.effects import make_effect

    return dataclasses.replace(make_effect(effect, np.random.default_rng(seed)), scale_by_vehicle=tuple(scales.items()))


def test_a_heater_three_times_larger_on_one_vehicle_is_fitted_per_vehicle(concealed):
    """An outside fleet's midibus drew 3.2 times the cars' heater power. One fleet-wide heater
    cannot fit both: here it came out 263 W/K for every vehicle (truth 151, and 454 on EV01), and
    the trips never fitted stayed at 21 % MAPE (baseline 26 %). Fitted per vehicle, as chosen on
    held-out trips, each vehicle's slope is its own and those trips come to about 4 %."""
    heater = _scaled_by_vehicle("auxiliary_load", 1, {"EV01": 3.0})
    case = concealed((), 1, effects=(heater,))
    assert case.names[:1] == ["auxiliary_load"], case.names
    f = case.finding("auxiliary_load")
    slope = f["parameters"]["heating_w_per_k_by_vehicle"]
    assert slope["EV01"] == pytest.approx(3.0 * heater.heating_w_per_k, rel=0.15), slope
    for vid in ("EV02", "EV03", "EV04"):
        assert slope[vid] == pytest.approx(heater.heating_w_per_k, rel=0.15), slope
    assert f["parameters"]["heating_below_c"] == pytest.approx(heater.heating_setpoint_c, abs=1.5)
    assert "fitted per vehicle" in f["explanation"]
    before, after = _mape_no_battery(case, "baseline"), _mape_no_battery(case, "diagnosed")
    assert after <= 0.25 * before and after < 6.0, (before, after)
    assert "fitted per vehicle" in markdown_summary(case.diagnosis)


def test_a_heater_the_same_on_every_vehicle_stays_one_fleet_wide_term(concealed):
    """The control: with one heating curve for the fleet, the per-vehicle fit does not predict
    held-out trips better, and the finding stays a single fleet-wide term."""
    f = concealed(("auxiliary_load",), 1).finding("auxiliary_load")
    assert not any(k.endswith("_by_vehicle") and not k.startswith("constant_") for k in f["parameters"]), f["parameters"]
    assert "fitted per vehicle" not in f["explanation"]


def test_powertrain_losses_that_differ_by_vehicle_are_fitted_per_vehicle(concealed):
    """Losses three times the fleet's on EV01 and half on EV03: one fleet-wide term left the
    trips never fitted at 4.9 % MAPE (baseline 9.0 %); per vehicle they come to about 0.6 %, with
    EV01's losses the largest. (Idle and speed parts trade off on a vehicle's few trips, so the
    check is each vehicle's loss at 10 m/s cruising and standing together.)"""
    loss = _scaled_by_vehicle("powertrain_loss", 2, {"EV01": 3.0, "EV03": 0.5})
    case = concealed((), 2, effects=(loss,))
    assert case.names[:1] == ["powertrain_loss"], case.names
    p = case.finding("powertrain_loss")["parameters"]
    at_10 = {vid: p["idle_w_by_vehicle"][vid] + 10.0 * p["speed_w_per_mps_by_vehicle"][vid] for vid in p["idle_w_by_vehicle"]}
    assert max(at_10, key=at_10.get) == "EV01", at_10
    assert at_10["EV01"] == pytest.approx(3.0 * (loss.idle_w + 10.0 * loss.speed_w_per_mps), rel=0.25), at_10
    before, after = _mape_no_battery(case, "baseline"), _mape_no_battery(case, "diagnosed")
    assert after <= 0.25 * before and after < 2.0, (before, after)


def test_regen_caps_that_differ_by_vehicle_are_found_per_vehicle(concealed):
    """Caps of 20, 35 and 55 kW on a delivery van, a sedan and a compact hatch, and none on the SUV
    (1000 kW). One fleet-wide cap fits none of them; one threshold per vehicle, profiled in turn
    until none moves, does, and a vehicle whose data are explained as well without a cap (within
    chi2(1, 95 %) of its best) is said to have none, not given the grid value that fits its noise:
    the SUV, and the hatch, which seldom asks for 55 kW."""
    import dataclasses

    from pipeline.simulate.effects import make_effect

    caps = {"EV01": 20.0, "EV02": 35.0, "EV03": 55.0, "EV04": 1000.0}
    cap = dataclasses.replace(make_effect("regen_power_limit", np.random.default_rng(1)), cap_kw_by_vehicle=tuple(caps.items()))
    case = concealed((), 1, effects=(cap,))
    assert case.names[:1] == ["regen_power_limit"], case.names
    f = case.finding("regen_power_limit")
    got = f["parameters"]["max_regen_power_kw_by_vehicle"]
    spans = case.report["findings"][0]["evidence"]["intervals_95pct"]["max_regen_power_kw_by_vehicle"]
    for vid in ("EV01", "EV02"):
        assert got[vid] == pytest.approx(caps[vid], rel=0.2), got
        assert spans[vid][0] <= caps[vid] <= spans[vid][1], spans
    assert set(spans) == set(got)  # (no interval for a vehicle with none found)
    assert "EV04" not in got and "EV04" in f["parameters"]["vehicles_without_limit"], f["parameters"]
    assert got["EV01"] < got["EV02"] < got.get("EV03", np.inf), got
    assert f["parameters"]["share_of_regen_lost"] > 0.8
    assert "the threshold is each vehicle's own" in f["explanation"] and "none found on" in f["explanation"]
    assert f["heldout_after"]["trip_energy_mape_pct"] < 0.8 * f["heldout_before"]["trip_energy_mape_pct"]


def test_a_vehicle_without_battery_trips_gets_the_median_of_the_per_vehicle_heaters(concealed, tmp_path):
    """With one vehicle's heater 3x and another vehicle's trips all logged without battery data,
    that vehicle has no coefficient of its own: it takes the median of the fitted vehicles'
    (the time-weighted mean, which the 3x vehicle dominates, put its trips at 11 % MAPE)."""
    import shutil

    import duckdb

    from pipeline.diagnose.run import diagnose

    heater = _scaled_by_vehicle("auxiliary_load", 1, {"EV01": 3.0})
    case = concealed((), 1, effects=(heater,))
    root = tmp_path / "copy"
    shutil.copytree(case.db.parent, root, ignore=shutil.ignore_patterns("*.lock"))
    db = root / case.db.name
    con = duckdb.connect(str(db))
    con.execute("update trips set has_battery_data = false where vehicle_id = 'EV02'")
    con.close()
    d = diagnose(db)
    f = next(x for x in d.findings if x.effect == "auxiliary_load")
    assert "EV02" not in f.parameters["heating_w_per_k_by_vehicle"], f.parameters
    truth = pl.read_parquet(case.sim.truth_dir / "truth_samples.parquet").filter(pl.col("vehicle_id") == "EV02")
    logged = run_query(db, "select vehicle_id, trip_id, timestamp, dt_s from samples where vehicle_id = 'EV02'", max_rows=10**8)
    true_e = logged.join(truth, on=["vehicle_id", "trip_id", "timestamp"]).group_by("trip_id").agg(((pl.col("true_battery_power_w") * pl.col("dt_s")).sum() / 3.6e6).alias("true_kwh"))
    pred = pl.DataFrame(d.trip_rows).filter((pl.col("model") == "diagnosed") & (pl.col("vehicle_id") == "EV02")).join(true_e, on="trip_id")
    mape = float(((pred["energy_kwh_predicted"] / pred["true_kwh"] - 1).abs() * 100).mean())
    assert pred.height >= 5 and mape < 5.0, mape


def test_a_regen_cap_the_same_on_every_vehicle_stays_one_threshold(concealed):
    """The control: the matrix's fleet-wide cap keeps one threshold, with its profile interval."""
    f = concealed(("regen_power_limit",), 1).finding("regen_power_limit")
    assert "max_regen_power_kw_by_vehicle" not in f["parameters"], f["parameters"]
    assert "max_regen_power_kw" in f["evidence"]["intervals_95pct"]

"""Parameter identification (seed 002) against the simulator's true parameters."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.models.baseline import PARAMETER_NAMES, VehicleParameters, baseline_battery_power_w
from pipeline.models.identify import block_index, identify_vehicle, logged_aux_mean_w
from pipeline.store.query import run_query

TRUE_NAME = {
    "rolling_coefficient": "rolling_resistance_coefficient",
    "drag_area_m2": "drag_area_m2",
    "drivetrain_efficiency": "drivetrain_efficiency",
    "regen_efficiency": "regen_efficiency",
    "auxiliary_power_w": "auxiliary_power_w",
}


def test_identified_parameters_match_truth(fitted_fleet):
    """Issue targets: CdA and Cr within 5 %, efficiencies within 2 points, aux within 100 W.

    The fit is run with ``--identify missing``; to score every parameter the
    test identifies all but mass on each vehicle's data itself.
    """
    sim, db, _, truth = fitted_fleet
    s = run_query(
        db,
        "select s.vehicle_id, s.trip_id, segment_id, elapsed_s, case when battery_power_w is null then 0 else dt_s end as dt_s, "
        "speed_mps, grade_pct, altitude_smooth_m, battery_power_w from samples s join trips t using (vehicle_id, trip_id) "
        "where t.has_battery_data order by 1, 2, sample_index",
        max_rows=10**8,
    )
    for vid, tv in truth.items():
        g = s.filter(s["vehicle_id"] == vid)
        trip_idx = g["trip_id"].rank("dense").to_numpy().astype(int)
        blocks = block_index(trip_idx, g["segment_id"].to_numpy(), g["elapsed_s"].to_numpy())
        known = {**dict.fromkeys(PARAMETER_NAMES), "mass_kg": tv["curb_mass_kg"]}
        r = identify_vehicle(vid, g["speed_mps"].to_numpy(), g["grade_pct"].to_numpy(), g["altitude_smooth_m"].to_numpy(), g["battery_power_w"].fill_null(np.nan).to_numpy(), g["dt_s"].to_numpy(), blocks, known, int(trip_idx.max()))
        p = r.parameters
        assert p.rolling_coefficient == pytest.approx(tv["rolling_resistance_coefficient"], rel=0.05), vid
        assert p.drag_area_m2 == pytest.approx(tv["drag_area_m2"], rel=0.05), vid
        assert p.drivetrain_efficiency == pytest.approx(tv["drivetrain_efficiency"], abs=0.02), vid
        assert p.regen_efficiency == pytest.approx(tv["regen_efficiency"], abs=0.02), vid
        assert p.auxiliary_power_w == pytest.approx(tv["auxiliary_power_w"], abs=100), vid
        for name, (lo, hi) in r.intervals.items():
            assert lo < getattr(p, name) < hi


def test_stored_parameters_say_where_they_came_from(fitted_fleet):
    sim, db, _, truth = fitted_fleet
    rows = run_query(db, "select vehicle_id, parameter, source, value, ci_low, ci_high from vehicle_parameters").rows()
    assert len(rows) == len(truth) * len(PARAMETER_NAMES)
    blank = {v: set(t["blank_in_vehicle_table"]) for v, t in truth.items()}
    for vid, name, source, value, lo, hi in rows:
        column = {"mass_kg": "curb_mass_kg", "rolling_coefficient": "rolling_resistance_coefficient", "drag_area_m2": "frontal_area_m2"}.get(name, name)
        if column in blank[vid] or (name == "drag_area_m2" and {"frontal_area_m2", "drag_coefficient"} & blank[vid]):
            assert source in ("identified", "default"), (vid, name)
        else:
            assert source == "vehicle_table", (vid, name)
        if source == "identified":
            assert lo is not None and lo <= value <= hi


def _constant_speed_trip(speed_kmh: float, n: int = 1800):
    v = np.full(n, speed_kmh / 3.6)
    p = VehicleParameters(1500, 0.01, 0.6, 0.9, 0.7, 300)
    power = baseline_battery_power_w(v, np.zeros(n), np.zeros(n), p) + np.random.default_rng(0).normal(0, 200, n)
    return v, power


def test_warns_when_speed_variety_cannot_separate_rolling_from_drag():
    v, power = _constant_speed_trip(60.0)
    v2, power2 = _constant_speed_trip(63.0)
    v, power = np.concatenate([v, v2]), np.concatenate([power, power2])
    n = v.size
    trip = np.repeat([0, 1], n // 2)
    t = np.tile(np.arange(n // 2, dtype=float), 2)
    dt = np.ones(n)
    dt[n // 2 - 1] = dt[-1] = 0.0
    known = {"mass_kg": 1500.0, "drivetrain_efficiency": 0.9, "regen_efficiency": 0.7, "rolling_coefficient": None, "drag_area_m2": None, "auxiliary_power_w": 300.0}
    r = identify_vehicle("v", v, np.zeros(n), np.zeros(n), power, dt, block_index(trip, np.zeros(n), t), known, 2)
    text = " ".join(r.warnings)
    assert "cannot separate rolling_coefficient from drag_area_m2" in text
    assert "little speed variety" in text


def test_an_estimate_at_its_bound_lies_inside_its_own_interval():
    """The power of two trips with 900 W less than any constant load can draw (the aux at its
    bound 0): the intervals were theta plus the Gauss-Newton step's, which at a bound points
    past it for every correlated parameter and left estimates outside their own intervals (an
    outside truck: CdA 6.0 at its bound with [6.30, 6.91], Cr 0.00852 with [0.00585, 0.00781])."""
    rng = np.random.default_rng(3)
    n = 1800
    t = np.tile(np.arange(n, dtype=float), 2)
    v = np.concatenate([12 + 8 * np.sin(np.arange(n) / 90.0), 20 + 10 * np.sin(np.arange(n) / 140.0)])
    a = np.gradient(v) * (np.abs(np.gradient(v)) < 1)
    p = VehicleParameters(1500, 0.01, 0.6, 0.9, 0.7, 300)
    power = baseline_battery_power_w(v, a, np.zeros(2 * n), p) - 1200.0 + rng.normal(0, 200, 2 * n)
    trip = np.repeat([0, 1], n)
    dt = np.ones(2 * n)
    dt[n - 1] = dt[-1] = 0.0
    known = {"mass_kg": 1500.0, "drivetrain_efficiency": 0.9, "regen_efficiency": 0.7, "rolling_coefficient": None, "drag_area_m2": None, "auxiliary_power_w": None}
    r = identify_vehicle("v", v, np.zeros(2 * n), np.zeros(2 * n), power, dt, block_index(trip, np.zeros(2 * n), t), known, 2)
    assert any(w.startswith("auxiliary_power_w stopped at its bound") for w in r.warnings), r.warnings
    for name in r.free:
        lo, hi = r.intervals[name]
        assert lo <= getattr(r.parameters, name) <= hi, (name, getattr(r.parameters, name), r.intervals[name])


def test_a_table_auxiliary_load_is_not_counted_again_with_the_logged_one(fitted_fleet):
    """Seed-2 EV03 logs its auxiliary power (about 320 W) and its table gives auxiliary_power_w
    320 W (the whole constant load) with both efficiencies blank. The logged load was subtracted
    from the battery power and the table's 320 W on top of it, so the efficiencies took up 320 W
    too many: eta_drive 0.871, eta_regen 0.772 against the truth file's 0.865 and 0.738, and the
    baseline 3.2 % low on average. The target is that of the issue: 2 points."""
    _, db, _, truth = fitted_fleet
    tv = truth["EV03"]
    assert tv["logs_aux_power"] and {"drivetrain_efficiency", "regen_efficiency"} <= set(tv["blank_in_vehicle_table"])
    stored = dict(run_query(db, "select parameter, value from vehicle_parameters where vehicle_id = 'EV03'").rows())
    assert stored["auxiliary_power_w"] == tv["auxiliary_power_w"]  # the table's, as the baseline uses it
    assert stored["drivetrain_efficiency"] == pytest.approx(tv["drivetrain_efficiency"], abs=0.02)
    assert stored["regen_efficiency"] == pytest.approx(tv["regen_efficiency"], abs=0.02)
    # and the baseline held out is no longer low on every trip: its mean signed error was -3.2 %
    bias = run_query(
        db,
        "select avg(100 * (energy_kwh_predicted / energy_kwh_measured - 1)) from trip_predictions "
        "where vehicle_id = 'EV03' and model = 'baseline' and energy_kwh_measured is not null",
    ).item()
    assert abs(bias) < 1.5


def _varied_trips(p: VehicleParameters, logged_aux_w: float, seed: int = 3):
    """Two 30-minute trips of varied speed whose battery power is the baseline's with ``p``."""
    rng = np.random.default_rng(seed)
    n = 1800
    t = np.tile(np.arange(n, dtype=float), 2)
    # accelerations of +-0.3 m/s2: braking strong enough for regen to carry the balance
    v = np.concatenate([15 + 10 * np.sin(np.arange(n) / 30.0), 20 + 8 * np.sin(np.arange(n) / 25.0)])
    a = np.gradient(v) * (np.abs(np.gradient(v)) < 1)
    power = baseline_battery_power_w(v, a, np.zeros(2 * n), p) + rng.normal(0, 200, 2 * n)
    aux = logged_aux_w + rng.normal(0, 10, 2 * n)
    trip = np.repeat([0, 1], n)
    dt = np.ones(2 * n)
    dt[n - 1] = dt[-1] = 0.0
    return v, power, aux, dt, block_index(trip, np.zeros(2 * n), t)


def test_logged_auxiliary_load_is_part_of_the_known_constant():
    """P_aux 300 W, all of it logged, and known: the efficiencies come back as simulated (with the
    logged load counted on top of the known one, eta_regen came out several points high)."""
    p = VehicleParameters(1500, 0.01, 0.6, 0.9, 0.7, 300)
    v, power, aux, dt, blocks = _varied_trips(p, 300.0)
    known = {**p.as_dict(), "drivetrain_efficiency": None, "regen_efficiency": None}
    r = identify_vehicle("v", v, np.zeros(v.size), np.zeros(v.size), power, dt, blocks, known, 2, logged_aux_w=aux)
    assert r.parameters.auxiliary_power_w == 300.0
    assert r.parameters.drivetrain_efficiency == pytest.approx(0.9, abs=0.01)
    assert r.parameters.regen_efficiency == pytest.approx(0.7, abs=0.02)


def test_no_constant_load_beyond_the_logged_one_is_no_bound_warning():
    """P_aux identified with the whole load logged (the logger reading 20 W over the 300 W drawn,
    so the remainder beyond it would be negative and stops at 0): a physical answer, the logged
    load. It was reported as "auxiliary_power_w stopped at its bound 0: the baseline cannot
    explain the data" beside a stored value of the logged mean (a trial's SUV, seed 2 EV04)."""
    p = VehicleParameters(1500, 0.01, 0.6, 0.9, 0.7, 300)
    v, power, aux, dt, blocks = _varied_trips(p, 320.0)
    known = {**p.as_dict(), "rolling_coefficient": None, "drag_area_m2": None, "auxiliary_power_w": None}
    r = identify_vehicle("v", v, np.zeros(v.size), np.zeros(v.size), power, dt, blocks, known, 2, logged_aux_w=aux)
    logged_mean = logged_aux_mean_w(aux, dt)
    assert r.parameters.auxiliary_power_w == pytest.approx(logged_mean, abs=1e-3)
    lo, hi = r.intervals["auxiliary_power_w"]
    assert lo <= r.parameters.auxiliary_power_w <= hi and lo >= logged_mean - 1e-6
    assert not any("bound" in w for w in r.warnings), r.warnings
    assert any("no constant load beyond it" in w for w in r.warnings), r.warnings

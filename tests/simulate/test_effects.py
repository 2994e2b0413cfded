"""Tests of the concealed effects: energy share and direction, audit, answer key, no leaks.

Each fleet is small (4 vehicles x 4 trips of 8-14 min at 1 Hz, seed 7, as
test_fleet.py) and simulated once per module; the physics is re-derived here
from the truth columns with explicit formulas, not by calling effects.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.cli import main
from pipeline.schema import CONTRACT_SAMPLE_COLUMNS
from pipeline.simulate import SimulationConfig, simulate_fleet
from pipeline.simulate.effects import EFFECT_IDS, make_effect
from pipeline.simulate.vehicles import draw_fleet

BASE = {"seed": 7, "n_vehicles": 4, "trips_per_vehicle": 4, "trip_minutes": (8.0, 14.0)}
WINTER = {"start_date": "2025-12-01", "span_days": 90}  # snow and ice for wheel slip
G, RHO0, R_DRY = 9.81, 1.20, 287.05
LOG_ENERGY_COLUMNS = {  # logged channels that measure power and may differ with concealed physics
    "battery_voltage_v", "battery_current_a", "soc_pct", "throttle_pct", "brake_pct",
    "motor_torque_nm", "aux_power_w",
}  # fmt: skip

# Fleet energy change [% of the null fleet's battery energy] per effect, with why:
SHARE_BOUNDS_PCT = {
    "wind": (-10.0, 10.0),  # per-trip +-30 %, the sign varies; net small (h^2 term > 0)
    "air_density": (-5.0, 2.0),  # rho 1.09-1.27 vs 1.20 on aero (20-50 % of energy); mild fleet
    "rolling_temperature": (0.5, 15.0),  # Cr +25-40 % at 0 degC, rolling 15-30 % of energy
    "rolling_speed": (3.0, 20.0),  # Cr (1 + v/160): +30-80 % at 50-130 km/h on rolling
    "rolling_surface": (0.5, 10.0),  # Cr +4-48 % off highway
    "rotational_inertia": (0.2, 5.0),  # 3-10 % of the net inertia energy (lost in regen)
    "payload_mass": (2.0, 25.0),  # 0-600 kg on 1.3-2.6 t: every mass term
    "wheel_slip": (0.0, 3.0),  # only hard accelerations on low adhesion (share tested apart)
    "powertrain_loss": (3.0, 30.0),  # 100-400 W idle + 10-40 W per m/s + T^2 on ~5-10 kW mean
    "regen_low_speed_cutoff": (0.1, 5.0),  # kinetic energy below ~10 km/h, (10/50)^2 of a stop
    "regen_soc_limit": (0.5, 30.0),  # all regen of the trips above the threshold (a quarter)
    "regen_power_limit": (0.0, 5.0),  # only braking beyond 20-60 kW at the battery
    "auxiliary_load": (3.0, 40.0),  # 1.6-3.6 kW at 0 degC on short winter trips
}
NON_NEGATIVE = {  # effects that can only add battery power, sample by sample
    "rolling_speed", "rolling_surface", "wheel_slip", "powertrain_loss",
    "regen_low_speed_cutoff", "regen_soc_limit", "regen_power_limit", "auxiliary_load",
}  # fmt: skip


class Fleet:
    def __init__(self, base: Path, name: str, config: SimulationConfig):
        self.summary = simulate_fleet(base / name, config)
        truth = self.summary.truth_dir
        self.samples = pl.read_parquet(truth / "truth_samples.parquet")
        self.trips = pl.read_csv(truth / "truth_trips.csv")
        self.vehicles = {
            v["vehicle_id"]: v for v in json.loads((truth / "truth_vehicles.json").read_text())
        }
        self.key = json.loads((truth / "concealed.json").read_text())
        self._logs = None

    def params(self, effect: str) -> dict:
        (entry,) = [e for e in self.key["effects"] if e["effect"] == effect]
        return entry["parameters"]

    @property
    def logs(self) -> pl.DataFrame:
        if self._logs is None:
            frames = []
            for p in self.summary.files:
                if p.suffix == ".parquet":
                    frames.append(pl.read_parquet(p))
                else:
                    frames.append(pl.read_csv(p, infer_schema=False))
            self._logs = pl.concat(frames, how="diagonal_relaxed")
        return self._logs


@pytest.fixture(scope="module")
def fleets(tmp_path_factory):
    base = tmp_path_factory.mktemp("effects")
    cache: dict[str, Fleet] = {}

    def get(name: str, **extra) -> Fleet:
        """The fleet concealing ``name`` ("a+b" for two, "null" for none) on BASE + extra."""
        label = name.replace("+", "_") + ("_winter" if extra else "")
        if label not in cache:
            conceal = () if name == "null" else tuple(name.split("+"))
            config = SimulationConfig(**{**BASE, **extra}, conceal=conceal)
            cache[label] = Fleet(base, label, config)
        return cache[label]

    return get


def _by_trip(frame: pl.DataFrame):
    for (vid, tid), g in frame.group_by("vehicle_id", "trip_id", maintain_order=True):
        yield f"{vid}/{tid}", vid, g


def _np(g: pl.DataFrame, *cols):
    return [g[c].to_numpy() for c in cols]


def _energy_kwh(power_w, time_s):
    return np.trapezoid(power_w, time_s) / 3.6e6


# --- config and CLI -----------------------------------------------------------------------


def test_unknown_ids_raise_and_none_is_the_null_fleet():
    with pytest.raises(ValueError, match="valid ids: wind, air_density"):
        SimulationConfig(conceal=("headwind",))
    with pytest.raises(ValueError, match="not simulated"):
        SimulationConfig(conceal=("grade_bias",))
    with pytest.raises(ValueError, match="repeated"):
        SimulationConfig(conceal=("wind", "wind"))
    assert SimulationConfig(conceal=("none",)).conceal == ()
    assert SimulationConfig(conceal="auxiliary_load, wind").conceal == ("wind", "auxiliary_load")
    effect = make_effect("regen_low_speed_cutoff", np.random.default_rng(1))
    assert 8.0 <= effect.cutoff_speed_kmh <= 14.0


def test_cli_help_lists_every_id_and_the_summary_names_them(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    listed = help_text.split("physics_catalogue.md:")[1].split(";")[0]
    assert [s.strip() for s in listed.split(",")] == list(EFFECT_IDS)
    argv = ["simulate", str(tmp_path / "f"), "--vehicles", "1", "--trips", "1", "--no-defects"]
    assert main([*argv, "--conceal", "regen_low_speed_cutoff,auxiliary_load"]) == 0
    assert "concealed: regen_low_speed_cutoff, auxiliary_load" in capsys.readouterr().out
    assert main(["simulate", str(tmp_path / "g"), "--conceal", "nope"]) == 2
    assert "valid ids" in capsys.readouterr().err
    # an existing fleet is kept unless --overwrite: a message, not a traceback
    assert main(argv) == 2
    assert "is not empty (pass --overwrite" in capsys.readouterr().err
    assert main([*argv, "--overwrite"]) == 0
    assert "concealed: none" in capsys.readouterr().out


# --- the null fleet and determinism ---------------------------------------------------------


def test_null_fleet_has_an_empty_key_and_no_effect_columns(fleets):
    null = fleets("null")
    assert null.key == {"effects": [], "seed": BASE["seed"]}
    assert not [c for c in null.samples.columns if c.startswith("effect_power_")]


@pytest.mark.parametrize("effect", ["payload_mass", "regen_soc_limit", "auxiliary_load"])
def test_same_seed_same_fleet_with_and_without_concealment(fleets, effect):
    null, hidden = fleets("null"), fleets(effect)
    for col in ("true_speed_mps", "true_heading_deg", "true_ambient_temp_c", "true_grade_pct"):
        np.testing.assert_array_equal(hidden.samples[col], null.samples[col])
    same = [c for c in CONTRACT_SAMPLE_COLUMNS if c not in LOG_ENERGY_COLUMNS]
    assert hidden.logs.select(same).equals(null.logs.select(same))
    assert hidden.trips.select("route_type", "driver_style", "road_condition").equals(
        null.trips.select("route_type", "driver_style", "road_condition")
    )


# --- energy share, direction, audit ----------------------------------------------------------


@pytest.mark.parametrize("effect", EFFECT_IDS)
def test_effect_changes_energy_by_a_plausible_share_and_the_audit_closes(fleets, effect):
    null, hidden = fleets("null"), fleets(effect)
    s = hidden.samples
    e_null, e_hidden = null.trips["true_energy_kwh"].sum(), hidden.trips["true_energy_kwh"].sum()
    share = 100.0 * (e_hidden / e_null - 1.0)
    low, high = SHARE_BOUNDS_PCT[effect]
    assert low <= share <= high, share
    # the marginal column is the whole difference when the effect is alone
    diff = s["true_battery_power_w"].to_numpy() - null.samples["true_battery_power_w"].to_numpy()
    np.testing.assert_allclose(s[f"effect_power_{effect}_w"], diff, atol=1e-6)
    # audit: every watt booked to one term
    terms = [c for c in s.columns if c.startswith("power_")]
    assert any(c.startswith(f"power_{effect}_") for c in terms)
    np.testing.assert_allclose(
        s.select(terms).sum_horizontal(), s["true_battery_power_w"], rtol=1e-9, atol=1e-6
    )
    if effect in NON_NEGATIVE:
        assert s[f"effect_power_{effect}_w"].min() >= -1e-6
    assert hidden.key["effects"][0]["effect"] == effect and hidden.key["effects"][0]["description"]


def test_wind_key_is_the_mean_headwind_and_sets_the_sign_per_trip(fleets):
    null, hidden = fleets("null"), fleets("wind")
    p = hidden.params("wind")
    n_checked = 0
    for key, vid, g in _by_trip(hidden.samples):
        v, heading, t, term = _np(g, "true_speed_mps", "true_heading_deg", "time_s",
                                  "power_wind_road_load_w")  # fmt: skip
        w, frm = p["wind_speed_ms_by_trip"][key], p["wind_from_deg_by_trip"][key]
        h = w * np.cos(np.deg2rad(heading - frm))
        assert np.mean(h[v > 0.5]) == pytest.approx(p["headwind_ms_by_trip"][key], abs=1e-3)
        veh = hidden.vehicles[vid]
        cda = veh["frontal_area_m2"] * veh["drag_coefficient"]
        np.testing.assert_allclose(
            term, 0.5 * RHO0 * cda * ((v + h) * np.abs(v + h) - v * v) * v, rtol=1e-3, atol=0.05
        )
        if abs(p["headwind_ms_by_trip"][key]) > 1.0:  # clear head- or tailwind
            e0 = null.trips.filter(pl.col("vehicle_id") == vid)  # same order of trips
            delta = _energy_kwh(g["effect_power_wind_w"].to_numpy(), t)
            assert np.sign(delta) == np.sign(p["headwind_ms_by_trip"][key]), (key, delta)
            assert abs(delta) < 0.3 * e0["true_energy_kwh"].max()
            n_checked += 1
    assert n_checked >= 4


def test_air_density_follows_temperature_and_altitude(fleets):
    s = fleets("air_density").samples
    p = fleets("air_density").params("air_density")
    temp_k = s["true_ambient_temp_c"].to_numpy() + 273.15
    pressure = p["sea_level_pressure_pa"] * np.exp(
        -G * s["true_altitude_m"].to_numpy() / (R_DRY * temp_k)
    )
    rho = pressure / (R_DRY * temp_k)
    assert 1.05 < rho.min() and rho.max() < 1.32
    cda = np.array([fleets("air_density").vehicles[v]["frontal_area_m2"]
                    * fleets("air_density").vehicles[v]["drag_coefficient"]
                    for v in s["vehicle_id"]])  # fmt: skip
    v = s["true_speed_mps"].to_numpy()
    np.testing.assert_allclose(
        s["power_air_density_road_load_w"], 0.5 * (rho - RHO0) * cda * v**3, rtol=1e-3, atol=1e-3
    )
    assert p["air_density_kg_m3_at_0c_500m"] > p["air_density_kg_m3_at_20c_500m"]


def _mass_terms(fleet: Fleet):
    s = fleet.samples
    veh = [fleet.vehicles[v] for v in s["vehicle_id"]]
    m = np.array([x["curb_mass_kg"] for x in veh])
    cr = np.array([x["rolling_resistance_coefficient"] for x in veh])
    alpha = np.arctan(s["true_grade_pct"].to_numpy() / 100.0)
    v, a = s["true_speed_mps"].to_numpy(), s["true_accel_mps2"].to_numpy()
    return s, m, cr, alpha, v, a


def test_rolling_effects_match_their_keys(fleets):
    # temperature: seed 001 eq. (8) relative to 20 degC with the slope scale of the key
    f = fleets("rolling_temperature")
    s, m, cr, alpha, v, _ = _mass_terms(f)
    p = f.params("rolling_temperature")

    def eq8(t):
        return 8.53e-7 * t**2 - 1.50e-4 * t + 0.0135

    factor = 1 + p["slope_scale"] * (eq8(s["true_ambient_temp_c"].to_numpy()) / eq8(20.0) - 1)
    term = s["power_rolling_temperature_road_load_w"].to_numpy()
    np.testing.assert_allclose(term, m * G * cr * np.cos(alpha) * (factor - 1) * v, atol=1e-6)
    cold = s["true_ambient_temp_c"].to_numpy() < 20.0
    assert np.all(term[cold & (v > 0)] > 0) and np.all(term[~cold & (v > 0)] <= 0)
    mean_cr = np.mean([x["rolling_resistance_coefficient"] for x in f.vehicles.values()])
    assert p["cr_at_20c"] == pytest.approx(mean_cr, rel=1e-4)
    assert p["cr_at_0c"] == pytest.approx(
        mean_cr * (1 + p["slope_scale"] * (eq8(0) / eq8(20) - 1)), rel=1e-4
    )
    # speed: Cr (1 + c v_kmh), seed 000 eq. (3)
    f = fleets("rolling_speed")
    s, m, cr, alpha, v, _ = _mass_terms(f)
    c = f.params("rolling_speed")["speed_coefficient_per_kmh"]
    assert 1 / 200 <= c <= 1 / 130
    np.testing.assert_allclose(
        s["power_rolling_speed_road_load_w"],
        m * G * cr * np.cos(alpha) * c * 3.6 * v * v,
        atol=1e-6,
    )
    # surface: the factor of the logged surface
    f = fleets("rolling_surface")
    s, m, cr, alpha, v, _ = _mass_terms(f)
    factors = f.params("rolling_surface")["surface_factors"]
    assert factors["highway"] == 1.0 and factors["cobblestone"] == max(factors.values())
    k = np.array([factors[x] for x in s["road_surface"]])
    np.testing.assert_allclose(
        s["power_rolling_surface_road_load_w"], m * G * cr * np.cos(alpha) * (k - 1) * v, atol=1e-3
    )


def test_mass_effects_match_their_keys(fleets):
    f = fleets("rotational_inertia")
    s, m, _, _, v, a = _mass_terms(f)
    factor = f.params("rotational_inertia")["mass_factor"]
    assert 1.03 <= factor <= 1.10
    np.testing.assert_allclose(
        s["power_rotational_inertia_road_load_w"], (factor - 1) * m * a * v, atol=1e-6
    )
    f = fleets("payload_mass")
    s, m, cr, alpha, v, a = _mass_terms(f)
    payload = f.params("payload_mass")["payload_kg_by_trip"]
    kg = np.array([payload[f"{x}/{y}"] for x, y in zip(s["vehicle_id"], s["trip_id"], strict=True)])
    assert 0 <= kg.min() and kg.max() <= 600 and np.unique(kg).size == f.trips.height
    expected = kg * (G * cr * np.cos(alpha) + G * np.sin(alpha) + a) * v
    np.testing.assert_allclose(s["power_payload_mass_road_load_w"], expected, rtol=1e-4, atol=1e-2)


def test_powertrain_loss_matches_its_key_and_is_present_at_standstill(fleets):
    f = fleets("powertrain_loss")
    s = f.samples
    p = f.params("powertrain_loss")
    assert 100 <= p["idle_loss_w"] <= 400
    v, wheel = s["true_speed_mps"].to_numpy(), s["true_wheel_power_w"].to_numpy()
    r = np.array([f.vehicles[x]["wheel_radius_m"] for x in s["vehicle_id"]])
    torque = np.where(v > 0.05, wheel / np.maximum(v, 0.05) * r, 0.0)
    expected = (
        p["idle_loss_w"] + p["speed_loss_w_per_mps"] * v + p["torque_loss_w_per_nm2"] * torque**2
    )
    np.testing.assert_allclose(s["power_powertrain_loss_loss_w"], expected, rtol=1e-9)
    standing = s.filter(pl.col("true_speed_mps") == 0.0)["power_powertrain_loss_loss_w"]
    assert standing.len() > 0 and (standing == p["idle_loss_w"]).all()


def test_regen_cutoff_returns_nothing_below_the_cutoff(fleets):
    f = fleets("regen_low_speed_cutoff")
    s = f.samples
    cutoff = f.params("regen_low_speed_cutoff")["cutoff_speed_kmh"]
    aux = np.array([f.vehicles[x]["auxiliary_power_w"] for x in s["vehicle_id"]])
    v_kmh, wheel = 3.6 * s["true_speed_mps"].to_numpy(), s["true_wheel_power_w"].to_numpy()
    slow_braking = (v_kmh < cutoff) & (wheel < 0)
    assert slow_braking.sum() > 50
    np.testing.assert_allclose(
        s["true_battery_power_w"].to_numpy()[slow_braking], aux[slow_braking]
    )
    assert np.all(s["effect_power_regen_low_speed_cutoff_w"].to_numpy()[v_kmh >= cutoff] == 0.0)


def test_regen_soc_limit_switches_regen_off_above_the_threshold(fleets):
    f = fleets("regen_soc_limit")
    s = f.samples
    thr = f.params("regen_soc_limit")["soc_threshold_pct"]
    soc, wheel = s["true_soc_pct"].to_numpy(), s["true_wheel_power_w"].to_numpy()
    effect = s["effect_power_regen_soc_limit_w"].to_numpy()
    high = (soc > thr + 0.2) & (wheel < 0)  # SOC of the first pass is within 0.2 % of the truth
    assert high.sum() > 50, "the fleet needs braking above the SOC threshold"
    recovered = -wheel * np.array([f.vehicles[x]["regen_efficiency"] for x in s["vehicle_id"]])
    np.testing.assert_allclose(effect[high], recovered[high], rtol=1e-9)
    assert np.all(effect[soc < thr - 0.2] == 0.0)
    assert (f.trips["soc_start_pct"] > 90.0).sum() >= 2


def test_regen_power_limit_caps_recovery(fleets):
    f = fleets("regen_power_limit")
    s = f.samples
    cap_w = 1000.0 * f.params("regen_power_limit")["max_regen_power_kw"]
    assert 20e3 <= cap_w <= 60e3
    aux = np.array([f.vehicles[x]["auxiliary_power_w"] for x in s["vehicle_id"]])
    battery = s["true_battery_power_w"].to_numpy()
    assert np.all(battery - aux >= -cap_w - 1e-6)
    recovered = -np.minimum(s["true_wheel_power_w"].to_numpy(), 0) * np.array(
        [f.vehicles[x]["regen_efficiency"] for x in s["vehicle_id"]]
    )
    np.testing.assert_allclose(
        s["effect_power_regen_power_limit_w"], np.maximum(recovered - cap_w, 0), atol=1e-6
    )
    # the cap lies below what the hardest braking of the fleet asks for (seed 7)
    assert recovered.max() > cap_w


def test_auxiliary_load_matches_its_curve_and_is_never_logged(fleets):
    f = fleets("auxiliary_load")
    s = f.samples
    p = f.params("auxiliary_load")

    def curve(t):
        return p["heating_w_per_k"] * np.maximum(p["heating_setpoint_c"] - t, 0) + p[
            "cooling_w_per_k"
        ] * np.maximum(t - p["cooling_threshold_c"], 0)

    assert p["aux_power_w_at_0c"] == pytest.approx(curve(0.0), abs=0.01)
    assert p["aux_power_w_at_20c"] == pytest.approx(curve(20.0), abs=0.01)
    assert 1000 < p["aux_power_w_at_0c"] < 4000
    scale = np.array(
        [
            p["trip_scale_by_trip"][f"{x}/{y}"]
            for x, y in zip(s["vehicle_id"], s["trip_id"], strict=True)
        ]
    )
    np.testing.assert_allclose(
        s["power_auxiliary_load_hvac_w"],
        scale * curve(s["true_ambient_temp_c"].to_numpy()),
        rtol=1e-4,
    )
    standing = s.filter((pl.col("true_speed_mps") == 0) & (pl.col("true_ambient_temp_c") < 10))
    assert standing.height > 0 and (standing["power_auxiliary_load_hvac_w"] > 500).all()
    assert f.logs["aux_power_w"].drop_nulls().len() == 0


def test_aux_power_w_is_logged_without_and_null_with_the_concealed_heater(tmp_path):
    # seed 7 has no vehicle that logs aux_power_w: take the first seed that has one
    seed = next(s for s in range(50) if any(v.logs_aux_power for v in _fleet_of_seed(s)))
    config = {**BASE, "seed": seed, "trips_per_vehicle": 1, "no_battery_share": 0.0}
    logged = {}
    for conceal in ((), ("auxiliary_load",)):
        summary = simulate_fleet(
            tmp_path / str(len(conceal)), SimulationConfig(**config, conceal=conceal)
        )
        frames = [pl.read_parquet(p) for p in summary.files if p.suffix == ".parquet"]
        frames += [
            pl.read_csv(p, infer_schema=False) for p in summary.files if p.suffix != ".parquet"
        ]
        logged[conceal] = sum(f["aux_power_w"].drop_nulls().len() for f in frames)
    assert logged[()] > 0 and logged[("auxiliary_load",)] == 0


def _fleet_of_seed(seed: int):
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(8)[0])  # fleet.py's stream 0
    return draw_fleet(rng, BASE["n_vehicles"])


def test_wheel_slip_only_on_low_adhesion_in_hard_accelerations(fleets):
    null, f = fleets("null", **WINTER), fleets("wheel_slip", **WINTER)
    s = f.samples.join(f.trips.select("vehicle_id", "trip_id", "road_condition"),
                       on=["vehicle_id", "trip_id"], maintain_order="left")  # fmt: skip
    slip = s["effect_power_wheel_slip_w"].to_numpy()
    cond, a = s["road_condition"].to_numpy(), s["true_accel_mps2"].to_numpy()
    assert np.all(slip[cond == "dry"] == 0.0) and slip.min() >= 0.0
    low = np.isin(cond, ["snow", "ice"])
    hard, gentle = low & (a > 1.0), low & (np.abs(a) < 0.1)
    assert hard.sum() > 20
    # slip loss 1-40 % of the battery power in hard accelerations on snow and ice, ~0 cruising
    ratio = slip[hard].sum() / s["true_battery_power_w"].to_numpy()[hard].sum()
    assert 0.01 < ratio < 0.4, ratio
    assert slip[gentle].mean() < 0.1 * slip[hard].mean()
    share = 100 * (f.trips["true_energy_kwh"].sum() / null.trips["true_energy_kwh"].sum() - 1)
    assert 0.05 < share < 5.0, share


# --- no leaks, combinations ----------------------------------------------------------------


@pytest.mark.parametrize("effect", ["wind", "payload_mass", "regen_power_limit", "auxiliary_load"])
def test_no_log_column_or_vehicle_table_carries_the_key(fleets, effect):
    null, hidden = fleets("null"), fleets(effect)
    assert set(hidden.logs.columns) == set(CONTRACT_SAMPLE_COLUMNS)
    out = hidden.summary.out_dir
    assert (out / "vehicles.csv").read_bytes() == (
        null.summary.out_dir / "vehicles.csv"
    ).read_bytes()
    assert (
        not list(out.rglob("concealed.json"))
        and (hidden.summary.truth_dir / "concealed.json").is_file()
    )
    text = (out / "vehicles.csv").read_text()
    assert "payload" not in text and "wind" not in text


def test_two_effects_record_both_with_the_parameters_they_have_alone(fleets):
    both = fleets("regen_low_speed_cutoff+auxiliary_load")
    assert [e["effect"] for e in both.key["effects"]] == [
        "regen_low_speed_cutoff",
        "auxiliary_load",
    ]
    for name in ("regen_low_speed_cutoff", "auxiliary_load"):
        assert both.params(name) == fleets(name).params(name)
        assert f"effect_power_{name}_w" in both.samples.columns
    s = both.samples
    terms = [c for c in s.columns if c.startswith("power_")]
    np.testing.assert_allclose(
        s.select(terms).sum_horizontal(), s["true_battery_power_w"], atol=1e-6
    )
    # independent physics: the two marginal shares add up to the whole difference
    diff = (
        s["true_battery_power_w"].to_numpy()
        - fleets("null").samples["true_battery_power_w"].to_numpy()
    )
    total = s["effect_power_regen_low_speed_cutoff_w"] + s["effect_power_auxiliary_load_w"]
    np.testing.assert_allclose(total, diff, atol=1e-6)
    assert both.logs["aux_power_w"].drop_nulls().len() == 0


def test_chained_effects_combine_exactly(fleets):
    # wind and air density on one drag term: 0.5 rho(T, z) CdA (v + h)|v + h| v, no cross term lost
    f = fleets("wind+air_density")
    s = f.samples
    pw, pa = f.params("wind"), f.params("air_density")
    temp_k = s["true_ambient_temp_c"].to_numpy() + 273.15
    rho = (
        pa["sea_level_pressure_pa"]
        * np.exp(-G * s["true_altitude_m"].to_numpy() / (R_DRY * temp_k))
        / (R_DRY * temp_k)
    )
    keys = [f"{x}/{y}" for x, y in zip(s["vehicle_id"], s["trip_id"], strict=True)]
    w = np.array([pw["wind_speed_ms_by_trip"][k] for k in keys])
    frm = np.array([pw["wind_from_deg_by_trip"][k] for k in keys])
    h = w * np.cos(np.deg2rad(s["true_heading_deg"].to_numpy() - frm))
    v = s["true_speed_mps"].to_numpy()
    cda = np.array(
        [
            f.vehicles[x]["frontal_area_m2"] * f.vehicles[x]["drag_coefficient"]
            for x in s["vehicle_id"]
        ]
    )
    aero = s["power_aero_w"] + s["power_wind_road_load_w"] + s["power_air_density_road_load_w"]
    np.testing.assert_allclose(
        aero, 0.5 * rho * cda * (v + h) * np.abs(v + h) * v, rtol=1e-3, atol=1e-2
    )
    # two regen limits never make braking cost more than the auxiliary load
    f = fleets("regen_low_speed_cutoff+regen_power_limit")
    s = f.samples
    aux = np.array([f.vehicles[x]["auxiliary_power_w"] for x in s["vehicle_id"]])
    braking = s["true_wheel_power_w"].to_numpy() < 0
    assert np.all(s["true_battery_power_w"].to_numpy()[braking] <= aux[braking] + 1e-6)

"""Tests of the synthetic fleet generator: contract, determinism, physics audit, defects.

Checks re-derive what they test from the written files and the truth (the
physics with explicit formulas, not by calling the generator's functions again).
One small fleet (4 vehicles x 4 trips of 8-14 min at 1 Hz) is simulated once per
module; the whole file runs in a few seconds.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.schema import CATEGORICAL_LEVELS, CONTRACT_SAMPLE_COLUMNS, VEHICLE_COLUMNS
from pipeline.simulate import SampleInputs, SimulationConfig, forward_power, simulate_fleet
from pipeline.simulate.battery import ocv_pack_v, pack_current_a, terminal_voltage_v
from pipeline.simulate.defects import DEFECT_RULES
from pipeline.simulate.vehicles import draw_fleet

CONFIG = SimulationConfig(seed=7, n_vehicles=4, trips_per_vehicle=4, trip_minutes=(8.0, 14.0))
G = 9.81  # m/s2, as pipeline.constants
RHO0 = 1.20  # kg/m3, baseline air density of physics_catalogue.md
ISO_Z = re.compile(r"^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}\.\d{3}Z$")
FLOAT_COLUMNS = [c for c, t in CONTRACT_SAMPLE_COLUMNS.items() if t == pl.Float64()]


# --- fixtures and readers ----------------------------------------------------------------


@dataclass(frozen=True)
class Fleet:
    summary: object
    out_dir: Path
    truth_dir: Path
    samples: pl.DataFrame  # truth_samples.parquet
    trips: pl.DataFrame  # truth_trips.csv
    defect_samples: pl.DataFrame
    defects: dict
    vehicles: dict  # vehicle_id -> truth record
    logs: pl.DataFrame  # every written row, contract dtypes, with "_file" and "_row"


def _csv_text(path: Path) -> str:
    raw = path.read_bytes()
    return gzip.decompress(raw).decode() if path.name.endswith(".gz") else raw.decode()


def _read_log(path: Path) -> pl.DataFrame:
    """One log file in contract dtypes; unparseable CSV cells become null."""
    if path.suffix == ".parquet":
        frame = pl.read_parquet(path)
    else:
        text = pl.read_csv(io.StringIO(_csv_text(path)), infer_schema=False)
        frame = text.with_columns(
            pl.col("timestamp").str.strptime(pl.Datetime("us", "UTC"), "%Y-%m-%dT%H:%M:%S%.fZ"),
            *[pl.col(c).cast(pl.Float64, strict=False) for c in FLOAT_COLUMNS],
        )
    return frame.with_columns(
        pl.lit(path.as_posix()).alias("_file"), pl.int_range(pl.len()).alias("_row")
    )


def _simulate(base: Path, config: SimulationConfig = CONFIG) -> Fleet:
    summary = simulate_fleet(base / "logs", config)
    truth = summary.truth_dir
    logs = pl.concat([_read_log(p) for p in summary.files], how="vertical_relaxed")
    vehicles = {v["vehicle_id"]: v for v in json.loads((truth / "truth_vehicles.json").read_text())}
    return Fleet(
        summary=summary,
        out_dir=summary.out_dir,
        truth_dir=truth,
        samples=pl.read_parquet(truth / "truth_samples.parquet"),
        trips=pl.read_csv(truth / "truth_trips.csv"),
        defect_samples=pl.read_parquet(truth / "truth_defect_samples.parquet"),
        defects=json.loads((truth / "truth_defects.json").read_text()),
        vehicles=vehicles,
        logs=logs,
    )


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> Fleet:
    return _simulate(tmp_path_factory.mktemp("fleet_a"))


def _trip(frame: pl.DataFrame, vehicle_id: str, trip_id: str) -> pl.DataFrame:
    return frame.filter((pl.col("vehicle_id") == vehicle_id) & (pl.col("trip_id") == trip_id))


def _clean_battery_trips(fleet: Fleet) -> list[tuple[str, str]]:
    keys = [
        (r["vehicle_id"], r["trip_id"])
        for r in fleet.trips.iter_rows(named=True)
        if r["has_battery_data"] and not fleet.defects[f"{r['vehicle_id']}/{r['trip_id']}"]
    ]
    assert keys, "the fleet must have at least one clean trip with battery data"
    return keys


# --- layout and determinism --------------------------------------------------------------


def test_layout_truth_beside_logs_and_files_spread(fleet):
    assert fleet.truth_dir == fleet.out_dir.parent / "logs.truth"
    assert not any(p.is_relative_to(fleet.out_dir) for p in fleet.truth_dir.rglob("*"))
    for name in (
        "truth_samples.parquet",
        "truth_trips.csv",
        "truth_defects.json",
        "truth_vehicles.json",
        "config.json",
        "truth_defect_samples.parquet",
    ):
        assert (fleet.truth_dir / name).is_file(), name
    assert (fleet.out_dir / "vehicles.csv").is_file()
    suffixes = {
        "".join(p.suffixes[-2:]) if p.name.endswith(".gz") else p.suffix
        for p in fleet.summary.files
    }
    assert suffixes == {".csv", ".csv.gz", ".parquet"}
    assert all(p.relative_to(fleet.out_dir).parts[0].startswith("EV") for p in fleet.summary.files)
    # at least one file holds several trips, and a trip never spans two files
    per_file = fleet.logs.group_by("_file").agg(pl.col("trip_id").n_unique())
    assert per_file["trip_id"].max() >= 2
    assert (
        fleet.logs.group_by("vehicle_id", "trip_id").agg(pl.col("_file").n_unique())["_file"].max()
        == 1
    )
    assert fleet.summary.n_trips == fleet.trips.height == 16
    assert fleet.summary.n_samples == fleet.logs.height
    config = json.loads((fleet.truth_dir / "config.json").read_text())
    assert config["seed"] == CONFIG.seed and config["formats"] == list(CONFIG.formats)


def _digest(directory: Path) -> dict[str, str]:
    return {
        p.relative_to(directory).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def test_same_seed_gives_identical_files_other_seed_differs(fleet, tmp_path):
    again = simulate_fleet(tmp_path / "logs", CONFIG)
    assert _digest(again.out_dir) == _digest(fleet.out_dir)
    assert _digest(again.truth_dir) == _digest(fleet.truth_dir)
    other = simulate_fleet(tmp_path / "other", SimulationConfig(**{**CONFIG.__dict__, "seed": 8}))
    assert (
        _digest(other.truth_dir)["truth_samples.parquet"]
        != _digest(fleet.truth_dir)["truth_samples.parquet"]
    )


def test_refuses_non_empty_dirs_and_truth_inside_logs(fleet, tmp_path):
    with pytest.raises(FileExistsError):
        simulate_fleet(fleet.out_dir, CONFIG)
    with pytest.raises(ValueError, match="inside"):
        simulate_fleet(tmp_path / "x", CONFIG, truth_dir=tmp_path / "x" / "truth")
    with pytest.raises(ValueError):
        SimulationConfig(formats=("xlsx",))


# --- the input contract --------------------------------------------------------------------


def test_files_follow_the_contract(fleet):
    for path in fleet.summary.files:
        if path.suffix == ".parquet":
            schema = pl.read_parquet_schema(path)
            assert dict(schema) == CONTRACT_SAMPLE_COLUMNS, path
            continue
        text = pl.read_csv(io.StringIO(_csv_text(path)), infer_schema=False)
        assert text.columns == list(CONTRACT_SAMPLE_COLUMNS), path
        stamps = text["timestamp"].drop_nulls().to_list()
        assert stamps and all(ISO_Z.match(s) for s in stamps), path
        for col in FLOAT_COLUMNS:
            values = text[col].drop_nulls()
            bad = values.cast(pl.Float64, strict=False).null_count()
            if col == "speed_kmh":
                assert set(values.filter(values.cast(pl.Float64, strict=False).is_null())) <= {
                    "ERR"
                }
            else:
                assert bad == 0, (path, col)
    logs = fleet.logs
    for col, levels in CATEGORICAL_LEVELS.items():
        assert set(logs[col].drop_nulls().unique()) <= set(levels), col
    assert logs["road_surface"].n_unique() >= 3
    assert set(logs["vehicle_id"].unique()) <= set(fleet.vehicles)


def test_vehicle_table_matches_truth_except_declared_blanks(fleet):
    table = pl.read_csv(fleet.out_dir / "vehicles.csv", schema=VEHICLE_COLUMNS)
    assert table.columns == list(VEHICLE_COLUMNS)
    n_blank = 0
    for row in table.iter_rows(named=True):
        truth = fleet.vehicles[row["vehicle_id"]]
        for col, value in row.items():
            if col in ("vehicle_id", "model"):
                continue
            if value is None:
                assert col in truth["blank_in_vehicle_table"], (row["vehicle_id"], col)
                n_blank += 1
            else:
                assert value == pytest.approx(truth[col]), (row["vehicle_id"], col)
    assert n_blank >= 1
    for truth in fleet.vehicles.values():
        assert 0.85 <= truth["drivetrain_efficiency"] <= 0.92
        assert 0.60 <= truth["regen_efficiency"] <= 0.75
        assert 200.0 <= truth["auxiliary_power_w"] <= 600.0
        assert 0.4 < truth["frontal_area_m2"] * truth["drag_coefficient"] < 1.8


def test_trips_of_a_vehicle_do_not_overlap_and_span_seasons(fleet):
    spans = (
        fleet.samples.group_by("vehicle_id", "trip_id")
        .agg(pl.col("timestamp").min().alias("start"), pl.col("timestamp").max().alias("end"))
        .sort("vehicle_id", "start")
    )
    for _, g in spans.group_by("vehicle_id"):
        assert (g["start"][1:] > g["end"][:-1]).all()
    temps = fleet.trips["mean_ambient_temp_c"]
    assert temps.min() < 8.0 and temps.max() > 15.0
    assert -10.0 <= temps.min() and temps.max() <= 32.0


def test_no_battery_trips_have_null_pack_channels(fleet):
    no_battery = fleet.trips.filter(~pl.col("has_battery_data"))
    assert no_battery.height == round(CONFIG.no_battery_share * fleet.trips.height)
    for row in fleet.trips.iter_rows(named=True):
        logged = _trip(fleet.logs, row["vehicle_id"], row["trip_id"])
        pack = logged.select("battery_voltage_v", "battery_current_a", "soc_pct")
        if row["has_battery_data"]:
            assert pack.null_count().sum_horizontal().item() == 0
        else:
            assert pack.null_count().row(0) == (logged.height,) * 3


# --- physics: energy audit, pack, grade ----------------------------------------------------


def test_terms_add_up_and_reproduce_the_baseline(fleet):
    s = fleet.samples
    terms = [c for c in s.columns if c.startswith("power_")]
    assert set(terms) == {
        "power_rolling_w",
        "power_aero_w",
        "power_grade_w",
        "power_inertia_w",
        "power_drivetrain_loss_w",
        "power_auxiliary_w",
    }
    wheel = s["power_rolling_w"] + s["power_aero_w"] + s["power_grade_w"] + s["power_inertia_w"]
    np.testing.assert_allclose(wheel, s["true_wheel_power_w"], atol=1e-6)
    np.testing.assert_allclose(
        s.select(terms).sum_horizontal(), s["true_battery_power_w"], atol=1e-6
    )
    for (vid, _), g in s.group_by("vehicle_id", "trip_id"):
        veh = fleet.vehicles[vid]
        m, v, a = (
            veh["curb_mass_kg"],
            g["true_speed_mps"].to_numpy(),
            g["true_accel_mps2"].to_numpy(),
        )
        alpha = np.arctan(g["true_grade_pct"].to_numpy() / 100.0)
        cda = veh["frontal_area_m2"] * veh["drag_coefficient"]
        force = (
            m * G * veh["rolling_resistance_coefficient"] * np.cos(alpha)
            + 0.5 * RHO0 * cda * v**2
            + m * G * np.sin(alpha)
            + m * a
        )
        np.testing.assert_allclose(force * v, g["true_wheel_power_w"], rtol=1e-9, atol=1e-6)


def test_energy_audit_battery_energy_equals_terms_over_efficiencies(fleet):
    for row in fleet.trips.iter_rows(named=True):
        g = _trip(fleet.samples, row["vehicle_id"], row["trip_id"])
        veh = fleet.vehicles[row["vehicle_id"]]
        t = g["time_s"].to_numpy()
        wheel = (
            g.select("power_rolling_w", "power_aero_w", "power_grade_w", "power_inertia_w")
            .sum_horizontal()
            .to_numpy()
        )
        rederived = (
            np.where(
                wheel >= 0, wheel / veh["drivetrain_efficiency"], wheel * veh["regen_efficiency"]
            )
            + veh["auxiliary_power_w"]
        )
        e_terms = np.trapezoid(rederived, t) / 3.6e6
        e_truth = np.trapezoid(g["true_battery_power_w"].to_numpy(), t) / 3.6e6
        assert e_truth == pytest.approx(row["true_energy_kwh"], rel=1e-9)
        assert e_truth == pytest.approx(e_terms, rel=0.005)
        # plausibility: 3-45 kWh/100 km (short downhill trips can be low, vans high)
        assert 3.0 < 100.0 * e_truth / row["true_distance_km"] < 45.0


def test_logged_pack_power_integrates_to_true_energy(fleet):
    for vid, tid in _clean_battery_trips(fleet):
        logged = _trip(fleet.logs, vid, tid).sort("timestamp")
        t = (logged["timestamp"] - logged["timestamp"][0]).dt.total_microseconds().to_numpy() / 1e6
        power = (logged["battery_voltage_v"] * logged["battery_current_a"]).to_numpy()
        e_logged = np.trapezoid(power, t) / 3.6e6
        truth = fleet.trips.filter((pl.col("vehicle_id") == vid) & (pl.col("trip_id") == tid))
        assert e_logged == pytest.approx(truth["true_energy_kwh"].item(), rel=0.01)


def test_pack_voltage_soc_and_current_are_consistent(fleet):
    for (vid, _), g in fleet.samples.group_by("vehicle_id", "trip_id"):
        veh = fleet.vehicles[vid]
        r = veh["internal_resistance_ohm"]
        i, v, ocv = (g[c].to_numpy() for c in ("true_current_a", "true_voltage_v", "true_ocv_v"))
        np.testing.assert_allclose(v, ocv - r * i, atol=1e-9)
        np.testing.assert_allclose(v * i, g["true_battery_power_w"], rtol=1e-6, atol=1e-3)
        soc = g["true_soc_pct"].to_numpy()
        t = g["time_s"].to_numpy()
        charge_ah = np.trapezoid(i, t) / 3600.0
        assert soc[0] - soc[-1] == pytest.approx(100.0 * charge_ah / veh["capacity_ah"], rel=1e-3)
        cell = ocv / veh["cells_in_series"]  # NMC cell: about 3.4 V empty to 4.15 V full
        assert 3.3 < cell.min() and cell.max() < 4.25
    # an independent check of the current formula: P = (Voc - R I) I
    current = pack_current_a(50_000.0, 360.0, 0.1)
    assert (360.0 - 0.1 * current) * current == pytest.approx(50_000.0)
    assert float(terminal_voltage_v(360.0, current, 0.1)) == pytest.approx(360.0 - 0.1 * current)
    coeffs = fleet.vehicles["EV01"]["ocv_cell_coefficients_v"]
    soc = np.linspace(0.0, 1.0, 101)
    assert np.all(np.diff(ocv_pack_v(soc, coeffs, 96)) > 0)


def test_true_grade_is_the_derivative_of_true_altitude(fleet):
    terrain = json.loads((fleet.truth_dir / "truth_terrain.json").read_text())
    n_hilly = 0
    for (vid, tid), g in fleet.samples.group_by("vehicle_id", "trip_id"):
        x = g["true_distance_m"].to_numpy()
        z = g["true_altitude_m"].to_numpy()
        grade = g["true_grade_pct"].to_numpy()
        assert np.abs(grade).max() <= 8.0 + 1e-9
        # re-derive from the recorded sinusoids, with the analytic derivative
        p = terrain[f"{vid}/{tid}"]
        z_ref = np.full_like(x, p["base_altitude_m"])
        g_ref = np.zeros_like(x)
        for a, w, phi in zip(p["amplitudes_m"], p["wavelengths_m"], p["phases_rad"], strict=True):
            z_ref += a * np.sin(2 * np.pi * x / w + phi)
            g_ref += 100.0 * a * 2 * np.pi / w * np.cos(2 * np.pi * x / w + phi)
        np.testing.assert_allclose(z, z_ref, atol=1e-9)
        np.testing.assert_allclose(grade, g_ref, atol=1e-9)
        # numerical derivative over distance on moving samples; central differences err
        # by about (k h)^2 / 6 of a component (h the sample spacing, k = 2 pi / wavelength)
        moving = np.concatenate([[True], np.diff(x) > 0.5])
        numeric = 100.0 * np.gradient(z[moving], x[moving])
        err = np.abs(numeric - grade[moving])[1:-1]
        assert np.median(err) < 0.05 and err.max() < 0.5
        n_hilly += p["amplitudes_m"] != []
    assert 0 < n_hilly < fleet.trips.height  # some trips hilly, some flat


def test_logged_signals_follow_truth_within_sensor_noise(fleet):
    for vid, tid in _clean_battery_trips(fleet):
        logged = _trip(fleet.logs, vid, tid).sort("timestamp")
        truth = _trip(fleet.samples, vid, tid)
        assert logged.height == truth.height
        assert (logged["timestamp"] == truth["timestamp"]).all()
        speed_err = logged["speed_kmh"].to_numpy() - 3.6 * truth["true_speed_mps"].to_numpy()
        assert np.std(speed_err) < 0.7 and np.abs(speed_err).max() < 4.0
        alt_err = logged["altitude_m"].to_numpy() - truth["true_altitude_m"].to_numpy()
        assert abs(np.std(alt_err) - CONFIG.altitude_noise_m) < 0.6
        dt = np.diff(truth["time_s"].to_numpy())
        assert dt.min() >= 0.93 and dt.max() <= 1.07 and dt.std() > 0.005  # jitter, no gaps
        v_err = logged["battery_voltage_v"].to_numpy() - truth["true_voltage_v"].to_numpy()
        assert np.std(v_err) < 0.7
        assert logged["soc_pct"].to_numpy() % 0.5 == pytest.approx(0.0)
        # pedals agree with the sign of the wheel force while moving
        force = truth["true_wheel_force_n"].to_numpy()
        moving = truth["true_speed_mps"].to_numpy() > 1.0
        assert np.all(logged["throttle_pct"].to_numpy()[moving & (force < 0)] == 0.0)
        assert np.all(logged["brake_pct"].to_numpy()[moving & (force > 0)] == 0.0)


def test_driving_is_plausible(fleet):
    s = fleet.samples
    assert s["true_accel_mps2"].min() > -6.0 and s["true_accel_mps2"].max() < 3.0
    by_route = fleet.trips.join(
        s.group_by("vehicle_id", "trip_id").agg(pl.col("true_speed_mps").max().alias("vmax")),
        on=["vehicle_id", "trip_id"],
    )
    for row in by_route.iter_rows(named=True):
        vmax_kmh = 3.6 * row["vmax"]
        assert (
            vmax_kmh < {"urban": 65, "rural": 120, "highway": 150, "mixed": 150}[row["route_type"]]
        )
    ends = s.group_by("vehicle_id", "trip_id").agg(pl.col("true_speed_mps").last())
    assert (ends["true_speed_mps"] == 0.0).all()


# --- defects --------------------------------------------------------------------------------


def test_every_rule_is_injected_and_clean_trips_exist(fleet):
    counts = {}
    for per_trip in fleet.defects.values():
        for rule, n in per_trip.items():
            counts[rule] = counts.get(rule, 0) + n
    assert set(counts) == set(DEFECT_RULES)
    recorded = fleet.defect_samples.group_by("vehicle_id", "trip_id", "rule").len()
    for row in recorded.iter_rows(named=True):
        assert fleet.defects[f"{row['vehicle_id']}/{row['trip_id']}"][row["rule"]] == row["len"]
    assert sum(1 for d in fleet.defects.values() if not d) >= 3


def _defects(fleet: Fleet, rule: str) -> pl.DataFrame:
    out = fleet.defect_samples.filter(pl.col("rule") == rule)
    assert out.height > 0, rule
    return out


def _logged_at(fleet: Fleet, rule: str) -> pl.DataFrame:
    """Written rows at the timestamps of a rule's affected samples, joined to the truth."""
    hits = _defects(fleet, rule).select("vehicle_id", "trip_id", "timestamp", "sample_index")
    truth = fleet.samples.select(
        "vehicle_id",
        "trip_id",
        "timestamp",
        "true_speed_mps",
        "true_altitude_m",
        "true_voltage_v",
        "true_current_a",
    )
    return hits.join(fleet.logs, on=["vehicle_id", "trip_id", "timestamp"], how="left").join(
        truth, on=["vehicle_id", "trip_id", "timestamp"], how="left"
    )


def test_duplicates_and_unsorted_rows_are_in_the_files(fleet):
    dup = _logged_at(fleet, "timestamp_duplicate")
    per_stamp = dup.group_by("vehicle_id", "trip_id", "timestamp").agg(
        pl.len(), pl.col("speed_kmh").n_unique().alias("n_speed")
    )
    assert (per_stamp["len"] == 2).all() and (per_stamp["n_speed"] == 1).all()
    for row in _defects(fleet, "timestamp_unsorted").iter_rows(named=True):
        logged = _trip(fleet.logs, row["vehicle_id"], row["trip_id"]).filter(
            pl.col("timestamp").is_not_null()
        )
        stamps = logged["timestamp"].to_list()
        pos = stamps.index(row["timestamp"])
        assert stamps[pos - 1] > stamps[pos]


def test_gaps_are_missing_from_the_files(fleet):
    gap = _defects(fleet, "timestamp_gap")
    present = gap.join(fleet.logs, on=["vehicle_id", "trip_id", "timestamp"], how="inner")
    assert present.height == 0
    for (vid, tid), g in gap.group_by("vehicle_id", "trip_id"):
        assert 60 <= g.height <= 300
        stamps = _trip(fleet.logs, vid, tid)["timestamp"].drop_nulls().sort()
        assert stamps.diff().dt.total_seconds().max() >= 60


def test_value_defects_are_in_the_files(fleet):
    spikes = _logged_at(fleet, "speed_spike")
    jump = spikes["speed_kmh"] - 3.6 * spikes["true_speed_mps"]
    assert (jump > 55.0).all() and (jump < 125.0).all()

    pedals = _logged_at(fleet, "pedal_overlap")
    assert ((pedals["throttle_pct"] > 20.0) & (pedals["brake_pct"] > 20.0)).all()
    for (_, _), g in pedals.group_by("vehicle_id", "trip_id"):
        assert 30 <= g.height <= 120

    for rule, lo, hi in (("gps_dropout_short", 3, 8), ("gps_dropout_long", 30, 90)):
        gps = _logged_at(fleet, rule)
        assert (
            gps.select("latitude_deg", "longitude_deg", "altitude_m").null_count().row(0)
            == (gps.height,) * 3
        )
        run = gps.sort("vehicle_id", "trip_id", "sample_index")["sample_index"].diff().fill_null(1)
        n_runs = int((run != 1).sum()) + gps.select("vehicle_id", "trip_id").n_unique()
        assert lo * n_runs <= gps.height <= hi * n_runs

    alt = _logged_at(fleet, "altitude_spike")
    off = (alt["altitude_m"] - alt["true_altitude_m"]).abs()
    assert ((off > 25.0) & (off < 95.0)).all()

    outliers = _logged_at(fleet, "battery_outlier")
    ratio = outliers["battery_voltage_v"] / outliers["true_voltage_v"]
    assert ((ratio == 0.0) | ((ratio - 2.0).abs() < 0.02)).all()

    flipped = _logged_at(fleet, "current_sign_flipped")
    assert flipped.select("vehicle_id", "trip_id").n_unique() == 1
    i_log, i_true = flipped["battery_current_a"].to_numpy(), flipped["true_current_a"].to_numpy()
    assert np.abs(i_log + i_true).max() < 3.0 and np.corrcoef(i_log, i_true)[0, 1] < -0.99


def test_bad_rows_are_in_the_csv_text(fleet):
    bad = _defects(fleet, "bad_row")
    for (vid, tid), g in bad.group_by("vehicle_id", "trip_id"):
        path = Path(_trip(fleet.logs, vid, tid)["_file"][0])
        assert path.suffix != ".parquet"
        text = pl.read_csv(io.StringIO(_csv_text(path)), infer_schema=False).filter(
            (pl.col("vehicle_id") == vid) & (pl.col("trip_id") == tid)
        )
        n_err = g.filter(pl.col("detail").str.contains("ERR")).height
        n_missing = g.height - n_err
        assert (text["speed_kmh"] == "ERR").sum() == n_err
        assert text["timestamp"].null_count() == n_missing
        for row in g.filter(pl.col("detail").str.contains("ERR")).iter_rows(named=True):
            stamp = f"{row['timestamp']:%Y-%m-%dT%H:%M:%S.%f}"[:-3] + "Z"
            assert text.filter(pl.col("timestamp") == stamp)["speed_kmh"].item() == "ERR"


def test_undeclared_samples_carry_no_defect(fleet):
    """Outside the declared samples, nothing in the logs looks like a defect."""
    declared = fleet.defect_samples.select("vehicle_id", "trip_id", "timestamp").unique()
    # rows without a timestamp are bad_row defects, checked in the CSV text
    n_missing = fleet.defect_samples.filter(pl.col("detail") == "timestamp missing").height
    assert fleet.logs["timestamp"].null_count() == n_missing
    logs = fleet.logs.drop_nulls("timestamp").join(
        declared, on=["vehicle_id", "trip_id", "timestamp"], how="anti"
    )
    truth = fleet.samples.select(
        "vehicle_id", "trip_id", "timestamp", "true_speed_mps", "true_altitude_m"
    )
    joined = logs.join(truth, on=["vehicle_id", "trip_id", "timestamp"], how="inner")
    assert joined.height == logs.height
    assert (joined["speed_kmh"] - 3.6 * joined["true_speed_mps"]).abs().max() < 5.0
    assert (joined["altitude_m"] - joined["true_altitude_m"]).abs().max() < 20.0
    assert (
        joined.select("latitude_deg", "longitude_deg", "altitude_m")
        .null_count()
        .sum_horizontal()
        .item()
        == 0
    )
    assert not ((joined["throttle_pct"] > 20.0) & (joined["brake_pct"] > 20.0)).any()


# --- the seam for concealed effects -----------------------------------------------------


@dataclass(frozen=True)
class _ConstantEffect:
    """Test effect: +100 W at the wheel while moving, +50 W at the battery."""

    name: str = "test"
    requires_soc: bool = False

    def wheel_terms_w(self, vehicle, samples):
        return {"push": np.where(samples.speed_mps > 0, 100.0, 0.0)}

    def battery_terms_w(self, vehicle, samples, wheel_power_w, battery_power_w):
        return {"heater": np.full_like(wheel_power_w, 50.0)}


def _samples(n: int = 5) -> SampleInputs:
    return SampleInputs(
        time_s=np.arange(n, dtype=float),
        speed_mps=np.linspace(0.0, 20.0, n),
        accel_mps2=np.full(n, 0.5),
        grade_pct=np.full(n, 2.0),
        heading_deg=np.zeros(n),
        ambient_temp_c=np.full(n, 10.0),
        road_surface=np.array(["highway"] * n),
        road_condition="dry",
        drive_mode="comfort",
        mass_kg=1500.0,
    )


def test_effects_add_named_terms_through_the_drivetrain():
    vehicle = draw_fleet(np.random.default_rng(0), 1)[0]
    base = forward_power(vehicle, _samples())
    extra = forward_power(vehicle, _samples(), (_ConstantEffect(),))
    assert set(extra.all_terms_w()) == set(base.all_terms_w()) | {"test_push", "test_heater"}
    moving = _samples().speed_mps > 0
    np.testing.assert_allclose(extra.wheel_power_w - base.wheel_power_w, np.where(moving, 100.0, 0))
    # traction here: 100 W at the wheel costs 100 / eta_drive at the battery, plus the 50 W
    expected = np.where(moving, 100.0 / vehicle.drivetrain_efficiency, 0.0) + 50.0
    np.testing.assert_allclose(extra.battery_power_w - base.battery_power_w, expected, rtol=1e-9)
    with pytest.raises(ValueError, match="twice"):
        forward_power(vehicle, _samples(), (_ConstantEffect(), _ConstantEffect()))


# --- logging rate ---------------------------------------------------------------------------


def test_a_slow_logger_records_the_driving_of_a_fast_one(tmp_path):
    """The car's dynamics do not depend on its logger: at 0.2 Hz the log holds every fifth
    state of the same seed's 1 Hz driving, and the trip energies are the 1 Hz ones.

    (The driver model once stepped on the 5 s log grid, where its speed tracking is unstable:
    speed swung 0 -> 25 -> 0 m/s between samples.)"""
    base = SimulationConfig(seed=11, n_vehicles=2, trips_per_vehicle=2, defects=False)
    fast = simulate_fleet(tmp_path / "fast", base)
    slow = simulate_fleet(tmp_path / "slow", replace(base, sample_rate_hz=0.2))
    cols = ["vehicle_id", "trip_id", "timestamp", "true_speed_mps", "true_battery_power_w"]
    a = pl.read_parquet(fast.truth_dir / "truth_samples.parquet").select(cols)
    b = pl.read_parquet(slow.truth_dir / "truth_samples.parquet").select(cols)
    joined = b.join(a, on=["vehicle_id", "trip_id", "timestamp"], suffix="_1hz")
    assert joined.height == b.height  # every slow sample is a state of the fast run
    np.testing.assert_array_equal(joined["true_speed_mps"], joined["true_speed_mps_1hz"])
    np.testing.assert_allclose(joined["true_battery_power_w"], joined["true_battery_power_w_1hz"], rtol=1e-9, atol=1e-6)
    steps = b.group_by("vehicle_id", "trip_id").agg((pl.col("timestamp").diff().dt.total_milliseconds() / 1000.0).median().alias("period_s"))
    assert steps["period_s"].to_numpy() == pytest.approx(5.0, abs=0.05)
    trips_a = pl.read_csv(fast.truth_dir / "truth_trips.csv").sort("vehicle_id", "trip_id")
    trips_b = pl.read_csv(slow.truth_dir / "truth_trips.csv").sort("vehicle_id", "trip_id")
    np.testing.assert_allclose(trips_b["true_energy_kwh"], trips_a["true_energy_kwh"], rtol=1e-9)
    assert (b.group_by("vehicle_id", "trip_id").agg(pl.col("true_speed_mps").sort_by("timestamp").last())["true_speed_mps"] == 0.0).all()

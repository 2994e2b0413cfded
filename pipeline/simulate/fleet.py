"""Synthetic fleet with known truth: the orchestrator.

    simulate_fleet(out_dir, config, truth_dir) -> SimulationSummary

Flat list of stages:

1. draw the vehicles (vehicles.py) and plan every trip: route type, driving
   style, drive mode, start time, weather, terrain, battery channels;
2. build routes and run the driver model on all trips at once (driver.py);
3. per trip: kinematics, terrain and GPS track, forward power as named terms
   (forward.py), pack current / voltage / SOC (battery.py), logged columns
   with sensor noise;
4. assign trips to files, plan and inject defects (defects.py);
5. write the logs, ``vehicles.csv`` and the truth.

Truth files (in ``truth_dir``, never inside ``out_dir`` which ingestion scans):
``truth_samples.parquet``, ``truth_trips.csv``, ``truth_defects.json``,
``truth_defect_samples.parquet``, ``truth_vehicles.json``, ``truth_terrain.json``,
``config.json`` and ``concealed.json`` (the answer key of the concealed effects,
``{"effects": [{"effect", "parameters", "description", "reference"}], "seed"}``,
an empty list for the null fleet).

Definitions of the truth (so that tests can re-derive it):

- samples sit at the logged timestamps (jitter included); the driver model steps
  exactly from one to the next, so ``true_speed_mps`` is the state at each. Below
  1 Hz the driver and the physics step k = ceil(1 s x rate) times per logged
  sample (``internal_substeps``) and the log holds every k-th state;
- ``true_distance_m`` = trapezoidal integral of speed over time;
  ``true_accel_mps2`` = ``numpy.gradient(speed, time)`` (second-order central
  differences) over the internal steps, the quantity the cleaning stage estimates;
- ``true_altitude_m`` / ``true_grade_pct`` = terrain.py at ``true_distance_m``;
- ``power_<term>_w`` sum to ``true_battery_power_w`` sample by sample (forward.py);
  a concealed effect's terms are ``power_<effect id>_<term>_w``;
- ``effect_power_<effect id>_w`` = battery power with every concealed effect minus
  battery power with all but that one (its marginal share; not part of the sum above);
- ``true_energy_kwh`` = trapezoidal integral of ``true_battery_power_w`` over the
  internal steps of the trip, including those a
  ``timestamp_gap`` later removes;
- ``true_soc_pct`` from the pack current (battery.py); the log shows it in 0.5 % steps;
- mass moved = curb mass (payload is a concealed effect, effects.py).

Concealed effects (``config.conceal``) draw their parameters from a stream of their
own, so the same seed gives the same routes, drivers, weather and speed traces
with or without them; no logged column carries a concealed quantity (effects
that would leak through a channel, e.g. the heater through ``aux_power_w``,
name it in ``hides_columns`` and it is written null).
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.constants import J_PER_KWH
from pipeline.models.road_load import aerodynamic_drag_force_n, rolling_resistance_force_n
from pipeline.schema import CONTRACT_SAMPLE_COLUMNS, DRIVE_MODES, ROAD_SURFACES, VEHICLE_COLUMNS
from pipeline.simulate.battery import cumulative_trapezoid, simulate_pack
from pipeline.simulate.config import SimulationConfig, SimulationSummary
from pipeline.simulate.defects import TripDefectSlot, inject_defects, plan_defects
from pipeline.simulate.driver import (
    DRIVER_STYLES,
    ROAD_CONDITION_SPEED_FACTOR,
    STYLE_TRIP_SPEED_FACTOR,
    STYLES,
    drive_trips,
)
from pipeline.simulate.effects import answer_key, link_effects, make_effects
from pipeline.simulate.forward import SampleInputs, forward_power
from pipeline.simulate.gps import (
    HEADING_WALK_RAD_PER_SQRT_M,
    heading_track_rad,
    position_noise_deg,
    positions_deg,
)
from pipeline.simulate.routes import MEAN_TRIP_SPEED_MPS, ROUTE_TYPES, Route, build_route
from pipeline.simulate.terrain import TerrainProfile, altitude_m, draw_terrain, grade_pct
from pipeline.simulate.vehicles import (
    VEHICLE_TYPES,
    VehicleParams,
    draw_fleet,
    vehicle_table_rows,
)
from pipeline.simulate.weather import TEMPERATURE_RANGE_C, road_condition, trip_temperature_c
from pipeline.simulate.writer import FORMAT_SUFFIX, write_log_file
from pipeline.units import mps_to_kmh

log = logging.getLogger(__name__)

LOCAL_UTC_OFFSET_H = 1.0  # fleet in Central Europe; weather follows local time
DURATION_CAP_FACTOR = 1.6  # a trip is cut at 1.6 * the longest target duration (flagged)
STYLE_PROBABILITIES = (0.3, 0.5, 0.2)  # calm, normal, aggressive
DRIVE_MODE_BY_STYLE = {  # P(eco, comfort, sport | style)
    "calm": (0.6, 0.35, 0.05),
    "normal": (0.25, 0.6, 0.15),
    "aggressive": (0.05, 0.35, 0.6),
}
PEDAL_TORQUE_SCALE = {"eco": 0.6, "comfort": 0.8, "sport": 1.0}  # seed 003 eq. (8), pedal maps
MAX_TRACTION_ACCEL_MPS2 = 4.0  # full throttle force / mass at low speed
FULL_BRAKE_DECEL_MPS2 = 8.0  # brake pedal travel 100 % at this deceleration
COAST_DECEL_MPS2 = 0.4  # lift-off regeneration covers decelerations up to this without brake
CONCEAL_STREAM = 8  # SeedSequence child of the concealed effects (children 0-7: the fleet)


def soc_start_frac(rng: np.random.Generator, full_charge_share: float) -> float:
    """Start SOC [0-1] of a trip, one uniform draw either way.

    Share 0: U(0.45, 0.95) (the default fleet). Otherwise that share of trips
    starts just charged, SOC 0.90-0.97 (below full, so that regeneration at the
    start cannot push SOC above 1), the rest 0.45-0.90.

    >>> soc_start_frac(np.random.default_rng(0), 1.0) >= 0.9
    True
    """
    if full_charge_share == 0.0:
        return float(rng.uniform(0.45, 0.95))
    u = float(rng.random())
    low = 1.0 - full_charge_share
    if u < low:
        return 0.45 + 0.45 * u / low
    return 0.90 + 0.07 * (u - low) / full_charge_share


@dataclass(frozen=True)
class TripPlan:
    """Everything decided about a trip before it is driven."""

    vehicle_index: int
    vehicle_id: str
    trip_id: str
    route_type: str
    driver_style: str
    drive_mode: str
    start_utc: dt.datetime
    temperature_c: float
    temperature_drift_c: float
    road_condition: str
    flat: bool
    target_duration_s: float
    has_battery_data: bool
    soc_start_frac: float


def _check_dirs(out_dir: Path, truth_dir: Path, overwrite: bool) -> None:
    out_abs, truth_abs = out_dir.resolve(), truth_dir.resolve()
    if truth_abs == out_abs or out_abs in truth_abs.parents:
        raise ValueError("truth_dir must not lie inside out_dir (ingestion scans out_dir)")
    for d in (out_dir, truth_dir):
        if d.exists() and any(d.iterdir()):
            if not overwrite:
                raise FileExistsError(f"{d} is not empty (pass overwrite=True to replace it)")
            shutil.rmtree(d)
        d.mkdir(parents=True, exist_ok=True)


def _plan_trips(rng: np.random.Generator, config: SimulationConfig, fleet: list[VehicleParams]):
    """Trip plans, vehicle by vehicle; trips of one vehicle sit in disjoint time slots."""
    type_weights = {t.name: np.asarray(t.route_weights) for t in VEHICLE_TYPES}
    start = dt.datetime.fromisoformat(config.start_date).replace(tzinfo=dt.UTC)
    span_s = config.span_days * 86400.0
    slot_s = span_s / config.trips_per_vehicle
    cap_s = DURATION_CAP_FACTOR * config.trip_minutes[1] * 60.0 + 600.0
    if slot_s < cap_s:
        raise ValueError("span_days too short for trips_per_vehicle non-overlapping trips")
    n_trips = len(fleet) * config.trips_per_vehicle
    n_no_battery = round(config.no_battery_share * n_trips)
    no_battery = set(rng.permutation(n_trips)[:n_no_battery].tolist())
    width = max(3, len(str(config.trips_per_vehicle)))
    plans = []
    for vi, vehicle in enumerate(fleet):
        weights = type_weights[vehicle.vehicle_type]
        for k in range(config.trips_per_vehicle):
            slot_start = k * slot_s
            if slot_s >= 2 * 86400.0:
                day = int(rng.integers(0, int(slot_s // 86400.0) - 1))
                hour_local = rng.uniform(6.0, 20.0)
                offset = day * 86400.0 + (hour_local - LOCAL_UTC_OFFSET_H) * 3600.0
            else:
                offset = rng.uniform(0.0, slot_s - cap_s)
            start_utc = start + dt.timedelta(seconds=round(slot_start + offset, 3))
            local = start_utc + dt.timedelta(hours=LOCAL_UTC_OFFSET_H)
            temperature = trip_temperature_c(
                rng, local.timetuple().tm_yday, local.hour + local.minute / 60.0
            )
            style = str(rng.choice(DRIVER_STYLES, p=STYLE_PROBABILITIES))
            plans.append(
                TripPlan(
                    vehicle_index=vi,
                    vehicle_id=vehicle.vehicle_id,
                    trip_id=f"T{k + 1:0{width}d}",
                    route_type=str(rng.choice(ROUTE_TYPES, p=weights / weights.sum())),
                    driver_style=style,
                    drive_mode=str(rng.choice(DRIVE_MODES, p=DRIVE_MODE_BY_STYLE[style])),
                    start_utc=start_utc,
                    temperature_c=round(temperature, 2),
                    temperature_drift_c=float(rng.normal(0.0, 0.7)),
                    road_condition=road_condition(rng, temperature),
                    flat=bool(rng.random() < config.flat_trip_share),
                    target_duration_s=float(rng.uniform(*config.trip_minutes) * 60.0),
                    has_battery_data=len(plans) not in no_battery,
                    soc_start_frac=soc_start_frac(rng, config.effective_full_charge_share),
                )
            )
    return plans


def _time_grid_s(rng: np.random.Generator, config: SimulationConfig, n_trips: int) -> np.ndarray:
    """Sample times [s] of every trip (rows), whole milliseconds, jittered but increasing."""
    period_ms = 1000.0 / config.sample_rate_hz
    cap_s = DURATION_CAP_FACTOR * config.trip_minutes[1] * 60.0
    n_cols = int(np.ceil(cap_s * config.sample_rate_hz)) + 1
    nominal = np.arange(n_cols) * period_ms
    jitter = rng.uniform(-1.0, 1.0, (n_trips, n_cols)) * config.timestamp_jitter_frac * period_ms
    jitter[:, 0] = 0.0
    return np.round(nominal + jitter) / 1000.0


def internal_substeps(sample_rate_hz: float) -> int:
    """Internal steps per logged sample: 1 at 1 Hz and faster, else enough for steps of at most 1 s."""
    return max(1, int(np.ceil(1.0 / sample_rate_hz - 1e-9)))


def _logged_steps(truth: dict, logged: dict, time_s: np.ndarray, k: int) -> tuple[dict, dict, np.ndarray]:
    """Every ``k``-th internal step, as a logger at 1/k of the internal rate records it.

    The last internal step is always logged (a shorter final period). The trip's
    true energies are integrated over every internal step (a logger's samples of
    power are a noisy estimate of them); they travel as ``true_energy_j`` / ``true_wheel_energy_j`` (one value).
    """
    idx = np.arange(0, time_s.size, k)
    if idx[-1] != time_s.size - 1:  # the key-off state closes the log, as it closes the trip
        idx = np.append(idx, time_s.size - 1)
    energy = {
        "true_energy_j": float(np.trapezoid(truth["true_battery_power_w"], time_s)),
        "true_wheel_energy_j": float(np.trapezoid(truth["true_wheel_power_w"], time_s)),
    }
    if k == 1:
        return {**truth, **energy}, logged, time_s
    return {**{n: v[idx] for n, v in truth.items()}, **energy}, {n: v[idx] for n, v in logged.items()}, time_s[idx]


def _pedals(force_n, speed_mps, mass_kg: float, drive_mode: str, rng: np.random.Generator):
    """Throttle and brake pedal [%] consistent with the sign of the wheel force.

    Throttle = 100 F / (k_mode m a_max) when F > 0 (eco needs more pedal for the
    same force, seed 003 eq. (8)); brake travel grows with the deceleration demand
    beyond lift-off regeneration; the brake is held at standstill.
    """
    n = force_n.size
    moving = speed_mps > 0.05
    throttle = np.where(
        (force_n > 0.0) & moving,
        100.0 * force_n / (PEDAL_TORQUE_SCALE[drive_mode] * mass_kg * MAX_TRACTION_ACCEL_MPS2),
        0.0,
    )
    decel_demand = -force_n / mass_kg - COAST_DECEL_MPS2
    brake = np.where(
        moving & (decel_demand > 0.0), 100.0 * decel_demand / FULL_BRAKE_DECEL_MPS2, 0.0
    )
    brake = np.where(moving, brake, rng.uniform(12.0, 25.0))
    throttle = np.where(throttle > 0.0, throttle + rng.normal(0.0, 0.5, n), 0.0)
    brake = np.where(brake > 0.0, brake + rng.normal(0.0, 0.5, n), 0.0)
    return np.clip(throttle, 0.0, 100.0), np.clip(brake, 0.0, 100.0)


def _simulate_trip(
    rng: np.random.Generator,
    config: SimulationConfig,
    plan: TripPlan,
    vehicle: VehicleParams,
    route: Route,
    time_s: np.ndarray,
    speed_mps: np.ndarray,
    segment_index: np.ndarray,
    terrain: TerrainProfile,
    effects: tuple = (),
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], SampleInputs]:
    """Truth columns, logged columns (NaN = null) and the physics inputs of one trip."""
    n = time_s.size
    distance = cumulative_trapezoid(speed_mps, time_s)
    accel = np.gradient(speed_mps, time_s) if n > 1 else np.zeros(n)
    alt = altitude_m(distance, terrain)
    grade = grade_pct(distance, terrain)
    step = np.diff(distance, prepend=0.0)
    turn = np.zeros(n, dtype=bool)
    changed = np.flatnonzero(np.diff(segment_index) != 0) + 1
    turn[changed] = route.turn_at_end[segment_index[changed - 1]]
    heading = heading_track_rad(rng, step, turn, HEADING_WALK_RAD_PER_SQRT_M[plan.route_type])
    horizontal = step * np.cos(np.arctan(grade / 100.0))
    start_lat = vehicle.home_latitude_deg + rng.uniform(-0.05, 0.05)
    start_lon = vehicle.home_longitude_deg + rng.uniform(-0.07, 0.07)
    lat, lon = positions_deg(start_lat, start_lon, heading, horizontal)
    duration = max(float(time_s[-1]), 1.0)
    temp = np.clip(
        plan.temperature_c + plan.temperature_drift_c * time_s / duration, *TEMPERATURE_RANGE_C
    )
    surface_code = route.surface_code[segment_index]
    surface = np.asarray(ROAD_SURFACES)[surface_code]

    samples = SampleInputs(
        time_s=time_s,
        speed_mps=speed_mps,
        accel_mps2=accel,
        grade_pct=grade,
        heading_deg=np.rad2deg(heading) % 360.0,
        ambient_temp_c=temp,
        road_surface=surface,
        road_condition=plan.road_condition,
        drive_mode=plan.drive_mode,
        mass_kg=vehicle.curb_mass_kg,
        altitude_m=alt,
        trip_key=f"{plan.vehicle_id}/{plan.trip_id}",
    )
    pack_args = (
        plan.soc_start_frac,
        vehicle.capacity_ah,
        vehicle.ocv_cell_coefficients_v,
        vehicle.cells_in_series,
        vehicle.internal_resistance_ohm,
    )
    power = forward_power(vehicle, samples, effects)
    pack = simulate_pack(power.battery_power_w, time_s, *pack_args)
    if any(e.requires_soc for e in effects):
        samples = SampleInputs(**{**samples.__dict__, "soc_frac": pack["soc_frac"]})
        power = forward_power(vehicle, samples, effects)
        pack = simulate_pack(power.battery_power_w, time_s, *pack_args)
    effect_power = {}
    for effect in effects:  # marginal battery power of each effect, given the others
        others = link_effects([e for e in effects if e is not effect])
        without = forward_power(vehicle, samples, others).battery_power_w
        effect_power[f"effect_power_{effect.name}_w"] = power.battery_power_w - without

    truth = {
        "time_s": time_s,
        "true_speed_mps": speed_mps,
        "true_accel_mps2": accel,
        "true_distance_m": distance,
        "true_altitude_m": alt,
        "true_grade_pct": grade,
        "true_heading_deg": samples.heading_deg,
        "true_latitude_deg": lat,
        "true_longitude_deg": lon,
        "true_ambient_temp_c": temp,
        "road_surface_code": surface_code,
        "true_wheel_force_n": power.wheel_force_n,
        "true_wheel_power_w": power.wheel_power_w,
        "true_battery_power_w": power.battery_power_w,
        **{f"power_{name}_w": p for name, p in power.all_terms_w().items()},
        **effect_power,
        "true_ocv_v": pack["ocv_v"],
        "true_voltage_v": pack["voltage_v"],
        "true_current_a": pack["current_a"],
        "true_soc_pct": 100.0 * pack["soc_frac"],
    }

    # --- what the logger writes ----------------------------------------------------------
    speed_kmh = np.where(
        speed_mps > 0.0,
        np.maximum(mps_to_kmh(speed_mps) + rng.normal(0.0, config.speed_noise_kmh, n), 0.0),
        0.0,
    )
    dlat, dlon = position_noise_deg(rng, lat, config.gps_position_noise_m)
    res = vehicle.altitude_resolution_m
    alt_logged = np.round((alt + rng.normal(0.0, config.altitude_noise_m, n)) / res) * res
    throttle, brake = _pedals(
        power.wheel_force_n, speed_mps, vehicle.curb_mass_kg, plan.drive_mode, rng
    )
    motor_rpm = speed_mps / vehicle.wheel_radius_m * vehicle.gear_ratio * 60.0 / (2.0 * np.pi)
    motor_torque = np.where(
        speed_mps > 0.05, power.wheel_force_n * vehicle.wheel_radius_m / vehicle.gear_ratio, 0.0
    )
    nan = np.full(n, np.nan)
    battery = plan.has_battery_data
    aux_logged = (
        np.round(power.battery_terms_w["auxiliary"] + rng.normal(0.0, 10.0, n), 0)
        if vehicle.logs_aux_power and battery
        else nan
    )
    logged = {
        "speed_kmh": np.round(speed_kmh, 2),
        "latitude_deg": np.round(lat + dlat, 7),
        "longitude_deg": np.round(lon + dlon, 7),
        "altitude_m": np.round(alt_logged, 2),
        # loggers without pack channels give neither V, I nor SOC (nor motor channels,
        # whose torque * speed would reveal the power): nothing measured about energy
        "battery_voltage_v": (
            np.round(pack["voltage_v"] + rng.normal(0.0, config.voltage_noise_v, n), 2)
            if battery
            else nan.copy()
        ),
        "battery_current_a": (
            np.round(pack["current_a"] + rng.normal(0.0, config.current_noise_a, n), 2)
            if battery
            else nan.copy()
        ),
        "soc_pct": np.round(200.0 * pack["soc_frac"]) / 2.0
        if battery
        else nan.copy(),  # 0.5 % steps
        "ambient_temp_c": np.round((temp + rng.normal(0.0, 0.15, n)) * 2.0) / 2.0,
        "throttle_pct": np.round(throttle, 1),
        "brake_pct": np.round(brake, 1),
        "motor_speed_rpm": np.round(motor_rpm, 1) if battery else nan.copy(),
        "motor_torque_nm": np.round(motor_torque, 1) if battery else nan.copy(),
        "aux_power_w": aux_logged,
    }
    for effect in effects:  # channels that would state a concealed quantity stay null
        for column in getattr(effect, "hides_columns", ()):
            logged[column] = nan.copy()
    return truth, logged, samples


def _assign_files(rng: np.random.Generator, config: SimulationConfig, plans: list[TripPlan]):
    """Group trips into files (consecutive trips of one vehicle) and give each file a format."""
    groups: list[list[int]] = []
    by_vehicle: dict[int, list[int]] = {}
    for i, p in enumerate(plans):
        by_vehicle.setdefault(p.vehicle_index, []).append(i)
    for trips in by_vehicle.values():
        j = 0
        while j < len(trips):
            remaining = len(trips) - j
            size = 1
            if config.multi_trip_files and remaining >= 2 and rng.random() < 0.3:
                size = int(rng.integers(2, min(3, remaining) + 1))
            groups.append(trips[j : j + size])
            j += size
    repeats = -(-len(groups) // len(config.formats))
    formats = rng.permutation(np.tile(np.asarray(config.formats), repeats))[: len(groups)]
    return groups, [str(f) for f in formats]


def _file_path(plans: list[TripPlan], group: list[int], fmt: str) -> Path:
    first, last = plans[group[0]], plans[group[-1]]
    trips = first.trip_id if len(group) == 1 else f"{first.trip_id}-{last.trip_id}"
    name = f"{first.vehicle_id}_{first.start_utc:%Y%m%d}_{trips}{FORMAT_SUFFIX[fmt]}"
    return Path(first.vehicle_id) / f"{first.start_utc:%Y-%m}" / name


def _constant_series(name: str, value: str, n: int) -> pl.Series:
    return pl.Series(name, [value], dtype=pl.String).new_from_index(0, n)


def _surface_series(codes: np.ndarray) -> pl.Series:
    """Road surface names from their codes (index into ROAD_SURFACES)."""
    return pl.Series("road_surface", codes, dtype=pl.UInt8).replace_strict(
        list(range(len(ROAD_SURFACES))), list(ROAD_SURFACES), return_dtype=pl.String
    )


def _contract_frame(
    plan: TripPlan, timestamps_us: np.ndarray, logged: dict, surface_code, rows
) -> pl.DataFrame:
    n = rows.size
    columns: dict[str, pl.Series] = {
        "vehicle_id": _constant_series("vehicle_id", plan.vehicle_id, n),
        "trip_id": _constant_series("trip_id", plan.trip_id, n),
        "timestamp": pl.Series("timestamp", timestamps_us[rows], dtype=pl.Int64).cast(
            pl.Datetime("us", "UTC")
        ),
        "road_surface": _surface_series(surface_code[rows]),
        "road_condition": _constant_series("road_condition", plan.road_condition, n),
        "drive_mode": _constant_series("drive_mode", plan.drive_mode, n),
    }
    for name, values in logged.items():
        columns[name] = pl.Series(name, values[rows], dtype=pl.Float64, nan_to_null=True)
    return pl.DataFrame([columns[c] for c in CONTRACT_SAMPLE_COLUMNS])


def simulate_fleet(
    out_dir: Path,
    config: SimulationConfig = SimulationConfig(),  # noqa: B008 - frozen, safe as default
    truth_dir: Path | None = None,
    *,
    overwrite: bool = False,
) -> SimulationSummary:
    """Simulate a fleet, write its logs to ``out_dir`` and the truth to ``truth_dir``.

    ``truth_dir`` defaults to the sibling ``<out_dir>.truth``. Both must be empty
    or absent, unless ``overwrite`` (then both are deleted first). Deterministic
    for a given ``config`` (``numpy.random.SeedSequence(config.seed)``).
    """
    out_dir = Path(out_dir)
    truth_dir = (
        Path(truth_dir) if truth_dir is not None else out_dir.parent / (out_dir.name + ".truth")
    )
    _check_dirs(out_dir, truth_dir, overwrite)
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(config.seed).spawn(8)]
    rng_fleet, rng_plan, rng_route, rng_drive, rng_files, rng_defects, rng_table, rng_trip = streams
    # a ninth child of the same seed: concealment leaves the eight fleet streams untouched
    rng_conceal = np.random.default_rng(
        np.random.SeedSequence(config.seed).spawn(CONCEAL_STREAM + 1)[CONCEAL_STREAM]
    )
    concealed = make_effects(config.conceal, rng_conceal)
    effects = tuple(config.effects) + concealed

    # 1. vehicles and trip plans
    fleet = draw_fleet(rng_fleet, config.n_vehicles)
    plans = _plan_trips(rng_plan, config, fleet)
    n_trips = len(plans)

    # 2. routes and the driver model, all trips at once
    routes, terrains, hilliness = [], [], []
    for p in plans:
        factor = ROAD_CONDITION_SPEED_FACTOR[p.road_condition]
        mean_speed = MEAN_TRIP_SPEED_MPS[p.route_type] * STYLE_TRIP_SPEED_FACTOR[p.driver_style]
        target_m = p.target_duration_s * mean_speed * factor
        routes.append(build_route(rng_route, p.route_type, target_m))
        base = float(rng_route.uniform(480.0, 560.0))
        profile, h = draw_terrain(rng_route, p.route_type, p.flat, base)
        terrains.append(profile)
        hilliness.append(h)
    # The driver and the physics step at 1 Hz or faster whatever the logging rate: a car's
    # dynamics do not depend on its logger, and the driver's speed tracking (gain ~0.5-1 /s)
    # is unstable on 5 s steps. A slower logger records every k-th state.
    k = internal_substeps(config.sample_rate_hz)
    time_grid = _time_grid_s(rng_drive, replace(config, sample_rate_hz=config.sample_rate_hz * k), n_trips)
    drive = drive_trips(
        routes=routes,
        styles=[STYLES[p.driver_style] for p in plans],
        road_speed_factor=np.array([ROAD_CONDITION_SPEED_FACTOR[p.road_condition] for p in plans]),
        terrains=terrains,
        mass_kg=np.array([fleet[p.vehicle_index].curb_mass_kg for p in plans]),
        max_power_w=np.array([fleet[p.vehicle_index].max_power_w for p in plans]),
        rolling_force_n=np.array(
            [
                rolling_resistance_force_n(v.curb_mass_kg, v.rolling_resistance_coefficient, 0.0)
                for v in (fleet[p.vehicle_index] for p in plans)
            ]
        ),
        aero_force_n_per_mps2=np.array(
            [aerodynamic_drag_force_n(1.0, fleet[p.vehicle_index].drag_area_m2) for p in plans]
        ),
        start_dwell_s=rng_drive.uniform(3.0, 10.0, n_trips),
        time_s=time_grid,
        rng=rng_drive,
    )

    # 3. per trip: physics, pack, logged columns
    trip_rngs = [
        np.random.default_rng(s)
        for s in np.random.SeedSequence(int(rng_trip.integers(2**63))).spawn(n_trips)
    ]
    truths, loggeds, stamps, trip_inputs = [], [], [], []
    for i, p in enumerate(plans):
        n = int(drive.n_steps[i])
        t = time_grid[i, :n]
        truth, logged, inputs = _simulate_trip(
            trip_rngs[i],
            config,
            p,
            fleet[p.vehicle_index],
            routes[i],
            t,
            drive.speed_mps[i, :n],
            drive.segment_index[i, :n].astype(np.int64),
            terrains[i],
            effects,
        )
        trip_inputs.append((fleet[p.vehicle_index], inputs))
        truth, logged, t = _logged_steps(truth, logged, t, k)
        start_us = int(round(p.start_utc.timestamp() * 1e6))
        truths.append(truth)
        loggeds.append(logged)
        stamps.append(start_us + np.round(t * 1e6).astype(np.int64))

    # 4. files and defects
    groups, formats = _assign_files(rng_files, config, plans)
    file_of_trip: dict[int, tuple[Path, str]] = {}
    for group, fmt in zip(groups, formats, strict=True):
        path = _file_path(plans, group, fmt)
        for i in group:
            file_of_trip[i] = (path, fmt)
    slots = [
        TripDefectSlot(
            has_battery_data=p.has_battery_data,
            in_csv_file=file_of_trip[i][1] != "parquet",
            duration_s=float(truths[i]["time_s"][-1]),
        )
        for i, p in enumerate(plans)
    ]
    rule_plan = plan_defects(rng_defects, slots) if config.defects else [()] * n_trips
    defect_rngs = [
        np.random.default_rng(s)
        for s in np.random.SeedSequence(int(rng_defects.integers(2**63))).spawn(n_trips)
    ]
    injections = [
        inject_defects(
            defect_rngs[i],
            rule_plan[i],
            loggeds[i],
            truths[i]["true_speed_mps"],
            config.sample_rate_hz,
        )
        for i in range(n_trips)
    ]

    # 5. write logs
    files, n_rows = [], 0
    for group, fmt in zip(groups, formats, strict=True):
        rel = file_of_trip[group[0]][0]
        frames = [
            _contract_frame(
                plans[i],
                stamps[i],
                loggeds[i],
                truths[i]["road_surface_code"],
                injections[i].row_order,
            )
            for i in group
        ]
        speed_text = np.concatenate([injections[i].speed_text_rows for i in group])
        missing_ts = np.concatenate([injections[i].missing_timestamp_rows for i in group])
        frame = pl.concat(frames)
        write_log_file(out_dir / rel, frame, fmt, speed_text, missing_ts)
        files.append(out_dir / rel)
        n_rows += frame.height
    table_rows, blanked = vehicle_table_rows(fleet, rng_table, config.blank_vehicle_parameters)
    pl.DataFrame(table_rows, schema=VEHICLE_COLUMNS).write_csv(out_dir / "vehicles.csv")

    _write_truth(
        truth_dir,
        config,
        fleet,
        blanked,
        plans,
        routes,
        terrains,
        hilliness,
        truths,
        stamps,
        injections,
        file_of_trip,
    )
    (truth_dir / "concealed.json").write_text(
        json.dumps(answer_key(concealed, trip_inputs, config.seed), indent=1)
    )
    log.info("simulated %d trips, %d files, %d rows into %s", n_trips, len(files), n_rows, out_dir)
    return SimulationSummary(
        out_dir=out_dir,
        truth_dir=truth_dir,
        n_files=len(files),
        n_trips=n_trips,
        n_samples=n_rows,
        files=tuple(files),
    )


def _write_truth(
    truth_dir,
    config,
    fleet,
    blanked,
    plans,
    routes,
    terrains,
    hilliness,
    truths,
    stamps,
    injections,
    file_of_trip,
) -> None:
    """All truth files; see the module docstring."""
    trip_rows, defects_json, defect_rows = [], {}, []
    sizes = [truth["time_s"].size for truth in truths]
    in_log = np.zeros(sum(sizes), dtype=bool)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    for i, inj in enumerate(injections):
        in_log[offsets[i] + inj.row_order] = True
    samples = pl.DataFrame(
        {
            "vehicle_id": pl.Series(
                np.repeat([p.vehicle_id for p in plans], sizes), dtype=pl.String
            ),
            "trip_id": pl.Series(np.repeat([p.trip_id for p in plans], sizes), dtype=pl.String),
            "sample_index": pl.Series(
                np.concatenate([np.arange(n, dtype=np.int32) for n in sizes])
            ),
            "timestamp": pl.Series(np.concatenate(stamps), dtype=pl.Int64).cast(
                pl.Datetime("us", "UTC")
            ),
            "in_log": pl.Series(in_log),
        }
    )
    truth_columns = {}
    for name in truths[0]:
        if name in ("true_energy_j", "true_wheel_energy_j"):  # one value per trip, in the trip rows
            continue
        values = np.concatenate([truth[name] for truth in truths])
        if name == "road_surface_code":
            truth_columns["road_surface"] = _surface_series(values)
        else:
            truth_columns[name] = pl.Series(name, values.astype(float))
    samples = samples.with_columns(**truth_columns)

    for i, p in enumerate(plans):
        truth = truths[i]
        n = sizes[i]
        t = truth["time_s"]
        alt_steps = np.diff(truth["true_altitude_m"])
        key = f"{p.vehicle_id}/{p.trip_id}"
        defects_json[key] = dict(injections[i].counts)
        for rule, idx, detail in injections[i].records:
            defect_rows.append((p.vehicle_id, p.trip_id, rule, idx, int(stamps[i][idx]), detail))
        trip_rows.append(
            {
                "vehicle_id": p.vehicle_id,
                "trip_id": p.trip_id,
                "vehicle_type": fleet[p.vehicle_index].vehicle_type,
                "route_type": p.route_type,
                "driver_style": p.driver_style,
                "drive_mode": p.drive_mode,
                "road_condition": p.road_condition,
                "file": file_of_trip[i][0].as_posix(),
                "format": file_of_trip[i][1],
                "has_battery_data": p.has_battery_data,
                "start_utc": p.start_utc.isoformat().replace("+00:00", "Z"),
                "duration_s": float(t[-1]),
                "target_duration_s": p.target_duration_s,
                "cut_at_duration_cap": bool(truth["true_speed_mps"][-1] > 0.0),
                "n_samples_true": n,
                "n_rows_logged": int(injections[i].row_order.size),
                "mass_kg": fleet[p.vehicle_index].curb_mass_kg,
                "true_distance_km": float(truth["true_distance_m"][-1]) / 1000.0,
                "true_energy_kwh": truth["true_energy_j"] / J_PER_KWH,
                "true_wheel_energy_kwh": truth["true_wheel_energy_j"] / J_PER_KWH,
                "true_elevation_gain_m": float(np.sum(np.clip(alt_steps, 0.0, None))),
                "true_elevation_loss_m": float(np.sum(np.clip(-alt_steps, 0.0, None))),
                "hilliness": hilliness[i],
                "mean_ambient_temp_c": float(np.mean(truth["true_ambient_temp_c"])),
                "soc_start_pct": float(truth["true_soc_pct"][0]),
                "soc_end_pct": float(truth["true_soc_pct"][-1]),
                "n_route_segments": len(routes[i].length_m),
                "defects": json.dumps(dict(injections[i].counts), sort_keys=True),
            }
        )

    truth_dir.mkdir(parents=True, exist_ok=True)
    samples.write_parquet(truth_dir / "truth_samples.parquet", compression="zstd")
    pl.DataFrame(trip_rows).write_csv(truth_dir / "truth_trips.csv")
    (truth_dir / "truth_defects.json").write_text(
        json.dumps(defects_json, indent=1, sort_keys=True)
    )
    pl.DataFrame(
        defect_rows,
        schema={
            "vehicle_id": pl.String,
            "trip_id": pl.String,
            "rule": pl.String,
            "sample_index": pl.Int32,
            "timestamp": pl.Int64,
            "detail": pl.String,
        },
        orient="row",
    ).with_columns(pl.col("timestamp").cast(pl.Datetime("us", "UTC"))).write_parquet(
        truth_dir / "truth_defect_samples.parquet"
    )
    vehicles = []
    for v in fleet:
        record = v.truth_record()
        record["blank_in_vehicle_table"] = blanked.get(v.vehicle_id, [])
        vehicles.append(record)
    (truth_dir / "truth_vehicles.json").write_text(json.dumps(vehicles, indent=1))
    terrain = {
        f"{p.vehicle_id}/{p.trip_id}": {
            "base_altitude_m": terrains[i].base_altitude_m,
            "amplitudes_m": list(terrains[i].amplitudes_m),
            "wavelengths_m": list(terrains[i].wavelengths_m),
            "phases_rad": list(terrains[i].phases_rad),
            "definition": "z(s) = base + sum A_j sin(2 pi s / L_j + phi_j), s = true_distance_m",
        }
        for i, p in enumerate(plans)
    }
    (truth_dir / "truth_terrain.json").write_text(json.dumps(terrain, indent=1))
    (truth_dir / "config.json").write_text(json.dumps(config.to_json_dict(), indent=1))

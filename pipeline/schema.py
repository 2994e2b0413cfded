"""Column names and dtypes: the one glossary of the project.

The input contract is ``../shared/spec/trip_log_format.md``. Units are in the
names (``_kmh``, ``_mps``, ``_mps2``, ``_m``, ``_w``, ``_kwh``, ``_pct``,
``_c``), and DuckDB columns follow the same spelling, because SQL users and the
dashboard never see a docstring.
"""

from __future__ import annotations

import polars as pl

# --- input contract: sample columns -------------------------------------------------

REQUIRED_SAMPLE_COLUMNS: dict[str, pl.DataType] = {
    "vehicle_id": pl.String(),
    "trip_id": pl.String(),
    "timestamp": pl.Datetime("us", "UTC"),
    "speed_kmh": pl.Float64(),
    "latitude_deg": pl.Float64(),
    "longitude_deg": pl.Float64(),
    "altitude_m": pl.Float64(),
    "battery_voltage_v": pl.Float64(),
    "battery_current_a": pl.Float64(),
    "soc_pct": pl.Float64(),
    "ambient_temp_c": pl.Float64(),
}

OPTIONAL_SAMPLE_COLUMNS: dict[str, pl.DataType] = {
    "throttle_pct": pl.Float64(),
    "brake_pct": pl.Float64(),
    "motor_speed_rpm": pl.Float64(),
    "motor_torque_nm": pl.Float64(),
    "aux_power_w": pl.Float64(),
    "road_surface": pl.String(),
    "road_condition": pl.String(),
    "drive_mode": pl.String(),
}

CONTRACT_SAMPLE_COLUMNS: dict[str, pl.DataType] = {
    **REQUIRED_SAMPLE_COLUMNS,
    **OPTIONAL_SAMPLE_COLUMNS,
}

ROAD_SURFACES = ("highway", "city_smooth", "rural_smooth", "rural_coarse", "cobblestone")
ROAD_CONDITIONS = ("dry", "wet", "snow", "ice")
DRIVE_MODES = ("eco", "comfort", "sport")
CATEGORICAL_LEVELS: dict[str, tuple[str, ...]] = {
    "road_surface": ROAD_SURFACES,
    "road_condition": ROAD_CONDITIONS,
    "drive_mode": DRIVE_MODES,
}

# --- input contract: vehicle table ---------------------------------------------------

VEHICLE_COLUMNS: dict[str, pl.DataType] = {
    "vehicle_id": pl.String(),
    "model": pl.String(),
    "curb_mass_kg": pl.Float64(),
    "frontal_area_m2": pl.Float64(),
    "drag_coefficient": pl.Float64(),
    "rolling_resistance_coefficient": pl.Float64(),
    "wheel_radius_m": pl.Float64(),
    "gear_ratio": pl.Float64(),
    "battery_capacity_kwh": pl.Float64(),
    "battery_nominal_voltage_v": pl.Float64(),
    "drivetrain_efficiency": pl.Float64(),
    "regen_efficiency": pl.Float64(),
    "auxiliary_power_w": pl.Float64(),
}

# --- derived per-sample columns (added by clean/ and derive/) -----------------------

DERIVED_SAMPLE_COLUMNS: dict[str, pl.DataType] = {
    "sample_index": pl.Int32(),  # position in the cleaned trip, 0-based
    "segment_id": pl.Int16(),  # increments after every timestamp gap
    "elapsed_s": pl.Float64(),  # seconds since trip start
    "dt_s": pl.Float64(),  # integration step to the next sample, 0 across gaps
    "speed_raw_kmh": pl.Float64(),  # logged speed after plausibility repair, before filtering
    "speed_mps": pl.Float64(),  # zero-phase low-passed speed, on GPS distance where the log's reads off (speed_scale_corrected)
    "accel_mps2": pl.Float64(),  # d(speed_mps)/dt
    "distance_m": pl.Float64(),  # cumulative travelled distance
    "heading_deg": pl.Float64(),  # course over ground, 0 = north, clockwise
    "altitude_smooth_m": pl.Float64(),  # altitude smoothed over distance
    "grade_pct": pl.Float64(),  # 100 * d(altitude)/d(distance)
    "battery_power_w": pl.Float64(),  # voltage * current, + discharge
    "flag_speed_repaired": pl.Boolean(),
    "flag_pedal_conflict": pl.Boolean(),
    "flag_gps_filled": pl.Boolean(),
    "flag_altitude_repaired": pl.Boolean(),
    "flag_battery_repaired": pl.Boolean(),
}

SAMPLE_COLUMNS: dict[str, pl.DataType] = {
    **CONTRACT_SAMPLE_COLUMNS,
    **DERIVED_SAMPLE_COLUMNS,
}

TRIP_KEY = ("vehicle_id", "trip_id")


def trip_key(vehicle_id: str, trip_id: str) -> str:
    """Trip key as written in reports: ``vehicle_id/trip_id`` (diagnosis_report.md)."""
    return f"{vehicle_id}/{trip_id}"


def unique_trip_keys(trips: pl.DataFrame) -> list[str]:
    """``trip_key`` of every row of a trips frame; ValueError when two trips share one.

    Ids may hold a ``/``, so vehicle "EV/02" trip "T1" and vehicle "EV" trip "02/T1"
    are both ``EV/02/T1``: the models key trips by it, and would merge the two.
    """
    keys = (trips["vehicle_id"] + "/" + trips["trip_id"]).to_list()
    if len(set(keys)) < len(keys):
        seen: dict[str, tuple[str, str]] = {}
        for key, v, t in zip(keys, trips["vehicle_id"].to_list(), trips["trip_id"].to_list(), strict=True):
            if key in seen:
                raise ValueError(
                    f"trip_key_ambiguous: vehicle {seen[key][0]!r} trip {seen[key][1]!r} and vehicle {v!r} trip {t!r} "
                    f"both read as {key!r} in reports; rename one of the ids and ingest again"
                )
            seen[key] = (v, t)
    return keys

# Per-sample modelled power of a fit (Parquet beside the database, view sample_predictions).
PREDICTION_COLUMNS = {
    "vehicle_id": pl.String(),
    "trip_id": pl.String(),
    "sample_index": pl.Int32(),
    "power_baseline_w": pl.Float64(),
    "power_physics_residual_w": pl.Float64(),
    "voltage_model_v": pl.Float64(),
    "fit_id": pl.Int64(),
}

# Per-sample power of the baseline plus a diagnosis's findings (view sample_diagnosed).
DIAGNOSED_COLUMNS = {
    "vehicle_id": pl.String(),
    "trip_id": pl.String(),
    "sample_index": pl.Int32(),
    "power_diagnosed_w": pl.Float64(),  # baseline + accepted findings [W], + = out of the pack
    "fit_id": pl.Int64(),  # the fit whose baseline parameters the diagnosis started from
    "diagnosed_at": pl.Datetime("us", "UTC"),  # = diagnosis_runs.diagnosed_at of the run that wrote it
}

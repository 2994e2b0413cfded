"""Peugeot e-208 GT (2022) Car Scanner OBD-II logs (GitHub jveverka/ev-statistics) -> contract.

Grain: one file = one drive. The source is sparse, one polled PID per row (each signal
about every 1.2 s, staggered); the adapter puts every signal onto a common 1 s grid by
sample-and-hold (last value at or before each grid instant, see :func:`to_grid`).
No licence is stated for this data: internal validation only, never redistributed.
Quirks (``../shared/real_data/peugeot_e208_carscanner/SOURCE.md``) and how each is
handled are in ``docs/real_data.md``.
"""

from __future__ import annotations

import re
from datetime import datetime, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo

import polars as pl

from pipeline.ingest.adapters._common import (
    US_PER_S,
    AdapterError,
    check_complete_last_line,
    files_named,
    require_columns,
    to_contract,
    to_float,
    vehicle_table,
    wrap_read_errors,
)

SOURCE_NAME = "peugeot-e208-carscanner"
DESCRIPTION = (
    "Peugeot e-208 GT 2022, private Car Scanner OBD-II logs (jveverka/ev-statistics, "
    "no licence: internal use only), sparse ~1 Hz PIDs put on a 1 s grid."
)
VEHICLE_ID = "peugeot_e208"
LOCAL_TIME_ZONE = ZoneInfo("Europe/Bratislava")  # drives in Slovakia (SOURCE.md); CET/CEST

# Source column -> contract column. The trailing comma of every line makes an empty
# extra column; it and the PIDs not in the contract (capacity, min/max cell voltage,
# battery temperature, HV power, 12 V voltage, SoH) are dropped.
RENAME: dict[str, str] = {
    "Vehicle speed (km/h)": "speed_kmh",
    "Battery DC Voltage (V)": "battery_voltage_v",
    "Battery DC Current (A)": "battery_current_a",  # + = discharge already, as the contract
    "State of charge (%)": "soc_pct",
    "Ambient temperature (℃)": "ambient_temp_c",  # whole degC
}
TIME_COLUMN = "time"  # time of day HH:MM:SS.fff, local; the date is in the file name
REQUIRED_SOURCE_COLUMNS = [TIME_COLUMN, *RENAME]

GRID_PERIOD_S = 1
"""Common grid step [s]: each PID is polled about every 1.2 s (SOURCE.md)."""

MAX_HOLD_S = 5.0
"""A held value older than this [s] at a grid instant becomes null (logger stall, not data)."""

FILE_NAME_PATTERN = re.compile(r"^(\d{4}-\d{2}-\d{2})_(\d{2})-(\d{2})-(\d{2})")
US_PER_DAY = 86_400 * US_PER_S
HALF_DAY_US = US_PER_DAY // 2


def discover(directory: Path) -> list[Path]:
    """Car Scanner logs ``YYYY-MM-DD_HH-MM-SS*.csv`` under ``directory`` (recursive), sorted."""
    return [p for p in files_named(directory, "*.csv") if FILE_NAME_PATTERN.match(p.name)]


def file_start_local(path: Path) -> datetime:
    """Logging start from the file name ``2024-02-26_18-40-37...`` (local time)."""
    match = FILE_NAME_PATTERN.match(path.name)
    if match is None:
        raise AdapterError(path, "file name does not start with YYYY-MM-DD_HH-MM-SS")
    date, hh, mm, ss = match.groups()
    return datetime.strptime(f"{date} {hh}:{mm}:{ss}", "%Y-%m-%d %H:%M:%S").replace(
        tzinfo=LOCAL_TIME_ZONE
    )


def local_timestamps(time_of_day_us: pl.Expr, start: datetime) -> pl.Expr:
    """Time of day [us since midnight] + file-name date -> local datetime, across midnight.

    A step back of more than 12 h between rows is a midnight rollover (+1 day from there
    on); a first row more than 12 h before the file-name start is on the next day.
    """
    start_tod_us = (
        start.hour * 3600 + start.minute * 60 + start.second
    ) * US_PER_S + start.microsecond
    first_day = (pl.lit(start_tod_us) - time_of_day_us.first() > HALF_DAY_US).cast(pl.Int64)
    rollovers = (time_of_day_us.diff() < -HALF_DAY_US).fill_null(False).cast(pl.Int64).cum_sum()
    day_offset_us = (first_day + rollovers) * US_PER_DAY + time_of_day_us
    midnight = datetime(start.year, start.month, start.day)  # naive local midnight
    return pl.lit(midnight, dtype=pl.Datetime("us")) + pl.duration(microseconds=day_offset_us)


def to_grid(samples: pl.DataFrame, signals: list[str]) -> pl.DataFrame:
    """Sparse rows (``timestamp`` + signals, mostly null) -> one row per whole second.

    Method (time-weighted sample-and-hold): each signal is held from the row where it
    was logged until its next value (forward fill), which makes it a step function of
    time. The row for second ``[t, t + 1 s)`` gets, per signal, the time-weighted mean of
    that step function over the second, labelled ``t``. So the integral of every signal
    over the trip equals the integral of its held steps (the energy and distance of the
    source are kept), whereas picking the held value at each whole second would drop or
    double single polls (polling is every ~1.2 s). A value held longer than
    :data:`MAX_HOLD_S` counts as missing; a second with no valid value of a signal is null
    there (before its first poll, logger stalls).
    """
    held = samples.sort("timestamp").with_columns(
        *(pl.col(s).forward_fill() for s in signals),
        *(
            pl.when(pl.col(s).is_not_null())
            .then(pl.col("timestamp"))
            .forward_fill()
            .alias(f"{s}__seen")
            for s in signals
        ),
    )
    first, last = held["timestamp"][0], held["timestamp"][-1]
    whole_seconds = pl.datetime_range(
        first.replace(microsecond=0),
        last,
        f"{GRID_PERIOD_S}s",
        eager=True,
        time_zone="UTC",
        time_unit="us",
    )
    # step-function breakpoints: every logged row and every whole second
    breaks = (
        pl.concat([held.select("timestamp"), whole_seconds.to_frame("timestamp")])
        .unique()
        .sort("timestamp")
    )
    max_hold = timedelta(seconds=MAX_HOLD_S)
    steps = breaks.join_asof(held, on="timestamp", strategy="backward").with_columns(
        (pl.col("timestamp").shift(-1) - pl.col("timestamp"))
        .dt.total_microseconds()
        .fill_null(0)
        .alias("step_us"),
        pl.col("timestamp").dt.truncate(f"{GRID_PERIOD_S}s").alias("second"),
        *(
            pl.when(pl.col("timestamp") - pl.col(f"{s}__seen") <= max_hold).then(pl.col(s)).alias(s)
            for s in signals
        ),
    )
    weighted_mean = [
        (
            (pl.col(s) * pl.col("step_us")).sum()
            / pl.col("step_us").filter(pl.col(s).is_not_null()).sum()
        ).alias(s)
        for s in signals
    ]
    grid = steps.group_by("second", maintain_order=True).agg(weighted_mean)
    covered = steps.group_by("second", maintain_order=True).agg(pl.col("step_us").sum())
    return (
        grid.join(covered, on="second")
        .filter(pl.col("step_us") > 0)  # the last, zero-length instant
        .select(pl.col("second").alias("timestamp"), *signals)
        .with_columns(
            pl.when(pl.col(s).is_nan()).then(None).otherwise(pl.col(s)).alias(s) for s in signals
        )
        .sort("timestamp")
    )


@wrap_read_errors
def read_file(path: Path) -> pl.DataFrame:
    """One Car Scanner drive -> contract sample frame on a 1 s grid.

    Time: file-name date + ``time`` of day, Europe/Bratislava -> UTC. Current: kept as
    logged (positive = discharge). No GPS, altitude or pedals: those columns are null.
    """
    path = Path(path)
    start = file_start_local(path)
    check_complete_last_line(path, ",")
    source = pl.read_csv(path, infer_schema=False)
    source = source.rename({c: c.strip().lstrip("\ufeff") for c in source.columns})
    require_columns(path, source.columns, REQUIRED_SOURCE_COLUMNS)
    if source.is_empty():
        raise AdapterError(path, "no data rows")
    source = to_float(source.select(REQUIRED_SOURCE_COLUMNS), path, list(RENAME))
    source = source.with_columns(
        # polars Time casts to nanoseconds since midnight
        (
            pl.col(TIME_COLUMN)
            .str.strip_chars()
            .str.to_time("%H:%M:%S%.f", strict=False)
            .cast(pl.Int64)
            // 1000
        ).alias("time_of_day_us")
    )
    n_bad_time = source["time_of_day_us"].null_count()
    if n_bad_time:
        raise AdapterError(path, f"{n_bad_time} rows with unparsable time of day")
    samples = (
        source.with_columns(
            local_timestamps(pl.col("time_of_day_us"), start)
            .dt.replace_time_zone(str(LOCAL_TIME_ZONE), ambiguous="earliest", non_existent="null")
            .dt.convert_time_zone("UTC")
            .alias("timestamp")
        )
        .drop(TIME_COLUMN, "time_of_day_us")
        .rename(RENAME)
    )
    if samples["timestamp"].null_count():
        raise AdapterError(path, "time of day falls into a daylight-saving gap")
    signals = list(RENAME.values())
    if samples.select(pl.all_horizontal(pl.col(s).is_null() for s in signals)).to_series().all():
        raise AdapterError(path, "no signal values")
    gridded = to_grid(samples, signals)
    frame = gridded.with_columns(
        pl.lit(VEHICLE_ID).alias("vehicle_id"),
        pl.lit(path.stem).alias("trip_id"),
    )
    return to_contract(frame)


def read_vehicles(directory: Path) -> pl.DataFrame:
    """Vehicle table for ``peugeot_e208``; every filled value's source is in its comment."""
    del directory
    return vehicle_table(
        [
            {
                "vehicle_id": VEHICLE_ID,
                "model": "Peugeot e-208 GT 2022 (100 kW FWD)",
                # 1455 kg: Autocar e-208 review ("all-in weight of 1455kg"), kerb without driver
                # assumed; Peugeot's EU kerb figure with driver is higher
                "curb_mass_kg": 1455.0,
                # 45 kWh usable (of 50 kWh gross): SOURCE.md, from the ev-statistics README
                "battery_capacity_kwh": 45.0,
            }
        ]
    )

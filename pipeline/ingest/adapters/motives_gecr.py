"""MOTIVES Lab (Jilin Univ.) GECR data set -> input contract.

Grain: one file = one trip at 20 Hz (sample-and-hold upsampling of slower channels).
``real_world/NNN.csv``: road trips around Changchun with GPS, elevation, ambient
temperature and pack V/I. ``lab_dyno/<NN>_<cycle>_<k>.csv``: chassis-dyno standard
cycles with pack V/I only. Quirks (``../shared/real_data/motives_lab_gecr/SOURCE.md``)
and how each is handled are in ``docs/real_data.md``.
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo

import polars as pl

from pipeline.ingest.adapters._common import (
    AdapterError,
    check_complete_last_line,
    files_named,
    require_columns,
    seconds_to_duration,
    to_contract,
    to_float,
    vehicle_table,
    wrap_read_errors,
)

SOURCE_NAME = "motives-gecr"
DESCRIPTION = (
    "MOTIVES Lab GECR (Yuan et al., Patterns 2024): one BEV, real-world trips with GPS, "
    "elevation and V/I, and chassis-dyno standard cycles, 20 Hz."
)
VEHICLE_ID = "motives_bev"
DYNO_VEHICLE_ID = "motives_bev_dyno"
"""The same car on the chassis dynamometer gets its own vehicle id: the dyno applies a
road load set on the test bench (no wind, no real tyres on a road, no cabin climate),
so one set of road-load parameters cannot describe both."""
LOCAL_TIME_ZONE = ZoneInfo("Asia/Shanghai")  # Changchun, China Standard Time (UTC+8, no DST)

UNDATED_START_LOCAL = datetime(2023, 4, 18, 0, 0, 0, tzinfo=LOCAL_TIME_ZONE)
"""Start given to a trip whose ``Time`` has no date (026: bare ``mm:ss.s``).

Not a measured time: midnight of the first day of the real-world campaign
(2023-04-18 .. 2023-05-11, SOURCE.md), so the trip sits inside the campaign.
"""

# Source column -> contract column. Only channel 1 of the pack is used: channel 2 is
# 0 on the road and a ~-1 A secondary branch on the dyno (SOURCE.md).
RENAME: dict[str, str] = {
    "DAActualSpeed": "speed_kmh",
    "REESSVoltage": "battery_voltage_v",
    "REESSCurrent": "battery_current_a",  # sign flipped: source negative = discharge
    "lat": "latitude_deg",
    "long": "longitude_deg",
    "elevation": "altitude_m",  # integer metres in the source
    "tempAmb": "ambient_temp_c",
}
TIME_COLUMN = "PhaseTime"  # elapsed [s], exact 0.05 s steps: the time base
WALL_CLOCK_COLUMN = "Time"  # unreliable: used only for the date and start time of day
REQUIRED_SOURCE_COLUMNS = [
    WALL_CLOCK_COLUMN,
    TIME_COLUMN,
    "DAActualSpeed",
    "REESSVoltage",
    "REESSCurrent",
]
REAL_WORLD_SOURCE_COLUMNS = ["lat", "long", "elevation", "tempAmb"]
WALL_CLOCK_FORMATS = ("%Y-%m-%d %H:%M:%S.%f", "%Y-%m-%d %H:%M:%S")  # ISO as written by pandas


def discover(directory: Path) -> list[Path]:
    """CSV files under ``directory`` (recursive) in ``real_world/`` or ``lab_dyno/``, sorted."""
    return [p for p in files_named(directory, "*.csv") if p.parent.name in ("real_world", "lab_dyno")]


def is_lab_dyno(path: Path, columns: list[str]) -> bool:
    """Lab (dyno) file or road file: by folder, else by the absence of the GPS columns."""
    if path.parent.name == "lab_dyno":
        return True
    if path.parent.name == "real_world":
        return False
    return "lat" not in columns


def trip_id_for(path: Path, lab: bool) -> str:
    """``rw_011`` for real_world/011.csv, ``dyno_01_UDDS_01`` for lab_dyno/01_UDDS_01.csv."""
    return f"dyno_{path.stem}" if lab else f"rw_{path.stem}"


def trip_start_utc(first_wall_clock: str | None, first_phase_time_s: float) -> datetime:
    """UTC time of PhaseTime = 0 from the first row's wall clock (local, Asia/Shanghai).

    Only the first ``Time`` is trusted (later ones stall and jump, SOURCE.md). When it
    has no date (``57:55.8``), the trip gets :data:`UNDATED_START_LOCAL`.
    """
    local = None
    text = (first_wall_clock or "").strip()
    for fmt in WALL_CLOCK_FORMATS:
        try:
            local = datetime.strptime(text, fmt).replace(tzinfo=LOCAL_TIME_ZONE)
            break
        except ValueError:
            continue
    if local is None:
        return UNDATED_START_LOCAL.astimezone(UTC)
    return local.astimezone(UTC) - timedelta(microseconds=round(first_phase_time_s * 1e6))


@wrap_read_errors
def read_file(path: Path) -> pl.DataFrame:
    """One MOTIVES trip file -> contract sample frame (one trip, 20 Hz kept as logged).

    ``timestamp = start + PhaseTime`` (start from the first wall-clock ``Time``),
    ``battery_current_a = -REESSCurrent``. Lab files: GPS, altitude, temperature, SoC
    null. No SoC channel in either kind: ``soc_pct`` is null. Duplicate ``PhaseTime``
    rows (lab files) are kept: timestamps are non-decreasing; cleaning de-duplicates.
    """
    path = Path(path)
    check_complete_last_line(path, ",")
    source = pl.read_csv(path, infer_schema=False)
    require_columns(path, source.columns, REQUIRED_SOURCE_COLUMNS)
    lab = is_lab_dyno(path, source.columns)
    if not lab:
        require_columns(path, source.columns, REAL_WORLD_SOURCE_COLUMNS)
    if source.is_empty():
        raise AdapterError(path, "no data rows")
    numeric = [c for c in RENAME if c in source.columns] + [TIME_COLUMN]
    source = to_float(source, path, numeric)
    if source[TIME_COLUMN].null_count():
        raise AdapterError(path, f"{source[TIME_COLUMN].null_count()} rows without {TIME_COLUMN}")
    if (source[TIME_COLUMN].diff().drop_nulls() < 0).any():
        raise AdapterError(path, f"{TIME_COLUMN} goes backwards")
    start = trip_start_utc(source[WALL_CLOCK_COLUMN][0], source[TIME_COLUMN][0])

    frame = source.rename({k: v for k, v in RENAME.items() if k in source.columns}).with_columns(
        pl.lit(DYNO_VEHICLE_ID if lab else VEHICLE_ID).alias("vehicle_id"),
        pl.lit(trip_id_for(path, lab)).alias("trip_id"),
        (
            pl.lit(start, dtype=pl.Datetime("us", "UTC")) + seconds_to_duration(pl.col(TIME_COLUMN))
        ).alias("timestamp"),
        (-pl.col("battery_current_a")).alias("battery_current_a"),
    )
    return to_contract(frame)


def read_vehicles(directory: Path) -> pl.DataFrame:
    """Vehicle table for ``motives_bev``: the repo does not name the car, so all null.

    The pipeline identifies its parameters from the data.
    """
    del directory
    return vehicle_table(
        [
            {"vehicle_id": VEHICLE_ID, "model": "unnamed BEV (MOTIVES Lab GECR data set)"},
            {"vehicle_id": DYNO_VEHICLE_ID, "model": "the same BEV on the chassis dynamometer"},
        ]
    )

"""Standard drive cycles (speed vs time, 1 Hz) from NREL FASTSim -> input contract.

Grain: one file = one cycle = one speed-only trip of the single vehicle ``drive_cycle``.
No battery, GPS, altitude or temperature channel: those columns are null, so the
pipeline predicts the energy of these trips and never fits on them. Quirks
(``../shared/real_data/drive_cycles_fastsim/SOURCE.md``) are handled as listed in
``docs/real_data.md``.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import polars as pl

from pipeline.constants import KMH_PER_MPS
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

SOURCE_NAME = "drive-cycles-fastsim"
DESCRIPTION = (
    "Regulatory drive cycles (UDDS, HWFET, US06, WLTC 3b, NEDC and parts) as 1 Hz "
    "speed traces from NREL FASTSim (Apache-2.0): speed-only trips."
)
VEHICLE_ID = "drive_cycle"

CYCLE_START_UTC = datetime(2000, 1, 1, 0, 0, 0, tzinfo=UTC)
"""Nominal start of every cycle: a schedule has no date. Not a measured time."""

# Source column -> contract column. cycGrade (0 in every copied file) and cycRoadType
# (unused, 0) have no contract column and are dropped.
RENAME: dict[str, str] = {
    "cycMps": "speed_kmh",  # m/s -> km/h: * 3.6
}
TIME_COLUMN = "cycSecs"  # [s] from 0, 1 s steps
REQUIRED_SOURCE_COLUMNS = [TIME_COLUMN, "cycMps"]


def discover(directory: Path) -> list[Path]:
    """Cycle CSVs under ``directory`` (recursive), sorted."""
    return files_named(directory, "*.csv")


@wrap_read_errors
def read_file(path: Path) -> pl.DataFrame:
    """One FASTSim cycle file -> contract sample frame (1 Hz, speed only).

    ``timestamp = 2000-01-01T00:00Z + cycSecs``; ``speed_kmh = 3.6 * cycMps``.
    ``trip_id`` is the file stem (``udds``, ``wltc_3b``, ...).
    """
    path = Path(path)
    check_complete_last_line(path, ",")
    source = pl.read_csv(path, infer_schema=False)
    # wltc_3b.csv starts with a UTF-8 BOM; polars drops it, the strip is belt and braces
    source = source.rename({c: c.strip().lstrip("\ufeff") for c in source.columns})
    require_columns(path, source.columns, REQUIRED_SOURCE_COLUMNS)
    if source.is_empty():
        raise AdapterError(path, "no data rows")
    source = to_float(source.select(REQUIRED_SOURCE_COLUMNS), path, REQUIRED_SOURCE_COLUMNS)
    if source.null_count().sum_horizontal().item():
        raise AdapterError(path, "empty cells in cycSecs or cycMps")
    frame = source.with_columns(
        pl.lit(VEHICLE_ID).alias("vehicle_id"),
        pl.lit(path.stem).alias("trip_id"),
        (
            pl.lit(CYCLE_START_UTC, dtype=pl.Datetime("us", "UTC"))
            + seconds_to_duration(pl.col(TIME_COLUMN))
        ).alias("timestamp"),
        (pl.col("cycMps") * KMH_PER_MPS).alias("speed_kmh"),
    )
    return to_contract(frame)


def read_vehicles(directory: Path) -> pl.DataFrame:
    """Vehicle table for ``drive_cycle``: a schedule, not a car, so every parameter is null."""
    del directory
    return vehicle_table([{"vehicle_id": VEHICLE_ID, "model": "standard drive cycle (no vehicle)"}])

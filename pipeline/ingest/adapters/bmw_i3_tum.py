"""BMW i3 (60 Ah) TUM "Battery and Heating Data in Real Driving Cycles" -> input contract.

Grain: one file ``TripXNN.csv`` = one trip at 10 Hz; per-trip metadata (start date and
time) in ``Overview.csv`` beside it. Source quirks (``../shared/real_data/bmw_i3_tum/
SOURCE.md``) and how each is handled are in ``docs/real_data.md``.
"""

from __future__ import annotations

import logging
from datetime import UTC, datetime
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

logger = logging.getLogger(__name__)

SOURCE_NAME = "bmw-i3-tum"
DESCRIPTION = (
    "BMW i3 60 Ah, TU Munich 'Battery and Heating Data in Real Driving Cycles' "
    "(IEEE DataPort doi:10.21227/6jr9-5235): whole trips at 10 Hz, semicolon, latin-1."
)
VEHICLE_ID = "bmw_i3"
OVERVIEW_FILE = "Overview.csv"
LOCAL_TIME_ZONE = ZoneInfo("Europe/Berlin")  # Munich; Overview `Date` is local wall-clock time

# Source column (stripped of whitespace) -> contract column. Conversions beyond the rename
# are in read_file and documented in docs/real_data.md.
RENAME: dict[str, str] = {
    "Velocity [km/h]": "speed_kmh",
    "Elevation [m]": "altitude_m",
    "Battery Voltage [V]": "battery_voltage_v",
    "Battery Current [A]": "battery_current_a",  # sign flipped: source negative = discharge
    "SoC [%]": "soc_pct",  # BMS SoC; `displayed SoC [%]` is on another scale
    "Ambient Temperature [°C]": "ambient_temp_c",
    "Throttle [%]": "throttle_pct",
    "Motor Torque [Nm]": "motor_torque_nm",
}
TIME_COLUMN = "Time [s]"
HEATING_CAN_COLUMN = "Heating Power CAN [kW]"
AIRCON_COLUMN = "AirCon Power [kW]"
REQUIRED_SOURCE_COLUMNS = [
    TIME_COLUMN,
    "Velocity [km/h]",
    "Battery Voltage [V]",
    "Battery Current [A]",
]
OPTIONAL_SOURCE_COLUMNS = [c for c in RENAME if c not in REQUIRED_SOURCE_COLUMNS] + [
    HEATING_CAN_COLUMN,
    AIRCON_COLUMN,
]

W_PER_KW = 1000.0

HEATING_CAN_BURST_MAX_S = 30.0
"""Non-zero runs of `Heating Power CAN [kW]` no longer than this are CAN glitches, set to 0.

Why: the summer trips (TripA*) show 1-10 s bursts reading exactly 5.52 kW while the heater
is off; `Heating Power LIN [W]` and heater V*I read 0 in those rows and, at standstill, the
battery power does not move (TripA07: 260 W inside the bursts vs 285 W beside them). Real
heating (TripB*) runs for >= 86 s without a break. Checked on all 7 files, see
docs/real_data.md.
"""


def discover(directory: Path) -> list[Path]:
    """Trip files ``Trip*.csv`` under ``directory`` (recursive), sorted; skips Overview.csv."""
    return files_named(directory, "Trip*.csv")


def _read_overview(path: Path) -> pl.DataFrame:
    """Overview.csv -> (trip_id, start_utc). Raises AdapterError when absent or unparsable."""
    if not path.is_file():
        raise AdapterError(path, "Overview.csv with the trip start dates is missing")
    overview = pl.read_csv(path, columns=["Trip", "Date"], infer_schema=False)
    return overview.select(
        pl.col("Trip").str.strip_chars().alias("trip_id"),
        pl.col("Date").str.strip_chars().alias("date_local"),
    )


def trip_start_utc(trip_file: Path) -> datetime:
    """Start of a trip in UTC from ``Overview.csv`` in the trip file's folder.

    Overview ``Date`` reads ``2019-07-01_12-59-48``: local time in Munich
    (Europe/Berlin; CEST = UTC+2 in summer, CET = UTC+1 in winter).
    """
    overview_path = trip_file.parent / OVERVIEW_FILE
    overview = _read_overview(overview_path)
    row = overview.filter(pl.col("trip_id") == trip_file.stem)
    if row.is_empty():
        raise AdapterError(trip_file, f"trip {trip_file.stem} not listed in {overview_path}")
    text = row["date_local"][0]
    try:
        local = datetime.strptime(text, "%Y-%m-%d_%H-%M-%S").replace(tzinfo=LOCAL_TIME_ZONE)
    except (TypeError, ValueError) as exc:
        raise AdapterError(overview_path, f"unparsable Date {text!r} for {trip_file.stem}") from exc
    return local.astimezone(UTC)


def _read_source(path: Path) -> pl.DataFrame:
    """The file as strings, column names stripped, the first of duplicated names kept."""
    raw = pl.read_csv(path, separator=";", encoding="latin1", infer_schema=False)
    keep: dict[str, str] = {}  # stripped name -> original name, first occurrence wins
    for original in raw.columns:
        keep.setdefault(original.strip(), original)
    wanted = [name for name in REQUIRED_SOURCE_COLUMNS + OPTIONAL_SOURCE_COLUMNS if name in keep]
    return raw.select(pl.col(keep[name]).alias(name) for name in wanted)


def remove_heating_can_bursts(heating_kw: pl.Expr, sample_period_s: float) -> pl.Expr:
    """Set short non-zero runs of the CAN heating power to 0 (see HEATING_CAN_BURST_MAX_S)."""
    on = heating_kw.fill_null(0.0) != 0.0
    run_id = on.rle_id()
    run_len_s = pl.len().over(run_id) * sample_period_s
    return pl.when(on & (run_len_s <= HEATING_CAN_BURST_MAX_S)).then(0.0).otherwise(heating_kw)


@wrap_read_errors
def read_file(path: Path) -> pl.DataFrame:
    """One BMW i3 trip file -> contract sample frame (one trip, 10 Hz).

    Conversions: ``battery_current_a = -Battery Current [A]`` (source negative =
    discharge); ``aux_power_w = 1000 * (Heating Power CAN [kW] + AirCon Power [kW])``
    after removing CAN heating glitch bursts; ``timestamp = Overview start (Europe/Berlin
    -> UTC) + Time [s]``. No GPS or brake channel: those columns are null.
    """
    path = Path(path)
    check_complete_last_line(path, ";")
    source = _read_source(path)
    require_columns(path, source.columns, REQUIRED_SOURCE_COLUMNS)
    if source.is_empty():
        raise AdapterError(path, "no data rows")
    source = to_float(path=path, frame=source, columns=source.columns)
    if source[TIME_COLUMN].null_count():
        raise AdapterError(path, f"{source[TIME_COLUMN].null_count()} rows without {TIME_COLUMN}")
    start = trip_start_utc(path)

    sample_period_s = float(source[TIME_COLUMN].diff().median() or 0.1)
    aux_parts = []
    if HEATING_CAN_COLUMN in source.columns:
        n_glitch = source.select(
            (
                remove_heating_can_bursts(pl.col(HEATING_CAN_COLUMN), sample_period_s)
                != pl.col(HEATING_CAN_COLUMN)
            ).sum()
        ).item()
        if n_glitch:
            logger.info("%s: %d heating CAN glitch samples set to 0 kW", path.name, n_glitch)
        aux_parts.append(remove_heating_can_bursts(pl.col(HEATING_CAN_COLUMN), sample_period_s))
    if AIRCON_COLUMN in source.columns:
        aux_parts.append(pl.col(AIRCON_COLUMN))
    aux_w = (pl.sum_horizontal(aux_parts) * W_PER_KW) if aux_parts else pl.lit(None)
    # sum_horizontal ignores nulls; a row where every part is null must stay null
    if aux_parts:
        aux_w = (
            pl.when(pl.all_horizontal(p.is_null() for p in aux_parts)).then(None).otherwise(aux_w)
        )

    frame = source.rename({k: v for k, v in RENAME.items() if k in source.columns}).with_columns(
        pl.lit(VEHICLE_ID).alias("vehicle_id"),
        pl.lit(path.stem).alias("trip_id"),
        (
            pl.lit(start, dtype=pl.Datetime("us", "UTC")) + seconds_to_duration(pl.col(TIME_COLUMN))
        ).alias("timestamp"),
        (-pl.col("battery_current_a")).alias("battery_current_a"),
        aux_w.alias("aux_power_w"),
    )
    return to_contract(frame)


def read_vehicles(directory: Path) -> pl.DataFrame:
    """Vehicle table for ``bmw_i3``; every filled value's source is in its comment.

    Left null (identified from data): frontal area, rolling resistance, gear ratio,
    efficiencies, auxiliary power.
    """
    del directory  # one vehicle; nothing to read
    return vehicle_table(
        [
            {
                "vehicle_id": VEHICLE_ID,
                "model": "BMW i3 (60 Ah, 2013-2016), TUM FTM test vehicle",
                # 1195 kg DIN unladen (BMW launch figures 2013, e.g. autoconception.com
                # "curb weight of 1,195 kilogrammes"; 1270 kg EU incl. 75 kg driver)
                "curb_mass_kg": 1195.0,
                # Cd 0.29 (spec sheet searchplux.info "BMW i3 60 Ah specifications")
                "drag_coefficient": 0.29,
                # unloaded radius of the 155/70 R19 standard tyre (BMW launch spec):
                # 19 in * 25.4 mm / 2 + 0.70 * 155 mm = 241.3 + 108.5 = 349.8 mm
                "wheel_radius_m": 0.350,
                # 18.8 kWh usable of 21.8 kWh gross, pack 360 V nominal (searchplux.info)
                "battery_capacity_kwh": 18.8,
                "battery_nominal_voltage_v": 360.0,
            }
        ]
    )

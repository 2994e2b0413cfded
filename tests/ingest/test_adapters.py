"""Reference tests of the source adapters against the real public data sets.

The figures checked come from each data set's SOURCE.md (or the data owner's README
it quotes) and, where SOURCE.md gives none, from an independent re-derivation with the
standard-library ``csv`` module straight from the raw file (no polars, no adapter code).
Tolerances are explained beside each check. Data location: ``$EVPIPE_REAL_DATA`` or
``<repo>/../shared/real_data``; the data is never copied into the repository.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
from datetime import UTC, datetime, timedelta
from pathlib import Path

import polars as pl
import pytest

from pipeline.ingest.adapters import ADAPTERS, AdapterError, get_adapter
from pipeline.ingest.adapters import bmw_i3_tum as bmw
from pipeline.ingest.adapters import drive_cycles_fastsim as cycles
from pipeline.ingest.adapters import motives_gecr as motives
from pipeline.ingest.adapters import peugeot_e208_carscanner as peugeot
from pipeline.schema import CONTRACT_SAMPLE_COLUMNS, VEHICLE_COLUMNS

REPO_ROOT = Path(__file__).resolve().parents[2]
REAL_DATA = Path(os.environ.get("EVPIPE_REAL_DATA", REPO_ROOT.parent / "shared" / "real_data"))

pytestmark = [
    pytest.mark.real_data,
    pytest.mark.skipif(
        not REAL_DATA.is_dir(),
        reason=f"real data not found at {REAL_DATA} (set EVPIPE_REAL_DATA to its folder)",
    ),
]

FOLDERS = {
    "bmw-i3-tum": "bmw_i3_tum",
    "motives-gecr": "motives_lab_gecr",
    "peugeot-e208-carscanner": "peugeot_e208_carscanner",
    "drive-cycles-fastsim": "drive_cycles_fastsim",
}
EXPECTED_FILE_COUNTS = {
    "bmw-i3-tum": 7,
    "motives-gecr": 8,
    "peugeot-e208-carscanner": 5,
    "drive-cycles-fastsim": 7,
}
J_PER_KWH = 3.6e6


def folder(name: str) -> Path:
    return REAL_DATA / FOLDERS[name]


_CACHE: dict[Path, pl.DataFrame] = {}


def load(adapter_name: str, path: Path) -> pl.DataFrame:
    """Read once per test session: the files are read-only, the frames are not mutated."""
    if path not in _CACHE:
        _CACHE[path] = get_adapter(adapter_name).read_file(path)
    return _CACHE[path]


def all_files() -> list[tuple[str, Path]]:
    if not REAL_DATA.is_dir():
        return []
    return [(name, p) for name, a in ADAPTERS.items() for p in a.discover(folder(name))]


def step_s(frame: pl.DataFrame) -> pl.Series:
    """Forward step to the next sample [s]; 0 for the last sample."""
    return frame["timestamp"].diff().shift(-1).dt.total_microseconds().fill_null(0) / 1e6


def battery_energy_kwh(frame: pl.DataFrame) -> float:
    """Net battery energy out [kWh] = sum(V * I * dt), contract sign (+ = discharge)."""
    power_w = frame["battery_voltage_v"] * frame["battery_current_a"]
    return float((power_w * step_s(frame)).sum()) / J_PER_KWH


def distance_km(frame: pl.DataFrame) -> float:
    return float((frame["speed_kmh"] * step_s(frame)).sum()) / 3600.0


def raw_rows(path: Path, delimiter: str, encoding: str) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="", encoding=encoding) as handle:
        reader = csv.reader(handle, delimiter=delimiter)
        header = [h.strip() for h in next(reader)]
        return header, list(reader)


# --- registry -------------------------------------------------------------------------


def test_registry_names_and_module_api():
    assert set(ADAPTERS) == set(FOLDERS)
    for name, adapter in ADAPTERS.items():
        assert adapter.SOURCE_NAME == name
        assert adapter.DESCRIPTION
        assert set(adapter.RENAME.values()) <= set(CONTRACT_SAMPLE_COLUMNS)
        for func in ("discover", "read_file", "read_vehicles"):
            assert callable(getattr(adapter, func))


def test_get_adapter_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="bmw-i3-tum") as info:
        get_adapter("bmw")
    for name in FOLDERS:
        assert name in str(info.value)


@pytest.mark.parametrize("name", sorted(FOLDERS))
def test_discover_finds_exactly_the_trip_files(name):
    files = get_adapter(name).discover(folder(name))
    assert len(files) == EXPECTED_FILE_COUNTS[name]
    assert all(p.suffix == ".csv" and p.name != "Overview.csv" for p in files)


# --- contract shape, every file ---------------------------------------------------------


@pytest.mark.parametrize(("name", "path"), all_files(), ids=lambda x: getattr(x, "name", x))
def test_every_file_gives_contract_columns_dtypes_and_ordered_time(name, path):
    frame = load(name, path)
    assert list(frame.columns) == list(CONTRACT_SAMPLE_COLUMNS)
    assert dict(frame.schema) == CONTRACT_SAMPLE_COLUMNS
    assert frame.height > 100
    assert frame["timestamp"].null_count() == 0
    assert frame["timestamp"].is_sorted(), "timestamps must be non-decreasing"
    assert frame["vehicle_id"].n_unique() == 1 and frame["trip_id"].n_unique() == 1
    assert frame["speed_kmh"].null_count() < 5  # Peugeot: the first second(s) before a poll
    for col in ("road_surface", "road_condition", "drive_mode", "brake_pct"):
        assert frame[col].null_count() == frame.height  # no source has these


@pytest.mark.parametrize("name", sorted(FOLDERS))
def test_vehicle_tables_cover_the_vehicle_ids(name):
    adapter = get_adapter(name)
    vehicles = adapter.read_vehicles(folder(name))
    assert dict(vehicles.schema) == VEHICLE_COLUMNS
    used = {load(name, p)["vehicle_id"][0] for p in adapter.discover(folder(name))}
    assert set(vehicles["vehicle_id"]) == used
    assert vehicles["vehicle_id"].is_unique().all()


# --- BMW i3 ----------------------------------------------------------------------------

# SOURCE.md "Files copied": distance from integrated Velocity, 2 decimals (= Overview.csv
# to about 0.01 km). Tolerance 0.01 km: rounding of the table plus the sum rule.
BMW_DISTANCE_KM = {
    "TripA01": 7.43,
    "TripA04": 10.73,
    "TripA07": 44.34,
    "TripA15": 26.97,
    "TripB11": 10.21,
    "TripB37": 17.46,
    "TripB38": 18.90,
}


def bmw_file(stem: str) -> Path:
    return folder("bmw-i3-tum") / f"{stem}.csv"


@pytest.mark.parametrize("stem", sorted(BMW_DISTANCE_KM))
def test_bmw_distance_and_energy_match_source_and_raw_file(stem):
    frame = load("bmw-i3-tum", bmw_file(stem))
    assert frame["vehicle_id"][0] == "bmw_i3" and frame["trip_id"][0] == stem
    assert distance_km(frame) == pytest.approx(BMW_DISTANCE_KM[stem], abs=0.011)

    # independent re-derivation: source sign is negative = discharge, so the contract
    # energy must equal -sum(V * I) * 0.1 s of the raw rows (10 Hz, Time regular)
    header, rows = raw_rows(bmw_file(stem), ";", "latin-1")
    iv, ii = header.index("Battery Voltage [V]"), header.index("Battery Current [A]")
    raw_kwh = -sum(float(r[iv]) * float(r[ii]) for r in rows[:-1]) * 0.1 / J_PER_KWH
    assert raw_kwh > 0  # every trip here is a net discharge
    assert battery_energy_kwh(frame) == pytest.approx(raw_kwh, rel=1e-6)
    assert frame.height == len(rows)  # no row dropped (SoC NaN rows included)


def test_bmw_trip_a07_energy_is_source_figure_with_contract_sign():
    # SOURCE.md: TripA07 integral V*I dt = -6.55 kWh over 44.3 km in the source sign;
    # +6.55 kWh after the flip. 0.005 kWh = rounding of the quoted figure.
    frame = load("bmw-i3-tum", bmw_file("TripA07"))
    assert battery_energy_kwh(frame) == pytest.approx(6.55, abs=0.005)


def test_bmw_timestamp_from_overview_in_berlin_time():
    # Overview.csv: TripA07 Date 2019-07-01_12-59-48, Munich summer time = UTC+2
    frame = load("bmw-i3-tum", bmw_file("TripA07"))
    assert frame["timestamp"][0] == datetime(2019, 7, 1, 10, 59, 48, tzinfo=UTC)
    steps = frame["timestamp"].diff().drop_nulls().dt.total_microseconds()
    assert steps.min() == steps.max() == 100_000  # 10 Hz, float jitter of Time [s] removed
    winter = load("bmw-i3-tum", bmw_file("TripB37"))  # CET = UTC+1
    overview = pl.read_csv(folder("bmw-i3-tum") / "Overview.csv").filter(Trip="TripB37")
    local = datetime.strptime(overview["Date"][0], "%Y-%m-%d_%H-%M-%S")
    assert winter["timestamp"][0].replace(tzinfo=None) == local - timedelta(hours=1)


def test_bmw_soc_nan_rows_survive_as_nulls():
    # SOURCE.md: winter files have SoC NaN in the last rows (TripB11 also the first row)
    b11 = load("bmw-i3-tum", bmw_file("TripB11"))
    b37 = load("bmw-i3-tum", bmw_file("TripB37"))
    assert b11.height == 7534 and b37.height == 14173  # SOURCE.md row counts
    assert b11["soc_pct"][-1] is None and b11["soc_pct"][0] is None
    assert b37["soc_pct"][-1] is None
    assert b37["soc_pct"].null_count() == 1
    assert 80 < b37["soc_pct"][0] < 90  # BMS SoC, percent (not the displayed 99 %)


def test_bmw_no_gps_altitude_from_elevation_and_a04_flat():
    a07 = load("bmw-i3-tum", bmw_file("TripA07"))
    assert a07["latitude_deg"].null_count() == a07.height
    assert a07["altitude_m"].min() == 487 and a07["altitude_m"].max() == 582
    assert load("bmw-i3-tum", bmw_file("TripA04"))["altitude_m"].n_unique() == 1


def test_bmw_aux_power_is_watts_and_fits_the_standstill_battery_power():
    # At standstill with no torque the pack feeds only the auxiliaries: the measured
    # heating + A/C power (W) must be below the battery power and make most of it
    # (the rest is the 12 V DC/DC load and pumps, a few hundred W).
    frame = load("bmw-i3-tum", bmw_file("TripA01"))
    still = frame.filter(pl.col("speed_kmh") == 0, pl.col("motor_torque_nm").abs() < 0.5)
    battery_w = (still["battery_voltage_v"] * still["battery_current_a"]).mean()
    aux_w = still["aux_power_w"].mean()
    assert 1000 < aux_w < battery_w < aux_w + 1000


def test_bmw_heating_can_glitch_bursts_removed_and_real_heating_kept():
    # Summer 5.52 kW one-second bursts (heater off) are removed; winter heating is kept:
    # TripB37 mean heating ~2.8 kW (SOURCE: coldest trip, -3 degC).
    a07 = load("bmw-i3-tum", bmw_file("TripA07"))
    assert a07["aux_power_w"].max() < 5000
    b37 = load("bmw-i3-tum", bmw_file("TripB37"))
    assert b37["aux_power_w"].mean() > 2000
    assert b37["aux_power_w"].max() > 5500


def test_bmw_heating_burst_rule_on_a_synthetic_series():
    heating_kw = [0.0] * 5 + [5.52] * 10 + [0.0] * 5 + [2.0] * 400
    out = pl.DataFrame({"h": heating_kw}).select(
        bmw.remove_heating_can_bursts(pl.col("h"), 0.1).alias("h")
    )
    assert out["h"].to_list() == [0.0] * 20 + [2.0] * 400


# --- MOTIVES ---------------------------------------------------------------------------

# SOURCE.md "Files copied": (distance km, net battery energy out kWh). Tolerances: half a
# unit of the last quoted digit plus 0.005 for the integration rule.
MOTIVES_FIGURES = {
    "real_world/011.csv": ("rw_011", 8.02, 1.42, 0.01),
    "real_world/026.csv": ("rw_026", 25.9, 4.42, 0.06),
    "real_world/090.csv": ("rw_090", 19.9, 2.77, 0.06),
    "lab_dyno/01_UDDS_01.csv": ("dyno_01_UDDS_01", 12.00, 1.29, 0.01),
    "lab_dyno/06_US06_1.csv": ("dyno_06_US06_1", 12.86, 2.00, 0.01),
    "lab_dyno/07_HWYFET_1.csv": ("dyno_07_HWYFET_1", 16.48, 1.86, 0.01),
    "lab_dyno/08_Artemis_urban_1.csv": ("dyno_08_Artemis_urban_1", 4.89, 0.63, 0.01),
    "lab_dyno/10_NYCC_1.csv": ("dyno_10_NYCC_1", 1.87, 0.22, 0.01),
}


@pytest.mark.parametrize("relpath", sorted(MOTIVES_FIGURES))
def test_motives_ids_distance_and_energy_match_source(relpath):
    trip_id, km, kwh, km_tol = MOTIVES_FIGURES[relpath]
    frame = load("motives-gecr", folder("motives-gecr") / relpath)
    vehicle = "motives_bev_dyno" if relpath.startswith("lab_dyno/") else "motives_bev"  # the dyno is its own "vehicle"
    assert frame["vehicle_id"][0] == vehicle and frame["trip_id"][0] == trip_id
    assert distance_km(frame) == pytest.approx(km, abs=km_tol)
    assert battery_energy_kwh(frame) == pytest.approx(kwh, abs=0.01)


def test_motives_011_split_by_sign_matches_the_energy_counters():
    # SOURCE.md check: integral split by sign vs tot_disc / tot_char differences
    # (011: 2.116 kWh out, 0.700 kWh regen by integration). The adapter must reproduce
    # the integration split with + = discharge.
    frame = load("motives-gecr", folder("motives-gecr") / "real_world/011.csv")
    energy_j = frame["battery_voltage_v"] * frame["battery_current_a"] * step_s(frame)
    assert float(energy_j.filter(energy_j > 0).sum()) / J_PER_KWH == pytest.approx(2.116, abs=0.005)
    assert float(-energy_j.filter(energy_j < 0).sum()) / J_PER_KWH == pytest.approx(
        0.700, abs=0.005
    )


def test_motives_time_base_is_phase_time_with_start_from_first_wall_clock():
    path = folder("motives-gecr") / "real_world/011.csv"
    frame = load("motives-gecr", path)
    header, rows = raw_rows(path, ",", "utf-8")
    it, ip = header.index("Time"), header.index("PhaseTime")
    # first row 2023-04-26 07:25:48.630163 local (UTC+8), PhaseTime 0
    assert frame["timestamp"][0] == datetime(2023, 4, 25, 23, 25, 48, 630163, tzinfo=UTC)
    elapsed = (frame["timestamp"][-1] - frame["timestamp"][0]).total_seconds()
    assert elapsed == pytest.approx(float(rows[-1][ip]), abs=1e-6)  # 2191.4 s, not Time
    assert rows[-1][it].startswith("2023-04-26 07:55")  # the wall clock runs 37 s short
    assert frame["timestamp"].is_unique().all()  # 20 Hz kept, strictly increasing here


def test_motives_undated_trip_gets_the_documented_anchor():
    frame = load("motives-gecr", folder("motives-gecr") / "real_world/026.csv")
    assert frame["timestamp"][0] == motives.UNDATED_START_LOCAL.astimezone(UTC)


def test_motives_channels_per_kind():
    road = load("motives-gecr", folder("motives-gecr") / "real_world/090.csv")
    assert road["latitude_deg"].mean() == pytest.approx(43.8, abs=0.1)  # Changchun
    assert road["longitude_deg"].mean() == pytest.approx(125.4, abs=0.1)
    assert road["altitude_m"].min() == 216 and road["altitude_m"].max() == 282
    assert road["ambient_temp_c"].null_count() == 0
    lab = load("motives-gecr", folder("motives-gecr") / "lab_dyno/01_UDDS_01.csv")
    for col in ("latitude_deg", "longitude_deg", "altitude_m", "ambient_temp_c", "soc_pct"):
        assert lab[col].null_count() == lab.height
    assert lab["speed_kmh"].max() == pytest.approx(91, abs=1)  # DAActualSpeed, SOURCE vmax


# --- Peugeot e-208 ---------------------------------------------------------------------

SHORT_URBAN = "2024-02-26_18-40-37.csv"


def peugeot_raw_integrals(path: Path) -> tuple[float, float]:
    """(kWh, km) from the raw sparse rows: each value held until the signal's next poll."""
    header, rows = raw_rows(path, ",", "utf-8")
    iv = header.index("Battery DC Voltage (V)")
    ii = header.index("Battery DC Current (A)")
    isp = header.index("Vehicle speed (km/h)")
    held = {iv: math.nan, ii: math.nan, isp: math.nan}
    energy_j = distance_m = 0.0
    previous_s = None
    for row in rows:
        hh, mm, ss = row[0].split(":")
        t_s = int(hh) * 3600 + int(mm) * 60 + float(ss)
        if previous_s is not None:
            dt = t_s - previous_s
            if not math.isnan(held[iv] * held[ii]):
                energy_j += held[iv] * held[ii] * dt
            if not math.isnan(held[isp]):
                distance_m += held[isp] / 3.6 * dt
        for col in held:
            if row[col].strip():
                held[col] = float(row[col])
        previous_s = t_s
    return energy_j / J_PER_KWH, distance_m / 1000


def test_peugeot_short_urban_matches_readme_energy_and_distance():
    # The data owner's README: 1.15 kWh / 9.5 km. Tolerance 3 % on energy: the figure
    # is the car's own count, ours integrates V and I polled ~1.2 s apart at different
    # instants, on a trip whose net energy is small against its regen; 0.1 km on
    # distance (the README rounds to 0.1 km).
    frame = load("peugeot-e208-carscanner", folder("peugeot-e208-carscanner") / SHORT_URBAN)
    assert battery_energy_kwh(frame) == pytest.approx(1.15, rel=0.03)
    assert distance_km(frame) == pytest.approx(9.5, abs=0.1)


@pytest.mark.parametrize(
    "path",
    peugeot.discover(folder("peugeot-e208-carscanner")) if REAL_DATA.is_dir() else [],
    ids=lambda p: p.name[:19],
)
def test_peugeot_grid_keeps_the_integrals_of_the_held_raw_signals(path):
    # The time-weighted 1 s grid keeps distance exactly and V*I to within the error of
    # multiplying second-means of V and I (0.5 %).
    frame = load("peugeot-e208-carscanner", path)
    raw_kwh, raw_km = peugeot_raw_integrals(path)
    assert distance_km(frame) == pytest.approx(raw_km, rel=1e-3)
    assert battery_energy_kwh(frame) == pytest.approx(raw_kwh, rel=5e-3)
    steps = frame["timestamp"].diff().drop_nulls().dt.total_seconds()
    assert steps.min() == steps.max() == 1
    assert frame["trip_id"][0] == path.stem and frame["vehicle_id"][0] == "peugeot_e208"


def test_peugeot_time_zone_sign_and_missing_channels():
    frame = load("peugeot-e208-carscanner", folder("peugeot-e208-carscanner") / SHORT_URBAN)
    # first row 18:40:49.380 local on 2024-02-26 (CET = UTC+1): first whole second 17:40:49Z
    assert frame["timestamp"][0] == datetime(2024, 2, 26, 17, 40, 49, tzinfo=UTC)
    moving = frame.filter(pl.col("speed_kmh") > 20)
    assert moving["battery_current_a"].max() > 50  # + = discharge kept as logged
    for col in ("latitude_deg", "longitude_deg", "altitude_m", "throttle_pct"):
        assert frame[col].null_count() == frame.height
    assert frame["soc_pct"].drop_nulls().is_between(15, 20).all()  # 18.3 -> 16.0 %


def test_peugeot_midnight_rollover(tmp_path):
    header = (
        'time,"Ambient temperature (℃)","Battery DC Capacity (kWh)","Battery DC Current (A)",'
        '"Battery DC Max Voltage (V)","Battery DC Min Voltage (V)","Battery DC Voltage (V)",'
        '"DC Battery Temperature (℃)","HV EV Battery Power (kW)","OBD Module Voltage (V)",'
        '"State of charge (%)","State of health (%)","Vehicle speed (km/h)",\n'
    )
    lines = [
        "23:59:58.200,,,10,,,400,,,,,,36,\n",
        "23:59:59.400,,,20,,,400,,,,,,36,\n",
        "00:00:00.600,,,30,,,400,,,,,,36,\n",
        "00:00:01.800,,,40,,,400,,,,,,36,\n",
        "00:00:03.000,,,40,,,400,,,,,,36,\n",
    ]
    path = tmp_path / "2023-12-31_23-59-57_new-year.csv"
    path.write_text(header + "".join(lines), encoding="utf-8")
    frame = peugeot.read_file(path)
    # 2023-12-31 23:59:58 CET = 22:59:58Z; the grid crosses midnight into 2024-01-01 local
    assert frame["timestamp"].to_list() == [
        datetime(2023, 12, 31, 22, 59, 58 + k, tzinfo=UTC)
        if k < 2
        else datetime(2023, 12, 31, 23, 0, k - 2, tzinfo=UTC)
        for k in range(5)
    ]
    # time-weighted second means: [59, 60): 0.4 s of 10 A then 0.6 s of 20 A -> 16 A;
    # [00, 01): 0.6 s of 20 A, 0.4 s of 30 A -> 24 A
    assert frame["battery_current_a"].to_list()[:3] == pytest.approx([10.0, 16.0, 24.0])
    assert frame["speed_kmh"].to_list() == [36.0] * 5


# --- drive cycles ----------------------------------------------------------------------

# SOURCE.md table: duration s, distance km (2 decimals), vmax km/h (1 decimal)
CYCLE_FIGURES = {
    "udds": (1369, 11.99, 91.3),
    "hwfet": (765, 16.51, 96.4),
    "us06": (600, 12.89, 129.2),
    "wltc_3b": (1800, 23.27, 131.3),
    "nedc": (1179, 11.02, 120.0),
    "nedc_urban": (779, 4.07, 50.0),
    "nedc_extraurban": (399, 6.96, 120.0),
}


@pytest.mark.parametrize("stem", sorted(CYCLE_FIGURES))
def test_drive_cycles_match_source_table(stem):
    duration_s, km, vmax_kmh = CYCLE_FIGURES[stem]
    frame = load("drive-cycles-fastsim", folder("drive-cycles-fastsim") / f"{stem}.csv")
    assert frame["vehicle_id"][0] == "drive_cycle" and frame["trip_id"][0] == stem
    assert (frame["timestamp"][-1] - frame["timestamp"][0]).total_seconds() == duration_s
    assert distance_km(frame) == pytest.approx(km, abs=0.006)  # table rounding
    assert frame["speed_kmh"].max() == pytest.approx(vmax_kmh, abs=0.06)  # m/s * 3.6
    for col in ("battery_voltage_v", "battery_current_a", "soc_pct", "latitude_deg"):
        assert frame[col].null_count() == frame.height  # speed-only trip


# --- bad input -------------------------------------------------------------------------

GOOD_FILES = {
    "bmw-i3-tum": "TripA04.csv",
    "motives-gecr": "real_world/011.csv",
    "peugeot-e208-carscanner": SHORT_URBAN,
    "drive-cycles-fastsim": "udds.csv",
}


@pytest.mark.parametrize("name", sorted(GOOD_FILES))
@pytest.mark.parametrize("damage", ["truncated", "garbage", "header_only", "text_in_numbers"])
def test_corrupt_copy_raises_adapter_error_naming_the_file(tmp_path, name, damage):
    source = folder(name) / GOOD_FILES[name]
    subdir = tmp_path / source.parent.name  # keep real_world/ etc. for the MOTIVES rules
    subdir.mkdir()
    target = subdir / source.name
    data = source.read_bytes()
    if damage == "truncated":  # cut in the middle of a data line
        line_start = data.index(b"\n", len(data) // 2) + 1
        line_end = data.index(b"\n", line_start)
        target.write_bytes(data[: (line_start + line_end) // 2])
    elif damage == "garbage":
        target.write_bytes(bytes(range(256)) * 40)
    elif damage == "header_only":
        target.write_bytes(data[: data.index(b"\n") + 1])
    else:  # a word where a number belongs, in every data row's second field
        sep = b";" if name == "bmw-i3-tum" else b","
        lines = data.splitlines(keepends=True)
        damaged = [lines[0]] + [
            sep.join([f[0], b"abc", *f[2:]]) for f in (ln.split(sep) for ln in lines[1:50])
        ]
        target.write_bytes(b"".join(damaged))
    if name == "bmw-i3-tum":
        shutil.copy(folder(name) / "Overview.csv", subdir / "Overview.csv")
    with pytest.raises(AdapterError) as info:
        get_adapter(name).read_file(target)
    assert source.name in str(info.value)
    assert info.value.path == target


def test_bmw_trip_missing_from_overview_is_an_adapter_error(tmp_path):
    target = tmp_path / "TripZ99.csv"
    shutil.copy(bmw_file("TripA04"), target)
    shutil.copy(folder("bmw-i3-tum") / "Overview.csv", tmp_path / "Overview.csv")
    with pytest.raises(AdapterError, match="TripZ99"):
        bmw.read_file(target)
    (tmp_path / "Overview.csv").unlink()
    with pytest.raises(AdapterError, match="Overview.csv"):
        bmw.read_file(target)


def test_drive_cycle_bom_file_reads_its_first_column():
    frame = cycles.read_file(folder("drive-cycles-fastsim") / "wltc_3b.csv")
    assert frame["timestamp"][0] == cycles.CYCLE_START_UTC


def test_the_wrong_source_is_named_and_a_folder_nothing_reads_fails(tmp_path):
    """Native on the BMW folder quarantines every file (exit 3) and says which --source reads it;
    the BMW adapter on the Peugeot folder reads nothing at all: exit 1 (it was 0, so a
    misconfigured nightly job looked fine), with the matching --source named."""
    import subprocess
    import sys

    def ingest(*args):
        return subprocess.run([sys.executable, "-m", "pipeline.cli", "ingest", *args, "--db", str(tmp_path / f"{len(list(tmp_path.iterdir()))}.duckdb"), "--no-progress"], capture_output=True, text=True, timeout=300)

    native_on_bmw = ingest(str(folder("bmw-i3-tum")))
    assert native_on_bmw.returncode == 3
    assert "look like the bmw-i3-tum data set: pass --source bmw-i3-tum" in native_on_bmw.stderr
    bmw_on_peugeot = ingest(str(folder("peugeot-e208-carscanner")), "--source", "bmw-i3-tum")
    assert bmw_on_peugeot.returncode == 1
    assert "error: no trip-log file found" in bmw_on_peugeot.stderr and "pass --source peugeot-e208-carscanner" in bmw_on_peugeot.stderr
    dbs = sorted(tmp_path.glob("*.duckdb"))
    from pipeline.store.query import run_query

    assert run_query(dbs[-1], "select status from ingestion_runs").item() == "failed"  # as the exit status says
    empty = tmp_path / "inbox"
    empty.mkdir()
    (empty / "vehicles.csv").write_text("vehicle_id,curb_mass_kg\nv1,1500\n")  # a vehicle table and
    (empty / ".DS_Store").write_bytes(b"\0")  # a hidden file are no unread logs
    nothing_yet = ingest(str(empty))
    assert nothing_yet.returncode == 0 and "warning: no trip-log file found" in nothing_yet.stderr  # an empty inbox is no error


def test_following_the_source_hint_on_the_same_database_reads_the_quarantined_files(tmp_path):
    """A trial forgot --source, got the hint "pass --source bmw-i3-tum", ran that on the same
    database: "7 unchanged, 0 ingested ... still 7 files quarantined" (only --retry-quarantined
    helped). A file quarantined by another reader is read again by this one; by the same reader
    it stays quarantined until it changes."""
    from pipeline import run

    db = tmp_path / "bmw.duckdb"
    first = run.ingest(folder("bmw-i3-tum"), db, progress=False)
    assert first.files_quarantined == first.files_seen > 0
    again = run.ingest(folder("bmw-i3-tum"), db, progress=False)  # the same reader: nothing new to say
    assert (again.files_ingested, again.files_still_quarantined) == (0, first.files_seen)
    right = run.ingest(folder("bmw-i3-tum"), db, source="bmw-i3-tum", progress=False)
    assert right.files_quarantined == 0 and right.trips_new == 7, right
    assert run.ingest(folder("bmw-i3-tum"), db, source="bmw-i3-tum", progress=False).files_unchanged == right.files_seen

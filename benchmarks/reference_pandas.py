"""The reference for ``bench_pipeline``: ingest-clean-derive-baseline written the straightforward way.

This is the code an analyst would write without evpipe: pandas to read each
file, ``groupby`` per trip, scipy for the speed filter and the altitude
smoothing, numpy for the road load, ``DataFrame.to_sql``-style inserts into
DuckDB. It does the same steps as the pipeline at the same sample rate
(sort and de-duplicate timestamps, drop unusable rows, clip speed, low-pass
speed, haversine distance, smoothed altitude to grade, acceleration,
baseline battery power, a per-trip summary), without the pipeline's
bookkeeping (cleaning events, quarantine, content hashes), so the ratio
against it flatters the reference, not evpipe.
"""

from __future__ import annotations

from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
from scipy import signal
from scipy.ndimage import uniform_filter1d

G_MPS2 = 9.81
AIR_DENSITY_KG_M3 = 1.2


NUMERIC_COLUMNS = ("speed_kmh", "latitude_deg", "longitude_deg", "altitude_m", "battery_voltage_v", "battery_current_a")
"""The measured columns the reference uses. Logs may carry them as text (a CSV with an "ERR"
in a column, or a Parquet export written from such a CSV): read as numbers, unparseable as NaN."""


def _read(path: Path) -> pd.DataFrame:
    if path.suffix == ".parquet":
        df = pd.read_parquet(path)
    else:
        df = pd.read_csv(path, compression="gzip" if path.name.endswith(".gz") else None)
    for c in NUMERIC_COLUMNS:
        if c in df and not pd.api.types.is_numeric_dtype(df[c]):
            df[c] = pd.to_numeric(df[c], errors="coerce")
    return df


def _trip(df: pd.DataFrame) -> pd.DataFrame:
    df = df.sort_values("timestamp").drop_duplicates("timestamp")
    df = df.dropna(subset=["speed_kmh"])
    t = (df["timestamp"] - df["timestamp"].iloc[0]).dt.total_seconds().to_numpy()
    v = np.clip(df["speed_kmh"].to_numpy() / 3.6, 0, 70)
    if len(v) > 12:
        fs = 1.0 / max(np.median(np.diff(t)), 1e-3)
        # The pipeline's cut-off, min(1 Hz, 0.6 Nyquist): a fixed 0.5 Hz is Nyquist itself at 1 Hz,
        # which scipy rejects, and the reference then stopped at the first 1 Hz trip.
        b, a = signal.butter(2, min(1.0, 0.3 * fs), fs=fs)
        v = np.clip(signal.filtfilt(b, a, v), 0, None)
    lat, lon = np.radians(df["latitude_deg"].to_numpy()), np.radians(df["longitude_deg"].to_numpy())
    dlat, dlon = np.diff(lat, prepend=lat[0]), np.diff(lon, prepend=lon[0])
    h = np.sin(dlat / 2) ** 2 + np.cos(lat) * np.cos(np.roll(lat, 1)) * np.sin(dlon / 2) ** 2
    step_m = np.nan_to_num(2 * 6_371_000 * np.arcsin(np.sqrt(np.clip(h, 0, 1))))
    alt = pd.Series(df["altitude_m"].to_numpy()).interpolate(limit_direction="both").to_numpy()
    alt = uniform_filter1d(np.nan_to_num(alt), size=15, mode="nearest")
    ds = np.maximum(step_m, 0.5)
    grade = np.clip(np.gradient(alt) / ds, -0.3, 0.3)
    dt = np.gradient(t) if len(t) > 1 else np.ones_like(t)
    acc = np.gradient(v) / np.maximum(dt, 1e-3)
    mass, crr, cda, eta, regen, aux = 1800.0, 0.01, 0.7, 0.9, 0.7, 400.0
    force = mass * G_MPS2 * (crr * np.cos(np.arctan(grade)) + np.sin(np.arctan(grade))) + 0.5 * AIR_DENSITY_KG_M3 * cda * v**2 + mass * acc
    wheel = force * v
    power = np.where(wheel >= 0, wheel / eta, wheel * regen) + aux
    out = df.assign(speed_mps=v, step_m=step_m, grade=grade, accel_mps2=acc, power_w=power)
    if "battery_voltage_v" in out and "battery_current_a" in out:
        out["battery_power_w"] = out["battery_voltage_v"] * out["battery_current_a"]
    return out


def ingest_reference(files: list[Path], db_path: Path) -> int:
    """Process ``files`` into a DuckDB file the straightforward way; returns samples stored."""
    con = duckdb.connect(str(db_path))
    n = 0
    first = True
    for path in files:
        raw = _read(path)
        raw["timestamp"] = pd.to_datetime(raw["timestamp"], utc=True, errors="coerce", format="ISO8601")
        raw = raw.dropna(subset=["vehicle_id", "trip_id", "timestamp"])
        for (_, _), df in raw.groupby(["vehicle_id", "trip_id"], sort=False):
            out = _trip(df)
            summary = pd.DataFrame(
                {
                    "vehicle_id": [out["vehicle_id"].iloc[0]],
                    "trip_id": [out["trip_id"].iloc[0]],
                    "distance_km": [out["step_m"].sum() / 1000],
                    "energy_kwh_model": [out["power_w"].sum() / 3.6e6],
                    "mean_speed_kmh": [out["speed_mps"].mean() * 3.6],
                }
            )
            keep = out[["vehicle_id", "trip_id", "timestamp", "speed_mps", "grade", "accel_mps2", "power_w"]]
            con.register("keep", keep)
            con.register("summary", summary)
            if first:
                con.execute("create table samples as select * from keep")
                con.execute("create table trips as select * from summary")
                first = False
            else:
                con.execute("insert into samples select * from keep")
                con.execute("insert into trips select * from summary")
            n += len(keep)
    con.close()
    return n

"""Benchmark of the analysis pages (overview, temperature, surface, style) on a year of fleet trips.

Run: ``python -m benchmarks.bench_dashboard_analysis [--vehicles 100] [--days 365]``.
Writes a synthetic ``trips`` table of ``n_vehicles`` x ``days`` (about three
trips a day per vehicle, ~110 k trips for the defaults) straight into a DuckDB
file with the project's schema, then calls each page's output function (the
plain function behind its Dash callback) about 30 times with varying filters
and prints p50/p95 in milliseconds. Not a test: it always exits 0.

The synthetic consumption has a known answer (``TRUTH``) so tests can check
that the pages recover it: a U-shaped temperature term, a quadratic speed
term, a climb term, known surface and road-condition costs and a PKE slope,
with the confounding a real fleet has (highway trips are fast, city trips
are calm-less and cobbled, snow falls in the cold).
"""

from __future__ import annotations

import argparse
import datetime as dt
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import numpy as np
import polars as pl

from pipeline.schema import ROAD_CONDITIONS, ROAD_SURFACES
from pipeline.store.db import apply_schema


@dataclass(frozen=True)
class SyntheticTruth:
    """The consumption model the synthetic trips are drawn from [kWh/100 km].

    kWh/100 km = base + speed + climb + temperature + surface + condition + style + noise, with
    speed = a2 v^2 + a1 v [v in km/h], climb = c * climb_m_per_km, temperature = cold (20 - T)^2
    below 20 degC and hot (T - 22)^2 above 22 degC, surface and condition terms the
    distance-share-weighted costs below (highway and dry are 0), style = pke_slope * PKE.
    """

    base_kwh_per_100km: float = 9.0
    speed_sq_kwh_per_100km_per_kmh2: float = 0.0010
    speed_kwh_per_100km_per_kmh: float = -0.06
    climb_kwh_per_100km_per_m_per_km: float = (
        0.19  # m g h (1 - regen share) per 100 km, 1700 kg, 40 % lost
    )
    cold_kwh_per_100km_per_c2: float = 0.008
    hot_kwh_per_100km_per_c2: float = 0.015
    pke_kwh_per_100km_per_mps2: float = (
        15.0  # m PKE (1 - regen share) per 100 km, 1700 kg, ~30 % lost
    )
    surface_kwh_per_100km: dict = field(
        default_factory=lambda: {
            "highway": 0.0,
            "city_smooth": 0.0,
            "rural_smooth": 0.25,
            "rural_coarse": 1.75,
            "cobblestone": 2.0,
        }
    )
    condition_kwh_per_100km: dict = field(
        default_factory=lambda: {"dry": 0.0, "wet": 0.8, "snow": 2.5, "ice": 1.5}
    )
    noise_kwh_per_100km: float = 1.2  # at a 10 km trip; scales with 1/sqrt(distance)

    def temperature_term(self, temp_c):
        t = np.asarray(temp_c, dtype=float)
        return (
            self.cold_kwh_per_100km_per_c2 * np.clip(20.0 - t, 0, None) ** 2
            + self.hot_kwh_per_100km_per_c2 * np.clip(t - 22.0, 0, None) ** 2
        )


TRUTH = SyntheticTruth()

# trip kinds: (share of trips, distance range [km], mean speed range [km/h], surface shares drawn per trip)
_KINDS = ("city", "rural", "highway")
_KIND_SHARE = (0.5, 0.3, 0.2)


def _surface_shares(kind: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Distance shares [%] over ROAD_SURFACES per trip, summing to 100."""
    n = kind.size
    s = np.zeros((n, len(ROAD_SURFACES)))
    hw, cs, rs, rc, cb = range(5)
    city, rural, highway = (kind == 0), (kind == 1), (kind == 2)
    cobble = rng.uniform(0, 0.35, n) * (rng.random(n) < 0.4)
    s[city, cs] = 1 - cobble[city]
    s[city, cb] = cobble[city]
    coarse = rng.uniform(0, 0.8, n)
    town = rng.uniform(0.1, 0.3, n)
    s[rural, rc] = (1 - town[rural]) * coarse[rural]
    s[rural, rs] = (1 - town[rural]) * (1 - coarse[rural])
    s[rural, cs] = town[rural]
    motorway = rng.uniform(0.65, 0.9, n)
    s[highway, hw] = motorway[highway]
    s[highway, cs] = 1 - motorway[highway]
    return 100.0 * s


def generate_trip_summaries(
    db_path: Path | str,
    n_vehicles: int = 100,
    days: int = 365,
    seed: int = 0,
    truth: SyntheticTruth = TRUTH,
) -> int:
    """Write ``vehicles`` and ``trips`` rows of a synthetic fleet into a new DuckDB file; returns the trip count."""
    db_path = Path(db_path)
    rng = np.random.default_rng(seed)
    trips_per_day = rng.poisson(3.0, size=(n_vehicles, days))
    vehicle_index = np.repeat(np.arange(n_vehicles), trips_per_day.sum(axis=1))
    day = np.concatenate([np.repeat(np.arange(days), row) for row in trips_per_day])
    n = vehicle_index.size
    kind = rng.choice(3, size=n, p=_KIND_SHARE)
    distance_km = np.select(
        [kind == 0, kind == 1],
        [rng.uniform(3, 15, n), rng.uniform(10, 40, n)],
        rng.uniform(20, 80, n),
    )
    speed_kmh = np.select(
        [kind == 0, kind == 1],
        [rng.uniform(20, 38, n), rng.uniform(45, 70, n)],
        rng.uniform(75, 110, n),
    )
    start = dt.datetime(2025, 1, 1, tzinfo=dt.UTC)
    hour_s = rng.uniform(6 * 3600, 21 * 3600, n)
    start_time = [
        start + dt.timedelta(days=int(d), seconds=float(h))
        for d, h in zip(day, hour_s, strict=True)
    ]
    doy = day % 365
    temp_c = (
        9.0
        + 12.0 * np.sin(2 * np.pi * (doy - 110) / 365.0)
        + rng.normal(0, 4.0, n)
        + 3.0 * np.sin(np.pi * (hour_s / 3600 - 9) / 12)
    )
    surface = _surface_shares(kind, rng)
    # road condition: rain on a fifth of trips, snow at or below 0.5 degC, ice on a third of the cold wet ones
    cond = np.zeros(n, dtype=int)
    wet = rng.random(n) < 0.2
    cond[wet] = 1
    cond[wet & (temp_c <= 0.5)] = 2
    cond[wet & (temp_c <= 0.5) & (rng.random(n) < 0.33)] = 3
    condition = np.zeros((n, len(ROAD_CONDITIONS)))
    condition[np.arange(n), cond] = 100.0
    speed_kmh = speed_kmh * np.array([1.0, 0.95, 0.8, 0.7])[cond]
    # driving style: a driver's own level, higher in the city
    driver_pke = rng.lognormal(np.log(0.28), 0.25, n_vehicles)
    pke_mps2 = (
        driver_pke[vehicle_index] * np.array([1.25, 0.95, 0.6])[kind] * rng.lognormal(0, 0.2, n)
    )
    rms_accel_mps2 = 0.25 + 1.5 * pke_mps2 + rng.normal(0, 0.05, n)
    hard_brake_share_pct = np.clip(25.0 * (pke_mps2 - 0.25) + rng.normal(0, 1.0, n), 0, None)
    hard_accel_share_pct = np.clip(20.0 * (pke_mps2 - 0.25) + rng.normal(0, 1.0, n), 0, None)
    climb_m_per_km = rng.gamma(2.0, 4.0, n)
    vehicle_factor = rng.uniform(0.92, 1.08, n_vehicles)[vehicle_index]
    kwh_per_100km = vehicle_factor * (
        truth.base_kwh_per_100km
        + truth.speed_sq_kwh_per_100km_per_kmh2 * speed_kmh**2
        + truth.speed_kwh_per_100km_per_kmh * speed_kmh
        + truth.climb_kwh_per_100km_per_m_per_km * climb_m_per_km
        + truth.temperature_term(temp_c)
        + surface @ np.array([truth.surface_kwh_per_100km[s] for s in ROAD_SURFACES]) / 100.0
        + condition @ np.array([truth.condition_kwh_per_100km[c] for c in ROAD_CONDITIONS]) / 100.0
        + truth.pke_kwh_per_100km_per_mps2 * pke_mps2
    ) + rng.normal(0, truth.noise_kwh_per_100km, n) * np.sqrt(10.0 / distance_km)
    has_battery = rng.random(n) >= 0.1
    energy_kwh = np.where(has_battery, kwh_per_100km * distance_km / 100.0, np.nan)
    duration_s = distance_km / speed_kmh * 3600.0
    vehicle_ids = [f"EV{i + 1:03d}" for i in range(n_vehicles)]
    trip_ids = np.concatenate(
        [[f"T{k + 1:05d}" for k in range(c)] for c in trips_per_day.sum(axis=1)]
    )
    now = dt.datetime.now(dt.UTC)
    frame = pl.DataFrame(
        {
            "vehicle_id": [vehicle_ids[i] for i in vehicle_index],
            "trip_id": trip_ids,
            "content_hash": "synthetic",
            "source_file": "synthetic",
            "samples_file": "",
            "run_id": 1,
            "ingested_at": now,
            "start_time": start_time,
            "end_time": [
                t + dt.timedelta(seconds=float(d))
                for t, d in zip(start_time, duration_s, strict=True)
            ],
            "duration_s": duration_s,
            "driving_time_s": duration_s,
            "n_segments": 1,
            "n_samples": duration_s.astype(int),
            "distance_km": distance_km,
            "has_battery_data": has_battery,
            "energy_kwh_measured": energy_kwh,
            "kwh_per_100km": np.where(has_battery, kwh_per_100km, np.nan),
            "mean_ambient_temp_c": temp_c,
            "mean_speed_kmh": speed_kmh,
            "max_speed_kmh": speed_kmh * 1.6,
            "elevation_gain_m": climb_m_per_km * distance_km,
            "elevation_loss_m": climb_m_per_km * distance_km,
            "net_elevation_m": 0.0,
            **{f"share_{s}_pct": surface[:, i] for i, s in enumerate(ROAD_SURFACES)},
            **{f"share_{c}_pct": condition[:, i] for i, c in enumerate(ROAD_CONDITIONS)},
            "pke_mps2": pke_mps2,
            "rms_accel_mps2": rms_accel_mps2,
            "hard_accel_share_pct": hard_accel_share_pct,
            "hard_brake_share_pct": hard_brake_share_pct,
        },
        strict=False,
    ).with_columns(pl.col("energy_kwh_measured", "kwh_per_100km").fill_nan(None))
    vehicles = pl.DataFrame({"vehicle_id": vehicle_ids, "model": "Synthetic EV"})
    db_path.parent.mkdir(parents=True, exist_ok=True)
    con = duckdb.connect(str(db_path))
    try:
        apply_schema(con)
        con.register("vehicle_rows", vehicles)
        con.register("trip_rows", frame)
        con.execute("insert into vehicles by name select * from vehicle_rows")
        con.execute("insert into trips by name select * from trip_rows")
        con.execute("checkpoint")
    finally:
        con.close()
    return n


def _filter_states(db_path: Path, n: int, seed: int = 1) -> list[dict]:
    """Varied filter states: all vehicles or one, the full year or a month to a quarter, any style class."""
    import duckdb as _duckdb

    con = _duckdb.connect(str(db_path), read_only=True)
    try:
        vehicles = [
            r[0] for r in con.execute("select vehicle_id from vehicles order by 1").fetchall()
        ]
        lo, hi = con.execute(
            "select min(start_time)::date, max(start_time)::date from trips"
        ).fetchall()[0]
    finally:
        con.close()
    rng = np.random.default_rng(seed)
    states = []
    for i in range(n):
        vehicle = "" if i % 2 == 0 else vehicles[int(rng.integers(len(vehicles)))]
        if i % 3 == 0:
            start, end = None, None
        else:
            a = lo + dt.timedelta(days=int(rng.integers(0, max(1, (hi - lo).days - 90))))
            start, end = (
                a.isoformat(),
                (a + dt.timedelta(days=int(rng.integers(30, 120)))).isoformat(),
            )
        style = ("", "calm", "normal", "aggressive")[i % 4]
        states.append({"vehicle": vehicle, "start": start, "end": end, "style": style, "i": i})
    return states


def bench_callbacks(db_path: Path | str, repeats: int = 30) -> list[dict]:
    """Time each page's output function over ``repeats`` filter states; one dict per callback with p50/p95 [ms]."""
    from dashboards.pages.overview import overview_outputs
    from dashboards.pages.style import style_outputs
    from dashboards.pages.surface import distribution_outputs, effects_outputs
    from dashboards.pages.temperature import temperature_outputs

    db_path = Path(db_path)
    states = _filter_states(db_path, repeats)
    colour = ("surface", "style")
    band = ("mean", "prediction")
    metrics = ("pke_mps2", "rms_accel_mps2", "hard_brake_share_pct", "hard_accel_share_pct")
    calls = {
        "overview_outputs": lambda s: overview_outputs(
            db_path, s["vehicle"], s["start"], s["end"], s["style"]
        ),
        "temperature_outputs": lambda s: temperature_outputs(
            db_path,
            s["vehicle"],
            s["start"],
            s["end"],
            colour[s["i"] % 2],
            band[(s["i"] // 2) % 2],
            ["speed"] if s["i"] % 3 else [],
        ),
        "surface distribution_outputs": lambda s: distribution_outputs(
            db_path, s["vehicle"], s["start"], s["end"], ("surface", "condition")[s["i"] % 2]
        ),
        "surface effects_outputs": lambda s: effects_outputs(db_path, s["vehicle"], s["start"], s["end"]),
        "style_outputs": lambda s: style_outputs(
            db_path, s["vehicle"], s["start"], s["end"], metrics[s["i"] % 4]
        ),
    }
    out = []
    for name, call in calls.items():
        call(states[0])  # warm-up: imports, statsmodels first use, DuckDB file cache
        times_ms = []
        for s in states:
            t0 = time.perf_counter()
            call(s)
            times_ms.append(1e3 * (time.perf_counter() - t0))
        q = statistics.quantiles(times_ms, n=20, method="inclusive")
        out.append(
            {
                "callback": name,
                "calls": len(times_ms),
                "p50_ms": statistics.median(times_ms),
                "p95_ms": q[18],
                "max_ms": max(times_ms),
            }
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=100)
    ap.add_argument("--days", type=int, default=365)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument(
        "--db", type=Path, help="keep the synthetic database here (default: a temporary file)"
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        db = args.db or Path(tmp) / "fleet.duckdb"
        if db.exists():
            db.unlink()
        t0 = time.perf_counter()
        n = generate_trip_summaries(db, args.vehicles, args.days)
        print(
            f"synthetic fleet: {args.vehicles} vehicles x {args.days} days = {n:,} trips in {time.perf_counter() - t0:.1f} s ({db})"
        )
        rows = bench_callbacks(db, args.repeats)
    print(f"\n| {'callback':<30} | calls | p50 [ms] | p95 [ms] | max [ms] |")
    print(f"|{'-' * 32}|-------|----------|----------|----------|")
    for r in rows:
        print(
            f"| {r['callback']:<30} | {r['calls']:>5} | {r['p50_ms']:>8.1f} | {r['p95_ms']:>8.1f} | {r['max_ms']:>8.1f} |"
        )
    worst = max(r["p95_ms"] for r in rows)
    print(f"\nworst p95 {worst:.0f} ms (budget 300 ms)")


if __name__ == "__main__":
    main()

"""Benchmark of the diagnosis and SQL pages' callbacks on a fleet-year of trips.

Run: ``python -m benchmarks.bench_dashboard_diagnosis_sql [--db PATH] [--vehicles 100] [--days 365]``.
Without ``--db`` it writes a synthetic diagnosed database straight into DuckDB
with the project's schema: ``vehicles x days x trips_per_day`` trips (about
110 k for the defaults) with baseline and diagnosed predictions, two findings,
residual locations along every dimension (the ``trip`` dimension has a bin per
trip) and a run report. It then calls each page's plain output functions
(what the Dash callbacks call) about 30 times with varying selections,
including the JSON encoding Dash does before answering, and prints p50/p95 in
milliseconds. The issue asks for 300 ms at the 95th percentile. Not a test:
it always exits 0.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import statistics
import tempfile
import time
from pathlib import Path

import duckdb
import plotly.io.json as pjson

from pipeline.store.db import apply_schema, refresh_views

BUDGET_MS = 300.0


def make_scaled_db(path: Path, n_vehicles: int = 100, days: int = 365, trips_per_day: int = 3) -> Path:
    """A diagnosed database of ``n_vehicles x days x trips_per_day`` synthetic trips (values plausible, not physical)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    con = duckdb.connect(str(path))
    try:
        apply_schema(con)
        n = n_vehicles * days * trips_per_day
        con.execute(
            """
            insert into trips (vehicle_id, trip_id, content_hash, source_file, samples_file, run_id, ingested_at,
                               start_time, mean_ambient_temp_c, distance_km, mean_speed_kmh, energy_kwh_measured, has_battery_data)
            select
                'V' || lpad(cast(i % $1 as varchar), 3, '0'),
                'T' || lpad(cast(i // $1 as varchar), 5, '0'),
                md5(cast(i as varchar)), 'synthetic', 'synthetic', 1, timestamptz '2026-01-01 00:00:00+00',
                timestamptz '2025-01-01 06:00:00+00' + to_seconds(cast((i // $1) * 86400 / $2 as bigint)),
                10 - 14 * cos(2 * pi() * ((i // $1) / ($2 * 365.0))) + 3 * sin(i * 12.9898),
                5 + 40 * abs(sin(i * 78.233)),
                25 + 60 * abs(sin(i * 3.7)),
                (5 + 40 * abs(sin(i * 78.233))) * 0.16,
                true
            from range($3) r(i)
            """,
            [n_vehicles, trips_per_day, n],
        )
        con.execute(
            """
            insert into trip_predictions (vehicle_id, trip_id, model, energy_kwh_measured, energy_kwh_predicted, heldout)
            select vehicle_id, trip_id, m.model, energy_kwh_measured,
                   energy_kwh_measured * (case m.model when 'baseline' then 0.8 + 0.004 * greatest(0, 17 - mean_ambient_temp_c)
                                                        else 1 + 0.03 * sin(hash(trip_id) % 1000) end),
                   true
            from trips, (values ('baseline'), ('diagnosed')) m(model)
            """
        )
        dims = {
            "phase": ["standing", "accelerating", "cruising", "braking"],
            "speed_band": ["< 12 km/h", "12-30 km/h", "30-50 km/h", "50-80 km/h", "80-110 km/h", ">= 110 km/h"],
            "temperature_band": ["< 0 degC", "0-10 degC", "10-20 degC", "20-30 degC"],
            "heading": ["N", "NE", "E", "SE", "S", "SW", "W", "NW"],
            "surface": ["highway", "city_smooth", "rural_smooth", "cobblestone"],
        }
        rows = [(d, b, 10.0 / (k + 1), 0.5 / (k + 1), 100.0 / len(bins), 100.0 / len(bins), 1000) for d, bins in dims.items() for k, b in enumerate(bins)]
        con.executemany("insert into diagnosis_locations values (?, ?, ?, ?, ?, ?, ?)", rows)
        con.execute(
            """
            insert into diagnosis_locations
            select 'trip', vehicle_id || '/' || trip_id, energy_kwh_measured * 0.2, energy_kwh_measured * 0.01, 100.0 / count(*) over (), 100.0 / count(*) over (), 600 from trips
            union all
            select 'vehicle', vehicle_id, sum(energy_kwh_measured) * 0.2, sum(energy_kwh_measured) * 0.01, 100.0 / count(*) over (), 100.0 / count(*) over (), 60000 from trips group by vehicle_id
            """
        )
        trips = [f"V{v:03d}/T{t:05d}" for v in range(min(3, n_vehicles)) for t in range(1, 4)]
        findings = [
            ("auxiliary_load", {"aux_power_w_at_0c": 3600.0, "aux_power_w_at_20c": 0.0}, {"aux_power_w_at_0c": [3500.0, 3700.0], "aux_power_w_at_20c": [0.0, 0.0]}),
            ("rolling_temperature", {"cr_at_0c": 0.0105, "cr_at_20c": 0.0090}, {"cr_at_0c": [0.0101, 0.0109], "cr_at_20c": [0.0087, 0.0093]}),
        ]
        report = {"dataset": str(path), "n_trips": n, "baseline": {"trip_energy_mape_pct": 20.0, "power_rmse_w": 3000.0}, "findings": [], "final": {"trip_energy_mape_pct": 3.0, "power_rmse_w": 1600.0}}
        for rank, (effect, params, ci) in enumerate(findings, start=1):
            before, after = (20.0, 3000.0), (5.0 if rank == 1 else 3.0, 1800.0 if rank == 1 else 1600.0)
            con.execute(
                "insert into diagnosis_findings values (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [rank, effect, f"synthetic {effect}", json.dumps(params), 80.0 / rank, "all samples", json.dumps(trips), *before, after[0], after[1], 60.0 / rank, 5.0, 1e-6, "[]"],
            )
            report["findings"].append({"effect": effect, "rank": rank, "parameters": params, "evidence": {"intervals_95pct": ci}})
        con.execute(
            "insert into diagnosis_runs values (?, ?, ?, ?, ?, ?)",
            [dt.datetime.now(dt.UTC), str(path), n, len(findings), json.dumps(report), f"# Diagnosis of {path}\n\n{n} synthetic trips.\n"],
        )
        refresh_views(con, path)
        con.execute("checkpoint")
    finally:
        con.close()
    return path


def _time(fn, args_list) -> dict:
    times = []
    for args in args_list:
        t0 = time.perf_counter()
        out = fn(*args)
        pjson.to_json_plotly(out)  # Dash encodes the outputs before it answers
        times.append((time.perf_counter() - t0) * 1000)
    times.sort()
    p95 = times[min(len(times) - 1, int(round(0.95 * (len(times) - 1))))]
    return {"p50_ms": statistics.median(times), "p95_ms": p95, "n": len(times)}


def bench_callbacks(db_path: Path, n_calls: int = 30) -> list[dict]:
    """Time the plain functions behind the diagnosis and SQL callbacks; one dict per function."""
    from dashboards.pages import diagnosis, sql
    from dashboards.queries.sql import presets

    db_path = Path(db_path)
    dims = ["phase", "speed_band", "temperature_band", "heading", "surface", "vehicle", "trip"]
    xs = ["mean_ambient_temp_c", "start_time", "distance_km", "mean_speed_kmh"]
    diag_args = [(db_path, (i % 3) or None, xs[i % len(xs)]) for i in range(n_calls)]
    loc_args = [(db_path, (i % 3) or None, dims[i % len(dims)]) for i in range(n_calls)]
    queries = [p.text for p in presets()] + [
        "select * from trips",
        "select vehicle_id, count(*) as n, avg(energy_kwh_measured) as kwh from trips group by vehicle_id",
        "select * from trip_predictions where model = 'diagnosed'",
        "select * from diagnosis_locations",
        "CREATE TABLE x AS SELECT 1",
        "select * from read_csv('/etc/passwd')",
    ]
    sql_args = [(db_path, queries[i % len(queries)]) for i in range(n_calls)]
    diagnosis.diagnosis_outputs(*diag_args[0])  # warm imports and caches
    sql.sql_outputs(*sql_args[0])
    results = []
    for name, fn, args in (
        ("diagnosis.layout", diagnosis.layout, [(db_path,)] * max(5, n_calls // 3)),
        ("diagnosis.diagnosis_outputs", diagnosis.diagnosis_outputs, diag_args),
        ("diagnosis.diagnosis_location_outputs", diagnosis.diagnosis_location_outputs, loc_args),
        ("sql.layout", sql.layout, [(db_path,)] * max(5, n_calls // 3)),
        ("sql.sql_outputs", sql.sql_outputs, sql_args),
        ("sql.sql_csv", sql.sql_csv, sql_args[: max(5, n_calls // 3)]),
    ):
        results.append({"callback": name, **_time(fn, args)})
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", help="an existing database to time against (default: build a synthetic fleet-year)")
    ap.add_argument("--vehicles", type=int, default=100)
    ap.add_argument("--days", type=int, default=365)
    ap.add_argument("--trips-per-day", type=int, default=3)
    ap.add_argument("--calls", type=int, default=30)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        if args.db:
            db = Path(args.db)
        else:
            t0 = time.perf_counter()
            db = make_scaled_db(Path(tmp) / "fleet_year.duckdb", args.vehicles, args.days, args.trips_per_day)
            print(f"synthetic database: {args.vehicles} vehicles x {args.days} days x {args.trips_per_day} trips/day in {time.perf_counter() - t0:.1f} s")
        rows = bench_callbacks(db, args.calls)
    print(f"{'callback':40} {'n':>4} {'p50 [ms]':>10} {'p95 [ms]':>10}  within {BUDGET_MS:.0f} ms")
    for r in rows:
        print(f"{r['callback']:40} {r['n']:>4} {r['p50_ms']:>10.1f} {r['p95_ms']:>10.1f}  {'yes' if r['p95_ms'] <= BUDGET_MS else 'NO'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark of the trip explorer's callbacks: milliseconds per call, p50 and p95.

Run: ``python -m benchmarks.bench_dashboard_explorer`` (builds two small
simulated fleets, fitted and diagnosed: 1 Hz trips of up to ~2 h, and 10 Hz
trips of ~2 h, about 60 000 samples each) or
``python -m benchmarks.bench_dashboard_explorer --db PATH`` for an existing
database. Not part of the test suite. The budget (issue 5) is 300 ms at the
95th percentile for every callback.

Each call is timed as Dash would run it: the plain output function plus the
JSON encoding of its figures (``plotly.io.to_json``), which Dash does before
it answers. The first call in a process (imports, plotly's validators) is
timed separately and left out of the percentiles.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from pathlib import Path

import numpy as np
import plotly.io as pio

from dashboards import ids
from dashboards.figures.explorer import COLOUR_OPTIONS
from dashboards.pages.explorer import explorer_outputs, trip_selection
from pipeline.store.query import run_query

BUDGET_P95_MS = 300.0


def _timed(fn) -> float:
    t0 = time.perf_counter()
    out = fn()
    for part in out if isinstance(out, tuple) else (out,):
        if hasattr(part, "to_plotly_json"):
            pio.to_json(part, validate=False)
    return (time.perf_counter() - t0) * 1000.0


def bench_callbacks(db_path: Path, n_calls: int = 30) -> list[dict]:
    """Time each explorer callback ``n_calls`` times over different trips; returns one row per callback."""
    trips = run_query(db_path, "select vehicle_id, vehicle_id || '/' || trip_id as k, n_samples from trips order by n_samples desc", max_rows=100_000)
    keys = trips["k"].to_list()
    vehicles = list(dict.fromkeys(trips["vehicle_id"].to_list()))
    if not keys:
        raise SystemExit(f"{db_path}: no trips to explore")
    first_call_ms = _timed(lambda: explorer_outputs(db_path, keys[0], "grade"))
    colours = itertools.cycle(COLOUR_OPTIONS)
    cases = {
        "trip picked (explorer_outputs)": lambda i: explorer_outputs(db_path, keys[i % len(keys)], next(colours)),
        "vehicle picked (trip_selection)": lambda i: trip_selection(db_path, "", vehicles[i % len(vehicles)], ids.EXPLORER_VEHICLE),
        "link opened (trip_selection ?trip=)": lambda i: trip_selection(db_path, f"?trip={keys[i % len(keys)]}", None, None),
    }
    rows = []
    for name, case in cases.items():
        ms = np.array([_timed(lambda i=i, case=case: case(i)) for i in range(n_calls)])
        rows.append({"callback": name, "calls": n_calls, "p50_ms": float(np.percentile(ms, 50)), "p95_ms": float(np.percentile(ms, 95)), "max_ms": float(ms.max())})
    largest = int(trips["n_samples"].max())
    print(f"{db_path}: {len(keys)} trips, largest {largest:,} samples; first call in the process {first_call_ms:.0f} ms (not counted)")
    print(f"{'callback':40s} {'calls':>5s} {'p50 ms':>8s} {'p95 ms':>8s} {'max ms':>8s}  budget p95 {BUDGET_P95_MS:.0f} ms")
    for r in rows:
        flag = "ok" if r["p95_ms"] <= BUDGET_P95_MS else "OVER"
        print(f"{r['callback']:40s} {r['calls']:5d} {r['p50_ms']:8.1f} {r['p95_ms']:8.1f} {r['max_ms']:8.1f}  {flag}")
    return rows


def build_fleet(root: Path, sample_rate_hz: float, n_vehicles: int, trips_per_vehicle: int, trip_minutes: tuple[float, float], seed: int) -> Path:
    """Simulate, ingest, fit and diagnose a small fleet; returns the database path."""
    from pipeline import run
    from pipeline.diagnose.report import markdown_summary, report_dict, store_report
    from pipeline.diagnose.run import diagnose
    from pipeline.models.fit import fit
    from pipeline.simulate import SimulationConfig, simulate_fleet

    cfg = SimulationConfig(seed=seed, n_vehicles=n_vehicles, trips_per_vehicle=trips_per_vehicle, sample_rate_hz=sample_rate_hz, trip_minutes=trip_minutes, formats=("parquet",))
    t0 = time.perf_counter()
    sim = simulate_fleet(root / "fleet", cfg)
    db = root / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    fit(db)
    d = diagnose(db)
    store_report(db, d, report_dict(d), markdown_summary(d))
    print(f"built {db} ({n_vehicles} x {trips_per_vehicle} trips at {sample_rate_hz:g} Hz) in {time.perf_counter() - t0:.0f} s")
    return db


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--db", type=Path, help="an existing database instead of the simulated fleets")
    ap.add_argument("--calls", type=int, default=30)
    args = ap.parse_args()
    if args.db:
        bench_callbacks(args.db, args.calls)
        return
    with tempfile.TemporaryDirectory() as tmp:
        # 1 Hz trips of up to ~2 h (7 200 samples), and a second fleet at 10 Hz (~2 h, ~60 000-72 000 samples)
        db_1hz = build_fleet(Path(tmp) / "hz1", 1.0, 3, 6, (30.0, 120.0), seed=11)
        db_10hz = build_fleet(Path(tmp) / "hz10", 10.0, 1, 2, (100.0, 120.0), seed=12)
        for db in (db_1hz, db_10hz):
            bench_callbacks(db, args.calls)


if __name__ == "__main__":
    main()

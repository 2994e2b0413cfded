"""How long `evpipe diagnose` takes: 40 trips at 1 Hz (target < 30 s) and at 10 Hz (target < 2 min) on this machine.

Run: ``make bench-diagnosis-speed`` or ``python -m benchmarks.bench_diagnosis_speed [--rates 1 10]``.
Simulates a 4-vehicle x 10-trip fleet with a concealed heater load (so the
diagnosis has something to select and model), ingests and fits it (not
timed), then times ``diagnose`` end to end (reading, candidate terms,
cross-validated selection, intervals, report) and storing the report.
The fleet's total driving time is printed, so the figure can be scaled to
the issue's "40 trips of 30 minutes". Prints a table; not part of the suite.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from pipeline import run
from pipeline.diagnose.report import markdown_summary, report_dict, store_report
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit
from pipeline.simulate import SimulationConfig, simulate_fleet
from pipeline.store.query import run_query

TARGET_S = {1.0: 30.0, 10.0: 120.0}


def bench(rate_hz: float, tmp: Path, seed: int = 1) -> dict:
    sim = simulate_fleet(tmp / "fleet", SimulationConfig(seed=seed, n_vehicles=4, trips_per_vehicle=10, sample_rate_hz=rate_hz, conceal=("auxiliary_load",)))
    db = tmp / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    fit(db)
    n_trips, n_samples, hours = run_query(db, "select count(*), sum(n_samples), sum(driving_time_s) / 3600 from trips").row(0)
    t0 = time.perf_counter()
    d = diagnose(db)
    t_diag = time.perf_counter() - t0
    t0 = time.perf_counter()
    store_report(db, d, report_dict(d), markdown_summary(d))
    t_store = time.perf_counter() - t0
    # scale to 40 trips x 30 min: diagnosis cost is linear in samples
    per_40x30 = (t_diag + t_store) * (40 * 0.5) / hours
    return {
        "rate_hz": rate_hz, "trips": n_trips, "samples": n_samples, "hours": hours, "diagnose_s": t_diag, "store_s": t_store,
        "scaled_s": per_40x30, "findings": ", ".join(f.effect for f in d.findings) or "none",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rates", nargs="+", type=float, default=[1.0, 10.0])
    args = ap.parse_args()
    rows = []
    for rate in args.rates:
        with tempfile.TemporaryDirectory(prefix="evpipe-diag-speed-") as tmp:
            rows.append(bench(rate, Path(tmp)))
    print(f"\nDiagnosis time on {len(os.sched_getaffinity(0))} cores (load average {os.getloadavg()[0]:.1f}):")
    print(f"{'rate':>6} {'trips':>6} {'samples':>10} {'driving h':>10} {'diagnose s':>11} {'store s':>8} {'40x30min s':>11} {'target s':>9}  findings")
    for r in rows:
        target = TARGET_S.get(r["rate_hz"], float("nan"))
        print(
            f"{r['rate_hz']:>5g}Hz {r['trips']:>6} {r['samples']:>10,} {r['hours']:>10.1f} {r['diagnose_s']:>11.1f} {r['store_s']:>8.1f} "
            f"{r['scaled_s']:>11.1f} {target:>9.0f}  {r['findings']}"
        )


if __name__ == "__main__":
    main()

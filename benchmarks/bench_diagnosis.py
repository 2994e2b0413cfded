"""The diagnosis matrix: every concealed effect, then the two-effect PAIRS, x seeds: detected or not, rank, parameter error, MAPE.

Run: ``make bench-diagnosis`` or ``python -m benchmarks.bench_diagnosis --seeds 1 2 3``.
Each cell simulates a fleet with the effect concealed, ingests, fits,
diagnoses, and compares with the answer key (``concealed.json``). MAPE before
and after is measured on the trips logged without battery data (never fitted
on) against the simulator's true energy. Prints a table; not part of the suite.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import polars as pl

from pipeline import run
from pipeline.diagnose.report import report_dict
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit
from pipeline.simulate import SimulationConfig, simulate_fleet
from pipeline.store.query import run_query

EFFECTS = (
    "none", "regen_low_speed_cutoff", "regen_soc_limit", "regen_power_limit", "auxiliary_load", "air_density",
    "rolling_temperature", "rolling_speed", "rolling_surface", "rotational_inertia", "powertrain_loss", "wheel_slip",
    "payload_mass", "wind",
)
# Two effects at once (``a+b``): the "two-effect fleets yield both", and the confusable pairs
# of physics_catalogue.md / the issue, whose members the diagnosis must tell apart or say it cannot.
PAIRS = (
    "air_density+rolling_temperature", "payload_mass+rotational_inertia", "auxiliary_load+rolling_temperature",
    "rolling_speed+air_density", "regen_low_speed_cutoff+regen_power_limit", "powertrain_loss+auxiliary_load",
    "wind+regen_soc_limit", "rolling_surface+payload_mass",
)
SCALAR_KEYS = {
    "regen_low_speed_cutoff": "cutoff_speed_kmh", "regen_soc_limit": "soc_threshold_pct", "regen_power_limit": "max_regen_power_kw",
    "auxiliary_load": "aux_power_w_at_0c", "rotational_inertia": "mass_factor", "rolling_temperature": "cr_at_0c",
    "air_density": "rho_kg_m3_at_0c", "rolling_speed": "speed_coefficient_per_kmh", "powertrain_loss": "speed_w_per_mps",
}
# the key's names where they differ; it states rho at 500 m, the fleets' altitude
TRUTH_KEYS = {"air_density": "air_density_kg_m3_at_0c_500m", "powertrain_loss": "speed_loss_w_per_mps"}


def true_energy_no_battery(sim, db) -> pl.DataFrame:
    truth = pl.read_parquet(sim.truth_dir / "truth_samples.parquet").select("vehicle_id", "trip_id", "timestamp", "true_battery_power_w")
    logged = run_query(db, "select s.vehicle_id, s.trip_id, s.timestamp, s.dt_s from samples s join trips t using (vehicle_id, trip_id) where not t.has_battery_data", max_rows=10**8)
    return logged.join(truth, on=["vehicle_id", "trip_id", "timestamp"]).group_by("vehicle_id", "trip_id").agg(((pl.col("true_battery_power_w") * pl.col("dt_s")).sum() / 3.6e6).alias("true_kwh"))


def cell(effect: str, seed: int, tmp: Path, n_vehicles: int, trips: int) -> dict:
    cfg = SimulationConfig(seed=seed, n_vehicles=n_vehicles, trips_per_vehicle=trips, conceal=() if effect == "none" else tuple(effect.split("+")))
    sim = simulate_fleet(tmp / f"{effect}_{seed}", cfg)
    db = tmp / f"{effect}_{seed}.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    fit(db)
    t0 = time.perf_counter()
    d = diagnose(db)
    t_diag = time.perf_counter() - t0
    rep = report_dict(d)
    key = json.loads((sim.truth_dir / "concealed.json").read_text())["effects"]
    names = [f["effect"] for f in rep["findings"]]
    truth_e = true_energy_no_battery(sim, db)
    pred = pl.DataFrame(d.trip_rows).join(truth_e, on=["vehicle_id", "trip_id"])
    mape = {m: float(((pred.filter(pl.col("model") == m)["energy_kwh_predicted"] / pred.filter(pl.col("model") == m)["true_kwh"] - 1).abs() * 100).mean()) for m in ("baseline", "diagnosed")}
    row = {"effect": effect, "seed": seed, "findings": ",".join(names) or "-", "detected": None, "rank": None, "param_err": None, "in_ci": None, "mape_before": mape["baseline"], "mape_after": mape["diagnosed"], "seconds": t_diag}
    if effect == "none":
        row["detected"] = not names
        return row
    wanted = effect.split("+")
    row["detected"] = all(w in names for w in wanted)
    # or where not named, said to be indistinguishable from one that is (a confusable pair)
    told = {a for f in rep["findings"] for a in f["evidence"].get("indistinguishable_from") or []}
    row["named_or_said"] = all(w in names or w in told for w in wanted)
    if told:
        row["findings"] += f" (indistinguishable: {','.join(sorted(told))})"
    row["rank"] = names.index(wanted[0]) + 1 if wanted[0] in names else None
    # every concealed effect's parameter (a two-effect fleet checks both)
    errs, cis = [], []
    for w in wanted:
        k = SCALAR_KEYS.get(w)
        if not (k and w in names):
            continue
        f = rep["findings"][names.index(w)]
        got = f["parameters"].get(k)
        true = next(e for e in key if e["effect"] == w)["parameters"].get(TRUTH_KEYS.get(w, k))
        if got is not None and true:
            errs.append(f"{got:.4g} vs {true:.4g}")
            ci = f["evidence"].get("intervals_95pct", {}).get(k)
            if ci is not None:
                cis.append(bool(ci[0] <= true <= ci[1]))
    if errs:
        row["param_err"] = "; ".join(errs)
        row["in_ci"] = all(cis) if cis else None
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--effects", nargs="+", default=[*EFFECTS, *PAIRS], help="effect ids, or a+b for two at once (default: every effect, then PAIRS)")
    ap.add_argument("--vehicles", type=int, default=4)
    ap.add_argument("--trips", type=int, default=10)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for e in args.effects:
            for s in args.seeds:
                r = cell(e, s, Path(tmp), args.vehicles, args.trips)
                rows.append(r)
                print(f"{r['effect']:<24} seed {r['seed']:<3} detected {str(r['detected']):<5} rank {str(r['rank']):<4} param {str(r['param_err']):<24} in 95 % CI {str(r['in_ci']):<5} MAPE {r['mape_before']:6.2f} -> {r['mape_after']:6.2f} %  findings {r['findings']}  ({r['seconds']:.1f} s)", flush=True)
    det = np.mean([bool(r["detected"]) for r in rows])
    print(f"detected {det * 100:.0f} % of {len(rows)} cells")
    said = [r for r in rows if not r["detected"] and r.get("named_or_said")]
    if said:
        cells = ", ".join(f"{r['effect']} seed {r['seed']}" for r in said)
        print(f"of the others, {len(said)} named one effect and said the other cannot be told apart from it: {cells}")
    cov = [r["in_ci"] for r in rows if r["in_ci"] is not None]
    if cov:
        print(f"true parameter inside the 95 % interval in {sum(cov)} of {len(cov)} cells with an interval")


if __name__ == "__main__":
    main()

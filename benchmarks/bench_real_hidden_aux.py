"""Real data, heater power hidden: does the diagnosis recover `auxiliary_load` from battery power alone?

Run: ``make bench-real-aux`` or ``python -m benchmarks.bench_real_hidden_aux``.
Reads the BMW i3 set (``../shared/real_data/bmw_i3_tum``, measured heating +
air-conditioning power), writes it in the native format with ``aux_power_w``
emptied, ingests, fits and diagnoses, and compares the auxiliary power the
diagnosis recovers (the climate term of ``auxiliary_load`` above the
constant load, from a finding or, when the evidence does not reach
acceptance, from the closest not-accepted candidate) with the hidden measurement, trip by
trip. Prints a table; not part of the suite.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import polars as pl

from pipeline import run
from pipeline.diagnose.report import markdown_summary
from pipeline.diagnose.run import diagnose
from pipeline.diagnose.terms import _aux_w
from pipeline.ingest.adapters import get_adapter
from pipeline.models.fit import fit
from pipeline.store.query import run_query

DATA = Path(__file__).resolve().parents[2] / "shared" / "real_data" / "bmw_i3_tum"


def aux_extra_w(temp_c: float, p: dict, warm_share: float = 0.0) -> float:
    """The `auxiliary_load` term above the constant load (pipeline/diagnose/terms.py), as a trip mean.

    ``warm_share``: the trip's mean of exp(-t / warmup_time_constant_s), the heater start-up
    term's weight over the trip (the hidden channel's trip mean holds the start-up draw too).
    """
    heating = max(p["heating_below_c"] - temp_c, 0.0)
    return _aux_w(p, (p["heating_below_c"], p["cooling_above_c"]), temp_c) + (p.get("warmup_w_per_k") or 0.0) * warm_share * heating


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DATA)
    args = ap.parse_args()
    adapter = get_adapter("bmw-i3-tum")
    with tempfile.TemporaryDirectory(prefix="evpipe-hidden-aux-") as tmp:
        out = Path(tmp) / "hidden"
        out.mkdir()
        truth = []
        for f in adapter.discover(args.data):
            frame = adapter.read_file(f)
            truth.append(frame.select("trip_id", "aux_power_w", "ambient_temp_c", "timestamp"))
            frame.with_columns(pl.lit(None, pl.Float64).alias("aux_power_w")).write_parquet(out / f"{f.stem}.parquet")
        adapter.read_vehicles(args.data).write_csv(out / "vehicles.csv")
        db = Path(tmp) / "hidden.duckdb"
        run.ingest(out, db, progress=False)
        fit(db)
        d = diagnose(db, dataset="bmw_i3_tum, aux_power_w hidden")
        const_w = run_query(db, "select avg(value) from vehicle_parameters where parameter = 'auxiliary_power_w'").item()
    finding = next((f for f in d.findings if f.effect == "auxiliary_load"), None)
    near = next((m for m in d.near_misses if m["effect"] == "auxiliary_load"), None)
    params = finding.parameters if finding else (near["parameters_if_accepted"] if near else None)
    source = "finding" if finding else ("closest candidate, not accepted" if near else "not found")
    tau = (params or {}).get("warmup_time_constant_s") or 300.0
    per = (
        pl.concat(truth)
        .with_columns(((pl.col("timestamp") - pl.col("timestamp").min().over("trip_id")).dt.total_milliseconds() / 1000.0).alias("t_s"))
        .group_by("trip_id")
        .agg(pl.col("aux_power_w").mean().alias("measured_w"), pl.col("ambient_temp_c").mean().alias("temp_c"), (-pl.col("t_s") / tau).exp().mean().alias("warm_share"))
        .sort("trip_id")
    )
    print(markdown_summary(d))
    refit = params.get("constant_aux_power_w_refit") if params else None
    print(f"\nauxiliary_load: {source}; constant auxiliary load identified by `fit` {const_w:.0f} W (it holds the mean heater power),"
          f" re-fitted jointly with the climate term {refit if refit is not None else float('nan'):.0f} W")
    # The hidden channel is heating + air conditioning only; the car's other loads (electronics,
    # pumps: 440-760 W at standstill on this car) stay in the constant. The climate load the
    # diagnosis recovers is its term above the re-fitted constant, zero in its dead band.
    print(f"{'trip':10} {'temp C':>7} {'measured W':>11} {'recovered W':>12} {'error W':>8}")
    errs = []
    for trip, measured, temp, warm_share in per.iter_rows():
        rec = aux_extra_w(temp, params, warm_share) if params else 0.0
        errs.append(rec - measured)
        print(f"{trip:10} {temp:>7.1f} {measured:>11.0f} {rec:>12.0f} {rec - measured:>+8.0f}")
    mae = sum(abs(e) for e in errs) / len(errs)
    print(f"mean absolute error {mae:.0f} W against a mean measured load of {per['measured_w'].mean():.0f} W")


if __name__ == "__main__":
    main()

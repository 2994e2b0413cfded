"""Throughput and memory of the pipeline, per stage and end to end, against a pandas + scipy reference.

Run: ``make bench`` (1 M samples) or
``python -m benchmarks.bench_pipeline --sizes 1e6 1e7 5e7 --formats parquet csv``.
Prints tables; not part of the test suite. For each fleet size (synthetic
fleets from ``evpipe simulate``, re-written all as Parquet with the contract's column
types or all as CSV as the simulator writes it, see ``make_fleet``):

- per stage (parse, clean, derive, store = samples Parquet) samples/s,
  timed in-process over every file; fit and diagnose timed by running them;
- end to end ``evpipe ingest`` in a child process (``local`` and
  ``processes`` executors), wall time, CPU time (``os.wait4``) and peak
  resident memory of the process tree (``/proc`` VmHWM);
- the reference (``benchmarks/reference_pandas.py``) on the same files, in a
  child process, and two ratios reference wall time / evpipe wall time:
  ``local`` against the reference, one process each (the like-for-like
  figure), and the ``processes`` pool (``--workers`` processes) against the
  reference's one process;
- the scaling exponent of ingest time between the smallest and largest size
  (1.0 = linear).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import polars as pl

from pipeline.schema import CONTRACT_SAMPLE_COLUMNS
from pipeline.simulate import SimulationConfig, simulate_fleet
from pipeline.simulate.writer import CSV_TIMESTAMP_FORMAT

SAMPLES_PER_TRIP = 1350  # about the simulator's mean trip at 1 Hz


SIM_CHUNK_SAMPLES = 10_000_000
"""Most samples simulated in one ``simulate_fleet`` call. The simulator holds every trip of a call in
memory (about 0.65 GB per million samples, 6.5 GB peak at 10 M), so 50 M in one call needs over
30 GB; larger fleets are simulated in chunks of at most this size (see ``make_fleet``)."""


CSV_TIMESTAMP_PARSE = CSV_TIMESTAMP_FORMAT.replace("%.3f", "%.f")
"""The simulator's CSV timestamps, ``2026-03-01T08:00:00.100Z``, read back with any fraction."""


def typed_log(frame: pl.DataFrame, path: Path) -> pl.DataFrame:
    """A log in the contract's types (``CONTRACT_SAMPLE_COLUMNS``), as a Parquet export holds it.

    ``frame`` is a simulator file as read: typed (its Parquet) or every column text (its CSV).
    Text becomes a UTC timestamp or a float; the simulator's CSV-only bad rows (``speed_kmh``
    "ERR", an empty timestamp) become nulls, which a typed column can hold and both the pipeline
    and the reference drop. Any other value that would not convert raises, so that no data is
    lost silently.
    """
    exprs = {}
    for name, dtype in CONTRACT_SAMPLE_COLUMNS.items():
        if name not in frame.columns or frame.schema[name] == dtype:
            continue
        if frame.schema[name] != pl.String:
            raise ValueError(f"{path}: {name} is {frame.schema[name]}, neither text nor the contract's {dtype}")
        if isinstance(dtype, pl.Datetime):
            exprs[name] = pl.col(name).str.to_datetime(CSV_TIMESTAMP_PARSE, time_unit=dtype.time_unit, time_zone=dtype.time_zone, strict=False)
        else:
            exprs[name] = pl.col(name).cast(dtype, strict=False)
    if not exprs:
        return frame
    lost = frame.select(pl.col(name).filter(pl.col(name).is_not_null() & e.is_null()).unique().implode() for name, e in exprs.items())
    for name in lost.columns:
        values = set(lost[name][0].to_list())
        if values - {"ERR"} or (values and name != "speed_kmh"):
            raise ValueError(f"{path}: {name} values {sorted(values)[:5]} do not convert to {CONTRACT_SAMPLE_COLUMNS[name]}")
    return frame.with_columns(e.alias(name) for name, e in exprs.items())


def csv_log(frame: pl.DataFrame) -> pl.DataFrame:
    """A log to write as CSV as the simulator does: text as read, timestamps in ``CSV_TIMESTAMP_FORMAT``."""
    return frame.with_columns(pl.col(c).dt.strftime(CSV_TIMESTAMP_FORMAT) for c, t in frame.schema.items() if isinstance(t, pl.Datetime))


def make_fleet(root: Path, n_samples: int, fmt: str, seed: int = 3) -> tuple[Path, int]:
    """A synthetic fleet of about ``n_samples`` samples, every file in ``fmt`` (parquet | csv).

    Up to ``SIM_CHUNK_SAMPLES`` one simulated fleet. Beyond, the same number of trips in
    several simulated fleets (seeds ``seed``, ``seed + 1``, ...), each fleet's vehicle ids
    prefixed ``C<k>-`` so that the vehicles (and their trips) stay distinct, one merged
    ``vehicles.csv``.

    The simulator writes a third of its files each as CSV, CSV.gz and Parquet. For ``parquet``
    the CSV files are converted to the contract's types (``typed_log``), as a real Parquet
    export holds them: written as they were read (every column text) they made two thirds of
    the "Parquet" fleet text to parse. For ``csv`` the CSV files are written back as read
    (text) and the Parquet files with the simulator's CSV timestamps (``...T08:00:00.100Z``).
    """
    n_vehicles = max(2, min(100, round(math.sqrt(n_samples / SAMPLES_PER_TRIP))))
    trips = max(1, round(n_samples / (n_vehicles * SAMPLES_PER_TRIP)))
    n_chunks = max(1, math.ceil(n_vehicles * trips * SAMPLES_PER_TRIP / SIM_CHUNK_SAMPLES))
    chunk_trips = [trips // n_chunks + (1 if k < trips % n_chunks else 0) for k in range(n_chunks)]
    out = root / fmt
    out.mkdir(parents=True, exist_ok=True)
    total, vehicle_tables = 0, []
    for k, trips_k in enumerate(chunk_trips):
        sim = simulate_fleet(root / "sim", SimulationConfig(seed=seed + k, n_vehicles=n_vehicles, trips_per_vehicle=trips_k), overwrite=True)
        prefix = f"C{k}-" if n_chunks > 1 else ""
        for f in sim.files:
            frame = pl.read_parquet(f) if f.suffix == ".parquet" else pl.read_csv(f, infer_schema_length=0)
            if prefix:
                frame = frame.with_columns(pl.concat_str([pl.lit(prefix), pl.col("vehicle_id")]).alias("vehicle_id"))
            target = out / prefix.rstrip("-") / f.relative_to(sim.out_dir)
            target = target.with_name(target.name.split(".")[0] + (".parquet" if fmt == "parquet" else ".csv"))
            target.parent.mkdir(parents=True, exist_ok=True)
            if fmt == "parquet":
                # the simulator's own settings (pipeline/simulate/writer.py)
                typed_log(frame, f).write_parquet(target, compression="zstd", statistics=True)
            else:
                csv_log(frame).write_csv(target)
        total += sim.n_samples
        if not prefix:
            (out / "vehicles.csv").write_bytes((sim.out_dir / "vehicles.csv").read_bytes())
        else:
            table = pl.read_csv(sim.out_dir / "vehicles.csv", infer_schema_length=0)
            vehicle_tables.append(table.with_columns(pl.concat_str([pl.lit(prefix), pl.col("vehicle_id")]).alias("vehicle_id")))
    if vehicle_tables:
        pl.concat(vehicle_tables).write_csv(out / "vehicles.csv")
    return out, total


def stage_profile(source: Path, work: Path) -> dict[str, float]:
    """Seconds per ingest stage over every file, in this process (local executor)."""
    from pipeline.clean.trip import TripRejected, clean_trip
    from pipeline.derive.trip import derive_trip, summarise_trip
    from pipeline.ingest import native
    from pipeline.ingest.hashing import trip_content_hash
    from pipeline.ingest.trips import split_trips
    from pipeline.store.sample_files import write_samples

    t = dict.fromkeys(("parse", "hash", "clean", "derive", "store"), 0.0)
    folder = work / "stage.samples"
    for path in native.discover(source):
        t0 = time.perf_counter()
        try:
            frame, _ = native.read_file(path)
        except native.QuarantineError:
            continue
        parts = split_trips(frame)
        t1 = time.perf_counter()
        t["parse"] += t1 - t0
        for vid, tid, rows in parts:
            t0 = time.perf_counter()
            h = trip_content_hash(rows)
            t1 = time.perf_counter()
            try:
                cleaned = clean_trip(rows)
            except TripRejected:
                continue
            t2 = time.perf_counter()
            derived = derive_trip(cleaned.frame)
            summarise_trip(derived, cleaned.has_battery_data, cleaned.sample_rate_hz)
            t3 = time.perf_counter()
            write_samples(folder, derived.frame, vid, tid, h)
            t4 = time.perf_counter()
            t["hash"] += t1 - t0
            t["clean"] += t2 - t1
            t["derive"] += t3 - t2
            t["store"] += t4 - t3
    return t


def _tree_hwm_kb(root_pid: int) -> int:
    """Sum of VmHWM (peak resident set) over ``root_pid`` and its live descendants [kB], from /proc.

    VmHWM belongs to the process image after exec, unlike ``ru_maxrss`` which
    a child inherits from the (large) benchmark process that forked it.
    """
    parents: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parents[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    tree, frontier = {root_pid}, [root_pid]
    while frontier:
        kids = [p for p, pp in parents.items() if pp in frontier and p not in tree]
        tree.update(kids)
        frontier = kids
    total = 0
    for pid in tree:
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    total += int(line.split()[1])
        except OSError:
            continue
    return total


def timed_child(argv: list[str]) -> tuple[float, float, int, float]:
    """(wall s, peak resident memory of the child's process tree MB, exit code, CPU s) of a command.

    CPU s is user + system time of the child and of the processes it waited for (a pool's
    workers), from ``os.wait4``: on a shared machine it says how much of the cores a run got.
    """
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    peak_kb = 0
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        peak_kb = max(peak_kb, _tree_hwm_kb(proc.pid))
        time.sleep(0.25)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    return wall, peak_kb / 1024, proc.returncode, usage.ru_utime + usage.ru_stime


def _evpipe(*args: str) -> list[str]:
    return [sys.executable, "-m", "pipeline.cli", *args]


def _reference_cmd(source: Path, db: Path) -> list[str]:
    code = (
        "import sys; from pathlib import Path; from benchmarks.reference_pandas import ingest_reference; "
        "from pipeline.ingest.native import discover; "
        f"print(ingest_reference(discover(Path({str(source)!r})), Path({str(db)!r})))"
    )
    return [sys.executable, "-c", code]


def bench_size(n_target: int, fmt: str, work: Path, workers: int, with_models: bool, with_stages: bool = True) -> dict:
    source, n = make_fleet(work, n_target, fmt)
    row: dict = {"samples": n, "format": fmt}
    stages = stage_profile(source, work) if with_stages else {}
    for k in ("parse", "hash", "clean", "derive", "store"):
        v = stages.get(k)
        row[f"{k}_msps"] = n / v / 1e6 if v else float("nan")
    db = work / "local.duckdb"
    row["ingest_s"], row["ingest_peak_mb"], _, row["ingest_cpu_s"] = timed_child(
        _evpipe("ingest", str(source), "--db", str(db), "--no-progress", "--executor", "local")
    )
    dbp = work / "procs.duckdb"
    row["ingest_procs_s"], row["ingest_procs_peak_mb"], _, row["ingest_procs_cpu_s"] = timed_child(
        _evpipe("ingest", str(source), "--db", str(dbp), "--no-progress", "--executor", "processes", "--workers", str(workers))
    )
    ref_db = work / "reference.duckdb"
    # A reference that stops early (an exception) would be timed as if it had finished: keep its exit code.
    row["reference_s"], row["reference_peak_mb"], row["reference_rc"], row["reference_cpu_s"] = timed_child(_reference_cmd(source, ref_db))
    if with_models:
        row["fit_s"], row["fit_peak_mb"], _, _ = timed_child(_evpipe("fit", "--db", str(db)))
        row["diagnose_s"], row["diagnose_peak_mb"], _, _ = timed_child(_evpipe("diagnose", "--db", str(db)))
    return row


def _fmt(x) -> str:
    if isinstance(x, float):
        return "nan" if math.isnan(x) else (f"{x:,.3f}" if abs(x) < 10 else f"{x:,.0f}")
    return str(x)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e6], help="fleet sizes in samples (default 1e6)")
    ap.add_argument("--formats", nargs="+", choices=["parquet", "csv"], default=["parquet", "csv"])
    ap.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--no-models", action="store_true", help="skip fit and diagnose")
    ap.add_argument(
        "--stages-max", type=float, default=1e7,
        help="profile stages in-process only for fleets up to this many samples (default 1e7; per-stage rates do not depend on fleet size, and the profile costs as long as an ingest)",
    )
    args = ap.parse_args()

    rows = []
    for fmt in args.formats:
        for size in args.sizes:
            with tempfile.TemporaryDirectory(prefix="evpipe-bench-") as tmp:
                print(f"... {fmt}, {size:,.0f} samples", file=sys.stderr, flush=True)
                rows.append(bench_size(int(size), fmt, Path(tmp), args.workers, not args.no_models and size <= 2e6, size <= args.stages_max))

    print("\nPer stage, in-process (million samples per second):")
    print(f"{'format':8} {'samples':>11} {'parse':>7} {'hash':>7} {'clean':>7} {'derive':>7} {'store':>7}")
    for r in rows:
        print(f"{r['format']:8} {r['samples']:>11,} " + " ".join(f"{_fmt(r[k + '_msps']):>7}" for k in ("parse", "hash", "clean", "derive", "store")))

    print(f"\nEnd to end (wall s, samples/s, peak memory MB; 'procs' = a pool of {args.workers} worker processes):")
    print(f"{'format':8} {'samples':>11} {'local s':>8} {'local/s':>10} {'MB':>6} {'procs s':>8} {'procs/s':>10} {'MB':>6} {'pandas s':>9} {'MB':>6}")
    for r in rows:
        print(
            f"{r['format']:8} {r['samples']:>11,} {r['ingest_s']:>8.1f} {r['samples'] / r['ingest_s']:>10,.0f} {r['ingest_peak_mb']:>6.0f} "
            f"{r['ingest_procs_s']:>8.1f} {r['samples'] / r['ingest_procs_s']:>10,.0f} {r['ingest_procs_peak_mb']:>6.0f} "
            f"{r['reference_s']:>9.1f} {r['reference_peak_mb']:>6.0f}"
        )

    # The pandas reference is one process. The like-for-like ratio is the local executor's (one
    # process too); the pool's uses more cores than the reference and is labelled so.
    print("\nAgainst the pandas reference (its wall s / evpipe's; > 1 = evpipe faster; target >= 10x); CPU s = user + system:")
    print(f"{'format':8} {'samples':>11} {'local vs ref, 1 process each':>29} {f'pool vs ref, {args.workers} processes vs 1':>31} {'CPU s local':>12} {'procs':>7} {'pandas':>7}")
    for r in rows:
        if r["reference_rc"] == 0:
            ratios = f"{r['reference_s'] / r['ingest_s']:>28.2f}x {r['reference_s'] / r['ingest_procs_s']:>30.2f}x"
        else:
            ratios = f"{'failed (reference exit ' + str(r['reference_rc']) + '): no ratio':>60}"
        print(f"{r['format']:8} {r['samples']:>11,} {ratios} {r['ingest_cpu_s']:>12.1f} {r['ingest_procs_cpu_s']:>7.1f} {r['reference_cpu_s']:>7.1f}")
    models = [r for r in rows if "fit_s" in r]
    if models:
        print("\nModels (wall s, samples/s, peak MB):")
        for r in models:
            print(
                f"{r['format']:8} {r['samples']:>11,}  fit {r['fit_s']:.1f} s ({r['samples'] / r['fit_s']:,.0f}/s, {r['fit_peak_mb']:.0f} MB)"
                f"  diagnose {r['diagnose_s']:.1f} s ({r['samples'] / r['diagnose_s']:,.0f}/s, {r['diagnose_peak_mb']:.0f} MB)"
            )
    for fmt in args.formats:
        rs = sorted((r for r in rows if r["format"] == fmt), key=lambda r: r["samples"])
        if len(rs) >= 2 and rs[-1]["samples"] > rs[0]["samples"]:
            k = math.log(rs[-1]["ingest_s"] / rs[0]["ingest_s"]) / math.log(rs[-1]["samples"] / rs[0]["samples"])
            print(f"\nScaling exponent of ingest time ({fmt}, {rs[0]['samples']:,} -> {rs[-1]['samples']:,} samples): {k:.2f} (1.00 = linear)")
    print("\nTargets (issue 6): >= 10x the reference; >= 2 M samples/s end to end from Parquet on 2 cores; < 4 GB peak at 50 M samples.")


if __name__ == "__main__":
    main()

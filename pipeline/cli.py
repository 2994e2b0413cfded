"""The `evpipe` command line: the people-facing side of the pipeline."""

from __future__ import annotations

import argparse
import logging
import re
import sys
from pathlib import Path

DEFAULT_DB = "evpipe.duckdb"


def parse_duration_s(text: str) -> float:
    """'15m' -> 900.0; accepts s, m, h suffixes or plain seconds."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smh]?)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"not a duration: {text!r} (use e.g. 90s, 15m, 1h)")
    return float(m.group(1)) * {"": 1, "s": 1, "m": 60, "h": 3600}[m.group(2)]


def _cmd_ingest(args) -> int:
    from pipeline import run
    from pipeline.ingest.adapters import ADAPTERS
    from pipeline.parallel import ExecutorConfig
    from pipeline.store.db import DatabaseLocked

    try:
        executor = ExecutorConfig(args.executor, args.workers, args.scheduler)
    except ValueError as exc:
        print(f"evpipe ingest: {exc}", file=sys.stderr)
        return 2
    if args.source != "native" and args.source not in ADAPTERS:
        print(f"evpipe ingest: --source {args.source!r}: not a known input format; use native or one of {', '.join(sorted(ADAPTERS))}", file=sys.stderr)
        return 2
    if args.watch:
        if args.every < 1.0:
            print(f"evpipe ingest: --every {args.every:g} s: use at least 1 s between rounds", file=sys.stderr)
            return 2
        import signal

        got = []

        def _stop(signum, _frame):  # a service manager stops with SIGTERM: end as Ctrl-C does
            got.append(signum)
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, _stop)
        try:
            return run.watch(
                Path(args.source_dir), Path(args.db), args.every, source=args.source, lock_timeout_s=args.lock_timeout, max_runs=args.max_runs,
                executor=executor, batch_files=args.batch_files, retry_quarantined=args.retry_quarantined,
            )
        except KeyboardInterrupt:
            # an interrupted batch was never published: the database is the last whole batch
            print("evpipe ingest: stopped" + (" (SIGTERM)" if got else ""), file=sys.stderr)
            return 143 if got else 130
        except (FileNotFoundError, ValueError, run.IngestFailed) as exc:
            print(f"evpipe ingest: {exc}", file=sys.stderr)
            return run.EXIT_FAILED
    try:
        summary = run.ingest(
            Path(args.source_dir),
            Path(args.db),
            source=args.source,
            lock_timeout_s=args.lock_timeout,
            batch_files=args.batch_files,
            progress=None if not args.no_progress else False,
            executor=executor,
            retry_quarantined=args.retry_quarantined,
        )
    except DatabaseLocked as exc:
        print(f"evpipe ingest: {exc}", file=sys.stderr)
        return run.EXIT_LOCKED
    except (FileNotFoundError, ValueError, run.IngestFailed) as exc:
        print(f"evpipe ingest: {exc}", file=sys.stderr)
        return run.EXIT_FAILED
    print(run.format_summary(summary, Path(args.db)))
    guess = _matching_source(Path(args.source_dir), args.source) if (summary.files_seen == 0 or summary.files_quarantined) else None
    if summary.files_seen == 0:
        hint = "*.csv, *.csv.gz and *.parquet trip logs" if args.source == "native" else f"the files the {args.source} adapter reads"
        level = "error" if summary.files_unread else "warning"
        print(f"evpipe ingest: {level}: no trip-log file found under {args.source_dir} (looked for {hint}"
              + (f"; {summary.files_unread} other files are there" if summary.files_unread else "") + "; "
              + (f"these files look like the {guess} data set: pass --source {guess})" if guess else "is --source right?)"), file=sys.stderr)
    elif guess:
        print(f"evpipe ingest: hint: the quarantined files look like the {guess} data set: pass --source {guess}", file=sys.stderr)
    return summary.exit_code


def _matching_source(folder: Path, source: str) -> str | None:
    """The input format (native or an adapter) that reads the first file it finds under ``folder``, if not ``source``."""
    from pipeline.ingest import native
    from pipeline.ingest.adapters import ADAPTERS

    if not folder.is_dir():
        return None
    readers = {"native": (native.discover, lambda f: native.read_file(f)[0])} | {n: (a.discover, a.read_file) for n, a in ADAPTERS.items()}
    for name, (discover, read) in readers.items():
        if name == source:
            continue
        try:
            files = discover(folder)
            if files and read(files[0]).height:
                return name
        except Exception:  # not this format
            continue
    return None


def _cmd_sql(args) -> int:
    from pipeline.store.db import database_problem
    from pipeline.store.query import format_result, run_query, table_notice

    if args.max_rows < 0:
        print("evpipe sql: --max-rows must be 0 (no limit) or more", file=sys.stderr)
        return 2
    if args.file:
        try:
            query = Path(args.file).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            print(f"evpipe sql: --file {args.file}: cannot read the query: {why}", file=sys.stderr)
            return 1
    else:
        query = args.query if args.query != "-" else sys.stdin.read()
    problem = database_problem(Path(args.db))
    if problem:
        print(f"evpipe sql: {problem}", file=sys.stderr)
        return 1
    # one row more than asked, to tell a cut result from one that just fits
    limit = args.max_rows + 1 if args.max_rows else 2**62
    try:
        frame = run_query(Path(args.db), query, max_rows=limit)
    except Exception as exc:
        print(f"evpipe sql: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    if args.max_rows and frame.height > args.max_rows:
        frame = frame.head(args.max_rows)
        print(f"evpipe sql: result cut at {args.max_rows} rows (--max-rows; 0 for no limit)", file=sys.stderr)
    sys.stdout.write(format_result(frame, args.format))
    notice = table_notice(frame, args.format)
    if notice:
        print(f"evpipe sql: {notice}", file=sys.stderr)
    return 0


def _cmd_simulate(args) -> int:
    from pipeline.simulate import SimulationConfig, simulate_fleet

    try:
        cfg = SimulationConfig(
            seed=args.seed,
            n_vehicles=args.vehicles,
            trips_per_vehicle=args.trips,
            sample_rate_hz=args.rate_hz,
            altitude_noise_m=args.altitude_noise_m,
            defects=not args.no_defects,
            conceal=args.conceal,
        )
    except ValueError as exc:
        # the config's field names, as the command line spells them
        text = str(exc)
        for field_name, flag in (("n_vehicles and trips_per_vehicle", "--vehicles and --trips"), ("sample_rate_hz", "--rate-hz"), ("altitude_noise_m", "--altitude-noise-m")):
            text = text.replace(field_name, flag)
        print(f"evpipe simulate: {text}", file=sys.stderr)
        return 2
    try:
        s = simulate_fleet(Path(args.out_dir), cfg, truth_dir=Path(args.truth_dir) if args.truth_dir else None, overwrite=args.overwrite)
    except FileExistsError as exc:
        print(f"evpipe simulate: {str(exc).replace('pass overwrite=True', 'pass --overwrite')}", file=sys.stderr)
        return 2
    concealed = ", ".join(cfg.conceal) or "none"
    print(f"wrote {s.n_trips} trips ({s.n_samples} samples) in {s.n_files} files to {s.out_dir}; truth in {s.truth_dir}; concealed: {concealed}")
    return 0


def _cmd_demo(args) -> int:
    from pipeline import run
    from pipeline.demo import demo

    return demo(Path(args.db), sample_dir=Path(args.data) if args.data else None, host=args.host, port=args.port, serve=not args.no_serve, report=print) or run.EXIT_OK


def _environment_failure(command: str, exc: Exception, db: Path) -> int:
    """Exit 1 with one line for a failure of the environment (a full disk, no permission); re-raise a bug."""
    from pipeline.run import EXIT_FAILED, failure_message
    from pipeline.store.paths import diagnosed_dir, predictions_dir

    writing = f"its per-sample model outputs ({predictions_dir(db)}" + (f" or {diagnosed_dir(db)})" if command == "diagnose" else ")")
    message = failure_message(exc, db, writing=writing)
    if message is None:
        raise exc
    logging.getLogger(__name__).debug("%s", message, exc_info=exc)
    print(f"evpipe {command}: {message}; the stored results are those of the last run that finished", file=sys.stderr)
    return EXIT_FAILED


def _cmd_fit(args) -> int:
    from pipeline.models.fit import fit
    from pipeline.store.db import DatabaseLocked, database_problem
    from pipeline.store.query import format_result

    problem = database_problem(Path(args.db))
    if problem:
        print(f"evpipe fit: {problem}", file=sys.stderr)
        return 1
    try:
        out = fit(Path(args.db), folds=args.folds, identify=args.identify, lock_timeout_s=args.lock_timeout)
    except DatabaseLocked as exc:
        print(f"evpipe fit: {exc}", file=sys.stderr)
        return 75
    except (FileNotFoundError, ValueError) as exc:
        print(f"evpipe fit: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:
        return _environment_failure("fit", exc, Path(args.db))
    print(f"fit {out.fit_id}: {out.n_trips} trips ({out.n_trips_battery} with battery data), {out.n_samples} samples, " + (f"{out.n_folds}-fold by trip" if out.n_folds > 1 else "no folds: too few trips with battery data to hold one out"))
    for w in out.warnings:
        print(f"  note: {w}")
    if out.summary is not None and out.summary.height:
        import polars as pl

        fleet = out.summary.filter(out.summary["vehicle_id"].is_null()).drop("vehicle_id", "fit_id")
        fleet = fleet.with_columns(pl.col(pl.Float64).round(3))  # for reading; the table keeps every digit
        print("held-out accuracy (trips with battery data, each predicted by models that never saw it; power_rmse_w per sample, where `evpipe diagnose` gives it of 10 s means):")
        sys.stdout.write(format_result(fleet, "table"))
    else:
        why = "no trip has battery data to compare with" if out.n_trips_battery == 0 else f"{out.n_trips_battery} trip with battery data, none to hold out (two are needed)" if out.n_trips_battery == 1 else "no held-out prediction could be scored"
        print(f"no held-out accuracy: {why}; model_summary is empty")
    return 0


def _unwritable(path: Path) -> str | None:
    """Why ``path`` cannot be written, or None; found by opening it for writing, not by looking.

    ``os.access`` on the folder passed ``/proc/out.json`` (root may write
    anywhere, says the mode) and the whole diagnosis ran before the write
    failed. An existing file is opened for appending, which leaves its content
    as it was; a new one is created and removed again.
    """
    folder = path.resolve().parent
    if not folder.is_dir():
        return f"folder {folder} does not exist"
    if path.is_dir():
        return "is a directory"
    existed = path.exists()
    try:
        with open(path, "a"):
            pass
    except OSError as exc:
        return f"cannot be written: {exc.strerror or exc}"
    if not existed:
        path.unlink(missing_ok=True)
    return None


def _cmd_diagnose(args) -> int:
    import json as _json

    from pipeline.diagnose.report import DiagnosisStale, markdown_summary, report_dict, store_report
    from pipeline.diagnose.run import diagnose
    from pipeline.store.db import DatabaseLocked, database_problem

    db = Path(args.db)
    problem = database_problem(db)
    if problem:
        print(f"evpipe diagnose: {problem}", file=sys.stderr)
        return 1
    # before the work, not after it: a report that cannot be written is found out at once
    for flag, out in (("--json", args.json), ("--markdown", args.markdown)):
        if not out:
            continue
        problem = _unwritable(Path(out))
        if problem:
            print(f"evpipe diagnose: {flag} {out}: {problem}", file=sys.stderr)
            return 2
    try:
        for attempt in (1, 2):
            d = diagnose(db, dataset=args.dataset, lock_timeout_s=args.lock_timeout)
            report = report_dict(d)
            summary = markdown_summary(d)
            try:
                store_report(db, d, report, summary, lock_timeout_s=args.lock_timeout)
                break
            except DiagnosisStale as exc:
                # an ingest or a fit published while the diagnosis ran: diagnose what is there now, once
                if attempt == 2:
                    print(f"evpipe diagnose: {exc} twice; try again when the ingestion is quiet", file=sys.stderr)
                    return 75
                print(f"evpipe diagnose: {exc}; diagnosing again", file=sys.stderr)
    except DatabaseLocked as exc:
        print(f"evpipe diagnose: {exc}", file=sys.stderr)
        return 75
    except (FileNotFoundError, ValueError) as exc:
        print(f"evpipe diagnose: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:
        return _environment_failure("diagnose", exc, db)
    try:
        if args.json:
            Path(args.json).write_text(_json.dumps(report, indent=2) + "\n")
        if args.markdown:
            Path(args.markdown).write_text(summary)
    except OSError as exc:  # the report is stored in the database all the same
        print(f"evpipe diagnose: cannot write the report file: {exc} (the report is in the database: diagnosis_runs)", file=sys.stderr)
        return 1
    print(summary)
    return 0


def _cmd_dashboard(args) -> int:
    from dashboards.app import serve

    serve(Path(args.db), host=args.host, port=args.port, debug=args.debug)
    return 0


def _cmd_checks(args) -> int:
    from pipeline.store.query import run_checks

    if not Path(args.db).exists():
        print(f"evpipe checks: {args.db}: no such database", file=sys.stderr)
        return 1
    from pipeline.store.db import DatabaseLocked

    try:
        failures = run_checks(Path(args.db))
    except DatabaseLocked as exc:
        print(f"evpipe checks: {exc}", file=sys.stderr)
        return 75
    for name, n in failures.items():
        print(f"{name}: {n} rows" if n else f"{name}: ok")
    return 1 if any(failures.values()) else 0


def _folds(text: str) -> int:
    """--folds: cross-validation needs two folds at least (one to hold out, one to fit on)."""
    try:
        folds = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if folds < 2:
        # 0, 1 or -3 ran and said "no folds: too few trips" of a fleet with many
        raise argparse.ArgumentTypeError(f"{folds}: use 2 or more (the trips are split into that many groups, each held out once)")
    return folds


def _port(text: str) -> int:
    port = int(text)
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a TCP port (1-65535)")
    return port


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="evpipe", description="EV fleet trip logs -> clean, derived trips and energy models in DuckDB, with a dashboard.")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("ingest", help="ingest trip logs (CSV, CSV.gz, Parquet) into a DuckDB database", description="Ingest every new or changed trip-log file under SOURCE into the database. Safe to run from cron: idempotent, locked, exit status 0 ok, 3 some files or trips quarantined, 75 another writer is running, 1 failure, 2 a usage error.")
    s.add_argument("source_dir", metavar="SOURCE", help="directory (scanned recursively) or one file")
    s.add_argument("--db", default=DEFAULT_DB, help=f"DuckDB file (default {DEFAULT_DB}); samples go to <name>.samples/ beside it")
    s.add_argument("--source", default="native", help="input format: native (the trip-log contract) or a real-data adapter: bmw-i3-tum, motives-gecr, peugeot-e208-carscanner, drive-cycles-fastsim")
    s.add_argument("--lock-timeout", type=float, default=0.0, metavar="SECONDS", help="wait this long for another writer before giving up (default 0: exit 75 at once)")
    s.add_argument("--watch", action="store_true", help="keep running, ingesting again every --every")
    s.add_argument("--every", type=parse_duration_s, default=900.0, metavar="DURATION", help="interval for --watch, e.g. 15m (default 15m)")
    s.add_argument("--max-runs", type=int, default=None, help=argparse.SUPPRESS)
    s.add_argument("--batch-files", type=int, default=200, help="publish after this many changed files (default 200)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")
    s.add_argument("--retry-quarantined", action="store_true", help="read quarantined files again even if unchanged (e.g. after upgrading evpipe)")
    s.add_argument("--executor", choices=["auto", "local", "processes", "dask"], default="auto", help="where the per-file stages run: auto (default: processes from 400 changed files on a machine with more than one core, else local), local (one process), processes (a pool on this machine), dask (a dask.distributed cluster)")
    s.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes for --executor processes, or of the local Dask cluster (default: one per core)")
    s.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler, e.g. tcp://10.0.0.5:8786 (default with --executor dask: a local cluster); workers must see the database folder at the same path")
    s.set_defaults(func=_cmd_ingest)

    s = sub.add_parser("sql", help="run a read-only SQL query on the results and print a table", description="Run one read-only SQL query against the database (main tables: trips, samples, vehicles, ingestion_runs, ingested_files, cleaning_events, quarantine, trip_predictions, model_summary, diagnosis_findings; 'show tables' lists them all; see sql/examples/).")
    s.add_argument("query", nargs="?", default=None, help="the query ('-' reads it from standard input)")
    s.add_argument("--file", help="read the query from a .sql file")
    s.add_argument("--db", default=DEFAULT_DB, help=f"DuckDB file (default {DEFAULT_DB})")
    s.add_argument("--format", choices=["table", "csv", "json"], default="table", help="output format (default table)")
    s.add_argument("--max-rows", type=int, default=10_000, help="stop after this many rows, saying so on stderr (default 10000; 0: no limit)")
    s.set_defaults(func=_cmd_sql)

    s = sub.add_parser("simulate", help="write a synthetic fleet in the input format, with a truth file", description="Write a synthetic fleet (several vehicle types, routes, drivers, hills, weather, sensor noise and data defects) in the trip-log format, and its truth in OUT_DIR.truth/.")
    s.add_argument("out_dir", metavar="OUT_DIR")
    s.add_argument("--seed", type=int, default=0, help="every random draw follows from it, concealed effects' parameters included (default 0)")
    s.add_argument("--vehicles", type=int, default=6, help="vehicles in the fleet (default 6)")
    s.add_argument("--trips", type=int, default=5, help="trips per vehicle (default 5)")
    s.add_argument("--rate-hz", type=float, default=1.0, help="logging rate, 0.2-10 Hz (default 1)")
    s.add_argument("--altitude-noise-m", type=float, default=3.0, help="GPS altitude noise sd [m] (default 3)")
    s.add_argument("--no-defects", action="store_true", help="clean logs (no injected defects)")
    s.add_argument("--truth-dir", default=None, help="where the truth goes (default OUT_DIR.truth beside OUT_DIR)")
    s.add_argument("--overwrite", action="store_true", help="replace OUT_DIR and the truth folder if they are not empty")
    # the ids of pipeline.simulate.effects.EFFECTS, written out so that --help needs no numpy
    # (tests/simulate/test_effects.py checks the two lists agree)
    conceal_ids = "wind, air_density, rolling_temperature, rolling_speed, rolling_surface, rotational_inertia, payload_mass, wheel_slip, powertrain_loss, regen_low_speed_cutoff, regen_soc_limit, regen_power_limit, auxiliary_load"
    s.add_argument("--conceal", default="none", metavar="EFFECT[,EFFECT]", help=f"physics the baseline leaves out, present in the fleet and stated by no column; answer key in OUT_DIR.truth/concealed.json. Comma-separated ids of physics_catalogue.md: {conceal_ids}; 'none' (default) is the null fleet")
    s.set_defaults(func=_cmd_simulate)

    s = sub.add_parser("fit", help="fit the energy models per trip and store their predictions", description="Identify blank vehicle parameters (seed 002), fit the baseline, regression and physics-residual models with trips held out, and the 1-RC battery model; store everything in the database.")
    s.add_argument("--db", default=DEFAULT_DB, help=f"DuckDB file written by `evpipe ingest` (default {DEFAULT_DB})")
    s.add_argument("--folds", type=_folds, default=5, help="cross-validation folds by trip, 2 or more (default 5)")
    s.add_argument("--identify", choices=["missing", "all", "none"], default="missing", help="which baseline parameters to identify from data: those the vehicle table leaves blank (default), all (check the table), none")
    s.add_argument("--lock-timeout", type=float, default=0.0, metavar="SECONDS", help="wait this long for another writer before giving up (default 0: exit 75 at once)")
    s.set_defaults(func=_cmd_fit)

    s = sub.add_parser("diagnose", help="find the physics the baseline left out, model it, show the fit improve", description="Locate where measured and baseline battery power differ, name the left-out physics from the catalogue (selected on held-out trips against a null), fit it and report the improvement. Runs `fit` first if there is no fit or trips were ingested after it.")
    s.add_argument("--db", default=DEFAULT_DB, help=f"DuckDB file written by `evpipe ingest` (default {DEFAULT_DB})")
    s.add_argument("--json", default=None, metavar="OUT", help="write the report as JSON (diagnosis_report.md)")
    s.add_argument("--markdown", default=None, metavar="OUT", help="write the Markdown summary")
    s.add_argument("--dataset", default=None, help="name of the data set in the report (default: the folders the stored trips were ingested from, or the database path)")
    s.add_argument("--lock-timeout", type=float, default=0.0, metavar="SECONDS", help="wait this long for another writer before giving up (default 0: exit 75 at once)")
    s.set_defaults(func=_cmd_diagnose)

    s = sub.add_parser("dashboard", help="serve the dashboard on the results", description="Serve the Dash dashboard reading the database through short-lived read-only connections.")
    s.add_argument("--db", default=DEFAULT_DB)
    s.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=_port, default=8050, help="TCP port, 1-65535 (default 8050)")
    s.add_argument("--debug", action="store_true", help="Dash debug mode (shows tracebacks in the browser: development only)")
    s.set_defaults(func=_cmd_dashboard)

    s = sub.add_parser("checks", help="run the SQL checks of sql/checks (each must return no rows)", description="Run the consistency checks of sql/checks/ (row accounting, keys, ranges); each prints ok or the number of rows breaking it; exit 1 if any does.")
    s.add_argument("--db", default=DEFAULT_DB, help=f"DuckDB file (default {DEFAULT_DB})")
    s.set_defaults(func=_cmd_checks)

    s = sub.add_parser("demo", help="ingest the bundled sample data and serve the dashboard", description="Ingest sample_data/ (or --data) into --db and serve the dashboard at a printed local URL.")
    s.add_argument("--db", default="demo_out/demo.duckdb")
    s.add_argument("--data", default=None, help="trip-log directory (default: the bundled sample_data/fleet)")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=_port, default=8050)
    s.add_argument("--no-serve", action="store_true", help="stop after ingestion (no dashboard)")
    s.set_defaults(func=_cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if args.command == "sql" and args.query is None and not args.file:
        print("evpipe sql: give a QUERY, '-' for standard input, or --file", file=sys.stderr)
        return 2
    if args.command == "sql" and args.query is not None and args.file:
        # the query used to be dropped without a word in favour of the file
        print(f"evpipe sql: give a QUERY or --file {args.file}, not both", file=sys.stderr)
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())

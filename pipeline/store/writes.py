"""Writes of one ingestion batch into the private copy of the database."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import polars as pl

from pipeline.store import db as store
from pipeline.store.paths import samples_dir
from pipeline.store.sample_files import remove_orphans, write_samples


@dataclass
class StoreState:
    next_run_id: int
    files: dict[str, tuple[int, int, str]]  # path -> (size, mtime_ns, digest)
    trips: dict[tuple[str, str], str]  # (vehicle_id, trip_id) -> content hash
    samples_files: set[str]
    quarantined_files: set[str] = field(default_factory=set)  # files whose last ingestion quarantined them
    removed_files: set[str] = field(default_factory=set)  # files gone from their folder at an earlier run


def load_state(db_path: Path) -> StoreState:
    if not Path(db_path).exists():
        return StoreState(1, {}, {}, set())
    con = store.connect_readonly(db_path)
    try:
        run = con.execute("select coalesce(max(run_id), 0) + 1 from ingestion_runs").fetchall()[0][0]
        file_rows = con.execute("select source_file, size_bytes, mtime_ns, file_digest, status from source_files").fetchall()
        rows = con.execute("select vehicle_id, trip_id, content_hash, samples_file from trips").fetchall()
    finally:
        con.close()
    files = {p: (s, m, d) for p, s, m, d, _ in file_rows}
    quarantined = {p for p, *_, status in file_rows if status == "quarantined"}
    removed = {p for p, *_, status in file_rows if status == "removed"}
    return StoreState(int(run), files, {(v, t): h for v, t, h, _ in rows}, {f for *_, f in rows}, quarantined, removed)


def remove_orphan_samples(db_path: Path, state: StoreState) -> int:
    return remove_orphans(samples_dir(db_path), state.samples_files)


def write_trip_samples(folder: Path, trip) -> str:
    return write_samples(folder, trip.samples, trip.vehicle_id, trip.trip_id, trip.content_hash)


def _insert(con: duckdb.DuckDBPyConnection, table: str, frame: pl.DataFrame) -> None:
    if frame.height == 0:
        return
    cols = ", ".join(frame.columns)
    con.register("_batch_frame", frame.to_arrow())
    try:
        con.execute(f"insert into {table} ({cols}) select {cols} from _batch_frame")
    finally:
        con.unregister("_batch_frame")


def write_batch(con, *, run_id, started, source, root, results, touched, vehicles, summary, final) -> None:
    now = dt.datetime.now(dt.UTC)
    trip_rows, event_rows, q_rows, file_rows, replaced_keys = [], [], [], [], []
    for fr in results:
        for q in fr.quarantine:
            q_rows.append({"run_id": run_id, "source_file": fr.path, **q, "quarantined_at": now})
        file_rows.append(
            {
                "run_id": run_id,
                "source_file": fr.path,
                "file_digest": fr.digest,
                "size_bytes": fr.size_bytes,
                "status": fr.status,
                "rows_in": fr.rows_in,
                "rows_stored": fr.rows_stored,
                "rows_unchanged": fr.rows_unchanged,
                "rows_rejected": fr.rows_rejected if fr.status == "ingested" else fr.rows_in,
                "trips_new": sum(t.status == "new" for t in fr.trips),
                "trips_replaced": sum(t.status == "replaced" for t in fr.trips),
                "trips_unchanged": sum(t.status == "unchanged" for t in fr.trips),
                "trips_rejected": sum(t.status == "rejected" for t in fr.trips) + fr.trips_unread,
                "message": fr.message,
            }
        )
        for t in fr.trips:
            for e in t.events:
                event_rows.append(
                    {"run_id": run_id, "vehicle_id": t.vehicle_id, "trip_id": t.trip_id, "source_file": fr.path, "rule": e.rule, "action": e.action, "n_samples": e.n_samples, "detail": e.detail}
                )
            if not t.stored:
                continue
            replaced_keys.append((t.vehicle_id, t.trip_id))
            trip_rows.append(
                {"vehicle_id": t.vehicle_id, "trip_id": t.trip_id, "content_hash": t.content_hash, "source_file": fr.path, "run_id": run_id, "ingested_at": now, **t.summary}
            )

    if replaced_keys:
        keys = pl.DataFrame(replaced_keys, schema=["vehicle_id", "trip_id"], orient="row")
        con.register("_replaced", keys.to_arrow())
        con.execute("delete from trips using _replaced r where trips.vehicle_id = r.vehicle_id and trips.trip_id = r.trip_id")
        con.unregister("_replaced")
    if trip_rows:
        # One trip in two files of a batch: the later content replaces the earlier, as across batches.
        trip_rows = list({(r["vehicle_id"], r["trip_id"]): r for r in trip_rows}.values())
        _insert(con, "trips", pl.DataFrame(trip_rows, infer_schema_length=None))
    if event_rows:
        _insert(con, "cleaning_events", pl.DataFrame(event_rows))
    if q_rows:
        _insert(con, "quarantine", pl.DataFrame(q_rows, infer_schema_length=None))
    if file_rows:
        _insert(con, "ingested_files", pl.DataFrame(file_rows, infer_schema_length=None))

    state_rows = [(fr.path, fr.size_bytes, fr.mtime_ns, fr.digest, run_id, fr.status) for fr in results]
    state_rows += [(p, s, m, d, run_id, status) for p, s, m, d, status in touched]
    if state_rows:
        # one statement over a frame: executemany costs ~3 ms a row, 0.6 s of a 200-file batch
        schema = {"source_file": pl.String, "size_bytes": pl.Int64, "mtime_ns": pl.Int64, "file_digest": pl.String, "last_run_id": pl.Int64, "status": pl.String}
        cols = list(schema)
        frame = pl.DataFrame(list({r[0]: r for r in state_rows}.values()), schema=schema, orient="row")
        con.register("_source_files", frame.to_arrow())
        try:
            con.execute(f"insert or replace into source_files ({', '.join(cols)}) select {', '.join(cols)} from _source_files")
        finally:
            con.unregister("_source_files")

    if vehicles is not None and vehicles.height:
        from pipeline.schema import VEHICLE_COLUMNS

        v = vehicles.select(list(VEHICLE_COLUMNS)).with_columns(source_file=pl.lit(root), updated_run_id=pl.lit(run_id, pl.Int64))
        con.register("_vehicles", v.to_arrow())
        con.execute("insert or replace into vehicles select * from _vehicles")
        con.unregister("_vehicles")
    # Vehicles seen only in logs still get a row, so joins and the dashboard list them.
    con.execute(
        "insert into vehicles (vehicle_id, updated_run_id) select distinct vehicle_id, ? from trips where vehicle_id not in (select vehicle_id from vehicles)",
        [run_id],
    )

    # This writer holds the lock, so another run still marked running was killed.
    con.execute("update ingestion_runs set status = 'interrupted' where status = 'running' and run_id <> ?", [run_id])
    # the exit status's own rule: a file still quarantined from an earlier run keeps the run partial
    status = "running" if not final else {0: "ok", 1: "failed"}.get(summary.exit_code, "partial")
    s = summary
    con.execute(
        """insert or replace into ingestion_runs values (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)""",
        [
            run_id, started, now if final else None, status, source, root,
            s.files_seen, s.files_ingested, s.files_unchanged, s.files_quarantined,
            s.trips_new, s.trips_replaced, s.trips_unchanged, s.trips_rejected,
            s.rows_in, s.rows_stored, s.rows_unchanged, s.rows_rejected, s.samples_repaired,
        ],
    )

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
    read_with: dict[str, str] = field(default_factory=dict)  # file -> the --source of the run that last read it
    missing_samples: list[tuple[str, str]] = field(default_factory=list)  # trips whose samples file is gone: read again


def load_state(db_path: Path) -> StoreState:
    if not Path(db_path).exists():
        return StoreState(1, {}, {}, set())
    con = store.connect_readonly(db_path)
    try:
        run = con.execute("select coalesce(max(run_id), 0) + 1 from ingestion_runs").fetchall()[0][0]
        file_rows = con.execute(
            "select f.source_file, f.size_bytes, f.mtime_ns, f.file_digest, f.status, r.source "
            "from source_files f left join ingestion_runs r on r.run_id = f.last_run_id"
        ).fetchall()
        rows = con.execute("select vehicle_id, trip_id, content_hash, samples_file, source_file from trips").fetchall()
    finally:
        con.close()
    files = {p: (s, m, d) for p, s, m, d, _, _ in file_rows}
    # A trip whose samples file is gone (a month folder archived, a copy made without it) is read
    # again from its log: its file is no longer "unchanged", and its stored hash no longer matches,
    # so the run replaces it. The error fit gives for it says to re-ingest, which did nothing.
    folder = samples_dir(db_path)
    missing = [(v, t, f) for v, t, _, sf, f in rows if sf and not (folder / sf).is_file()]
    for _, _, f in missing:
        files.pop(f, None)
    gone = {(v, t) for v, t, _ in missing}
    trips = {(v, t): (h if (v, t) not in gone else f"missing:{h}") for v, t, h, _, _ in rows}
    quarantined = {p for p, *_, status, _ in file_rows if status == "quarantined"}
    removed = {p for p, *_, status, _ in file_rows if status == "removed"}
    read_with = {p: src for p, *_, src in file_rows if src is not None}
    return StoreState(int(run), files, trips, {sf for _, _, _, sf, _ in rows}, quarantined, removed, read_with, sorted(gone))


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


MODEL_OUTPUT_TABLES = ("trip_predictions", "trip_model_stats", "battery_fits")
"""Per-trip rows of `evpipe fit` and `evpipe diagnose`: they describe the content that was fitted,
so a trip whose content is replaced or removed loses them until the next fit."""


def _delete_trips_rows(con, tables, keys: pl.DataFrame) -> None:
    con.register("_keys", keys.to_arrow())
    try:
        for table in tables:
            con.execute(f"delete from {table} using _keys k where {table}.vehicle_id = k.vehicle_id and {table}.trip_id = k.trip_id")
    finally:
        con.unregister("_keys")


def remove_trips_gone_from_files(con, run_id: int, reread: dict[str, set[tuple[str, str]]], seen: set[tuple[str, str]]) -> list[tuple[str, str, str]]:
    """Delete the trips that a file read again this run no longer holds; ``(file, vehicle, trip)`` of each.

    ``reread`` is each file this run read (not quarantined) with the trips it holds now, ``seen``
    every trip any file of the run holds: a trip moved to another file stays. The file is the
    trip's source, so a trip renamed in it (T001 -> T001-fixed) or cut out of it is gone, not kept
    beside its successor (a trial counted such a trip twice in the fleet's totals, unremarked).
    Each is named in the file's ``ingested_files.message`` of this run.
    """
    if not reread:
        return []
    con.register("_reread", pl.DataFrame({"source_file": list(reread)}, schema={"source_file": pl.String}).to_arrow())
    try:
        rows = con.execute("select source_file, vehicle_id, trip_id from trips where source_file in (select source_file from _reread) order by 1, 2, 3").fetchall()
    finally:
        con.unregister("_reread")
    gone = [(f, v, t) for f, v, t in rows if (v, t) not in seen]
    if not gone:
        return []
    keys = pl.DataFrame([(v, t) for _, v, t in gone], schema=["vehicle_id", "trip_id"], orient="row")
    _delete_trips_rows(con, ("trips", *MODEL_OUTPUT_TABLES), keys)
    by_file: dict[str, list[str]] = {}
    for f, v, t in gone:
        by_file.setdefault(f, []).append(f"{v}/{t}")
    for f, trips in by_file.items():
        note = f"trip_gone_from_file: {', '.join(trips[:10])}{' ...' if len(trips) > 10 else ''} no longer in this file: removed from trips"
        con.execute(
            "update ingested_files set message = case when coalesce(message, '') = '' then ? else message || '; ' || ? end where run_id = ? and source_file = ?",
            [note, note, run_id, f],
        )
    return gone


def write_batch(con, *, run_id, started, source, root, results, touched, vehicles, summary, final) -> None:
    now = dt.datetime.now(dt.UTC)
    trip_rows, event_rows, q_rows, file_rows, replaced_keys, unchanged = [], [], [], [], [], []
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
            if t.status == "unchanged":
                unchanged.append((t.vehicle_id, t.trip_id, fr.path))
            if not t.stored:
                continue
            replaced_keys.append((t.vehicle_id, t.trip_id))
            trip_rows.append(
                {"vehicle_id": t.vehicle_id, "trip_id": t.trip_id, "content_hash": t.content_hash, "source_file": fr.path, "run_id": run_id, "ingested_at": now, **t.summary}
            )

    if replaced_keys:
        keys = pl.DataFrame(replaced_keys, schema=["vehicle_id", "trip_id"], orient="row")
        # the models' rows go with the old content they fitted (a trial's example query showed a
        # shortened trip's new distance beside its old measured and predicted energy)
        _delete_trips_rows(con, ("trips", *MODEL_OUTPUT_TABLES), keys)
    if unchanged:
        # a trip moved to another file unchanged is that file's now: the file it left no longer
        # holds it, and reading that file again must not take the trip for one cut out of it
        moved = pl.DataFrame(unchanged, schema=["vehicle_id", "trip_id", "source_file"], orient="row")
        con.register("_unchanged", moved.to_arrow())
        try:
            con.execute(
                "update trips set source_file = u.source_file from _unchanged u "
                "where trips.vehicle_id = u.vehicle_id and trips.trip_id = u.trip_id and trips.source_file <> u.source_file"
            )
        finally:
            con.unregister("_unchanged")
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

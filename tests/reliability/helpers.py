"""Shared helpers of the reliability tests: contract files, an independent row count, DB inspection."""

from __future__ import annotations

import gzip
import logging
import os
from pathlib import Path

import polars as pl

from pipeline.store.query import run_query
from tests.factory import make_trip, to_csv_frame

NAMED_RULES = {
    # file level (pipeline/ingest/native.py, pipeline/run.py)
    "file_unreadable",
    "missing_required_columns",
    "empty_file",
    "column_wrong_type",
    "duplicate_column",
    "adapter_error",
    "no_usable_rows",  # every row dropped for its field count
    # a folder or link under the source that could not be listed (pipeline/ingest/listing.py)
    "folder_unreadable",
    "symlink_broken",
    "path_unreadable",
    # row and trip level
    "bad_row",
    "trip_too_short",
    "speed_unusable",  # a speed covering almost nothing of what GPS travels (pipeline/clean/speed.py)
}


def q(db: Path, sql: str, params: list | None = None) -> list[tuple]:
    return run_query(db, sql, params=params, max_rows=1_000_000).rows()


def csv_bytes(frame: pl.DataFrame) -> bytes:
    """A contract frame as the CSV a logger writes (ISO-8601 timestamps with Z)."""
    if frame.schema.get("timestamp") == pl.Datetime("us", "UTC"):
        frame = to_csv_frame(frame)
    return frame.write_csv().encode()


def csv_data_rows(data: bytes) -> int:
    """Rows after the header of a CSV text, counted as lines: a cut last line is a row, a blank line too.

    This is the accounting unit ``evpipe ingest`` promises (every line of a
    file is stored or counted as rejected), re-derived from the bytes
    without polars.
    """
    if not data:
        return 0
    lines = data.count(b"\n") + (0 if data.endswith(b"\n") else 1)
    return max(lines - 1, 0)


def write_log(path: Path, payload: bytes | pl.DataFrame) -> int:
    """Write a log file (CSV bytes, gzip of them, or a Parquet frame); returns its rows as the test counts them."""
    name = path.name
    if isinstance(payload, pl.DataFrame):
        assert name.endswith(".parquet")
        payload.write_parquet(path)
        return payload.height
    if name.endswith(".gz"):
        path.write_bytes(gzip.compress(payload, mtime=0))
    else:
        path.write_bytes(payload)
    return csv_data_rows(payload)


def large_fleet(root: Path, n_files: int = 24, trips_per_file: int = 2, n_rows: int = 400) -> Path:
    """Many small files of plausible trips, mixed CSV and Parquet (for kill and concurrency tests)."""
    root.mkdir(parents=True, exist_ok=True)
    for f in range(n_files):
        frame = pl.concat([make_trip(n_rows, vehicle_id=f"v{f % 3}", trip_id=f"t{f:03d}_{k}", seed=100 * f + k) for k in range(trips_per_file)])
        if f % 2:
            frame.write_parquet(root / f"log_{f:03d}.parquet")
        else:
            to_csv_frame(frame).write_csv(root / f"log_{f:03d}.csv")
    pl.DataFrame({"vehicle_id": ["v0", "v1", "v2"], "model": ["hatch", "van", "suv"]}).write_csv(root / "vehicles.csv")
    return root


TRIP_CONTENT_COLUMNS = "vehicle_id, trip_id, content_hash, source_file, samples_file, n_samples, n_rows_in, start_time, end_time, distance_km, energy_kwh_measured"


def db_contents(db: Path) -> dict:
    """What a run leaves, without run ids and timestamps: trips, samples per trip, cleaning events, quarantine."""
    return {
        "trips": q(db, f"select {TRIP_CONTENT_COLUMNS} from trips order by vehicle_id, trip_id"),
        "samples": q(db, "select vehicle_id, trip_id, count(*), round(sum(speed_kmh), 6) from samples group by all order by all"),
        "events": q(db, "select vehicle_id, trip_id, rule, action, sum(n_samples) from cleaning_events group by all order by all"),
        "quarantine": q(db, "select source_file, vehicle_id, trip_id, rule, n_rows from quarantine order by all"),
    }


class LogCapture(logging.Handler):
    """Collects the warning messages of ``pipeline`` loggers (usable inside hypothesis examples)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())

    def __enter__(self):
        logger = logging.getLogger("pipeline")
        self._old_level = logger.level
        logger.setLevel(logging.WARNING)
        logger.addHandler(self)
        return self

    def __exit__(self, *exc):
        logger = logging.getLogger("pipeline")
        logger.removeHandler(self)
        logger.setLevel(self._old_level)



def worker_pid(task: int) -> int:
    """A pool task that says which worker process ran it."""
    return os.getpid()

"""Immutable Parquet files of cleaned samples, one per trip content."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from urllib.parse import quote

import polars as pl

from pipeline.schema import SAMPLE_COLUMNS

_DUCKDB_TYPES = {
    pl.String: "varchar",
    pl.Float64: "double",
    pl.Int32: "integer",
    pl.Int16: "smallint",
    pl.Boolean: "boolean",
    pl.Int64: "bigint",
}


def duckdb_type(dtype: pl.DataType) -> str:
    if isinstance(dtype, pl.Datetime):
        return "timestamptz"
    return _DUCKDB_TYPES[type(dtype)]


def _safe(name: str) -> str:
    """An id as one file-name part: percent-quoted, never hidden or ``..``, at most 120 characters.

    A leading ``.`` would make a hidden file (removed as a leftover by
    ``remove_orphans``) or, as ``.`` and ``..``, a path outside the vehicle's
    folder; a long id would pass the 255-byte file-name limit.
    """
    text = quote(name, safe="-_.") or "_"
    if text.startswith("."):
        text = "%2E" + text[1:]
    # (vehicle ids are at most this long, ingest.native.VEHICLE_ID_MAX_CHARS: DuckDB reads a
    # Hive folder's vehicle_id from its name, so a shortened name would hide the trip's samples)
    if len(text) > 120:
        text = text[:80] + "~" + hashlib.blake2b(name.encode(), digest_size=8).hexdigest()
    return text


def relative_samples_file(vehicle_id: str, trip_id: str, content_hash: str, month: str) -> str:
    """``vehicle_id=<v>/month=<YYYY-MM>/<trip>__<hash>.parquet``.

    Hive-partitioned by vehicle and month (the trip's start, UTC), so DuckDB
    reads only the folders a query's ``vehicle_id`` filter names and the
    folder can be queried in place by any Hive-aware engine; content-addressed,
    so a rewrite of the same content is a no-op. DuckDB URL-decodes the
    partition values, which undoes ``_safe``'s quoting.
    """
    return f"vehicle_id={_safe(vehicle_id)}/month={month}/{_safe(trip_id)}__{content_hash[:16]}.parquet"


def trip_month(frame: pl.DataFrame) -> str:
    """``YYYY-MM`` of a trip's first timestamp (UTC); ``unknown`` without timestamps."""
    first = frame["timestamp"].min() if "timestamp" in frame.columns else None
    return first.strftime("%Y-%m") if first is not None else "unknown"


def write_samples(folder: Path, frame: pl.DataFrame, vehicle_id: str, trip_id: str, content_hash: str) -> str:
    """Write a trip's samples atomically (temp name, fsync, rename); returns the relative path."""
    rel = relative_samples_file(vehicle_id, trip_id, content_hash, trip_month(frame))
    path = Path(folder) / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    # Every file has every sample column, in one order and type, so the samples
    # view can bind on one file's footer (sql/views/samples.sql).
    columns = [pl.col(c).cast(t) if c in frame.columns else pl.lit(None, dtype=t).alias(c) for c, t in SAMPLE_COLUMNS.items()]
    extras = [c for c in frame.columns if c not in SAMPLE_COLUMNS and c != "content_hash"]
    out = frame.select(*columns, *extras).with_columns(content_hash=pl.lit(content_hash))
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    out.write_parquet(tmp, compression="zstd", statistics=True)
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    return rel


def require_samples(db_path: Path, trips: pl.DataFrame) -> None:
    """Raise ``FileNotFoundError`` naming the folder when any trip's samples file is gone.

    The samples live beside the database (``fleet.samples/``), not in it: a
    database copied or moved without that folder still lists its trips, and a
    model fitted on it would see trips without a sample. Said plainly, once,
    instead of an index error deep in a fit.
    """
    from pipeline.store.paths import samples_dir

    folder = samples_dir(db_path)
    gone = [(v, t, f) for v, t, f in trips.select("vehicle_id", "trip_id", "samples_file").iter_rows() if not (folder / f).is_file()]
    if gone:
        v, t, f = gone[0]
        where = f"the folder {folder} is missing" if not folder.is_dir() else f"e.g. {v}/{t}: {folder / f}"
        raise FileNotFoundError(
            f"{db_path}: {len(gone)} of {trips.height} trips have no samples file ({where}); a database is copied or moved "
            f"together with its {folder.name}/ and {db_path.stem}.predictions/ folders, or re-ingested from its logs"
        )


def remove_orphans(folder: Path, referenced: set[str]) -> int:
    """Delete Parquet files no trip refers to (left by replaced content or a killed run)."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    n = 0
    for p in folder.glob("*/*/*"):
        rel = f"{p.parent.parent.name}/{p.parent.name}/{p.name}"
        if p.name.startswith(".") or (p.suffix == ".parquet" and rel not in referenced):
            try:
                p.unlink()
                n += 1
            except OSError:
                pass
    return n

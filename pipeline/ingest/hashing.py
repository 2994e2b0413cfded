"""Content hash of a trip: identifies "the same trip" across files and formats."""

from __future__ import annotations

import hashlib

import numpy as np
import polars as pl

from pipeline.schema import CONTRACT_SAMPLE_COLUMNS


def trip_content_hash(trip: pl.DataFrame) -> str:
    """Hex digest of a trip's contract columns, independent of file format and row order.

    The rows are sorted by timestamp first, so a CSV and a Parquet export of the
    same trip, or the same rows in another order, hash alike. Extra columns do
    not count: they are not part of what the pipeline uses.
    """
    h = hashlib.blake2b(digest_size=16)
    ts = trip["timestamp"]
    # A stable sort leaves rows already in time order (no nulls) where they are.
    in_order = ts.null_count() == 0 and ts.is_sorted()
    ordered = trip if in_order else trip.select(list(CONTRACT_SAMPLE_COLUMNS)).sort("timestamp", maintain_order=True)
    # Bytes per column, all in two queries: text as its values joined by \x1f
    # (null as \x00) in UTF-8, the timestamp as int64 microseconds (null -1),
    # numbers as float64 (null NaN). These are the bytes the hash has always
    # been fed (stored hashes identify trips across runs): polars joins the
    # values' UTF-8 bytes as ``"\x1f".join(...).encode()`` does.
    text = [n for n, t in CONTRACT_SAMPLE_COLUMNS.items() if t == pl.String()]
    joined = ordered.select(pl.col(text).fill_null("\x00").str.join("\x1f")).row(0) if ordered.height else ("",) * len(text)
    # Columns already int64 us (without a null) / float64 are read as they are; the others in one query.
    numbers: dict[str, pl.Series] = {}
    ts = ordered["timestamp"]
    if ts.null_count() == 0 and isinstance(ts.dtype, pl.Datetime) and ts.dtype.time_unit == "us":
        numbers["timestamp"] = ts.cast(pl.Int64)
    floats = [n for n, t in CONTRACT_SAMPLE_COLUMNS.items() if n != "timestamp" and t != pl.String()]
    # Float64 with nulls too: ``to_numpy`` gives them the same NaN (0x7ff8000000000000) as ``fill_null(nan)``.
    numbers |= {n: ordered[n] for n in floats if ordered[n].dtype == pl.Float64}
    rest = [
        *([] if "timestamp" in numbers else [pl.col("timestamp").dt.epoch("us").fill_null(-1)]),
        *(pl.col(n).fill_null(np.nan) for n in floats if n not in numbers),
    ]
    if rest:
        numbers |= ordered.select(rest).to_dict()
    text_bytes = dict(zip(text, joined, strict=True))
    for name, dtype in CONTRACT_SAMPLE_COLUMNS.items():
        h.update(name.encode())
        if dtype == pl.String():
            h.update(text_bytes[name].encode())
        elif name == "timestamp":
            h.update(numbers[name].to_numpy().astype(np.int64).tobytes())
        else:
            h.update(numbers[name].to_numpy().astype(np.float64).tobytes())
    return h.hexdigest()


def file_digest(path) -> str:
    """Hex digest of a file's bytes (incremental ingestion: changed or not)."""
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()

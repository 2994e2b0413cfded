"""Shared helpers of the source adapters: the error type and the contract frame builders.

Every adapter ends with :func:`to_contract`, so the column order and dtypes of what
adapters return are defined once, by :mod:`pipeline.schema`.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Callable, Mapping
from functools import wraps
from pathlib import Path
from typing import TypeVar

import polars as pl

from pipeline.ingest import listing
from pipeline.schema import CONTRACT_SAMPLE_COLUMNS, VEHICLE_COLUMNS

T = TypeVar("T")

US_PER_S = 1_000_000
"""Microseconds per second: contract timestamps are ``Datetime("us", "UTC")``."""


class AdapterError(Exception):
    """A source file that an adapter cannot turn into contract rows.

    The message always starts with the file path, then the reason, so the ingest
    quarantine can record it as it is.
    """

    def __init__(self, path: Path | str, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def files_named(directory: Path, pattern: str) -> list[Path]:
    """Files under ``directory`` whose name matches ``pattern`` (case-sensitive), sorted.

    Listed as native logs are (``listing.walk``): through symlinked folders, each file once.
    """
    return [p for p in listing.walk(directory).files if fnmatch.fnmatchcase(p.name, pattern)]


def wrap_read_errors(func: Callable[[Path], T]) -> Callable[[Path], T]:
    """Turn any parse failure inside ``read_file(path)`` into an :class:`AdapterError`.

    Polars, decoding and OS errors carry no file name; this adds it. An
    :class:`AdapterError` raised on purpose passes through unchanged.
    """

    @wraps(func)
    def wrapper(path: Path) -> T:
        path = Path(path)
        try:
            return func(path)
        except AdapterError:
            raise
        except (pl.exceptions.PolarsError, OSError, UnicodeError, ValueError) as exc:
            first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise AdapterError(path, f"unreadable ({type(exc).__name__}: {first_line})") from exc

    return wrapper


def require_columns(path: Path, columns: list[str], needed: list[str]) -> None:
    """Raise :class:`AdapterError` naming every source column in ``needed`` that is absent."""
    missing = [name for name in needed if name not in columns]
    if missing:
        raise AdapterError(path, f"missing source columns {missing}")


def to_float(frame: pl.DataFrame, path: Path, columns: list[str]) -> pl.DataFrame:
    """Cast string source columns to Float64, strictly.

    Empty cells are already null (polars reads them so); any other text that is not a
    number makes the file unreadable rather than turning silently into nulls.
    """
    try:
        return frame.with_columns(pl.col(c).str.strip_chars().cast(pl.Float64) for c in columns)
    except pl.exceptions.InvalidOperationError as exc:
        bad = [
            c
            for c in columns
            if frame[c].str.strip_chars().cast(pl.Float64, strict=False).null_count()
            > frame[c].str.strip_chars().replace("", None).null_count()
        ]
        raise AdapterError(path, f"non-numeric values in columns {bad}") from exc


def to_contract(frame: pl.DataFrame) -> pl.DataFrame:
    """Select the contract sample columns in order with their dtypes; absent ones are null.

    ``frame`` already carries contract names (after the adapter's ``RENAME`` and
    conversions). Extra columns are dropped.
    """
    exprs = [
        (pl.col(name) if name in frame.columns else pl.lit(None)).cast(dtype).alias(name)
        for name, dtype in CONTRACT_SAMPLE_COLUMNS.items()
    ]
    return frame.select(exprs)


def vehicle_table(rows: list[Mapping[str, object]]) -> pl.DataFrame:
    """Vehicle table in ``VEHICLE_COLUMNS`` order and dtypes; keys not given are null."""
    unknown = {key for row in rows for key in row} - set(VEHICLE_COLUMNS)
    if unknown:
        raise KeyError(f"not vehicle table columns: {sorted(unknown)}")
    data = {name: [row.get(name) for row in rows] for name in VEHICLE_COLUMNS}
    return pl.DataFrame(data, schema=VEHICLE_COLUMNS)


def seconds_to_duration(seconds: pl.Expr) -> pl.Expr:
    """Elapsed seconds (float) -> polars Duration, rounded to the microsecond.

    Rounding matters: ``Time [s]`` = 0.30000000000000004 must land on .300000.
    """
    return pl.duration(microseconds=(seconds * US_PER_S).round(0).cast(pl.Int64))


def check_complete_last_line(path: Path, separator: str = ",") -> None:
    """Raise :class:`AdapterError` when the last line has fewer fields than the header.

    Polars pads a short last row with nulls, so a file cut off mid-line (interrupted
    copy or download) would otherwise load with silent nulls in its last row. Every
    source here writes all separators on every row, even the sparse Car Scanner rows.
    """
    sep = separator.encode()
    with open(path, "rb") as handle:
        header = handle.readline()
        handle.seek(0, 2)
        size = handle.tell()
        handle.seek(max(0, size - 65_536))
        tail = handle.read()
    lines = [line for line in tail.splitlines() if line.strip()]
    if not header.strip() or not lines:
        raise AdapterError(path, "empty file")
    n_header, n_last = header.count(sep), lines[-1].count(sep)
    if n_last < n_header:
        raise AdapterError(
            path,
            f"last line has {n_last + 1} of {n_header + 1} fields (file truncated?)",
        )

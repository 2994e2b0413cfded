"""Reader of the native trip-log format (``../shared/spec/trip_log_format.md``).

One file in, one frame in contract columns and dtypes out, plus the rows that
had to be rejected and why. Values that do not parse are never dropped
silently: a row without a usable key, timestamp or speed is rejected and
counted; any other unparseable value becomes null and is counted.
"""

from __future__ import annotations

import csv
import datetime as dt
import functools
import io
import logging
import re
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

import numpy as np
import polars as pl

from pipeline.ingest import listing
from pipeline.schema import (
    CATEGORICAL_LEVELS,
    CONTRACT_SAMPLE_COLUMNS,
    DERIVED_SAMPLE_COLUMNS,
    REQUIRED_SAMPLE_COLUMNS,
)

log = logging.getLogger(__name__)

TIMESTAMP_MIN = dt.datetime(1900, 1, 1, tzinfo=dt.UTC)
TIMESTAMP_MAX = dt.datetime(2200, 1, 1, tzinfo=dt.UTC)
"""Plausible sample times. Outside them a clock is broken (year 0, year 99999), and
such values also overflow Python's datetime in the trip summaries."""

VEHICLE_ID_MAX_CHARS = 120
"""Longest vehicle id, percent-quoted as a file name: the samples are partitioned by
vehicle in folders ``vehicle_id=<id>`` (``pipeline/store/sample_files.py``), whose names
are kept whole up to this length; DuckDB reads a Hive folder's ``vehicle_id`` from its
name, so a longer id (once accepted up to 200) would be shortened and its trips' samples
would vanish from the ``samples`` view."""

ISO_FORMATS_AWARE = ("%Y-%m-%dT%H:%M:%S%.f%#z", "%Y-%m-%d %H:%M:%S%.f%#z")
ISO_FORMATS_NAIVE = ("%Y-%m-%dT%H:%M:%S%.f", "%Y-%m-%d %H:%M:%S%.f")
"""ISO-8601 with and without an offset (``Z``, ``+02:00``), ``T`` or space, any fraction.
Explicit formats, so one odd value in the first row cannot decide how a whole
column is parsed (format inference only tries what these leave unparsed)."""


class QuarantineError(Exception):
    """The file as a whole cannot be ingested; the message says why."""

    def __init__(self, path: Path | str, rule: str, reason: str, trips: list[tuple[str, str, int]] | None = None):
        super().__init__(f"{path}: {rule}: {reason}")
        self.path = str(path)
        self.rule = rule
        self.reason = reason
        self.trips = trips or []  # (vehicle_id, trip_id, rows) the file holds, where it says


@dataclass
class RowRejects:
    """Rows and values a reader could not use, counted per (trip, rule)."""

    dropped: Counter = field(default_factory=Counter)  # (vehicle_id, trip_id, rule) -> rows
    nulled: Counter = field(default_factory=Counter)  # (vehicle_id, trip_id, rule) -> values
    details: dict = field(default_factory=dict)  # rule -> example detail
    notes: list = field(default_factory=list)  # about the file as a whole (cut short), for ingested_files.message

    @property
    def n_dropped(self) -> int:
        return sum(self.dropped.values())


LOG_SUFFIXES = (".csv", ".csv.gz", ".parquet")
VEHICLE_TABLE_NAMES = ("vehicles.csv", "vehicles.csv.gz", "vehicles.parquet")


def is_log_file(path: Path) -> bool:
    name = path.name.lower()
    return name.endswith(LOG_SUFFIXES) and name not in VEHICLE_TABLE_NAMES


def discover(directory: Path) -> list[Path]:
    """Trip-log files under ``directory``, recursively, in a stable order.

    Hidden files and folders (``.name``) are skipped: they are editor or sync
    artefacts, never logs. Symlinked folders are followed and a file reached
    by two paths is listed once (``listing.walk``, which also says what it
    could not list: ``pipeline.run`` reports that).
    """
    directory = Path(directory)
    if directory.is_file():
        return [directory] if is_log_file(directory) else []
    return [p for p in listing.walk(directory).files if is_log_file(p) and not is_hidden(p, directory)]


def is_hidden(path: Path, root: Path) -> bool:
    """``path`` is, or lies in, a hidden file or folder (``.name``) below ``root``."""
    return any(part.startswith(".") for part in path.relative_to(root).parts)


def _gunzip_salvage(path: Path, notes: list | None = None) -> bytes:
    """Decompress a ``.gz`` file; a stream cut short (a logger killed mid-write) gives what it holds.

    The lines before the cut are as good as those of a plain CSV cut mid-row,
    which the CSV reader keeps too; the cut is logged. A file from which
    nothing can be decompressed raises ``zlib.error`` or ``EOFError``.
    """
    data, out = path.read_bytes(), bytearray()
    while data:  # a .gz file may hold several members, one after the other
        d = zlib.decompressobj(wbits=31)
        try:
            out += d.decompress(data)
        except zlib.error:
            if not out:
                raise
            log.warning("%s: gzip data corrupt after %d bytes; the CSV before it is read", path, len(out))
            if notes is not None:
                notes.append(f"file_truncated: gzip data corrupt after {len(out)} bytes; the CSV before it was read, the rest is lost")
            break
        if not d.eof:
            if not out:
                raise EOFError("gzip stream ends before any data")
            log.warning("%s: gzip stream ends early (file cut short); %d bytes of CSV salvaged", path, len(out))
            if notes is not None:
                notes.append(f"file_truncated: gzip stream ends early (file cut short); {len(out)} bytes of CSV salvaged, the rest is lost")
            break
        data = d.unused_data
    return bytes(out)


def _cut_last_line(data: bytes) -> tuple[bytes, tuple[list[str], list[str]] | None]:
    """``data`` without a last line cut mid-row (no final newline, fewer fields than the header),
    and, when there was one, (header fields, that line's fields).

    polars pads such a row with nulls (``truncate_ragged_lines``), and the
    cleaning would then repair the missing values as if they were dropouts.
    """
    if not data or data.endswith(b"\n"):
        return data, None
    last_nl = data.rfind(b"\n")
    if last_nl < 0:
        return data, None
    # a newline inside a quoted field is not a record boundary: cut only where the quotes balance
    if data.count(b'"', 0, last_nl + 1) % 2:
        return data, None
    header, last = _csv_fields(data[: data.find(b"\n")]), _csv_fields(data[last_nl + 1 :])
    if any(f.strip() for f in last) and len(last) < len(header):
        return data[: last_nl + 1], (header, last)
    return data, None


def _csv_fields(line: bytes) -> list[str]:
    """The fields of one CSV line (quotes honoured, a byte-order mark and CR removed)."""
    text = line.decode("utf-8", "replace").lstrip("\ufeff").rstrip("\r")
    try:
        return next(csv.reader([text]), [])
    except csv.Error:  # a stray carriage return inside the line (binary garbage): plain commas then
        return text.split(",")


_RAGGED = "__evpipe_fields__"


def _ragged_rows(data: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """(fields in the header, data-row indices whose field count differs, their counts).

    polars pads a short row with nulls and cuts a long one (``truncate_ragged_lines``),
    silently: a row cut in the middle of a file would pass as a row with missing values,
    later "repaired" under rules that name the wrong cause. Counted on the bytes (one
    comma per field boundary) where the file has no quotes; with quotes the csv module
    reads each line. Empty lines are left to the missing-key rule.
    """
    empty = (0, np.zeros(0, np.int64), np.zeros(0, np.int64))
    if not data:
        return empty
    if b'"' in data:
        lines = data.split(b"\n")
        fields = [_csv_fields(ln) if ln.strip(b"\r") else None for ln in lines]
        counts = np.array([len(f) if f is not None else -1 for f in fields], np.int64)
        trailing = np.array([f is not None and len(f) > 1 and f[-1] == "" for f in fields], bool)
    else:
        buf = np.frombuffer(data, np.uint8)
        nl = np.flatnonzero(buf == ord("\n"))
        ends = np.r_[nl, buf.size]
        starts = np.r_[0, nl + 1]
        commas = np.flatnonzero(buf == ord(","))
        counts = np.searchsorted(commas, ends) - np.searchsorted(commas, starts) + 1
        has_cr = (np.take(buf, np.clip(ends - 1, 0, buf.size - 1)) == ord("\r")) & (ends > starts)
        blank = (ends - starts) - has_cr <= 0
        counts = np.where(blank, -1, counts)
        last = np.clip(ends - 1 - has_cr, 0, buf.size - 1)
        trailing = (ends - starts - has_cr > 0) & (np.take(buf, last) == ord(","))
    if counts.size and data.endswith(b"\n"):
        counts, trailing = counts[:-1], trailing[:-1]  # after the final newline there is no line
    if counts.size < 2:
        return empty
    header, rows = int(counts[0]), counts[1:]
    # a logger that ends every data line with a comma: one empty field more than the header
    # names, which the reader cuts; every such file had been quarantined as "empty_file: no data
    # rows". Only as the file's convention (every data line so): one such line among others is a
    # row with a stray comma, whose values cannot be placed.
    lines = rows >= 0
    if lines.any() and ((rows[lines] == header + 1) & trailing[1:][lines]).all():
        return header, np.zeros(0, np.int64), np.zeros(0, np.int64)
    bad = np.flatnonzero((rows != header) & lines)
    return header, bad, rows[bad]


def _read_raw(path: Path) -> tuple[pl.DataFrame, tuple[list[str], list[str]] | None, list[str], tuple[int, int] | None]:
    """The file as read, a CSV's last line cut mid-row left out.

    Returns (frame, (header, cut line) fields or None, notes on the file, ragged): where
    rows have another field count than the header, ``ragged`` is (header fields, first
    such data row, 1-based) and the frame holds each row's count in column ``_RAGGED``
    (0 where it matches).
    """
    name = path.name.lower()
    notes: list[str] = []
    try:
        if name.endswith(".parquet"):
            return pl.read_parquet(path), None, notes, None
        data = _gunzip_salvage(path, notes) if name.endswith(".gz") else path.read_bytes()
        data, cut = _cut_last_line(data)
        source = io.BytesIO(data)
        # Everything as text first: a single "ERR" in a numeric column must cost
        # one value, not the whole file.
        frame = pl.read_csv(
            source,
            infer_schema=False,
            null_values=["", "NA", "NaN", "nan", "null", "NULL", "None"],
            truncate_ragged_lines=True,
            encoding="utf8-lossy",
        )
        n_header, ragged, n_fields = _ragged_rows(data)
        if ragged.size and ragged.max() < frame.height:
            frame = frame.with_columns(pl.Series(_RAGGED, np.zeros(frame.height, np.int32)).scatter(ragged, n_fields.astype(np.int32)))
            return frame, cut, notes, (n_header, int(ragged[0]) + 1)
        return frame, cut, notes, None
    except (Exception, pl.exceptions.PanicException) as exc:  # polars raises several types for broken files, and panics on some
        raise QuarantineError(path, "file_unreadable", f"{type(exc).__name__}: {exc}".splitlines()[0]) from exc


def _parse_timestamp(col: pl.Series) -> tuple[pl.Series, pl.Series | None]:
    """Parse ISO-8601 timestamps to UTC; returns (parsed, rows assumed UTC or None).

    Timestamps with an offset are converted to UTC. Ones without an offset
    are taken as UTC (the contract says UTC) and marked, so the report says,
    for the trips and rows concerned, that an assumption was made.
    """
    if col.dtype == pl.Datetime:
        if col.dtype.time_zone is None:
            return col.dt.replace_time_zone("UTC").dt.cast_time_unit("us"), col.is_not_null()
        return col.dt.convert_time_zone("UTC").dt.cast_time_unit("us"), None
    if col.dtype == pl.Null:
        return pl.Series("timestamp", [None] * col.len(), dtype=pl.Datetime("us", "UTC")), None
    col = _as_text(col).str.strip_chars()
    aware = _first_parse(col, ISO_FORMATS_AWARE, aware=True)
    if aware.null_count() == col.null_count():  # aware is null only where col is (see _first_parse)
        return aware.alias("timestamp"), None  # every value had an offset: none is read as naive
    naive = _first_parse(col, ISO_FORMATS_NAIVE, aware=False)
    use_naive = aware.is_null() & naive.is_not_null()
    if not use_naive.any():
        return aware.alias("timestamp"), None
    out = pl.select(pl.when(use_naive).then(naive).otherwise(aware)).to_series()
    return out.alias("timestamp"), use_naive


def _first_parse(col: pl.Series, formats: tuple[str, ...], aware: bool) -> pl.Series:
    """Each value parsed by the first format that fits, then by inference; null when none does.

    ``out`` is null wherever ``col`` is (a null parses to null), so the values
    still to parse are ``out.null_count() - col.null_count()``.
    """
    out = pl.Series("timestamp", [None] * col.len(), dtype=pl.Datetime("us", "UTC"))
    first = True
    for fmt in (*formats, None):
        if out.null_count() == col.null_count():
            break
        try:
            if aware and fmt is None:
                # inference without a zone: given time_zone="UTC" it read a value without offset as
                # UTC and counted it as having one (an outside trial's naive log passed unremarked)
                got = col.str.to_datetime(None, strict=False, time_unit="us")
                if got.dtype.time_zone is not None:
                    got = got.dt.convert_time_zone("UTC")
            elif aware:
                got = col.str.to_datetime(fmt, time_zone="UTC", strict=False, time_unit="us")
            else:
                got = col.str.to_datetime(fmt, strict=False, time_unit="us").dt.replace_time_zone("UTC")
        except pl.exceptions.PolarsError:
            continue  # inference found no format for these values: they stay unparsed
        if aware and got.dtype.time_zone is None:  # inference chose a naive format
            continue
        if first:  # nothing parsed yet: the result is what this format gives
            out, first = got.alias("timestamp"), False
            continue
        todo = out.is_null() & col.is_not_null()
        out = pl.select(pl.when(todo).then(got).otherwise(out)).to_series().alias("timestamp")
    return out


def _as_text(col: pl.Series) -> pl.Series:
    """Any flat column as text (binary decoded leniently, durations and times via str)."""
    if col.dtype == pl.Binary:
        return pl.Series(col.name, [None if v is None else v.decode("utf-8", "replace") for v in col.to_list()], dtype=pl.String)
    try:
        return col.cast(pl.String, strict=False)
    except pl.exceptions.PolarsError:
        return pl.Series(col.name, [None if v is None else str(v) for v in col.to_list()], dtype=pl.String)


def _check_column_types(raw: pl.DataFrame, path: Path) -> None:
    """Quarantine a file whose contract column has a type no value of it can be read from.

    A numeric column may come as numbers or text; a text column as text,
    categories or numbers (vehicle 17); the timestamp as text or a Parquet
    timestamp. Nested values (lists, structs), booleans and durations where a
    measurement belongs, or a timestamp that is a bare number or a date
    without a time, say the file is not in the contract's shape.
    """
    for name, want in CONTRACT_SAMPLE_COLUMNS.items():
        if name not in raw.columns:
            continue
        got = raw[name].dtype
        if name == "timestamp":
            ok = isinstance(got, (pl.String, pl.Null, pl.Categorical, pl.Enum, pl.Datetime))
            expected = "ISO-8601 text or a Parquet timestamp"
        elif want == pl.String():
            ok = not (got.is_nested() or got == pl.Object)
            expected = "text"
        else:
            ok = got.is_numeric() or isinstance(got, (pl.String, pl.Null, pl.Categorical, pl.Enum))
            expected = "a number"
        if not ok:
            raise QuarantineError(path, "column_wrong_type", f"column {name} holds {got}, expected {expected}")


def _normalise_names(raw: pl.DataFrame, path: Path) -> pl.DataFrame:
    """Trim spaces and a byte-order mark from column names; a contract column twice is ambiguous.

    A contract column that appears twice (exactly, which the CSV reader
    renames ``<name>_duplicated_0``, or after trimming) cannot be read
    without guessing which copy is right, so the file is quarantined.
    Unknown columns whose trimmed names collide keep their names as read.
    """
    cleaned = [c.replace("\ufeff", "").strip() for c in raw.columns]
    # A header without a name: a trailing comma (many loggers write one) gives an empty
    # column, dropped; one with values is kept as an extra column under its position.
    unnamed = [i for i, n in enumerate(cleaned) if not n]
    if unnamed:
        empty = {raw.columns[i] for i in unnamed if raw[raw.columns[i]].null_count() == raw.height}
        keep = [i for i, c in enumerate(raw.columns) if c not in empty]
        raw = raw.select([raw.columns[i] for i in keep])
        cleaned = [cleaned[i] or f"unnamed_column_{i + 1}" for i in keep]
    bases = Counter(b for b in (re.sub(r"_duplicated_\d+$", "", n) for n in cleaned) if b in CONTRACT_SAMPLE_COLUMNS)
    twice = sorted(b for b, k in bases.items() if k > 1)
    if twice:
        raise QuarantineError(path, "duplicate_column", f"column {', '.join(twice)} appears more than once")
    count = Counter(cleaned)
    return raw.rename({c: n for c, n in zip(raw.columns, cleaned, strict=True) if n != c and count[n] == 1 and n not in raw.columns})


RESERVED_COLUMNS = frozenset(DERIVED_SAMPLE_COLUMNS) | {"month"}
"""Names evpipe gives columns of its own: what the cleaning and derivation add, and the samples'
Hive partition ``month``. A log's extra column of such a name was overwritten by the derived
value without a word (``grade_pct``, ``distance_m``), or written beside the partition's ``month``."""


def _rename_reserved(raw: pl.DataFrame) -> tuple[pl.DataFrame, dict[str, str]]:
    """Extra columns named like evpipe's own renamed ``<name>_logged``; returns (frame, old -> new)."""
    renamed = {}
    for c in raw.columns:
        if c in RESERVED_COLUMNS and c not in CONTRACT_SAMPLE_COLUMNS:
            new, k = f"{c}_logged", 2
            while new in raw.columns or new in renamed.values():
                new, k = f"{c}_logged_{k}", k + 1
            renamed[c] = new
    return (raw.rename(renamed), renamed) if renamed else (raw, renamed)


_TEXT_DTYPES = (pl.String, pl.Null, pl.Categorical, pl.Enum)
_TMP = "\x00evpipe:"
"""Prefix of the working columns of ``to_contract``: no column a file names can clash with them."""


def _text_expr(raw: pl.DataFrame, name: str, dtype: pl.DataType) -> pl.Expr:
    """``_as_text(raw[name])`` as an expression; dtypes only ``_as_text`` reads rightly come as its eager result."""
    if isinstance(dtype, _TEXT_DTYPES) or dtype.is_integer() or dtype.is_float():
        return pl.col(name).cast(pl.String, strict=False)
    return pl.lit(_as_text(raw[name]))


def _count_by_trip(keys: pl.DataFrame, mask: pl.Series) -> list[tuple[str, str, int]]:
    """(vehicle_id, trip_id, rows) of the rows in ``mask``, in order of first appearance (as a Counter of them)."""
    got = keys.filter(mask).group_by("v", "t", maintain_order=True).len()
    return list(got.iter_rows())


_TS = _TMP + "timestamp"
_TS_OUT_OF_RANGE = _TMP + "timestamp_out_of_range"

ROW_RULES = ("bad_row:missing_key", "bad_row:vehicle_id_too_long", "bad_row:timestamp_out_of_range", "bad_row:timestamp", "bad_row:speed")
"""The rules that drop a row, in the order a row is tested (it counts under the first that fails)."""


def _expr_only(dtype: pl.DataType) -> bool:
    """``_text_expr`` reads a column of this dtype as an expression (no literal of the file's values)."""
    return isinstance(dtype, _TEXT_DTYPES) or dtype.is_integer() or dtype.is_float()


def _column_exprs(schema: pl.Schema, raw: pl.DataFrame | None):
    """The steps of ``to_contract``'s query for a schema: (cast, finite, suspects, levels_only, texts).

    ``raw`` is needed only for a column ``_expr_only`` rejects.
    """
    cast: list[pl.Expr] = []  # text stripped and cast, and whether the file had a value
    finite: list[pl.Expr] = []  # NaN and inf carry no measurement: missing
    suspects: dict[str, pl.Expr] = {}  # name -> rows that may have lost a value (a superset, see below)
    levels_only: list[pl.Expr] = []  # categories outside the levels: missing
    texts: dict[str, pl.Expr] = {}  # name -> stripped text as read
    for name, dtype in CONTRACT_SAMPLE_COLUMNS.items():
        if name == "timestamp":
            cast.append(pl.col(_TS).alias(name))
            continue
        if name not in schema:
            cast.append(pl.lit(None, dtype).alias(name))
            continue
        src_dtype = schema[name]
        was = _text_expr(raw, name, src_dtype).str.strip_chars()
        texts[name] = was
        if dtype == pl.String():
            out = was.str.to_lowercase() if name in CATEGORICAL_LEVELS else was
            if name in ("vehicle_id", "trip_id"):
                # a blank key is no key: stored as '' it named a folder DuckDB reads back as '_',
                # and the trip's samples vanished from the samples view
                out = pl.when(out == "").then(None).otherwise(out)
        else:
            text_like = isinstance(src_dtype, (pl.String, pl.Categorical, pl.Enum))
            out = was.cast(dtype, strict=False) if text_like else pl.col(name).cast(dtype, strict=False)
            finite.append(pl.when(pl.col(name).is_finite()).then(pl.col(name)).otherwise(None).alias(name))
        cast.append(out.alias(name))
        if name in ("vehicle_id", "trip_id", "speed_kmh"):
            continue  # these make the row unusable: counted once below, as bad_row
        # A value is lost where the file had text (not null, not blank) and the
        # typed value is null. The text is null exactly where the source is, so
        # "source not null and typed null" holds every lost value; the few rows
        # it holds are checked against the text below.
        cast.append(pl.col(name).is_not_null().alias(f"{_TMP}present:{name}"))
        suspect = pl.col(f"{_TMP}present:{name}") & pl.col(name).is_null()
        if name in CATEGORICAL_LEVELS:
            levels = CATEGORICAL_LEVELS[name]
            suspect = suspect | (pl.col(name).is_not_null() & ~pl.col(name).is_in(levels))
            levels_only.append(pl.when(pl.col(name).is_in(levels)).then(pl.col(name)).otherwise(None).alias(name))
        suspects[name] = suspect.alias(f"{_TMP}suspect:{name}")
    return cast, finite, suspects, levels_only, texts


@functools.lru_cache(maxsize=64)
def _cached_column_exprs(schema_items: tuple):
    """``_column_exprs`` of a schema whose columns are all ``_expr_only`` (a file's logs share a few schemas)."""
    return _column_exprs(pl.Schema(dict(schema_items)), None)


@functools.lru_cache(maxsize=64)
def _row_rule_exprs(too_long: tuple[str, ...]) -> list[pl.Expr]:
    """Per row, the index in ``ROW_RULES`` of its first failing rule (null if none), and its key with nulls as ``?``."""
    masks = {
        "bad_row:missing_key": pl.col("vehicle_id").is_null() | pl.col("trip_id").is_null(),
        "bad_row:vehicle_id_too_long": pl.col("vehicle_id").is_in(list(too_long)),
        "bad_row:timestamp_out_of_range": pl.col(_TS_OUT_OF_RANGE),
        "bad_row:timestamp": pl.col("timestamp").is_null(),
        "bad_row:speed": pl.col("speed_kmh").is_null(),
    }
    # Each row counted once, under its first failing rule.
    first_rule = pl.when(False).then(pl.lit(None, pl.UInt8))
    for k, name in enumerate(ROW_RULES):
        first_rule = first_rule.when(masks[name]).then(pl.lit(k, pl.UInt8))
    return [
        first_rule.otherwise(None).alias(_TMP + "rule"),
        pl.col("vehicle_id").fill_null("?").alias(_TMP + "v"),
        pl.col("trip_id").fill_null("?").alias(_TMP + "t"),
    ]


def to_contract(raw: pl.DataFrame, path: Path) -> tuple[pl.DataFrame, RowRejects]:
    """Cast a raw frame to contract columns and dtypes, rejecting unusable rows.

    Needs the required contract columns; keeps unknown extra columns as text
    or as read. Returns the typed frame and the rejects.

    The casts, value checks and row rules of all columns are one polars
    query each (a few per file, not a few per column), because a file holds
    only a few thousand rows and the per-call overhead dominated.
    """
    raw = _normalise_names(raw, path)
    raw, renamed = _rename_reserved(raw)
    missing = [c for c in REQUIRED_SAMPLE_COLUMNS if c not in raw.columns]
    if missing:
        reason = "missing " + ", ".join(missing)
        header = " ".join(raw.columns)
        other = next((sep for sep in (";", "\t", "|") if sep in header), None)
        if other is not None and raw.width <= 2:
            reason += f" (the header is split by {other!r}, not ','; the trip-log contract is comma-separated; for a real-data set pass its --source)"
        trips = None
        if "vehicle_id" in raw.columns and "trip_id" in raw.columns:
            keys = raw.select(pl.col("vehicle_id").cast(pl.String).str.strip_chars(), pl.col("trip_id").cast(pl.String).str.strip_chars()).drop_nulls()
            trips = [(v, t, n) for v, t, n in keys.group_by("vehicle_id", "trip_id", maintain_order=True).len().iter_rows()]
        raise QuarantineError(path, "missing_required_columns", reason, trips)
    if raw.height == 0:
        raise QuarantineError(path, "empty_file", "no data rows")
    _check_column_types(raw, path)

    rejects = RowRejects()
    if renamed:
        rejects.notes.append(
            f"extra_column_renamed: {', '.join(renamed)} {'is' if len(renamed) == 1 else 'are'} evpipe's own (derived or partition) column names; "
            f"the file's kept as {', '.join(renamed.values())}"
        )
    ts, naive = _parse_timestamp(raw["timestamp"])
    outside = (ts < TIMESTAMP_MIN) | (ts >= TIMESTAMP_MAX)
    ts_out_of_range = (ts.is_not_null() & outside) if ts.null_count() else outside
    any_out_of_range = bool(ts_out_of_range.any())
    if any_out_of_range:
        ts = pl.select(pl.when(ts_out_of_range).then(None).otherwise(ts)).to_series().alias("timestamp")

    # Per contract column: the typed value and, for the value checks, the rows
    # where a value present in the file may have been lost. One lazy query in
    # steps, each on the columns the step before materialised. The parsed
    # timestamps and their range check come in as working columns, so the
    # expressions depend on the file's schema only and are built once per
    # schema (building them cost as much as a third of the query).
    schema = raw.schema
    if all(_expr_only(schema[n]) for n in CONTRACT_SAMPLE_COLUMNS if n != "timestamp" and n in schema):
        plan = _cached_column_exprs(tuple(schema.items()))
    else:  # a column only _as_text reads rightly: its text comes as a literal of this file
        plan = _column_exprs(schema, raw)
    cast, finite, suspects, levels_only, texts = plan
    source = pl.DataFrame([*raw.get_columns(), ts.alias(_TS), ts_out_of_range.alias(_TS_OUT_OF_RANGE)])
    extras = [c for c in raw.columns if c not in CONTRACT_SAMPLE_COLUMNS]
    lf = source.lazy().select(*cast, pl.col(_TS_OUT_OF_RANGE), *extras)
    if finite:
        lf = lf.with_columns(finite)
    if suspects:
        lf = lf.with_columns(suspects.values())
    if levels_only:
        lf = lf.with_columns(levels_only)
    # The row rules (below), evaluated in the same query. A vehicle id too long
    # as a folder name: tested on the distinct ids, as read and stripped.
    distinct_ids = raw.select(texts["vehicle_id"].unique()).to_series().drop_nulls().to_list()
    too_long = tuple(v for v in distinct_ids if len(quote(v, safe="-_.")) > VEHICLE_ID_MAX_CHARS)
    lf = lf.with_columns(_row_rule_exprs(too_long))
    typed = lf.collect(engine="in-memory")  # the streaming engine costs ~0.3 ms more per query at this size
    n_suspect = [typed[f"{_TMP}suspect:{n}"].sum() for n in suspects]
    frame = pl.DataFrame([typed[c] for c in (*CONTRACT_SAMPLE_COLUMNS, *extras)])
    keys = pl.DataFrame([typed[_TMP + "v"].alias("v"), typed[_TMP + "t"].alias("t")])

    # Values that were present in the file but did not parse.
    for name, n in zip(suspects, n_suspect, strict=True):
        if not n:
            continue
        text = raw.select(texts[name]).to_series()
        if name in CATEGORICAL_LEVELS:
            typed_value = text.str.to_lowercase()  # before the levels check
            bad = (text.is_not_null() & (text != "") & typed_value.is_null()) | (typed_value.is_not_null() & ~typed_value.is_in(CATEGORICAL_LEVELS[name]))
        else:
            bad = text.is_not_null() & (text != "") & frame[name].is_null()
        if not bad.any():
            continue
        rule = "category_invalid" if name in CATEGORICAL_LEVELS else "value_unparseable"
        for v, t, k in _count_by_trip(keys, bad):
            rejects.nulled[(v, t, f"{rule}:{name}")] += k
        example = text.filter(bad).head(1).to_list()
        rejects.details[f"{rule}:{name}"] = f"{name} value {example[0]!r} is not valid" if example else name

    if naive is not None:
        # the rows without an offset, by their trip (a file's other trips, with offsets, are not flagged)
        for v, t, k in _count_by_trip(keys, naive):
            rejects.nulled[(v, t, "timestamp_naive_assumed_utc")] += k
        rejects.details["timestamp_naive_assumed_utc"] = "timestamps without offset taken as UTC"

    failed = typed[_TMP + "rule"]
    any_dropped = failed.null_count() < failed.len()
    if any_dropped:
        counts = (
            pl.DataFrame({"rule": failed})
            .with_columns(keys)
            .filter(pl.col("rule").is_not_null())
            .group_by("rule", "v", "t", maintain_order=True)
            .len()
            .sort("rule", maintain_order=True)
        )
        names = ROW_RULES
        for k, v, t, n in counts.iter_rows():
            rejects.dropped[(v, t, names[k])] += n
    rejects.details.setdefault("bad_row:missing_key", "row without vehicle_id or trip_id")
    rejects.details.setdefault("bad_row:timestamp", "timestamp missing or not ISO-8601")
    rejects.details.setdefault("bad_row:vehicle_id_too_long", f"vehicle_id longer than {VEHICLE_ID_MAX_CHARS} characters as a file name")
    if any_out_of_range:
        example = _as_text(raw["timestamp"]).filter(ts_out_of_range).head(1).to_list()[0]
        rejects.details["bad_row:timestamp_out_of_range"] = f"timestamp outside {TIMESTAMP_MIN.year}-{TIMESTAMP_MAX.year - 1} (e.g. {example!r}): the logger's clock is wrong"
    bad_speed = []
    if frame["speed_kmh"].null_count():
        bad_speed = _as_text(raw["speed_kmh"]).filter(frame["speed_kmh"].is_null()).drop_nulls().head(1).to_list()
    example = f" (e.g. {bad_speed[0]!r})" if bad_speed else ""
    rejects.details.setdefault("bad_row:speed", f"speed_kmh missing or not a number{example}")
    if any_dropped:
        # where to look in the file: the first data row (1 = the row after a CSV's header) each rule dropped
        firsts = pl.DataFrame({"rule": failed}).with_row_index().filter(pl.col("rule").is_not_null()).group_by("rule").agg(pl.col("index").min())
        for k, i in firsts.iter_rows():
            rejects.details[ROW_RULES[k]] = f"{rejects.details[ROW_RULES[k]]}; first at data row {i + 1}"
        frame = frame.filter(failed.is_null())
    return frame, rejects


def read_file(path: Path) -> tuple[pl.DataFrame, RowRejects]:
    """Read one native log file (CSV, CSV.gz or Parquet) into contract columns."""
    path = Path(path)
    raw, cut, notes, ragged = _read_raw(path)
    dropped_ragged = None
    if ragged is not None:
        # rows with more or fewer fields than the header: their values cannot be trusted to sit
        # in the right columns (a short row is a line cut mid-file, a long one often an
        # unquoted separator inside a value), so they are dropped as bad rows, by trip
        bad = raw[_RAGGED] > 0
        dropped_ragged = raw.filter(bad)
        raw = raw.filter(~bad).drop(_RAGGED)
    try:
        frame, rejects = to_contract(raw, path)
    except QuarantineError as exc:
        if exc.rule != "empty_file" or dropped_ragged is None:
            raise
        # every row was dropped for its field count: "no data rows" sent a trial looking for the wrong thing
        counts = sorted(set(dropped_ragged[_RAGGED].to_list()))
        hint = " (a value with an unquoted comma in it, such as a decimal comma?)" if counts == [ragged[0] + 1] else ""
        raise QuarantineError(
            path, "no_usable_rows",
            f"every one of the {dropped_ragged.height} data rows has {' or '.join(map(str, counts))} fields where the header has {ragged[0]}{hint}",
        ) from exc  # fmt: skip
    rejects.notes += notes
    if dropped_ragged is not None and dropped_ragged.height:
        cols = [c.strip().lower() for c in dropped_ragged.columns]
        key_at = [cols.index(k) if k in cols else None for k in ("vehicle_id", "trip_id")]
        for row in dropped_ragged.iter_rows():
            n = row[-1]
            # a key is trusted only if its field lay within the row: a short row lost the rest
            v, t = (str(row[i]).strip() if i is not None and i < n and row[i] not in (None, "") else None for i in key_at)
            key = (v, t, "bad_row:field_count") if v and t else (None, None, "bad_row:missing_key")
            rejects.dropped[key] += 1
        n_header, first_row = ragged
        rejects.details["bad_row:field_count"] = f"row with {dropped_ragged[_RAGGED][0]} fields where the header has {n_header}: its values cannot be placed in their columns; first at data row {first_row}"
    if cut:
        names = [c.strip().lower() for c in cut[0]]
        fields = [c.strip() for c in cut[1]]
        # a key is trusted only if complete: not the last (possibly cut) field
        v, t = (fields[names.index(k)] if k in names and names.index(k) < len(fields) - 1 else None for k in ("vehicle_id", "trip_id"))
        key = (v, t, "bad_row:truncated_line") if v and t else (None, None, "bad_row:missing_key")
        rejects.dropped[key] += 1
        rejects.details["bad_row:truncated_line"] = f"the last line is cut short ({len(fields)} of {len(names)} fields, no final newline): the file ends mid-row"
        rejects.notes.append(f"file_truncated: the last line is cut short ({len(fields)} of {len(names)} fields); that row is dropped")
        log.warning("%s: the last line is cut short (%d of %d fields, no final newline): that row is dropped", path, len(fields), len(names))
    return frame, rejects


def read_vehicles(directory: Path) -> tuple[pl.DataFrame, list[str]]:
    """Every vehicle table under ``directory`` merged; returns (table, warnings)."""
    from pipeline.schema import VEHICLE_COLUMNS

    directory = Path(directory)
    root = directory if directory.is_dir() else directory.parent
    frames, warnings = [], []
    for p in listing.walk(root).files:  # a vehicle table in a symlinked folder too
        if p.name.lower() not in VEHICLE_TABLE_NAMES:
            continue
        try:
            raw = pl.read_parquet(p) if p.name.lower().endswith(".parquet") else pl.read_csv(p, infer_schema=False)
        except Exception as exc:
            warnings.append(f"{p}: vehicle_table_unreadable: {exc}".splitlines()[0])
            continue
        raw = raw.rename({c: c.strip() for c in raw.columns})
        if "vehicle_id" not in raw.columns:
            warnings.append(f"{p}: vehicle_table_invalid: no vehicle_id column")
            continue
        # values as text, trimmed as the logs' ids are (" EV02 " is EV02, " 1264.1 " a number);
        # blank is null
        text = raw.select(
            [
                (pl.col(c).cast(pl.String, strict=False).str.strip_chars().replace("", None) if c in raw.columns else pl.lit(None, pl.String)).alias(c)
                for c in VEHICLE_COLUMNS
            ]
        ).with_row_index("_row")
        typed = text.with_columns(pl.col(c).cast(t, strict=False) for c, t in VEHICLE_COLUMNS.items() if t != pl.String())
        for c, t in VEHICLE_COLUMNS.items():
            if t == pl.String():
                continue
            bad = typed.filter(pl.col(c).is_null() & text[c].is_not_null())
            if bad.height:
                what = ", ".join(f"{v or '?'}: {x!r}" for v, x in list(zip(bad["vehicle_id"].to_list(), text[c].gather(bad["_row"]).to_list(), strict=True))[:5])
                warnings.append(f"{p}: vehicle_table_value_unreadable: {c} is not a number ({what}); left blank, so the models identify it or take a default")
        if (missing := typed.filter(pl.col("vehicle_id").is_null()).height) > 0:
            warnings.append(f"{p}: vehicle_table_invalid: {missing} row{'s' if missing != 1 else ''} without a vehicle_id, ignored")
        typed = typed.filter(pl.col("vehicle_id").is_not_null())
        dupes = typed.filter(pl.col("vehicle_id").is_duplicated())["vehicle_id"].unique(maintain_order=True).to_list()
        if dupes:
            warnings.append(f"{p}: vehicle_table_duplicate: {', '.join(dupes[:5])} listed more than once; the last row kept")
        frames.append((p, typed.drop("_row")))
    if not frames:
        return pl.DataFrame(schema=VEHICLE_COLUMNS), warnings
    seen: dict[str, Path] = {}
    for p, f in frames:
        for vid in f["vehicle_id"].unique(maintain_order=True).to_list():
            if vid in seen and seen[vid] != p:
                warnings.append(f"{p}: vehicle_table_duplicate: {vid} also in {seen[vid]}; this file's row kept")
            seen[vid] = p
    table = pl.concat([f for _, f in frames]).unique("vehicle_id", keep="last", maintain_order=True)
    return table, warnings

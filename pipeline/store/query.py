"""Read-only SQL on the published results, for `evpipe sql`, the checks and the dashboard.

Untrusted SQL (the dashboard's SQL page, ``evpipe sql``) meets four walls, each
tested in ``tests/store/test_query_security.py``:

1. **Statement type.** DuckDB's own parser (``duckdb.extract_statements``)
   must find exactly one statement, a SELECT (which covers WITH, FROM-first,
   DESCRIBE, SHOW, SUMMARIZE) or an EXPLAIN of a SELECT. ``EXPLAIN ANALYZE``
   runs the statement it explains, so an explained COPY or CREATE is refused
   too. Everything else (CREATE, INSERT, COPY, ATTACH, INSTALL/LOAD, SET,
   PRAGMA, CALL, several statements) never reaches a connection.
2. **Connection.** A fresh in-memory connection with the database attached
   READ_ONLY (``pipeline.store.db.connect_readonly``); with ``lock_down`` it
   has ``enable_external_access = false`` with only the database file and its
   Parquet folders allowed (the ``samples`` and ``sample_predictions`` views
   are bound before the lock) and ``lock_configuration = true``, so a file or
   URL outside the database cannot be read and no setting can be changed.
3. **Limits.** At most ``max_rows`` rows are fetched (results stream, so a
   huge result is never materialised) and a timer interrupts the query after
   ``timeout_s``; ``memory_limit`` caps DuckDB's memory where asked.
4. **Messages.** Errors become one line (no DuckDB caret excerpt, no Python
   traceback) with server paths the user did not type replaced by
   ``<server path>``: ``QueryRefused`` for what is not allowed, ``QueryFailed``
   for a read-only query DuckDB could not run, ``QueryTimeout`` for the time
   limit.
"""

from __future__ import annotations

import io
import json
import logging
import math
import re
import shutil
import threading
from pathlib import Path

import duckdb
import polars as pl
import pyarrow as pa

from pipeline.store.db import connect_readonly
from pipeline.store.paths import sql_files

log = logging.getLogger(__name__)

READ_ONLY_STATEMENTS = {duckdb.StatementType.SELECT, duckdb.StatementType.EXPLAIN}
ALLOWED = "only one read-only query (SELECT, WITH, FROM, DESCRIBE, SHOW, SUMMARIZE, EXPLAIN SELECT) is allowed"


class QueryRefused(Exception):
    """The query is not a single read-only statement, or it reaches outside the database."""


class QueryFailed(Exception):
    """A read-only query that DuckDB could not run (syntax, unknown table, memory); one clean line."""


class QueryTimeout(QueryFailed, TimeoutError):
    """The query ran longer than its time limit and was interrupted."""


def check_read_only(query: str) -> str:
    """Return the one statement in ``query`` if it only reads; raise QueryRefused otherwise."""
    try:
        statements = duckdb.extract_statements(query)
    except duckdb.Error as exc:
        raise QueryRefused(f"cannot parse the query: {_one_line(str(exc))}") from None
    if not statements:
        raise QueryRefused("no statement to run (only comments or blanks)")
    if len(statements) != 1:
        raise QueryRefused(f"one statement at a time, got {len(statements)}")
    st = statements[0]
    if st.type not in READ_ONLY_STATEMENTS:
        raise QueryRefused(f"{ALLOWED}; this is {_statement_name(st)}")
    if st.type == duckdb.StatementType.EXPLAIN:
        _check_explained(st.query)
    return st.query


def _statement_name(st) -> str:
    names = {"VARIABLE_SET": "SET", "MULTI": "a multi-statement command (PIVOT creates a type first; use count(*) FILTER (WHERE ...) instead)"}
    return names.get(st.type.name, st.type.name)


def _check_explained(text: str) -> None:
    """Refuse an EXPLAIN [ANALYZE] [(options)] whose explained statement is not a SELECT.

    ``EXPLAIN ANALYZE`` executes what it explains: without this check
    ``EXPLAIN ANALYZE COPY ... TO '<samples folder>/x.parquet'`` writes a file.
    """
    all_tokens = duckdb.tokenize(text)
    ends = [o for o, _ in all_tokens[1:]] + [len(text)]
    tokens = [(o, e, text[o:e].strip().lower()) for (o, kind), e in zip(all_tokens, ends, strict=True) if kind != duckdb.token_type.comment]
    i = 1 if tokens and tokens[0][2] == "explain" else 0
    if i < len(tokens) and tokens[i][2] in ("analyze", "analyse"):
        i += 1
    candidates = []
    if i < len(tokens):
        candidates.append(tokens[i][0])
        if tokens[i][2].startswith("("):  # an option list: EXPLAIN (FORMAT json) SELECT ...
            depth = 0
            for _o, e, word in tokens[i:]:
                depth += word.count("(") - word.count(")")
                if depth <= 0:
                    candidates.append(e)
                    break
    for start in candidates:
        try:
            inner = duckdb.extract_statements(text[start:])
        except duckdb.Error:
            continue
        if len(inner) == 1 and inner[0].type == duckdb.StatementType.SELECT:
            return
    raise QueryRefused(f"{ALLOWED}; EXPLAIN is allowed only for a SELECT (EXPLAIN ANALYZE runs the statement)")


# --- error messages -------------------------------------------------------------

# An absolute path: a slash not preceded by a word character, ':' (URLs), '/' or '.'.
_ABSOLUTE_PATH = re.compile(r"(?<![\w:/.~-])/[^\s'\"`,;()\[\]{}]+")
_ALIAS = re.compile(r"\bevpipe_\d+_\d+\b")


def scrub_server_paths(text: str, db_path: Path | None = None, query: str = "") -> str:
    """``text`` with the database path and any absolute path the user did not type replaced.

    The user's own paths (``read_csv('/etc/passwd')``) are echoed, so the
    message stays clear; the database location and paths DuckDB adds (its
    extension directory, the temporary directory) are not.
    """
    if db_path is not None:
        text = text.replace(str(Path(db_path).resolve()), "<database>")
    text = _ALIAS.sub("db", text)
    return _ABSOLUTE_PATH.sub(lambda m: m.group(0) if m.group(0) in query else "<server path>", text)


def scrub_frame(frame: pl.DataFrame, db_path: Path) -> pl.DataFrame:
    """``frame`` with the database's folder and the working directory replaced in text columns.

    For results shown in a browser: ``duckdb_databases()`` or
    ``duckdb_settings()`` would otherwise show where the server keeps the
    database. Only folders at least two levels deep are replaced, so a
    database in ``/`` cannot turn every slash into a placeholder.
    """
    folders = []
    for folder, label in ((Path(db_path).resolve().parent, "<database folder>"), (Path.cwd(), "<server path>")):
        if len(folder.parts) >= 3:
            folders.append((str(folder), label))
    text_columns = [c for c, t in frame.schema.items() if t == pl.String]
    if not folders or not text_columns:
        return frame
    exprs = []
    for c in text_columns:
        e = pl.col(c)
        for folder, label in folders:
            e = e.str.replace_all(folder, label, literal=True)
        exprs.append(e)
    return frame.with_columns(exprs)


def _one_line(message: str) -> str:
    """DuckDB's message up to its caret excerpt (``LINE 1: ...``), on one line."""
    lines = []
    for line in message.strip().splitlines():
        if not line.strip() or line.startswith("LINE "):
            break
        lines.append(line.strip())
    return " ".join(lines) or "unknown error"


_ACCESS = re.compile(r'Cannot access (?:file|directory) ("[^"]*")')
_FILE_NAME_AS_TABLE = re.compile(r'Table with name (\S*[/\\.:]\S*) does not exist', re.IGNORECASE)


def _translate(exc: duckdb.Error, db_path: Path, query: str) -> Exception:
    """The exception to raise for a DuckDB error: refused (outside the database) or failed."""
    text = scrub_server_paths(_one_line(str(exc)), db_path, query)
    if isinstance(exc, duckdb.PermissionException) or "disabled by configuration" in text:
        if "extension" in text.lower():
            return QueryRefused("extensions cannot be installed or loaded: only DuckDB's built-in functions are available")
        m = _ACCESS.search(text)
        what = f"reach {m.group(1)}" if m else "reach a file or URL"
        return QueryRefused(f"the query tries to {what} outside the database; only the database's tables and views (trips, samples, trip_predictions, ...) can be queried")
    if "install" in text.lower() and "extension" in text.lower():
        return QueryRefused("extensions cannot be installed or loaded: only DuckDB's built-in functions are available")
    m = _FILE_NAME_AS_TABLE.search(text)
    if isinstance(exc, duckdb.CatalogException) and m:
        return QueryRefused(f"reading files is not allowed ({m.group(1)}): query the database's tables and views (trips, samples, trip_predictions, ...)")
    return QueryFailed(text)


# --- running --------------------------------------------------------------------


def _distinct_show_tables(statement: str) -> str:
    """``show tables`` once per name: the Parquet views are bound per connection as temporary views
    of the same names as the stored ones, which DuckDB would otherwise list twice."""
    if re.fullmatch(r"\s*show\s+tables\s*;?\s*", statement, flags=re.IGNORECASE):
        return "select distinct name from (show tables) order by name"
    return statement


def run_query(
    db_path: Path,
    query: str,
    *,
    max_rows: int = 10_000,
    timeout_s: float = 30.0,
    lock_down: bool = True,
    params: list | None = None,
    memory_limit: str | None = None,
) -> pl.DataFrame:
    """Run one read-only statement with a row limit and a time limit; returns at most ``max_rows`` rows.

    The statement runs on a fresh in-memory connection with the database
    attached READ_ONLY; with ``lock_down`` it cannot touch any other file.
    A query still running after ``timeout_s`` is interrupted (QueryTimeout).
    """
    return run_queries(db_path, [(query, params)], max_rows=max_rows, timeout_s=timeout_s, lock_down=lock_down, memory_limit=memory_limit)[0]


def run_queries(
    db_path: Path,
    queries: list[tuple[str, list | None]],
    *,
    max_rows: int = 10_000,
    timeout_s: float = 30.0,
    lock_down: bool = True,
    memory_limit: str | None = None,
) -> list[pl.DataFrame]:
    """Several read-only statements ``(sql, params)`` on one connection: one attach for a whole page.

    Every statement is checked before any runs; the time limit covers them all.
    """
    statements = [(_distinct_show_tables(check_read_only(q)), p) for q, p in queries]
    con = connect_readonly(db_path, lock_down=lock_down, memory_limit=memory_limit)
    timer = threading.Timer(timeout_s, con.interrupt)
    timer.start()
    try:
        return [_fetch(con, s, p, max_rows) for s, p in statements]
    except duckdb.InterruptException:
        raise QueryTimeout(f"the query ran longer than the time limit of {timeout_s:g} s and was stopped") from None
    except duckdb.Error as exc:
        raise _translate(exc, db_path, " ".join(q for q, _ in queries)) from None
    finally:
        timer.cancel()
        con.close()


def _fetch(con: duckdb.DuckDBPyConnection, statement: str, params: list | None, max_rows: int) -> pl.DataFrame:
    """At most ``max_rows`` rows of ``statement``, streamed through Arrow (about 50x faster than Python rows)."""
    rel = con.sql(statement, params=params or None)
    if rel is None:  # not a query (cannot happen after check_read_only, kept for safety)
        return pl.DataFrame()
    rel = _variants_as_text(rel)
    types = [str(t) for t in rel.types]
    reader = rel.to_arrow_reader(max(1, min(max_rows, 65_536)))
    batches, n = [], 0
    try:
        while n < max_rows:
            try:
                batch = reader.read_next_batch()
            except StopIteration:
                break
            batches.append(batch)
            n += batch.num_rows
    finally:
        reader.close()
    table = pa.Table.from_batches(batches, schema=reader.schema).slice(0, max_rows)
    names = _unique(table.column_names)
    try:
        frame = pl.from_arrow(table.rename_columns(names))
    except Exception:  # a type polars does not import from Arrow (INTERVAL): go through Python values
        return _frame_from_rows(rel, max_rows, names)
    # The frame keeps the dtypes callers always got from Python values: 64-bit
    # integers and floats, and HUGEINT (a sum of integers, decimal(38, 0) in
    # Arrow) as an integer.
    casts = []
    for c, duck_type in zip(frame.columns, types, strict=True):
        dtype = frame.schema[c]
        if dtype in (pl.Int8, pl.Int16, pl.Int32, pl.UInt8, pl.UInt16, pl.UInt32):
            casts.append(pl.col(c).cast(pl.Int64))
        elif dtype == pl.Float32:
            casts.append(pl.col(c).cast(pl.Float64))
        elif duck_type in ("HUGEINT", "UHUGEINT") and isinstance(dtype, pl.Decimal):
            s = frame[c].cast(pl.Int128)
            fits = s.null_count() == s.len() or (s.min() >= -(2**63) and s.max() < 2**63)
            casts.append(pl.col(c).cast(pl.Int64 if fits else pl.Int128))
    return frame.with_columns(casts) if casts else frame


def _variants_as_text(rel: duckdb.DuckDBPyRelation) -> duckdb.DuckDBPyRelation:
    """``rel`` with every column holding a VARIANT (``1::variant``, ``duckdb_settings().typed_value``) cast to VARCHAR.

    Arrow carries a VARIANT as a struct of two binary buffers (metadata and
    value): the CSV writer refused it (``ext[arrow.parquet.variant] cannot be
    written to CSV``), the table printed the raw bytes and JSON their hex.
    DuckDB's own cast gives the value's text (``1``, ``UTC``, ``[2]``).
    Columns are taken by position, so duplicate names need no care.
    """
    types = [str(t) for t in rel.types]
    if not any("VARIANT" in t for t in types):
        return rel
    columns = [
        f'cast(#{i} as varchar) as "{name.replace(chr(34), chr(34) * 2)}"' if "VARIANT" in t else f'#{i} as "{name.replace(chr(34), chr(34) * 2)}"'
        for i, (name, t) in enumerate(zip(rel.columns, types, strict=True), start=1)
    ]
    return rel.project(", ".join(columns))


def _frame_from_rows(rel: duckdb.DuckDBPyRelation, max_rows: int, names: list[str]) -> pl.DataFrame:
    """The slow path through Python values, for types Arrow-to-polars cannot take; odd columns become text."""
    rows = rel.limit(max_rows).fetchall()
    columns = {}
    for i, name in enumerate(names):
        values = [r[i] for r in rows]
        try:
            columns[name] = pl.Series(name, values, strict=False)
        except Exception:
            columns[name] = pl.Series(name, [None if v is None else str(v) for v in values], dtype=pl.String)
    return pl.DataFrame(columns)


def _unique(columns: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for c in columns:
        if c in seen:
            seen[c] += 1
            out.append(f"{c}_{seen[c]}")
        else:
            seen[c] = 0
            out.append(c)
    return out


# Rows a table or records display prints (the first ones); what it leaves out is said on
# stderr by `evpipe sql` (table_notice). Strings, lists and columns are never cut: a table
# wider than the terminal becomes records, which show every value whole.
TABLE_MAX_ROWS = 200


def format_result(frame: pl.DataFrame, fmt: str, width: int | None = None) -> str:
    """``csv``, ``json`` or ``table``; a table wider than ``width`` (default: the terminal's) is
    printed one record per block, column and value per line, as psql's expanded display
    (an empty one as its list of columns)."""
    if fmt == "csv":
        return csv_text(frame)
    if fmt == "json":
        # allow_nan=False: a bare NaN or Infinity is not JSON (they are null, as _json_safe leaves them)
        return json.dumps([{k: _json_safe(v) for k, v in row.items()} for row in frame.to_dicts()], default=str, indent=1, allow_nan=False) + "\n"
    table = _markdown_table(frame)
    width = width or shutil.get_terminal_size((120, 24)).columns
    if frame.width > 1 and max(map(len, table.splitlines()), default=0) > width:
        return _records(frame) if frame.height else _column_list(frame)
    return table


def table_notice(frame: pl.DataFrame, fmt: str) -> str | None:
    """What ``format_result(frame, fmt)`` leaves out, in one line for stderr; None when it shows everything.

    Only the table (and records) display leaves rows out; csv and json write them all.
    """
    if fmt != "table" or frame.height <= TABLE_MAX_ROWS:
        return None
    return f"the table shows the first {TABLE_MAX_ROWS} of {frame.height} rows; use --format csv or --format json for all"


def csv_text(frame: pl.DataFrame) -> str:
    """A result as CSV: lists and structs as their JSON text, blobs as hex, durations and other
    Python objects (INTERVAL) as their text.

    Polars' CSV writer takes none of those ("csv writer does not support object dtype",
    "duration[us] cannot be written to CSV").
    """
    nested = [c for c, t in frame.schema.items() if t.is_nested()]
    other = [c for c, t in frame.schema.items() if not t.is_nested() and (t in (pl.Object, pl.Binary) or isinstance(t, pl.Duration))]
    if nested or other:
        frame = frame.with_columns(
            *(pl.Series(c, [None if v is None else json.dumps(_json_safe(v), default=str) for v in frame[c].to_list()], dtype=pl.String) for c in nested),
            *(pl.Series(c, [None if v is None else (bytes(v).hex() if isinstance(v, bytes | bytearray | memoryview) else str(v)) for v in frame[c].to_list()], dtype=pl.String) for c in other),
        )
    return frame.write_csv()


def _json_safe(v):
    """A value JSON can hold: NaN and infinities as null, inside lists and structs too."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if isinstance(v, bytes | bytearray | memoryview):
        return bytes(v).hex()
    return v


def _records(frame: pl.DataFrame) -> str:
    name_w = max(map(len, frame.columns))
    out = []
    for i, row in enumerate(frame.head(TABLE_MAX_ROWS).iter_rows(), start=1):
        out.append(f"-[ record {i} ]" + "-" * max(0, name_w - 8))
        out += [f"{c:<{name_w}} | {'null' if v is None else v}" for c, v in zip(frame.columns, row, strict=True)]
    more = f", first {TABLE_MAX_ROWS} shown" if frame.height > TABLE_MAX_ROWS else ""
    out.append(f"({frame.height} row{'s' if frame.height != 1 else ''}{more})")
    return "\n".join(out) + "\n"


def _column_list(frame: pl.DataFrame) -> str:
    """An empty result too wide for the terminal: its columns one per line (a table of 52 empty
    columns squeezed to the terminal wrapped every header over several lines)."""
    return "-[ no rows; columns ]-\n" + "".join(f"{c}\n" for c in frame.columns) + "(0 rows)\n"


def _markdown_table(frame: pl.DataFrame) -> str:
    buf = io.StringIO()
    # Nothing cut but rows: polars' own limits (strings at 60 characters, 40 columns with a '…'
    # column, lists at 3 items, the width at 220 characters) hid data without a word.
    with pl.Config(
        tbl_rows=-1,
        tbl_cols=-1,
        fmt_str_lengths=1_000_000,
        fmt_table_cell_list_len=-1,
        tbl_width_chars=-1,
        tbl_hide_dataframe_shape=True,
        tbl_hide_column_data_types=True,
        tbl_formatting="ASCII_MARKDOWN",
    ):
        print(frame.head(TABLE_MAX_ROWS), file=buf)
    more = f", first {TABLE_MAX_ROWS} shown" if frame.height > TABLE_MAX_ROWS else ""
    buf.write(f"({frame.height} row{'s' if frame.height != 1 else ''}{more})\n")
    return buf.getvalue()


def run_checks(db_path: Path) -> dict[str, int]:
    """Run each query of ``sql/checks``; returns file name -> number of offending rows (0 = ok)."""
    out = {}
    for f in sql_files("checks"):
        out[f.stem] = run_query(db_path, f.read_text(), max_rows=1000).height
    return out

"""Shared query plumbing: SQL files from ``sql/dashboard/`` run read-only with bound parameters.

Each call opens a fresh in-memory DuckDB connection, attaches the published
database READ_ONLY and closes it again (``pipeline.store.db``), so a
scheduled ingestion can publish a new state at any moment and the next
request simply sees it. Parameters are always bound, never formatted in.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import duckdb
import polars as pl

from pipeline import sql_dir
from pipeline.store.db import connect_readonly
from pipeline.store.query import run_query


@cache
def sql(name: str) -> str:
    """The text of ``sql/dashboard/<name>.sql``."""
    return (sql_dir() / "dashboard" / f"{name}.sql").read_text()


def query(db_path: Path, name: str, params: list | None = None, max_rows: int = 200_000) -> pl.DataFrame:
    """Run ``sql/dashboard/<name>.sql`` read-only with bound ``params``."""
    return run_query(db_path, sql(name), params=params, max_rows=max_rows)


def database_ready(db_path: Path) -> bool:
    return Path(db_path).exists()


def filters(vehicle_id: str | None, start: str | None, end: str | None) -> list:
    """The (vehicle, start date, end date) triple most page queries take as $1..$3; '' means all.

    A range typed end first (2026-05-01 -> 2026-03-01) is read as the range it spans (ISO dates
    compare as text), not as one that holds no trip.
    """
    start, end = start or None, end or None
    if start and end and str(start)[:10] > str(end)[:10]:
        start, end = end, start
    return [vehicle_id or None, start, end]


@contextlib.contextmanager
def session(db_path: Path, timeout_s: float | None = None) -> Iterator[duckdb.DuckDBPyConnection]:
    """One locked-down read-only connection for all the queries of one request; interrupted after ``timeout_s``.

    The connection also has the ``filtered_trips`` table macro (``filtered_trips.sql``)
    that the analysis queries select from; ``query`` and ``run_queries`` connections do not.
    """
    con = connect_readonly(Path(db_path), lock_down=True)
    timer = threading.Timer(timeout_s, con.interrupt) if timeout_s else None
    if timer:
        timer.start()
    try:
        # per connection: a temp macro lives in its connection only, and the
        # published file is attached READ_ONLY, so it cannot be stored there
        con.execute(sql("filtered_trips"))
        yield con
    finally:
        if timer:
            timer.cancel()
        con.close()


def frame(con: duckdb.DuckDBPyConnection, name: str, params: list | None = None) -> pl.DataFrame:
    """Run ``sql/dashboard/<name>.sql`` with bound ``params`` on ``con``; the result as a polars frame (through Arrow)."""
    return con.sql(sql(name), params=params or []).pl()

"""Queries of the fleet overview page, and the per-request session the analysis pages share.

``session(db_path)`` opens one read-only connection (``pipeline.store.db.
connect_readonly``: an in-memory DuckDB with the published file attached
READ_ONLY and no access to other files) for all the queries of one callback,
because opening it costs about 20 ms. ``frame`` returns a polars frame through
Arrow, which is ~100x faster than row tuples for the ~100 k trips a year of
fleet data holds.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import duckdb
import polars as pl

from dashboards.analysis import STYLE_CLASS_QUANTILES, StyleThresholds, style_pke_bounds
from dashboards.queries.common import database_ready, filters, query, sql
from pipeline.store.db import connect_readonly

__all__ = [
    "TRIP_TABLE_ROWS",
    "database_ready",
    "fleet_kpis",
    "frame",
    "page_filters",
    "session",
    "style_thresholds",
    "trend",
    "trips",
    "vehicle_summary",
    "vehicles",
]

TRIP_TABLE_ROWS = 500  # the trip table shows the latest trips only; the KPIs count all


@contextlib.contextmanager
def session(db_path: Path) -> Iterator[duckdb.DuckDBPyConnection]:
    """One read-only connection for the queries of one request."""
    con = connect_readonly(Path(db_path), lock_down=True)
    try:
        yield con
    finally:
        con.close()


def frame(con: duckdb.DuckDBPyConnection, name: str, params: list | None = None) -> pl.DataFrame:
    """Run ``sql/dashboard/<name>.sql`` with bound ``params`` on ``con``; the result as a polars frame."""
    return con.sql(sql(name), params=params or []).pl()


def style_thresholds(con: duckdb.DuckDBPyConnection) -> StyleThresholds:
    """The fleet's style-class PKE thresholds (``style_thresholds.sql``)."""
    row = frame(con, "style_thresholds", list(STYLE_CLASS_QUANTILES)).row(0, named=True)
    return StyleThresholds(
        row["calm_max_pke_mps2"],
        row["normal_max_pke_mps2"],
        row["calm_median_pke_mps2"],
        int(row["n_trips"]),
    )


def page_filters(
    vehicle_id,
    start,
    end,
    thresholds: StyleThresholds | None = None,
    style_class: str | None = None,
) -> list:
    """Parameters $1..$5 of the analysis queries: vehicle, start date, end date, PKE bounds of the style class."""
    low, high = (
        style_pke_bounds(thresholds, style_class) if thresholds is not None else (None, None)
    )
    return [*filters(vehicle_id, start, end), low, high]


def fleet_kpis(con, params: list) -> dict:
    return frame(con, "fleet_kpis", params).to_dicts()[0]


def trips(con, params: list, limit: int = TRIP_TABLE_ROWS) -> pl.DataFrame:
    """The latest ``limit`` trips matching the filters, newest first."""
    return frame(con, "trips_filtered", [*params, limit])


def trend(con, params: list) -> pl.DataFrame:
    """Weekly consumption per vehicle."""
    return frame(con, "overview_trend", params)


def vehicle_summary(con, params: list) -> pl.DataFrame:
    return frame(con, "overview_vehicles", params)


def vehicles(db_path: Path) -> pl.DataFrame:
    """vehicle_id, model, n_trips of every vehicle (the vehicle filter's options)."""
    return query(db_path, "vehicles")

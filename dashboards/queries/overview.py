"""Queries of the fleet overview page.

Each callback runs its queries on one ``common.session`` (a cursor with the
published file attached READ_ONLY and no access to other files); ``frame``
returns polars through Arrow, ~100x faster than row tuples for the ~100 k
trips a year of fleet data holds.
"""

from __future__ import annotations

from pathlib import Path

import duckdb
import polars as pl

from dashboards.analysis import STYLE_CLASS_QUANTILES, StyleThresholds, style_pke_bounds
from dashboards.queries.common import database_ready, filters, frame, query, session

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


def trip_dates(db_path: Path) -> tuple[str | None, str | None]:
    """(first, last) day a trip starts on, ``YYYY-MM-DD`` (UTC), or (None, None) without trips."""
    first, last = query(db_path, "trip_dates").row(0)
    return (first.isoformat() if first else None, last.isoformat() if last else None)

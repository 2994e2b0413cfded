"""Queries of the fleet overview page."""

from __future__ import annotations

from pathlib import Path

import polars as pl

from dashboards.queries.common import database_ready, filters, query

__all__ = ["database_ready", "fleet_kpis", "trips", "vehicles"]


def fleet_kpis(db_path: Path, vehicle_id=None, start=None, end=None) -> dict:
    return query(db_path, "fleet_kpis", filters(vehicle_id, start, end)).to_dicts()[0]


def trips(db_path: Path, vehicle_id=None, start=None, end=None) -> pl.DataFrame:
    return query(db_path, "trips_filtered", filters(vehicle_id, start, end))


def vehicles(db_path: Path) -> pl.DataFrame:
    return query(db_path, "vehicles")

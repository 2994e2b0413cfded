"""Queries of the consumption-vs-road-surface page."""

from __future__ import annotations

import polars as pl

from dashboards.queries.common import frame


def trips(con, params: list) -> pl.DataFrame:
    """Per-trip consumption with surface and condition shares and the route covariates."""
    return frame(con, "surface_trips", params)


def distribution(con, params: list) -> pl.DataFrame:
    """Raw consumption quantiles per dominant surface and per dominant road condition."""
    return frame(con, "surface_distribution", params)


def coverage(con, params: list) -> tuple[int, int, int]:
    """(trips with battery data and a consumption, those with logged surface shares, those with condition shares)."""
    row = frame(con, "surface_coverage", params).row(0)
    return int(row[0]), int(row[1]), int(row[2])

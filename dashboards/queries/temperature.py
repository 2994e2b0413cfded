"""Queries of the consumption-vs-temperature page."""

from __future__ import annotations

import polars as pl

from dashboards.queries.common import frame

MAX_MARKERS = 4000  # markers sent to the browser; the fit always uses every trip


def trips(con, params: list, max_markers: int = MAX_MARKERS) -> pl.DataFrame:
    """Every trip with consumption and temperature; ``shown`` marks the subsample drawn as markers."""
    return frame(con, "temperature_trips", [*params, max_markers])

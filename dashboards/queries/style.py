"""Queries of the consumption-vs-driving-style page."""

from __future__ import annotations

import polars as pl

from dashboards.analysis import StyleThresholds
from dashboards.queries.common import frame

MAX_MARKERS = 4000  # markers sent to the browser; the fit always uses every trip


def trips(con, params: list, max_markers: int = MAX_MARKERS) -> pl.DataFrame:
    """Every trip with a PKE; ``shown`` marks the subsample of trips with consumption drawn as markers."""
    return frame(con, "style_trips", [*params, max_markers])


def classes(con, vehicle_id, start, end, thresholds: StyleThresholds) -> pl.DataFrame:
    """Consumption and style metrics per style class."""
    return frame(
        con,
        "style_classes",
        [
            vehicle_id or None,
            start or None,
            end or None,
            thresholds.calm_max_pke_mps2,
            thresholds.normal_max_pke_mps2,
        ],
    )

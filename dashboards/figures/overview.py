"""Figures of the fleet overview page."""

from __future__ import annotations

import plotly.express as px
import plotly.graph_objects as go
import polars as pl

from dashboards.figures.common import TEMPLATE, empty_figure

__all__ = ["consumption_trend", "consumption_vs_temperature", "empty_figure"]


def consumption_trend(trips: pl.DataFrame) -> go.Figure:
    data = trips.filter(pl.col("kwh_per_100km").is_not_null())
    if data.height == 0:
        return empty_figure("No trips with battery data in this selection")
    fig = px.scatter(
        data,
        x="start_time",
        y="kwh_per_100km",
        color="vehicle_id",
        hover_name="trip_key",
        hover_data={"distance_km": ":.1f", "mean_ambient_temp_c": ":.1f"},
        labels={"start_time": "trip start (UTC)", "kwh_per_100km": "consumption [kWh/100 km]", "vehicle_id": "vehicle"},
    )
    fig.update_layout(template=TEMPLATE, height=360, margin={"t": 30})
    return fig


def consumption_vs_temperature(trips: pl.DataFrame) -> go.Figure:
    data = trips.filter(pl.col("kwh_per_100km").is_not_null() & pl.col("mean_ambient_temp_c").is_not_null())
    if data.height == 0:
        return empty_figure("No trips with battery data and temperature in this selection")
    fig = px.scatter(
        data,
        x="mean_ambient_temp_c",
        y="kwh_per_100km",
        color="vehicle_id",
        size="distance_km",
        hover_name="trip_key",
        labels={"mean_ambient_temp_c": "mean ambient temperature [°C]", "kwh_per_100km": "consumption [kWh/100 km]", "vehicle_id": "vehicle", "distance_km": "distance [km]"},
    )
    fig.update_layout(template=TEMPLATE, height=360, margin={"t": 30})
    return fig

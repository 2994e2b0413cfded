"""Figures of the consumption-vs-temperature page."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
import polars as pl

from dashboards.analysis import TemperatureCurve
from dashboards.figures.common import TEMPLATE, bin_means_traces, empty_figure, titled

__all__ = ["CATEGORY_COLOURS", "empty_figure", "temperature_scatter"]

CATEGORY_COLOURS = {
    "highway": "#4C78A8",
    "city_smooth": "#F58518",
    "rural_smooth": "#54A24B",
    "rural_coarse": "#B279A2",
    "cobblestone": "#E45756",
    "not logged": "#9D9D9D",
    "calm": "#54A24B",
    "normal": "#4C78A8",
    "aggressive": "#E45756",
    "unrated": "#9D9D9D",
}
BAND_LABELS = {
    "mean": "95 % confidence band of the mean",
    "prediction": "95 % prediction band (one trip)",
}


def temperature_scatter(
    markers: pl.DataFrame,
    colour_column: str,
    curve: TemperatureCurve | None,
    bins: tuple,
    band: str,
    n_total: int,
    legend_title: str,
) -> go.Figure:
    """Per-trip consumption against temperature (a sample of markers), bin means, and the fitted curve with its band.

    ``markers``: trip_key, mean_ambient_temp_c, kwh_per_100km, mean_speed_kmh and ``colour_column``;
    ``bins``: (centres [degC], mean consumption [kWh/100 km], trip counts) over every trip.
    """
    if markers.height == 0:
        return empty_figure("No trips with battery data and a temperature in this selection")
    traces = []
    for category in markers[colour_column].unique().sort().to_list():
        d = markers.filter(pl.col(colour_column) == category)
        traces.append(
            go.Scattergl(
                x=d["mean_ambient_temp_c"].to_numpy(),
                y=d["kwh_per_100km"].to_numpy(),
                mode="markers",
                name=str(category),
                marker={"size": 5, "opacity": 0.55, "color": CATEGORY_COLOURS.get(category)},
                text=d["trip_key"].to_numpy(),
                customdata=d["mean_speed_kmh"].to_numpy(),
                hovertemplate="trip %{text}<br>%{x:.1f} °C, %{y:.1f} kWh/100 km<br>mean speed %{customdata:.0f} km/h<extra>"
                + str(category)
                + "</extra>",
            )
        )
    traces += bin_means_traces(
        bins,
        "mean per 2 °C bin (all trips)",
        "%{x:.0f} °C bin",
        mode="markers",
        marker={"symbol": "diamond", "size": 9, "color": "black"},
    )
    title = "Consumption vs ambient temperature"
    if curve is not None:
        low, high = (
            (curve.mean_low, curve.mean_high) if band == "mean" else (curve.obs_low, curve.obs_high)
        )
        traces.append(
            go.Scatter(
                x=curve.temp_c,
                y=high,
                mode="lines",
                line={"width": 0},
                showlegend=False,
                hoverinfo="skip",
            )
        )
        traces.append(
            go.Scatter(
                x=curve.temp_c,
                y=low,
                mode="lines",
                line={"width": 0},
                fill="tonexty",
                fillcolor="rgba(0,0,0,0.15)",
                name=BAND_LABELS[band],
                hoverinfo="skip",
            )
        )
        fitted = "fitted curve (spline OLS" + (
            f", at {curve.at_speed_kmh:.0f} km/h)" if curve.speed_adjusted else ")"
        )
        traces.append(
            go.Scatter(
                x=curve.temp_c,
                y=curve.kwh_per_100km,
                mode="lines",
                name=fitted,
                line={"color": "black", "width": 3},
                customdata=np.column_stack([low, high]),
                hovertemplate="fit at %{x:.1f} °C: %{y:.1f} kWh/100 km<br>"
                + BAND_LABELS[band]
                + ": %{customdata[0]:.1f} to %{customdata[1]:.1f}<extra></extra>",
            )
        )
    shown = markers.height
    subtitle = f"{shown:,} trips drawn" + (
        f" (a random sample of {n_total:,}; bins and fit use all)" if shown < n_total else ""
    )
    fig = go.Figure(traces)
    heading, top = titled(title, [subtitle])
    fig.update_layout(
        template=TEMPLATE,
        height=460 + top,
        margin={"t": top},
        title=heading,
        legend={"title": legend_title},
    )
    fig.update_xaxes(title="mean ambient temperature [°C]")
    fig.update_yaxes(title="consumption [kWh/100 km]")
    return fig

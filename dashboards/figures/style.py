"""Figures of the consumption-vs-driving-style page."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
import polars as pl

from dashboards.analysis import STYLE_CLASSES
from dashboards.figures.common import TEMPLATE, bin_means_traces, empty_figure, titled
from dashboards.figures.temperature import CATEGORY_COLOURS

__all__ = ["METRICS", "class_bars", "empty_figure", "metric_scatter"]

# metric column -> axis title with unit
METRICS = {
    "pke_mps2": "PKE, positive kinetic energy per distance [m/s²]",
    "rms_accel_mps2": "RMS acceleration [m/s²]",
    "hard_brake_share_pct": "hard-braking share of driving time [%]",
    "hard_accel_share_pct": "hard-acceleration share of driving time [%]",
}


def metric_scatter(markers: pl.DataFrame, metric: str, n_total: int, bins: tuple) -> go.Figure:
    """Per-trip consumption against a style metric, coloured by style class, with bin means over every trip."""
    if markers.height == 0:
        return empty_figure("No trips with battery data and style metrics in this selection")
    traces = []
    for cls in [
        c for c in (*STYLE_CLASSES, "unrated") if c in set(markers["style_class"].to_list())
    ]:
        d = markers.filter(pl.col("style_class") == cls)
        traces.append(
            go.Scattergl(
                x=d[metric].to_numpy(),
                y=d["kwh_per_100km"].to_numpy(),
                mode="markers",
                name=cls,
                marker={"size": 5, "opacity": 0.55, "color": CATEGORY_COLOURS[cls]},
                text=d["trip_key"].to_numpy(),
                customdata=np.column_stack(
                    [d["mean_speed_kmh"].to_numpy(), d["pke_mps2"].to_numpy()]
                ),
                hovertemplate="trip %{text}<br>%{x:.2f}, %{y:.1f} kWh/100 km<br>mean speed %{customdata[0]:.0f} km/h, PKE %{customdata[1]:.2f} m/s²<extra>"
                + cls
                + "</extra>",
            )
        )
    traces += bin_means_traces(
        bins,
        "mean per bin (all trips)",
        "bin at %{x:.2f}",
        mode="lines+markers",
        line={"color": "black"},
    )
    shown = markers.height
    sub = f"{shown:,} trips drawn" + (
        f" (a random sample of {n_total:,}; bin means use all)" if shown < n_total else ""
    )
    fig = go.Figure(traces)
    heading, top = titled("Consumption vs driving style", [sub])
    fig.update_layout(
        template=TEMPLATE,
        height=400 + top,
        margin={"t": top},
        title=heading,
        legend={"title": "style class"},
    )
    fig.update_xaxes(title=METRICS[metric])
    fig.update_yaxes(title="consumption [kWh/100 km] (raw, not normalised)")
    return fig


def class_bars(classes: pl.DataFrame) -> go.Figure:
    """Distance-weighted consumption per style class (raw)."""
    d = classes.filter(pl.col("kwh_per_100km").is_not_null())
    if d.height == 0:
        return empty_figure("No trips with battery data and a PKE in this selection")
    custom = d.select(
        pl.col(
            "n_trips",
            "distance_km",
            "median_pke_mps2",
            "mean_hard_brake_share_pct",
            "mean_speed_kmh",
        ).cast(pl.Float64)
    ).to_numpy()
    fig = go.Figure(
        go.Bar(
            x=d["style_class"].to_numpy(),
            y=d["kwh_per_100km"].to_numpy(),
            customdata=custom,
            marker_color=[CATEGORY_COLOURS[c] for c in d["style_class"].to_list()],
            hovertemplate="%{x}: %{y:.1f} kWh/100 km<br>%{customdata[0]:,} trips, %{customdata[1]:,.0f} km<br>median PKE %{customdata[2]:.2f} m/s², "
            "hard braking %{customdata[3]:.1f} %<br>mean speed %{customdata[4]:.0f} km/h<extra></extra>",
        )
    )
    heading, top = titled("Consumption per style class", ["classes: fleet PKE terciles; raw, distance-weighted"])
    fig.update_layout(
        template=TEMPLATE,
        height=320 + top,
        margin={"t": top},
        title=heading,
    )
    fig.update_xaxes(title="style class")
    fig.update_yaxes(title="consumption [kWh/100 km]")
    return fig

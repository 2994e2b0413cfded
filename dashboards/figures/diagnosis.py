"""Figures of the diagnosis page: pure functions from frames to plotly figures.

Residual means measured minus predicted battery energy throughout (positive:
the model predicted too little), before = the fitted baseline, after = the
baseline plus every accepted finding (model ``diagnosed``).
"""

from __future__ import annotations

import re

import numpy as np
import plotly.graph_objects as go
import polars as pl

from dashboards.figures.common import TEMPLATE, empty_figure, titled

__all__ = ["RESIDUAL_X", "empty_figure", "location_bars", "order_bins", "residual_distribution", "trip_residuals"]

BEFORE_COLOUR = "#9e9e9e"
AFTER_COLOUR = "#1565c0"
HIGHLIGHT_COLOUR = "#e65100"

# x axes of the per-trip residual plot: column -> axis title with unit
RESIDUAL_X = {
    "mean_ambient_temp_c": "mean ambient temperature [°C]",
    "start_time": "trip start (UTC)",
    "distance_km": "trip distance [km]",
    "mean_speed_kmh": "mean speed [km/h]",
}

COMPASS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
BANDED = {"speed_band", "soc_band", "temperature_band", "route_position"}
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def _band_key(label: str) -> tuple:
    """'< 12 km/h' first, then by the first number, '>= 110 km/h' last; unknown/other at the end."""
    m = _NUMBER.search(label)
    if label.startswith("other") or m is None:
        return (1, 0.0, label)
    x = float(m.group(0))
    if label.startswith("<"):  # '< 12 km/h' sorts before the band '12-30 km/h' that starts at 12
        x -= 1e-6
    elif label.startswith(">"):
        x += 1e-6
    return (0, x, label)


def order_bins(locations: pl.DataFrame, dimension: str) -> pl.DataFrame:
    """Bins in reading order: bands by value, compass headings clockwise, others by |residual before|."""
    if locations.height == 0:
        return locations
    labels = locations["bin"].to_list()
    if dimension in BANDED:
        order = sorted(range(len(labels)), key=lambda i: _band_key(labels[i]))
    elif dimension == "heading":
        order = sorted(range(len(labels)), key=lambda i: (COMPASS.index(labels[i]) if labels[i] in COMPASS else len(COMPASS), labels[i]))
    else:
        size = locations["residual_kwh_before"].abs().fill_null(0).to_list()
        other = locations["is_other"].to_list() if "is_other" in locations.columns else [False] * len(labels)
        order = sorted(range(len(labels)), key=lambda i: (bool(other[i]), -size[i]))
    return locations[order]


def location_bars(locations: pl.DataFrame, dimension: str, highlight_bins: frozenset[str] = frozenset(), title: str | None = None) -> go.Figure:
    """Residual energy per bin of one dimension, before vs after the findings [kWh]; highlighted bins outlined."""
    if locations.height == 0:
        return empty_figure(f"No residual locations stored for '{dimension}'.")
    locs = order_bins(locations, dimension)
    bins = locs["bin"].to_list()
    line = [3 if b in highlight_bins else 0 for b in bins]
    custom = list(zip(locs["share_before_pct"].to_list(), locs["share_after_pct"].to_list(), locs["n_samples"].to_list(), strict=True))
    fig = go.Figure()
    # "before" here is the baseline of the final fit on every trip, sample by sample (the residual
    # the diagnosis locates); the per-trip charts compare held-out predictions: the legends say so,
    # as a trip's bar and its point differ where the vehicle's parameters were identified
    for col, name, colour, share_i in (("residual_kwh_before", "before (baseline, fit on every trip)", BEFORE_COLOUR, 0), ("residual_kwh_after", "after (diagnosed, held out)", AFTER_COLOUR, 1)):
        fig.add_bar(
            x=bins,
            y=locs[col].to_list(),
            name=name,
            marker={"color": colour, "line": {"color": HIGHLIGHT_COLOUR, "width": line}},
            customdata=custom,
            hovertemplate=(
                f"{dimension} %{{x}}<br>{name}: %{{y:.3f}} kWh<br>"
                f"share of |residual| %{{customdata[{share_i}]:.1f}} %<br>%{{customdata[2]}} samples<extra></extra>"
            ),
        )
    fig.add_hline(y=0, line={"color": "#424242", "width": 1})
    heading, top = titled(title or f"Where the residual energy sits: by {dimension.replace('_', ' ')}")
    fig.update_layout(
        template=TEMPLATE,
        barmode="group",
        height=330 + top,
        title=heading,
        xaxis_title=dimension.replace("_", " "),
        yaxis_title="residual energy, measured − predicted [kWh]",
        legend={"orientation": "h", "y": -0.25},
        margin={"t": top, "b": 40},
    )
    fig.update_xaxes(type="category")
    return fig


def _thin(trips: pl.DataFrame, keep: frozenset[str], max_points: int) -> pl.DataFrame:
    """At most ``max_points`` trips, an even sample (fixed seed) that always keeps the trips in ``keep``."""
    if trips.height <= max_points:
        return trips
    ringed = trips.filter(pl.col("trip_key").is_in(list(keep)))
    rest = trips.filter(~pl.col("trip_key").is_in(list(keep)))
    return pl.concat([rest.sample(max(0, max_points - ringed.height), seed=0), ringed])


def trip_residuals(trips: pl.DataFrame, x_col: str, highlight_trips: frozenset[str] = frozenset(), max_points: int = 5000) -> go.Figure:
    """Per-trip residual energy [kWh] before and after the findings against ``x_col``; the finding's trips ringed.

    A fleet of more than ``max_points`` trips is drawn as an even sample of
    them (the ringed trips always included); the title says so.
    """
    if trips.height == 0:
        return empty_figure("No trips with measured battery energy and a baseline prediction: run `evpipe fit --db PATH`.")
    x_col = x_col if x_col in RESIDUAL_X else "mean_ambient_temp_c"
    n_all = trips.height
    trips = _thin(trips, highlight_trips, max_points)
    x = trips[x_col].to_numpy()
    keys = trips["trip_key"].to_list()
    hl = np.array([k in highlight_trips for k in keys])
    fig = go.Figure()
    for col, pred, name, colour, symbol in (
        ("residual_kwh_before", "energy_kwh_baseline", "before (baseline, held out)", BEFORE_COLOUR, "circle"),
        ("residual_kwh_after", "energy_kwh_diagnosed", "after (diagnosed, held out)", AFTER_COLOUR, "diamond"),
    ):
        if trips[col].null_count() == trips.height:
            continue
        fig.add_trace(
            go.Scattergl(
                x=x,
                y=trips[col].to_numpy(),
                mode="markers",
                name=name,
                text=keys,
                customdata=trips.select("energy_kwh_measured", pred).to_numpy(),
                marker={
                    "color": colour,
                    "symbol": symbol,
                    "size": np.where(hl, 13, 8),
                    "line": {"color": HIGHLIGHT_COLOUR, "width": np.where(hl, 2.5, 0.0)},
                },
                hovertemplate=(
                    f"trip %{{text}}<br>{name}<br>residual %{{y:.3f}} kWh<br>"
                    "measured %{customdata[0]:.3f} kWh, predicted %{customdata[1]:.3f} kWh<extra></extra>"
                ),
            )
        )
    fig.add_hline(y=0, line={"color": "#424242", "width": 1})
    lines = ["ringed: the selected finding's trips" if highlight_trips else ""]
    if trips.height < n_all:
        lines.append(f"{trips.height:,} of {n_all:,} trips drawn (an even sample)")
    heading, top = titled("Per-trip residual energy before and after the findings", lines)
    fig.update_layout(
        template=TEMPLATE,
        height=350 + top,
        title=heading,
        xaxis_title=RESIDUAL_X[x_col],
        yaxis_title="residual energy, measured − predicted [kWh]",
        legend={"orientation": "h", "y": -0.2},
        margin={"t": top},
    )
    return fig


def residual_distribution(trips: pl.DataFrame, max_points: int = 3000) -> go.Figure:
    """Per-trip residual [%] before vs after as box plots, each trip a point (hover names it)."""
    if trips.height == 0:
        return empty_figure("No per-trip residuals to show.")
    fig = go.Figure()
    for col, name, colour in (("residual_pct_before", "before (baseline, held out)", BEFORE_COLOUR), ("residual_pct_after", "after (diagnosed, held out)", AFTER_COLOUR)):
        part = trips.select("trip_key", col).drop_nulls().filter(pl.col(col).is_finite())
        if part.height == 0:
            continue
        label = f"{name}<br>mean |error| {part[col].abs().mean():.1f} %"
        if part.height <= max_points:  # every trip a point
            fig.add_box(
                y=part[col].to_numpy(), name=label, text=part["trip_key"].to_list(), boxpoints="all", jitter=0.4, pointpos=0,
                marker={"color": colour}, hovertemplate="trip %{text}<br>residual %{y:.1f} %<extra></extra>",
            )
        else:  # a big fleet: the box from exact quantiles, without sending every trip to the browser
            y = part[col]
            q1, med, q3 = (float(y.quantile(q, "linear")) for q in (0.25, 0.5, 0.75))
            lo = float(y.filter(y >= q1 - 1.5 * (q3 - q1)).min())
            hi = float(y.filter(y <= q3 + 1.5 * (q3 - q1)).max())
            fig.add_box(
                x=[label], q1=[q1], median=[med], q3=[q3], lowerfence=[lo], upperfence=[hi], name=label, marker={"color": colour},
                hovertemplate=f"{part.height:,} trips<br>quartiles %{{q1:.1f}}, %{{median:.1f}}, %{{q3:.1f}} %<extra></extra>",
            )
    fig.add_hline(y=0, line={"color": "#424242", "width": 1})
    heading, top = titled("Per-trip energy error before and after the findings")
    fig.update_layout(
        template=TEMPLATE,
        height=350 + top,
        title=heading,
        yaxis_title="(measured − predicted) / measured [%]",  # the chart title names the trip energy; the longer title overran the plot
        showlegend=False,
        margin={"t": top},
    )
    return fig

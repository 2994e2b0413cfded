"""Figures of the consumption-vs-road-surface page."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
import polars as pl

from dashboards.analysis import Effect, SurfaceEffects
from dashboards.figures.common import TEMPLATE, empty_figure, titled

__all__ = ["distribution", "effects_figure", "empty_figure"]

LABELS = {"surface": "main road surface", "condition": "main road condition"}


def distribution(quantiles: pl.DataFrame, grouping: str) -> go.Figure:
    """Raw consumption per dominant surface or condition as boxes (5/25/50/75/95 % quantiles from DuckDB)."""
    d = quantiles.filter(pl.col("grouping") == grouping)
    if d.height == 0:
        return empty_figure(f"No trips with battery data and a logged {grouping} in this selection")
    fig = go.Figure(
        go.Box(
            x=d["category"].to_numpy(),
            q1=d["q1_kwh_per_100km"].to_numpy(),
            median=d["median_kwh_per_100km"].to_numpy(),
            q3=d["q3_kwh_per_100km"].to_numpy(),
            lowerfence=d["p05_kwh_per_100km"].to_numpy(),
            upperfence=d["p95_kwh_per_100km"].to_numpy(),
            mean=d["mean_kwh_per_100km"].to_numpy(),
            name="raw",
            marker_color="#4C78A8",
            boxpoints=False,
        )
    )
    counts = ", ".join(
        f"{c}\u00a0{n:,}\u00a0trip{'' if n == 1 else 's'}\u00a0at\u00a0{v:.0f}\u00a0km/h"
        for c, n, v in d.select("category", "n_trips", "mean_speed_kmh").rows()
    )
    title, top = titled(f"Raw consumption per {LABELS[grouping]} (whiskers 5-95 %, not normalised)", [counts], width=150)
    fig.update_layout(template=TEMPLATE, height=360 + top, margin={"t": top}, showlegend=False, title=title)
    fig.update_xaxes(title=f"{LABELS[grouping]} (largest share of the trip's distance)")
    fig.update_yaxes(title="consumption [kWh/100 km]")
    return fig


def _bars(effects: tuple[Effect, ...], kind: str, name: str, colour: str) -> go.Bar:
    raw = kind == "raw"
    names = np.array([e.name for e in effects], dtype=object)
    mid = np.array(
        [e.raw_kwh_per_100km if raw else e.adjusted_kwh_per_100km for e in effects], dtype=float
    )
    low = np.array([e.raw_low if raw else e.adjusted_low for e in effects], dtype=float)
    high = np.array([e.raw_high if raw else e.adjusted_high for e in effects], dtype=float)
    km = np.array([e.exposure_km for e in effects], dtype=float)
    return go.Bar(
        x=names,
        y=mid,
        name=name,
        marker_color=colour,
        error_y={"type": "data", "symmetric": False, "array": high - mid, "arrayminus": mid - low},
        customdata=np.column_stack([low, high, km]),
        hovertemplate="%{x}: %{y:.2f} kWh/100 km<br>95 % CI %{customdata[0]:.2f} to %{customdata[1]:.2f}<br>%{customdata[2]:,.0f} km driven on it<extra>"
        + name
        + "</extra>",
    )


MIN_EXPOSURE_KM = 10.0
"""A surface or road condition is drawn only with at least this much driving on it in the selection."""


def effects_figure(effects: SurfaceEffects | None, grouping: str) -> go.Figure:
    """Raw vs normalised consumption per surface (levels) or extra per road condition (vs dry), with 95 % CIs."""
    if effects is None:
        return empty_figure(
            "Too few trips with battery data and logged surface shares for a regression"
        )
    rows = effects.surfaces if grouping == "surface" else effects.conditions
    if not rows:
        return empty_figure(f"No {grouping} shares in this selection")
    # A surface driven for a few km is in the regression (the shares must add up to one) but its
    # coefficient rests on those km alone: 55 kWh/100 km +- 100 said nothing but looked like a result.
    floor_km = MIN_EXPOSURE_KM
    # and a consumption level whose interval reaches 0 kWh/100 km says nothing about that surface
    def says_nothing(e) -> bool:
        low = e.adjusted_low if (effects.adjusted and e.adjusted_low is not None) else e.raw_low
        return grouping == "surface" and low <= 0.0

    hidden = [e for e in rows if (e.exposure_km < floor_km or says_nothing(e)) and not (e.raw_low == e.raw_high == 0.0)]
    rows = tuple(e for e in rows if e not in hidden)
    if not rows:
        return empty_figure(f"No {grouping} with enough driving in this selection to estimate (under {floor_km:.0f} km, or an interval reaching 0)")
    traces = [_bars(rows, "raw", "raw (shares only)", "#9ECAE9")]
    if effects.adjusted:
        traces.append(
            _bars(rows, "adjusted", "normalised for speed, climb, temperature, style", "#4C78A8")
        )
    fig = go.Figure(traces)
    if grouping == "surface":
        title, ytitle = (
            "Consumption of a dry trip entirely on each surface",
            "consumption [kWh/100 km]",
        )
    else:
        title, ytitle = (
            "Extra consumption per road condition (dry = 0)",
            "extra consumption vs dry [kWh/100 km]",
        )
    lines = [f"{effects.n_trips:,} trip{'' if effects.n_trips == 1 else 's'}; {effects.note}"]
    if hidden:
        lines.append(f"not shown (under {floor_km:.0f} km driven, or an interval reaching 0): " + ", ".join(f"{e.name}\u00a0({e.exposure_km:.1f}\u00a0km)" for e in hidden))  # kept on one line
    # half the page wide: about 90 characters of subtitle at 1400 px
    heading, top = titled(title, lines, width=90)
    fig.update_layout(template=TEMPLATE, height=330 + top, margin={"t": top}, barmode="group", title=heading, legend={"orientation": "h", "y": -0.2})
    fig.update_xaxes(title=LABELS[grouping].replace("main ", ""))
    fig.update_yaxes(title=ytitle)
    return fig

"""Figures of the fleet overview page: weekly trend and consumption per vehicle."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
import polars as pl

from dashboards.figures.common import TEMPLATE, empty_figure, titled

__all__ = ["consumption_trend", "empty_figure", "vehicle_consumption"]

MAX_COLOURED_VEHICLES = (
    12  # above this, vehicles are grey lines behind the fleet line (a legend of 100 helps no one)
)


def fleet_weekly(weekly: pl.DataFrame) -> pl.DataFrame:
    """Fleet consumption per week [kWh/100 km], distance-weighted over the vehicles' battery trips."""
    return (
        weekly.group_by("week")
        .agg(
            pl.col("n_trips").sum(),
            pl.col("distance_km").sum(),
            pl.col("energy_kwh_measured").sum(),
            pl.col("battery_distance_km").sum(),
        )
        .with_columns(
            (100 * pl.col("energy_kwh_measured") / pl.col("battery_distance_km")).alias(
                "kwh_per_100km"
            )
        )
        .sort("week")
    )


def consumption_trend(weekly: pl.DataFrame) -> go.Figure:
    """Weekly consumption per vehicle (lines) and for the selection as a whole (thick line).

    Columns are handed to plotly as numpy arrays: plotly validates Python
    lists element by element, which costs ~0.3 s for 100 vehicles x 52 weeks.
    """
    data = weekly.filter(pl.col("kwh_per_100km").is_not_null())
    if data.height == 0:
        return empty_figure("No trips with battery data in this selection")
    fig = go.Figure()
    vehicles = data["vehicle_id"].unique().sort().to_list()
    hover = "vehicle %{text}<br>week of %{x|%Y-%m-%d}<br>%{y:.1f} kWh/100 km<br>%{customdata[0]} trips, %{customdata[1]:,.0f} km<extra></extra>"

    def custom(d: pl.DataFrame) -> np.ndarray:
        return d.select(pl.col("n_trips", "distance_km").cast(pl.Float64)).to_numpy()

    if len(vehicles) <= MAX_COLOURED_VEHICLES:
        for v in vehicles:
            d = data.filter(pl.col("vehicle_id") == v)
            fig.add_trace(
                go.Scatter(
                    x=d["week"].to_numpy(),
                    y=d["kwh_per_100km"].to_numpy(),
                    mode="lines+markers",
                    name=v,
                    text=np.full(d.height, v),
                    customdata=custom(d),
                    hovertemplate=hover,
                )
            )
    else:
        # one trace with gaps between vehicles: 100 vehicles x 52 weeks stay one light trace
        parts = (
            data.sort("vehicle_id", "week")
            .select("vehicle_id", "week", "kwh_per_100km", "n_trips", "distance_km")
            .partition_by("vehicle_id", maintain_order=True)
        )
        gapped = pl.concat(
            [
                p.extend(pl.DataFrame([[None] * p.width], schema=p.schema, orient="row"))
                for p in parts
            ]
        )
        fig.add_trace(
            go.Scattergl(
                x=gapped["week"].to_numpy(),
                y=gapped["kwh_per_100km"].to_numpy(),
                mode="lines",
                name=f"each vehicle ({len(vehicles)})",
                line={"color": "rgba(120,120,120,0.25)", "width": 1},
                text=gapped["vehicle_id"].fill_null("").to_numpy(),
                customdata=custom(gapped),
                hovertemplate=hover,
            )
        )
    if len(vehicles) > 1:
        fleet = fleet_weekly(data).with_columns(pl.lit("all selected").alias("vehicle_id"))
        fig.add_trace(
            go.Scatter(
                x=fleet["week"].to_numpy(),
                y=fleet["kwh_per_100km"].to_numpy(),
                mode="lines",
                name="selection (distance-weighted)",
                line={"color": "black", "width": 3},
                text=np.full(fleet.height, "all selected"),
                customdata=custom(fleet),
                hovertemplate=hover,
            )
        )
    heading, top = titled("Weekly consumption")
    fig.update_layout(
        template=TEMPLATE,
        height=320 + top,
        margin={"t": top},
        title=heading,
        legend={"title": "vehicle"},
    )
    fig.update_xaxes(title="week (UTC, starting Monday)")
    fig.update_yaxes(title="consumption [kWh/100 km]")
    return fig


def vehicle_consumption(summary: pl.DataFrame) -> go.Figure:
    """Consumption per vehicle [kWh/100 km], lowest first."""
    data = summary.filter(pl.col("kwh_per_100km").is_not_null()).sort("kwh_per_100km")
    if data.height == 0:
        return empty_figure("No trips with battery data in this selection")
    custom = data.select(
        pl.col("n_trips", "distance_km", "energy_kwh_measured", "median_pke_mps2").cast(pl.Float64)
    ).to_numpy()
    fig = go.Figure(
        go.Bar(
            x=data["vehicle_id"].to_numpy(),
            y=data["kwh_per_100km"].to_numpy(),
            customdata=custom,
            marker_color="#4C78A8",
            text=data["model"].fill_null("model unknown").to_numpy(),
            hovertemplate="vehicle %{x} (%{text})<br>%{y:.1f} kWh/100 km<br>%{customdata[0]} trips, %{customdata[1]:,.0f} km, "
            "%{customdata[2]:,.1f} kWh<br>median PKE %{customdata[3]:.2f} m/s²<extra></extra>",
        )
    )
    heading, top = titled("Consumption per vehicle (distance-weighted over trips with battery data)")
    fig.update_layout(
        template=TEMPLATE,
        height=300 + top,
        margin={"t": top},
        title=heading,
    )
    fig.update_xaxes(title="vehicle", type="category")
    fig.update_yaxes(title="consumption [kWh/100 km]")
    return fig

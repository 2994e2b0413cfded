"""Consumption vs temperature: per-trip kWh/100 km against ambient temperature with the fitted curve and its 95 % band."""

from __future__ import annotations

import numpy as np
import polars as pl
from dash import Input, Output, dcc, html

from dashboards import ids
from dashboards.analysis import binned_means, classify_style, fit_temperature_curve
from dashboards.figures import temperature as figures
from dashboards.pages.overview import NO_DATABASE, filter_bar, remember_filters
from dashboards.queries import overview as base
from dashboards.queries import temperature as queries

PATH = "/temperature"
TITLE = "Consumption vs temperature"

COLOUR_OPTIONS = [
    {"label": "colour by main road surface", "value": "surface"},
    {"label": "colour by driving style", "value": "style"},
]
BAND_OPTIONS = [
    {"label": "95 % band of the mean", "value": "mean"},
    {"label": "95 % prediction band", "value": "prediction"},
]
BIN_WIDTH_C = 2.0

METHOD = (
    "Curve: ordinary least squares (checked against statsmodels in the tests) of each trip's kWh/100 km on a restricted cubic spline of its mean "
    "ambient temperature (5 knots at the 5/27.5/50/72.5/95 % quantiles, linear beyond the outer knots; Harrell 2015, "
    "sec. 2.4.5). With 'adjust for mean speed' the speed and its square enter too, and the curve is that of a trip at the "
    "selection's mean speed, so slower winter driving does not bend it. The band of the mean says where the average "
    "trip's consumption lies; the prediction band where a single trip's does. Diamonds: plain means per 2 °C bin."
)


def layout(db_path, filters: dict | None = None):
    controls = [
        dcc.RadioItems(
            id=ids.TEMPERATURE_COLOUR, options=COLOUR_OPTIONS, value="surface", inline=True
        ),
        dcc.RadioItems(id=ids.TEMPERATURE_BAND, options=BAND_OPTIONS, value="mean", inline=True),
        dcc.Checklist(
            id=ids.TEMPERATURE_ADJUST,
            options=[{"label": "adjust for mean speed", "value": "speed"}],
            value=["speed"],
            inline=True,
        ),
    ]
    return html.Div(
        [
            html.H2(TITLE),
            filter_bar(db_path, ids.TEMPERATURE_VEHICLE, ids.TEMPERATURE_DATES, controls, shared=filters),
            dcc.Graph(id=ids.TEMPERATURE_SCATTER),
            html.Div(id=ids.TEMPERATURE_SUMMARY),
            html.P(METHOD, style={"color": "#555", "fontSize": "13px", "maxWidth": "960px"}),
        ]
    )


def _deg(x) -> str:
    """A temperature to the degree, never "-0"."""
    return str(int(round(float(x))))


def curve_summary(curve, n_trips: int) -> str:
    if curve is None:
        return f"{n_trips} trips with battery data and a temperature: too few for a curve."
    at = curve.at
    cold, warm = np.clip([-5.0, 20.0], curve.temp_c[0], curve.temp_c[-1])
    return (
        f"Fit over {curve.n_trips:,} trips (R² {curve.r_squared:.2f}): lowest consumption at {_deg(curve.minimum_temp_c)} °C, "
        f"{float(at(curve.minimum_temp_c)):.1f} kWh/100 km; at {_deg(cold)} °C {float(at(cold)):.1f}, at {_deg(warm)} °C {float(at(warm)):.1f} kWh/100 km"
        + (f" (trips at {curve.at_speed_kmh:.0f} km/h)." if curve.speed_adjusted else ".")
    )


def temperature_outputs(
    db_path, vehicle_id, start, end, colour="surface", band="mean", adjust=("speed",)
):
    """The figure and the summary line for one filter state (unit-testable without a browser)."""
    if not base.database_ready(db_path):
        return figures.empty_figure(NO_DATABASE), NO_DATABASE
    with base.session(db_path) as con:
        thresholds = base.style_thresholds(con) if colour == "style" else None
        trips = queries.trips(con, base.page_filters(vehicle_id, start, end))
    if trips.height == 0:
        msg = "No trips with battery data and a logged ambient temperature match these filters."
        return figures.empty_figure(msg), msg
    t = trips["mean_ambient_temp_c"].to_numpy()
    y = trips["kwh_per_100km"].to_numpy()
    speed = trips["mean_speed_kmh"].to_numpy() if "speed" in (adjust or ()) else None
    curve = fit_temperature_curve(t, y, speed)
    bins = binned_means(t, y, BIN_WIDTH_C)
    markers = trips.filter(pl.col("shown"))
    if colour == "style":
        markers = markers.with_columns(
            pl.Series(
                "style_class",
                classify_style(markers["pke_mps2"].to_numpy(), thresholds),
                dtype=pl.String,
            )
        )
        column, legend = "style_class", "driving style"
    elif colour == "surface":
        column, legend = "dominant_surface", "main road surface"
    else:
        raise ValueError(f"unknown colour option {colour!r}")
    fig = figures.temperature_scatter(markers, column, curve, bins, band, trips.height, legend)
    return fig, curve_summary(curve, trips.height)


def register_callbacks(app, db_path):
    remember_filters(app, ids.TEMPERATURE_VEHICLE, ids.TEMPERATURE_DATES)

    @app.callback(
        Output(ids.TEMPERATURE_SCATTER, "figure"),
        Output(ids.TEMPERATURE_SUMMARY, "children"),
        Input(ids.TEMPERATURE_VEHICLE, "value"),
        Input(ids.TEMPERATURE_DATES, "start_date"),
        Input(ids.TEMPERATURE_DATES, "end_date"),
        Input(ids.TEMPERATURE_COLOUR, "value"),
        Input(ids.TEMPERATURE_BAND, "value"),
        Input(ids.TEMPERATURE_ADJUST, "value"),
    )
    def _update(vehicle_id, start, end, colour, band, adjust):
        return temperature_outputs(db_path, vehicle_id, start, end, colour, band, adjust)

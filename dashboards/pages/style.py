"""Consumption vs driving style: style metrics against consumption, style classes, and what a calmer style would save."""

from __future__ import annotations

import numpy as np
import polars as pl
from dash import Input, Output, dcc, html

from dashboards import ids
from dashboards.analysis import binned_means, calmer_style_saving, classify_style
from dashboards.figures import style as figures
from dashboards.pages.overview import NO_DATABASE, filter_bar, remember_filters
from dashboards.queries import overview as base
from dashboards.queries import style as queries

PATH = "/style"
TITLE = "Consumption vs driving style"

METRIC_OPTIONS = [
    {"label": label.split(" [")[0], "value": m} for m, label in figures.METRICS.items()
]
N_BINS = 12

METHOD = (
    "Style classes: each trip's PKE (positive kinetic energy per distance: the speed-ups a trip pays for) against the fleet's "
    "terciles over every trip: calm is the lowest third, aggressive the highest. Saving: ordinary least squares of kWh/100 km "
    "on PKE with mean speed and its square, ambient temperature (spline) and climb per km held fixed (HC1 95 % intervals). If "
    "every selected trip above the calm class's median PKE were driven at that median, trip i would save slope x (PKE_i - "
    "median) x distance_i / 100 kWh; the sum is shown per 100 km of the selection and per year (the sum scaled to 365 days "
    "of the selection's span; trips without battery data count too, the saving being a model figure)."
)


def layout(db_path, filters: dict | None = None):
    controls = [
        html.Label("Style metric", htmlFor=ids.STYLE_METRIC),
        dcc.Dropdown(
            id=ids.STYLE_METRIC,
            options=METRIC_OPTIONS,
            value="pke_mps2",
            clearable=False,
            style={"width": "420px"},  # the longest label, "PKE, positive kinetic energy per distance [m/s²]", whole
        ),
    ]
    return html.Div(
        [
            html.H2(TITLE),
            filter_bar(db_path, ids.STYLE_VEHICLE, ids.STYLE_DATES, controls, shared=filters),
            html.Div(id=ids.STYLE_SAVING, style={"margin": "12px 0", "fontSize": "15px"}),
            html.Div(
                [
                    dcc.Graph(id=ids.STYLE_SCATTER, style={"flex": "2"}),
                    dcc.Graph(id=ids.STYLE_CLASSES, style={"flex": "1"}),
                ],
                style={"display": "flex", "flexWrap": "wrap"},
            ),
            html.P(METHOD, style={"color": "#555", "fontSize": "13px", "maxWidth": "960px"}),
        ]
    )


def saving_text(saving, thresholds) -> list:
    if saving is None:
        return [
            html.P(
                "Too few trips with battery data and a PKE to estimate what a calmer style would save."
            )
        ]
    return [
        html.P(
            f"A calmer style would save {saving.saving_kwh_per_100km:.2f} kWh/100 km (95 % CI {saving.saving_low:.2f} to {saving.saving_high:.2f}), "
            f"{saving.saving_pct:.1f} % of the {saving.consumption_kwh_per_100km:.1f} kWh/100 km measured, or "
            f"{saving.saving_kwh_per_year:,.0f} kWh per year ({saving.saving_year_low:,.0f} to {saving.saving_year_high:,.0f}) for the selected vehicles.",
            style={"fontWeight": "bold"},
        ),
        html.P(
            f"{saving.n_trips_above:,} trips above the calm median PKE of {saving.target_pke_mps2:.2f} m/s²; slope "
            f"{saving.slope_kwh_per_100km_per_mps2:.1f} kWh/100 km per m/s² (95 % CI {saving.slope_low:.1f} to {saving.slope_high:.1f}) "
            f"from {saving.n_trips_fit:,} trips; classes: calm ≤ {thresholds.calm_max_pke_mps2:.2f} < normal ≤ {thresholds.normal_max_pke_mps2:.2f} m/s² < aggressive.",
            style={"color": "#555"},
        ),
    ]


def style_outputs(db_path, vehicle_id, start, end, metric="pke_mps2"):
    """The saving text, the metric scatter and the class bars for one filter state (unit-testable without a browser)."""
    if not base.database_ready(db_path):
        return (
            [html.P(NO_DATABASE)],
            figures.empty_figure(NO_DATABASE),
            figures.empty_figure(NO_DATABASE),
        )
    if metric not in figures.METRICS:
        raise ValueError(f"unknown style metric {metric!r}")
    with base.session(db_path) as con:
        thresholds = base.style_thresholds(con)
        if not thresholds.available:
            msg = "No trips with driving-style metrics (PKE) in the database yet."
            return [html.P(msg)], figures.empty_figure(msg), figures.empty_figure(msg)
        trips = queries.trips(con, base.page_filters(vehicle_id, start, end))
        classes = queries.classes(con, vehicle_id, start, end, thresholds)
    if trips.height == 0:
        msg = "No trips with driving-style metrics match these filters."
        return [html.P(msg)], figures.empty_figure(msg), figures.empty_figure(msg)
    with_y = trips.filter(pl.col("has_consumption"))
    saving = calmer_style_saving(
        trips["kwh_per_100km"].cast(float).fill_null(float("nan")).to_numpy(),
        trips["pke_mps2"].to_numpy(),
        trips["mean_speed_kmh"].cast(float).fill_null(float("nan")).to_numpy(),
        trips["mean_ambient_temp_c"].cast(float).fill_null(float("nan")).to_numpy(),
        trips["climb_m_per_km"].to_numpy(),
        trips["distance_km"].to_numpy(),
        trips["start_day"].cast(float).fill_null(float("nan")).to_numpy(),
        thresholds.calm_median_pke_mps2,
    )
    x = with_y[metric].cast(float).fill_null(float("nan")).to_numpy()
    finite = x[np.isfinite(x)]
    width = (
        (np.quantile(finite, 0.99) - np.quantile(finite, 0.01)) / N_BINS if finite.size > 1 else 0.0
    )
    bins = (
        binned_means(x, with_y["kwh_per_100km"].to_numpy(), width)
        if width > 0
        else (np.array([]),) * 3
    )
    if len(bins[0]):
        keep = bins[2] >= 5  # bins of fewer than 5 trips say little
        bins = tuple(b[keep] for b in bins)
    markers = with_y.filter(pl.col("shown"))
    markers = markers.with_columns(
        pl.Series(
            "style_class",
            classify_style(markers["pke_mps2"].to_numpy(), thresholds),
            dtype=pl.String,
        )
    )
    return (
        saving_text(saving, thresholds),
        figures.metric_scatter(markers, metric, with_y.height, bins),
        figures.class_bars(classes),
    )


def register_callbacks(app, db_path):
    remember_filters(app, ids.STYLE_VEHICLE, ids.STYLE_DATES)

    @app.callback(
        Output(ids.STYLE_SAVING, "children"),
        Output(ids.STYLE_SCATTER, "figure"),
        Output(ids.STYLE_CLASSES, "figure"),
        Input(ids.STYLE_VEHICLE, "value"),
        Input(ids.STYLE_DATES, "start_date"),
        Input(ids.STYLE_DATES, "end_date"),
        Input(ids.STYLE_METRIC, "value"),
    )
    def _update(vehicle_id, start, end, metric):
        return style_outputs(db_path, vehicle_id, start, end, metric)

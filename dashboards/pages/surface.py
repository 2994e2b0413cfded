"""Consumption vs road surface and road condition: raw distributions and effects normalised for speed, climb and temperature."""

from __future__ import annotations

from dash import Input, Output, dcc, html

from dashboards import ids
from dashboards.analysis import surface_effects
from dashboards.figures import surface as figures
from dashboards.pages.overview import NO_DATABASE, filter_bar, remember_filters
from dashboards.queries import overview as base
from dashboards.queries import surface as queries
from pipeline.schema import ROAD_CONDITIONS, ROAD_SURFACES

PATH = "/surface"
TITLE = "Consumption vs road surface"

GROUPING_OPTIONS = [
    {"label": "distribution by road surface", "value": "surface"},
    {"label": "distribution by road condition", "value": "condition"},
]

METHOD = (
    "Normalised: ordinary least squares of each trip's kWh/100 km on the shares of its distance driven on each surface "
    "(no intercept: the shares add up to one, so each surface's coefficient is the consumption of a trip driven entirely on it) "
    "and on wet, snowy and icy roads (dry is the reference), plus mean speed and its square, climb per km, PKE and a spline of "
    "ambient temperature, all centred on the selection's means. Raw: the same regression on the shares alone. The gap between "
    "the two is the part of a surface's apparent cost that belongs to how and where it is driven (motorways are fast, cobbles "
    "are in town, snow falls in the cold). Error bars: 95 % confidence intervals, heteroskedasticity-robust (HC1)."
)


NO_TRIPS = "No trips with battery data and logged road surface shares match these filters."


def no_trips_message(con, params: list, needs: tuple[str, ...] = ("surface", "condition")) -> str:
    """Why there is nothing to show: no battery trips in the selection, or none that logs what ``needs``."""
    n_battery, n_surface, n_condition = queries.coverage(con, params)
    missing = [c for c, n in (("surface", n_surface), ("condition", n_condition)) if c in needs and n == 0]
    if n_battery and missing:
        cols = " and ".join(f"road_{c}" for c in missing)
        return (
            f"None of the {n_battery} trips with battery data here logs {cols}<br>"
            f"(optional {'columns' if len(missing) > 1 else 'column'}, empty here), so there is nothing to compare."
        )
    return NO_TRIPS


def layout(db_path, filters: dict | None = None):
    controls = [
        dcc.RadioItems(
            id=ids.SURFACE_GROUPING, options=GROUPING_OPTIONS, value="surface", inline=True
        )
    ]
    return html.Div(
        [
            html.H2(TITLE),
            filter_bar(db_path, ids.SURFACE_VEHICLE, ids.SURFACE_DATES, controls, shared=filters),
            dcc.Graph(id=ids.SURFACE_DISTRIBUTION),
            html.Div(
                [
                    dcc.Graph(id=ids.SURFACE_EFFECTS, style={"flex": "1"}),
                    dcc.Graph(id=ids.SURFACE_CONDITIONS, style={"flex": "1"}),
                ],
                style={"display": "flex", "flexWrap": "wrap"},
            ),
            html.Div(id=ids.SURFACE_SUMMARY),
            html.P(METHOD, style={"color": "#555", "fontSize": "13px", "maxWidth": "960px"}),
        ]
    )


def effects_summary(effects) -> str:
    if effects is None:
        return (
            "Too few trips with battery data and logged surface shares to estimate surface effects."
        )
    by = {e.name: e for e in effects.surfaces}
    ref = by.get("highway") or by.get("city_smooth")
    if not effects.adjusted or ref is None:
        return effects.note
    parts = [
        f"{e.name} {e.adjusted_kwh_per_100km - ref.adjusted_kwh_per_100km:+.1f}"
        for e in effects.surfaces
        if e is not ref
    ]
    return (
        f"Normalised, relative to {ref.name} ({ref.adjusted_kwh_per_100km:.1f} kWh/100 km): "
        + ", ".join(parts)
        + " kWh/100 km."
    )


def surface_outputs(db_path, vehicle_id, start, end, grouping="surface"):
    """Distribution figure, surface-effects figure, condition-effects figure and a summary line for one filter state."""
    return (distribution_outputs(db_path, vehicle_id, start, end, grouping), *effects_outputs(db_path, vehicle_id, start, end))


def distribution_outputs(db_path, vehicle_id, start, end, grouping="surface"):
    """The raw distribution figure per main surface or road condition (its own callback: the grouping changes only it)."""
    if not base.database_ready(db_path):
        return figures.empty_figure(NO_DATABASE)
    if grouping not in ("surface", "condition"):
        raise ValueError(f"unknown grouping {grouping!r}")
    with base.session(db_path) as con:
        params = base.page_filters(vehicle_id, start, end)
        quantiles = queries.distribution(con, params)
        if quantiles.filter(quantiles["grouping"] == grouping).height == 0:
            return figures.empty_figure(no_trips_message(con, params, needs=(grouping,)))
    return figures.distribution(quantiles, grouping)


def effects_outputs(db_path, vehicle_id, start, end):
    """Surface-effects figure, condition-effects figure and the summary line (raw vs normalised regression)."""
    if not base.database_ready(db_path):
        return figures.empty_figure(NO_DATABASE), figures.empty_figure(NO_DATABASE), NO_DATABASE
    with base.session(db_path) as con:
        params = base.page_filters(vehicle_id, start, end)
        trips = queries.trips(con, params)
        message = no_trips_message(con, params) if trips.height == 0 else None
    if message:
        return figures.empty_figure(message), figures.empty_figure(message), message.replace("<br>", " ")
    effects = surface_effects(
        trips["kwh_per_100km"].to_numpy(),
        trips.select(f"share_{s}_pct" for s in ROAD_SURFACES).to_numpy(),
        trips.select(f"share_{c}_pct" for c in ROAD_CONDITIONS).to_numpy(),
        trips["mean_speed_kmh"].to_numpy(),
        trips["climb_m_per_km"].to_numpy(),
        trips["mean_ambient_temp_c"].cast(float).fill_null(float("nan")).to_numpy(),
        trips["distance_km"].to_numpy(),
        trips["pke_mps2"].to_numpy(),
    )
    return figures.effects_figure(effects, "surface"), figures.effects_figure(effects, "condition"), effects_summary(effects)


def register_callbacks(app, db_path):
    remember_filters(app, ids.SURFACE_VEHICLE, ids.SURFACE_DATES)

    @app.callback(
        Output(ids.SURFACE_DISTRIBUTION, "figure"),
        Input(ids.SURFACE_VEHICLE, "value"),
        Input(ids.SURFACE_DATES, "start_date"),
        Input(ids.SURFACE_DATES, "end_date"),
        Input(ids.SURFACE_GROUPING, "value"),
    )
    def _distribution(vehicle_id, start, end, grouping):
        return distribution_outputs(db_path, vehicle_id, start, end, grouping)

    @app.callback(
        Output(ids.SURFACE_EFFECTS, "figure"),
        Output(ids.SURFACE_CONDITIONS, "figure"),
        Output(ids.SURFACE_SUMMARY, "children"),
        Input(ids.SURFACE_VEHICLE, "value"),
        Input(ids.SURFACE_DATES, "start_date"),
        Input(ids.SURFACE_DATES, "end_date"),
    )
    def _effects(vehicle_id, start, end):
        return effects_outputs(db_path, vehicle_id, start, end)

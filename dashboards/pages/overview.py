"""Fleet overview: trips, distance, energy, kWh/100 km, weekly trend, per vehicle; filters for vehicle, dates and style class."""

from __future__ import annotations

import polars as pl
from dash import Input, Output, dash_table, dcc, html

from dashboards import ids
from dashboards.analysis import STYLE_CLASS_LABELS, STYLE_CLASSES
from dashboards.figures import overview as figures
from dashboards.pages.common import labelled, labelled_pairs
from dashboards.queries import overview as queries
from dashboards.queries.explorer import trip_search

PATH = "/"
TITLE = "Fleet overview"

NO_DATABASE = "No data yet: run `evpipe ingest SOURCE --db PATH` first."
NO_MATCH = "No trips match these filters."

TABLE_COLUMNS = [
    ("trip_key", "trip"),
    ("start_time", "start (UTC)"),
    ("distance_km", "distance [km]"),
    ("energy_kwh_measured", "energy [kWh]"),
    ("kwh_per_100km", "consumption [kWh/100 km]"),
    ("mean_ambient_temp_c", "temperature [°C]"),
    ("mean_speed_kmh", "mean speed [km/h]"),
    ("elevation_gain_m", "climb [m]"),
    ("pke_mps2", "PKE [m/s²]"),
]
ROUNDED = (
    "distance_km",
    "energy_kwh_measured",
    "kwh_per_100km",
    "mean_ambient_temp_c",
    "mean_speed_kmh",
    "elevation_gain_m",
    "pke_mps2",
)


def vehicle_options(db_path) -> list[dict]:
    """Options of a vehicle filter: '' for all, then each vehicle with its model and trip count."""
    options = [{"label": "all vehicles", "value": ""}]
    if queries.database_ready(db_path):
        options += [
            {"label": f"{v} ({m or 'model unknown'}, {n} trips)", "value": v}
            for v, m, n in queries.vehicles(db_path).rows()
        ]
    return options


def style_options() -> list[dict]:
    """Options of the style-class filter (classes from dashboards.analysis: fleet PKE terciles)."""
    return [{"label": "any driving style", "value": ""}] + [
        {"label": STYLE_CLASS_LABELS[c], "value": c} for c in STYLE_CLASSES
    ]


def filter_bar(db_path, vehicle_id: str, dates_id: str, extra: list | None = None, shared: dict | None = None):
    """The vehicle and date filters every analysis page starts with (plus page-specific controls).

    ``shared``: the fleet filter the last analysis page was left with (``ids.FLEET_FILTER``,
    written by ``remember_filters``), so a vehicle and dates picked on one page hold on the
    next; a vehicle this database does not have is dropped. The calendar opens on the
    month of the range's start or, without one, of the fleet's first trip.
    """
    options = vehicle_options(db_path)
    shared = shared or {}
    vehicle = shared.get("vehicle") or ""
    if vehicle not in {o["value"] for o in options}:
        vehicle = ""
    start, end = shared.get("start") or None, shared.get("end") or None
    first_day = queries.trip_dates(db_path)[0] if queries.database_ready(db_path) else None
    # each label with its control, so that a narrow window wraps pairs, not a label away from its box
    return html.Div(
        [
            labelled(
                html.Label("Vehicle", htmlFor=vehicle_id),
                dcc.Dropdown(id=vehicle_id, options=options, value=vehicle, clearable=False, style={"width": "360px"}),
            ),
            labelled(
                html.Label("Trip start between"),
                dcc.DatePickerRange(
                    id=dates_id,
                    display_format="YYYY-MM-DD",
                    start_date=start,
                    end_date=end,
                    initial_visible_month=start or first_day,
                    clearable=True,
                    style={"width": "300px"},
                ),
            ),
            *labelled_pairs(extra or []),
        ],
        style={"display": "flex", "gap": "12px", "alignItems": "center", "flexWrap": "wrap"},
    )


def remember_filters(app, vehicle_id: str, dates_id: str) -> None:
    """Keep a page's vehicle and dates in ``ids.FLEET_FILTER`` (the browser tab's session) for the next page.

    Not on the page's first render (``prevent_initial_call``): the values it renders with
    came from the store.
    """

    @app.callback(
        Output(ids.FLEET_FILTER, "data", allow_duplicate=True),
        Input(vehicle_id, "value"),
        Input(dates_id, "start_date"),
        Input(dates_id, "end_date"),
        prevent_initial_call=True,
    )
    def _remember(vehicle, start, end):
        return {"vehicle": vehicle or "", "start": start, "end": end}


def layout(db_path, filters: dict | None = None):
    style_filter = [
        html.Label("Driving style", htmlFor=ids.OVERVIEW_STYLE),
        dcc.Dropdown(
            id=ids.OVERVIEW_STYLE,
            options=style_options(),
            value="",
            clearable=False,
            style={"width": "280px"},
        ),
    ]
    return html.Div(
        [
            html.H2(TITLE),
            filter_bar(db_path, ids.OVERVIEW_VEHICLE, ids.OVERVIEW_DATES, style_filter, shared=filters),
            html.Div(
                id=ids.OVERVIEW_KPIS,
                className="kpis",
                style={"display": "flex", "gap": "24px", "margin": "16px 0"},
            ),
            dcc.Graph(id=ids.OVERVIEW_TREND),
            dcc.Graph(id=ids.OVERVIEW_VEHICLES),
            html.P(id=ids.OVERVIEW_TABLE_NOTE, style={"color": "#555"}),
            dash_table.DataTable(
                id=ids.OVERVIEW_TABLE,
                # a trip opens in the explorer
                columns=[{"id": c, "name": n, **({"presentation": "markdown"} if c == "trip_key" else {})} for c, n in TABLE_COLUMNS],
                markdown_options={"link_target": "_self"},
                page_size=15,
                sort_action="native",
                style_table={"overflowX": "auto"},
            ),
        ]
    )


def _kpi(label: str, value: str):
    return html.Div(
        [
            html.Div(label, style={"fontSize": "12px", "color": "#555"}),
            html.Div(value, style={"fontSize": "22px"}),
        ]
    )


def kpi_cards(k: dict):
    def fmt(x, spec):
        return "—" if x is None else format(x, spec)

    # energy and consumption come from trips with battery data only: with some trips logged
    # without it, 108 km and 8.5 kWh beside 13.6 kWh/100 km looked like an arithmetic error
    n, n_batt = k["n_trips"], k.get("n_trips_battery")
    partial = n_batt is not None and n_batt < n
    of = f" ({n_batt} of {n} trips with battery data)" if partial else ""
    return [
        _kpi("trips", fmt(k["n_trips"], "d")),
        _kpi("vehicles", fmt(k["n_vehicles"], "d")),
        _kpi("distance [km]", fmt(k["distance_km"], ",.0f")),
        _kpi(f"energy [kWh]{of}", fmt(k["energy_kwh_measured"], ",.1f")),
        _kpi(f"consumption [kWh/100 km]{' (over those trips)' if partial else ''}", fmt(k["kwh_per_100km"], ".1f")),
    ]


def trip_link(trip_key: str) -> str:
    """A table cell linking a trip to the explorer: ``[EV01/T001](/trips?trip=EV01/T001)``."""
    text = trip_key.replace("[", "\\[").replace("]", "\\]")
    return f"[{text}](/trips{trip_search(trip_key)})"


def trip_table(trips: pl.DataFrame) -> list[dict]:
    table = trips.select([c for c, _ in TABLE_COLUMNS]).with_columns(
        pl.col(ROUNDED).round(2), pl.col("start_time").dt.strftime("%Y-%m-%d %H:%M"), pl.col("trip_key").map_elements(trip_link, return_dtype=pl.String)
    )
    return table.to_dicts()


def overview_outputs(db_path, vehicle_id, start, end, style_class=""):
    """KPIs, trend figure, per-vehicle figure, trip-table rows and its note for one filter state.

    Everything is aggregated in DuckDB (weekly per vehicle, per vehicle, the
    latest ``TRIP_TABLE_ROWS`` trips), so a year of a 100-vehicle fleet never
    travels to the browser trip by trip.
    """
    if not queries.database_ready(db_path):
        return (
            [html.P(NO_DATABASE)],
            figures.empty_figure(NO_DATABASE),
            figures.empty_figure(NO_DATABASE),
            NO_DATABASE,
            [],
        )
    with queries.session(db_path) as con:
        thresholds = queries.style_thresholds(con)
        params = queries.page_filters(vehicle_id, start, end, thresholds, style_class)
        kpis = queries.fleet_kpis(con, params)
        if kpis["n_trips"] == 0:
            return (
                kpi_cards(kpis),
                figures.empty_figure(NO_MATCH),
                figures.empty_figure(NO_MATCH),
                NO_MATCH,
                [],
            )
        weekly = queries.trend(con, params)
        per_vehicle = queries.vehicle_summary(con, params)
        trips = queries.trips(con, params)
    n = kpis["n_trips"]
    note = (
        ("1 trip" if n == 1 else f"{n} trips, newest first")
        if n <= trips.height
        else f"the latest {trips.height} of {n:,} trips (the figures above use all of them)"
    )
    return (
        kpi_cards(kpis),
        figures.consumption_trend(weekly),
        figures.vehicle_consumption(per_vehicle),
        note,
        trip_table(trips),
    )


def register_callbacks(app, db_path):
    remember_filters(app, ids.OVERVIEW_VEHICLE, ids.OVERVIEW_DATES)

    @app.callback(
        Output(ids.OVERVIEW_KPIS, "children"),
        Output(ids.OVERVIEW_TREND, "figure"),
        Output(ids.OVERVIEW_VEHICLES, "figure"),
        Output(ids.OVERVIEW_TABLE_NOTE, "children"),
        Output(ids.OVERVIEW_TABLE, "data"),
        Input(ids.OVERVIEW_VEHICLE, "value"),
        Input(ids.OVERVIEW_DATES, "start_date"),
        Input(ids.OVERVIEW_DATES, "end_date"),
        Input(ids.OVERVIEW_STYLE, "value"),
    )
    def _update(vehicle_id, start, end, style_class):
        return overview_outputs(db_path, vehicle_id, start, end, style_class)

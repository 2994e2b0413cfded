"""Fleet overview: trips, distance, energy, kWh/100 km, trend over time, per vehicle."""

from __future__ import annotations

from dash import Input, Output, dash_table, dcc, html

from dashboards import ids
from dashboards.figures import overview as figures
from dashboards.queries import overview as queries

PATH = "/"
TITLE = "Fleet overview"

TABLE_COLUMNS = [
    ("trip_key", "trip"),
    ("start_time", "start (UTC)"),
    ("distance_km", "distance [km]"),
    ("energy_kwh_measured", "energy [kWh]"),
    ("kwh_per_100km", "consumption [kWh/100 km]"),
    ("mean_ambient_temp_c", "temperature [°C]"),
    ("mean_speed_kmh", "mean speed [km/h]"),
    ("elevation_gain_m", "climb [m]"),
]


def layout(db_path):
    vehicles = queries.vehicles(db_path) if queries.database_ready(db_path) else None
    options = [{"label": "all vehicles", "value": ""}]
    if vehicles is not None:
        options += [{"label": f"{v} ({m or 'model unknown'}, {n} trips)", "value": v} for v, m, n in vehicles.rows()]
    return html.Div(
        [
            html.H2(TITLE),
            html.Div(
                [
                    html.Label("Vehicle", htmlFor=ids.OVERVIEW_VEHICLE),
                    dcc.Dropdown(id=ids.OVERVIEW_VEHICLE, options=options, value="", clearable=False, style={"width": "320px"}),
                    html.Label("Trip start between"),
                    dcc.DatePickerRange(id=ids.OVERVIEW_DATES, display_format="YYYY-MM-DD"),
                ],
                style={"display": "flex", "gap": "12px", "alignItems": "center", "flexWrap": "wrap"},
            ),
            html.Div(id=ids.OVERVIEW_KPIS, className="kpis", style={"display": "flex", "gap": "24px", "margin": "16px 0"}),
            dcc.Graph(id=ids.OVERVIEW_TREND),
            dcc.Graph(id=ids.OVERVIEW_TEMPERATURE),
            dash_table.DataTable(
                id=ids.OVERVIEW_TABLE,
                columns=[{"id": c, "name": n} for c, n in TABLE_COLUMNS],
                page_size=15,
                sort_action="native",
                style_table={"overflowX": "auto"},
            ),
        ]
    )


def _kpi(label: str, value: str):
    return html.Div([html.Div(label, style={"fontSize": "12px", "color": "#555"}), html.Div(value, style={"fontSize": "22px"})])


def kpi_cards(k: dict):
    def fmt(x, spec):
        return "—" if x is None else format(x, spec)

    return [
        _kpi("trips", fmt(k["n_trips"], "d")),
        _kpi("vehicles", fmt(k["n_vehicles"], "d")),
        _kpi("distance [km]", fmt(k["distance_km"], ",.0f")),
        _kpi("energy [kWh]", fmt(k["energy_kwh_measured"], ",.1f")),
        _kpi("consumption [kWh/100 km]", fmt(k["kwh_per_100km"], ".1f")),
    ]


def overview_outputs(db_path, vehicle_id, start, end):
    """Everything the page shows for one filter state (unit-testable without a browser)."""
    if not queries.database_ready(db_path):
        msg = "No data yet: run `evpipe ingest SOURCE --db PATH` first."
        return [html.P(msg)], figures.empty_figure(msg), figures.empty_figure(msg), []
    trips = queries.trips(db_path, vehicle_id, start, end)
    if trips.height == 0:
        msg = "No trips match these filters."
        return kpi_cards(queries.fleet_kpis(db_path, vehicle_id, start, end)), figures.empty_figure(msg), figures.empty_figure(msg), []
    table = trips.select([c for c, _ in TABLE_COLUMNS]).with_columns(
        [trips[c].round(2) for c in ("distance_km", "energy_kwh_measured", "kwh_per_100km", "mean_ambient_temp_c", "mean_speed_kmh", "elevation_gain_m")]
    )
    table = table.with_columns(table["start_time"].dt.strftime("%Y-%m-%d %H:%M"))
    return (
        kpi_cards(queries.fleet_kpis(db_path, vehicle_id, start, end)),
        figures.consumption_trend(trips),
        figures.consumption_vs_temperature(trips),
        table.to_dicts(),
    )


def register_callbacks(app, db_path):
    @app.callback(
        Output(ids.OVERVIEW_KPIS, "children"),
        Output(ids.OVERVIEW_TREND, "figure"),
        Output(ids.OVERVIEW_TEMPERATURE, "figure"),
        Output(ids.OVERVIEW_TABLE, "data"),
        Input(ids.OVERVIEW_VEHICLE, "value"),
        Input(ids.OVERVIEW_DATES, "start_date"),
        Input(ids.OVERVIEW_DATES, "end_date"),
    )
    def _update(vehicle_id, start, end):
        return overview_outputs(db_path, vehicle_id, start, end)

"""Trip explorer: one trip's route, aligned time series, cleaning events and model energies.

A trip is picked with the vehicle and (searchable) trip dropdowns, or linked
to from another page as ``/trips?trip=<vehicle_id>/<trip_id>``. Callbacks are
one line each; the plain functions below do the work and are tested without
a browser.
"""

from __future__ import annotations

from dash import Input, Output, ctx, dash_table, dcc, html, no_update

from dashboards import ids
from dashboards.figures import explorer as figures
from dashboards.pages.common import BLANK_FIGURE, empty_outputs, labelled
from dashboards.queries import explorer as queries
from pipeline.derive.kinematics import SPEED_SCALE_MAX_CORRECTION

PATH = "/trips"
TITLE = "Trip explorer"

NO_DATABASE = "No data yet: run `evpipe ingest SOURCE --db PATH` first."
NO_TRIPS = "The database has no trips yet: run `evpipe ingest SOURCE --db PATH`."

SUMMARY_COLUMNS = [{"id": "quantity", "name": "quantity"}, {"id": "value", "name": "value"}]
MODEL_COLUMNS = [
    ("model", "model"),
    ("energy_kwh_predicted", "predicted [kWh]"),
    ("energy_kwh_measured", "measured [kWh]"),
    ("energy_error_kwh", "error [kWh]"),
    ("energy_error_pct", "error [%]"),
    ("power_rmse_w", "power RMSE [W]"),
    ("heldout", "held out"),
]
EVENT_COLUMNS = [("rule", "rule"), ("action", "action"), ("n_samples", "samples"), ("detail", "detail")]
TABLE_STYLE = {"style_table": {"overflowX": "auto"}, "style_cell": {"textAlign": "left", "fontFamily": "system-ui, sans-serif", "fontSize": "13px", "padding": "2px 8px"}}


def layout(db_path, filters: dict | None = None):
    vehicles = queries.vehicles(db_path) if queries.database_ready(db_path) else None
    options = [] if vehicles is None else [{"label": f"{v} ({m or 'model unknown'}, {n} trips)", "value": v} for v, m, n in vehicles.rows()]
    # without a ?trip= link, the vehicle the analysis pages were filtered to (dashboards.pages.overview.remember_filters)
    shared = (filters or {}).get("vehicle")
    first = shared if shared in {o["value"] for o in options} else (options[0]["value"] if options else None)
    return html.Div(
        [
            html.H2(TITLE),
            html.Div(
                [
                    labelled(
                        html.Label("Vehicle", htmlFor=ids.EXPLORER_VEHICLE),
                        dcc.Dropdown(id=ids.EXPLORER_VEHICLE, options=options, value=first, clearable=False, style={"width": "360px"}),
                    ),
                    dcc.Location(id=ids.EXPLORER_URL, refresh="callback-nav"),  # written when a trip is picked
                    labelled(
                        html.Label("Trip", htmlFor=ids.EXPLORER_TRIP),
                        dcc.Dropdown(id=ids.EXPLORER_TRIP, options=[], value=None, clearable=False, searchable=True, placeholder="type to search trips", style={"width": "460px"}),
                    ),
                    labelled(
                        html.Label("Route colour", htmlFor=ids.EXPLORER_COLOUR),
                        dcc.Dropdown(
                            id=ids.EXPLORER_COLOUR, options=[{"label": v, "value": k} for k, v in figures.COLOUR_OPTIONS.items()], value="grade", clearable=False, style={"width": "300px"},
                        ),
                    ),
                ],
                style={"display": "flex", "gap": "12px", "alignItems": "center", "flexWrap": "wrap"},
            ),
            html.P(id=ids.EXPLORER_STATUS, style={"color": "#555", "margin": "8px 0"}),
            html.Div(
                [
                    html.Div(dash_table.DataTable(id=ids.EXPLORER_SUMMARY, columns=SUMMARY_COLUMNS, **TABLE_STYLE), style={"flex": "0 0 360px"}),
                    html.Div(dcc.Graph(id=ids.EXPLORER_MAP, config={"displaylogo": False}), style={"flex": "1 1 500px", "minWidth": "400px"}),
                ],
                style={"display": "flex", "gap": "16px", "alignItems": "flex-start", "flexWrap": "wrap"},
            ),
            html.H3("Energy: measured vs predicted", style={"marginBottom": "4px"}),
            dash_table.DataTable(id=ids.EXPLORER_MODELS, columns=[{"id": c, "name": n} for c, n in MODEL_COLUMNS], **TABLE_STYLE),
            dcc.Graph(id=ids.EXPLORER_SERIES, config={"displaylogo": False}),
            html.H3("Cleaning events of this trip", style={"marginBottom": "4px"}),
            dash_table.DataTable(id=ids.EXPLORER_EVENTS, columns=[{"id": c, "name": n} for c, n in EVENT_COLUMNS], **TABLE_STYLE),
        ]
    )


def _trip_label(row: dict) -> str:
    start = row["start_time"].strftime("%Y-%m-%d %H:%M") if row["start_time"] else "start unknown"
    distance = f"{row['distance_km']:.1f} km" if row["distance_km"] is not None else "distance unknown"
    extra = "" if row["has_battery_data"] else " · no battery data"
    return f"{row['trip_id']} · {start} UTC · {distance}{extra}"


def trip_selection(db_path, search: str | None, vehicle_id: str | None, triggered: str | None) -> tuple:
    """(vehicle, trip options, trip) for a URL query and a vehicle choice.

    The URL's ``?trip=vehicle/trip`` wins on page load and when the URL
    changes (a linked trip that does not exist stays selected, so the page
    says so); picking a vehicle lists its trips and selects its first one.
    """
    if not queries.database_ready(db_path):
        return vehicle_id, [], None
    from_url = triggered != ids.EXPLORER_VEHICLE
    linked = queries.trip_from_search(search) if from_url else None
    raw = queries.raw_trip_from_search(search) if from_url else None
    if linked:
        linked_vehicle = queries.resolve_trip_key(db_path, linked)[0]
        trips = queries.trips_of_vehicle(db_path, linked_vehicle)
        if trips.height:
            options = _options(trips)
            if linked not in {o["value"] for o in options}:
                options.append(_unknown_option(linked))
            return linked_vehicle, options, linked
        # a link to a vehicle the database does not hold: no vehicle picked (it showed the first
        # vehicle's name beside the unknown trip), the trip kept only as an option
        return None, [_unknown_option(linked)], linked
    if raw and not linked:  # ?trip=garbage: kept, so the page says it is not a trip key
        return vehicle_id, [_unknown_option(raw)], raw
    if not vehicle_id:
        # a link to a vehicle the database does not hold: the dropdown keeps it only as an option
        return vehicle_id, ([_unknown_option(linked)] if linked else []), linked
    options = _options(queries.trips_of_vehicle(db_path, vehicle_id))
    if linked:
        options.append(_unknown_option(linked))
    return vehicle_id, options, linked or (options[0]["value"] if options else None)


def url_search(trip_key: str | None, search: str | None):
    """``?trip=VEHICLE/TRIP`` for a trip picked on the page; ``no_update`` when the URL already says it (or no trip)."""
    if not trip_key or queries.raw_trip_from_search(search) == trip_key:
        return no_update
    return queries.trip_search(trip_key)


def _unknown_option(key: str) -> dict:
    # a dropdown drops a value it has no option for, and the page would then say "pick a trip"
    # instead of why the link leads nowhere
    return {"label": f"{key} (not in the database)", "value": key}


def _options(trips) -> list[dict]:
    return [{"label": _trip_label(r), "value": r["trip_key"]} for r in trips.iter_rows(named=True)]


def _fmt(x, spec: str, unit: str = "") -> str:
    if x is None:
        return "—"
    return f"{format(float(x), spec)}{' ' + unit if unit else ''}"


def speed_scale_text(s: dict) -> str:
    """How the trip's speed stands against GPS distance, at ingest and in the models (README "Speed against GPS distance")."""
    own, chord, travel = s.get("speed_scale"), s.get("gps_chord_m"), s.get("gps_travel_m")
    if own is None:
        return "not recorded (ingested before the check was kept)"
    if own != 1.0:
        return f"put on GPS distance at ingest (x {own:.4f})"
    if travel and chord and abs(chord / travel - 1.0) > SPEED_SCALE_MAX_CORRECTION:
        return f"as logged (GPS travels x {chord / travel:.3f}: no tyre is that far off; flagged, kept)"
    factor, status = s.get("model_speed_factor"), s.get("vehicle_speed_status")
    if factor is not None and factor != 1.0:
        return f"as logged; the models use the vehicle's GPS scale (x {factor:.4f}, table speed_calibration)"
    return "as logged" + (f" (vehicle: {status.replace('_', ' ')})" if status else "")


def summary_rows(s: dict) -> list[dict]:
    """The trip summary as (quantity, value) rows; units in the quantity."""
    soc = "—" if s["soc_start_pct"] is None else f"{s['soc_start_pct']:.1f} -> {_fmt(s['soc_end_pct'], '.1f')}"
    rows = [
        ("trip", s["trip_key"]),
        ("vehicle", f"{s['vehicle_id']} ({s['model'] or 'model unknown'})"),
        ("start (UTC)", s["start_time"].strftime("%Y-%m-%d %H:%M:%S") if s["start_time"] else "—"),
        ("duration [min]", _fmt(None if s["duration_s"] is None else s["duration_s"] / 60, ".1f")),
        ("samples", f"{s['n_samples']:,} at {_fmt(s['sample_rate_hz'], '.3g')} Hz, {s['n_segments']} segment(s)"),
        ("distance [km]", _fmt(s["distance_km"], ".2f")),
        ("energy measured [kWh]", _fmt(s["energy_kwh_measured"], ".3f") if s["has_battery_data"] else "no battery data"),
        ("consumption [kWh/100 km]", _fmt(s["kwh_per_100km"], ".1f")),
        ("mean ambient temperature [°C]", _fmt(s["mean_ambient_temp_c"], ".1f")),
        ("mean / max speed [km/h]", f"{_fmt(s['mean_speed_kmh'], '.1f')} / {_fmt(s['max_speed_kmh'], '.1f')}"),
        ("climb / descent [m]", f"{_fmt(s['elevation_gain_m'], '.0f')} / {_fmt(s['elevation_loss_m'], '.0f')}"),
        ("SOC start -> end [%]", soc),
        ("drive mode (most used)", s["drive_mode"] or "—"),
        ("PKE [m/s²]", _fmt(s["pke_mps2"], ".3f")),
        ("RMS acceleration [m/s²]", _fmt(s["rms_accel_mps2"], ".3f")),
        ("hard acceleration / braking [% of time]", f"{_fmt(s['hard_accel_share_pct'], '.1f')} / {_fmt(s['hard_brake_share_pct'], '.1f')}"),
        ("idle [% of time]", _fmt(s["idle_share_pct"], ".1f")),
        ("cleaning rules applied", str(s["n_cleaning_rules"])),
        ("speed against GPS distance", speed_scale_text(s)),
    ]
    return [{"quantity": q, "value": v} for q, v in rows]


def model_rows(models) -> list[dict]:
    out = []
    for r in models.iter_rows(named=True):
        out.append({
            "model": r["model"],
            "energy_kwh_predicted": _fmt(r["energy_kwh_predicted"], ".3f"),
            "energy_kwh_measured": _fmt(r["energy_kwh_measured"], ".3f"),
            "energy_error_kwh": _fmt(r["energy_error_kwh"], "+.3f"),
            "energy_error_pct": _fmt(r["energy_error_pct"], "+.1f"),
            "power_rmse_w": _fmt(r["power_rmse_w"], ".0f"),
            "heldout": "yes" if r["heldout"] else "no",
        })
    return out


def _empty(message: str) -> tuple:
    return empty_outputs(
        message, message, [{"quantity": "trip", "value": "—"}], [], BLANK_FIGURE, BLANK_FIGURE, []
    )


def explorer_outputs(db_path, trip_key: str | None, colour_by: str = "grade") -> tuple:
    """(status, summary rows, model rows, route figure, time-series figure, event rows) for one trip."""
    if not queries.database_ready(db_path):
        return _empty(NO_DATABASE)
    if not trip_key:
        return _empty(NO_TRIPS if queries.vehicles(db_path).height == 0 else "Pick a vehicle and a trip above.")
    if queries.parse_trip_key(trip_key) is None:
        return _empty(f"{trip_key!r} is not a trip: links look like /trips?trip=VEHICLE/TRIP.")
    data = queries.trip_data(db_path, trip_key)
    if data.summary is None:
        return _empty(f"Trip {trip_key} is not in the database (replaced or never ingested).")
    s = data.summary
    status = f"{trip_key}: {s['n_samples']:,} samples"
    if data.samples.height > figures.MAX_POINTS:
        status += f"; plotted decimated to at most {figures.MAX_POINTS:,} points per trace, peaks kept"
    if data.models.height == 0:
        status += "; no model predictions yet (run `evpipe fit`)"
    events = data.events.select([c for c, _ in EVENT_COLUMNS]).to_dicts() if data.events.height else []
    return (
        status,
        summary_rows(s),
        model_rows(data.models),
        figures.route_map(data.samples, trip_key, colour_by or "grade"),
        figures.time_series(data.samples, data.events, trip_key, bool(s["has_battery_data"])),
        events,
    )


def register_callbacks(app, db_path):
    @app.callback(
        Output(ids.EXPLORER_VEHICLE, "value"),
        Output(ids.EXPLORER_TRIP, "options"),
        Output(ids.EXPLORER_TRIP, "value"),
        Output(ids.EXPLORER_URL, "search"),
        Input(ids.URL, "search"),
        Input(ids.EXPLORER_VEHICLE, "value"),
        Input(ids.EXPLORER_TRIP, "value"),
    )
    def _select(search, vehicle_id, trip_key):
        # one callback, so that the trip picked writes the URL (through the page's own Location:
        # an output on the app's would fire this callback on pages without its inputs), and a
        # reload, Back or a copied link then shows the trip on screen, not the one first linked
        fired = {t["prop_id"].split(".")[0] for t in ctx.triggered if t.get("prop_id") not in (None, ".")}
        # the page's first call lists both dropdowns (they are new in the layout): the URL decides
        triggered = next(iter(fired)) if len(fired) == 1 else None
        if triggered == ids.EXPLORER_TRIP:
            return no_update, no_update, no_update, url_search(trip_key, search)
        vehicle, options, value = trip_selection(db_path, search, vehicle_id, triggered)
        return vehicle, options, value, (url_search(value, search) if triggered == ids.EXPLORER_VEHICLE else no_update)

    @app.callback(
        Output(ids.EXPLORER_STATUS, "children"),
        Output(ids.EXPLORER_SUMMARY, "data"),
        Output(ids.EXPLORER_MODELS, "data"),
        Output(ids.EXPLORER_MAP, "figure"),
        Output(ids.EXPLORER_SERIES, "figure"),
        Output(ids.EXPLORER_EVENTS, "data"),
        Input(ids.EXPLORER_TRIP, "value"),
        Input(ids.EXPLORER_COLOUR, "value"),
    )
    def _update(trip_key, colour_by):
        return explorer_outputs(db_path, trip_key, colour_by)

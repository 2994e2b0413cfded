"""Diagnosis: the physics the baseline left out, with evidence, where the mismatch sits, residuals before and after.

Reads what ``evpipe diagnose`` stored (``sql/schema/050_diagnosis.sql``, report
contract ``../shared/spec/diagnosis_report.md``): the findings with their
fitted parameters and 95 % intervals, held-out errors before and after, the
residual energy per bin of each dimension, per-trip predictions of the
baseline and the diagnosed model, and the run's Markdown summary. Selecting a
finding rings its trips in the residual plot and its bins in the location bars.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from dash import Input, Output, dash_table, dcc, html

from dashboards import ids
from dashboards.figures import diagnosis as figures
from dashboards.pages.common import BLANK_FIGURE, empty_outputs
from dashboards.queries import diagnosis as queries
from dashboards.queries.explorer import trip_key_readings
from pipeline.store.query import QueryFailed, QueryRefused, scrub_server_paths

log = logging.getLogger(__name__)

PATH = "/diagnosis"
TITLE = "Diagnosis"

NO_DATABASE = "No database yet: run `evpipe ingest SOURCE --db PATH`, then `evpipe fit --db PATH` and `evpipe diagnose --db PATH`."
NOT_DIAGNOSED = "The diagnosis has not run on this database yet: run `evpipe diagnose --db PATH`."
NO_FINDINGS = "No left-out physics found: the baseline explains the data within noise."

DIMENSION_ORDER = ("phase", "speed_band", "temperature_band", "soc_band", "surface", "road_condition", "heading", "route_position", "vehicle", "trip")

TABLE_COLUMNS = [
    ("rank", "rank"),
    ("effect", "effect"),
    ("explanation", "explanation"),
    ("parameters", "parameters (95 % interval)"),
    ("share_of_residual_energy_pct", "share of residual energy [%]"),
    ("heldout_before_mape_pct", "held-out MAPE before [%]"),
    ("heldout_after_mape_pct", "held-out MAPE after [%]"),
    ("heldout_before_power_rmse_w", "power RMSE before [W]"),
    ("heldout_after_power_rmse_w", "power RMSE after [W]"),
    ("improvement_pct", "held-out gain [%]"),
    ("null_improvement_pct", "gain of its null [%]"),
    ("p_value", "p-value"),
    ("alternatives", "cannot be told apart from"),
]


# --- formatting -----------------------------------------------------------------


def _num(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.4g}"


def _json(text, default):
    try:
        return json.loads(text) if text else default
    except (TypeError, json.JSONDecodeError):
        return default


def parameter_lines(parameters: dict, intervals: dict) -> list[str]:
    """One line per fitted parameter: value and 95 % interval; per-trip parameters summarised."""
    lines = []
    for name, value in parameters.items():
        if isinstance(value, dict) and name == "correlates_with":
            lines.append("correlates with " + ", ".join(f"{k} (r = {v:+.2f})" for k, v in value.items()))
        elif isinstance(value, dict):
            nums = [v for v in value.values() if isinstance(v, (int, float))]
            span = f", {_num(min(nums))} to {_num(max(nums))}" if nums else ""
            unit = "vehicles" if name.endswith("_by_vehicle") else "trips"
            lines.append(f"{name}: {len(value)} {unit}{span}")
        else:
            line = f"{name} = {_num(value)}"
            ci = intervals.get(name)
            if isinstance(ci, (list, tuple)) and len(ci) == 2:
                line += f" ({_num(ci[0])} to {_num(ci[1])})"
            lines.append(line)
    return lines


def _intervals_by_rank(report: dict) -> dict[int, dict]:
    return {f.get("rank"): (f.get("evidence") or {}).get("intervals_95pct") or {} for f in report.get("findings") or []}


def _by_vehicle_by_rank(report: dict) -> dict[int, dict]:
    return {f.get("rank"): (f.get("evidence") or {}).get("improvement_by_vehicle") or {} for f in report.get("findings") or []}


def _by_vehicle_text(by_vehicle: dict) -> str:
    """Each vehicle's held-out gain on its own trips, largest share of the fleet's gain first."""
    items = sorted(by_vehicle.items(), key=lambda kv: -(kv[1].get("share_of_improvement_pct") or 0.0))
    return "; ".join(
        f"{vid} {_num(f.get('improvement_pct'))} % of its own error" + (f" ({round(f['share_of_improvement_pct']) or 0:.0f} % of the gain)" if f.get("share_of_improvement_pct") is not None else "")
        for vid, f in items
    )


def findings_rows(findings, report: dict) -> list[dict]:
    """DataTable rows of the findings, numbers as stored (rounded for reading)."""
    intervals = _intervals_by_rank(report)
    rows = []
    for f in findings.to_dicts():
        params = _json(f["parameters_json"], {})
        alternatives = _json(f["alternatives_json"], [])

        def r(x, nd):
            return None if x is None else round(x, nd)

        rows.append(
            {
                "rank": f["rank"],
                "effect": f["effect"],
                "explanation": f["explanation"],
                "parameters": "\n".join(parameter_lines(params, intervals.get(f["rank"], {}))),
                "share_of_residual_energy_pct": r(f["share_of_residual_energy_pct"], 1),
                "heldout_before_mape_pct": r(f["heldout_before_mape_pct"], 2),
                "heldout_after_mape_pct": r(f["heldout_after_mape_pct"], 2),
                "heldout_before_power_rmse_w": r(f["heldout_before_power_rmse_w"], 0),
                "heldout_after_power_rmse_w": r(f["heldout_after_power_rmse_w"], 0),
                "improvement_pct": r(f["improvement_pct"], 2),
                "null_improvement_pct": r(f["null_improvement_pct"], 2),
                "p_value": None if f["p_value"] is None else f"{f['p_value']:.2g}",
                "alternatives": ", ".join(alternatives) if alternatives else "none",
            }
        )
    return rows


def _kpi(label: str, value: str):
    return html.Div([html.Div(label, style={"fontSize": "12px", "color": "#555"}), html.Div(value, style={"fontSize": "20px"})])


def _metrics(m: dict | None) -> tuple[str, str]:
    m = m or {}
    mape = m.get("trip_energy_mape_pct")
    return ("—" if mape is None else f"{mape:.2f}"), _num(m.get("power_rmse_w"))


def status_block(run: dict, n_findings: int):
    report = run.get("report") or {}
    b_mape, b_rmse = _metrics(report.get("baseline"))
    f_mape, f_rmse = _metrics(report.get("final"))
    kpis = html.Div(
        [
            _kpi("diagnosed (UTC)", run["diagnosed_at"].strftime("%Y-%m-%d %H:%M") if run.get("diagnosed_at") else "—"),
            _kpi("trips", _num(run.get("n_trips"))),
            _kpi("findings", str(n_findings)),
            _kpi("held-out trip-energy MAPE [%]", f"{b_mape} → {f_mape}"),
            _kpi("held-out power RMSE [W]", f"{b_rmse} → {f_rmse}"),
        ],
        className="kpis",
        style={"display": "flex", "gap": "24px", "margin": "8px 0", "flexWrap": "wrap"},
    )
    children = [kpis]
    after, now = run.get("trips_ingested_after") or 0, run.get("trips_now")
    if after or (now is not None and run.get("n_trips") is not None and now != run["n_trips"]):
        children.insert(
            0,
            html.P(
                f"Out of date: the database now holds {now} trips ({after} ingested after this diagnosis); run `evpipe diagnose` again.",
                className="diagnosis-stale",
                style={"color": "#b71c1c"},
            ),
        )
    elif run.get("fits_after"):
        children.insert(
            0,
            html.P(
                "Out of date: `evpipe fit` ran after this diagnosis, so its per-trip 'diagnosed' predictions were cleared; run `evpipe diagnose` again.",
                className="diagnosis-stale",
                style={"color": "#b71c1c"},
            ),
        )
    if n_findings == 0:
        # the Markdown summary lists near misses ("No finding is established"): the page must not
        # say that nothing beat its null when something did
        near = "No finding is established" in (run.get("summary_md") or "")
        text = (
            " Some effects improved the held-out fit by more than their nulls did, but none passed every acceptance rule; the summary below lists the closest candidates, why each was not accepted, and what they would be."
            if near
            else " No catalogue effect improved the fit on held-out trips by more than its scrambled null did; the evidence is below."
        )
        children.insert(0, html.P([html.Strong("No finding is established." if near else NO_FINDINGS), text], className="diagnosis-no-findings"))
    return children


def finding_detail(finding: dict | None, report: dict):
    """The selected finding: explanation, where, parameters with intervals, trips, evidence."""
    if finding is None:
        return [html.P("Select a finding to see its parameters and to ring its trips and bins in the plots.", style={"color": "#555"})]
    params = _json(finding["parameters_json"], {})
    intervals = _intervals_by_rank(report).get(finding["rank"], {})
    by_vehicle = _by_vehicle_by_rank(report).get(finding["rank"], {})
    trips = _json(finding["location_trips_json"], [])
    alternatives = _json(finding["alternatives_json"], [])
    rows = []
    for name, value in params.items():
        if isinstance(value, dict):
            per = intervals.get(name) if isinstance(intervals.get(name), dict) else {}
            for k, v in list(value.items())[:50]:
                lo, hi = per.get(k) or [None, None]
                rows.append(html.Tr([html.Td(f"{name} [{k}]"), html.Td(_num(v)), html.Td(_num(lo)), html.Td(_num(hi))]))
        else:
            ci = intervals.get(name) or [None, None]
            rows.append(html.Tr([html.Td(name), html.Td(_num(value)), html.Td(_num(ci[0])), html.Td(_num(ci[1]))]))
    table = html.Table(
        [html.Thead(html.Tr([html.Th("parameter (unit in the name)"), html.Th("value"), html.Th("95 % low"), html.Th("95 % high")])), html.Tbody(rows)],
        className="diagnosis-parameters",
        style={"borderSpacing": "12px 2px"},
    )
    return [
        html.H3(f"{finding['rank']}. {finding['effect']}"),
        html.P(finding["explanation"]),
        html.P([html.Strong("Where: "), finding["location_where"] or "—", f" ({_num(finding['share_of_residual_energy_pct'])} % of the residual energy)"]),
        table,
        html.P([html.Strong("Most on: "), ", ".join(trips) if trips else "all trips alike"]),
        html.P(
            [
                html.Strong("Evidence: "),
                f"held-out gain {_num(finding['improvement_pct'])} % against {_num(finding['null_improvement_pct'])} % for its scrambled null, p = {finding['p_value']:.2g}; "
                f"held-out MAPE {finding['heldout_before_mape_pct']:.2f} → {finding['heldout_after_mape_pct']:.2f} %, "
                f"power RMSE {_num(finding['heldout_before_power_rmse_w'])} → {_num(finding['heldout_after_power_rmse_w'])} W.",
            ]
        ),
        *([html.P([html.Strong("By vehicle (held-out gain on its own trips): "), _by_vehicle_text(by_vehicle)])] if by_vehicle else []),
        html.P([html.Strong("Cannot be told apart from: "), ", ".join(alternatives) if alternatives else "none (the data separates it from every confusable effect)"]),
    ]


def unexplained_block(findings: list[dict], locations, dimension: str | None):
    """What the report says is left: an ``unexplained`` finding, and where the residual after the findings sits."""
    un = next((f for f in findings if f["effect"] == "unexplained"), None)
    if un is not None:
        corr = _json(un["parameters_json"], {}).get("correlates_with") or {}
        children = [
            html.P([html.Strong("Unexplained residual remains: "), un["explanation"] + "."]),
            html.P(
                f"A generic learner predicts {_num(un['improvement_pct'])} % of the remaining residual on held-out trips "
                f"(its time-scrambled null {_num(un['null_improvement_pct'])} %, p = {un['p_value']:.2g})"
                + (f"; strongest correlates: {', '.join(f'{k} (r = {v:+.2f})' for k, v in corr.items())}" if corr else "")
                + "."
            ),
        ]
    else:
        children = [
            html.P(
                [
                    html.Strong("No unexplained structure reported: "),
                    "after the findings, a generic learner did not predict the remaining residual on held-out trips better than on a time-scrambled copy (or there was too little data to try).",
                ]
            )
        ]
    if locations is not None and locations.height and dimension:
        top = locations.filter(~locations["is_other"]).sort("share_after_pct", descending=True, nulls_last=True).head(3)
        if top.height:
            parts = [f"{r['bin']} ({_num(r['share_after_pct'])} %, {r['residual_kwh_after']:+.3f} kWh)" for r in top.to_dicts()]
            children.append(html.P(f"Largest share of the residual left after the findings, by {dimension.replace('_', ' ')}: " + ", ".join(parts) + "."))
    return children


def summary_text(run: dict, db_path) -> str:
    """The run's Markdown summary with the server's paths replaced (the dataset by its file name)."""
    text = run.get("summary_md") or ""
    dataset = run.get("dataset") or ""
    # the folders ingested from, "; "-separated (``pipeline.diagnose.run._ingested_from``)
    if "/" in dataset:
        text = text.replace(dataset, "; ".join(Path(p).name for p in dataset.split("; ")))
    return scrub_server_paths(text, db_path)


# --- page -----------------------------------------------------------------------


def _dimension_options(dims) -> list[dict]:
    present = dict(zip(dims["dimension"].to_list(), dims["n_bins"].to_list(), strict=True)) if dims.height else {}
    ordered = [d for d in DIMENSION_ORDER if d in present] + sorted(d for d in present if d not in DIMENSION_ORDER)
    return [{"label": f"{d.replace('_', ' ')} ({present[d]} bins)", "value": d} for d in ordered]


def layout(db_path, filters: dict | None = None):
    finding_options, dimension_options = [], []
    if queries.database_ready(db_path):
        try:
            findings, dims = queries.options(db_path)
            finding_options = [{"label": f"{r}. {e}", "value": r} for r, e in findings.select("rank", "effect").rows()]
            dimension_options = _dimension_options(dims)
        except Exception:  # the callback explains; the layout must still render
            log.exception("diagnosis page: could not read the options")
    dimension = "phase" if any(o["value"] == "phase" for o in dimension_options) else (dimension_options[0]["value"] if dimension_options else None)
    row = {"display": "flex", "gap": "12px", "alignItems": "center", "flexWrap": "wrap", "margin": "8px 0"}
    return html.Div(
        [
            html.H2(TITLE),
            html.Div(id=ids.DIAGNOSIS_STATUS),
            html.H3("Findings"),
            html.Div(
                [
                    html.Label("Finding", htmlFor=ids.DIAGNOSIS_FINDING),
                    dcc.Dropdown(
                        id=ids.DIAGNOSIS_FINDING, options=finding_options, value=finding_options[0]["value"] if finding_options else None,
                        placeholder="no finding selected", style={"width": "360px"},
                    ),
                ],
                style=row,
            ),
            dash_table.DataTable(
                id=ids.DIAGNOSIS_FINDINGS_TABLE,
                columns=[{"id": c, "name": n} for c, n in TABLE_COLUMNS],
                data=[],
                style_table={"overflowX": "auto"},
                style_cell={"whiteSpace": "pre-line", "textAlign": "left", "fontSize": "13px", "maxWidth": "360px", "verticalAlign": "top"},
                style_header={"fontWeight": 600, "whiteSpace": "normal"},
            ),
            html.Div(id=ids.DIAGNOSIS_DETAIL, style={"margin": "12px 0"}),
            html.H3("Where the mismatch sits"),
            html.Div(
                [
                    html.Label("Dimension", htmlFor=ids.DIAGNOSIS_DIMENSION),
                    dcc.Dropdown(id=ids.DIAGNOSIS_DIMENSION, options=dimension_options, value=dimension, clearable=False, style={"width": "320px"}),
                ],
                style=row,
            ),
            dcc.Graph(id=ids.DIAGNOSIS_LOCATIONS),
            html.H3("Residuals before and after"),
            html.P(
                "Before: the baseline of `evpipe fit`; after: the baseline plus every finding (model `diagnosed`), on held-out trips. "
                "The findings table's before/after errors are the same held-out figures, one finding after another (`trip_predictions` gives the first and the last).",
                style={"fontSize": "13px", "color": "#555"},
            ),
            html.Div(
                [
                    html.Label("x axis", htmlFor=ids.DIAGNOSIS_RESIDUAL_X),
                    dcc.Dropdown(
                        id=ids.DIAGNOSIS_RESIDUAL_X, options=[{"label": v, "value": k} for k, v in figures.RESIDUAL_X.items()],
                        value="mean_ambient_temp_c", clearable=False, style={"width": "320px"},
                    ),
                ],
                style=row,
            ),
            html.Div(
                [dcc.Graph(id=ids.DIAGNOSIS_RESIDUALS, style={"flex": "3 1 600px"}), dcc.Graph(id=ids.DIAGNOSIS_ERRORS, style={"flex": "2 1 400px"})],
                style={"display": "flex", "flexWrap": "wrap"},
            ),
            html.H3("What is left unexplained"),
            html.Div(id=ids.DIAGNOSIS_UNEXPLAINED),
            html.H3("Summary of the run"),
            dcc.Markdown(id=ids.DIAGNOSIS_SUMMARY),
        ]
    )


def _selected(findings: list[dict], rank) -> tuple[dict | None, frozenset[str]]:
    selected = next((f for f in findings if f["rank"] == rank), None)
    return selected, frozenset(_json(selected["location_trips_json"], [])) if selected else frozenset()


def _status_only(message: str, trips_fig=BLANK_FIGURE, errors_fig=BLANK_FIGURE) -> tuple:
    """``diagnosis_outputs`` with only a status line: no findings, detail or summary."""
    status = [html.P(message, className="diagnosis-empty")]
    return empty_outputs(message, status, [], [], [], trips_fig, errors_fig, "")


def diagnosis_outputs(db_path, rank, x_col):
    """The findings, the selected finding, the residual plots and the summary (unit-testable without a browser).

    Returns ``(status, table rows, table highlight styles, finding detail,
    residual figure, error figure, summary Markdown)``.
    """
    if not queries.database_ready(db_path):
        return _status_only(NO_DATABASE)
    try:
        data = queries.load(db_path)
    except (QueryFailed, QueryRefused, OSError) as exc:
        return _status_only(
            f"The diagnosis could not be read: {scrub_server_paths(str(exc), db_path)}"
        )
    findings = data.findings.to_dicts() if data.run is not None else []
    selected, highlight_trips = _selected(findings, rank)
    trips_fig = figures.trip_residuals(data.trips, x_col or "mean_ambient_temp_c", highlight_trips)
    errors_fig = figures.residual_distribution(data.trips)
    if data.run is None:  # the baseline's residuals are still worth seeing
        return _status_only(NOT_DIAGNOSED, trips_fig, errors_fig)
    report = data.run.get("report") or {}
    styles = [{"if": {"filter_query": f"{{rank}} = {selected['rank']}"}, "backgroundColor": "#fff3e0"}] if selected else []
    return (
        status_block(data.run, len(findings)),
        findings_rows(data.findings, report),
        styles,
        finding_detail(selected, report) if findings else [html.P(NO_FINDINGS)],
        trips_fig,
        errors_fig,
        summary_text(data.run, db_path),
    )


def diagnosis_location_outputs(db_path, rank, dimension):
    """``(location figure, unexplained)``: where the residual sits along ``dimension``, the finding's bins outlined."""
    if not queries.database_ready(db_path):
        return figures.empty_figure(NO_DATABASE), []
    try:
        data = queries.load_locations(db_path, dimension)
    except (QueryFailed, QueryRefused, OSError) as exc:
        return figures.empty_figure(f"The diagnosis could not be read: {scrub_server_paths(str(exc), db_path)}"), []
    if data.run is None:
        return figures.empty_figure(NOT_DIAGNOSED), []
    findings = data.findings.to_dicts()
    selected, highlight_trips = _selected(findings, rank)
    if not dimension:
        return figures.empty_figure("No residual locations stored."), unexplained_block(findings, None, None)
    # a trip's vehicle bin too, under every reading of its key (a vehicle id may hold a "/")
    highlight_bins = highlight_trips | {v for k in highlight_trips for v, _ in trip_key_readings(k)}
    title = None
    if selected is not None:
        title = f"Residual energy by {dimension.replace('_', ' ')}; finding {selected['rank']} ({selected['effect']}) sits at: {selected['location_where']}"
    return figures.location_bars(data.locations, dimension, highlight_bins, title), unexplained_block(findings, data.locations, dimension)


def register_callbacks(app, db_path):
    @app.callback(
        Output(ids.DIAGNOSIS_STATUS, "children"),
        Output(ids.DIAGNOSIS_FINDINGS_TABLE, "data"),
        Output(ids.DIAGNOSIS_FINDINGS_TABLE, "style_data_conditional"),
        Output(ids.DIAGNOSIS_DETAIL, "children"),
        Output(ids.DIAGNOSIS_RESIDUALS, "figure"),
        Output(ids.DIAGNOSIS_ERRORS, "figure"),
        Output(ids.DIAGNOSIS_SUMMARY, "children"),
        Input(ids.DIAGNOSIS_FINDING, "value"),
        Input(ids.DIAGNOSIS_RESIDUAL_X, "value"),
    )
    def _update(rank, x_col):
        return diagnosis_outputs(db_path, rank, x_col)

    @app.callback(
        Output(ids.DIAGNOSIS_LOCATIONS, "figure"),
        Output(ids.DIAGNOSIS_UNEXPLAINED, "children"),
        Input(ids.DIAGNOSIS_FINDING, "value"),
        Input(ids.DIAGNOSIS_DIMENSION, "value"),
    )
    def _locate(rank, dimension):
        return diagnosis_location_outputs(db_path, rank, dimension)

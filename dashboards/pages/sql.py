"""SQL: a read-only query box over the results, preset queries from ``sql/examples``, a table and a CSV download.

Every query runs through ``pipeline.store.query.run_query`` locked down (see
its module docstring for the walls and ``tests/store/test_query_security.py``
for the attacks tried); the page shows the limits and, for a refused or failed
query, one clear line without a stack trace or a server path.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import math

import polars as pl
from dash import Input, Output, State, ctx, dash_table, dcc, html, no_update

from dashboards import ids
from dashboards.queries import sql as queries
from pipeline.store.query import QueryFailed, QueryRefused, QueryTimeout, csv_text

log = logging.getLogger(__name__)

PATH = "/sql"
TITLE = "SQL"

NO_DATABASE = "No database yet: run `evpipe ingest SOURCE --db PATH` first."
HINT = "Choose a preset or type a query, then press Run."
TABLES_HINT = (
    "Tables and views: trips, samples, vehicles, trip_predictions, trip_model_stats, model_summary, sample_predictions, "
    "diagnosis_findings, diagnosis_locations, diagnosis_runs, cleaning_events, ingestion_runs, ingested_files, quarantine (`show tables` lists them all)."
)


def limits_text() -> str:
    return (
        f"Read-only: the database is attached read-only and the query cannot write, change settings or read other files or URLs. "
        f"At most {queries.ROW_LIMIT:,} rows, {queries.TIME_LIMIT_S:g} s and {queries.MEMORY_LIMIT} of memory per query; one statement at a time."
    )


def layout(db_path, filters: dict | None = None):
    options = [{"label": f"{p.name}: {p.title}", "value": p.name} for p in queries.presets()]
    return html.Div(
        [
            html.H2(TITLE),
            html.P(limits_text(), id=ids.SQL_LIMITS, style={"color": "#555"}),
            html.Div(
                [
                    html.Label("Preset", htmlFor=ids.SQL_PRESET),
                    dcc.Dropdown(id=ids.SQL_PRESET, options=options, value=None, placeholder="choose a preset query from sql/examples", style={"width": "640px"}),
                ],
                style={"display": "flex", "gap": "12px", "alignItems": "center", "flexWrap": "wrap"},
            ),
            dcc.Textarea(
                id=ids.SQL_TEXT,
                value="",
                placeholder="select vehicle_id, count(*) as trips from trips group by vehicle_id",
                spellCheck=False,
                style={"width": "100%", "height": "180px", "fontFamily": "monospace", "fontSize": "13px", "marginTop": "8px"},
            ),
            html.Div(
                [
                    html.Button("Run", id=ids.SQL_RUN, n_clicks=0),
                    html.Button("Download CSV", id=ids.SQL_DOWNLOAD_BUTTON, n_clicks=0),
                    dcc.Download(id=ids.SQL_DOWNLOAD),
                ],
                style={"display": "flex", "gap": "12px", "margin": "8px 0"},
            ),
            html.P(TABLES_HINT, style={"fontSize": "12px", "color": "#555"}),
            html.Div(id=ids.SQL_MESSAGE, children=_message(HINT, "hint")),
            dash_table.DataTable(
                id=ids.SQL_TABLE,
                columns=[],
                data=[],
                page_size=25,
                sort_action="native",
                style_table={"overflowX": "auto"},
                style_cell={"fontFamily": "monospace", "fontSize": "12px", "maxWidth": "420px", "whiteSpace": "normal", "textAlign": "left"},
            ),
        ]
    )


def _message(text: str, kind: str):
    """One status line; ``kind`` is ok, hint, refused or error (a class the browser tests look for)."""
    colour = {"ok": "#1b5e20", "hint": "#555", "refused": "#b71c1c", "error": "#b71c1c"}[kind]
    role = "alert" if kind in ("refused", "error") else "status"
    return html.Div(text, className=f"sql-message sql-{kind}", role=role, style={"color": colour, "margin": "8px 0", "fontWeight": 600 if kind != "hint" else 400})


def _cell(v):
    """A JSON-safe table cell: non-finite floats become empty, times ISO text, anything nested its text."""
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, int):
        # the browser reads JSON numbers as doubles: beyond 2^53 an integer (a file's mtime_ns)
        # would show rounded, so it travels as its digits
        return v if abs(v) <= 2**53 else str(v)
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (dt.datetime, dt.date, dt.time)):
        return v.isoformat(sep=" ") if isinstance(v, dt.datetime) else v.isoformat()
    if isinstance(v, (list, dict, tuple)):
        return json.dumps(v, default=str)
    return str(v)


def table_payload(frame: pl.DataFrame) -> tuple[list[dict], list[dict]]:
    """DataTable ``columns`` and ``data`` for a result frame."""
    columns = [{"id": c, "name": c} for c in frame.columns]
    rows = frame.rows()
    data = [{c: _cell(v) for c, v in zip(frame.columns, r, strict=True)} for r in rows]
    return columns, data


def _failure(exc: Exception) -> tuple[str, str]:
    if isinstance(exc, QueryRefused):
        return f"Refused: {exc}", "refused"
    if isinstance(exc, QueryTimeout):
        return f"Stopped: {exc}", "error"
    if isinstance(exc, QueryFailed):
        return f"Query failed: {exc}", "error"
    log.exception("SQL page: unexpected error")  # the details stay in the server log
    return f"Query failed ({type(exc).__name__}); the server log has the details.", "error"


def sql_outputs(db_path, query_text):
    """``(columns, data, message)`` for the query box (unit-testable without a browser)."""
    if not queries.database_ready(db_path):
        return [], [], _message(NO_DATABASE, "hint")
    if not (query_text or "").strip():
        return [], [], _message(HINT, "hint")
    try:
        frame, truncated = queries.run_user_query(db_path, query_text)
    except Exception as exc:  # refused, failed, timed out: one line, no trace, no path
        text, kind = _failure(exc)
        return [], [], _message(text, kind)
    columns, data = table_payload(frame)
    n = f"{frame.height:,} row{'s' if frame.height != 1 else ''}"
    if truncated:
        text = f"{n} shown: the result has more, cut at the row limit of {queries.ROW_LIMIT:,} (add a WHERE or LIMIT)."
    else:
        text = f"{n}, {len(columns)} column{'s' if len(columns) != 1 else ''}."
    return columns, data, _message(text, "ok")


def sql_page_outputs(db_path, triggered_id, preset, query_text):
    """The text box and the result: a chosen preset replaces the text and runs it; Run runs the text."""
    if triggered_id == ids.SQL_PRESET and preset:
        query_text = queries.preset_text(preset) or query_text
    elif triggered_id != ids.SQL_RUN:
        return (query_text or "", [], [], _message(HINT if queries.database_ready(db_path) else NO_DATABASE, "hint"))
    return (query_text, *sql_outputs(db_path, query_text))


def sql_csv(db_path, query_text):
    """``(download, message)``: the query's rows as CSV (same limits as the table), or a message why not."""
    if not queries.database_ready(db_path):
        return None, _message(NO_DATABASE, "hint")
    if not (query_text or "").strip():
        return None, _message(HINT, "hint")
    try:
        frame, truncated = queries.run_user_query(db_path, query_text)
    except Exception as exc:
        text, kind = _failure(exc)
        return None, _message(text, kind)
    note = f" (cut at the row limit of {queries.ROW_LIMIT:,})" if truncated else ""
    csv = csv_text(frame)
    return {"content": csv, "filename": "evpipe-query.csv", "type": "text/csv"}, _message(f"Downloaded {frame.height:,} rows as CSV{note}.", "ok")


def register_callbacks(app, db_path):
    @app.callback(
        Output(ids.SQL_TEXT, "value"),
        Output(ids.SQL_TABLE, "columns"),
        Output(ids.SQL_TABLE, "data"),
        Output(ids.SQL_MESSAGE, "children"),
        Input(ids.SQL_PRESET, "value"),
        Input(ids.SQL_RUN, "n_clicks"),
        State(ids.SQL_TEXT, "value"),
    )
    def _run(preset, _n_clicks, query_text):
        return sql_page_outputs(db_path, ctx.triggered_id, preset, query_text)

    @app.callback(
        Output(ids.SQL_DOWNLOAD, "data"),
        Output(ids.SQL_MESSAGE, "children", allow_duplicate=True),
        Input(ids.SQL_DOWNLOAD_BUTTON, "n_clicks"),
        State(ids.SQL_TEXT, "value"),
        prevent_initial_call=True,
    )
    def _download(_n_clicks, query_text):
        download, message = sql_csv(db_path, query_text)
        return (download or no_update), message

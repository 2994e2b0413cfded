"""The Dash app: ``create_app(db_path)`` builds it, ``serve`` runs it.

No module-level state: the database path is closed over by the callbacks.
The server binds to 127.0.0.1 unless told otherwise and runs without Dash's
debug mode unless asked, so no stack trace or file path reaches a browser.
"""

from __future__ import annotations

import logging
from pathlib import Path

from dash import Dash, Input, Output, State, dcc, html

from dashboards import ids
from dashboards.pages import PAGES

log = logging.getLogger(__name__)


def create_app(db_path: Path | str) -> Dash:
    db_path = Path(db_path).resolve()
    app = Dash(__name__, title="evpipe", suppress_callback_exceptions=True, update_title=None)
    nav = html.Nav(
        [dcc.Link(p.TITLE, href=p.PATH, style={"marginRight": "16px"}) for p in PAGES], id=ids.NAV
    )
    app.layout = html.Div(
        [
            dcc.Location(id=ids.URL),
            # the analysis pages' vehicle and dates, for the tab's session: a filter set on one page holds on the next
            dcc.Store(id=ids.FLEET_FILTER, storage_type="session"),
            html.H1("evpipe", style={"margin": "8px 0"}),
            nav,
            html.Hr(),
            html.Div(id=ids.PAGE),
        ],
        style={"fontFamily": "system-ui, sans-serif", "margin": "0 24px"},
    )
    by_path = {p.PATH: p for p in PAGES}

    @app.callback(
        Output(ids.PAGE, "children"), Input(ids.URL, "pathname"), State(ids.FLEET_FILTER, "data")
    )
    def _route(pathname, filters):
        page = by_path.get(pathname or "/")
        if page is None:
            return html.Div(
                [html.H2("Page not found"), dcc.Link("back to the fleet overview", href="/")]
            )
        return page.layout(db_path, filters=filters)

    for page in PAGES:
        page.register_callbacks(app, db_path)
    return app


def serve(
    db_path: Path | str, host: str = "127.0.0.1", port: int = 8050, debug: bool = False
) -> None:
    app = create_app(db_path)
    print(
        f"dashboard: http://{host}:{port}/  (database {Path(db_path).resolve()}; Ctrl+C to stop)",
        flush=True,
    )
    app.run(host=host, port=port, debug=debug)

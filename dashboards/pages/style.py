"""Consumption vs driving style (placeholder until the page lands)."""

from __future__ import annotations

from dash import html

PATH = "/style"
TITLE = "Consumption vs driving style"


def layout(db_path):
    return html.Div([html.H2(TITLE), html.P("This page is being built.")])


def register_callbacks(app, db_path):
    return None

"""Figure helpers every page uses: the empty state and the house style."""

from __future__ import annotations

import plotly.graph_objects as go

TEMPLATE = "plotly_white"


def empty_figure(message: str, height: int = 320) -> go.Figure:
    """A blank figure that says why it is blank (no data yet, nothing matches, no findings)."""
    fig = go.Figure()
    fig.add_annotation(text=message, showarrow=False, font={"size": 14}, xref="paper", yref="paper", x=0.5, y=0.5)
    fig.update_xaxes(visible=False)
    fig.update_yaxes(visible=False)
    fig.update_layout(template=TEMPLATE, height=height)
    return fig

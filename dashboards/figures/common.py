"""Figure helpers the pages share: the empty state, the house style and the bin-means trace."""

from __future__ import annotations

import plotly.graph_objects as go
import plotly.io as pio

# plotly_white's layout without its per-trace-type defaults: plotly deep-copies
# the template into every figure and every update_layout, and the full one
# costs ~35 ms a copy, a third of a callback's 300 ms budget. The look is the same.
pio.templates["evpipe"] = go.layout.Template(layout=pio.templates["plotly_white"].layout)
pio.templates.default = "evpipe"
TEMPLATE = "evpipe"


def empty_figure(message: str, height: int = 320) -> go.Figure:
    """A blank figure that says why it is blank (no data yet, nothing matches, no findings)."""
    fig = go.Figure()
    fig.add_annotation(text=message, showarrow=False, font={"size": 14}, xref="paper", yref="paper", x=0.5, y=0.5)
    fig.update_xaxes(visible=False)
    fig.update_yaxes(visible=False)
    fig.update_layout(template=TEMPLATE, height=height)
    return fig


def bin_means_traces(bins: tuple, name: str, bin_label: str, **style) -> list[go.Scatter]:
    """The mean consumption per bin over every trip, as a list of zero traces (no bins) or one.

    ``bins``: (centres, mean consumption [kWh/100 km], trip counts) from
    ``dashboards.analysis.binned_means``; ``bin_label`` names a bin in the hover
    text (a plotly template of ``%{x}``); ``style`` sets the trace's mode, line
    and markers. The means cover every trip, not only the sample drawn as markers.
    """
    centres, means, counts = bins
    if not len(centres):
        return []
    hover = bin_label + ": mean %{y:.1f} kWh/100 km over %{customdata} trips<extra></extra>"
    return [
        go.Scatter(x=centres, y=means, name=name, customdata=counts, hovertemplate=hover, **style)
    ]

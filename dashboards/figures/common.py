"""Figure helpers the pages share: the empty state, the house style and the bin-means trace."""

from __future__ import annotations

import textwrap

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


def titled(title: str, lines: tuple[str, ...] | list[str] = (), width: int = 90) -> tuple[dict, int]:
    """A title with small subtitle lines wrapped at ``width`` characters; returns (title, top margin [px]).

    Plotly does not wrap a title: a long subtitle ran past a half-width chart's edge and was cut
    ("cobblestone (" at 1400 px). The top margin grows with the lines so none sits on the plot.
    """
    wrapped = [w for line in lines if line for w in textwrap.wrap(line, width, break_on_hyphens=False)]
    text = title + ("<br><sup>" + "<br>".join(wrapped) + "</sup>" if wrapped else "")
    # hung below the toolbar (about 30 px at the top right, over a long title at 800-1400 px): a
    # centred title grows both ways and its last lines sat on the plot (a line is about 22 px)
    return {"text": text, "yref": "container", "y": 1, "yanchor": "top", "pad": {"t": 34}}, 76 + 22 * len(wrapped)

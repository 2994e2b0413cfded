"""What the pages share that is not a page: the outputs of a callback with nothing to show."""

from __future__ import annotations

from dash import html

from dashboards.figures.common import empty_figure

BLANK_FIGURE = object()
"""A graph's place in ``empty_outputs``: filled with a blank figure that says the message."""


def empty_outputs(message: str, *outputs) -> tuple:
    """A callback's ``outputs`` in order, each ``BLANK_FIGURE`` replaced by one blank figure saying ``message``.

    For the states with nothing to show (no database, no trip picked, a read
    that failed): every graph then explains itself with the page's status
    message instead of drawing empty axes.
    """
    if not any(o is BLANK_FIGURE for o in outputs):
        return outputs
    fig = empty_figure(message)
    return tuple(fig if o is BLANK_FIGURE else o for o in outputs)


def labelled(label, control) -> html.Div:
    """A label and its control kept on one line: a narrow window wraps pairs, not a label away from its box."""
    return html.Div([label, control], style={"display": "flex", "gap": "8px", "alignItems": "center", "whiteSpace": "nowrap"})


def labelled_pairs(controls: list) -> list:
    """Controls with each ``html.Label`` kept beside the control after it (``labelled``)."""
    out, i = [], 0
    while i < len(controls):
        if isinstance(controls[i], html.Label) and i + 1 < len(controls):
            out.append(labelled(controls[i], controls[i + 1]))
            i += 2
        else:
            out.append(controls[i])
            i += 1
    return out

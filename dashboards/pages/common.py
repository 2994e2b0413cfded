"""What the pages share that is not a page: the outputs of a callback with nothing to show."""

from __future__ import annotations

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

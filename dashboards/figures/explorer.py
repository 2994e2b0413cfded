"""Figures of the trip explorer: the route and the aligned time series of one trip.

Pure functions from frames (``dashboards.queries.explorer``) to figures. No
map tiles: the route is a plain longitude/latitude scatter whose axes keep
the local shape (one degree of longitude drawn cos(latitude) as long as one
of latitude), so it works offline. Long trips are decimated for plotting,
never for what is computed: at most ``MAX_POINTS`` points per trace.

Figures are assembled as plain dicts and validated once by ``go.Figure``:
plotly re-validates the whole figure on every ``add_trace``/``add_shape``/
``update_layout``, which made the time series cost ~200 ms on a busy
machine against ~40 ms this way (the 300 ms budget is for the whole callback).
"""

from __future__ import annotations

import copy
import math
from functools import cache

import numpy as np
import plotly.graph_objects as go
import polars as pl
from plotly.subplots import make_subplots

from dashboards.figures.common import TEMPLATE, empty_figure

__all__ = [
    "COLOUR_OPTIONS",
    "EVENT_TRACE_GROUP",
    "MAX_POINTS",
    "empty_figure",
    "event_positions",
    "minmax_indices",
    "route_map",
    "time_series",
]

MAX_POINTS = 5000
"""Points per trace above which a series is decimated (a 2 h trip at 1 Hz is 7200 samples)."""

COLOUR_OPTIONS = {
    "grade": "grade [%]",
    "residual_baseline": "residual: measured - baseline [kW]",
    "residual_diagnosed": "residual: measured - diagnosed [kW]",
    "speed": "speed [km/h]",
}

EVENT_TRACE_GROUP = "cleaning"
"""``legendgroup`` of the cleaning-event traces of the time series: one trace per event row."""

RULE_FLAGS = {
    "speed_invalid": "flag_speed_repaired",
    "speed_spike": "flag_speed_repaired",
    "pedal_overlap": "flag_pedal_conflict",
    "gps_dropout_filled": "flag_gps_filled",
    "altitude_spike": "flag_altitude_repaired",
    "altitude_invalid": "flag_altitude_repaired",
    "battery_outlier": "flag_battery_repaired",
}
"""Rules whose affected samples carry a per-sample flag column (pipeline/clean/trip.py)."""

NO_POSITION_RULES = ("gps_dropout_long", "gps_invalid")
"""Rules whose affected samples are the ones left without a position."""

MAX_SHADED_SPANS = 40

# The model curves are the final fits on every battery trip (sample_predictions); the trip's
# energies in the models table are held out where it says so, so the two can differ for a
# vehicle whose parameters were identified from its trips: the legend says which is which.
POWER_TRACES = (
    ("battery_power_kw", "measured", "#222222", True),
    ("baseline_power_kw", "baseline model (fit on every trip)", "#1f77b4", True),
    ("physics_residual_power_kw", "physics + residual model (fit on every trip)", "#9467bd", "legendonly"),
    ("diagnosed_power_kw", "diagnosed (baseline + findings)", "#d62728", True),
)


def minmax_indices(y: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of ``y`` that keep every bucket's minimum and maximum (and the first and last sample).

    ``y`` is cut into ``max_points // 2`` consecutive buckets; from each the
    smallest and the largest value are kept, so a line through the kept
    points reaches every peak and trough of the full series (a plain stride
    would skip short spikes, e.g. a regeneration peak). Buckets of NaN keep
    a NaN, so gaps stay gaps. At or below ``max_points`` nothing is dropped.

    Example: ``minmax_indices(np.array([0, 5, 1, 2, -3, 0.0]), 4)`` makes one
    bucket and keeps indices ``[0, 1, 4, 5]``: its maximum 5 (index 1), its
    minimum -3 (index 4), and the first and last sample.
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    if n <= max_points:
        return np.arange(n)
    n_buckets = max(1, (max_points - 2) // 2)
    size = math.ceil(n / n_buckets)
    padded = np.full(n_buckets * size, np.nan)
    padded[:n] = y
    blocks = padded.reshape(n_buckets, size)
    nan = np.isnan(blocks)
    start = np.arange(n_buckets) * size
    lo = np.where(nan, np.inf, blocks).argmin(axis=1) + start
    hi = np.where(nan, -np.inf, blocks).argmax(axis=1) + start
    idx = np.unique(np.concatenate([[0, n - 1], lo, hi]))
    return idx[idx < n]


def _num(frame: pl.DataFrame, column: str) -> np.ndarray:
    return frame[column].cast(pl.Float64).fill_null(np.nan).to_numpy()


def _has(frame: pl.DataFrame, column: str) -> bool:
    return column in frame.columns and frame[column].is_not_null().any()


def _decimation_note(n: int, max_points: int = MAX_POINTS) -> str:
    if n <= max_points:
        return f"all {n:,} samples plotted"
    return f"{n:,} samples, plotted min/max-decimated to at most {max_points:,} points per trace (peaks kept)"


# --- route -------------------------------------------------------------------


def _route_colour(samples: pl.DataFrame, colour_by: str) -> tuple[np.ndarray | None, str, str | None]:
    """(values, colour-bar title, why there are none) for the route's colour."""
    if colour_by == "grade":
        return (_num(samples, "grade_pct"), "grade [%]", None) if _has(samples, "grade_pct") else (None, "", "no grade on this trip")
    if colour_by == "speed":
        return _num(samples, "speed_kmh"), "speed [km/h]", None
    if colour_by in ("residual_baseline", "residual_diagnosed"):
        model = "baseline_power_kw" if colour_by == "residual_baseline" else "diagnosed_power_kw"
        if not _has(samples, "battery_power_kw"):
            return None, "", "no measured battery power on this trip, so no residual"
        if not _has(samples, model):
            need = "`evpipe fit`" if colour_by == "residual_baseline" else "`evpipe diagnose`"
            return None, "", f"no modelled power for this trip yet (run {need})"
        label = "measured - baseline [kW]" if colour_by == "residual_baseline" else "measured - diagnosed [kW]"
        return _num(samples, "battery_power_kw") - _num(samples, model), label, None
    raise ValueError(f"unknown colour {colour_by!r}; one of {', '.join(COLOUR_OPTIONS)}")


def route_map(samples: pl.DataFrame, trip_key: str, colour_by: str = "grade", height: int = 460) -> go.Figure:
    """The trip's route as longitude/latitude [deg], coloured by ``colour_by`` (a key of COLOUR_OPTIONS).

    Needs ``latitude_deg``, ``longitude_deg``, ``elapsed_min``, ``speed_kmh``,
    ``grade_pct``, ``battery_power_kw``, ``baseline_power_kw``, ``diagnosed_power_kw``.
    """
    if samples.height == 0:
        return empty_figure(f"{trip_key}: no samples stored for this trip", height)
    lat, lon = _num(samples, "latitude_deg"), _num(samples, "longitude_deg")
    located = np.isfinite(lat) & np.isfinite(lon)
    if not located.any():
        return empty_figure(f"{trip_key} has no GPS positions: no route to draw", height)
    values, colour_title, missing = _route_colour(samples, colour_by)
    # Route points are 2-D, so min/max decimation does not apply: every k-th sample.
    stride = max(1, math.ceil(samples.height / MAX_POINTS))
    idx = np.arange(0, samples.height, stride)
    t = _num(samples, "elapsed_min")[idx]
    custom = np.column_stack([t, np.full(idx.size, np.nan) if values is None else values[idx]])
    marker = {"size": 5, "color": "#888888"}
    value_hover = ""
    if values is not None:
        finite = values[np.isfinite(values)]
        if colour_by == "speed":
            marker.update(color=values[idx], colorscale="Viridis", cmin=0.0, cmax=max(float(finite.max()), 1.0) if finite.size else 1.0)
        else:  # signed quantities: diverging scale centred on zero, the 2 % extremes clipped
            span = max(float(np.percentile(np.abs(finite), 98)) if finite.size else 1.0, 1e-3)
            marker.update(color=values[idx], colorscale="RdBu_r", cmid=0.0, cmin=-span, cmax=span)
        marker["colorbar"] = {"title": {"text": colour_title}}
        value_hover = f"<br>{colour_title}: %{{customdata[1]:.2f}}"
    data = [
        {
            "type": "scattergl", "x": lon[idx], "y": lat[idx], "mode": "markers", "marker": marker, "name": "route", "customdata": custom, "showlegend": False,
            "hovertemplate": f"{trip_key}<br>t = %{{customdata[0]:.1f}} min<br>lon %{{x:.5f}} deg, lat %{{y:.5f}} deg{value_hover}<extra></extra>",
        }
    ]
    first, last = np.flatnonzero(located)[[0, -1]]
    for i, label, symbol in ((first, "start", "circle"), (last, "end", "square")):
        data.append({
            "type": "scatter", "x": [lon[i]], "y": [lat[i]], "mode": "markers+text", "text": [label], "textposition": "top center", "name": label, "showlegend": False,
            "marker": {"size": 11, "symbol": symbol, "color": "white", "line": {"color": "black", "width": 2}},
            "hovertemplate": f"{trip_key}: {label}<br>lon %{{x:.5f}} deg, lat %{{y:.5f}} deg<extra></extra>",
        })
    lat0 = float(np.nanmean(lat[located]))
    subtitle = missing + " (route in grey)" if missing else f"coloured by {colour_title}"
    if stride > 1:
        subtitle += f"; every {stride}th of {samples.height:,} samples drawn"
    layout = {
        "template": TEMPLATE, "height": height, "margin": {"t": 70, "l": 60, "r": 20, "b": 50},
        "title": {"text": f"{trip_key}: route (no map tiles needed)", "subtitle": {"text": subtitle}},
        "xaxis": {"title": {"text": "longitude [deg]"}},
        # equal ground distance per pixel on both axes near the route's mean latitude
        "yaxis": {"title": {"text": "latitude [deg]"}, "scaleanchor": "x", "scaleratio": 1.0 / max(math.cos(math.radians(lat0)), 0.05)},
    }
    return go.Figure(data=data, layout=layout)


# --- time series -------------------------------------------------------------


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True in ``mask``."""
    if not mask.any():
        return []
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def event_positions(samples: pl.DataFrame, rule: str, n_samples: int) -> tuple[np.ndarray | None, str]:
    """Where a cleaning event sits in the trip: (sample positions or None, how they are known).

    Positions come from the rule's per-sample flag column, from the samples
    left without a position (GPS dropout rules) or from the segment starts
    (timestamp gaps); a rule that touched every sample covers the whole trip;
    for the rest (dropped rows, trip-level checks) the database does not
    record where, and None is returned.
    """
    n = samples.height
    if rule in RULE_FLAGS and RULE_FLAGS[rule] in samples.columns:
        return np.flatnonzero(samples[RULE_FLAGS[rule]].fill_null(False).to_numpy()), f"samples with {RULE_FLAGS[rule]}"
    if rule in NO_POSITION_RULES:
        return np.flatnonzero(~np.isfinite(_num(samples, "latitude_deg"))), "samples without a position"
    if rule == "timestamp_gap":
        seg = samples["segment_id"].to_numpy()
        return np.flatnonzero(np.r_[False, seg[1:] != seg[:-1]]), "first sample after each gap"
    if n and n_samples >= n:
        return np.arange(n), "every sample"
    return None, "position in the trip not recorded"


def _event_traces(samples: pl.DataFrame, events: pl.DataFrame, trip_key: str) -> tuple[list[dict], list[dict]]:
    """One trace per cleaning event (y = its rule) and shaded spans over the samples it touched."""
    t = _num(samples, "elapsed_min")
    shaded = np.zeros(samples.height, bool)
    traces = []
    for e in events.iter_rows(named=True):
        pos, how = event_positions(samples, e["rule"], int(e["n_samples"] or 0))
        hover = f"{trip_key}<br><b>{e['rule']}</b> ({e['action']}, {e['n_samples']} samples)<br>{e['detail'] or ''}<br>{how}"
        whole_trip = pos is not None and pos.size == samples.height
        if pos is None or pos.size == 0:
            x, symbol = [t[0] if t.size else 0.0], "diamond-open"
            hover += " - marked at the trip start"
        elif whole_trip:  # a line over the trip, not one tick per sample
            x, symbol = [t[0], t[-1]], "line-ns-open"
        else:
            if pos.size > MAX_POINTS:
                pos = pos[:: math.ceil(pos.size / MAX_POINTS)]
            x, symbol = t[pos], "line-ns-open"
            shaded[pos] = True
        traces.append({
            "type": "scatter", "x": x, "y": [e["rule"]] * len(x), "mode": "lines+markers" if whole_trip else "markers",
            "marker": {"symbol": symbol, "size": 12, "line": {"width": 2}}, "name": e["rule"], "legendgroup": EVENT_TRACE_GROUP, "showlegend": False,
            "hovertemplate": hover + "<br>t = %{x:.2f} min<extra></extra>",
        })
    runs = _runs(shaded)
    shapes = []
    if len(runs) <= MAX_SHADED_SPANS:
        half = 0.5 * float(np.nanmedian(np.diff(t))) if t.size > 1 else 0.0
        # one rectangle over every panel (yref paper, the x axes are shared)
        shapes = [
            {"type": "rect", "xref": "x", "yref": "paper", "x0": t[a] - half, "x1": t[b] + half, "y0": 0, "y1": 1, "fillcolor": "orange", "opacity": 0.15, "line": {"width": 0}, "layer": "below"}
            for a, b in runs
        ]
    return traces, shapes


def _line(samples, column, name, colour, trip_key, unit, visible=True, width=1.4) -> dict:
    y = _num(samples, column)
    idx = minmax_indices(y)
    return {
        "type": "scattergl", "x": _num(samples, "elapsed_min")[idx], "y": y[idx], "mode": "lines", "name": name, "line": {"color": colour, "width": width}, "visible": visible,
        "hovertemplate": f"{trip_key}<br>{name}: %{{y:.2f}} {unit}<br>t = %{{x:.2f}} min<extra></extra>",
    }


def _note(row: int, text: str) -> dict:
    axis = "" if row == 1 else str(row)
    return {"text": text, "xref": f"x{axis} domain", "yref": f"y{axis} domain", "x": 0.5, "y": 0.5, "showarrow": False, "font": {"size": 13, "color": "#a33"}, "bgcolor": "rgba(255,255,255,0.8)"}


ROW_TITLES = ("speed [km/h]", "grade [%]", "battery power [kW] (+ = out of the pack)", "state of charge [%]", "pedals [%]", "cleaning events")
ROW_UNITS = ("km/h", "%", "kW", "%", "%", "rule")


@cache
def _subplot_skeleton() -> tuple[dict, tuple[tuple[str, str], ...]]:
    """The layout of the six shared-x panels (``make_subplots``) and each row's (xaxis, yaxis) reference."""
    fig = make_subplots(rows=len(ROW_TITLES), cols=1, shared_xaxes=True, vertical_spacing=0.035, row_heights=[0.2, 0.14, 0.24, 0.12, 0.14, 0.16], subplot_titles=ROW_TITLES)
    layout = fig.layout.to_plotly_json()
    layout.pop("template", None)
    refs = []
    for row in range(1, len(ROW_TITLES) + 1):
        sp = fig.get_subplot(row, 1)
        refs.append((sp.xaxis.plotly_name.replace("axis", ""), sp.yaxis.plotly_name.replace("axis", "")))
    return layout, tuple(refs)


def time_series(samples: pl.DataFrame, events: pl.DataFrame, trip_key: str, has_battery_data: bool, height: int = 980) -> go.Figure:
    """Speed, grade, battery power (measured, baseline, diagnosed), SOC, pedals and cleaning events on one time axis.

    Needs the columns of ``sql/dashboard/explorer_samples.sql``; ``events`` those
    of ``explorer_events.sql``. Time is minutes since the trip start (gaps included).
    """
    if samples.height == 0:
        return empty_figure(f"{trip_key}: no samples stored for this trip", height=320)
    traces: list[tuple[int, dict]] = []  # (row, trace)
    notes: list[dict] = []
    traces += [(1, _line(samples, "speed_raw_kmh", "logged speed", "#bbbbbb", trip_key, "km/h", width=1.0))]
    traces += [(1, _line(samples, "speed_kmh", "speed (filtered)", "#1f77b4", trip_key, "km/h"))]
    if _has(samples, "grade_pct"):
        traces += [(2, _line(samples, "grade_pct", "grade", "#8c564b", trip_key, "%"))]
    else:
        notes.append(_note(2, "no grade on this trip (no altitude)"))
    traces += [(3, _line(samples, c, name, colour, trip_key, "kW", visible=vis)) for c, name, colour, vis in POWER_TRACES if _has(samples, c)]
    power_notes = []
    if not has_battery_data or not _has(samples, "battery_power_kw"):
        power_notes.append("no battery data logged on this trip: no measured power" + ("; modelled power shown" if _has(samples, "baseline_power_kw") else ""))
    if not _has(samples, "baseline_power_kw"):
        power_notes.append("no modelled power yet (run `evpipe fit`)")
    elif not _has(samples, "diagnosed_power_kw"):
        power_notes.append("no diagnosed power yet (run `evpipe diagnose`)")
    if power_notes:
        notes.append(_note(3, "<br>".join(power_notes)))
    if _has(samples, "soc_pct"):
        traces += [(4, _line(samples, "soc_pct", "SOC", "#2ca02c", trip_key, "%"))]
    else:
        notes.append(_note(4, "no state of charge logged on this trip"))
    pedals = [(5, _line(samples, c, name, colour, trip_key, "%")) for c, name, colour in (("throttle_pct", "accelerator pedal", "#17becf"), ("brake_pct", "brake pedal", "#ff7f0e")) if _has(samples, c)]
    traces += pedals
    if not pedals:
        notes.append(_note(5, "no pedal positions logged on this trip"))
    shapes: list[dict] = []
    if events.height:
        event_traces, shapes = _event_traces(samples, events, trip_key)
        traces += [(6, tr) for tr in event_traces]
    else:
        notes.append(_note(6, "no cleaning rule touched this trip"))

    skeleton, refs = _subplot_skeleton()
    layout = copy.deepcopy(skeleton)
    for row, unit in enumerate(ROW_UNITS, start=1):
        layout[f"yaxis{'' if row == 1 else row}"]["title"] = {"text": unit}
    layout[f"yaxis{len(ROW_UNITS)}"]["type"] = "category"
    layout[f"xaxis{len(ROW_UNITS)}"]["title"] = {"text": "time since trip start [min]"}
    layout["annotations"] = [*layout.get("annotations", []), *notes]  # the subplot titles are annotations too
    layout.update(
        shapes=shapes, template=TEMPLATE, height=height, margin={"t": 80, "l": 70, "r": 200, "b": 50}, hovermode="closest",
        title={"text": f"{trip_key}: time series", "subtitle": {"text": _decimation_note(samples.height) + "; shaded: samples a cleaning rule repaired, nulled or flagged"}},
    )
    # one legend beside each panel with several lines (speed, power, pedals), at the panel's top
    legend_of_row = {1: "legend", 3: "legend2", 5: "legend3"}
    for row, name in legend_of_row.items():
        top = layout[f"yaxis{'' if row == 1 else row}"]["domain"][1]
        layout[name] = {"x": 1.01, "xanchor": "left", "y": top, "yanchor": "top", "font": {"size": 11}}
    # Plotly draws no subplot for a row without a trace, and its note (placed in the row's axis
    # domain) fell onto the speed panel: an empty trace keeps every panel drawn
    filled = {row for row, _ in traces}
    traces += [(row, {"type": "scatter", "x": [], "y": [], "mode": "lines", "hoverinfo": "skip", "showlegend": False}) for row in range(1, len(ROW_TITLES) + 1) if row not in filled]
    data = []
    for row, tr in traces:
        tr = {**tr, "xaxis": refs[row - 1][0], "yaxis": refs[row - 1][1]}
        if row in legend_of_row and tr.get("showlegend", True):
            tr["legend"] = legend_of_row[row]
        else:
            tr["showlegend"] = False  # a single line: the panel title names it
        data.append(tr)
    return go.Figure(data=data, layout=layout)

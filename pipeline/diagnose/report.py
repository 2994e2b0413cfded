"""The diagnosis report: JSON exactly as ``../shared/spec/diagnosis_report.md``, Markdown, DuckDB tables."""

from __future__ import annotations

import datetime as dt
import json
import os
import shutil
from pathlib import Path

import polars as pl

from pipeline.diagnose.terms import TERM_BY_EFFECT
from pipeline.schema import DIAGNOSED_COLUMNS
from pipeline.store import db as store
from pipeline.store.paths import claim_folders, diagnosed_dir


def report_dict(d) -> dict:
    """The JSON report (diagnosis_report.md), findings ordered by rank."""
    return {
        "dataset": d.dataset,
        "n_trips": d.n_trips,
        "baseline": d.baseline,
        "findings": [
            {
                "effect": f.effect,
                "rank": f.rank,
                "explanation": f.explanation,
                "location": {"share_of_residual_energy_pct": f.share_pct, "where": f.where, "trips": f.trips},
                "parameters": f.parameters,
                "heldout_before": f.before,
                "heldout_after": f.after,
                "evidence": {"null_improvement_pct": f.null_gain_pct, "p_value": f.p_value, "improvement_pct": f.gain_pct, "indistinguishable_from": f.alternatives, "intervals_95pct": f.intervals, "improvement_by_vehicle": getattr(f, "by_vehicle", {})},
            }
            for f in d.findings
        ],
        "final": d.final,
    }


def _num(v) -> str:
    return "null (no data)" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))


def _parameter_text(params: dict, intervals: dict) -> str:
    """Parameters as a person reads them: value (interval), per-trip and per-vehicle values listed."""
    parts = []
    for name, v in params.items():
        if isinstance(v, dict):
            items = list(v.items())
            per = intervals.get(name) if isinstance(intervals.get(name), dict) else {}
            shown = ", ".join(f"{k} {_num(x)}" + (f" ({_num(per[k][0])} to {_num(per[k][1])})" if k in per else "") for k, x in items[:12])
            parts.append(f"`{name}`: {shown}" + (f", ... ({len(items)} in all; the JSON report has every one)" if len(items) > 12 else ""))
        else:
            ci = intervals.get(name)
            parts.append(f"`{name}` = {_num(v)}" + (f" ({_num(ci[0])} to {_num(ci[1])})" if ci else ""))
    return "; ".join(parts)


def _absorbed_by_identification(identified: set[str]) -> str:
    """What parameters identified from the data can hide: effects of the same shape as their terms.

    Identified on the very trips being diagnosed, a road-load parameter takes in whatever of a
    left-out effect looks like its own term (an outside trial with the vehicle table blank: a
    rolling resistance rising 0.6 % per km/h went into Cr and CdA, and nothing was found).
    """
    hidden = []
    if {"rolling_coefficient", "drag_area_m2"} & identified:
        hidden.append("a rolling resistance that rises with speed (`rolling_speed`, between Cr and CdA) and the mean level of a temperature-dependent road load (`rolling_temperature`, `air_density`)")
    if "auxiliary_power_w" in identified:
        hidden.append("the mean level of a heater (`auxiliary_load`: only its dependence on temperature is left to find)")
    if {"drivetrain_efficiency", "regen_efficiency"} & identified:
        hidden.append("part of a powertrain loss proportional to the power (`powertrain_loss`)")
    if not hidden:
        return ""
    return (
        "Identified from these trips, those parameters take in what of a left-out effect has their own shape, so such an effect "
        "is found weaker, or not at all: " + "; ".join(hidden) + ". A vehicle table with the makers' values lets the diagnosis see them."
    )


def _by_vehicle_line(by_vehicle: dict) -> list[str]:
    """The evidence vehicle by vehicle, largest share first (at most 8 vehicles named)."""
    if not by_vehicle:
        return []
    items = sorted(by_vehicle.items(), key=lambda kv: -(kv[1]["share_of_improvement_pct"] or 0.0))
    shown = ", ".join(
        f"{vid} {f['improvement_pct']:.1f} %" + (f" ({round(f['share_of_improvement_pct']) or 0:.0f} % of the gain)" if f["share_of_improvement_pct"] is not None else "") for vid, f in items[:8]
    )
    more = f", ... ({len(items)} vehicles; the JSON report has every one)" if len(items) > 8 else ""
    return [f"- by vehicle, held-out gain on its own trips (of its own squared error): {shown}{more}"]


def markdown_summary(d) -> str:
    lines = [f"# Diagnosis of {d.dataset}", ""]
    b, f = d.baseline, d.final
    lines.append(f"{d.n_trips} trips. Baseline on held-out trips: trip-energy MAPE {b['trip_energy_mape_pct']:.2f} %, power RMSE {b['power_rmse_w']:.0f} W (of 10 s means, as every power RMSE here; `model_summary`'s is per sample).")
    lines.append("")
    if getattr(d, "parameter_sources", None):
        lines.append(
            "Vehicle parameters not from the vehicle table (set by `evpipe fit`: identified from the data, or a default where the data could not "
            "separate them; of these the diagnosis re-fits the constant aux power, Cr, CdA and both efficiencies beside every candidate, not the mass"
            + ("" if getattr(d, "refit_identified", True) else "; here the findings below improve on the stored baseline only with these values as `fit` left them, so they stand without that re-fit")
            + "): "
            + "; ".join(f"{vid}: {', '.join(items)}" for vid, items in d.parameter_sources.items())
            + "."
        )
        identified = {item.split(" ")[0] for items in d.parameter_sources.values() for item in items if "(identified" in item}
        if absorbed := _absorbed_by_identification(identified):
            lines.append("")
            lines.append(absorbed)
        lines.append("")
    untestable = getattr(d, "untestable", [])
    if not d.findings and not d.near_misses and untestable:
        lines.append(
            "**Nothing is found among the effects these data can test**: no catalogue effect improves the fit on held-out trips by more than its null does. "
            "That says nothing of the effects whose signal is not logged (below): the baseline may still be missing them."
        )
    elif not d.findings and not d.near_misses:
        lines.append("**Nothing is missing**: no catalogue effect improves the fit on held-out trips by more than its null does, so the baseline explains the data.")
    elif not d.findings:
        lines.append(
            "**No finding is established**: some effects improve the held-out fit by more than their nulls do, but none passes every "
            "acceptance rule (consistent across trips, and at marginal evidence no worse trip energies); more trips may decide. Closest candidates, with the reason each was not accepted:"
        )
    def near_miss_lines():
        return [
            f"- `{m['effect']}` (not accepted): held-out gain {m['improvement_pct']:.1f} %"
            + (f" against {m['null_improvement_pct']:.1f} % for its null; " if m["null_improvement_pct"] is not None else "; ")
            + f"{m['why_not']}"
            + (f"; parameters if it were: {_parameter_text(m['parameters_if_accepted'], {})}" if m["parameters_if_accepted"] else "")
            for m in d.near_misses
        ]

    if not d.findings and d.near_misses:
        lines += [*near_miss_lines(), ""]
    for x in d.findings:
        lines += [
            f"## {x.rank}. `{x.effect}`",
            "",
            f"{x.explanation[0].upper() + x.explanation[1:]}.",
            "",
            f"- where: {x.where}; "
            + (f"most on {', '.join(x.trips[:5]) or 'all trips'}" if x.effect == "unexplained" else f"the samples where it acts hold {x.share_pct:.0f} % of the residual energy, most on {', '.join(x.trips[:5]) or 'all trips'}"),
            f"- parameters{' (95 % interval)' if x.intervals else ' (no interval: see the explanation)' if x.effect == 'wind' else ''}: {_parameter_text(x.parameters, x.intervals)}",
            f"- held-out trips: MAPE {x.before['trip_energy_mape_pct']:.2f} % -> {x.after['trip_energy_mape_pct']:.2f} %, power RMSE {x.before['power_rmse_w']:.0f} -> {x.after['power_rmse_w']:.0f} W",
            f"- evidence: held-out gain {x.gain_pct:.1f} % (of the squared 10 s power error) against {x.null_gain_pct:.1f} % for its null, p = {x.p_value:.3g}",
            *_by_vehicle_line(getattr(x, "by_vehicle", {})),
            "",
        ]
    if d.findings:
        lines.append(f"With every finding: MAPE {f['trip_energy_mape_pct']:.2f} %, power RMSE {f['power_rmse_w']:.0f} W (held out).")
        per_trip = [TERM_BY_EFFECT[x.effect] for x in d.findings if x.effect in TERM_BY_EFFECT and TERM_BY_EFFECT[x.effect].per_trip]
        if per_trip:
            means = " and ".join(f"{t.effect} the mean of {'its vehicle' if t.unseen_trip_mean == 'vehicle' else 'the fleet'}'s trips" for t in per_trip)
            lines.append(
                f"({' and '.join(t.effect for t in per_trip)} differ by trip: for the held-out figures and `trip_predictions`, each trip's value is "
                "estimated on alternate minutes of the trip and predicts the other minutes, so a trip's own estimate never predicts the samples "
                f"it was fitted on; a trip without battery data gets for {means}. So these held-out figures say how well the model describes "
                "trips whose power was measured, not how it predicts a trip that was not: no model knows an unseen trip's own "
                f"{' or '.join(t.effect.replace('_mass', '') for t in per_trip)}, and on such trips it can do little better than the baseline.)"
            )
        if d.near_misses:
            lines += [
                "", "## Not accepted: the closest other candidates", "",
                "(Each gain is measured beside the findings above: an effect a finding cannot be told apart from has little left to add beside it, whatever it explains alone.)",
                "", *near_miss_lines(),
            ]
    if untestable:
        lines += ["", "## Not testable with these data", "", *(f"- {u}." for u in untestable)]
    top = d.locations.filter(pl.col("dimension") == "phase").sort("share_before_pct", descending=True)
    if top.height:
        lines += [
            "",
            "Where the residual energy sat before the findings (driving phase; shares of |measured - baseline| summed sample by sample, "
            "so that over- and under-prediction do not cancel; net kWh in parentheses): "
            + ", ".join(f"{r['bin']} {r['share_before_pct']:.0f} % ({r['residual_kwh_before']:+.2f} kWh)" for r in top.to_dicts()),
        ]
    return "\n".join(lines) + "\n"


class DiagnosisStale(RuntimeError):
    """The database changed while the diagnosis ran (trips ingested, or a new fit): nothing was stored."""


def store_report(db_path: Path, d, report: dict, summary: str, lock_timeout_s: float = 0.0) -> None:
    """Replace the diagnosis tables with ``d``; its per-sample power goes to Parquet beside the database.

    The Parquet files (``<db>.predictions/diagnosed/run_<stamp>/``, view
    ``sample_diagnosed``) are written, each under a temporary name and then
    renamed, before the database that names their run is published; the runs
    before the one it replaces are removed after it (that one stays for the
    readers still on the state naming it). A reader therefore sees either the
    old diagnosis or the new one, never a mix, and never loses its files.
    """
    db_path = Path(db_path).resolve()  # the file a symlink names: publish replaces it, not the link
    claim_folders(db_path)
    diagnosed_at = dt.datetime.now(dt.UTC)
    rows = [
        {
            "rank": f.rank, "effect": f.effect, "explanation": f.explanation, "parameters_json": json.dumps(f.parameters),
            "share_of_residual_energy_pct": f.share_pct, "location_where": f.where, "location_trips_json": json.dumps(f.trips),
            "heldout_before_mape_pct": f.before["trip_energy_mape_pct"], "heldout_before_power_rmse_w": f.before["power_rmse_w"],
            "heldout_after_mape_pct": f.after["trip_energy_mape_pct"], "heldout_after_power_rmse_w": f.after["power_rmse_w"],
            "improvement_pct": f.gain_pct, "null_improvement_pct": f.null_gain_pct, "p_value": f.p_value, "alternatives_json": json.dumps(f.alternatives),
            "intervals_95pct_json": json.dumps(f.intervals), "improvement_by_vehicle_json": json.dumps(getattr(f, "by_vehicle", {})),
        }
        for f in d.findings
    ]
    run_folder = diagnosed_dir(db_path) / _run_folder_name(diagnosed_at)
    with store.writer_lock(db_path, lock_timeout_s), store.publish(db_path) as con:
        # The diagnosis reads without the lock (an ingest every 15 minutes must not wait for it):
        # what it read must still be what the database holds, or its rows would come back over
        # a trip replaced meanwhile (a trial's race: a 'diagnosed' row of the old content)
        from pipeline.models.fit import stale_fit_reason

        fit_id = con.execute("select max(fit_id) from fit_runs where finished_at is not null").fetchone()[0]
        changed = stale_fit_reason(con)
        if d.fit_id is not None and (fit_id != d.fit_id or changed):
            raise DiagnosisStale(f"{db_path} changed while diagnosing ({changed or f'fit {fit_id} replaced fit {d.fit_id}'}); nothing stored")
        if d.sample_power is not None:
            _write_sample_power(run_folder, d.sample_power, fit_id, diagnosed_at)
        previous = con.execute("select max(diagnosed_at) from diagnosis_runs").fetchone()[0]
        con.execute("delete from diagnosis_findings")
        con.execute("delete from diagnosis_locations")
        con.execute("delete from trip_predictions where model = 'diagnosed'")
        for name, frame in (("diagnosis_findings", pl.DataFrame(rows, infer_schema_length=None)), ("diagnosis_locations", d.locations)):
            if frame.height:
                con.register("_f", frame.to_arrow())
                cols = ", ".join(frame.columns)
                con.execute(f"insert into {name} ({cols}) select {cols} from _f")
                con.unregister("_f")
        diag = pl.DataFrame([r for r in d.trip_rows if r["model"] == "diagnosed"], infer_schema_length=None)
        con.register("_p", diag.to_arrow())
        con.execute(
            "insert into trip_predictions (vehicle_id, trip_id, model, fit_id, energy_kwh_measured, energy_kwh_predicted, heldout) "
            "select vehicle_id, trip_id, model, ?, energy_kwh_measured, energy_kwh_predicted, heldout from _p",
            [fit_id],
        )
        con.unregister("_p")
        con.execute(
            "insert into diagnosis_runs (diagnosed_at, dataset, n_trips, n_findings, report_json, summary_md, fit_id) values (?, ?, ?, ?, ?, ?, ?)",
            [diagnosed_at, d.dataset, d.n_trips, len(d.findings), json.dumps(report), summary, fit_id],
        )
    keep = {run_folder.name, _run_folder_name(previous) if previous is not None else None}
    for old in diagnosed_dir(db_path).glob("run_*"):
        if old.name not in keep:
            shutil.rmtree(old, ignore_errors=True)


def _run_folder_name(diagnosed_at: dt.datetime) -> str:
    """``run_<UTC stamp>``: the folder of the diagnosis stored at ``diagnosed_at`` (DuckDB returns it in its session's zone)."""
    return f"run_{diagnosed_at.astimezone(dt.UTC):%Y%m%dT%H%M%S%fZ}"


def _write_sample_power(folder: Path, frame: pl.DataFrame, fit_id: int | None, diagnosed_at: dt.datetime) -> None:
    """One Parquet file per vehicle, each written to a temporary name and renamed (as ``evpipe fit`` does)."""
    from pipeline.store.sample_files import _safe

    folder.mkdir(parents=True, exist_ok=True)
    out = frame.with_columns(fit_id=pl.lit(fit_id, dtype=pl.Int64), diagnosed_at=pl.lit(diagnosed_at, dtype=pl.Datetime("us", "UTC")))
    out = out.select([pl.col(c).cast(t) for c, t in DIAGNOSED_COLUMNS.items()])
    for (vehicle_id,), part in out.partition_by("vehicle_id", as_dict=True).items():
        path = folder / f"{_safe(str(vehicle_id))}.parquet"
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        part.write_parquet(tmp, compression="zstd", statistics=True)
        os.replace(tmp, path)

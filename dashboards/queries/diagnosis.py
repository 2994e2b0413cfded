"""Queries of the diagnosis page: the latest run, its findings, where the residual sits, per-trip residuals.

A page state needs four small queries; they run on one read-only connection
(``run_queries``) so the page pays for one attach, not four.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from dashboards.queries.common import database_ready, sql
from pipeline.store.query import run_queries

__all__ = ["MAX_BINS", "DiagnosisData", "database_ready", "load", "load_locations", "options"]

MAX_BINS = 40  # bins drawn per dimension; the rest are summed into one 'other' bar (trip: one bin per trip)


@dataclass(frozen=True)
class DiagnosisData:
    run: dict | None  # latest diagnosis_runs row with report_json parsed into "report"; None: never ran
    findings: pl.DataFrame  # diagnosis_findings, by rank
    trips: pl.DataFrame | None = None  # diagnosis_trip_residuals
    locations: pl.DataFrame | None = None  # diagnosis_locations of one dimension (top MAX_BINS + other)


def _run_row(frame: pl.DataFrame) -> dict | None:
    if frame.height == 0:
        return None
    row = frame.to_dicts()[0]
    try:
        row["report"] = json.loads(row.get("report_json") or "{}")
    except json.JSONDecodeError:
        row["report"] = {}
    return row


def load(db_path: Path) -> DiagnosisData:
    """The run, its findings and the per-trip residuals, from one connection."""
    run, findings, trips = run_queries(
        db_path,
        [(sql("diagnosis_run"), None), (sql("diagnosis_findings"), None), (sql("diagnosis_trip_residuals"), None)],
        max_rows=10_000_000,
    )
    return DiagnosisData(_run_row(run), findings, trips=trips)


def load_locations(db_path: Path, dimension: str | None) -> DiagnosisData:
    """The run, its findings and where the residual sits along ``dimension``, from one connection."""
    run, findings, locations = run_queries(
        db_path,
        [(sql("diagnosis_run"), None), (sql("diagnosis_findings"), None), (sql("diagnosis_locations"), [dimension or "", MAX_BINS])],
    )
    return DiagnosisData(_run_row(run), findings, locations=locations)


def options(db_path: Path) -> tuple[pl.DataFrame, pl.DataFrame]:
    """``(findings, dimensions)`` for the page's selectors."""
    findings, dims = run_queries(db_path, [(sql("diagnosis_findings"), None), (sql("diagnosis_dimensions"), None)])
    return findings, dims

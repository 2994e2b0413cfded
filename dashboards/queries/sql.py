"""Queries of the SQL page: the presets of ``sql/examples`` and the user's own read-only query.

The user's SQL is untrusted: it goes through ``pipeline.store.query.run_query``
with ``lock_down`` (read-only attach, no file or URL outside the database, no
setting changes), a row limit, a time limit and a memory limit. One more row
than the limit is fetched so the page can say the result was cut.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import polars as pl

from dashboards.queries.common import database_ready
from pipeline import sql_dir
from pipeline.store.query import run_query, scrub_frame

__all__ = ["MEMORY_LIMIT", "ROW_LIMIT", "TIME_LIMIT_S", "Preset", "database_ready", "preset_text", "presets", "run_user_query"]

ROW_LIMIT = 5_000  # rows shown in the table and in the CSV download
TIME_LIMIT_S = 10.0  # a query still running after this is interrupted
MEMORY_LIMIT = "1GB"  # DuckDB's memory for one query of the page (the machine has 2 cores shared)


@dataclass(frozen=True)
class Preset:
    name: str  # file stem, e.g. 01_consumption_by_vehicle
    title: str  # the file's first comment line
    text: str


@cache
def presets() -> tuple[Preset, ...]:
    """The example queries of ``sql/examples/*.sql``, in file order."""
    out = []
    for f in sorted((sql_dir() / "examples").glob("*.sql")):
        text = f.read_text()
        first = text.lstrip().splitlines()[0] if text.strip() else ""
        title = first.lstrip("-").strip() if first.startswith("--") else f.stem
        out.append(Preset(f.stem, title, text))
    return tuple(out)


def preset_text(name: str | None) -> str | None:
    """The SQL of preset ``name``, or None for an unknown name."""
    return next((p.text for p in presets() if p.name == name), None)


def run_user_query(db_path: Path, text: str, row_limit: int = ROW_LIMIT) -> tuple[pl.DataFrame, bool]:
    """``(rows, truncated)``: at most ``row_limit`` rows of the user's query, server paths scrubbed.

    Raises ``QueryRefused``, ``QueryFailed`` or ``QueryTimeout`` (one clean line each).
    """
    frame = run_query(db_path, text, max_rows=row_limit + 1, timeout_s=TIME_LIMIT_S, lock_down=True, memory_limit=MEMORY_LIMIT)
    truncated = frame.height > row_limit
    return scrub_frame(frame.head(row_limit), db_path), truncated

"""Where a database keeps its parts: the DuckDB file, its samples folder, its lock."""

from __future__ import annotations

from pathlib import Path

from pipeline import sql_dir


def samples_dir(db_path: Path) -> Path:
    """Parquet samples live beside the database: ``fleet.duckdb`` -> ``fleet.samples/``."""
    db_path = Path(db_path)
    return db_path.with_name(db_path.stem + ".samples")


def predictions_dir(db_path: Path) -> Path:
    """Per-sample model outputs of each fit: ``fleet.duckdb`` -> ``fleet.predictions/fit_<id>/``."""
    db_path = Path(db_path)
    return db_path.with_name(db_path.stem + ".predictions")


def diagnosed_dir(db_path: Path) -> Path:
    """Per-sample diagnosed power of each diagnosis: ``fleet.duckdb`` -> ``fleet.predictions/diagnosed/run_<stamp>/``.

    Inside the predictions folder (readable by locked-down readers) but one level
    deeper, so the ``fit_<id>/*.parquet`` glob of ``sample_predictions`` never sees it.
    """
    return predictions_dir(db_path) / "diagnosed"


def lock_path(db_path: Path) -> Path:
    db_path = Path(db_path)
    return db_path.with_name(db_path.name + ".lock")


def sql_files(subdir: str) -> list[Path]:
    return sorted((sql_dir() / subdir).glob("*.sql"))

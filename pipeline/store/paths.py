"""Where a database keeps its parts: the DuckDB file, its samples folder, its lock."""

from __future__ import annotations

import glob
import os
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


FOLDER_MARKER = ".evpipe-database"
"""In each of a database's folders: the name of the database file it belongs to.

The folders are named by the database's stem, so ``fleet.duckdb``, ``fleet.db``
and ``fleet`` would share ``fleet.samples/``, and each one's ingestion would
delete the other's samples as orphans (a trial lost every sample of
``fleet.duckdb`` so). The marker holds the file's name, not its path, so a
database moved or copied together with its folders still owns them. Hidden,
so neither the ``*/*/*.parquet`` globs nor a Hive reader ever see it.
"""


class FolderTaken(ValueError):
    """The folder a database would use belongs to another database file beside it."""


def claim_folders(db_path: Path, create: bool = False) -> None:
    """Mark the samples and predictions folders of ``db_path`` as its own, or raise ``FolderTaken``.

    A folder already marked for this file name passes; one marked for another
    file that exists and has this stem (so names this very folder) is refused;
    one marked for a file that is gone or has another stem (a database copied or
    renamed with its folders) is adopted, as is an old folder without a marker,
    unless ``db_path`` is a new database beside an existing one of the same stem.
    With ``create`` missing folders are made (and marked) first; else they are skipped.
    """
    db_path = Path(db_path)
    for folder in (samples_dir(db_path), predictions_dir(db_path)):
        if create:
            folder.mkdir(parents=True, exist_ok=True)
        if folder.is_dir():
            _claim_folder(folder, db_path)


def _claim_folder(folder: Path, db_path: Path) -> None:
    marker = folder / FOLDER_MARKER
    try:
        owner = marker.read_text().strip()
    except FileNotFoundError:
        owner = None
    if owner == db_path.name:
        return
    if owner:
        other = folder.parent / owner
        rivals = [other] if Path(owner).stem == db_path.stem and other.exists() else []
    else:
        # an old folder, from before the marker: a new database must not adopt an existing one's
        rivals = [] if db_path.exists() else [p for p in _same_stem_files(db_path) if _is_duckdb_file(p)]
    if rivals:
        raise FolderTaken(
            f"{db_path}: its folder {folder} belongs to the database {rivals[0]} (databases whose names differ only "
            f"in the extension share <name>{folder.suffix}/); pick another name for {db_path.name}, "
            f"e.g. {db_path.stem}_2{db_path.suffix}"
        )
    tmp = marker.with_name(f"{marker.name}.{os.getpid()}.tmp")
    tmp.write_text(db_path.name + "\n")
    os.replace(tmp, marker)


def _same_stem_files(db_path: Path) -> list[Path]:
    """Other files beside ``db_path`` whose folders would be its folders (``fleet``, ``fleet.db``, ...)."""
    return [p for p in db_path.parent.glob(glob.escape(db_path.stem) + "*") if p != db_path and p.stem == db_path.stem and p.is_file()]


def _is_duckdb_file(path: Path) -> bool:
    """DuckDB's main header: 8 bytes of checksum, then the magic ``DUCK``."""
    try:
        with open(path, "rb") as fh:
            return fh.read(12)[8:12] == b"DUCK"
    except OSError:
        return False

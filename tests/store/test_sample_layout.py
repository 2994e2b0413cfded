"""Samples are Hive-partitioned Parquet (vehicle_id, month) that DuckDB queries in place."""

from __future__ import annotations

import duckdb

from pipeline import run
from pipeline.store.paths import samples_dir
from pipeline.store.query import run_query
from tests.store.test_ingest_e2e import write_fleet


def test_samples_are_hive_partitioned_and_pruned_by_vehicle(tmp_path):
    db = tmp_path / "fleet.duckdb"
    run.ingest(write_fleet(tmp_path / "logs", n_files=4), db, progress=False)
    folder = samples_dir(db)
    files = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*.parquet"))
    assert len(files) == 8
    assert all(f.startswith(("vehicle_id=v0/month=", "vehicle_id=v1/month=")) for f in files)

    # any engine that reads Hive layouts sees the same rows as the database's view
    con = duckdb.connect()
    glob = str(folder / "*" / "*" / "*.parquet")
    direct = con.execute(f"select vehicle_id, month, count(*) from read_parquet('{glob}', hive_partitioning = true) group by all order by all").fetchall()
    via_view = run_query(db, "select vehicle_id, month, count(*) from samples group by all order by all").rows()
    assert direct == via_view and sum(n for *_, n in direct) == 2400

    # a vehicle filter opens only that vehicle's files
    plan = con.execute(f"explain analyze select count(*) from read_parquet('{glob}', hive_partitioning = true) where vehicle_id = 'v0'").fetchall()[0][1]
    n_v0 = sum(f.startswith("vehicle_id=v0/") for f in files)
    assert f"Scanning Files: {n_v0}/8" in plan


def test_a_database_moved_without_its_samples_folder_is_refused_by_name(tmp_path):
    """fit and diagnose name the missing folder instead of failing on empty arrays (an IndexError before)."""
    import shutil

    import pytest

    from pipeline.diagnose.run import diagnose
    from pipeline.models.fit import fit

    db = tmp_path / "fleet.duckdb"
    run.ingest(write_fleet(tmp_path / "logs", n_files=2), db, progress=False)
    moved = tmp_path / "elsewhere" / "fleet.duckdb"
    moved.parent.mkdir()
    shutil.copy(db, moved)  # the database file alone
    for step in (fit, diagnose):
        with pytest.raises(FileNotFoundError, match=r"4 of 4 trips have no samples file \(the folder .*elsewhere/fleet\.samples is missing\)"):
            step(moved)
    # one file gone from a complete folder is named by its trip
    shutil.copytree(samples_dir(db), samples_dir(moved))
    gone = next(samples_dir(moved).rglob("*.parquet"))
    gone.unlink()
    with pytest.raises(FileNotFoundError, match=r"1 of 4 trips have no samples file \(e\.g\. v\d/"):
        fit(moved)

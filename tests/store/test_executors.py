"""Every executor (local, a process pool, Dask on a LocalCluster) produces the same database."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import polars as pl
import pytest

from pipeline import run
from pipeline.parallel import ExecutorConfig
from pipeline.store.query import run_query
from tests.store.test_ingest_e2e import make_trip, to_csv_frame, write_fleet

TABLES = {
    "trips": "select * exclude (ingested_at) from trips",
    "cleaning_events": "select * from cleaning_events",
    "ingested_files": "select * from ingested_files",
    "quarantine": "select * exclude (quarantined_at) from quarantine",
    "samples": "select * from samples",
    "runs": "select files_seen, files_ingested, trips_new, trips_replaced, trips_unchanged, rows_in, rows_stored, rows_rejected from ingestion_runs",
}


def contents(db: Path) -> dict[str, pl.DataFrame]:
    out = {}
    for name, sql in TABLES.items():
        frame = run_query(db, sql, max_rows=10_000_000)
        out[name] = frame.sort(frame.columns, nulls_last=True)
    return out


@pytest.fixture(scope="module")
def tricky_fleet(tmp_path_factory) -> Path:
    """Four files, plus the cases where file order matters: a trip exported twice, a trip that changes."""
    root = write_fleet(tmp_path_factory.mktemp("exec") / "logs", n_files=4)
    dup = make_trip(300, vehicle_id="v0", trip_id="t0_0", seed=0)  # the same content as log_0's first trip
    dup.write_parquet(root / "log_5_reexport.parquet")
    changed = make_trip(300, vehicle_id="v1", trip_id="t1_0", seed=99)  # other content, same trip key as log_1's
    to_csv_frame(changed).write_csv(root / "log_6_correction.csv")
    (root / "log_7_broken.csv").write_text("vehicle_id,timestamp\nv0,not-a-time\n")
    return root


@pytest.fixture(scope="module")
def local_db(tricky_fleet, tmp_path_factory) -> Path:
    db = tmp_path_factory.mktemp("local") / "fleet.duckdb"
    s = run.ingest(tricky_fleet, db, progress=False)
    assert (s.trips_new, s.trips_replaced, s.trips_unchanged, s.files_quarantined) == (8, 1, 1, 1)
    return db


@pytest.mark.parametrize("kind", ["processes", "dask"])
def test_executor_gives_the_same_database_as_a_local_run(kind, tricky_fleet, local_db, tmp_path):
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(tricky_fleet, db, progress=False, executor=ExecutorConfig(kind, workers=2))
    assert (s.trips_new, s.trips_replaced, s.trips_unchanged, s.files_quarantined) == (8, 1, 1, 1)
    want, got = contents(local_db), contents(db)
    for name in TABLES:
        assert got[name].equals(want[name]), name
    # the corrected trip's samples are the correction's, not the first export's
    assert run_query(db, "select count(*) from samples where trip_id = 't1_0'").item() == 300
    assert run_query(db, "select source_file from trips where trip_id = 't1_0'").item().endswith("log_6_correction.csv")


def test_dask_executor_on_a_scheduler_address(tricky_fleet, local_db, tmp_path):
    """`--scheduler ADDRESS`: the same run against a separately started Dask scheduler and worker."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        db = tmp_path / "fleet.duckdb"
        out = subprocess.run(
            [sys.executable, "-m", "pipeline.cli", "ingest", str(tricky_fleet), "--db", str(db), "--executor", "dask", "--scheduler", cluster.scheduler_address, "--no-progress"],
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        cluster.close()
    assert out.returncode == 3, out.stderr  # 3: ran to the end with one file quarantined
    want, got = contents(local_db), contents(db)
    for name in TABLES:
        assert got[name].equals(want[name]), name


def test_executor_options_are_checked():
    with pytest.raises(ValueError, match="unknown executor"):
        ExecutorConfig("spark")
    with pytest.raises(ValueError, match="needs --executor dask"):
        ExecutorConfig("processes", scheduler="tcp://127.0.0.1:8786")
    out = subprocess.run([sys.executable, "-m", "pipeline.cli", "ingest", ".", "--executor", "local", "--workers", "0"], capture_output=True, text=True)
    assert out.returncode == 2 and "workers must be at least 1" in out.stderr


def test_auto_executor_pools_only_large_runs():
    from pipeline.parallel import AUTO_MIN_FILES

    auto = ExecutorConfig(workers=2)
    assert auto.kind == "auto"
    assert auto.resolved(AUTO_MIN_FILES - 1).kind == "local"  # a pool would cost more than it saves
    assert auto.resolved(AUTO_MIN_FILES) == ExecutorConfig("processes", workers=2)
    assert ExecutorConfig(workers=1).resolved(10 * AUTO_MIN_FILES).kind == "local"  # one core: nothing to share
    assert ExecutorConfig("local").resolved(10 * AUTO_MIN_FILES).kind == "local"  # an explicit choice stands


def test_an_unreachable_scheduler_is_a_message_not_a_traceback(tmp_path):
    src = write_fleet(tmp_path / "logs", n_files=1)
    r = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "ingest", str(src), "--db", str(tmp_path / "x.duckdb"), "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--no-progress"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == run.EXIT_FAILED
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in r.stderr and "Traceback" not in r.stderr


def _size_and_pid(task, hashes):
    import os

    return task, len(hashes), os.getpid()


def test_the_stored_hashes_survive_the_death_of_the_worker_holding_them():
    """They were scattered: when the one worker holding them died, Dask "can't recover" scattered
    data, and every task of the run failed with a raw FutureCancelledError (a trial's kill -9)."""
    import os
    import signal
    import time

    from pipeline.parallel import _pool

    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        hashes = {("v", f"t{i}"): "h" * 16 for i in range(5000)}
        with _pool(ExecutorConfig("dask", scheduler=cluster.scheduler_address), (hashes,)) as (submit, result):
            first = result(submit(_size_and_pid, 0))
            assert first[:2] == (0, 5000)
            os.kill(first[2], signal.SIGKILL)  # the nanny starts another worker
            time.sleep(2)
            again = result(submit(_size_and_pid, 1))
        assert again[:2] == (1, 5000) and again[2] != first[2]
    finally:
        cluster.close()

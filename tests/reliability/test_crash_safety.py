"""SIGKILL at random points of a large batch, several times over, then a rerun.

Extends ``tests/store/test_ingest_e2e.py::test_killed_run_leaves_a_published_state_and_rerun_completes``
(one kill, trip keys compared) to several kills at seeded random delays
against the same database, and compares the whole final contents (trips
without run ids and timestamps, samples per trip, cleaning events,
quarantine) with an uninterrupted run.
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import duckdb

from pipeline import run
from pipeline.store.query import run_checks
from tests.reliability.helpers import db_contents, large_fleet, q

EVPIPE = str(Path(sys.executable).parent / "evpipe")
KILLS = 3
SEED = 20260301
FILES, TRIPS_PER_FILE = 12, 2


def _assert_published_state_is_whole(db: Path) -> int:
    """The live file opens, every trip has all its samples, files are stored whole; returns trips stored."""
    duckdb.connect(str(db), read_only=True).close()  # opens: not corrupt
    assert all(n == 0 for n in run_checks(db).values()), run_checks(db)
    per_file = q(db, "select source_file, count(*) from trips group by 1")
    assert all(n == TRIPS_PER_FILE for _, n in per_file), per_file  # a batch holds whole files
    half = q(db, "select t.trip_id from trips t left join (select vehicle_id, trip_id, count(*) n from samples group by all) s using (vehicle_id, trip_id) where s.n is distinct from t.n_samples")
    assert half == []  # no trip half-written
    return sum(n for _, n in per_file)


def test_repeated_sigkill_then_rerun_equals_an_uninterrupted_run(tmp_path):
    src = large_fleet(tmp_path / "logs", n_files=FILES, trips_per_file=TRIPS_PER_FILE, n_rows=300)
    reference = tmp_path / "reference.duckdb"
    t0 = time.monotonic()
    run.ingest(src, reference, progress=False)
    ref_duration_s = time.monotonic() - t0

    db = tmp_path / "fleet.duckdb"
    rng = random.Random(SEED)
    seen, killed = [], 0
    for _ in range(KILLS):
        proc = subprocess.Popen(
            [EVPIPE, "ingest", str(src), "--db", str(db), "--batch-files", "1", "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        # Wait for this attempt's first published batch (past the interpreter's start-up), then kill
        # at a random point of the rest of the work.
        before = db.stat().st_mtime_ns if db.exists() else None
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline and (db.stat().st_mtime_ns if db.exists() else None) == before:
            time.sleep(0.01)
        delay_s = rng.uniform(0.0, 0.4 * ref_duration_s)
        try:
            proc.wait(timeout=delay_s)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            killed += 1
        proc.wait()
        if db.exists():
            seen.append(_assert_published_state_is_whole(db))
    assert killed >= 1, "no kill landed during a run: the delays are too long for this machine"
    assert seen == sorted(seen)  # published work is never lost by a later kill

    res = subprocess.run([EVPIPE, "ingest", str(src), "--db", str(db), "--no-progress"], capture_output=True, text=True, timeout=300)
    assert res.returncode == run.EXIT_OK, res.stderr
    assert _assert_published_state_is_whole(db) == FILES * TRIPS_PER_FILE
    assert db_contents(db) == db_contents(reference)
    statuses = [s for (s,) in q(db, "select status from ingestion_runs order by run_id")]
    assert statuses[-1] == "ok" and "running" not in statuses  # killed runs are marked interrupted by the next writer
    leftovers = [p.name for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []
    print(f"\ncrash safety: {killed} SIGKILLs landed during runs (states seen: {seen}); final contents equal the uninterrupted run")

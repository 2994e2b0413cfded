"""The source folder as a scheduled job finds it: folders and files it may not read, symlinked folders.

Real folders, real DuckDB, real `evpipe ingest` processes. Permission bits do
not apply to root, and the suite runs as root in CI: there the job is run as
``nobody`` (``setpriv``), as the user trial that found these bugs did.
"""

from __future__ import annotations

import os
import pwd
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import polars as pl
import pytest

from pipeline import run
from pipeline.store.query import run_checks, run_query
from tests.factory import make_trip, to_csv_frame

EVPIPE = [sys.executable, "-m", "pipeline.cli"]


def q(db: Path, sql: str) -> list[tuple]:
    return run_query(db, sql).rows()


def write_log(path: Path, vehicle_id: str, trip_id: str, seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    to_csv_frame(make_trip(120, vehicle_id=vehicle_id, trip_id=trip_id, seed=seed)).write_csv(path)
    return path


def write_fleet(root: Path) -> Path:
    """Two vehicle folders of two logs each (a trip per log)."""
    for v in ("v1", "v2"):
        for k in range(2):
            write_log(root / v / f"{v}_t{k}.csv", v, f"t{k}", seed=k)
    pl.DataFrame({"vehicle_id": ["v1", "v2"], "model": ["hatch", "van"]}).write_csv(root / "vehicles.csv")
    return root


class Job:
    """`evpipe ingest` run as a user that file permissions apply to, in a folder it can reach."""

    def __init__(self, base: Path, prefix: list[str]):
        self.base, self.prefix = base, prefix
        self.db_dir = base / "db"
        self.db_dir.mkdir()
        self.db_dir.chmod(0o777)  # the job's user writes the database
        self.db = self.db_dir / "fleet.duckdb"

    def ingest(self, src: Path, *args: str) -> subprocess.CompletedProcess:
        cmd = [*self.prefix, *EVPIPE, "ingest", str(src), "--db", str(self.db), "--no-progress", *args]
        return subprocess.run(cmd, capture_output=True, text=True, cwd=self.base, timeout=300)


@pytest.fixture
def job(tmp_path):
    if os.geteuid() != 0:
        yield Job(tmp_path, [])
        return
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: no way to run the job as a user that file permissions apply to")
    nobody = pwd.getpwnam("nobody")
    prefix = ["setpriv", f"--reuid={nobody.pw_uid}", f"--regid={nobody.pw_gid}", "--clear-groups"]
    base = Path(tempfile.mkdtemp(prefix="evpipe-job-"))  # pytest's tmp_path is root's alone (mode 700)
    base.chmod(0o755)
    try:
        probe = subprocess.run([*prefix, sys.executable, "-c", "import pipeline.cli"], capture_output=True, text=True, cwd=base)
        if probe.returncode != 0:
            pytest.skip(f"user nobody cannot import evpipe from this checkout: {probe.stderr.strip().splitlines()[-1:]}")
        yield Job(base, prefix)
    finally:
        for p in [base, *base.rglob("*")]:  # chmod 000 folders left by a failed test, or rmtree fails
            if p.is_dir() and not p.is_symlink():
                p.chmod(0o755)
        shutil.rmtree(base, ignore_errors=True)


def test_a_folder_the_job_may_not_read_is_named_and_its_files_are_not_marked_removed(job):
    """A trial's run passed over an unreadable vehicle folder without a word (exit 0, status ok), marked
    every file in it removed (os.path.exists is False for them) and never read a new one there."""
    src = write_fleet(job.base / "fleet")
    first = job.ingest(src)
    assert first.returncode == 0, first.stderr
    write_log(src / "v2" / "v2_late.csv", "v2", "late", seed=7)  # uploaded, and then the folder is closed
    write_log(src / "v1" / "v1_t2.csv", "v1", "t2", seed=2)
    (src / "v2").chmod(0)
    try:
        r = job.ingest(src)
    finally:
        (src / "v2").chmod(0o755)
    assert r.returncode == run.EXIT_PARTIAL, (r.stdout, r.stderr)
    assert f"{src / 'v2'}: folder_unreadable: permission denied" in r.stdout and "Traceback" not in r.stderr
    # the rest of the source is ingested
    assert q(job.db, "select vehicle_id, trip_id from trips where trip_id = 't2'") == [("v1", "t2")]
    # not known to be gone: left as the first run saw them
    assert q(job.db, "select count(*) from source_files where status = 'removed'") == [(0,)]
    assert q(job.db, f"select count(*) from source_files where source_file like '{src / 'v2'}/%' and status = 'ingested'") == [(2,)]
    # queryable, where the summary points: the quarantine, under the folder's path
    ((folder, rule, reason),) = q(job.db, "select source_file, rule, reason from quarantine where run_id = 2")
    assert (folder, rule) == (str(src / "v2"), "folder_unreadable") and "permission denied" in reason
    assert q(job.db, "select status from ingestion_runs where run_id = 2") == [("partial",)]
    assert all(n == 0 for n in run_checks(job.db).values())

    # readable again: the file uploaded meanwhile is read, nothing is left quarantined
    r = job.ingest(src)
    assert r.returncode == run.EXIT_OK, (r.stdout, r.stderr)
    assert q(job.db, "select count(*) from trips where trip_id = 'late'") == [(1,)]
    assert q(job.db, "select count(*) from source_files where status = 'quarantined'") == [(0,)]
    assert q(job.db, "select count(*) from trips") == [(6,)]

    # the source folder itself unreadable: a failure, in one line, and no run recorded
    src.chmod(0)
    try:
        r = job.ingest(src)
        watched = job.ingest(src, "--watch", "--every", "1", "--max-runs", "2")
    finally:
        src.chmod(0o755)
    assert r.returncode == run.EXIT_FAILED, (r.stdout, r.stderr)
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"evpipe ingest: {src}: the source folder cannot be read by this user") and line.endswith("permission denied")
    assert q(job.db, "select count(*) from ingestion_runs") == [(3,)]
    # --watch says so each round and goes on
    assert watched.returncode == run.EXIT_FAILED and watched.stdout.count("skipped this round") == 2, (watched.stdout, watched.stderr)


def test_a_log_file_the_job_may_not_read_is_quarantined_and_the_batch_goes_on(job):
    """One file uploaded with a tight umask ended the run with a PermissionError traceback: nothing
    ingested, no run recorded, and under --watch the watcher died with it."""
    src = write_fleet(job.base / "fleet")
    locked = src / "v2" / "v2_t1.csv"
    locked.chmod(0)
    mtime_ns = locked.stat().st_mtime_ns
    r = job.ingest(src)
    assert r.returncode == run.EXIT_PARTIAL and "Traceback" not in r.stderr, (r.stdout, r.stderr)
    assert q(job.db, "select count(*) from trips") == [(3,)]
    ((rule, reason),) = q(job.db, f"select rule, reason from quarantine where source_file = '{locked}'")
    assert rule == "file_unreadable" and "permission denied" in reason
    assert q(job.db, "select status from ingestion_runs") == [("partial",)]
    assert all(n == 0 for n in run_checks(job.db).values())

    # still unreadable: still quarantined (exit 3), not recorded again
    r = job.ingest(src)
    assert r.returncode == run.EXIT_PARTIAL and "1 file quarantined by an earlier run" in r.stdout, (r.stdout, r.stderr)
    assert q(job.db, "select count(*) from quarantine") == [(1,)]

    # a chmod lets the job read it, size and mtime unchanged: read now
    locked.chmod(0o644)
    assert locked.stat().st_mtime_ns == mtime_ns
    r = job.ingest(src)
    assert r.returncode == run.EXIT_OK, (r.stdout, r.stderr)
    assert q(job.db, "select count(*) from trips where vehicle_id = 'v2' and trip_id = 't1'") == [(1,)]
    assert q(job.db, "select count(*) from source_files where status = 'quarantined'") == [(0,)]

    # --watch goes on past such a file: every round runs, the last one's status is returned
    locked.chmod(0)
    write_log(src / "v1" / "v1_new.csv", "v1", "new", seed=5)
    (src / "v1" / "v1_new.csv").chmod(0)
    r = job.ingest(src, "--watch", "--every", "1", "--max-runs", "2")
    assert r.returncode == run.EXIT_PARTIAL and "Traceback" not in r.stderr, (r.stdout, r.stderr)
    assert r.stdout.count("ingestion run ") == 2


def test_watch_tries_again_when_the_source_folder_is_missing_for_a_round(tmp_path):
    """A NAS unmounted for one round ended --watch with exit 1; a one-off run still fails (exit 1)."""
    src = tmp_path / "nas" / "fleet"
    db = tmp_path / "fleet.duckdb"
    reports = []

    def report(text):
        reports.append(text)
        if len(reports) == 1:  # mounted again before the next round
            write_fleet(src)

    assert run.watch(src, db, every_s=0.1, max_runs=2, report=report) == run.EXIT_OK
    assert "no such file or directory" in reports[0] and "trying again" in reports[0]
    assert reports[1].startswith("ingestion run 1") and q(db, "select count(*) from trips") == [(4,)]

    shutil.rmtree(src)
    r = subprocess.run([*EVPIPE, "ingest", str(src), "--db", str(db), "--watch", "--every", "1", "--max-runs", "2"], capture_output=True, text=True)
    assert r.returncode == run.EXIT_FAILED and r.stdout.count("skipped this round") == 2 and "Traceback" not in r.stderr
    r = subprocess.run([*EVPIPE, "ingest", str(src), "--db", str(db)], capture_output=True, text=True)
    assert r.returncode == run.EXIT_FAILED and r.stderr.strip() == f"evpipe ingest: {src}: no such file or directory"


def test_symlinked_folders_are_followed_each_file_once_and_a_link_to_a_parent_is_not(tmp_path):
    """A vehicle folder linked in from a NAS was skipped without a word (find -L counted 7 files,
    the run saw 3, exit 0)."""
    src, nas = tmp_path / "src", tmp_path / "nas"
    write_log(src / "v1" / "a.csv", "v1", "a")
    write_log(nas / "v2" / "b.csv", "v2", "b", seed=1)
    write_log(nas / "v2" / "2026-06" / "c.csv", "v2", "c", seed=2)
    (src / "v2").symlink_to(nas / "v2")
    (src / "v2-again").symlink_to(nas / "v2")  # the same folder by a second path
    (src / "v1" / "up").symlink_to("..")  # a cycle
    (src / "v1" / "a-alias.csv").symlink_to("a.csv")  # the same file by a second path
    db = tmp_path / "fleet.duckdb"
    s = run.ingest(src, db, progress=False)
    assert (s.files_seen, s.trips_new, s.exit_code) == (3, 3, run.EXIT_OK)
    # one path per file: the real one where there is one, else the first link in walking order
    assert q(db, "select trip_id, source_file from trips order by 1") == [
        ("a", str(src / "v1" / "a.csv")),
        ("b", str(src / "v2" / "b.csv")),
        ("c", str(src / "v2" / "2026-06" / "c.csv")),
    ]
    notes = "\n".join(s.messages)
    assert f"{src / 'v2-again'}: the folder {src / 'v2'} again" in notes
    assert f"{src / 'v1' / 'up'}: leads back to {src}" in notes and "cycle" in notes
    assert f"{src / 'v1' / 'a-alias.csv'}: the same file as {src / 'v1' / 'a.csv'}" in notes
    assert "note: " + s.messages[0] in run.format_summary(s, db)

    again = run.ingest(src, db, progress=False)
    assert (again.files_unchanged, again.files_removed, again.trips_new, again.exit_code) == (3, 0, 0, run.EXIT_OK)
    assert q(db, "select status, count(*) from source_files group by 1") == [("ingested", 3)]


def test_a_symlink_to_a_share_not_mounted_is_named_and_its_files_not_marked_removed(tmp_path):
    """The same NAS vehicle folder, unmounted: the link points at nothing, which is not the same as
    its files deleted."""
    src, nas = tmp_path / "src", tmp_path / "nas"
    write_log(src / "v1" / "a.csv", "v1", "a")
    write_log(nas / "v2" / "b.csv", "v2", "b", seed=1)
    (src / "v2").symlink_to(nas / "v2")
    db = tmp_path / "fleet.duckdb"
    assert run.ingest(src, db, progress=False).files_ingested == 2
    nas.rename(tmp_path / "nas-unmounted")
    s = run.ingest(src, db, progress=False)
    assert (s.files_removed, s.exit_code) == (0, run.EXIT_PARTIAL)
    assert q(db, f"select rule from quarantine where source_file = '{src / 'v2'}'") == [("symlink_broken",)]
    assert q(db, f"select status from source_files where source_file = '{src / 'v2' / 'b.csv'}'") == [("ingested",)]
    assert stat.S_ISLNK(os.lstat(src / "v2").st_mode)

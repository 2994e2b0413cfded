"""Failures of the environment end `evpipe ingest` with exit 1 and one line naming what failed and where.

Each used to end in a raw traceback (a polars ``ComputeError``, ``BrokenProcessPool``,
60 lines of distributed's tracebacks, ...). Real processes, real limits: a
directory as ``--db``, a database folder that is a file, a file-size limit
(``RLIMIT_FSIZE``, the disk full as a process sees it), a pool worker killed,
a Dask scheduler killed.
"""

from __future__ import annotations

import errno
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from pipeline import run
from tests.reliability.helpers import large_fleet, q

EVPIPE = str(Path(sys.executable).parent / "evpipe")


def _ingest(src: Path, db: Path, *extra: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([EVPIPE, "ingest", str(src), "--db", str(db), "--no-progress", *extra], capture_output=True, text=True, timeout=300, **kw)


def _one_line(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode == run.EXIT_FAILED, r.stderr
    assert r.stderr.startswith("evpipe ingest: ") and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in r.stderr, (w, r.stderr)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> Path:
    return large_fleet(tmp_path_factory.mktemp("env") / "logs", n_files=40, n_rows=300)


def test_a_directory_as_db_is_refused_before_anything_is_created(fleet, tmp_path):
    folder = tmp_path / "dirdb"
    folder.mkdir()
    _one_line(_ingest(fleet, folder), f"{folder}: is a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dirdb"] and not any(folder.iterdir())  # no dirdb.lock


def test_a_db_folder_that_is_a_file_is_one_line(fleet, tmp_path):
    (tmp_path / "notes").write_text("")
    _one_line(_ingest(fleet, tmp_path / "notes" / "fleet.duckdb"), "notes is a file, not a folder")


@pytest.mark.skipif(os.geteuid() == 0 and not shutil.which("setpriv"), reason="root writes in any folder: needs setpriv to run as another user")
def test_a_db_folder_that_cannot_be_written_is_one_line():
    # outside pytest's folder, which only root may enter: the job's user must reach the logs
    root = Path(tempfile.mkdtemp(prefix="evpipe-ro-"))
    try:
        os.chmod(root, 0o755)
        src = large_fleet(root / "logs", n_files=1, n_rows=300)
        locked = root / "ro"
        locked.mkdir(mode=0o555)
        as_job_user = ["setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups"] if os.geteuid() == 0 else []  # root writes anywhere
        r = subprocess.run([*as_job_user, EVPIPE, "ingest", str(src), "--db", str(locked / "fleet.duckdb"), "--no-progress"], capture_output=True, text=True, timeout=300)
        _one_line(r, f"cannot write in the folder {locked} (permission denied)")
        assert not any(locked.iterdir())
    finally:
        shutil.rmtree(root)


def _file_size_limit(limit_bytes: int):
    def apply():
        # a write past the limit fails with EFBIG, as one on a full disk with ENOSPC (the signal
        # that would kill the process instead is ignored, and SIG_IGN survives the exec)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return apply


@pytest.mark.parametrize(("limit_bytes", "where"), [(20_000, "cannot write its samples"), (400_000, "Could not write file")])
def test_a_write_the_disk_refuses_is_one_line(fleet, tmp_path, limit_bytes, where):
    """Small: the first samples file (polars) is refused; larger: the database's checkpoint (DuckDB)."""
    db = tmp_path / "fleet.duckdb"
    r = _ingest(fleet, db, preexec_fn=_file_size_limit(limit_bytes))
    _one_line(r, str(db), where, "File too large")


@pytest.fixture(scope="module")
def ingested(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ingested")
    db = root / "db" / "fleet.duckdb"
    assert _ingest(large_fleet(root / "logs", n_files=6, n_rows=300), db).returncode == 0
    return db


@pytest.mark.parametrize(("command", "limit_bytes", "where"), [("fit", 20_000, "cannot write its per-sample model outputs"), ("diagnose", 400_000, "File too large: ")])
def test_a_fit_or_diagnosis_the_disk_refuses_is_one_line_and_leaves_nothing(ingested, tmp_path, command, limit_bytes, where):
    """Small: the per-sample predictions (polars) are refused; larger: the database's private copy."""
    db = tmp_path / "fleet.duckdb"
    for p in ingested.parent.iterdir():
        (shutil.copytree if p.is_dir() else shutil.copy2)(p, tmp_path / p.name)
    before = q(db, "select count(*) from trips")
    r = subprocess.run([EVPIPE, command, "--db", str(db)], capture_output=True, text=True, timeout=300, preexec_fn=_file_size_limit(limit_bytes))
    assert r.returncode == run.EXIT_FAILED, r.stderr
    line = r.stderr.splitlines()[-1]  # diagnose first says it runs the fit
    assert line.startswith(f"evpipe {command}: {db}: ") and where in line and "File too large" in line and "Traceback" not in r.stderr, r.stderr
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no half copy, no WAL
    assert q(db, "select count(*) from trips") == before and q(db, "select count(*) from fit_runs") == [(0,)]


def test_a_failure_after_a_published_batch_marks_the_run_failed(fleet, tmp_path):
    db = tmp_path / "fleet.duckdb"

    def disk_full(batch_n: int) -> None:
        if batch_n == 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(db.with_name("fleet.samples")))

    with pytest.raises(run.IngestFailed, match=rf"{db}: No space left on device: .*fleet\.samples"):
        run.ingest(fleet, db, batch_files=5, on_batch=disk_full, progress=False)
    assert q(db, "select run_id, status, finished_at is not null from ingestion_runs") == [(1, "failed", True)]
    assert q(db, "select count(*) from trips") == [(20,)]  # the two batches published stay
    s = run.ingest(fleet, db, progress=False)
    assert s.files_ingested == 30 and q(db, "select status from ingestion_runs order by run_id") == [("failed",), ("ok",)]


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def test_a_pool_worker_killed_is_one_line(fleet, tmp_path):
    proc = subprocess.Popen([EVPIPE, "ingest", str(fleet), "--db", str(tmp_path / "fleet.duckdb"), "--no-progress", "--executor", "processes", "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline, killed = time.monotonic() + 120, None
    while killed is None and proc.poll() is None and time.monotonic() < deadline:
        for child in _children(proc.pid):
            try:
                cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            except FileNotFoundError:
                continue
            if b"spawn_main" in cmdline:  # a pool worker (not the resource tracker)
                os.kill(child, signal.SIGKILL)
                killed = child
                break
        time.sleep(0.02)
    out, err = proc.communicate(timeout=300)
    assert killed is not None, err
    _one_line(subprocess.CompletedProcess(proc.args, proc.returncode, out, err), "a worker process of the pool ended abruptly")


_POOL_RACE = """
import os, signal
from concurrent.futures.process import BrokenProcessPool
from pipeline.parallel import ExecutorConfig, _pool
from tests.reliability.helpers import worker_pid
for trial in range(30):
    try:
        with _pool(ExecutorConfig("processes", 4), ()) as (submit, result):
            os.kill(result(submit(worker_pid, 0)), signal.SIGKILL)
            for task in range(200):  # the pool grows (or breaks) while the dead worker is handled
                submit(worker_pid, task)
    except BrokenProcessPool:
        pass
"""


def test_a_worker_killed_while_the_pool_grows_prints_nothing_but_the_error():
    # CPython 3.11's pool manager thread iterated its worker dict while a new worker was spawned
    # into it and printed a RuntimeError traceback (CI, 1 run in ~10; here ~5 trials in 30)
    r = subprocess.run([sys.executable, "-c", _POOL_RACE], capture_output=True, text=True, timeout=240, cwd=Path(__file__).parents[2])
    assert r.returncode == 0, r.stderr
    assert r.stderr == "", r.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_dask_scheduler_that_dies_mid_run_is_one_line(fleet, tmp_path):
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"], **quiet)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"], **quiet)
    db = tmp_path / "fleet.duckdb"
    try:
        proc = subprocess.Popen([EVPIPE, "ingest", str(fleet), "--db", str(db), "--no-progress", "--executor", "dask", "--scheduler", address, "--batch-files", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        deadline = time.monotonic() + 120
        while not db.exists() and proc.poll() is None and time.monotonic() < deadline:  # the first batch is published
            time.sleep(0.05)
        scheduler.kill()
        out, err = proc.communicate(timeout=300)
    finally:
        scheduler.kill()
        worker.kill()
        scheduler.wait()
        worker.wait()
    assert db.exists(), err
    _one_line(subprocess.CompletedProcess(proc.args, proc.returncode, out, err), "the Dask cluster failed during the run")
    assert q(db, "select status from ingestion_runs") == [("failed",)]


def test_watch_goes_on_after_a_round_the_disk_refuses(fleet, tmp_path):
    """`--watch` ended at the first IngestFailed (a full disk for a while ended the watcher)."""
    db = tmp_path / "fleet.duckdb"
    r = _ingest(fleet, db, "--watch", "--every", "1", "--max-runs", "2", preexec_fn=_file_size_limit(20_000))
    assert r.returncode == run.EXIT_FAILED, r.stderr
    rounds = [line for line in (r.stdout + r.stderr).splitlines() if line.startswith("this round failed: ")]
    assert len(rounds) == 2 and "File too large" in rounds[0] and "trying again in 1 s" in rounds[0], r.stdout + r.stderr
    assert "Traceback" not in r.stderr

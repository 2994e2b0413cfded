"""The database file and its folders: one folder per database, the file's access kept, symlinks followed."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from pipeline import run
from pipeline.models.fit import fit
from tests.store.test_ingest_e2e import q, write_fleet


def _samples_whole(db) -> bool:
    return q(db, "select sum(n_samples) = (select count(*) from samples) from trips") == [(True,)]


def test_a_publish_keeps_the_files_mode_group_and_owner(tmp_path):
    """Shared 640 with a group, the database stayed 640 with that group, also under umask 077 (it became 644 root:root, or 600)."""
    src = write_fleet(tmp_path / "logs", n_files=1)
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    os.chmod(db, 0o640)
    st = db.stat()
    # root can give the file away (nobody:nogroup); another user keeps its own uid and group
    uid, gid = (65534, 65534) if os.geteuid() == 0 else (st.st_uid, st.st_gid)
    os.chown(db, uid, gid)
    write_fleet(tmp_path / "logs", n_files=2)
    old = os.umask(0o077)
    try:
        run.ingest(src, db, progress=False)
        fit(db, folds=2)
    finally:
        os.umask(old)
    st = db.stat()
    assert (stat.S_IMODE(st.st_mode), st.st_uid, st.st_gid) == (0o640, uid, gid)
    assert q(db, "select count(*) from trips") == [(4,)]


def test_a_symlinked_database_stays_a_link_and_keeps_one_samples_folder(tmp_path):
    """A database moved to a bigger disk and linked back: the publish replaces the real file, not the link."""
    src = write_fleet(tmp_path / "logs", n_files=1)
    real = tmp_path / "big_disk" / "fleet.duckdb"
    run.ingest(src, real, progress=False)
    link = tmp_path / "srv" / "fleet.duckdb"
    link.parent.mkdir()
    link.symlink_to(real)
    write_fleet(tmp_path / "logs", n_files=2)
    run.ingest(src, link, progress=False)
    fit(link, folds=2)
    assert link.is_symlink() and link.resolve() == real
    assert sorted(p.name for p in link.parent.iterdir()) == ["fleet.duckdb"]  # no samples folder, lock or copy beside the link
    assert q(link, "select count(*), sum(n_samples) from trips") == [(4, 1200)] and _samples_whole(real)


def test_a_relative_db_with_a_dask_scheduler_stores_samples_beside_the_database(tmp_path, monkeypatch):
    """The workers run in another working directory: a relative samples folder put the samples there (exit 0, samples empty)."""
    distributed = pytest.importorskip("distributed")
    src = write_fleet(tmp_path / "logs", n_files=2)
    (tmp_path / "workers").mkdir()
    (tmp_path / "client").mkdir()
    monkeypatch.chdir(tmp_path / "workers")  # the worker processes start here
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        r = subprocess.run(
            [sys.executable, "-m", "pipeline.cli", "ingest", str(src), "--db", "fleet.duckdb", "--executor", "dask", "--scheduler", cluster.scheduler_address, "--no-progress"],
            capture_output=True, text=True, timeout=300, cwd=tmp_path / "client",
        )  # fmt: skip
    finally:
        cluster.close()
    assert r.returncode == 0, r.stderr
    db = tmp_path / "client" / "fleet.duckdb"
    assert not any((tmp_path / "workers").iterdir())
    assert q(db, "select count(*) from samples") == [(1200,)] and _samples_whole(db)

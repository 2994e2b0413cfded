"""The database file and its folders: one folder per database, the file's access kept, symlinks followed."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys

import pytest

from pipeline import run
from pipeline.models.fit import fit
from pipeline.store.paths import FOLDER_MARKER, FolderTaken, predictions_dir, samples_dir
from pipeline.store.query import run_checks
from tests.store.test_ingest_e2e import EVPIPE, q, write_fleet


def _samples_whole(db) -> bool:
    return q(db, "select sum(n_samples) = (select count(*) from samples) from trips") == [(True,)]


@pytest.mark.parametrize("other_name", ["fleet.db", "fleet"])
def test_a_database_named_like_another_is_refused_and_leaves_its_samples_alone(tmp_path, other_name):
    """fleet.duckdb, fleet.db and fleet would share fleet.samples/: the second is refused, naming both files."""
    db = tmp_path / "fleet.duckdb"
    run.ingest(write_fleet(tmp_path / "a", n_files=2), db, progress=False)
    other = tmp_path / other_name
    with pytest.raises(FolderTaken, match=rf"{other}: its folder {samples_dir(db)} belongs to the database {db} .*pick another name"):
        run.ingest(write_fleet(tmp_path / "b", n_files=1), other, progress=False)
    assert not other.exists() and not other.with_name(other.name + ".lock").exists()
    assert q(db, "select count(*) from samples") == [(1200,)] and _samples_whole(db)  # the trial's ingest deleted them all

    r = subprocess.run([*EVPIPE, "ingest", str(tmp_path / "b"), "--db", str(other), "--no-progress"], capture_output=True, text=True)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "pick another name" in r.stderr and "Traceback" not in r.stderr
    assert _samples_whole(db)


def test_a_folder_from_before_the_marker_is_adopted_by_its_database_not_by_a_new_one(tmp_path):
    db = tmp_path / "fleet.duckdb"
    run.ingest(write_fleet(tmp_path / "a", n_files=2), db, progress=False)
    for folder in (samples_dir(db), predictions_dir(db)):
        (folder / FOLDER_MARKER).unlink()  # as an older evpipe left them
    with pytest.raises(FolderTaken, match=rf"belongs to the database {db}"):
        run.ingest(write_fleet(tmp_path / "b", n_files=1), tmp_path / "fleet.db", progress=False)
    run.ingest(tmp_path / "a", db, progress=False)
    assert (samples_dir(db) / FOLDER_MARKER).read_text().strip() == "fleet.duckdb"
    assert (predictions_dir(db) / FOLDER_MARKER).read_text().strip() == "fleet.duckdb"
    assert _samples_whole(db)


def test_a_database_copied_or_moved_with_its_folders_keeps_working(tmp_path):
    """The marker names the file, not its path: a copy under another name beside it, or a move, is no clash."""
    src = write_fleet(tmp_path / "logs", n_files=2)
    db = tmp_path / "a" / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    fit(db, folds=2)
    copy = db.with_name("archive.duckdb")
    shutil.copyfile(db, copy)
    for folder in (samples_dir, predictions_dir):
        shutil.copytree(folder(db), folder(copy))
    moved = tmp_path / "b" / "fleet.duckdb"
    shutil.copytree(db.parent, moved.parent)
    write_fleet(tmp_path / "more", n_files=3)
    for target in (copy, moved, db):
        s = run.ingest(tmp_path / "more", target, progress=False)
        assert s.files_ingested == 3, target
        fit(target, folds=2)
        assert _samples_whole(target) and all(n == 0 for n in run_checks(target).values()), target
        assert q(target, "select count(*) > 0 from sample_predictions") == [(True,)]
    assert (samples_dir(copy) / FOLDER_MARKER).read_text().strip() == "archive.duckdb"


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

"""The database file and its folders: one folder per database, the file's access kept, symlinks followed."""

from __future__ import annotations

import os
import stat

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



"""DuckDB storage: one writer that publishes whole states, readers that never block it.

Design (facts in ``../shared/guides/stack.md``): a DuckDB file opened
read-write by one process locks out every other process, readers included,
and a reader blocks a writer. The dashboard must keep reading while a
scheduled ingestion writes, so:

- The writer never opens the live file. For each batch it copies the live
  file to a private temporary file, writes the batch there in one
  transaction, checkpoints, closes, fsyncs and publishes it with
  ``os.replace`` (an atomic rename). A crash at any point leaves the live
  file as it was before the batch; the temporary file is removed by the next
  run.
- The bulky per-sample data lives in immutable Parquet files beside the
  database (``<name>.samples/``), one per trip content, written before the
  database that lists them is published. The small tables stay in DuckDB,
  so a publish copies megabytes, not the samples.
- Readers open a fresh in-memory connection per request and ``ATTACH`` the
  live file ``READ_ONLY``: they see the last published state, and a rename
  under them does not disturb a query in flight.
- Writers exclude each other with an advisory ``flock`` on ``<name>.lock``:
  a second ``evpipe ingest`` waits up to ``--lock-timeout`` seconds, then
  exits with status 75 and a message naming the holder's pid.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import itertools
import logging
import os
import shutil
import stat
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import duckdb

from pipeline.store.paths import lock_path, samples_dir, sql_files

log = logging.getLogger(__name__)

_alias_counter = itertools.count()


class DatabaseLocked(Exception):
    """Another writer holds the database."""


def _fsync_path(path: Path, directory: bool = False) -> None:
    flags = os.O_RDONLY | (os.O_DIRECTORY if directory else 0)
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True


@contextlib.contextmanager
def writer_lock(db_path: Path, timeout_s: float = 0.0) -> Iterator[None]:
    """Exclusive advisory lock for writers of ``db_path``; raises DatabaseLocked after ``timeout_s``."""
    path = lock_path(db_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fh = open(path, "a+")
    deadline = time.monotonic() + timeout_s
    try:
        while True:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                if time.monotonic() >= deadline:
                    fh.seek(0)
                    holder = fh.read().strip() or "unknown"
                    # the file names the last evpipe writer; a lock held by something else leaves an ended pid there
                    who = (
                        f"another evpipe writer holds the lock ({path}, pid {holder})"
                        if holder.isdigit() and _alive(int(holder))
                        else f"another process holds the lock ({path}; not an evpipe writer: the last one, pid {holder}, has ended)"
                    )
                    raise DatabaseLocked(f"{db_path}: {who}; it is still running - try again later or pass --lock-timeout SECONDS to wait") from None
                time.sleep(0.2)
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        yield
    finally:
        with contextlib.suppress(OSError):
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        fh.close()


def apply_schema(con: duckdb.DuckDBPyConnection) -> None:
    """Create every table in ``sql/schema`` (idempotent)."""
    for f in sql_files("schema"):
        con.execute(f.read_text())


PARQUET_VIEWS = ("samples", "sample_predictions", "sample_diagnosed")


def refresh_views(con: duckdb.DuckDBPyConnection, db_path: Path) -> None:
    """(Re)create the views of ``sql/views``; the Parquet-backed ones point at this database's folders."""
    for f in sql_files("views"):
        text = parquet_view_sql(f.stem, db_path) if f.stem in PARQUET_VIEWS else f.read_text()
        con.execute(text)


def _empty_view_columns(name: str) -> dict:
    import polars as pl

    from pipeline.schema import SAMPLE_COLUMNS

    if name == "samples":
        return {**SAMPLE_COLUMNS, "content_hash": pl.String(), "month": pl.String()}
    if name == "sample_diagnosed":
        from pipeline.schema import DIAGNOSED_COLUMNS

        return DIAGNOSED_COLUMNS
    from pipeline.schema import PREDICTION_COLUMNS

    return PREDICTION_COLUMNS


@functools.cache
def _view_template(name: str) -> str:
    """``sql/views/<name>.sql`` read once per process: readers build these views on every request."""
    return (sql_files("views")[0].parent / f"{name}.sql").read_text()


def parquet_view_sql(name: str, db_path: Path, view_kind: str = "view") -> str:
    """A view over this database's Parquet files (``sql/views/<name>.sql``), or an empty typed view."""
    from pipeline.store.paths import diagnosed_dir, predictions_dir
    from pipeline.store.sample_files import duckdb_type

    folder = {"samples": samples_dir, "sample_diagnosed": diagnosed_dir}.get(name, predictions_dir)(db_path).resolve()
    # samples are Hive-partitioned (vehicle_id=<v>/month=<YYYY-MM>/), predictions one folder per run
    pattern = "*/*/*.parquet" if name == "samples" else "*/*.parquet"
    has_files = any(folder.glob(pattern)) if folder.is_dir() else False
    create = "create or replace temp view" if view_kind == "temp" else "create or replace view"
    if has_files:
        template = _view_template(name)
        glob = str(folder / pattern).replace("'", "''")
        for placeholder in ("{samples_glob}", "{predictions_glob}", "{diagnosed_glob}"):
            template = template.replace(placeholder, glob)
        template = template.replace("{sample_columns}", ", ".join(f'"{c}"' for c in _empty_view_columns("samples")))
        return template.replace("create or replace view", create)
    cols = ", ".join(f"cast(null as {duckdb_type(t)}) as {c}" for c, t in _empty_view_columns(name).items())
    return f"{create} {name} as select {cols} where false"


def _new_database(path: Path) -> None:
    con = duckdb.connect(str(path))
    try:
        apply_schema(con)
    finally:
        con.close()


def cleanup_stale_temporaries(db_path: Path) -> list[Path]:
    """Remove temporary database files left by a writer that died (call under the lock)."""
    removed = []
    for p in db_path.parent.glob(f".{db_path.name}.*.tmp*"):
        with contextlib.suppress(OSError):
            p.unlink()
            removed.append(p)
    return removed


def _remove_temporary(tmp: Path) -> None:
    """The private copy of a publish that failed, and its WAL (a checkpoint the disk refused leaves one)."""
    for p in (tmp, tmp.with_name(tmp.name + ".wal")):
        with contextlib.suppress(FileNotFoundError):
            p.unlink()


@contextlib.contextmanager
def publish(db_path: Path) -> Iterator[duckdb.DuckDBPyConnection]:
    """Open a private copy of the database for one batch; publish it atomically on success.

    Call under ``writer_lock``. On an exception nothing is published and the
    live file is untouched.
    """
    db_path = Path(db_path)
    db_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = db_path.with_name(f".{db_path.name}.{os.getpid()}.tmp")
    for stale in (tmp, tmp.with_name(tmp.name + ".wal")):
        with contextlib.suppress(FileNotFoundError):
            stale.unlink()
    t0 = time.perf_counter()
    try:
        if db_path.exists():
            shutil.copyfile(db_path, tmp)
        else:
            _new_database(tmp)
        con = duckdb.connect(str(tmp))
    except BaseException:
        _remove_temporary(tmp)  # a copy the disk refused half-way stayed beside the database
        raise
    ok = False
    try:
        apply_schema(con)
        con.execute("begin transaction")
        t1 = time.perf_counter()
        yield con
        t2 = time.perf_counter()
        refresh_views(con, db_path)
        t3 = time.perf_counter()
        con.execute("commit")
        con.execute("checkpoint")
        ok = True
        log.debug(
            "%s: published: copy %.2f s, writes %.2f s, views %.2f s, commit %.2f s, %.1f MB",
            db_path, t1 - t0, t2 - t1, t3 - t2, time.perf_counter() - t3, tmp.stat().st_size / 1e6,
        )
    finally:
        with contextlib.suppress(Exception):
            if not ok:
                con.execute("rollback")
        with contextlib.suppress(Exception):
            con.close()
        if not ok:
            _remove_temporary(tmp)
    if db_path.exists():
        keep_access(db_path, tmp)
    _fsync_path(tmp)
    os.replace(tmp, db_path)
    _fsync_path(db_path.parent, directory=True)


def keep_access(live: Path, new: Path) -> None:
    """Give ``new`` the permission bits, group and owner of ``live``, which it is about to replace.

    The temporary file is created with this process's umask and user: renamed
    over the live file as it is, a database an admin shared as 640 with the
    analysts' group became 644 root:root (or 600 under umask 077, locking the
    readers out). Owner and group are kept where this user may set them: a
    non-root writer can give its file only a group it belongs to, so a refused
    ``chown`` is no error (the file stays this writer's).
    """
    st = live.stat()
    os.chmod(new, stat.S_IMODE(st.st_mode))
    for uid in (st.st_uid, -1):  # both, else the group alone
        try:
            os.chown(new, uid, st.st_gid)
            break
        except PermissionError:
            continue


def database_problem(db: Path) -> str | None:
    """What makes ``db`` unusable as an evpipe database, in one line naming it, or None if it is one.

    `evpipe fit`, `diagnose` and `sql` call this before any work: DuckDB's own errors for a
    directory, an empty or foreign file or a database of another program came
    out as tracebacks or as "the stored results are those of the last run".
    """
    ingest_hint = f"run `evpipe ingest SOURCE --db {db}`"
    if not db.exists():
        return f"{db}: no such database ({ingest_hint} first)"
    if db.is_dir():
        return f"{db}: is a directory, not a DuckDB database file"
    if not os.access(db, os.R_OK):
        return f"{db}: cannot be read by this user (permission denied)"
    if db.stat().st_size == 0:
        return f"{db}: an empty file (0 bytes), not a DuckDB database; {ingest_hint} to create one"
    con = duckdb.connect(":memory:")
    try:
        try:
            con.execute(f"attach '{str(db.resolve()).replace(chr(39), chr(39) * 2)}' as probe (read_only)")
        except duckdb.Error as exc:
            if isinstance(exc, duckdb.IOException) and _held_elsewhere(db, exc) is not None:
                return None  # another program holds it: the command reports that (exit 75) as before
            if "not a valid DuckDB database file" in str(exc):
                return f"{db}: not a DuckDB database"
            return f"{db}: cannot be opened as a DuckDB database: {str(exc).splitlines()[0]}"
        tables = con.execute("select table_name from information_schema.tables where table_catalog = 'probe' and table_name = 'trips'").fetchall()
    finally:
        con.close()
    if not tables:
        return f"{db}: a DuckDB database but not an evpipe one: no table trips; {ingest_hint}"
    return None


def connect_readonly(
    db_path: Path,
    *,
    lock_down: bool = False,
    memory_limit: str | None = None,
):
    """A connection with the published database attached READ_ONLY and in use; ``close()`` it after the request.

    Temporary Parquet-backed views (``samples``, ...) are created from the
    database's actual location, so a moved database still finds its files.
    With ``lock_down`` the connection cannot reach any file outside the
    database and its Parquet folders (``enable_external_access = false``,
    configuration locked), for untrusted SQL; such connections are cursors on
    a locked-down in-memory instance kept per database (``_LockedInstances``),
    because creating a DuckDB instance costs ~20 ms of a dashboard callback's
    300 ms and a cursor ~0.1 ms. Each request still attaches the file anew
    (and detaches it on close), so it sees the latest published state.
    """
    db_path = Path(db_path).resolve()
    if not db_path.exists():
        raise FileNotFoundError(f"{db_path}: no such database (run `evpipe ingest SOURCE --db {db_path}` first)")
    alias = f"evpipe_{os.getpid()}_{next(_alias_counter)}"
    if lock_down:
        con = _LOCKED.instance(db_path, memory_limit).cursor()
    else:
        con = duckdb.connect(":memory:")
        con.execute("set TimeZone = 'UTC'")
        if memory_limit:
            con.execute(f"set memory_limit = '{memory_limit}'")
    try:
        try:
            con.execute(f"attach '{str(db_path).replace(chr(39), chr(39) * 2)}' as {alias} (read_only)")
        except duckdb.IOException as exc:
            raise _held_elsewhere(db_path, exc) or exc from None
        con.execute(f"use {alias}")
        for name in PARQUET_VIEWS:
            con.execute(parquet_view_sql(name, db_path, view_kind="temp"))
    except BaseException:
        con.close()
        raise
    return _Attached(con, alias) if lock_down else con


def _held_elsewhere(db_path: Path, exc: duckdb.IOException) -> DatabaseLocked | None:
    """DatabaseLocked for DuckDB's own lock conflict (another program has the file open read-write), else None.

    evpipe never holds the live file open, but a user's ``duckdb.connect(path)``
    (read-write by default) locks every other process out of it, readers included.
    """
    text = str(exc)
    if "lock" not in text.lower():
        return None
    import re

    m = re.search(r"held in (.+?) \(PID (\d+)\)", text)
    who = f"{m.group(1)}, pid {m.group(2)}" if m else "another process"
    return DatabaseLocked(
        f"{db_path}: another program has the database open for writing ({who}), which locks every other "
        "process out of it; close that connection (readers can use duckdb.connect(path, read_only=True)), then try again"
    )


class _Attached:
    """A cursor on a shared instance that detaches its database when closed (else the instance keeps the file open)."""

    def __init__(self, cursor: duckdb.DuckDBPyConnection, alias: str):
        self._cursor, self._alias = cursor, alias

    def __getattr__(self, name):
        return getattr(self._cursor, name)

    def close(self) -> None:
        try:
            self._cursor.execute("use memory")
            self._cursor.execute(f"detach {self._alias}")
        except duckdb.Error:
            pass
        finally:
            self._cursor.close()


class _LockedInstances:
    """One locked-down in-memory DuckDB instance per (database, memory limit), created on first use."""

    MAX = 16

    def __init__(self):
        self._by_key: dict[tuple[str, str | None], duckdb.DuckDBPyConnection] = {}
        self._lock = threading.Lock()

    def instance(self, db_path: Path, memory_limit: str | None) -> duckdb.DuckDBPyConnection:
        key = (str(db_path), memory_limit)
        with self._lock:
            inst = self._by_key.get(key)
            if inst is None:
                if len(self._by_key) >= self.MAX:  # many databases (tests): forget the oldest; its open cursors keep it alive
                    self._by_key.pop(next(iter(self._by_key)))
                inst = self._by_key[key] = _locked_instance(db_path, memory_limit)
            return inst


def _locked_instance(db_path: Path, memory_limit: str | None) -> duckdb.DuckDBPyConnection:
    from pipeline.store.paths import predictions_dir

    con = duckdb.connect(":memory:")
    # global, not session: a cursor is a new session and inherits only global settings
    con.execute("set global TimeZone = 'UTC'")
    # the file itself (and the WAL name DuckDB checks for) and its Parquet folders, nothing else
    con.execute("set allowed_paths = ?", [[str(db_path), str(db_path) + ".wal"]])
    con.execute("set allowed_directories = ?", [[str(samples_dir(db_path)) + "/", str(predictions_dir(db_path)) + "/"]])
    if memory_limit:
        con.execute(f"set memory_limit = '{memory_limit}'")
    con.execute("set enable_external_access = false")
    con.execute("set lock_configuration = true")
    return con


_LOCKED = _LockedInstances()

"""`evpipe ingest`: files -> clean, derived trips in DuckDB, in published batches.

The flow for one run, in order:

1. take the writer lock; remove what a killed run left behind;
2. list the files, skip those unchanged since the last run (size, mtime,
   digest);
3. for each changed file: read it into contract columns (or quarantine it),
   split it into trips, skip trips whose content hash is already stored,
   clean, derive and summarise the rest, write their samples to Parquet;
4. every ``batch_files`` files or ``batch_samples`` samples, publish the
   batch: one transaction on a private copy of the database, renamed into
   place (``pipeline.store.db``).
"""

from __future__ import annotations

import contextlib
import datetime as dt
import logging
import os
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pipeline import parallel
from pipeline.ingest import listing, native
from pipeline.ingest.hashing import file_digest
from pipeline.ingest.native import QuarantineError
from pipeline.ingest.trips import ProcessedTrip, process_trip, split_trips
from pipeline.parallel import ExecutorConfig, FileTask
from pipeline.store import db as store
from pipeline.store import writes
from pipeline.store.paths import claim_folders, samples_dir

log = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_PARTIAL = 3  # ran to the end, but some files or trips were quarantined
EXIT_LOCKED = 75  # EX_TEMPFAIL: another writer holds the database


class SourceUnavailable(Exception):
    """The source folder cannot be listed this run: exit 1; ``watch`` tries again next round."""


class SourceMissing(SourceUnavailable, FileNotFoundError):
    pass


class SourceUnreadable(SourceUnavailable, PermissionError, ValueError):
    """The source folder exists but this user may not list it.

    A ``ValueError`` as well, so that the command line's one-line report of a bad
    source (it takes ``FileNotFoundError`` and ``ValueError``) covers it: a traceback
    ended such a run.
    """


@dataclass
class FileResult:
    path: str
    digest: str | None
    size_bytes: int
    mtime_ns: int
    status: str  # ingested | quarantined
    rows_in: int = 0
    rows_rejected: int = 0
    trips: list[ProcessedTrip] = field(default_factory=list)
    quarantine: list[dict] = field(default_factory=list)
    message: str = ""
    trips_unread: int = 0  # trips of the file none of whose rows the reader could use (in quarantine, not in trips)

    @property
    def rows_stored(self) -> int:
        return sum(t.n_samples for t in self.trips if t.stored)

    @property
    def rows_unchanged(self) -> int:
        return sum(t.n_rows_in for t in self.trips if t.status == "unchanged")


@dataclass
class RunSummary:
    run_id: int
    files_seen: int = 0
    files_ingested: int = 0
    files_unchanged: int = 0
    files_quarantined: int = 0
    trips_new: int = 0
    trips_replaced: int = 0
    trips_unchanged: int = 0
    trips_rejected: int = 0
    rows_in: int = 0
    rows_stored: int = 0
    rows_unchanged: int = 0
    rows_rejected: int = 0
    samples_repaired: int = 0
    files_still_quarantined: int = 0  # unchanged since an earlier run quarantined them
    files_removed: int = 0  # read by an earlier run, gone from the folder now
    files_unread: int = 0  # with no log found: files in the folder that no reader of this --source reads
    trips_in_two_files: int = 0  # trips two files of this run held with other content: one version kept
    rows_superseded: int = 0  # stored by this run from an earlier file, then replaced by a later file's version
    unlisted: list[listing.Unlisted] = field(default_factory=list)  # folders under the source this user could not list
    messages: list[str] = field(default_factory=list)
    off_rate_trips: list[tuple[str, float]] = field(default_factory=list)  # (trip key, Hz) outside the contract's rates

    @property
    def exit_code(self) -> int:
        # a broken file left as it is keeps the run partial: a scheduler watching the status
        # must not see it vanish after the first run
        if self.files_seen == 0 and self.files_unread:
            return EXIT_FAILED  # files are there but none is read: a misconfigured job, which cron must hear of
        # a trip in two files breaks the contract and loses one file's rows, and a folder that could
        # not be listed hides files the run may have missed: partial, as a quarantined file
        partial = self.files_quarantined or self.trips_rejected or self.files_still_quarantined or self.trips_in_two_files or self.unlisted
        return EXIT_PARTIAL if partial else EXIT_OK

    def add(self, fr: FileResult) -> None:
        self.rows_in += fr.rows_in
        if fr.status == "quarantined":
            self.files_quarantined += 1
            self.rows_rejected += fr.rows_in
            return
        self.files_ingested += 1
        self.rows_stored += fr.rows_stored
        self.rows_unchanged += fr.rows_unchanged
        self.rows_rejected += fr.rows_rejected
        self.trips_rejected += fr.trips_unread
        for t in fr.trips:
            setattr(self, f"trips_{t.status}", getattr(self, f"trips_{t.status}") + 1)
            self.samples_repaired += sum(e.n_samples for e in t.events if e.action == "repaired")
            if any(e.rule == "sample_rate_outside_contract" for e in t.events) and t.summary:
                self.off_rate_trips.append((f"{t.vehicle_id}/{t.trip_id}", float(t.summary.get("sample_rate_hz") or float("nan"))))


def _reader(source: str):
    """(discover, read_file, read_vehicles) for a source name."""
    if source == "native":
        return native.discover, native.read_file, native.read_vehicles
    from pipeline.ingest.adapters import AdapterError, get_adapter

    adapter = get_adapter(source)

    def read_file(path: Path):
        try:
            frame = adapter.read_file(path)
        except AdapterError as exc:
            raise QuarantineError(path, "adapter_error", str(exc)) from exc
        return native.to_contract(frame, path)

    def read_vehicles(directory: Path):
        return adapter.read_vehicles(directory), []

    return adapter.discover, read_file, read_vehicles


def _process_file(path: Path, read_file, known: dict[tuple[str, str], str], task: FileTask) -> FileResult:
    fr = FileResult(str(path), task.digest, task.size_bytes, task.mtime_ns, "ingested")
    try:
        try:
            frame, rejects = read_file(path)
        except QuarantineError:
            raise
        except Exception as exc:  # a reader bug on one file must not stop the batch: quarantined, named
            log.exception("%s: the reader failed", path)
            raise QuarantineError(path, "reader_error", f"{type(exc).__name__}: {exc}".splitlines()[0][:500]) from exc
    except QuarantineError as exc:
        fr.status = "quarantined"
        fr.message = f"{exc.rule}: {exc.reason}"
        fr.rows_in = _count_rows(path)
        # where the file says which trips it held, each is named, so a query by trip finds it;
        # rows without a key (or a cut last line, or all rows when no trip is known) go unnamed
        rest = fr.rows_in - sum(n for _, _, n in exc.trips)
        for v, t, n in [*exc.trips, *([(None, None, rest)] if rest > 0 or not exc.trips else [])]:
            fr.quarantine.append({"vehicle_id": v, "trip_id": t, "rule": exc.rule, "reason": exc.reason, "n_rows": n})
        return fr
    fr.rows_in = frame.height + rejects.n_dropped
    fr.message = "; ".join(rejects.notes)
    # Rows without a trip key cannot belong to any trip: counted on the file.
    # The trips' keys are those of the partition (the reader leaves no null key).
    parts = split_trips(frame)
    keys = {(vehicle_id, trip_id) for vehicle_id, trip_id, _ in parts}
    orphans = {k: n for k, n in rejects.dropped.items() if k[:2] not in keys}
    fr.trips_unread = len({(v, t) for v, t, rule in orphans if rule != "bad_row:missing_key"})
    for (v, t, rule), n in orphans.items():  # the trip kept no row: quarantined under the key it had, with the reader's rule
        known_key = rule != "bad_row:missing_key"
        fr.quarantine.append(
            {"vehicle_id": v if known_key else None, "trip_id": t if known_key else None, "rule": "bad_row", "reason": f"{n} rows: {rejects.details.get(rule, rule)}", "n_rows": n}
        )
    fr.rows_rejected += sum(orphans.values())
    if not parts:
        # not one row belongs to a trip: the file as a whole is unusable, and a scheduler must
        # hear of it (exit 3), not find an "ingested" file that stored nothing
        fr.status = "quarantined"
        reasons = "; ".join(f"{n} rows: {rejects.details.get(rule, rule)}" for (_, _, rule), n in orphans.items())
        fr.message = f"no_usable_rows: every row is a bad_row ({reasons or 'no data rows'})"
        return fr
    for vehicle_id, trip_id, rows in parts:
        pt = process_trip(vehicle_id, trip_id, rows, known.get((vehicle_id, trip_id)), rejects)
        fr.trips.append(pt)
        if pt.status == "rejected":
            fr.rows_rejected += pt.n_rows_in
            fr.quarantine.append({"vehicle_id": vehicle_id, "trip_id": trip_id, "rule": pt.reject_rule, "reason": pt.reject_reason, "n_rows": pt.n_rows_in})
        elif pt.stored:
            fr.rows_rejected += pt.n_rows_in - pt.n_samples
            known[(vehicle_id, trip_id)] = pt.content_hash
    return fr


def process_file_task(task: FileTask, source: str, known: dict[tuple[str, str], str], samples_folder: Path) -> FileResult:
    """The per-file stages, as run by any executor: read, process every trip, write its samples Parquet.

    The samples frames are released once written, so a result is small
    (summaries and events) and can travel back from a worker process.
    ``known`` is the stored trips' content hashes; an executor other than
    ``local`` works on a snapshot of it, reconciled by ``_reconcile``.
    """
    _, read_file, _ = _reader(source)
    fr = _process_file(Path(task.path), read_file, known, task)
    for t in fr.trips:
        if t.samples is not None:
            t.summary["samples_file"] = writes.write_trip_samples(samples_folder, t)
            t.samples = None
    return fr


def _reconcile(fr: FileResult, known: dict[tuple[str, str], str], task: FileTask, source: str, samples_folder: Path) -> FileResult:
    """Give a result processed against a snapshot of ``known`` the statuses a file-by-file run gives.

    A trip an earlier file of this run already stored with the same content is
    unchanged (its Parquet file is content-addressed, so the one written is
    the same file); one stored with other content is replaced. The rare file
    whose worker skipped a trip an earlier file of this run changed is
    processed again here, against the current ``known``.
    """
    if any(t.status == "unchanged" and known.get((t.vehicle_id, t.trip_id)) != t.content_hash for t in fr.trips):
        return process_file_task(task, source, known, samples_folder)
    for t in fr.trips:
        if not t.stored:
            continue
        key = (t.vehicle_id, t.trip_id)
        prev = known.get(key)
        if prev == t.content_hash:
            fr.rows_rejected -= t.n_rows_in - t.n_samples
            t.status, t.summary, t.events, t.n_samples = "unchanged", None, [], 0
            continue
        t.status = "replaced" if prev is not None else "new"
        known[key] = t.content_hash
    return fr


def _unread_files(folder: Path) -> list[Path]:
    """Files under ``folder`` a reader could have meant to read: not hidden, not a vehicle table."""
    if not folder.is_dir():
        return []
    return [p for p in listing.walk(folder).files if p.name.lower() not in native.VEHICLE_TABLE_NAMES]


def _check_source(source_dir: Path) -> None:
    """Raise ``SourceMissing`` or ``SourceUnreadable`` unless ``source_dir`` can be listed."""
    try:
        if not os.path.isdir(source_dir):
            os.stat(source_dir)  # a single file as the source: there, or not
            return
        os.scandir(source_dir).close()
    except FileNotFoundError:
        raise SourceMissing(f"{source_dir}: no such file or directory") from None
    except OSError as exc:
        raise SourceUnreadable(f"{source_dir}: the source folder cannot be read by this user ({_user()}): {listing.os_error_reason(exc)}") from None


def _user() -> str:
    import pwd

    try:
        return pwd.getpwuid(os.geteuid()).pw_name
    except KeyError:
        return f"uid {os.geteuid()}"


def _known_gone(path: str, unlisted: tuple[str, ...]) -> bool:
    """``path`` is not on the disk: not under a folder that could not be listed, and stat says "no such file".

    ``os.path.exists`` is also False for a file in a folder this user may not search, which
    marked such files removed (a trial's run did, for every file of an unreadable vehicle folder).
    """
    if any(path == u or path.startswith(u + os.sep) for u in unlisted):
        return False
    try:
        os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return True
    except OSError:
        return False  # there, as far as anyone can tell (permission denied, an I/O error)
    return False


def _unreadable_file(path: Path, size_bytes: int, mtime_ns: int, exc: OSError) -> FileResult:
    """A file that cannot be opened (permissions, an I/O error): quarantined as ``file_unreadable``, with no digest.

    No digest marks it for the next run to try again although its size and mtime stay
    (a ``chmod`` that lets the job read it changes neither).
    """
    reason = f"cannot open the file: {listing.os_error_reason(exc)} (as user {_user()})"
    q = {"vehicle_id": None, "trip_id": None, "rule": "file_unreadable", "reason": reason, "n_rows": None}
    return FileResult(str(path), None, size_bytes, mtime_ns, "quarantined", quarantine=[q], message=f"file_unreadable: {reason}")


def _unlisted_entry(u: listing.Unlisted) -> FileResult:
    """A folder that could not be listed, recorded where a quarantined file is (quarantine, ingested_files, source_files).

    Not counted as a quarantined file (``RunSummary.unlisted`` makes the run partial); its
    ``source_files`` row, with no digest, is marked removed once the folder lists again.
    """
    who = "" if u.rule == "symlink_broken" else f" (as user {_user()})"
    reason = f"{u.reason}{who}: the files under it are not read, nor marked removed"
    q = {"vehicle_id": None, "trip_id": None, "rule": u.rule, "reason": reason, "n_rows": None}
    return FileResult(str(u.path), None, 0, 0, "quarantined", quarantine=[q], message=f"{u.rule}: {reason}")


def _count_rows(path: Path) -> int:
    """Rows of a file that could not be parsed, for the accounting (data lines of a text file)."""
    try:
        name = path.name.lower()
        if name.endswith(".parquet"):
            import pyarrow.parquet as pq

            return int(pq.ParquetFile(path).metadata.num_rows)
        import gzip

        opener = gzip.open if name.endswith(".gz") else open
        with opener(path, "rb") as fh:
            return max(sum(1 for _ in fh) - 1, 0)
    except Exception:
        return 0


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.done, self.t0 = total, enabled and total > 1, 0, time.monotonic()

    def step(self, label: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / self.total)
        rate = self.done / max(time.monotonic() - self.t0, 1e-9)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} files  {rate:5.1f}/s  {label[-40:]:<40}")
        sys.stderr.flush()
        if self.done == self.total:
            sys.stderr.write("\n")


def ingest(
    source_dir: Path,
    db_path: Path,
    source: str = "native",
    lock_timeout_s: float = 0.0,
    batch_files: int = 200,
    batch_samples: int = 2_000_000,
    progress: bool | None = None,
    on_batch: Callable[[int], None] | None = None,
    executor: ExecutorConfig = ExecutorConfig(),  # noqa: B008 - frozen, safe as default
    retry_quarantined: bool = False,
) -> RunSummary:
    """Ingest every new or changed file under ``source_dir`` into ``db_path``.

    ``executor`` says where the per-file stages run (``pipeline.parallel``);
    every executor gives the same database. A quarantined file is read again
    only when it changes, or with ``retry_quarantined`` (after an upgrade of
    the readers, say).

    Raises ``store.DatabaseLocked`` when another writer holds the database,
    ``SourceMissing`` (a ``FileNotFoundError``) when ``source_dir`` does not exist,
    ``SourceUnreadable`` when this user may not list it, ``ValueError`` for a ``db_path``
    that cannot be a database (a directory; a name whose folders another database file
    owns, ``store.paths.FolderTaken``) and ``IngestFailed`` when the environment fails the
    run (disk full, no permission, a worker lost). A folder below the source that cannot be
    listed, or a file that cannot be opened, is quarantined and the run goes on.
    """
    # absolute, so that a file is one row of source_files however the folder was named (a
    # relative path from another working directory re-read every file as new)
    source_dir = Path(os.path.abspath(source_dir))
    # the real file, once: workers elsewhere get an absolute samples folder, and a publish
    # replaces the file a symlink points at, not the link
    db_path = Path(db_path).resolve()
    _check_source(source_dir)
    discover, _, read_vehicles = _reader(source)
    progress = sys.stderr.isatty() if progress is None else progress
    failures = _NamedFailures(db_path)
    with failures:  # before the lock, so that a refused --db leaves no <name>.lock behind
        _check_database_file(db_path)
        claim_folders(db_path, create=True)
    with failures, store.writer_lock(db_path, lock_timeout_s):
        store.cleanup_stale_temporaries(db_path)
        state = writes.load_state(db_path)
        removed = writes.remove_orphan_samples(db_path, state)
        if removed:
            log.info("removed %d unreferenced sample files", removed)
        run_id = failures.run_id = state.next_run_id
        summary = RunSummary(run_id)
        if state.missing_samples:
            keys = ", ".join(f"{v}/{t}" for v, t in state.missing_samples[:5]) + (", ..." if len(state.missing_samples) > 5 else "")
            note = f"samples_file_missing: {_n(len(state.missing_samples), 'trip')} had no samples file ({keys}): read again from {'its' if len(state.missing_samples) == 1 else 'their'} log files where they are still there"
            log.warning("%s", note)
            summary.messages.append(note)
        started = dt.datetime.now(dt.UTC)
        # what could not be listed (a folder this user may not read) and the paths walked once for
        # two (symlinks); discover lists the same tree, for its own kind of file
        tree = listing.walk(source_dir)
        if any(u.path == source_dir for u in tree.unlisted):  # since _check_source
            raise SourceUnreadable(f"{source_dir}: the source folder cannot be read by this user ({_user()})")
        summary.unlisted = tree.unlisted
        for note in tree.notes:
            log.warning("%s", note)
        summary.messages += tree.notes
        files = discover(source_dir)
        summary.files_seen = len(files)
        # files of this folder that an earlier run read and that are gone now: marked removed
        # (their trips stay), so that source_files says what is there and a deleted broken file
        # is no longer listed as quarantined
        present = {str(p) for p in files}
        root_prefix = str(source_dir) + os.sep
        unlisted = tuple(str(u.path) for u in tree.unlisted)
        # (gone from the disk, not merely unread by this --source: another reader may list other files;
        # nor merely out of sight: a file under a folder that could not be listed is not known to be gone)
        gone = [p for p in state.files if p not in present and p not in state.removed_files and (p == str(source_dir) or p.startswith(root_prefix)) and _known_gone(p, unlisted)]
        # a folder an earlier run could not list (quarantined, no digest) that lists now: no longer a problem
        relisted = [p for p in state.quarantined_files if state.files[p][2] is None and p not in gone and p not in unlisted and os.path.isdir(p) and p.startswith(root_prefix)]
        if not files:
            summary.files_unread = len(_unread_files(source_dir))
        vehicles, warnings = read_vehicles(source_dir)
        summary.messages += warnings

        batch: list[FileResult] = []
        # unchanged files whose mtime moved, with the status they keep; removed files
        touched: list[tuple[str, int, int, str, str]] = [(p, *state.files[p][:3], "removed") for p in [*gone, *relisted]]
        summary.files_removed = len(gone)
        # the folders that could not be listed and the files that could not be opened, published with the first batch
        batch.extend(_unlisted_entry(u) for u in tree.unlisted)
        batch_n = 0
        first = True
        bar = _Progress(len(files), progress)

        def flush(final: bool) -> None:
            nonlocal batch, touched, first, batch_n
            with store.publish(db_path) as con:
                writes.write_batch(
                    con,
                    run_id=run_id,
                    started=started,
                    source=source,
                    root=str(source_dir),
                    results=batch,
                    touched=touched,
                    vehicles=vehicles if first else None,
                    summary=summary,
                    final=final,
                )
                if final:
                    for f, v, t in writes.remove_trips_gone_from_files(con, run_id, reread, seen):
                        note = f"{f}: trip_gone_from_file: {v}/{t} is no longer in this file: removed from trips"
                        log.warning("%s", note)
                        summary.messages.append(note)
            first = False
            batch_n += 1
            batch, touched = [], []
            if on_batch:
                on_batch(batch_n)

        samples_folder = samples_dir(db_path)
        tasks: list[FileTask] = []
        for path in files:
            try:
                stat = path.stat()
            except FileNotFoundError:  # deleted since it was listed: the next run marks it removed
                bar.step(path.name)
                continue
            except OSError as exc:
                summary.add(fr := _unreadable_file(path, 0, 0, exc))
                batch.append(fr)
                bar.step(path.name)
                continue
            prev = state.files.get(str(path))
            still_quarantined = str(path) in state.quarantined_files
            same = prev is not None and prev[0] == stat.st_size and prev[1] == stat.st_mtime_ns
            # quarantined by another reader (ingest's own hint: "pass --source bmw-i3-tum"): this one may read it
            other_reader = still_quarantined and state.read_with.get(str(path), source) != source
            # a file no earlier run could open (no digest) is tried again: a chmod leaves its size and mtime
            again = (still_quarantined and (retry_quarantined or other_reader or prev[2] is None)) or str(path) in state.removed_files  # a removed file back: read afresh
            if same and not again:
                summary.files_unchanged += 1
                summary.files_still_quarantined += still_quarantined
                bar.step(path.name)
                continue
            try:
                digest = file_digest(path)
            except FileNotFoundError:
                bar.step(path.name)
                continue
            except OSError as exc:  # one file this user may not read must not stop the batch (it did, with a traceback)
                if same and prev[2] is None:  # as unreadable as at the last run: still quarantined
                    summary.files_unchanged += 1
                    summary.files_still_quarantined += 1
                else:
                    summary.add(fr := _unreadable_file(path, stat.st_size, stat.st_mtime_ns, exc))
                    batch.append(fr)
                bar.step(path.name)
                continue
            if again:
                tasks.append(FileTask(str(path), stat.st_size, stat.st_mtime_ns, digest))
                continue
            if prev and prev[2] == digest:
                summary.files_unchanged += 1
                summary.files_still_quarantined += still_quarantined
                touched.append((str(path), stat.st_size, stat.st_mtime_ns, digest, "quarantined" if still_quarantined else "unchanged"))
                bar.step(path.name)
                continue
            tasks.append(FileTask(str(path), stat.st_size, stat.st_mtime_ns, digest))
        for fr in batch:  # the folders and files that could not be read, so far the batch's only entries
            log.warning("%s", f"{fr.path}: quarantined: {fr.message}")

        pending_samples = 0
        stored_by: dict[tuple[str, str], tuple[str, int]] = {}  # trip -> (file of this run that stored it, samples stored)
        reread: dict[str, set[tuple[str, str]]] = {}  # file read this run -> the trips it holds now
        seen: set[tuple[str, str]] = set()  # every trip a file of this run holds, however it fared
        executor = executor.resolved(len(tasks))
        if len(tasks):
            log.info("%d changed files on the %s executor%s", len(tasks), executor.kind, f" ({executor.n_workers} workers)" if executor.kind != "local" else "")
        snapshot = dict(state.trips) if executor.kind != "local" else state.trips
        for task, fr in zip(tasks, parallel.ordered_map(process_file_task, tasks, executor, source, snapshot, samples_folder), strict=True):
            if executor.kind != "local":
                fr = _reconcile(fr, state.trips, task, source, samples_folder)
            for t in fr.trips:
                # the contract keeps a trip in one file: two files of one run with different
                # content for it leave only the later one, which must not pass unremarked
                if t.status in ("new", "replaced"):
                    other, n_other = stored_by.get((t.vehicle_id, t.trip_id), (None, 0))
                    if other is not None and other != task.path:
                        note = (
                            f"trip_in_two_files: {t.vehicle_id}/{t.trip_id} also in {other} with other content; this file's version "
                            f"({t.n_samples} samples) is kept, that file's {n_other} replaced (the contract keeps a trip in one file)"
                        )
                        fr.message = f"{fr.message}; {note}" if fr.message else note
                        log.warning("%s", f"{task.path}: {note}")
                        summary.trips_in_two_files += 1
                        summary.rows_superseded += n_other
                    stored_by[(t.vehicle_id, t.trip_id)] = (task.path, t.n_samples)
            summary.add(fr)
            held = {(t.vehicle_id, t.trip_id) for t in fr.trips} | {(q["vehicle_id"], q["trip_id"]) for q in fr.quarantine if q["trip_id"] is not None}
            seen |= held
            # a file that cannot be read, or was cut short, says nothing of the trips it lacks
            if fr.status != "quarantined" and "file_truncated" not in fr.message:
                reread[fr.path] = held
            if fr.status == "quarantined":
                log.warning("%s", f"{task.path}: quarantined: {fr.message}")
            for q in fr.quarantine:
                if q["trip_id"] is not None:
                    log.warning("%s", f"{task.path}: trip {q['vehicle_id']}/{q['trip_id']}: {q['rule']}: {q['reason']}")
                elif fr.status != "quarantined":
                    log.warning("%s", f"{task.path}: {q['rule']}: {q['reason']} (dropped; no trip to file them under)")
            batch.append(fr)
            pending_samples += fr.rows_stored
            bar.step(Path(task.path).name)
            if len(batch) >= batch_files or pending_samples >= batch_samples:
                flush(final=False)
                pending_samples = 0
        flush(final=True)
    return summary


class IngestFailed(Exception):
    """The environment failed the run (disk full, no permission, a worker lost): one line, naming what and where."""


def _check_database_file(db_path: Path) -> None:
    """Refuse a ``--db`` that cannot be a database file, before anything is created beside it."""
    if db_path.is_dir():
        raise ValueError(f"{db_path}: is a directory, not a database file; pass a file name, e.g. --db {db_path / 'fleet.duckdb'}")
    folder = next((p for p in db_path.parents if p.exists()), None)
    if folder is not None and not folder.is_dir():
        raise ValueError(f"{db_path}: {folder} is a file, not a folder")
    if folder is not None and not os.access(folder, os.W_OK | os.X_OK):
        raise IngestFailed(f"{db_path}: cannot write in the folder {folder} (permission denied); the writer creates the database, its lock and its folders there")


def failure_message(exc: BaseException, db_path: Path, writing: str | None = None) -> str | None:
    """One line for an environment failure of a run; None for anything else (a bug, whose traceback is wanted).

    ``writing`` names what the command writes with polars, whose errors do not
    name the file: the samples for an ingest, the predictions for a fit.
    """
    from concurrent.futures import CancelledError
    from concurrent.futures.process import BrokenProcessPool

    if isinstance(exc, BrokenProcessPool):
        return f"{db_path}: a worker process of the pool ended abruptly (killed, or out of memory?); the batches published before it are kept; run again"
    if type(exc).__module__.startswith("distributed") or isinstance(exc, CancelledError):
        return f"{db_path}: the Dask cluster failed during the run (scheduler or worker lost: {type(exc).__name__}); the batches published before it are kept; run again"
    if isinstance(exc, FileNotFoundError):
        return None  # said as it is by the CLI
    if isinstance(exc, OSError):
        return f"{db_path}: {exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else "") + (f" -> {exc.filename2}" if exc.filename2 else "")
    # DuckDB and polars wrap the system's error in their own: 'Could not write file "<path>": File
    # too large' (DuckDB names the file), '... No space left on device (os error 28)' (polars does not)
    text = str(exc)
    if m := re.search(r'Could not \w+ file "[^"]*": [^\n]+', text):
        return f"{db_path}: {m.group(0)}"
    if m := re.search(r"\(os error (\d+)\)", text):
        return f"{db_path}: cannot write {writing or f'its samples ({samples_dir(db_path)})'}: {os.strerror(int(m.group(1)))}"
    if text.startswith("IO Error"):
        return f"{db_path}: {text.splitlines()[0]}"
    return None


class _NamedFailures:
    """Turns an environment failure inside its block into ``IngestFailed``; a run already listed is marked failed.

    A published batch lists the run as ``running``; a later run would relabel
    it ``interrupted``, but the cause is known here. The mark costs one publish
    and is given up if it fails too (on a full disk, say).
    """

    def __init__(self, db_path: Path):
        self.db_path, self.run_id = db_path, None

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if exc is None or not isinstance(exc, Exception) or isinstance(exc, (store.DatabaseLocked, IngestFailed)):
            return False
        if self.run_id is not None:
            _mark_failed(self.db_path, self.run_id)
        message = failure_message(exc, self.db_path)
        if message is None:
            return False
        log.debug("%s", message, exc_info=exc)
        raise IngestFailed(message) from exc


def _mark_failed(db_path: Path, run_id: int) -> None:
    with contextlib.suppress(Exception):
        con = store.connect_readonly(db_path)
        try:
            listed = con.execute("select count(*) from ingestion_runs where run_id = ? and status = 'running'", [run_id]).fetchone()[0]
        finally:
            con.close()
        if listed:
            with store.writer_lock(db_path), store.publish(db_path) as wcon:
                wcon.execute("update ingestion_runs set status = 'failed', finished_at = now() where run_id = ?", [run_id])


def watch(
    source_dir: Path,
    db_path: Path,
    every_s: float,
    source: str = "native",
    lock_timeout_s: float = 0.0,
    max_runs: int | None = None,
    report=print,
    executor: ExecutorConfig = ExecutorConfig(),  # noqa: B008 - frozen, safe as default
    batch_files: int = 200,
    retry_quarantined: bool = False,
) -> int:
    """Run ``ingest`` every ``every_s`` seconds until interrupted (for hosts without cron or systemd).

    Returns the exit status of the last round, as a single ``ingest`` would give it (0, 3, or
    75 when the round was skipped because another writer held the lock, 1 when the source
    folder was missing or could not be read or the environment failed the round, a full disk
    say: the rounds go on).
    """
    n, code = 0, EXIT_OK
    while max_runs is None or n < max_runs:
        t0 = time.monotonic()
        try:
            s = ingest(source_dir, db_path, source=source, lock_timeout_s=lock_timeout_s, progress=False, executor=executor, batch_files=batch_files, retry_quarantined=retry_quarantined)
            report(format_summary(s, db_path))
            code = s.exit_code
        except store.DatabaseLocked as exc:
            report(f"skipped this round: {exc}")
            code = EXIT_LOCKED
        except SourceUnavailable as exc:  # a share unmounted for a while: the next round may find it (this one ended the watch)
            report(f"skipped this round: {exc}; trying again in {every_s:g} s")
            code = EXIT_FAILED
        except IngestFailed as exc:  # a full disk, a lost worker: what failed is published no further, the next round may pass
            report(f"this round failed: {exc}; trying again in {every_s:g} s")
            code = EXIT_FAILED
        n += 1
        if max_runs is not None and n >= max_runs:
            break
        time.sleep(max(0.0, every_s - (time.monotonic() - t0)))
    return code


def _n(k: int, noun: str) -> str:
    return f"{k} {noun}" + ("" if k == 1 else "s")


def format_summary(s: RunSummary, db_path: Path) -> str:
    lines = [
        f"ingestion run {s.run_id} into {db_path}",
        f"  files   {s.files_seen} seen, {s.files_ingested} ingested, {s.files_unchanged} unchanged, {s.files_quarantined} quarantined",
        f"  trips   {s.trips_new} new, {s.trips_replaced} replaced, {s.trips_unchanged} unchanged, {s.trips_rejected} rejected",
        f"  samples {s.rows_in} rows read: {s.rows_stored} stored, {s.rows_unchanged} already stored, {s.rows_rejected} rejected; {s.samples_repaired} repaired",
    ]
    if s.trips_in_two_files:
        lines.append(
            f"  split   {_n(s.trips_in_two_files, 'trip')} in two files of this run with other content: the later file's version kept, "
            f"{s.rows_superseded} samples stored from the earlier one replaced (see trip_in_two_files in ingested_files.message)"
        )
    if s.files_removed:
        lines.append(f"  removed {_n(s.files_removed, 'file')} read by an earlier run {'is' if s.files_removed == 1 else 'are'} no longer in the folder (their trips stay; source_files marks {'it' if s.files_removed == 1 else 'them'} removed)")
    for u in s.unlisted:
        lines.append(f"  unread  {u.path}: {u.rule}: {u.reason}; the files under it are not read, nor marked removed")
    if s.files_still_quarantined:
        lines.append(f"  still   {_n(s.files_still_quarantined, 'file')} quarantined by an earlier run and unchanged since (fix or remove {'it' if s.files_still_quarantined == 1 else 'them'})")
    lines += [f"  note: {m}" for m in s.messages]
    if s.off_rate_trips:
        distinct = sorted({round(hz, 2) for _, hz in s.off_rate_trips})
        rates = [f"{hz:.2f} Hz" for hz in distinct[:3]] + (["..."] if len(distinct) > 3 else [])
        first = ", ".join(k for k, _ in s.off_rate_trips[:3]) + (", ..." if len(s.off_rate_trips) > 3 else "")
        lines.append(
            f"  note: {_n(len(s.off_rate_trips), 'trip')} logged outside the contract's 1-10 Hz ({', '.join(rates)}: {first}); stored, "
            "with the rule sample_rate_outside_contract in cleaning_events"
        )
    if s.files_still_quarantined:
        lines.append(f"  see: evpipe sql --db {db_path} \"select source_file, last_run_id from source_files where status = 'quarantined'\"")
    if s.files_quarantined or s.trips_rejected or s.unlisted:
        lines.append(f"  see: evpipe sql --db {db_path} \"select * from quarantine where run_id = {s.run_id}\"")
    return "\n".join(lines)

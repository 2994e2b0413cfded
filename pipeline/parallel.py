"""Where the per-file work of `evpipe ingest` runs: in-process, a local process pool, or Dask.

The per-file work (read, split, hash, clean, derive, summarise, write the
trip's samples Parquet) is independent from file to file; only publishing
the database is serial. So an executor is just an ordered map of
``process_file_task`` over the changed files, with a bounded number in
flight so memory stays flat however many files a run has:

- ``auto`` (the default): ``processes`` when the run has at least
  ``AUTO_MIN_FILES`` changed files and the machine more than one core,
  else ``local``;
- ``local``: one process, file after file (no start-up cost);
- ``processes``: ``concurrent.futures.ProcessPoolExecutor`` with ``workers``
  processes on this machine;
- ``dask``: a ``dask.distributed`` cluster at ``scheduler`` (``tcp://host:8786``),
  or a ``LocalCluster`` of ``workers`` processes when no address is given.
  Workers write samples Parquet straight into the database's samples folder,
  so on a real cluster that folder must be on a file system every worker
  mounts at the same path (NFS, Lustre, a shared volume).

Results come back in file order whatever the executor, and
``pipeline.run`` reconciles them with the trips earlier files of the same
run stored, so every executor produces the same database.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass

EXECUTORS = ("auto", "local", "processes", "dask")

AUTO_MIN_FILES = 400
"""Changed files from which ``auto`` starts a process pool. Spawning a worker (interpreter,
polars, numpy, scipy) costs about 1.5 s and a file 20-40 ms in-process, so a pool pays
only on runs of tens of seconds; on 2 cores it then ingests about 1.3x faster
(docs/benchmarks_last_run.md, 50 M samples: 940 s local, 705 s processes)."""


@dataclass(frozen=True)
class ExecutorConfig:
    """How to run the per-file stages: ``kind`` in EXECUTORS; ``workers`` processes; Dask ``scheduler`` address."""

    kind: str = "auto"
    workers: int | None = None
    scheduler: str | None = None

    def __post_init__(self):
        if self.kind not in EXECUTORS:
            raise ValueError(f"unknown executor {self.kind!r}; choose one of {', '.join(EXECUTORS)}")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers must be at least 1, got {self.workers}")
        if self.scheduler and self.kind != "dask":
            raise ValueError("--scheduler needs --executor dask")

    def resolved(self, n_tasks: int) -> ExecutorConfig:
        """The executor ``auto`` stands for on a run of ``n_tasks`` changed files (others as they are)."""
        if self.kind != "auto":
            return self
        pool = n_tasks >= AUTO_MIN_FILES and self.n_workers > 1
        return ExecutorConfig("processes" if pool else "local", self.workers)

    @property
    def n_workers(self) -> int:
        return self.workers or max(1, len(os.sched_getaffinity(0)))


@dataclass(frozen=True)
class FileTask:
    """One changed file to process (everything a worker needs, picklable)."""

    path: str
    size_bytes: int
    mtime_ns: int
    digest: str


def ordered_map(fn, tasks: Sequence, config: ExecutorConfig, *args) -> Iterator:
    """``fn(task, *args)`` for every task, yielded in task order, at most 2 x workers in flight."""
    config = config.resolved(len(tasks))
    if config.kind == "local":
        for task in tasks:
            yield fn(task, *args)
        return
    with _pool(config, args) as (submit, result):
        window = 2 * config.n_workers
        pending: deque = deque()
        for task in tasks:
            pending.append(submit(fn, task))
            if len(pending) >= window:
                yield result(pending.popleft())
        while pending:
            yield result(pending.popleft())


def _worker_polars_threads(config: ExecutorConfig) -> str:
    """Polars threads per worker process: the user's ``POLARS_MAX_THREADS``, else its share of the cores.

    With a full pool per worker, n workers run n^2 threads, whose spin-waits cost more than
    they give on files of a few thousand rows.
    """
    return os.environ.get("POLARS_MAX_THREADS", str(max(1, len(os.sched_getaffinity(0)) // config.n_workers)))


@contextmanager
def _environ(name: str, value: str):
    """``os.environ[name] = value`` inside the block (inherited by processes started in it)."""
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


def _identity(x):
    return x


@contextmanager
def _pool(config: ExecutorConfig, args: tuple):
    if config.kind == "processes":
        # spawn, not fork: polars and DuckDB thread pools do not survive a fork (the children hang).
        # Set for the pool's whole life, as workers are spawned on demand; the parent's own
        # polars pool already exists and does not read it again.
        with _environ("POLARS_MAX_THREADS", _worker_polars_threads(config)):
            pool = ProcessPoolExecutor(max_workers=config.n_workers, mp_context=multiprocessing.get_context("spawn"))
            # all workers start with the first task, not one per task: a worker spawned while the
            # pool's manager thread handles a dead one changes the dict that thread iterates, and
            # CPython 3.11 then prints a RuntimeError traceback beside the run's one-line message
            # (seen on CI; the race of bpo-43498). Private, so only where it exists.
            if hasattr(pool, "_safe_to_dynamically_spawn_children"):
                pool._safe_to_dynamically_spawn_children = False
            try:
                yield (lambda fn, task: pool.submit(fn, task, *args)), (lambda fut: fut.result())
            except BaseException:
                # a pool that broke (a worker killed) or a run that failed: the workers left are
                # killed, not waited for; shutdown(wait=True) joined an idle worker of a broken
                # pool for ever (an ingest hung 10 minutes after one worker was SIGKILLed)
                for proc in list((getattr(pool, "_processes", None) or {}).values()):
                    proc.kill()
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown(wait=True)
        return
    from distributed import Client, LocalCluster

    # distributed's INFO lines (workers starting, the cluster's address) would fill a cron log, and
    # a scheduler lost mid-run logs 60 lines of tracebacks before the one-line message the run
    # ends with; they show with -v like the rest (the CLI sets the root level)
    if logging.getLogger().getEffectiveLevel() > logging.INFO:
        for name in ("distributed", "distributed.core", "distributed.client", "distributed.scheduler", "distributed.nanny", "distributed.worker", "distributed.http.proxy"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    cluster = None
    if config.scheduler:
        try:
            client = Client(config.scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"cannot reach the Dask scheduler at {config.scheduler}: {exc}".splitlines()[0]) from None
    else:
        cluster = LocalCluster(
            n_workers=config.n_workers, threads_per_worker=1, processes=True, dashboard_address=None, env={"POLARS_MAX_THREADS": _worker_polars_threads(config)}
        )
        client = Client(cluster)
    try:
        # Large shared arguments (the stored trips' hashes) go to the workers once, as the result
        # of a task rather than scattered: scattered data on a worker that dies "can't be
        # recovered", and every task of the run failed with it (a trial killed the one worker
        # holding it: a raw FutureCancelledError, nothing ingested), while a task's result is
        # computed again from the spec the scheduler keeps.
        shared = [client.submit(_identity, a, pure=False) if isinstance(a, dict) else a for a in args]
        yield (lambda fn, task: client.submit(fn, task, *shared, pure=False)), (lambda fut: fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

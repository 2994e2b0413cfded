"""Concurrent use with real processes: two writers at once; readers in a loop during an ingestion run.

Facts behind the design are in ``../shared/guides/stack.md`` ("DuckDB and
concurrent use"): the writer publishes whole states by ``os.replace``,
readers ATTACH the live file READ_ONLY per request. These tests check the
result from outside: every reader sees a state some completed batch
produced, never an error, and states only move forward.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

from dashboards import ids
from pipeline import run
from pipeline.store.query import run_query
from tests.reliability.helpers import db_contents, large_fleet, q

EVPIPE = str(Path(sys.executable).parent / "evpipe")
FILES, TRIPS_PER_FILE, ROWS = 24, 2, 300
BATCH_FILES = 2  # so a published batch adds BATCH_FILES * TRIPS_PER_FILE trips
TRIPS_PER_BATCH = BATCH_FILES * TRIPS_PER_FILE


def _ingest_cmd(src: Path, db: Path, *extra: str) -> list[str]:
    return [EVPIPE, "ingest", str(src), "--db", str(db), "--no-progress", *extra]


@pytest.mark.parametrize("lock_timeout", ["0", "300"])
def test_two_ingestion_runs_started_together(tmp_path, lock_timeout):
    """Without a timeout the loser exits 75 with a message (or finds nothing left to do); with one it waits. One run's result either way."""
    src = large_fleet(tmp_path / "logs", n_files=8, trips_per_file=TRIPS_PER_FILE, n_rows=ROWS)
    reference = tmp_path / "reference.duckdb"
    run.ingest(src, reference, progress=False)
    db = tmp_path / "fleet.duckdb"
    procs = [subprocess.Popen(_ingest_cmd(src, db, "--lock-timeout", lock_timeout), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(code for code, _, _ in results)
    assert codes[0] == run.EXIT_OK
    if lock_timeout == "300":
        assert codes == [run.EXIT_OK, run.EXIT_OK]  # the second waited for the lock, then found every file unchanged
    else:
        assert codes[1] in (run.EXIT_OK, run.EXIT_LOCKED)
    for code, _, err in results:
        if code == run.EXIT_LOCKED:
            assert "another evpipe writer holds the lock" in err and "--lock-timeout" in err
            assert "Traceback" not in err
    assert db_contents(db) == db_contents(reference)
    runs = q(db, "select trips_new, files_unchanged from ingestion_runs order by run_id")
    assert runs[0] == (8 * TRIPS_PER_FILE, 0)
    assert all(new == 0 for new, _ in runs[1:])  # a run after the first adds nothing


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_http(url: str, timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            time.sleep(0.1)
    raise TimeoutError(url)


def _overview_request(base: str) -> dict:
    """The overview page's callback request (inputs: all vehicles, no dates), built from the app's own dependency list."""
    with urllib.request.urlopen(base + "/_dash-dependencies", timeout=10) as r:
        deps = json.load(r)
    # the callback that draws the KPI cards (another one keeps the filter for the next page)
    dep = next(d for d in deps if ids.OVERVIEW_KPIS in d["output"] and any(i["id"] == ids.OVERVIEW_VEHICLE and i["property"] == "value" for i in d["inputs"]))
    out = dep["output"]
    if out.startswith(".."):
        outputs = [dict(zip(("id", "property"), o.rsplit(".", 1), strict=True)) for o in out.strip(".").split("...")]
    else:
        outputs = dict(zip(("id", "property"), out.rsplit(".", 1), strict=True))
    values = {(ids.OVERVIEW_VEHICLE, "value"): ""}
    inputs = [{"id": i["id"], "property": i["property"], "value": values.get((i["id"], i["property"]))} for i in dep["inputs"]]
    return {"output": out, "outputs": outputs, "inputs": inputs, "changedPropIds": [f"{ids.OVERVIEW_VEHICLE}.value"], "state": []}


def _kpi_trips(node) -> int | None:
    """The number under the 'trips' label of the KPI cards in a callback response, if present."""
    if isinstance(node, dict):
        kids = node.get("props", {}).get("children") if "props" in node else None
        if isinstance(kids, list) and len(kids) == 2 and all(isinstance(k, dict) for k in kids):
            label = kids[0].get("props", {}).get("children")
            value = kids[1].get("props", {}).get("children")
            if label == "trips" and isinstance(value, str):
                return 0 if value == "—" else int(value.replace(",", ""))
        for v in node.values():
            found = _kpi_trips(v)
            if found is not None:
                return found
    elif isinstance(node, list):
        for v in node:
            found = _kpi_trips(v)
            if found is not None:
                return found
    return None


def test_readers_during_an_ingestion_run_see_only_whole_batches(tmp_path):
    src = large_fleet(tmp_path / "logs", n_files=FILES, trips_per_file=TRIPS_PER_FILE, n_rows=ROWS)
    db = tmp_path / "fleet.duckdb"
    whole = set(range(0, FILES * TRIPS_PER_FILE + 1, TRIPS_PER_BATCH))

    # A first batch so that the dashboard and the readers have a database; the timed run adds the rest.
    for p in sorted(src.glob("log_*"))[BATCH_FILES:]:
        p.rename(p.with_name("." + p.name))  # hidden files are not logs: staged for the timed run
    run.ingest(src, db, progress=False)
    for p in sorted(src.glob(".log_*")):
        p.rename(p.with_name(p.name[1:]))

    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    dash = subprocess.Popen([EVPIPE, "dashboard", "--db", str(db), "--port", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    observed: dict[str, list[int]] = {"run_query": [], "dashboard": [], "evpipe sql": []}
    errors: list[str] = []
    stop = threading.Event()

    body: list[bytes] = []

    def read_query():
        n_trips, n_samples = run_query(db, "select (select count(*) from trips), (select count(*) from samples)").row(0)
        observed["run_query"].append(n_trips)
        if n_samples != n_trips * ROWS:
            errors.append(f"run_query: {n_trips} trips but {n_samples} samples")

    def read_dashboard():
        for path in ("/", "/_dash-layout"):
            with urllib.request.urlopen(base + path, timeout=120) as r:
                if r.status != 200:
                    errors.append(f"GET {path}: {r.status}")
        req = urllib.request.Request(base + "/_dash-update-component", data=body[0], headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=120) as r:
            n = _kpi_trips(json.load(r))
        if n is not None:
            observed["dashboard"].append(n)

    def read_cli():
        res = subprocess.run([EVPIPE, "sql", "--db", str(db), "--format", "csv", "select count(*) as n from trips"], capture_output=True, text=True, timeout=120)
        if res.returncode != 0:
            errors.append(f"evpipe sql: {res.returncode} {res.stderr.strip()}")
        else:
            observed["evpipe sql"].append(int(res.stdout.splitlines()[1]))

    def loop(read, pause_s):
        while not stop.is_set():
            try:
                read()
            except Exception as exc:  # any error is a finding
                errors.append(f"{read.__name__}: {exc!r}")
            time.sleep(pause_s)  # leave the two cores to the writer too

    try:
        _wait_http(base + "/")
        body.append(json.dumps(_overview_request(base)).encode())
        threads = [threading.Thread(target=loop, args=a, daemon=True) for a in ((read_query, 0.01), (read_dashboard, 0.05), (read_cli, 0.0))]
        for t in threads:
            t.start()
        time.sleep(0.5)
        ingest = subprocess.run(_ingest_cmd(src, db, "--batch-files", str(BATCH_FILES)), capture_output=True, text=True, timeout=600)
        stop.set()
        for t in threads:
            t.join(timeout=180)
        for read in (read_query, read_dashboard, read_cli):  # and once more each, after the run
            read()
    finally:
        stop.set()
        dash.kill()
        dash.wait()
    assert ingest.returncode == run.EXIT_OK, ingest.stderr
    assert errors == []
    for reader, counts in observed.items():
        assert counts, f"{reader} never answered"
        assert set(counts) <= whole, f"{reader} saw a partial batch: {sorted(set(counts) - whole)}"
        assert counts == sorted(counts), f"{reader} saw the state go backwards"
        assert counts[-1] == FILES * TRIPS_PER_FILE
    assert len(set(observed["run_query"])) > 2, "the readers should see the run progress through several batches"
    print(
        "\nconcurrency: "
        + ", ".join(f"{k} {len(v)} reads ({len(set(v))} states)" for k, v in observed.items())
        + f", errors {len(errors)}"
    )

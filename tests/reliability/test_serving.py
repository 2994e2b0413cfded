"""Serving: the dashboard binds 127.0.0.1 by default, runs without Dash debug, leaks nothing on errors."""

from __future__ import annotations

import inspect
import json
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from dashboards import ids
from dashboards.app import serve
from pipeline import run
from pipeline.cli import build_parser
from tests.factory import make_trip, to_csv_frame

EVPIPE = str(Path(sys.executable).parent / "evpipe")
REPO = Path(__file__).resolve().parents[2]


def test_defaults_are_loopback_and_no_debug():
    sig = inspect.signature(serve)
    assert sig.parameters["host"].default == "127.0.0.1"
    assert sig.parameters["debug"].default is False
    args = build_parser().parse_args(["dashboard"])
    assert (args.host, args.debug) == ("127.0.0.1", False)
    help_text = subprocess.run([EVPIPE, "dashboard", "--help"], capture_output=True, text=True, timeout=60).stdout
    assert "default 127.0.0.1" in help_text


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """`evpipe dashboard` on a small database, on a free port; yields (base url, port, db)."""
    root = tmp_path_factory.mktemp("serving")
    (root / "logs").mkdir()
    to_csv_frame(make_trip(120)).write_csv(root / "logs" / "a.csv")
    db = root / "fleet.duckdb"
    run.ingest(root / "logs", db, progress=False)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([EVPIPE, "dashboard", "--db", str(db), "--port", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        try:
            urllib.request.urlopen(base + "/", timeout=5).close()
            break
        except OSError:
            if time.monotonic() > deadline or proc.poll() is not None:
                proc.kill()
                raise
            time.sleep(0.1)
    yield base, port, db
    proc.kill()
    proc.wait()


def _listening_addresses(port: int) -> set[str]:
    """Local addresses with a listening TCP socket on ``port`` (Linux /proc/net/tcp{,6})."""
    out = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.rsplit(":", 1)
            if int(p, 16) == port and state == "0A":  # LISTEN
                out.add(addr)
    return out


def test_served_on_loopback_only_and_without_debug(served):
    base, port, _ = served
    addrs = _listening_addresses(port)
    if not addrs:
        pytest.skip("/proc/net/tcp not readable here")
    assert addrs == {"0100007F"}, addrs  # 127.0.0.1 only, no 0.0.0.0 or ::
    html = urllib.request.urlopen(base + "/", timeout=30).read().decode()
    config = json.loads(html.split('<script id="_dash-config" type="application/json">', 1)[1].split("</script>", 1)[0])
    assert config.get("ui") is False and config.get("props_check") is False  # Dash dev tools off
    assert "_dash-global-error-container" not in html and "dash-debug-menu" not in html


def _post(base: str, body: bytes, content_type: str = "application/json") -> tuple[int, str]:
    req = urllib.request.Request(base + "/_dash-update-component", data=body, headers={"Content-Type": content_type})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, r.read().decode(errors="replace")
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read().decode(errors="replace")


def _overview_body(base: str, vehicle, start, end) -> bytes:
    """The overview callback's request with the given (malformed) input values."""
    with urllib.request.urlopen(base + "/_dash-dependencies", timeout=30) as r:
        deps = json.load(r)
    dep = next(d for d in deps if ids.OVERVIEW_KPIS in d["output"] and any(i["id"] == ids.OVERVIEW_VEHICLE for i in d["inputs"]))  # not the filter-keeping one
    outs = [dict(zip(("id", "property"), o.rsplit(".", 1), strict=True)) for o in dep["output"].strip(".").split("...")]
    values = {ids.OVERVIEW_VEHICLE: vehicle, "start_date": start, "end_date": end}
    inputs = [{"id": i["id"], "property": i["property"], "value": values.get(i["id"] if i["id"] == ids.OVERVIEW_VEHICLE else i["property"])} for i in dep["inputs"]]
    return json.dumps({"output": dep["output"], "outputs": outs, "inputs": inputs, "changedPropIds": [f"{ids.OVERVIEW_VEHICLE}.value"], "state": []}).encode()



def test_errors_in_callbacks_expose_no_paths_or_tracebacks(served):
    base, _, db = served
    bodies = [
        b"not json at all",
        b"{}",
        json.dumps({"output": "no-such-component.children", "outputs": {"id": "no-such-component", "property": "children"}, "inputs": [], "changedPropIds": []}).encode(),
        _overview_body(base, {"$gt": ""}, None, None),  # a dict where the vehicle id goes
        _overview_body(base, "", "not-a-date", "'; select * from read_csv('/etc/passwd') --"),
        _overview_body(base, ["v1", None], 17, {"x": 1}),
    ]
    secrets = [str(REPO), str(db), str(db.parent), "/work/", "site-packages", "Traceback", 'File "']
    statuses = []
    for body in bodies:
        status, text = _post(base, body)
        statuses.append(status)
        leaked = [s for s in secrets if s in text]
        assert not leaked, f"response to {body[:60]!r} (status {status}) shows {leaked}: {text[:300]}"
        assert status < 500 or "Internal Server Error" in text or len(text) < 400
    assert any(s >= 400 for s in statuses), statuses  # the malformed ones were refused, not answered

"""Shared fixtures: where the real data is, and a small fleet of hand-made files."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def real_data_dir() -> Path | None:
    env = os.environ.get("EVPIPE_REAL_DATA")
    path = Path(env) if env else REPO.parent / "shared" / "real_data"
    return path if path.is_dir() else None


@pytest.fixture
def real_data() -> Path:
    path = real_data_dir()
    if path is None:
        pytest.skip("real data not found: set EVPIPE_REAL_DATA or place ../shared/real_data beside the repository")
    return path


def pytest_collection_modifyitems(config, items):
    """Keep what must not run side by side on one worker when the suite runs on pytest-xdist.

    `make test` runs a worker per core (``-n auto --dist loadgroup``): most tests spend their
    time in single-threaded Python, so one process left a core idle. A module's tests stay
    together (their module- and session-scoped fleets are built once, not once a worker),
    and every browser test goes to one worker: ``dash_duo`` serves on port 8050.
    """
    for item in items:
        path = item.path.relative_to(REPO).as_posix() if item.path.is_relative_to(REPO) else item.path.as_posix()
        group = "browser" if path.startswith("tests/dashboards/") else path
        item.add_marker(pytest.mark.xdist_group(group))

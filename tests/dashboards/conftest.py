"""Browser tests drive the real dashboard in Debian's headless Chromium (dash[testing], selenium).

Chromium and ChromeDriver come from apt (`make browser`, run by `make test`);
Selenium Manager is kept offline so it never tries to download a driver.
"""

from __future__ import annotations

import os
import shutil

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
os.environ.setdefault("SE_CHROMEDRIVER", CHROMEDRIVER)
os.environ.setdefault("SE_OFFLINE", "true")


def pytest_setup_options():
    from selenium.webdriver.chrome.options import Options

    if not (os.path.exists(CHROMIUM) and os.path.exists(CHROMEDRIVER)):
        pytest.fail("chromium and chromedriver are needed for the browser tests: run `make browser` (apt-get install chromium chromium-driver)")
    options = Options()
    options.binary_location = CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-quic",
        "--no-first-run",
        "--window-size=1400,1000",
    ):
        options.add_argument(arg)
    return options


@pytest.fixture(scope="session")
def _browser_tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("chromium-tmp")


@pytest.fixture(autouse=True)
def _chromium_temp_in_pytest_tmp(_browser_tmp, monkeypatch):
    """Chromium's singleton-socket folders go under pytest's temporary root, not /tmp.

    ChromeDriver stops the browser without letting it remove its
    ``org.chromium.Chromium.*`` folder from ``$TMPDIR``: one left per browser test,
    hundreds in /tmp after a day of runs. Under pytest's root they go with it.
    """
    monkeypatch.setenv("TMPDIR", str(_browser_tmp))


@pytest.fixture(scope="session")
def analysed_db(tmp_path_factory):
    """A small simulated fleet (3 vehicles x 8 trips, heater load concealed), ingested, fitted and diagnosed.

    Every page has something real to show: trips with temperature, surface and
    style, model predictions, per-sample Parquet, cleaning events and one
    diagnosis finding (``auxiliary_load``). About 8 s to build.
    """
    from pipeline import run
    from pipeline.diagnose.report import markdown_summary, report_dict, store_report
    from pipeline.diagnose.run import diagnose
    from pipeline.models.fit import fit
    from pipeline.simulate import SimulationConfig, simulate_fleet

    root = tmp_path_factory.mktemp("analysed")
    sim = simulate_fleet(root / "fleet", SimulationConfig(seed=1, n_vehicles=3, trips_per_vehicle=8, conceal=("auxiliary_load",)))
    db = root / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    fit(db)
    d = diagnose(db)
    store_report(db, d, report_dict(d), markdown_summary(d))
    return db

# Two commands for a fresh machine (see README):
#   make demo   - set up, ingest the bundled sample data, serve the dashboard
#   make test   - set up (Chromium included) and run the whole test suite
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup bytecode demo test lint format bench bench-dashboard browser clean sample-data bench-fit bench-diagnosis bench-diagnosis-speed bench-real-aux

setup: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -m pip install -q --disable-pip-version-check uv || true
	@if [ -x $(VENV)/bin/uv ]; then $(VENV)/bin/uv pip install -q --python $(PY) -e ".[test]"; \
	 else $(PY) -m pip install -q --disable-pip-version-check -e ".[test]"; fi
	@# byte-compile once: with PYTHONDONTWRITEBYTECODE set (as on CI machines) every
	@# process would otherwise recompile ~1000 modules, 1.5 s per CLI call
	@$(PY) -m compileall -q -j 2 $(VENV)/lib >/dev/null 2>&1 || true
	@touch $(STAMP)

# the project's own modules, recompiled only where a source is newer than its .pyc
bytecode: setup
	@$(PY) -m compileall -q -j 2 pipeline dashboards benchmarks >/dev/null 2>&1 || true

# Debian's Chromium and ChromeDriver for the browser tests, installed when missing.
browser:
	@if ! command -v chromium >/dev/null || ! command -v chromedriver >/dev/null; then \
	  echo "installing chromium and chromium-driver (apt-get)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium chromium-driver >/dev/null; \
	fi

demo: setup bytecode
	$(VENV)/bin/evpipe demo

# pytest-xdist, a worker per core up to four (TEST_WORKERS=0: one process): most tests are
# single-threaded Python, and one process left the second of 2 cores idle (15:12 against
# 10:51); tests/conftest.py says which tests stay on one worker
TEST_WORKERS ?= auto
test: setup bytecode browser
	$(VENV)/bin/ruff check pipeline dashboards tests benchmarks
	$(PY) -m pytest -q -n $(TEST_WORKERS) --maxprocesses 4 --dist loadgroup

lint: setup
	$(VENV)/bin/ruff check pipeline dashboards tests benchmarks

format: setup
	$(VENV)/bin/ruff format pipeline dashboards tests benchmarks

sample-data: setup
	rm -rf sample_data/fleet sample_data/fleet.truth
	$(VENV)/bin/evpipe simulate sample_data/fleet --seed 7 --vehicles 4 --trips 4

clean:
	rm -rf $(VENV) demo_out .pytest_cache artifacts

# Benchmarks print tables (not pass/fail). BENCH_SIZES="1e6 1e7 5e7" for the full scale run.
BENCH_SIZES ?= 1e6
bench: setup bytecode
	$(PY) -m benchmarks.bench_pipeline --sizes $(BENCH_SIZES)

bench-dashboard: setup bytecode
	$(PY) -m benchmarks.bench_dashboard_analysis
	$(PY) -m benchmarks.bench_dashboard_diagnosis_sql
	$(PY) -m benchmarks.bench_dashboard_explorer

bench-fit: setup bytecode
	$(PY) -m benchmarks.bench_fit --samples 1000000

bench-diagnosis-speed: setup bytecode
	$(PY) -m benchmarks.bench_diagnosis_speed

bench-real-aux: setup bytecode
	$(PY) -m benchmarks.bench_real_hidden_aux

bench-diagnosis: setup bytecode
	$(PY) -m benchmarks.bench_diagnosis --seeds 1 2

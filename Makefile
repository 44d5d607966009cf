# trackkeeper: `make run` (main job) and `make test` (lint, types, tests) each work on a fresh machine.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint typecheck pytest bench clean browser

# Defined before the first rule that names it: make expands a prerequisite list when it reads the
# rule, so a variable defined further down is empty there (`make -p -n run` must show the stamp).
# numba's on-disk cache does not notice edits to a jitted function's callees in other modules:
# start from an empty cache whenever models/ changes.
NUMBA_STAMP := .numba_cache/.stamp
$(NUMBA_STAMP): $(wildcard models/*.py)
	rm -rf .numba_cache && mkdir -p .numba_cache && touch $@

export NUMBA_CACHE_DIR := $(CURDIR)/.numba_cache

$(STAMP): requirements.lock pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "need Python 3.11 ($(PY)); set PY=/path/to/python3.11"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.lock
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

run: $(STAMP) $(NUMBA_STAMP)
	$(BIN)/trackkeeper run --out-dir out

lint: $(STAMP)
	$(BIN)/ruff check models planner analytics api tests benchmarks

typecheck: $(STAMP)
	$(BIN)/mypy models planner analytics api

pytest: $(STAMP) $(NUMBA_STAMP)
	$(BIN)/pytest -n 2 tests

# Debian's chromium for the report-rendering test (tests/api/test_report_browser.py)
browser:
	@command -v chromium >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] && \
	  (apt-get install -y -q chromium >/dev/null 2>&1 || (apt-get update -q >/dev/null && apt-get install -y -q chromium >/dev/null)) \
	  || echo "chromium not installed: the browser test will be skipped"; }

test: browser lint typecheck pytest

bench: $(STAMP)
	$(BIN)/python -m benchmarks.propagation

clean:
	rm -rf $(VENV) .numba_cache .mypy_cache .pytest_cache

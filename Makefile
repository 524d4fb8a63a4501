# The two front-door commands: `make demo` and `make test`. Both set themselves up.
#   make demo      runtime dependencies only, then train (or reuse), serve and run 10 deliveries
#   make test      test extras, ruff, mypy and the whole suite (a throwaway PostgreSQL included)
#   make lint      ruff only            make types    mypy --strict only
#   make quick     lint, types and `pytest -m "not slow"` (the fast part of the suite)
#   make results   rebuild docs/results.md and the README's results tables from docs/results/
#   make help      this list
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# Two stamps: the runtime install (what the service and the CLI need) and the test install
# (runtime + pytest, ruff, mypy, psycopg, Ray). Each is redone when pyproject.toml changes.
RUNTIME_STAMP := $(VENV)/.runtime-stamp
TEST_STAMP    := $(VENV)/.test-stamp
PIP := $(BIN)/python -m pip install --disable-pip-version-check --progress-bar on

.PHONY: help install install-runtime demo test quick lint types pytest postgres chromium bench results clean

help:
	@sed -n 's/^#   //p' Makefile

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(RUNTIME_STAMP): pyproject.toml | $(BIN)/python
	@if [ -f $(TEST_STAMP) ] && [ $(TEST_STAMP) -nt pyproject.toml ]; then \
	    echo "runtime dependencies already installed (with the test extras)"; \
	else \
	    echo "Installing the runtime dependencies into $(VENV) (a minute the first time)..."; \
	    $(PIP) -e .; \
	fi
	@touch $@

$(TEST_STAMP): pyproject.toml | $(BIN)/python
	@echo "Installing the package with its test extras into $(VENV) (pytest, ruff, mypy, psycopg, Ray)..."
	$(PIP) -e '.[test]'
	@touch $@ $(RUNTIME_STAMP)

install-runtime: $(RUNTIME_STAMP)

install: $(TEST_STAMP)

demo: $(RUNTIME_STAMP)
	$(BIN)/warehouse demo

lint: install
	$(BIN)/ruff check warehouse curricula api tests benchmarks experiments examples

types: install
	$(BIN)/mypy

postgres:
	bash scripts/ensure_postgres.sh

chromium:
	bash scripts/ensure_chromium.sh

# Compiled kernels are cached on disk in one place for every entry point: NUMBA_CACHE_DIR when set,
# else $XDG_CACHE_HOME/warehouse/numba or ~/.cache/warehouse/numba (set by warehouse/__init__.py).

pytest: install postgres chromium
	$(BIN)/pytest -q

test:
	@echo "make test: lint, types and the whole suite (10-15 minutes). Faster: make lint, make types,"
	@echo "           make quick (lint + types + $(BIN)/pytest -m \"not slow\"), or $(BIN)/pytest tests/cli -q"
	@$(MAKE) --no-print-directory lint types pytest

quick: lint types postgres chromium
	$(BIN)/pytest -q -m "not slow"

bench: install
	$(BIN)/python benchmarks/train_speed.py

results: $(RUNTIME_STAMP)
	$(BIN)/python -m warehouse.report

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache out

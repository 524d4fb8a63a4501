# The two front-door commands: `make demo` and `make test`. Both set themselves up.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: install demo test lint types pytest postgres bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: install
	$(BIN)/warehouse demo

lint: install
	$(BIN)/ruff check warehouse curricula api tests benchmarks

types: install
	$(BIN)/mypy

postgres:
	bash scripts/ensure_postgres.sh

# Compiled kernels are cached on disk; tests keep their cache in a temporary folder.
NUMBA_CACHE_DIR ?= $(or $(TMPDIR),/tmp)/warehouse-numba-cache

pytest: install postgres
	NUMBA_CACHE_DIR=$(NUMBA_CACHE_DIR) $(BIN)/pytest -q

test: lint types pytest

bench: install
	$(BIN)/python benchmarks/train_speed.py

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache out

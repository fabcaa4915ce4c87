# Quickstart: `make demo` and `make test`. Both create the virtual environment first when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= runs

.PHONY: setup demo test test-fast bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[perception,dev]"
	touch $(STAMP)

demo: setup
	$(BIN)/twin brake --out $(OUT)/demo_brake

test: setup
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/twin bench physics --out $(OUT)/bench_physics.json

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache

# Two entry points for a fresh machine:
#   make pipeline   -> creates .venv and runs `compass pipeline` (default preset, one Ray worker per CPU)
#   make test       -> creates .venv and runs lint, import layers, type check and the test suite
#                      (on TEST_WORKERS=2 pytest-xdist workers, one test file per worker at a time)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
PRESET ?= standard
WORKERS ?= auto
TEST_WORKERS ?= 2

.PHONY: pipeline test lint typecheck bench clean

$(BIN)/compass: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev,sb3,ros,ray]'
	touch $(BIN)/compass

pipeline: $(BIN)/compass
	$(BIN)/compass pipeline --preset $(PRESET) --workers $(WORKERS)

lint: $(BIN)/compass
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/lint-imports --no-cache

typecheck: $(BIN)/compass
	$(BIN)/mypy

test: lint typecheck
	$(BIN)/pytest -n $(TEST_WORKERS) --dist loadfile

bench: $(BIN)/compass
	$(BIN)/python benchmarks/sim_throughput.py

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info

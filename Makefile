# Two entry points for a fresh machine:
#   make pipeline   -> creates .venv and runs `compass pipeline` (default preset, one Ray worker per CPU)
#   make test       -> creates .venv and the LeRobot reader venv, runs lint, import layers, type
#                      check and the test suite (on TEST_WORKERS=2 pytest-xdist workers, one test
#                      file per worker at a time)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
PRESET ?= standard
WORKERS ?= auto
TEST_WORKERS ?= 2
READER := .venv-lerobot
READER_REQS := tests/data/lerobot_reader/requirements.txt
FFMPEG_LIBS := libavutil57 libavcodec59 libavformat59 libavdevice59 libavfilter8 libswscale6 libswresample4

.PHONY: pipeline test lint typecheck bench clean reader-venv

$(BIN)/compass: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev,sb3,ros,ray,lerobot]'
	touch $(BIN)/compass

pipeline: $(BIN)/compass
	$(BIN)/compass pipeline --preset $(PRESET) --workers $(WORKERS)

lint: $(BIN)/compass
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/lint-imports --no-cache

typecheck: $(BIN)/compass
	$(BIN)/mypy

# LeRobot's own reader, in a venv of its own (built once per machine: the stamp), with the
# FFmpeg shared libraries its video decoder (torchcodec) links against.
reader-venv: $(READER)/.stamp

$(READER)/.stamp: $(READER_REQS)
	ldconfig -p | grep -q 'libavcodec.so.59' || \
		(apt-get update -qq && apt-get install -y -qq --no-install-recommends $(FFMPEG_LIBS))
	$(PY) -m venv $(READER)
	$(READER)/bin/pip install --quiet --upgrade pip
	$(READER)/bin/pip install --quiet -r $(READER_REQS)
	touch $@

test: lint typecheck reader-venv
	$(BIN)/pytest -n $(TEST_WORKERS) --dist loadfile

bench: $(BIN)/compass
	$(BIN)/python benchmarks/sim_throughput.py

clean:
	rm -rf $(VENV) $(READER) build *.egg-info src/*.egg-info

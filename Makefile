# CENTAUROB motion planner. `make run` and `make test` set everything up on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test kinematics bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

# the main job (for now): kinematics report of the default model
run: $(STAMP)
	$(BIN)/centaurob kinematics

kinematics: run

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_kinematics.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_forward.py --write docs/benchmarks.md

clean:
	rm -rf $(VENV) build *.egg-info

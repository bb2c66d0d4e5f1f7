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

# every benchmark; each rewrites its own section of docs/benchmarks.md (machine and date included)
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_kinematics.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_forward.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_dynamics.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_workspace.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_optimizer.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_gait.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_service.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_midpoints.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_geometry.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_time_law.py --write docs/benchmarks.md
	$(BIN)/python benchmarks/bench_walk.py --write docs/benchmarks.md

clean:
	rm -rf $(VENV) build dist *.egg-info

# the wheel (planner/, service/, and models/ and problems/ as package data) into dist/
.PHONY: wheel
wheel: $(STAMP)
	$(BIN)/python -m pip wheel --no-deps --no-build-isolation -w dist .

# the planner service on zenoh (peer, tcp/127.0.0.1:7447); try it from another terminal with
#   .venv/bin/centaurob request step --kind straight --length 0.3
.PHONY: serve demo
serve: $(STAMP)
	$(BIN)/centaurob serve

# start a service, send a straight step, write plan.json/actuators.csv/report.md/plots/plan.html to
# out/demo, stop it
demo: $(STAMP)
	$(BIN)/python -m service.demo --out out/demo

# the planner's C-compiled functions into ~/.cache/centaurob (minutes, once; the service and
# `centaurob gait` use them when they are there, CasADi's VM otherwise)
.PHONY: compile
compile: $(STAMP)
	$(BIN)/centaurob compile

# offline gait: plan, actuator CSV, report, plots and plan.html of the straight walk into out/straight_walk
.PHONY: gait
gait: $(STAMP)
	$(BIN)/centaurob gait straight_walk --out out/straight_walk

# Two commands set up a fresh machine: `make demo` (the main job) and `make test` (all tests).
# Both create .venv and install the package into it; re-runs reuse it until pyproject changes.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-dev

.PHONY: test lint format demo bench fuzz robot-check clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .

demo: $(STAMP)
	$(BIN)/balancebot demo --out out/demo

# The standard benchmark set, about 8 minutes here from scratch (2026-12-22, measured step by
# step as CPU seconds, single-threaded steps: standard 205, drive 85, a quarter of the circles
# 75, generated 42, robust 19, grids 9, balance 15): planners against the exact optimum on the
# shipped, OMPL's disk (every 4th of its 100 queries; `--set circles` alone for all, about
# 5 min more) and generated sets, the time plans driven and against the minimum-time reference
# (CasADi + IPOPT, 60 s at most a case), task4 in 10 worlds that differ from the model (bench
# robust; 100 for the issue-24 figures), the grid A* on MovingAI maps, and both balance
# controllers; out/bench/ gets the tables, box plots, OMPL logs and databases. --resume reuses
# finished runs: rm -rf out/bench for a fresh one.
BENCH := $(BIN)/balancebot bench planners --runs 3 --time-limit 0.2 --resume
MOVINGAI := benchmarks/data/movingai
bench: $(STAMP)
	mkdir -p out/bench/circles out/bench/generated out/bench/drive
	$(BENCH) --set standard --results out/bench/runs.jsonl \
	  --csv out/bench/runs.csv --plots out/bench --ompl-log out/bench/bench.log --json \
	  > out/bench/summary.json
	$(BENCH) --set standard --results out/bench/runs.jsonl > out/bench/summary.txt
	$(BENCH) --set standard --planner astar --planner exact --runs 1 --drive dynamic --optimal \
	  --results out/bench/drive/runs.jsonl --csv out/bench/drive/runs.csv --json \
	  > out/bench/drive/summary.json
	$(BENCH) --set standard --planner astar --planner exact --runs 1 --drive dynamic --optimal \
	  --results out/bench/drive/runs.jsonl > out/bench/drive/summary.txt
	$(BENCH) --set circles --every 4 --runs 1 \
	  --results out/bench/circles/runs.jsonl --csv out/bench/circles/runs.csv \
	  --plots out/bench/circles --ompl-log out/bench/circles/bench.log --json \
	  > out/bench/circles/summary.json
	$(BENCH) --set generated --runs 1 --results out/bench/generated/runs.jsonl \
	  --csv out/bench/generated/runs.csv --plots out/bench/generated \
	  --ompl-log out/bench/generated/bench.log --json > out/bench/generated/summary.json
	mkdir -p out/bench/robust
	$(BIN)/balancebot bench robust --runs 10 --workers 2 --results out/bench/robust/runs.jsonl \
	  --resume --plot out/bench/robust/robust.png --json > out/bench/robust/summary.json
	$(BIN)/balancebot bench grid $(MOVINGAI)/random512-10-0.map \
	  $(MOVINGAI)/random512-10-0.map.scen --json > out/bench/grid-random512.json
	$(BIN)/balancebot bench grid $(MOVINGAI)/Berlin_0_256.map \
	  $(MOVINGAI)/Berlin_0_256.map.scen --json > out/bench/grid-berlin.json
	$(BIN)/balancebot bench balance --json > out/bench/balance.json
	cat out/bench/summary.txt out/bench/drive/summary.txt

# >= 10,000 fuzz cases over the scenario loader and the service's payloads, and the 60 s load
# test (8 clients, 2 workers). `make test` runs a few hundred of the same cases. The address
# space is capped at 12 GB (runs peak under 1 GB): an input that makes memory run away fails its
# test with MemoryError, naming the input, instead of meeting the OOM killer.
FUZZ_MEMORY_KB ?= 12000000
fuzz: $(STAMP)
	ulimit -v $(FUZZ_MEMORY_KB) && BALANCEBOT_FUZZ=1 $(BIN)/pytest -q tests/test_fuzz_loader.py \
	  tests/test_fuzz_wire.py tests/test_load.py

# The controller in a Debian 12 armhf root file system under QEMU, installed as docs/robot.md
# says, against a router and a planning service on this machine; then `bench control` in it.
# Needs root; not part of `make test` (minutes: see README). The root file system is cached in
# $(ROBOT_ROOTFS) (rm -rf it for a fresh one); results in out/robot-check/result.json.
ROBOT_ROOTFS ?= /var/cache/balancebot/rootfs-armhf-bookworm
robot-check: $(STAMP)
	ROBOT_ROOTFS=$(ROBOT_ROOTFS) $(BIN)/python scripts/robot_check.py

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis

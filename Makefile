# The whole set-up on a fresh machine: `make demo` and `make test` create .venv when missing
# and install the package (with its test extra) into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/vioquad sim diagrams/sim_landing.yaml --out out --html out/replay.html --mcap out/run.mcap

# Two workers; the groups that share a fixture stay on one worker (tests/conftest.py).
XDIST := -n 2 --dist loadgroup --no-loadscope-reorder

# The wall-clock tests against the PX4 peer (marker realtime) run after the others, alone on
# the machine: beside a busy worker their peer falls behind real time.
test: $(STAMP)
	$(BIN)/python -m pytest -q $(XDIST) -m "not realtime"
	$(BIN)/python -m pytest -q -m realtime

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q $(XDIST) -m "not slow and not realtime"
	$(BIN)/python -m pytest -q -m "realtime and not slow"

bench: $(STAMP)
	$(BIN)/vioquad bench --out out/bench.json

clean:
	rm -rf out .pytest_cache

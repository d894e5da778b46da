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

# --no-compile: pip byte-compiles every installed module (half of the install's 41 s here);
# Python compiles the ones a run imports, once, when it first imports them.
$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --no-compile -e ".[test]"
	touch $(STAMP)

# RenderEngineGl needs an X display, which an Xvfb gives (docs/DESIGN.md, "Rendering"): it
# renders in about 0.6 of VTK's time. Where Xvfb is missing and apt-get can install it (as
# root), it is installed; elsewhere, or with XVFB=no, the cameras render with VTK.
XVFB ?= yes
$(VENV)/.display: $(BIN)/python
	@if [ "$(XVFB)" = yes ] && ! command -v Xvfb >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Xvfb (apt-get) for RenderEngineGl"; \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb >/dev/null 2>&1 || \
	    { apt-get update -qq >/dev/null 2>&1 && \
	      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb >/dev/null 2>&1; } || \
	    echo "Xvfb could not be installed: the cameras render with VTK"; \
	  else echo "no Xvfb (and no root apt-get to install it): the cameras render with VTK"; fi; \
	fi
	touch $@

demo: $(STAMP) $(VENV)/.display
	$(BIN)/vioquad sim diagrams/sim_landing.yaml --out out --html out/replay.html --mcap out/run.mcap

# Two workers; the groups that share a fixture stay on one worker (tests/conftest.py).
XDIST := -n 2 --dist loadgroup --no-loadscope-reorder

# The wall-clock tests against the PX4 peer (marker realtime) are bound by latency, not CPU:
# they need a core whenever they wake, and use about 0.6 of one (35 CPU-s in 62 s). They run
# beside the others, which run at the lowest CPU priority (nice 19) so that the scheduler gives
# the realtime ones a core at once (beside a worker of equal priority their peer falls behind
# real time); their report is printed after the others'. $(1): the markers of the rest, $(2):
# the realtime ones'.
define run_tests
	@rt_log=$$(mktemp); \
	$(BIN)/python -m pytest -q -p no:cacheprovider -m "$(2)" >$$rt_log 2>&1 & rt=$$!; \
	trap 'kill $$rt 2>/dev/null; rm -f $$rt_log' EXIT; trap 'exit 130' INT TERM; \
	nice -n 19 $(BIN)/python -m pytest -q $(XDIST) -m "$(1)"; rc=$$?; \
	wait $$rt; rt_rc=$$?; \
	echo "---- the realtime tests (beside the others, at normal priority) ----"; \
	cat $$rt_log; \
	exit $$(( rc ? rc : rt_rc ))
endef

test: $(STAMP) $(VENV)/.display
	$(call run_tests,not realtime,realtime)

test-fast: $(STAMP) $(VENV)/.display
	$(call run_tests,not slow and not realtime,realtime and not slow)

bench: $(STAMP) $(VENV)/.display
	$(BIN)/vioquad bench --out out/bench.json

clean:
	rm -rf out .pytest_cache

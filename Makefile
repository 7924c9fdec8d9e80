# Both targets bootstrap .venv by themselves on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test demo bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	$(PY) -m pip install --quiet --no-deps 'MAVProxy==1.8.75'
	touch $(STAMP)

# Compile the numba kernels once (cached in __pycache__), so the two test workers of a fresh
# checkout do not both compile them (the daemon's, the SITL's, the pendulum's, `verified`'s search),
# and skylap plan's ahead-of-time build (service/planning/aot.py).
KERNELS := from service.core import FlightCore; from sitl.vehicle import SimVehicle; from sitl.pendulum import warm_up; from service.planning.generator import Generator, InitialState, PlannerSettings; FlightCore(); SimVehicle().step(0.002); warm_up(); Generator(settings=PlannerSettings(jerk_bound='verified')).plan(InitialState([0.0, 0.0, 0.0]), [1.0, 0.0, 1.0])

# Two phases: everything that runs in fast time on both cores, then the real-time flights
# (the SITL and the daemon against the wall clock), two at a time: they mostly wait on the wall
# clock, but three at a time beside one busy process left too little CPU for their margins
# (2026-12-19: the UDP lap and interception tests failed once so), and they never share the
# cores with the CPU-heavy fast-time tests.
test: $(STAMP)
	$(PY) -c "$(KERNELS)"
	$(PY) -m service.planning.aot --if-missing
	$(PY) -m pytest -n 2 -q -m "not realtime"
	$(PY) -m pytest -n 2 -q -m realtime

demo: $(STAMP)
	$(VENV)/bin/skylap demo

# Issue 9's acceptance figures: planner and SITL speed, then the loop as medians of 5 flights,
# quiet, beside one busy process, and beside two with --realtime; then issue 18's fault matrix
# (about 12 minutes).
bench: $(STAMP)
	$(PY) bench/plan_speed.py
	$(PY) bench/sitl_speed.py
	$(PY) bench/loop.py --runs 5
	$(PY) bench/loop.py --runs 5 --load 1
	$(PY) bench/loop.py --runs 5 --load 2 --realtime
	$(PY) bench/faults.py

clean:
	rm -rf $(VENV) .pytest_cache

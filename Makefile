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
# checkout do not both compile them: the daemon's (the longest, about 30 s) in one process, and
# beside it the SITL's, the pendulum's and `verified`'s search, then skylap plan's ahead-of-time
# build (service/planning/aot.py). On two cores the two take 25 s where one after the other took 38 s.
CORE_KERNELS := from service.core import FlightCore; FlightCore()
OTHER_KERNELS := from sitl.vehicle import SimVehicle; from sitl.pendulum import warm_up; from service.planning.generator import Generator, InitialState, PlannerSettings; SimVehicle().step(0.002); warm_up(); Generator(settings=PlannerSettings(jerk_bound='verified')).plan(InitialState([0.0, 0.0, 0.0]), [1.0, 0.0, 1.0])

# Two phases: everything that runs in fast time on both cores, then the real-time flights
# (the SITL and the daemon against the wall clock), two at a time, the longest first and one
# test at a time to each worker (tests/conftest.py), so they never share the cores with the
# CPU-heavy fast-time tests. Three at a time used 1.4 cores (quiet, 2026-12-24): beside a busy
# process on a slow stretch, the micro identification's hold then failed its 0.05 m/s by 0.0001.
test: $(STAMP)
	$(PY) -c "$(CORE_KERNELS)" & core=$$!; \
	  $(PY) -c "$(OTHER_KERNELS)" && $(PY) -m service.planning.aot --if-missing && wait $$core
	$(PY) -m pytest -n 2 -q -m "not realtime"
	$(PY) -m pytest -n 2 --maxschedchunk 1 -q -m realtime

demo: $(STAMP)
	$(VENV)/bin/skylap demo

# Issue 9's acceptance figures: planner and SITL speed, then the loop as medians of 5 flights,
# quiet, beside one busy process, and beside two with --realtime, and issue 9's goto with a ground
# station; then issue 18's fault matrix (about 13 minutes).
bench: $(STAMP)
	$(PY) bench/plan_speed.py
	$(PY) bench/sitl_speed.py
	$(PY) bench/loop.py --runs 5
	$(PY) bench/loop.py --runs 5 --load 1
	$(PY) bench/loop.py --runs 5 --load 2 --realtime
	$(PY) bench/goto.py --runs 3
	$(PY) bench/faults.py

clean:
	rm -rf $(VENV) .pytest_cache

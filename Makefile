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
	touch $(STAMP)

# Two phases: everything that runs in fast time on both cores, then the real-time flights
# (the SITL and the daemon against the wall clock) one at a time, with the cores to themselves.
test: $(STAMP)
	$(PY) -m pytest -n 2 -q -m "not realtime"
	$(PY) -m pytest -q -p no:xdist -m realtime

demo: $(STAMP)
	$(VENV)/bin/skylap demo

bench: $(STAMP)
	$(PY) bench/plan_speed.py
	$(PY) bench/loop.py

clean:
	rm -rf $(VENV) .pytest_cache

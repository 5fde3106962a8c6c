# pfdea: the whole set-up is `make report` (run the study) and `make test` (run the tests).
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.pfdea-installed
NBVAL := --nbval --nbval-current-env --nbval-sanitize-with tests/nbval_sanitize.cfg

.PHONY: setup syslibs phantom report test test-unit test-notebooks bench clean

setup: syslibs $(STAMP)

syslibs:
	@bash scripts/check_system_libs.sh

# Re-installs only when pyproject.toml changed since the last install.
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@touch $(STAMP)

# Synthetic phantom inputs (specimens + cohort) into data/raw; skipped when already there.
phantom: setup
	$(VENV)/bin/pfdea phantom --out data/raw --skip-existing
	$(VENV)/bin/pfdea phantom --cohort --out data/raw --skip-existing

report: phantom
	$(VENV)/bin/pfdea report

# Two processes (pytest-xdist); notebooks stay whole on one worker (--dist loadfile), cells in order.
XDIST ?= -n 2

test-unit: phantom
	$(VENV)/bin/pytest tests -q -rs $(XDIST)
	$(VENV)/bin/pytest --doctest-modules pfdea -q $(XDIST)

test-notebooks: phantom
	$(VENV)/bin/pytest $(NBVAL) notebooks -q $(XDIST) --dist loadfile

test: test-unit test-notebooks

bench: setup
	$(PY) -m pfdea.bench

clean:
	rm -rf reports/*.html .pytest_cache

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

# Re-installs only when pyproject.toml changed since the last install. Then everything installed
# and the editable pfdea are byte-compiled, on all cores and without the packages' own test suites
# (a quarter of the files; pip's own compile does them all on one core: 20 s against 12 s), so that
# every process of a run (pytest workers, notebook kernels, Dask workers) loads compiled modules,
# also where PYTHONDONTWRITEBYTECODE is set (else each one compiles its imports again: 3 s -> 10 s).
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q --no-compile -e '.[dev]'
	$(PY) -m compileall -q -j 0 -x '[/\\]tests?[/\\]' $$($(PY) -c 'import sysconfig; print(sysconfig.get_path("purelib"))') pfdea
	@touch $(STAMP)

# Synthetic phantom inputs (specimens + cohort) into data/raw; skipped when already there.
# The specimens and the cohort are independent: they are written side by side, one process each.
phantom: setup
	$(VENV)/bin/pfdea phantom --out data/raw --skip-existing & \
	  $(VENV)/bin/pfdea phantom --cohort --out data/raw --skip-existing; cohort=$$?; \
	  wait $$! && exit $$cohort

report: phantom
	$(VENV)/bin/pfdea report

# Two processes (pytest-xdist), one run for the tests, the doctests and the notebooks, so that the
# example phantom is written once (conftest.py) and the workers stay busy to the end. Work is dealt
# out by file (--dist loadfile): each notebook's cells run in order on one worker, and each module's
# fixtures are built once. Notebooks go first: they are the longest files.
XDIST ?= -n 2 --dist loadfile
PYTEST_ALL := $(VENV)/bin/pytest notebooks tests pfdea --doctest-modules $(NBVAL) -q -rs

test: phantom
	$(PYTEST_ALL) $(XDIST)

# The parts on their own (each writes its own example phantom).
test-unit: phantom
	$(VENV)/bin/pytest tests -q -rs $(XDIST)
	$(VENV)/bin/pytest --doctest-modules pfdea -q $(XDIST)

test-notebooks: phantom
	$(VENV)/bin/pytest $(NBVAL) notebooks -q $(XDIST)

bench: setup
	$(PY) -m pfdea.bench

clean:
	rm -rf reports/*.html .pytest_cache

# pfdea: the whole set-up is `make report` (run the study) and `make test` (run the tests).
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.pfdea-installed
NBVAL := --nbval --nbval-current-env --nbval-sanitize-with tests/nbval_sanitize.cfg

.PHONY: setup syslibs lab phantom report test test-unit test-notebooks check-portability record bench docs docs-check clean

setup: syslibs $(STAMP)

syslibs:
	@bash scripts/check_system_libs.sh

# Installs the versions of constraints.txt, those the stored notebook outputs were recorded with.
# Re-installs only when pyproject.toml or constraints.txt changed since the last install (pip first updates itself:
# pip 23.2 took 43 s for this install, pip 26.3 25 s).  pip does not byte-compile
# (its compile does all 10,000 installed files on one core, 20 s); each module is compiled the first
# time a process of a run imports it, and written beside it for every later process (see below).
$(STAMP): pyproject.toml constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	@# a .venv made before pfdea used open3d-cpu: remove the full build first (both install the package open3d)
	@if [ "$$(uname -sm)" = "Linux x86_64" ] && $(PY) -m pip show -q open3d >/dev/null 2>&1; then \
	  echo "replacing open3d by open3d-cpu"; $(PY) -m pip uninstall -q -y open3d; fi
	$(PY) -m pip install -q --no-compile -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

# The processes that make starts (pfdea, pytest and its workers, notebook kernels, Dask workers)
# write the bytecode of what they import, into .venv and the checkout's __pycache__ folders (git
# ignores them), also where the environment sets PYTHONDONTWRITEBYTECODE: without it each process
# compiles its imports again (3 s -> 10 s a process).  About a third of the installed modules are
# ever imported, so this is cheaper than compiling them all at install (12 s on two cores).
unexport PYTHONDONTWRITEBYTECODE

# JupyterLab, to step through the notebooks (README); not needed to run or test the study.  It
# listens on localhost only and opens notebooks/10_live_explorer.ipynb, the live what-if explorer
# (the other notebooks are beside it).  LAB_ARGS go to `jupyter lab` (e.g. --no-browser, or --allow-root).
LAB_ARGS ?=
lab: setup
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,lab]'
	cd notebooks && ../$(VENV)/bin/jupyter lab 10_live_explorer.ipynb $(LAB_ARGS)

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

# The stored notebook outputs and the doctests under other arithmetic paths of this machine (forced
# OpenBLAS kernels, numpy without its AVX-512 or AVX2 kernels, one thread): about 2 min a setting.
check-portability: phantom
	$(PY) scripts/check_portability.py

# Re-record the stored outputs (after a deliberate upgrade of constraints.txt or a change of the
# generator): re-executes the notebooks in place and records the phantom's SHA-256.
record: phantom
	$(VENV)/bin/pfdea report --inplace
	$(PY) scripts/record_phantom.py

bench: setup
	$(PY) -m pfdea.bench

# The documentation site, docs/_build/html (open docs/_build/html/index.html): Sphinx with the
# `docs` extra (installed here if missing), warnings as errors, nothing fetched from the network.
# The API pages, the tutorials (the notebooks as stored, never executed) and the data-set pages are
# generated at each build (docs/apigen.py). -E: every page is read again, so that a warning of an
# unchanged page fails a second run too.
DOCS_MODULES := sphinx numpydoc myst_nb furo
docs: setup
	@$(PY) -c "import importlib.util as u, sys; sys.exit(any(u.find_spec(m) is None for m in '$(DOCS_MODULES)'.split()))" \
	  || $(PY) -m pip install -q -c constraints.txt -e '.[dev,docs]'
	$(VENV)/bin/sphinx-build -b html -W --keep-going -E -j auto -q -d docs/_build/doctrees docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

# The site's own checks (tests/test_docs.py on the built pages: every public name in the inventory,
# nothing loaded from the network); CI runs this after make test.
docs-check: docs
	PFDEA_DOCS_SITE=docs/_build/html $(VENV)/bin/pytest tests/test_docs.py -q -p no:xdist

clean:
	rm -rf reports/*.html .pytest_cache docs/_build

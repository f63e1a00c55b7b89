# cardiotone: make demo (the main job), make test, make bench, make analyses.
# Finds a Python >= 3.12 (pyenv versions included), builds .venv from it once,
# and reinstalls only when pyproject.toml changes.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

PYTHON_FOR_VENV := $(shell for c in python3.13 python3.12 \
	$$HOME/.pyenv/versions/3.13*/bin/python3 $$HOME/.pyenv/versions/3.12*/bin/python3 \
	/root/.pyenv/versions/3.13*/bin/python3 /root/.pyenv/versions/3.12*/bin/python3 \
	/usr/local/bin/python3.13 /usr/local/bin/python3.12 python3; do \
	  p=$$(command -v $$c 2>/dev/null) || continue; \
	  $$p -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null && { echo $$p; break; }; \
	done)

# Records are read from $CARDIOTONE_DATA when set; in this workplace the PhysioNet mirror sits
# beside the checkout, so use it when present (elsewhere records download into the cache).
ifeq ($(origin CARDIOTONE_DATA), undefined)
  ifneq ($(wildcard ../shared/data/physionet/nsr2db),)
    export CARDIOTONE_DATA := $(abspath ../shared/data/physionet)
  endif
endif

.PHONY: demo test test-slow test-all bench analyses lint clean venv docs

venv: $(STAMP)

$(STAMP): pyproject.toml
	@if [ -z "$(PYTHON_FOR_VENV)" ]; then \
	  echo "error: no Python >= 3.12 found (tried python3.13, python3.12, pyenv versions). Install one, e.g. 'pyenv install 3.12'." >&2; exit 2; fi
	@if [ ! -x $(PY) ]; then echo "creating $(VENV) from $(PYTHON_FOR_VENV)"; $(PYTHON_FOR_VENV) -m venv $(VENV); fi
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cardiotone info nsr001 --beats 1000
	$(VENV)/bin/cardiotone fit nsr001 --beats 1000 --out results/nsr001 --force

# make test: the fast suite (minutes). make test-slow: only the slow end-to-end correctness
# tests (fit recovery, feedback recovery, kill-and-resume equality, nsr001 regressions, whole
# records, SBC power; over an hour on one core). make test-all: both, i.e. the full suite
# (CI, .ci/run, runs make test, make docs and make test-slow).
# Both run on every core (pytest-xdist, one worker per core; a test file's tests stay on one
# worker so module fixtures are built once); JOBS=0 runs them in this process.
JOBS ?= auto
test: $(STAMP)
	$(PY) -m pytest -q -m "not slow" -n $(JOBS) --dist loadfile

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow --durations=15 -n $(JOBS) --dist loadfile

test-all: test test-slow

# bench and analyses record the code they ran (commit, src/ tree) in their outputs;
# tests/test_provenance.py fails when an output older than src/ has no STALE banner.
bench: $(STAMP)
	$(PY) benchmarks/run.py --write

analyses: $(STAMP)
	$(PY) analyses/run_all.py

# The documentation site (Sphinx + numpydoc + myst-nb) into docs/_build/html; the tutorial
# notebook is executed, and any warning fails the build. Needs the docs extra.
DOCS_STAMP := $(VENV)/.installed-docs
$(DOCS_STAMP): pyproject.toml $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,docs]'
	@touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	@rm -rf docs/_generated  # pages of modules or names that no longer exist must not linger
	@start=$$(date +%s); \
	$(VENV)/bin/sphinx-build -E -W --keep-going -q -b html docs docs/_build/html && \
	echo "docs: docs/_build/html/index.html ($$(( $$(date +%s) - start )) s)"

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests analyses benchmarks docs
	$(VENV)/bin/ruff format --check src tests analyses benchmarks docs

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache docs/_build docs/_generated

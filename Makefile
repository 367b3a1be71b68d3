# Two commands set everything up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
PYTEST_ARGS ?=

.PHONY: demo test bench paper notebooks lint format clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev,bench]"
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) -m experiments.search

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	$(PY) -m benchmarks.run $(BENCH)

# Every configured experiment at its documented size into outputs/paper/ (resumable: finished
# jobs are kept), then docs/results.md. PAPER_ARGS: e.g. --only first_search --jobs 2 --dry-run
paper: $(STAMP)
	$(PY) -m experiments.paper $(PAPER_ARGS)

# Execute notebooks/*.ipynb on GET_RESULTS (default outputs/experiments); copies to outputs/notebooks/
notebooks: $(STAMP)
	$(PY) -m experiments.notebooks

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

clean:
	rm -rf outputs .jax_cache .pytest_cache

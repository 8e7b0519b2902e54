# Two commands do everything: `make demo` and `make test`. Both create .venv if missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: venv demo test docs lint bench peers clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	# The CPU build of torch first, so the project's torch>=2.8 pulls nothing more.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	# One BLAS thread per test worker: two workers on two cores, no oversubscription.
	# pyproject.toml's pytest options add --markdown-docs and the README and docs/ to the
	# test paths: every ```python fence runs too, and tests/test_docs.py builds the site.
	# loadgroup: the Ray tests (one xdist group) share one worker, so Ray starts once.
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n 2 --dist loadgroup $(PYTEST_ARGS)

demo: $(STAMP)
	$(BIN)/centroid-gym demo --out demo-output

docs: $(STAMP)
	# The documentation site (MkDocs Material + mkdocstrings) into site/; --strict fails on
	# any broken link, anchor or API reference.
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	$(BIN)/python benchmarks/speed.py

# imitation's MCE IRL and AIRL beside the centroid (optional, never part of `make test`): builds
# .venv-peers/ (torch==2.13.0, then imitation==1.0.1; several minutes) when it is missing.
peers: $(STAMP)
	$(BIN)/python benchmarks/peers/run.py

clean:
	rm -rf $(VENV) demo-output .pytest_cache site

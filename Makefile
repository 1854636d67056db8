# Quick start: `make run` solves the bundled default scene (phototaxis: the robot turning toward a lamp), `make test` runs the
# whole test suite (and lists the 20 slowest tests), `make test-fast` skips the tests marked slow (under a minute).
# `make docs` builds the documentation site into site/ (offline), `make gallery` re-runs the experiments
# behind docs/gallery.md.
# Both create the local virtual environment (.venv) on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-fast bench docs gallery clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip uninstall --quiet --yes cosim >/dev/null 2>&1 || true   # the distribution was named cosim before cosim-softrobot
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/cosim run --stats

test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=20

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

bench: $(STAMP)
	$(BIN)/python benchmarks/oscillator.py

docs: $(STAMP)
	$(BIN)/python docs/gen/components.py
	$(BIN)/mkdocs build --strict -d site

gallery: $(STAMP)
	$(BIN)/python docs/gen/gallery.py

clean:
	rm -rf $(VENV) build site *.egg-info

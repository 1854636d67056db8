# Quick start: `make run` solves the bundled default scene (phototaxis: the robot turning toward a lamp), `make test` runs the
# whole test suite (and lists the 20 slowest tests), `make test-fast` skips the tests marked slow (under a minute).
# `make docs` builds the documentation site into site/ (offline), `make gallery` re-runs the experiments
# behind docs/gallery.md, `make docs-tables` regenerates every measured table of docs/ (--write-docs; long:
# the timings first, on as quiet a machine as can be had, then the physics; scratch files go to build/docs-tables).
# Both create the local virtual environment (.venv) on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-fast bench docs docs-tables gallery clean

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

# the timings first (they suffer most from a loaded machine), then the robot's physics; each table notes the
# load average it was measured at
docs-tables: $(STAMP)
	$(BIN)/python benchmarks/startup.py --write-docs
	$(BIN)/python benchmarks/memory.py --write-docs
	$(BIN)/python benchmarks/oscillator.py --write-docs
	$(BIN)/python benchmarks/work_precision.py --reference --out build/docs-tables --write-docs
	$(BIN)/python benchmarks/rerun.py --write-docs
	$(BIN)/python benchmarks/elements.py --scalar-max 100 --write-docs
	$(BIN)/python benchmarks/crawl.py --write-docs
	$(BIN)/python benchmarks/stress.py --cycles 1000 --write-docs
	$(BIN)/python benchmarks/robustness.py --solver newton_rate_floor=5 --write-docs
	$(BIN)/python experiments/pressure_oscillation.py --out build/docs-tables --write-docs
	$(BIN)/python experiments/actuator_extension.py --out build/docs-tables --write-docs
	$(BIN)/python experiments/bending_vs_pressure.py --quick --out build/docs-tables --write-docs
	$(BIN)/python experiments/crawl_straight.py --out build/docs-tables --write-docs
	$(BIN)/python benchmarks/averaged.py --write-docs
	$(BIN)/python benchmarks/peers.py --write-docs

gallery: $(STAMP)
	$(BIN)/python docs/gen/gallery.py

clean:
	rm -rf $(VENV) build site *.egg-info

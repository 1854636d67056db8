"""Shared test set-up: where the tests' helper modules are imported from.

The package itself is installed (``pip install -e ".[test]"``), so ``import cosim`` needs nothing here.
The tests also import two kinds of plain scripts, by their bare module names:

* helpers in ``tests/`` (``scenes``, ``native_models``, ``element_models``, ``fmus.build``, ...);
* the experiment scripts in ``experiments/`` (``strip_length``, ``truth_tables``, ``fmu_valve``, ...),
  the same way those scripts import each other when run as ``python experiments/X.py``.

Both folders are put on ``sys.path`` once, here, instead of in every test module.
"""

from __future__ import annotations

import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parent
EXPERIMENTS = TESTS.parent / "experiments"

for folder in (EXPERIMENTS, TESTS):
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))

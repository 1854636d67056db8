"""The experiments' ``--write-docs``: the one mechanism that writes docs/'s generated blocks,
benchmarks/docs_tables.py, loaded by its path (benchmarks/ is a folder of scripts, not a package, and
the helper is no part of the cosim package a user installs)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "docs_tables.py"
if "docs_tables" not in sys.modules:
    _spec = importlib.util.spec_from_file_location("docs_tables", _PATH)
    sys.modules["docs_tables"] = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(sys.modules["docs_tables"])
printed = sys.modules["docs_tables"].printed
write_printed = sys.modules["docs_tables"].write_printed

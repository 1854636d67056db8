"""The examples gallery (docs/gallery.md, docs/gallery/*.png) is what docs/gen/gallery.py writes: each entry
an experiment that exists, takes the arguments the page shows and writes the figure the page shows; the
figures are small PNGs, none missing and none left over. (``make gallery`` runs the experiments; the
suite does not: together they take minutes.)"""

from __future__ import annotations

import importlib.util
import sys
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "gallery"


def _generator():
    spec = importlib.util.spec_from_file_location("docs_gen_gallery", ROOT / "docs" / "gen" / "gallery.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module   # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


GEN = _generator()


def test_the_committed_gallery_page_is_up_to_date():
    assert (ROOT / "docs" / "gallery.md").read_text(encoding="utf-8") == GEN.page(), \
        "docs/gallery.md is out of date: run python docs/gen/gallery.py --page-only"


@pytest.mark.parametrize("example", GEN.EXAMPLES, ids=lambda e: e.script)
def test_each_entry_is_an_experiment_that_writes_its_figure(example):
    source = (ROOT / "experiments" / f"{example.script}.py").read_text(encoding="utf-8")
    declared = set(re.findall(r'add_argument\("(--[\w-]+)"', source))
    assert {a for a in example.args if a.startswith("--")} | {"--out"} <= declared
    # the figure's name is what the script saves (truth_tables names its figures by gate)
    stem = example.figure.removesuffix(".png")
    assert re.search(re.escape(stem.split("_XOR")[0]) + r"[\w{}<>]*\.png", source), example.figure
    assert example.paper in (ROOT / "docs" / "gallery.md").read_text(encoding="utf-8")


def test_the_figures_are_small_pngs_none_missing_none_left_over():
    committed = sorted(FIGURES.glob("*"))
    assert [p.name for p in committed] == sorted(f"{e.script}.png" for e in GEN.EXAMPLES)
    for path in committed:
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", path.name
        assert len(data) < 150_000, f"{path.name}: {len(data)} bytes"
    assert sum(p.stat().st_size for p in committed) < 2_000_000

"""The measured tables of docs/ are written by their scripts (``--write-docs``) between
``<!-- BEGIN generated:NAME -->`` and ``<!-- END generated:NAME -->``: the mechanism (benchmarks/docs_tables.py)
replaces that block and nothing else, atomically, refuses a page whose markers are missing, doubled or out
of order, and every block a script writes exists exactly once in its page. (The times themselves are not
checked: benchmarks print them, tests never assert them.)"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("docs_tables", ROOT / "benchmarks" / "docs_tables.py")
tables = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = tables
spec.loader.exec_module(tables)

PAGE = """# Page

before, with a `<!-- BEGIN generated:x -->` quoted in the text (not on a line of its own)

<!-- BEGIN generated:x -->
| old | table |
<!-- END generated:x -->

after
<!-- BEGIN generated:y -->
keep me
<!-- END generated:y -->
"""


def _docs(tmp_path, text=PAGE, name="x"):
    (tmp_path / "page.md").write_text(text, encoding="utf-8")
    tables.BLOCKS[name] = "page.md"
    return tmp_path


@pytest.fixture(autouse=True)
def _restore_blocks():
    saved = dict(tables.BLOCKS)
    yield
    tables.BLOCKS.clear()
    tables.BLOCKS.update(saved)


def test_the_block_is_replaced_and_nothing_else(tmp_path):
    docs = _docs(tmp_path)
    tables.write_generated("x", ["| new | table |", "|---|---|"], docs=docs)
    text = (docs / "page.md").read_text(encoding="utf-8")
    assert text == PAGE.replace("| old | table |\n", "| new | table |\n|---|---|\n")
    # again: the same page (the markers stay, the block does not grow)
    tables.write_generated("x", ["| new | table |", "|---|---|"], docs=docs)
    assert (docs / "page.md").read_text(encoding="utf-8") == text
    assert [p.name for p in docs.iterdir()] == ["page.md"]   # no temporary file left beside it


@pytest.mark.parametrize("broken, why", [
    (PAGE.replace("<!-- END generated:x -->\n", ""), "found 1 and 0"),
    (PAGE + "<!-- BEGIN generated:x -->\n<!-- END generated:x -->\n", "found 2 and 2"),
    (PAGE.replace("<!-- BEGIN generated:x -->\n| old", "<!-- END generated:x -->\n| old", 1)
         .replace("| old | table |\n<!-- END generated:x -->", "| old | table |\n<!-- BEGIN generated:x -->"),
     "wrong order"),
])
def test_a_page_with_broken_markers_is_refused_and_left_whole(tmp_path, broken, why):
    docs = _docs(tmp_path, broken)
    with pytest.raises(ValueError, match=why) as err:
        tables.write_generated("x", ["new"], docs=docs)
    assert "generated:x" in str(err.value) and "page.md" in str(err.value)
    assert (docs / "page.md").read_text(encoding="utf-8") == broken


def test_an_unknown_block_name_is_refused(tmp_path):
    with pytest.raises(ValueError, match="'nope' is not a generated block"):
        tables.write_generated("nope", ["x"], docs=tmp_path)


def test_every_block_a_script_writes_is_in_its_page_once_and_every_block_has_a_script():
    scripts = {p.name: p.read_text(encoding="utf-8") for p in (ROOT / "benchmarks").glob("*.py")}
    written = {name for text in scripts.values() for name in re.findall(r'write_generated\("(\w+)"', text)}
    assert written == set(tables.BLOCKS)
    assert {"startup", "memory", "oscillator", "work_precision"} <= written
    for name, page in tables.BLOCKS.items():
        text = (ROOT / "docs" / page).read_text(encoding="utf-8")
        begin, end = tables.markers(name)
        assert text.count(f"{begin}\n") == 1 and text.count(f"{end}\n") == 1, f"docs/{page}: {name}"
        tables.replace_block(text, name, ["x"], where=page)   # in order, on lines of their own
    for path in (ROOT / "docs").rglob("*.md"):
        for name in re.findall(r"^<!-- BEGIN generated:(\w+) -->$", path.read_text(encoding="utf-8"), re.M):
            assert tables.BLOCKS.get(name) == path.name, f"{path.name}: {name} has no script"


def test_each_script_offers_write_docs():
    for name in ("startup", "memory", "oscillator", "work_precision"):
        assert 'add_argument("--write-docs"' in (ROOT / "benchmarks" / f"{name}.py").read_text(encoding="utf-8")

"""The measured tables of docs/ are written by their scripts (``--write-docs``) between
``<!-- BEGIN generated:NAME -->`` and ``<!-- END generated:NAME -->``: the mechanism (benchmarks/docs_tables.py)
replaces that block and nothing else, atomically, refuses a page whose markers are missing, doubled or out
of order, and every block a script writes exists exactly once in its page. (The times themselves are not
checked: benchmarks print them, tests never assert them.)"""

from __future__ import annotations

import importlib.util
import re
import subprocess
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


def _written_by(path: Path) -> set[str]:
    return set(re.findall(r'write_(?:generated|printed)\("(\w+)"', path.read_text(encoding="utf-8")))


def test_every_block_a_script_writes_is_in_its_page_once_and_every_block_has_a_script():
    written = {name for folder in ("benchmarks", "experiments") for p in (ROOT / folder).glob("*.py")
               for name in _written_by(p)}
    assert written == set(tables.BLOCKS)
    assert {"startup", "memory", "oscillator", "work_precision", "crawl", "robustness"} <= written
    for name, page in tables.BLOCKS.items():
        text = (ROOT / "docs" / page).read_text(encoding="utf-8")
        begin, end = tables.markers(name)
        assert text.count(f"{begin}\n") == 1 and text.count(f"{end}\n") == 1, f"docs/{page}: {name}"
        tables.replace_block(text, name, ["x"], where=page)   # in order, on lines of their own
    for path in (ROOT / "docs").rglob("*.md"):
        for name in re.findall(r"^<!-- BEGIN generated:(\w+) -->$", path.read_text(encoding="utf-8"), re.M):
            assert tables.BLOCKS.get(name) == path.name, f"{path.name}: {name} has no script"


def test_every_generated_block_in_docs_is_registered_with_the_script_that_writes_it():
    found = {}
    for path in (ROOT / "docs").rglob("*.md"):
        for name in re.findall(r"^<!-- BEGIN generated:(\w+) -->$", path.read_text(encoding="utf-8"), re.M):
            found[name] = path.relative_to(ROOT / "docs").as_posix()
    assert found == tables.BLOCKS
    assert set(tables.SCRIPTS) == set(tables.BLOCKS)
    for name, script in tables.SCRIPTS.items():
        assert name in _written_by(ROOT / script), f"{script} does not write the block {name}"


def _make_recipe(target: str) -> list[str]:
    lines = (ROOT / "Makefile").read_text(encoding="utf-8").splitlines()
    start = lines.index(f"{target}: $(STAMP)")
    recipe = []
    for line in lines[start + 1:]:
        if not line.startswith("\t"):
            break
        recipe.append(line.strip())
    return recipe


def test_make_docs_tables_runs_every_script_once_with_write_docs():
    recipe = _make_recipe("docs-tables")
    for script in tables.SCRIPTS.values():
        runs = [line for line in recipe if f" {script} " in f"{line} "]
        assert len(runs) == 1 and runs[0].endswith("--write-docs"), f"make docs-tables: {script}: {runs}"
    assert len(recipe) == len(set(tables.SCRIPTS.values()))


def test_each_page_shows_the_exact_command_make_runs_for_its_tables():
    for line in _make_recipe("docs-tables"):
        command = line.replace("$(BIN)/python", "python")
        pages = {tables.BLOCKS[name] for name, script in tables.SCRIPTS.items() if f" {script} " in f" {command} "}
        for page in pages:
            assert command in (ROOT / "docs" / page).read_text(encoding="utf-8"), f"docs/{page}: `{command}`"


@pytest.mark.parametrize("script", sorted(set(tables.SCRIPTS.values())))
def test_each_registered_script_accepts_write_docs(script):
    # argparse only (--help exits before any measurement): the script imports and offers the option
    out = subprocess.run([sys.executable, str(ROOT / script), "--help"], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "--write-docs" in out.stdout


def test_printed_output_becomes_a_block_under_the_machine_note(tmp_path, capsys):
    docs = _docs(tmp_path)
    with tables.printed() as lines:
        print("## A heading\n")
        print("| a | b |")
        print("wrote /somewhere/x.png")
        print("## Next")
        print("\n\n| c |", flush=True)
    assert lines == ["## A heading", "", "| a | b |", "wrote /somewhere/x.png", "## Next", "", "", "| c |"]
    assert capsys.readouterr().out.startswith("## A heading\n\n| a | b |\nwrote")   # still printed
    tables.write_printed("x", lines, docs=docs)
    block = (docs / "page.md").read_text(encoding="utf-8").split("<!-- BEGIN generated:x -->\n")[1].split("<!--")[0]
    note, blank, *body = block.splitlines()
    assert note.startswith("load average ") and "cores" in note and blank == ""
    # a heading is no section of the page, and it ends the table above it
    assert body == ["**A heading**", "", "| a | b |", "", "**Next**", "", "| c |"]
    tables.write_printed("x", lines, fenced=True, docs=docs)
    block = (docs / "page.md").read_text(encoding="utf-8").split("<!-- BEGIN generated:x -->\n")[1].split("<!--")[0]
    assert block.splitlines()[2:] == ["```text", "## A heading", "", "| a | b |", "## Next", "", "| c |", "```"]

"""The project's citations of its own documentation resolve, and nothing cites a file outside the repository.

Code, scenes and the README cite ``docs/facts.md §3``, ``docs/facts.md Gaps 6``, ``docs/design.md §3.1``,
``docs/fmi.md §2.5.6`` and the like; each cited section must be a numbered heading of that file
(``## 3. ...``, ``### Gaps 6. ...``, ``#### 2.5.6 ...``).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SEARCHED = ("cosim", "components", "tests", "experiments", "benchmarks", "docs", "README.md")
SUFFIXES = {".py", ".c", ".h", ".toml", ".md", ".txt", ".cfg"}

# one reference: "§3", "§§8-9", "Gaps 6", "Gaps 6-7", "section 2", or a bare dotted number ("2.5.6")
_REF = r"(?:§§?\s?(?P<sec>\d+(?:\.\d+)*)(?:-(?P<sec_to>\d+))?|Gaps (?P<gap>\d+)(?:-(?P<gap_to>\d+))?" \
       r"|section (?P<word>\d+)|(?P<bare>\d{1,2}(?:\.\d{1,2})+)(?![\w.]))"
CITATION = re.compile(r"docs/(?P<doc>[a-z_]+)\.md(?:'s)?(?P<refs>(?:(?:[ :(]|, | and )\s*" + _REF + r")*)")
ONE_REF = re.compile(_REF)
HEADING = re.compile(r"^#+\s+(?:(?P<gaps>Gaps) )?(?P<num>\d+(?:\.\d+)*)\.?\s")
OUTSIDE = re.compile(r"(?<![\w.~-])/work/|\.\./shared\b|(?<![\w-])shared/[A-Z]+\.md|/notes/issue")


def _files():
    for name in SEARCHED:
        path = ROOT / name
        found = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.suffix in SUFFIXES)
        yield from (p for p in found if p.is_file() and "__pycache__" not in p.parts)


def _sections(doc: Path) -> set[str]:
    """The numbered headings of a docs page: "3", "3.1", "Gaps 6"."""
    found = set()
    for line in doc.read_text(encoding="utf-8").splitlines():
        m = HEADING.match(line)
        if m:
            found.add(f"Gaps {m['num']}" if m["gaps"] else m["num"])
    return found


def _expand(first: str, last: str | None, prefix: str = "") -> list[str]:
    if last is None:
        return [prefix + first]
    return [f"{prefix}{n}" for n in range(int(first), int(last) + 1)]


def _cited_sections(refs: str) -> list[str]:
    out = []
    for m in ONE_REF.finditer(refs):
        if m["sec"]:
            out += _expand(m["sec"], m["sec_to"])
        elif m["gap"]:
            out += _expand(m["gap"], m["gap_to"], "Gaps ")
        else:
            out.append(m["word"] or m["bare"])
    return out


def _citations():
    """(file:line, docs page, section or None) for every citation of a docs page in the tree."""
    for path in _files():
        text = path.read_text(encoding="utf-8", errors="replace")
        for lineno, line in enumerate(text.splitlines(), 1):
            for m in CITATION.finditer(line):
                where = f"{path.relative_to(ROOT)}:{lineno}"
                sections = _cited_sections(m["refs"]) or [None]
                yield from ((where, m["doc"], s) for s in sections)


def test_the_tree_cites_its_docs():
    # the checker below must see the citations it is meant to check (a regex that matches nothing passes)
    cited = {(doc, sec) for _, doc, sec in _citations()}
    assert {("facts", "Gaps 6"), ("design", "3"), ("performance", "1"), ("fmi", "2.5.6")} <= cited


def test_every_cited_docs_section_exists():
    headings = {}
    missing = []
    for where, doc, section in _citations():
        page = ROOT / "docs" / f"{doc}.md"
        if not page.is_file():
            missing.append(f"{where}: docs/{doc}.md does not exist")
            continue
        headings.setdefault(doc, _sections(page))
        if section is not None and section not in headings[doc]:
            missing.append(f"{where}: docs/{doc}.md has no heading {section!r}")
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize("doc", ["facts", "design", "performance", "fmi", "references"])
def test_docs_pages_exist(doc):
    assert (ROOT / "docs" / f"{doc}.md").is_file()


def test_no_file_cites_a_path_outside_the_repository():
    offending = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
                 for path in _files() if path.name != Path(__file__).name
                 for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
                 if OUTSIDE.search(line)]
    assert not offending, "\n".join(offending)

"""Write the component reference (docs/reference/components.md) from the components' own declarations.

Every parameter's unit, default, bounds, choices, documentation and source come from its ``param(...)``
declaration, as ``cosim.component_types()`` returns them, and every input and output from the component
built with its defaults; nothing on the page is written by hand. A source that cites a docs page, a
section of one, a reference of docs/references.md ("[SM] Fig. S6A", "ISO 8778") or a source tag of
docs/facts.md ("Est.", "Lit.") becomes a link to it; tests/test_docs_reference.py fails when a cited
entry does not exist or when the committed page is not what this script writes.

    python docs/gen/components.py [--check]

``--check`` writes nothing and exits 1 if docs/reference/components.md is out of date.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

from markdown.extensions.toc import slugify

import cosim

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
PAGE = DOCS / "reference" / "components.md"

# a work of docs/references.md cited by name in a source: the anchor its entry carries (<a id="...">)
NAMED = {r"\[SM\](?: Figs?\. S\d+[A-Z]?)?": "ref-sm", r"\[MT\]": "ref-mt", r"\[R18\]": "ref-r18", r"\[P19\]": "ref-p19",
         r"\[P19b\]": "ref-p19b", r"(?<!\] )\bFigs?\. S\d+[A-Z]?": "ref-sm", r"\bISO 8778\b": "ref-iso8778",
         r"\bISO 6358\b": "ref-iso6358", r"\bMoran & Shapiro\b": "ref-moran", r"\bCGPM\b": "ref-cgpm"}
# the source tags and confidence letters defined at the top of docs/facts.md
TAGS = r"\bEst\.|\bLit\.|(?<=\()[LHM](?=\))|(?<=, )[LHM](?=\))"
# "docs/facts.md §2", "docs/facts.md Gaps 2-3", "docs/performance.md §1", "docs/robot.md"; a bare "Gaps N" is facts.md's
DOC = re.compile(r"docs/(?P<page>[a-z_]+)\.md(?: (?:§(?P<sec>\d+(?:\.\d+)*)|Gaps (?P<gap>\d+)))?")
BARE_GAPS = re.compile(r"(?<!md )\bGaps (?P<gap>\d+)")
# anything that looks like a citation: each must be one of the above (tests/test_docs_reference.py)
CITATION_LIKE = re.compile(r"docs/\S+?\.md|\[[A-Za-z][\w.]*\]|\bFigs?\. S\d+|\bISO \d+|\bGaps \d+|§\s?\d+")


@lru_cache(maxsize=None)
def headings(page: str) -> dict[str, str]:
    """The numbered headings of docs/<page>.md: "3" / "3.1" / "Gaps 6" -> the anchor MkDocs gives it."""
    found = {}
    for line in (DOCS / f"{page}.md").read_text(encoding="utf-8").splitlines():
        m = re.match(r"^#+\s+((?:(Gaps) )?(\d+(?:\.\d+)*)\.?\s.*)$", line)
        if m:
            found[f"Gaps {m[3]}" if m[2] else m[3]] = slugify(m[1].strip(), "-")
    return found


@lru_cache(maxsize=None)
def anchors(page: str) -> frozenset[str]:
    """The explicit ``<a id="...">`` anchors of docs/<page>.md."""
    return frozenset(re.findall(r'<a id="([\w-]+)"', (DOCS / f"{page}.md").read_text(encoding="utf-8")))


def _doc_link(page: str, section: str | None) -> str | None:
    """The link from docs/reference/ to a docs page or one of its numbered sections; None if missing."""
    if not (DOCS / f"{page}.md").is_file():
        return None
    if section is None:
        return f"../{page}.md"
    anchor = headings(page).get(section)
    return f"../{page}.md#{anchor}" if anchor else None


def citations(source: str) -> list[tuple[int, int, str | None]]:
    """The citations in a parameter's source: (start, end, link or None when it does not resolve)."""
    spans = []
    for m in DOC.finditer(source):
        section = m["sec"] or (f"Gaps {m['gap']}" if m["gap"] else None)
        spans.append((m.start(), m.end(), _doc_link(m["page"], section)))
    for m in BARE_GAPS.finditer(source):
        spans.append((m.start(), m.end(), _doc_link("facts", f"Gaps {m['gap']}")))
    for pattern, anchor in NAMED.items():
        link = f"../references.md#{anchor}" if anchor in anchors("references") else None
        spans += [(m.start(), m.end(), link) for m in re.finditer(pattern, source)]
    tags = "../facts.md#source-tags" if "source-tags" in anchors("facts") else None
    spans += [(m.start(), m.end(), tags) for m in re.finditer(TAGS, source)]
    spans.sort()
    kept = []   # drop spans inside an earlier one ("Gaps 3" of "docs/facts.md Gaps 3")
    for span in spans:
        if not kept or span[0] >= kept[-1][1]:
            kept.append(span)
    return kept


def unresolved(source: str) -> list[str]:
    """What in ``source`` looks like a citation but does not resolve to an entry of the docs."""
    spans = citations(source)
    bad = [source[a:b] for a, b, link in spans if link is None]
    covered = [(a, b) for a, b, link in spans if link is not None]
    for m in CITATION_LIKE.finditer(source):
        if not any(a <= m.start() and m.end() <= b for a, b in covered):
            bad.append(m.group())
    return sorted(set(bad))


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def linked(source: str) -> str:
    """``source`` as a table cell, each resolved citation a link."""
    source = " ".join(source.split())
    out, pos = [], 0
    for a, b, link in citations(source):
        out.append(source[pos:a].replace("|", "\\|"))
        out.append(f"[{source[a:b]}]({link})" if link else source[a:b])
        pos = b
    out.append(source[pos:].replace("|", "\\|"))
    return "".join(out)


def _default(p) -> str:
    if p.required:
        return "required"
    if p.default is None:
        return "from the environment" if "environment" in p.doc else "none"
    if isinstance(p.default, str):
        return f'`"{p.default}"`'
    if isinstance(p.default, (tuple, list)):
        return f"`{list(p.default)}`" if p.default else "`[]`"
    if isinstance(p.default, bool):
        return f"`{str(p.default).lower()}`"
    return f"`{p.default!r}`"


def _allowed(p) -> str:
    if p.choices:
        return "one of " + ", ".join(f'`"{c}"`' for c in p.choices)
    return f"`{p.bounds}`" if p.bounds else ""


def section(info) -> list[str]:
    lines = [f"## {info.type}", "", _cell(info.summary), ""]
    if info.parameters:
        lines += ["**Parameters**", "", "| name | unit | default | allowed | meaning | source |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| `{p.name}` | {_cell(p.unit) or '–'} | {_default(p)} | {_allowed(p)} | {_cell(p.doc)} | "
                  f"{linked(p.source)} |" for p in info.parameters.values()]
        lines.append("")
    if info.note:
        lines += [f"Inputs and outputs: {_cell(info.note)}.", ""]
    for title, ports in (("Inputs", info.inputs), ("Outputs", info.outputs)):
        if ports:
            lines += [f"**{title}**", "", "| name | unit | meaning |", "|---|---|---|"]
            lines += [f"| `{v.name}` | {_cell(v.unit) or '–'} | {_cell(v.description)} |" for v in ports]
            lines.append("")
    return lines


def page() -> str:
    types = cosim.component_types()
    lines = ["# Component reference", "",
             "<!-- written by `python docs/gen/components.py` from the components' declarations; "
             "do not edit by hand -->", "",
             "Every component type a scene may name with `type = \"...\"`: its parameters (SI units; a scene "
             "may give any unit pint converts, e.g. `\"25 kPa\"`), its inputs (what a `[[connect]]` or the "
             "environment feeds it) and its outputs (what other components and the results file see as "
             "`name.output`). `cosim info TYPE` and `cosim.component_type(\"TYPE\")` print the same data. A "
             "source cites [facts.md](../facts.md) (the numbers behind the defaults), "
             "[references.md](../references.md) (the papers and standards) or another page; **Est.** is an "
             "estimate made for cosim and **Lit.** a literature value ([source tags](../facts.md#source-tags)).",
             "", " · ".join(f"[{name}](#{slugify(name, '-')})" for name in types), ""]
    for info in types.values():
        lines += section(info)
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the committed page is out of date")
    args = ap.parse_args(argv)
    text = page()
    if args.check:
        current = PAGE.read_text(encoding="utf-8") if PAGE.is_file() else ""
        if current != text:
            print(f"{PAGE.relative_to(ROOT)} is out of date: run python docs/gen/components.py", file=sys.stderr)
            return 1
        return 0
    PAGE.parent.mkdir(parents=True, exist_ok=True)
    tmp = PAGE.with_suffix(".md.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, PAGE)
    print(f"wrote {PAGE.relative_to(ROOT)} ({len(cosim.component_types())} component types)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

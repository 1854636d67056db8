"""The component reference (docs/reference/components.md) is what docs/gen/components.py writes from the
declarations, and every citation in a parameter's ``source`` resolves to an entry of the docs."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

import cosim

ROOT = Path(__file__).resolve().parents[1]


def _generator():
    spec = importlib.util.spec_from_file_location("docs_gen_components", ROOT / "docs" / "gen" / "components.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module   # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


GEN = _generator()


def test_the_committed_component_reference_is_up_to_date():
    committed = (ROOT / "docs" / "reference" / "components.md").read_text(encoding="utf-8")
    assert committed == GEN.page(), "docs/reference/components.md is out of date: run python docs/gen/components.py"


def test_the_reference_lists_every_type_and_parameter():
    text = GEN.page()
    for name, info in cosim.component_types().items():
        assert f"\n## {name}\n" in text
        for p in info.parameters:
            assert f"| `{p}` |" in text, f"{name}.{p}"


def _sources():
    return [(f"{name}.{p.name}", p.source) for name, info in cosim.component_types().items()
            for p in info.parameters.values()]


def test_every_cited_source_resolves_to_an_entry_of_the_docs():
    bad = [f"{where}: {GEN.unresolved(source)} in {source!r}" for where, source in _sources()
           if GEN.unresolved(source)]
    assert not bad, "\n".join(bad)


def test_the_sources_do_cite():
    # the check above must see citations (a resolver that finds none passes everything)
    links = {link for _, source in _sources() for _, _, link in GEN.citations(source)}
    assert {"../references.md#ref-sm", "../references.md#ref-iso8778", "../facts.md#source-tags"} <= links
    assert any(link.startswith("../facts.md#gaps-") for link in links)


DOCS = "docs/"   # spelled apart, so that tests/test_docs_citations.py does not take these for the tree's citations


@pytest.mark.parametrize("source, bad", [
    ("[XY] Fig. 3", "[XY]"),                          # a reference key docs/references.md does not hold
    (f"{DOCS}facts.md §99", f"{DOCS}facts.md §99"),   # a section that does not exist
    (f"{DOCS}facts.md Gaps 42", f"{DOCS}facts.md Gaps 42"),
    (f"{DOCS}nowhere.md", f"{DOCS}nowhere.md"),
    ("as ISO 1234 says", "ISO 1234"),                 # a standard with no entry
    ("(Gaps 77: a bare gap)", "Gaps 77"),
])
def test_a_citation_that_does_not_resolve_is_found(source, bad):
    assert bad in GEN.unresolved(source)


def test_resolved_citations_become_links():
    cell = GEN.linked("[SM] Fig. S6A fit (docs/facts.md §2, H)")
    assert "[[SM] Fig. S6A](../references.md#ref-sm)" in cell
    assert "[docs/facts.md §2](../facts.md#2-the-pneumatic-actuator)" in cell
    assert cell.endswith("[H](../facts.md#source-tags))")

"""The documentation site builds offline with ``mkdocs build --strict`` (as ``make docs``), and a broken
internal link fails that build (so CI, which runs the suite, catches it)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

def _build(config: Path, site: Path) -> subprocess.CompletedProcess:
    # not --quiet: it hides the warnings that --strict counts, and the build then passes anything
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config),
                           "-d", str(site)], capture_output=True, text=True, cwd=config.parent, timeout=300)


def test_the_docs_build_strict(tmp_path):
    proc = _build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    site = tmp_path / "site"
    # every page of the nav became a page of the site, the generated ones included
    for page in ("index", "api", "guide", "reference/components", "gallery", "results", "facts", "references"):
        assert (site / f"{page}.html").is_file(), page
    assert (site / "gallery" / "pressure_oscillation.png").is_file()


@pytest.mark.parametrize("broken", ["[x](no_such_page.md)", "[x](facts.md#no-such-heading)"])
def test_a_broken_internal_link_fails_the_build(tmp_path, broken):
    # the same site in a copy, with one broken link: the strict build must refuse it
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    shutil.copy(ROOT / "mkdocs.yml", tmp_path / "mkdocs.yml")
    page = tmp_path / "docs" / "verification.md"
    page.write_text(page.read_text(encoding="utf-8") + f"\nSee {broken}.\n", encoding="utf-8")
    proc = _build(tmp_path / "mkdocs.yml", tmp_path / "site")
    assert proc.returncode != 0
    assert broken.split("(")[1].rstrip(")").split("#")[-1] in proc.stdout + proc.stderr

"""The install is conventional and quiet: every package of the tree is listed in pyproject.toml and every
data file it ships is declared (setuptools warns about, or silently drops, anything else), under a
distribution name of our own; ``import cosim`` and ``cosim --help`` load none of the heavy libraries."""

from __future__ import annotations

import fnmatch
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SETUP = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
#: the folders of the installed packages (cosim.components lives in components/)
DIRS = {"cosim": ROOT / "cosim", **{name: ROOT / folder for name, folder in SETUP.get("package-dir", {}).items()}}
HEAVY = ("matplotlib", "dask", "xarray", "pint", "netCDF4", "scipy", "pandas")


def _folder(package: str) -> Path:
    """Where a package's files are, following package-dir."""
    for name in sorted(DIRS, key=len, reverse=True):
        if package == name or package.startswith(name + "."):
            return DIRS[name].joinpath(*package[len(name):].split(".")[1:])
    raise AssertionError(f"{package}: under no package folder")


def _tracked() -> list[str]:
    out = subprocess.run(["git", "ls-files", *DIRS.values()], cwd=ROOT, capture_output=True, text=True)
    if out.returncode or not out.stdout:
        pytest.skip("not a git checkout")
    return out.stdout.split()


def _tree_packages() -> set[str]:
    """Every folder of the package tree that holds a tracked file: a package, or a folder of data
    files (scenes, C sources), which setuptools wants listed as a package too."""
    found = set()
    for rel in _tracked():
        folder = (ROOT / rel).parent
        for name, top in DIRS.items():
            if folder == top or top in folder.parents:
                found.add(".".join([name, *folder.relative_to(top).parts]))
    return found


def test_every_package_is_listed():
    listed = set(SETUP["packages"])
    assert listed == _tree_packages(), (f"missing from [tool.setuptools] packages: {_tree_packages() - listed}; "
                                        f"listed but not in the tree: {listed - _tree_packages()}")


def test_every_data_file_is_declared():
    tracked = set(_tracked())
    declared = SETUP.get("package-data", {})
    undeclared = []
    for package in SETUP["packages"]:
        folder = _folder(package)
        for path in folder.iterdir():
            rel = path.relative_to(ROOT).as_posix()
            if path.is_file() and path.suffix != ".py" and rel in tracked and \
                    not any(fnmatch.fnmatch(path.name, pat) for pat in declared.get(package, ())):
                undeclared.append(rel)
    assert not undeclared, f"data files not in [tool.setuptools.package-data]: {undeclared}"


def test_distribution_name_is_our_own():
    name = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["name"]
    assert name != "cosim"   # taken on the package index by an unrelated project


@pytest.mark.parametrize("code", ["import cosim",
                                  "import sys; sys.argv = ['cosim', '--help']\n"
                                  "import cosim.cli\ntry:\n    cosim.cli.main()\nexcept SystemExit:\n    pass"])
def test_start_up_loads_no_heavy_library(code):
    """What ``import cosim`` and ``cosim --help`` load (their start-up time is measured by
    benchmarks/startup.py; tests never assert times)."""
    check = code + f"\nimport sys\nprint('loaded:', *(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, check=True).stdout
    assert out.splitlines()[-1] == "loaded:"

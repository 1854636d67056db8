"""Property-based attack on the scene boundary (hypothesis): the bundled oscillator scene with random
mutations -- any key, any depth, any kind of value -- run through the command line.

Invariants, whatever the mutation: the command returns 0 or 2 (never a traceback), a refused scene
writes no netCDF file, nothing is written outside the working folder, and every run ends within a
bounded time (the wall-clock limit stops long ones cleanly).
"""

import contextlib
import io
import os
import tempfile
import time
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from cosim.cli import main
from cosim.io.scene import bundled

BASE = tomllib.loads(bundled("oscillator").read_text())


def _paths(table, prefix=()):
    for key, value in table.items():
        yield prefix + (key,)
        if isinstance(value, dict):
            yield from _paths(value, prefix + (key,))


PATHS = sorted(set(_paths(BASE))) + [("solver", "nonsense"), ("components", "ghost", "type"),
                                     ("experiment", "record"), ("environment", "temperature"),
                                     ("components", "valve", "params", "fidelity"), ("meta", "name")]

SCALARS = st.one_of(
    st.integers(min_value=-(2 ** 63), max_value=2 ** 63 - 1), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.text(max_size=20),
    st.sampled_from(["25 kPa", "-3 s", "1e400 Pa", "10 mL", "20 delta_degC", "2 kPa**99999", "nan kPa",
                     "0 s", "1 ms", "1e9 s", "../..", "", "\x00", "membrane", "sparse", "valve.*",
                     "1e-300", "inf", "100 degC", "3 furlongs"]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)
MUTATIONS = st.lists(st.tuples(st.sampled_from(PATHS), VALUES | st.just("<delete>")), min_size=1, max_size=3)


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(v), repr(v))
    if isinstance(v, str):
        return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in v) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{_toml_value(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"


def _dump(table, prefix=""):
    """A small TOML writer (values inline, tables as sections) for the mutated scene."""
    lines, sub = [], []
    for key, value in table.items():
        name = _toml_value(str(key))
        if isinstance(value, dict) and all(isinstance(x, dict) for x in value.values()) and value:
            sub.append((f"{prefix}{name}", value))
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            for item in value:
                sub.append((f"[{prefix}{name}]", item))
        else:
            lines.append(f"{name} = {_toml_value(value)}")
    out = "\n".join(lines) + "\n"
    for header, value in sub:
        if header.startswith("["):
            out += f"\n[{header}]\n" + _dump(value).split("\n\n[")[0]
        else:
            out += f"\n[{header}]\n" + _dump(value, header + ".")
    return out


def _mutate(base, mutations):
    import copy
    data = copy.deepcopy(base)
    for path, value in mutations:
        node = data
        for key in path[:-1]:
            if not isinstance(node.get(key), dict):
                node[key] = {}
            node = node[key]
        if value == "<delete>":
            node.pop(path[-1], None)
        else:
            node[path[-1]] = value
    return data


@pytest.mark.slow
@settings(max_examples=int(os.environ.get("COSIM_FUZZ_EXAMPLES", "60")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(MUTATIONS)
def test_mutated_scenes_never_crash_hang_or_write_out_of_place(mutations):
    data = _mutate(BASE, mutations)
    with tempfile.TemporaryDirectory() as root:
        work = Path(root) / "work"
        work.mkdir()
        scene = work / "scene.toml"
        scene.write_text(_dump(data))
        cwd = os.getcwd()
        err = io.StringIO()
        t0 = time.perf_counter()
        try:
            os.chdir(work)
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                code = main(["run", str(scene), "--no-plot", "--max-wall", "3"])
        finally:
            os.chdir(cwd)
        assert code in (0, 2, 3), err.getvalue()           # done, refused, or a solve that failed
        assert time.perf_counter() - t0 < 60
        outside = sorted(p.name for p in Path(root).iterdir())
        assert outside == ["work"], outside                     # nothing beside the working folder
        written = sorted(p.name for p in work.iterdir() if p.name != "scene.toml")
        assert not any(name.endswith(".cosim-tmp") for name in written)
        if code == 2 and err.getvalue().startswith("error: ") and "problem" in err.getvalue():
            assert not [n for n in written if n.endswith(".nc")], (written, err.getvalue())

"""Golden results: replay every case of tests/golden/golden.json (recorded by tests/golden/record.py
from black-box entry points: the cosim CLI, the experiment scripts, exported FMUs under fmpy) and
require the same numbers to the bit.

On the machine the fingerprints were recorded on (same CPU model, glibc, numpy and scikit-sundae) every
array's sha256 must match. Elsewhere the arrays' stored samples (first, last and 6 evenly spaced
values) and numeric attributes are compared with rtol 1e-12 instead.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
SLOW_SECONDS = 10.0
RTOL = 1e-12


def _load_record():
    spec = importlib.util.spec_from_file_location("golden_record", GOLDEN_DIR / "record.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


record = _load_record()
GOLDEN = json.loads((GOLDEN_DIR / "golden.json").read_text())
EXPECTED = record.unpack(GOLDEN)


def _params():
    out = []
    for name in sorted(GOLDEN["cases"]):
        slow = max(GOLDEN["timings"].get(name, [0.0])) > SLOW_SECONDS
        out.append(pytest.param(name, id=name, marks=[pytest.mark.slow] if slow else []))
    return out


@pytest.fixture(scope="module")
def same_machine():
    return record.machine_signature() == GOLDEN["machine"]


def _close(a: float, b: float) -> bool:
    if isinstance(a, float) and math.isnan(a) or isinstance(b, float) and math.isnan(b):
        return isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    return a == b or abs(a - b) <= RTOL * max(abs(a), abs(b))


def _diag(fp: dict | None) -> str:
    if fp is None:
        return "missing"
    return f"last {fp.get('last')!r}, max|.| {fp.get('maxabs')!r}, dtype {fp['dtype']}, shape {fp['shape']}"


def _compare_var(exp: dict, got: dict | None, exact: bool) -> bool:
    if got is None:
        return False
    if exact:
        return exp["sha256"] == got["sha256"] and exp["dtype"] == got["dtype"] and exp["shape"] == got["shape"]
    if exp["dtype"] != got["dtype"] or exp["shape"] != got["shape"]:
        return False
    if "samples" not in exp:     # strings and empty arrays: only the hash
        return exp["sha256"] == got["sha256"]
    es, gs = exp["samples"], got["samples"]
    if len(es) == 1 and len(gs) > 1:     # stored as constant: every sample must equal it
        es = es * len(gs)
    elif len(gs) == 1 and len(es) > 1:
        gs = gs * len(es)
    return len(es) == len(gs) and all(_close(a, b) for a, b in zip(es, gs))


@pytest.mark.parametrize("name", _params())
def test_golden(name, tmp_path, same_machine):
    case = dict(GOLDEN["cases"][name])
    got, wall, _ = record.run_case(case, tmp_path)
    expected = EXPECTED[name]
    problems = []
    if set(expected) - set(got):     # COSIM_CACHE_DIR: record.subprocess_env sets it only if unset
        problems.append(f"output files missing: {sorted(set(expected) - set(got))} (got {sorted(got)})")
    for f in sorted(expected):
        if f not in got:
            continue
        for k, exp in sorted(expected[f]["vars"].items()):
            g = got[f]["vars"].get(k)
            if not _compare_var(exp, g, same_machine):
                problems.append(f"{f}:{k}: expected {_diag(exp)}; got {_diag(g)}")
        for k, exp in sorted(expected[f]["attrs"].items()):
            g = got[f]["attrs"].get(k)
            ok = g is not None and (json.dumps(g) == json.dumps(exp) if same_machine else _close(float(exp), float(g)))
            if not ok:
                problems.append(f"{f}:{k} (attribute): expected {exp!r}, got {g!r}")
    mode = "bitwise (sha256)" if same_machine else f"samples at rtol {RTOL:g} (machine signature differs)"
    assert not problems, (f"{name}: {len(problems)} fingerprints differ, compared {mode}\n"
                          f"command: {record.command_line(case)}\n" + "\n".join(problems))

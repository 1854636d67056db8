"""A scene table (nested dicts of strings, numbers, flags and lists, quantities in SI) written as
TOML that :func:`cosim.io.scene.load` reads back to the same values (floats by their shortest
round-tripping repr, so a written design reruns bit for bit)."""

from __future__ import annotations

import json
import math
import re

__all__ = ["dumps"]

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)      # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} ({type(v).__name__}) as TOML")


def dumps(data: dict, header: str = "") -> str:
    """The table as TOML: top-level scalars first, then one [section] per table (components one
    [components.NAME] each), arrays of tables ([[connections]]) last."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    tables, arrays = [], []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, table in tables:
        nested = k == "components" or k == "modules"
        if not nested:
            lines += ["", f"[{_key(k)}]"] + [f"{_key(a)} = {_value(b)}" for a, b in table.items()]
            continue
        for name, sub in table.items():
            lines += ["", f"[{_key(k)}.{_key(name)}]"] + [f"{_key(a)} = {_value(b)}" for a, b in sub.items()]
    for k, items in arrays:
        for item in items:
            lines += ["", f"[[{_key(k)}]]"] + [f"{_key(a)} = {_value(b)}" for a, b in item.items()]
    return "\n".join(lines).lstrip("\n") + "\n"

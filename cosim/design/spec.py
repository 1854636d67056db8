"""The design file: a base scene, free parameters with bounds, objectives and constraints as run
metrics, a method and a budget; read and checked (every problem named) before anything runs.

The parameters, metrics, ``[set]`` and ``[[connect]]`` are checked by the sweep's own loader
(:func:`cosim.sweep.loads`, the same key paths, units and metric names as a sweep file), so a
design accepts exactly the scene values a sweep can vary.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from cosim.core import units
from cosim.io import scene as scene_io
from cosim.sweep import Axis, Sweep, SweepError
from cosim.sweep import loads as sweep_loads
from cosim.sweep.spec import bundled_in, file_or_bundled
from cosim.design import toml

__all__ = ["Design", "Parameter", "Objective", "Constraint", "DesignError", "load", "loads", "bundled",
           "design_path", "METHODS", "BUNDLED"]

BUNDLED = scene_io.BUNDLED / "designs"
#: method -> (what it is, takes several objectives)
METHODS = {"cmaes": ("CMA-ES, global, derivative-free (the cma package)", False),
           "nelder-mead": ("Nelder-Mead with bounds, local (scipy.optimize.minimize)", False),
           "tpe": ("Tree-structured Parzen estimator, global (optuna)", False),
           "nsga2": ("NSGA-II, a multi-objective front (optuna)", True),
           "grid": ("a plain grid of the budget (the baseline)", True)}
MAX_BUDGET = 100_000
_TOP = ("design", "set", "connect", "parameter", "objective", "constraint")
_DESIGN = ("name", "description", "scene", "method", "budget", "batch", "seed", "sigma", "imports")
_GOALS = ("min", "max", "target")
_METRIC_INDEX = re.compile(r"^sweep\.metrics\[(\d+)\]")
_GRID_INDEX = re.compile(r"^grid\[(\d+)\](\.values\[(\d)\])?")


class DesignError(SweepError):
    """Problems in a design file, each as (key, message); all reported at once, before anything runs."""

    def __init__(self, problems):
        super().__init__(problems)
        self.args = (self.args[0].replace("in the sweep file", "in the design file"),)


@dataclass(frozen=True)
class Parameter:
    name: str
    axes: tuple[Axis, ...]    # the scene keys it sets (tied keys move together); values unused
    low: float                # SI
    high: float
    start: float
    integer: bool

    @property
    def unit(self) -> str:
        return self.axes[0].unit


@dataclass(frozen=True)
class Objective:
    metric: str               # as a sweep names it, e.g. "period" or "speed:gait"
    column: str
    goal: str                 # min | max | target
    target: float = math.nan


@dataclass(frozen=True)
class Constraint:
    metric: str
    column: str
    low: float = -math.inf
    high: float = math.inf


@dataclass
class Design:
    name: str
    path: str
    text: str
    description: str
    method: str
    budget: int
    batch: int
    seed: int
    sigma: float
    parameters: list[Parameter]
    objectives: list[Objective]
    constraints: list[Constraint]
    sweep: Sweep              # the base sweep: base scene, metrics, record, imports
    units: dict = field(default_factory=dict)    # metric column -> SI unit


def bundled(name: str) -> Path:
    """A design file shipped with the package (``cosim/scenes/designs/NAME.toml``)."""
    return bundled_in(BUNDLED, name, "design", DesignError)


def design_path(arg: str) -> Path:
    """A design file (a .toml name, an existing file or a path), else the name of a bundled design."""
    return file_or_bundled(arg, BUNDLED, "design", DesignError)


def load(path: str | os.PathLike, overrides: dict | None = None) -> Design:
    path = Path(path)
    try:
        text = scene_io._decode(path.read_bytes(), path)
    except OSError as exc:
        raise DesignError([("design", f"cannot read {path}: {exc.strerror}")]) from None
    except SweepError as exc:
        raise DesignError(exc.problems) from None
    return loads(text, source=str(path), folder=path.parent, overrides=overrides)


def loads(text: str, source: str = "<string>", folder: str | os.PathLike = ".",
          overrides: dict | None = None) -> Design:
    """Read and check a design (TOML text); DesignError names every problem."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignError([("design", f"{source} is not valid TOML: {exc}")]) from None
    except RecursionError:
        raise DesignError([("design", f"{source} nests arrays or tables too deeply")]) from None
    problems: list[tuple[str, str]] = []
    scene_io._unknown(problems, "", data, _TOP)
    table = data.get("design", {})
    if not isinstance(table, dict):
        raise DesignError([("design", f"expected a table [design], got {table!r}")])
    scene_io._unknown(problems, "design", table, _DESIGN)
    settings = _settings(problems, table)
    params = _tables(problems, data, "parameter")
    objectives = _tables(problems, data, "objective")
    constraints = _tables(problems, data, "constraint")
    if not params:
        problems.append(("parameter", "no free parameter: add [[parameter]] tables (key, low, high)"))
    if not objectives:
        problems.append(("objective", "no objective: add an [[objective]] table (metric, goal)"))
    keys, owner = _keys(problems, params)
    metrics = [_metric(problems, f"objective[{i}]", o) for i, o in enumerate(objectives)] + \
        [_metric(problems, f"constraint[{i}]", c) for i, c in enumerate(constraints)]
    where = [f"objective[{i}].metric" for i in range(len(objectives))] + \
        [f"constraint[{i}].metric" for i in range(len(constraints))]
    sweep_table = {"name": str(table.get("name") or Path(source).stem), "scene": table.get("scene", "oscillator"),
                   "metrics": [m for m in metrics if m] or ["period"],
                   "imports": ["cosim.design.metrics", *_list(table.get("imports", []))]}
    sweep_data = {"sweep": sweep_table, "set": data.get("set", {}),
                  "grid": [{"name": f"p{i}", "key": k, "values": [lo, hi]} for i, (k, lo, hi) in enumerate(keys)]}
    if "connect" in data:
        sweep_data["connect"] = data["connect"]
    sw = _sweep(problems, sweep_data, source, folder, overrides, owner,
                [(w, m) for w, m in zip(where, metrics) if m])
    if problems or sw is None:
        raise DesignError(problems)
    design = _build(problems, data, table, settings, params, objectives, constraints, sw, source, text)
    if problems:
        raise DesignError(problems)
    return design


def _list(value):
    return value if isinstance(value, list) else [value]


def _settings(problems, table) -> dict:
    method = table.get("method", "cmaes")
    if method not in METHODS:
        problems.append(("design.method", f"{method!r}: expected one of {', '.join(METHODS)}"))
    out = {"method": method}
    for key, default, lo, hi in (("budget", None, 1, MAX_BUDGET), ("batch", 8, 1, 10_000), ("seed", 1, 1, 2 ** 31 - 1)):
        value = table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            need = "required: " if value is None else ""
            problems.append((f"design.{key}", f"{need}{value!r}: expected an integer from {lo} to {hi}"))
        out[key] = value
    sigma = table.get("sigma", 0.3)
    if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not 0 < sigma <= 1:
        problems.append(("design.sigma", f"{sigma!r}: expected the initial step as a fraction of each range, in (0, 1]"))
    out["sigma"] = sigma
    return out


def _tables(problems, data, key) -> list[dict]:
    items = data.get(key, [])
    if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
        problems.append((key, f"expected [[{key}]] tables"))
        return []
    return items


def _keys(problems, params):
    """(key, low, high) per scene key of every parameter, and which parameter each came from."""
    keys, owner = [], []
    for i, p in enumerate(params):
        scene_io._unknown(problems, f"parameter[{i}]", p, ("name", "key", "keys", "low", "high", "start"))
        ks = p.get("keys", [p.get("key")]) if "keys" in p else [p.get("key")]
        if not isinstance(ks, list) or not ks or not all(isinstance(k, str) for k in ks):
            problems.append((f"parameter[{i}].key", f"{p.get('key', p.get('keys'))!r}: required, the scene value "
                             "to design, e.g. \"components.valve.params.snap_pressure\" (or keys = [...] tied)"))
            continue
        for k in ("low", "high"):
            if k not in p:
                problems.append((f"parameter[{i}].{k}", "required: the bound, a quantity such as \"16 kPa\""))
        if "low" in p and "high" in p:
            for k in ks:
                keys.append((k, p["low"], p["high"]))
                owner.append(i)
    return keys, owner


def _metric(problems, where, entry) -> str | None:
    metric = entry.get("metric")
    if not isinstance(metric, str) or not metric.strip():
        problems.append((f"{where}.metric", f"{metric!r}: required, a run metric such as \"period\" or \"speed\""))
        return None
    return metric.strip()


def _sweep(problems, sweep_data, source, folder, overrides, owner, metric_where):
    """The base sweep (checked by the sweep loader); its problems renamed to the design's keys."""
    try:
        return sweep_loads(toml.dumps(sweep_data), source=source, folder=folder, overrides=overrides)
    except SweepError as exc:
        for key, msg in exc.problems:
            m, g = _METRIC_INDEX.match(key), _GRID_INDEX.match(key)
            if m:
                key = metric_where[int(m.group(1))][0]
            elif key == "sweep" and "names no variable" in msg:     # a variable a metric reads
                named = msg.split("'")[1] if "'" in msg else ""
                key = next((w for w, metric in metric_where if named and named in metric), "objective")
            elif g:
                i = owner[int(g.group(1))]
                key = f"parameter[{i}]" + ({"0": ".low", "1": ".high"}[g.group(3)] if g.group(3) else ".key")
                msg = msg.replace("grid", "parameter")
            problems.append((key, msg))
        return None
    except TypeError as exc:
        problems.append(("set", str(exc)))
        return None


def _quantity(problems, where, raw, unit):
    try:
        if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
            raise units.UnitProblem(f"{raw!r}: expected a number or a quantity")
        x = units.to_si(raw, unit or "1") if unit else float(raw)
        if not math.isfinite(x):
            raise units.UnitProblem(f"{raw!r}: expected a finite value")
        return x
    except (units.UnitProblem, ValueError) as exc:
        problems.append((where, str(exc)))
        return None


def _parameters(problems, params, sw) -> list[Parameter]:
    out, k = [], 0
    for i, p in enumerate(params):
        n = len(p["keys"]) if "keys" in p else 1
        axes = tuple(d.axes[0] for d in sw.dims[k:k + n])
        k += n
        lows, highs = {a.values[0] for a in axes}, {a.values[1] for a in axes}
        lo, hi = axes[0].values
        kinds = {a.kind for a in axes}
        if not kinds <= {"number", "int"} or len(kinds) > 1:
            problems.append((f"parameter[{i}].key", f"{axes[0].key} takes {axes[0].kind.split(':')[0]} values; "
                             "a design parameter must be a number (or an integer)"))
            continue
        if len({a.unit for a in axes}) > 1 or len(lows) > 1 or len(highs) > 1:
            problems.append((f"parameter[{i}].keys", "tied keys need the same unit"))
            continue
        if not lo < hi:
            problems.append((f"parameter[{i}]", f"empty or inverted bounds: low {lo:g} >= high {hi:g} {axes[0].unit}"))
            continue
        start = (lo + hi) / 2
        if "start" in p:
            start = _quantity(problems, f"parameter[{i}].start", p["start"], axes[0].unit)
            if start is not None and not lo <= start <= hi:
                problems.append((f"parameter[{i}].start", f"{start:g} {axes[0].unit} lies outside [{lo:g}, {hi:g}]"))
        name = str(p.get("name") or axes[0].key.split(".")[-1])
        out.append(Parameter(name, axes, lo, hi, start if start is not None else lo, kinds == {"int"}))
    names = [p.name for p in out]
    for n in {n for n in names if names.count(n) > 1}:
        problems.append(("parameter", f"two parameters are named {n!r}; set name = \"...\""))
    return out


def _objectives(problems, items, columns, units_of) -> list[Objective]:
    out = []
    for i, o in enumerate(items):
        scene_io._unknown(problems, f"objective[{i}]", o, ("metric", "goal", "target"))
        goal = o.get("goal", "min")
        if goal not in _GOALS:
            problems.append((f"objective[{i}].goal", f"{goal!r}: expected one of {', '.join(_GOALS)}"))
            continue
        target = math.nan
        if goal == "target":
            if "target" not in o:
                problems.append((f"objective[{i}].target", "required with goal = \"target\""))
                continue
            target = _quantity(problems, f"objective[{i}].target", o["target"], units_of[columns[i]])
        elif "target" in o:
            problems.append((f"objective[{i}].target", f"only with goal = \"target\" (goal is {goal!r})"))
        out.append(Objective(o["metric"].strip(), columns[i], goal, math.nan if target is None else target))
    return out


def _constraints(problems, items, columns, units_of) -> list[Constraint]:
    out = []
    for i, c in enumerate(items):
        where = f"constraint[{i}]"
        scene_io._unknown(problems, where, c, ("metric", "min", "max"))
        if "min" not in c and "max" not in c:
            problems.append((where, "expected min = ... and/or max = ..."))
            continue
        unit = units_of[columns[i]]
        lo = _quantity(problems, f"{where}.min", c["min"], unit) if "min" in c else -math.inf
        hi = _quantity(problems, f"{where}.max", c["max"], unit) if "max" in c else math.inf
        if lo is not None and hi is not None:
            if not lo < hi:
                problems.append((where, f"min {lo:g} >= max {hi:g}: nothing is feasible"))
            out.append(Constraint(c["metric"].strip(), columns[i], lo, hi))
    return out


def _build(problems, data, table, settings, params, objectives, constraints, sw, source, text) -> Design:
    parameters = _parameters(problems, params, sw)
    columns = sw.columns
    units_of = {column: (metric.unit or "") for metric, _, column in sw.metrics}
    objs = _objectives(problems, objectives, columns[:len(objectives)], units_of)
    cons = _constraints(problems, constraints, columns[len(objectives):], units_of)
    method = settings["method"]
    if len(objs) > 1 and not METHODS[method][1]:
        problems.append(("design.method", f"{method!r} takes one objective ({len(objs)} given): use \"nsga2\" "
                         "for a front"))
    return Design(name=sw.name, path=source, text=text, description=str(table.get("description", "")),
                  method=method, budget=settings["budget"], batch=settings["batch"], seed=settings["seed"],
                  sigma=float(settings["sigma"]), parameters=parameters, objectives=objs, constraints=cons,
                  sweep=sw, units=units_of)

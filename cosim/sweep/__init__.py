"""Design sweeps: a base scene, axes over any scene value, Monte Carlo draws; each case a scene run
on a Dask cluster; one labelled xarray Dataset of per-case metrics.

A sweep file (TOML)::

    [sweep]
    scene = "default"                 # a bundled scene, or a scene file (relative to this file)
    metrics = ["period", "rise_time", "fall_time", "peak", "trough"]   # cosim.analysis.metrics
    series = false                    # true: keep each case's time series ([experiment] record), or a list
    imports = []                      # modules registering more metrics (imported by every worker too)

    [set]                             # fixed changes to the base scene (any scene key)
    experiment.duration = "20 s"
    components.feet = { type = "lumped_feet" }    # components can be added ...

    [[connect]]                       # ... and connections added to the scene's own
    from = "actuator.extension"
    to = "feet.extension"

    [[grid]]                          # one dimension per [[grid]]; several [[grid]]s are crossed
    key = "components.valve.params.snap_pressure"
    values = ["18 kPa", "20 kPa", "22 kPa"]       # or start/stop/num (spacing = "linear" | "log")

    [[grid]]                          # zipped: these keys move together along one dimension
    name = "thresholds"
    zip = [{ key = "components.valve.params.reset_pressure", values = ["10 kPa", "12 kPa"] },
           { key = "components.valve.params.open_conductance", start = "1e-10 m^3/(s*Pa)", stop = "3e-10 m^3/(s*Pa)", num = 2 }]

    [monte_carlo]                     # a `sample` dimension, crossed with the grid
    samples = 100
    seed = 1
    [[monte_carlo.draw]]
    key = "components.valve.params.snap_pressure"
    distribution = "normal"           # mean, std | "uniform": low, high | "lognormal": median, sigma (of ln)
    mean = "22 kPa"
    std = "0.5 kPa"

Every problem of the sweep file (unknown keys or key paths, bad units, distributions) is refused
before anything runs, naming the key. A case whose scene is invalid (say reset >= snap pressure at
one grid point) is *refused*, a case whose run fails is *failed*; both are recorded with their
message and the other cases complete.

Cases are keyed by a hash of their merged scene (quantities in SI) and the package version; each
completed case is stored at once as ``OUT.cases/<hash>.json`` (atomically), so an interrupted
sweep, run again, recomputes only the missing cases. Cases that differ only in numeric component
parameters, solver settings or the experiment share one assembled model: each worker assembles
(and compiles, through the on-disk cache) it once and rebinds the parameters per case
(``System.bind``).
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import datetime
import difflib
import hashlib
import importlib
import itertools
import json
import logging
import math
import os
import pickle
import re
import threading
import time
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import cosim
from cosim.analysis import metrics as metric_registry
from cosim.io import scene as scene_io
from cosim.core import units
from cosim.core.component import param_fields
from cosim.core.errors import CosimError, SceneError
from cosim.io import files as files_io
from cosim.io.files import TEMP_SUFFIX, atomic_write, check_target, discard, publish, temporary_path

__all__ = ["SweepError", "Sweep", "load", "loads", "run_sweep", "run_cases", "to_dataset", "open_series",
           "bundled", "store_dir", "series_dir", "STATUS"]

BUNDLED = scene_io.BUNDLED / "sweeps"
STATUS = ("ok", "failed", "refused", "lost")      # lost: the worker died or the task failed (not stored)
MAX_CASES = 200_000    # cases are generated up front (~6 kB and 80 µs each on the client)
_SWEEP_KEYS = ("sweep", "set", "connect", "grid", "monte_carlo")
_SWEEP_TABLE = ("name", "description", "scene", "metrics", "series", "imports")
_DISTRIBUTIONS = {"normal": ("mean", "std"), "uniform": ("low", "high"), "lognormal": ("median", "sigma")}
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_.-]{0,99}$")
_RESERVED = {"sample", "case", "status", "error", "case_hash", "steps", "solve_time", "wall_time",
             "series_file", "time", "notes"}


class SweepError(SceneError):
    """Problems in a sweep file, each as (key, message); all reported at once, before anything runs."""

    def __init__(self, problems: list[tuple[str, str]]):
        super().__init__(problems)
        lines = [f"{key}: {msg}" for key, msg in self.problems]
        self.args = (f"{len(lines)} problem{'s' if len(lines) != 1 else ''} in the sweep file:\n  "
                     + "\n  ".join(lines),)

    def __str__(self) -> str:
        return self.args[0]


# -- the sweep file ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Axis:
    """One swept key: its SI unit (or "" for a non-numeric value), kind and values (SI)."""

    key: str
    name: str
    unit: str
    kind: str            # "number" | "int" | "choice" | "bool" | "list" | "other"
    values: tuple
    bindable: bool       # a numeric component parameter: rebound without re-assembly


@dataclass(frozen=True)
class Dim:
    name: str
    axes: tuple[Axis, ...]

    @property
    def size(self) -> int:
        return len(self.axes[0].values)


@dataclass(frozen=True)
class Draw:
    axis: Axis
    distribution: str
    parameters: dict      # SI


@dataclass(frozen=True)
class Case:
    index: tuple[int, ...]      # position along the dims (then the sample)
    scene: dict                 # merged scene, quantities in SI
    hash: str
    group: str                  # cases of one group share the assembled model
    bind: tuple[str, ...]       # "component.field" rebound per case
    coords: dict                # coordinate name -> value


@dataclass
class Sweep:
    name: str
    path: str
    text: str
    description: str
    scene_path: str
    scene_text: str
    base: dict                  # the base scene (with [set]), quantities in SI
    dims: list[Dim]
    draws: list[Draw]
    samples: int
    seed: int | None
    metric_specs: tuple[str, ...]
    metrics: list = field(default_factory=list)     # cosim.analysis.metrics.parse results
    series: tuple[str, ...] | None = None           # patterns recorded per case, or None
    imports: tuple[str, ...] = ()
    record: tuple[str, ...] = ()                    # what each case records
    cases: list[Case] = field(default_factory=list)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(d.size for d in self.dims) + ((self.samples,) if self.draws else ())

    @property
    def dim_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dims) + (("sample",) if self.draws else ())

    @property
    def columns(self) -> list[str]:
        return [column for _, _, column in self.metrics]


def bundled(name: str) -> Path:
    """A sweep file shipped with the package (``cosim/scenes/sweeps/NAME.toml``)."""
    path = BUNDLED / f"{name}.toml"
    if not path.is_file():
        choices = ", ".join(sorted(p.stem for p in BUNDLED.glob("*.toml")))
        raise SweepError([("sweep", f"no bundled sweep {name!r} (bundled: {choices})")])
    return path


def sweep_path(arg: str) -> Path:
    """A sweep file (a .toml name, an existing file or a path), else the name of a bundled sweep."""
    path = Path(arg)
    if path.suffix.lower() == ".toml" or path.is_file() or len(path.parts) > 1:
        return path
    return bundled(arg)


def load(path: str | os.PathLike, overrides: dict | None = None) -> Sweep:
    """Read and check a sweep file and generate its cases; SweepError names every problem.
    ``overrides`` (nested, as cosim.io.scene.overrides_from gives them) are merged into its [set]."""
    path = Path(path)
    try:
        if not path.is_file():
            raise SweepError([("sweep", f"cannot read {path}: {'not a regular file' if path.exists() else 'no such file'}")])
        if path.stat().st_size > 16 * 2 ** 20:
            raise SweepError([("sweep", f"{path} is larger than 16 MiB; expected a TOML sweep file")])
        raw = path.read_bytes()
    except OSError as exc:
        raise SweepError([("sweep", f"cannot read {path}: {exc.strerror}")]) from None
    try:
        text = scene_io._decode(raw, path)      # UTF-8 (a byte-order mark honoured), as scene files
    except SceneError as exc:
        raise SweepError([("sweep", exc.problems[0][1].replace("a TOML scene", "a TOML sweep file"))]) from None
    return loads(text, source=str(path), folder=path.parent, overrides=overrides)


def loads(text: str, source: str = "<string>", folder: str | os.PathLike = ".",
          overrides: dict | None = None) -> Sweep:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError([("sweep", f"{source} is not valid TOML: {exc}")]) from None
    except RecursionError:
        raise SweepError([("sweep", f"{source} nests arrays or tables too deeply")]) from None
    problems: list[tuple[str, str]] = []
    _unknown(problems, "", data, _SWEEP_KEYS)
    table = data.get("sweep", {})
    if not isinstance(table, dict):
        raise SweepError([("sweep", f"expected a table [sweep], got {table!r}")])
    _unknown(problems, "sweep", table, _SWEEP_TABLE)
    imports = _strings(problems, "sweep.imports", table.get("imports", []))
    for k, module in enumerate(imports):
        try:
            importlib.import_module(module)
        except Exception as exc:   # any import failure is the user's module: report it
            problems.append((f"sweep.imports[{k}]", f"cannot import {module!r}: {type(exc).__name__}: {exc}"))
    fixed = data.get("set", {})
    if overrides and isinstance(fixed, dict):
        fixed = scene_io._merge(fixed, overrides)
    base_scene, scene_path, scene_text = _base_scene(problems, table, fixed, folder, data.get("connect"))
    if base_scene is None:
        raise SweepError(problems)
    base = _canonical(base_scene)
    dims = _grid(problems, data.get("grid", []), base_scene)
    mc = data.get("monte_carlo")
    draws, samples, seed = _monte_carlo(problems, mc, base_scene) if mc is not None else ([], 1, None)
    specs = tuple(_strings(problems, "sweep.metrics", table.get("metrics", [])))
    parsed = []
    for k, spec in enumerate(specs):
        try:
            parsed.append(metric_registry.parse(spec, base_scene))
        except ValueError as exc:
            problems.append((f"sweep.metrics[{k}]", str(exc)))
    series = _series(problems, table.get("series", False), base_scene)
    if not specs and series is None and "metrics" not in _failed(problems):
        problems.append(("sweep.metrics", "the sweep computes nothing: list metrics (e.g. [\"period\"]) or "
                         "set series = true"))
    _check_names(problems, dims, draws, [c for _, _, c in parsed])
    if problems:
        raise SweepError(problems)
    record = tuple(metric_registry.needed_variables(parsed, base_scene))
    if series is not None:
        record = tuple(dict.fromkeys(series + record))
    _check_record(problems, base_scene, record)
    total = math.prod([d.size for d in dims]) * (samples if draws else 1)
    if total > MAX_CASES:
        problems.append(("grid", f"{total} cases: more than {MAX_CASES} in one sweep; split it"))
    if problems:
        raise SweepError(problems)
    sw = Sweep(name=str(table.get("name") or Path(source).stem), path=source, text=text,
               description=str(table.get("description", "")),
               scene_path=scene_path, scene_text=scene_text, base=base, dims=dims, draws=draws,
               samples=samples, seed=seed, metric_specs=specs, metrics=parsed, series=series,
               imports=tuple(imports), record=record)
    sw.cases = _cases(sw)
    return sw


def _unknown(problems, prefix, table, allowed):
    scene_io._unknown(problems, prefix, table, allowed)


def _failed(problems) -> set[str]:
    return {k.split(".")[-1].split("[")[0] for k, _ in problems}


def _strings(problems, key, value) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) and v.strip() for v in value):
        problems.append((key, f"{value!r}: expected a list of names"))
        return []
    return [v.strip() for v in value]


def _base_scene(problems, table, overrides, folder, connect=None):
    """The base scene with [set] merged in and the [[connect]] connections added, loaded (so checked)."""
    name = table.get("scene", "default")
    if not isinstance(name, str) or not name.strip():
        problems.append(("sweep.scene", f"{name!r}: expected a bundled scene name or a scene file"))
        return None, "", ""
    if not isinstance(overrides, dict):
        problems.append(("set", f"expected a table of scene values, got {overrides!r}"))
        return None, "", ""
    path = Path(name)
    if path.suffix.lower() == ".toml" or len(path.parts) > 1:
        path = path if path.is_absolute() else Path(folder) / path
    else:
        try:
            path = scene_io.bundled(name)
        except SceneError as exc:
            problems += [("sweep.scene", msg) for _, msg in exc.problems]
            return None, "", ""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # the cases report their own warnings
            if connect is not None:     # added to the scene's own connections (after [set])
                if not isinstance(connect, list):
                    problems.append(("connect", "expected [[connect]] tables (from = ..., to = ...)"))
                    return None, "", ""
                own = scene_io.load(path, copy.deepcopy(overrides)).data.get("connections", [])
                overrides = {**overrides, "connections": [*own, *connect]}
            sc = scene_io.load(path, copy.deepcopy(overrides))
    except SceneError as exc:
        problems += [(f"base scene {path.name}: {key}" if key != "scene" else "sweep.scene", msg)
                     for key, msg in exc.problems]
        return None, "", ""
    return sc, str(path), sc.text


def _canonical(sc) -> dict:
    """The scene's table with every quantity replaced by its SI number (the values the loader
    resolved), so cases are merged, hashed and reloaded without parsing units again."""
    data = copy.deepcopy(sc.data)
    data.setdefault("meta", {}).setdefault("name", sc.name)
    for c in sc.components:
        table = data["components"][c.name].get("params")
        if not isinstance(table, dict):
            continue
        for f in param_fields(type(c.params)):
            if f.name in table:
                value = getattr(c.params, f.name)
                table[f.name] = list(value) if isinstance(value, tuple) else value
    for section, obj in (("solver", sc.solver), ("experiment", sc.experiment), ("environment", sc.environment)):
        table = data.get(section)
        if isinstance(table, dict):
            for key in table:
                value = getattr(obj, key)
                table[key] = list(value) if isinstance(value, tuple) else value
    return data


def _key_info(sc, key: str) -> tuple[str, str, bool]:
    """(SI unit, kind, bindable) of a scene key path, or ValueError saying what is expected."""
    parts = key.split(".") if isinstance(key, str) else []
    expect = ("expected components.NAME.params.FIELD, solver.SETTING, experiment.SETTING or "
              "environment.pressure|temperature")
    if len(parts) == 4 and parts[0] == "components" and parts[2] == "params":
        comps = {c.name: c for c in sc.components}
        comp = comps.get(parts[1])
        if comp is None:
            raise ValueError(f"no component {parts[1]!r} in the base scene (components: {', '.join(comps)})")
        fields = {f.name: f for f in param_fields(type(comp.params))}
        f = fields.get(parts[3])
        if f is None:
            near = difflib.get_close_matches(parts[3], fields, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise ValueError(f"{comp.type_name} {parts[1]!r} has no parameter {parts[3]!r} ({hint}has: "
                             f"{', '.join(fields)})")
        meta, default = f.metadata, scene_io._default_of(f)
        if meta["choices"]:
            return "", "choice:" + "|".join(meta["choices"]), False
        if isinstance(default, bool):
            return "", "bool", False
        if isinstance(default, tuple):
            return meta["unit"], "list", False
        # a structural number (a count, a value baked into the equations) takes re-assembly, not bind
        return meta["unit"], "number", not meta.get("structural", False)
    if len(parts) == 2 and parts[0] == "solver":
        names = [f.name for f in dataclasses.fields(scene_io.SolverSettings)]
        if parts[1] not in names:
            raise ValueError(f"not a solver setting (settings: {', '.join(names)})")
        if parts[1] == "backend":
            return "", "choice:" + "|".join(scene_io.BACKENDS), False
        if parts[1] == "linear_solver":
            return "", "choice:" + "|".join(scene_io.LINEAR_SOLVERS), False
        if parts[1] in scene_io._SOLVER_INTS:
            return "1", "int", False
        return scene_io._SOLVER_UNITS[parts[1]], "number", False
    if len(parts) == 2 and parts[0] == "experiment":
        if parts[1] in ("duration", "output_interval"):
            return "s", "number", False
        if parts[1] == "compression":
            return "", "bool", False
        if parts[1] == "record":
            return "", "other", False
        raise ValueError("not an experiment setting (duration, output_interval, record, compression)")
    if len(parts) == 2 and parts[0] == "environment":
        if parts[1] in scene_io._ENVIRONMENT:
            return scene_io._ENVIRONMENT[parts[1]][0], "number", False
        raise ValueError(f"not an environment value ({', '.join(scene_io._ENVIRONMENT)})")
    raise ValueError(f"{key!r} is not a scene value that can be swept ({expect})")


def _value(problems, where, raw, unit, kind):
    """One swept value as the scene takes it (SI numbers), or None with a problem."""
    try:
        if kind == "number":
            if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
                raise units.UnitProblem(f"{raw!r}: expected a number or a quantity such as "
                                        f"\"{units._example(unit)}\"")
            x = units.to_si(raw, unit)
            if math.isnan(x):
                raise units.UnitProblem(f"{raw!r} is not a number")
            return x
        if kind == "int":
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise units.UnitProblem(f"{raw!r}: expected an integer")
            return raw
        if kind == "bool":
            if not isinstance(raw, bool):
                raise units.UnitProblem(f"{raw!r}: expected true or false")
            return raw
        if kind.startswith("choice:"):
            choices = kind.split(":", 1)[1].split("|")
            if raw not in choices:
                raise units.UnitProblem(f"{raw!r}: expected one of {', '.join(map(repr, choices))}")
            return raw
        if kind == "list":
            if not isinstance(raw, list):
                raise units.UnitProblem(f"{raw!r}: expected a list of values in {units.describe(unit)}")
            return [units.to_si(v, unit) for v in raw]
        return raw
    except units.UnitProblem as exc:
        problems.append((where, str(exc)))
        return None


def _axis_values(problems, where, entry, sc, name_default=True):
    """An Axis from a table with key and values (or start/stop/num)."""
    if not isinstance(entry, dict):
        problems.append((where, f"expected a table with key and values, got {entry!r}"))
        return None
    allowed = ("key", "name", "values", "start", "stop", "num", "spacing", "zip") if name_default else \
        ("key", "values", "start", "stop", "num", "spacing")
    _unknown(problems, where, entry, allowed)
    key = entry.get("key")
    if not isinstance(key, str):
        problems.append((f"{where}.key", f"required: the scene value to sweep, e.g. "
                         f"\"components.valve.params.snap_pressure\" (got {key!r})"))
        return None
    try:
        unit, kind, bindable = _key_info(sc, key)
    except ValueError as exc:
        problems.append((f"{where}.key", str(exc)))
        return None
    before = len(problems)
    if "values" in entry:
        if any(k in entry for k in ("start", "stop", "num", "spacing")):
            problems.append((where, "give either values or start/stop/num, not both"))
            return None
        raw = entry["values"]
        if not isinstance(raw, list) or not raw:
            problems.append((f"{where}.values", f"{raw!r}: expected a non-empty list of values"))
            return None
        values = [_value(problems, f"{where}.values[{i}]", v, unit, kind) for i, v in enumerate(raw)]
    elif "start" in entry or "stop" in entry or "num" in entry:
        if kind != "number":
            problems.append((where, f"start/stop/num need a numeric key; {key} takes {kind.split(':')[0]} values"))
            return None
        lo = _value(problems, f"{where}.start", entry.get("start"), unit, kind) if "start" in entry else None
        hi = _value(problems, f"{where}.stop", entry.get("stop"), unit, kind) if "stop" in entry else None
        num = entry.get("num")
        spacing = entry.get("spacing", "linear")
        for k in ("start", "stop"):
            if k not in entry:
                problems.append((f"{where}.{k}", "required with num (a quantity such as "
                                 f"\"{units._example(unit)}\")"))
        if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= MAX_CASES:
            problems.append((f"{where}.num", f"{num!r}: expected a positive integer number of values"))
        if spacing not in ("linear", "log"):
            problems.append((f"{where}.spacing", f"{spacing!r}: expected \"linear\" or \"log\""))
        if len(problems) > before:
            return None
        if spacing == "log":
            if not (lo > 0 and hi > 0):
                problems.append((where, f"log spacing needs positive start and stop (got {lo:g}, {hi:g} {unit})"))
                return None
            values = list(np.geomspace(lo, hi, num))
        else:
            values = list(np.linspace(lo, hi, num))
        values = [float(f"{v:.15g}") for v in values]
    else:
        problems.append((where, "expected values = [...] or start, stop and num"))
        return None
    if len(problems) > before:
        return None
    name = entry.get("name") if name_default else None
    if name is None:
        name = key.split(".")[-1]
    return Axis(key, str(name), unit, kind, tuple(values), bindable)


def _grid(problems, items, sc) -> list[Dim]:
    if not isinstance(items, list):
        problems.append(("grid", "expected an array of tables ([[grid]])"))
        return []
    dims = []
    for i, entry in enumerate(items):
        where = f"grid[{i}]"
        if isinstance(entry, dict) and "zip" in entry:
            _unknown(problems, where, entry, ("name", "zip"))
            name, inner = entry.get("name"), entry["zip"]
            if not isinstance(name, str) or not name:
                problems.append((f"{where}.name", "required for a zipped dimension (its name in the results)"))
                continue
            if not isinstance(inner, list) or not inner:
                problems.append((f"{where}.zip", "expected a list of { key = ..., values = [...] } tables"))
                continue
            axes = [_axis_values(problems, f"{where}.zip[{k}]", e, sc, name_default=False)
                    for k, e in enumerate(inner)]
            if any(a is None for a in axes):
                continue
            sizes = {len(a.values) for a in axes}
            if len(sizes) > 1:
                problems.append((f"{where}.zip", f"zipped keys need the same number of values (got "
                                 f"{', '.join(f'{a.key}: {len(a.values)}' for a in axes)})"))
                continue
            dims.append(Dim(name, tuple(axes)))
        else:
            axis = _axis_values(problems, where, entry, sc)
            if axis is not None:
                dims.append(Dim(axis.name, (axis,)))
    return dims


def _monte_carlo(problems, table, sc):
    if not isinstance(table, dict):
        problems.append(("monte_carlo", f"expected a table [monte_carlo], got {table!r}"))
        return [], 1, None
    _unknown(problems, "monte_carlo", table, ("samples", "seed", "draw"))
    samples, seed = table.get("samples"), table.get("seed", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_CASES:
        problems.append(("monte_carlo.samples", f"{samples!r}: expected a positive integer number of samples"))
        samples = None
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        problems.append(("monte_carlo.seed", f"{seed!r}: expected a non-negative integer (the random seed)"))
        seed = None
    items = table.get("draw", [])
    if not isinstance(items, list) or not items:
        problems.append(("monte_carlo.draw", "expected [[monte_carlo.draw]] tables (key, distribution, ...)"))
        return [], 1, None
    specs = []
    for i, entry in enumerate(items):
        where = f"monte_carlo.draw[{i}]"
        if not isinstance(entry, dict):
            problems.append((where, f"expected a table, got {entry!r}"))
            continue
        dist = entry.get("distribution")
        if dist not in _DISTRIBUTIONS:
            problems.append((f"{where}.distribution", f"{dist!r}: expected one of {', '.join(_DISTRIBUTIONS)}"))
            continue
        names = _DISTRIBUTIONS[dist]
        _unknown(problems, where, entry, ("key", "name", "distribution", *names))
        key = entry.get("key")
        try:
            unit, kind, bindable = _key_info(sc, key)
        except ValueError as exc:
            problems.append((f"{where}.key", str(exc)))
            continue
        if kind != "number":
            problems.append((f"{where}.key", f"{key} takes {kind.split(':')[0]} values; a distribution needs a "
                             f"numeric value"))
            continue
        params = {}
        for p in names:
            if p not in entry:
                problems.append((f"{where}.{p}", f"required for a {dist} distribution"))
                continue
            params[p] = _value(problems, f"{where}.{p}", entry[p], "1" if p == "sigma" else unit, "number")
        if len(params) != 2 or any(v is None for v in params.values()):
            continue
        bad = {"normal": lambda q: not (q["std"] > 0 and math.isfinite(q["mean"]) and math.isfinite(q["std"])),
               "uniform": lambda q: not (math.isfinite(q["low"]) and math.isfinite(q["high"]) and q["low"] < q["high"]),
               "lognormal": lambda q: not (q["median"] > 0 and q["sigma"] > 0 and math.isfinite(q["median"] * q["sigma"]))}
        if bad[dist](params):
            need = {"normal": "a finite mean and std > 0", "uniform": "finite low < high",
                    "lognormal": "median > 0 and sigma > 0 (the std of ln x)"}[dist]
            problems.append((where, f"{params}: a {dist} distribution needs {need}"))
            continue
        specs.append((Axis(key, str(entry.get("name") or key.split(".")[-1]), unit, kind, (), bindable), dist, params))
    if samples is None or seed is None or len(specs) != len(items):
        return [], 1, None
    rng = np.random.default_rng(seed)
    draws = []
    for axis, dist, q in specs:
        if dist == "normal":
            x = rng.normal(q["mean"], q["std"], samples)
        elif dist == "uniform":
            x = rng.uniform(q["low"], q["high"], samples)
        else:
            x = q["median"] * np.exp(rng.normal(0.0, q["sigma"], samples))
        draws.append(Draw(dataclasses.replace(axis, values=tuple(float(v) for v in x)), dist, q))
    return draws, samples, seed


def _series(problems, value, sc) -> tuple[str, ...] | None:
    if value is False:
        return None
    if value is True:
        return tuple(sc.experiment.record)
    names = _strings(problems, "sweep.series", value)
    return tuple(names) if names else None


def _check_record(problems, sc, record) -> None:
    """Every recorded name or glob must match a variable of the base scene (assembled once)."""
    import fnmatch

    from cosim.compiler.assembly import assemble
    from cosim.solver.simulate import columns
    if not record:
        return
    system = assemble(sc.components, sc.connections)
    known = [c.spec.name for c in columns(system, ("*",))]
    for pattern in record:
        if not any(fnmatch.fnmatchcase(n, pattern) for n in known):
            near = difflib.get_close_matches(pattern, known, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            problems.append(("sweep", f"{pattern!r} names no variable of the scene{hint}"))


def _check_names(problems, dims, draws, columns) -> None:
    seen: dict[str, str] = {}
    names = [(d.name, f"dimension {d.name}") for d in dims]
    for d in dims:
        if len(d.axes) > 1:
            names += [(a.name, f"zipped key {a.key}") for a in d.axes]
    names += [(d.axis.name, f"draw of {d.axis.key}") for d in draws] + [(c, f"metric {c}") for c in columns]
    for name, what in names:
        if not _NAME.match(name):
            problems.append(("grid", f"{what}: {name!r} is not a usable name (letters, digits, '_', '.', '-'; "
                             f"starting with a letter)"))
        elif name in _RESERVED:
            problems.append(("grid", f"{what}: the name {name!r} is reserved; give the axis another name"))
        elif name in seen and seen[name] != what:
            problems.append(("grid", f"{what} and {seen[name]} have the same name {name!r}; set name = \"...\""))
        seen.setdefault(name, what)
    keys = [a.key for d in dims for a in d.axes] + [d.axis.key for d in draws]
    for key in {k for k in keys if keys.count(k) > 1}:
        problems.append(("grid", f"{key} is swept twice"))


# -- cases ------------------------------------------------------------------------------------------

def _set(data: dict, key: str, value) -> None:
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        child = node.get(part)
        child = dict(child) if isinstance(child, dict) else {}
        node[part] = child
        node = child
    node[parts[-1]] = value


def _digest(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def case_hash(scene: dict) -> str:
    """The key of a case's results: its merged scene (SI) and the package version."""
    return _digest({"scene": scene, "cosim": cosim.__version__})


def _cases(sw: Sweep) -> list[Case]:
    axes_of = [d.axes for d in sw.dims]
    sample_range = range(sw.samples) if sw.draws else [None]
    bind = tuple(sorted({a.key for d in sw.dims for a in d.axes if a.bindable}
                        | {d.axis.key for d in sw.draws if d.axis.bindable}))
    out = []
    for index in itertools.product(*[range(d.size) for d in sw.dims], sample_range):
        grid_index, sample = index[:-1], index[-1]
        scene = _shallow(sw.base)
        coords = {}
        for axes, k in zip(axes_of, grid_index):
            for a in axes:
                _set(scene, a.key, copy.deepcopy(a.values[k]))
                coords[a.name] = a.values[k]
        if sample is not None:
            coords["sample"] = sample
            for d in sw.draws:
                _set(scene, d.axis.key, d.axis.values[sample])
                coords[d.axis.name] = d.axis.values[sample]
        structure = _shallow(scene)
        for section in ("solver", "experiment", "meta"):
            structure.pop(section, None)
        for key in bind:
            _set(structure, key, None)
        out.append(Case(tuple(i for i in index if i is not None), scene, case_hash(scene), _digest(structure),
                        tuple(k.split(".", 1)[1].replace(".params.", ".") for k in bind), coords))
    return out


def _shallow(data: dict) -> dict:
    return {k: _shallow(v) if isinstance(v, dict) else v for k, v in data.items()}


# -- running cases (on the workers) -----------------------------------------------------------------

_SYSTEMS: "collections.OrderedDict[str, object]" = collections.OrderedDict()   # per process: group -> System
_MAX_SYSTEMS = 32


def _system(group: str, scene, bind: tuple[str, ...]):
    """The group's assembled model (built once per process), rebound to this case's values."""
    from cosim.compiler.assembly import assemble
    system = _SYSTEMS.get(group)
    if system is None:
        system = assemble(scene.components, scene.connections)
        _SYSTEMS[group] = system
        while len(_SYSTEMS) > _MAX_SYSTEMS:
            _SYSTEMS.popitem(last=False)
        return system
    _SYSTEMS.move_to_end(group)
    comps = {c.name: c for c in scene.components}
    return system.bind({k: getattr(comps[k.split(".")[0]].params, k.split(".", 1)[1]) for k in bind})


def run_cases(payload: dict) -> list[dict]:
    """Run a batch of cases (a Dask task; also callable directly): one record per case. Never
    raises for a case: an invalid scene is 'refused', a failed run 'failed', with the message."""
    for module in payload.get("imports", ()):
        importlib.import_module(module)
    return [run_case(case, payload) for case in payload["cases"]]


def _run_packed(packed: bytes) -> list[dict]:
    """run_cases on a pickled payload: Dask hands bytes over as they are, where it would walk every
    element of a nested payload looking for task references (11 000 calls for 200 cases)."""
    return run_cases(pickle.loads(packed))


_PARSED: dict = {}   # per process: the parsed metrics per (specs, components)


def _parsed_metrics(specs, scene):
    key = (tuple(specs), tuple((c.name, c.type_name) for c in scene.components))
    parsed = _PARSED.get(key)
    if parsed is None:
        parsed = _PARSED[key] = [metric_registry.parse(s, scene) for s in specs]
    return parsed


def run_case(case: dict, payload: dict) -> dict:
    from cosim.io import results as results_io
    from cosim.solver.simulate import run
    t0 = time.perf_counter()
    rec = {"hash": case["hash"], "status": "ok", "error": "", "metrics": {}, "units": {}, "notes": {},
           "warnings": [], "steps": -1, "solve_time": math.nan, "series": "", "cosim": cosim.__version__,
           "host": os.uname().nodename, "pid": os.getpid(), "started": time.time()}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scene = scene_io.loads("", case["scene"], source=payload["name"])
        except SceneError as exc:
            rec.update(status="refused", error=str(exc))
        else:
            try:
                system = _system(case["group"], scene, case["bind"])
                result = run(scene, system=system, record=payload["record"])
                stats = result.attrs["stats"]
                rec.update(steps=int(stats["steps"]), solve_time=float(stats["solve_time"]),
                           backend=str(stats.get("backend", "")))
                parsed = _parsed_metrics(payload["metrics"], scene)
                rec["metrics"], rec["units"], rec["notes"] = metric_registry.evaluate(parsed, result, scene)
                if payload.get("series_dir"):
                    rec["series"] = _write_series(results_io, result, case, payload["series_dir"])
            except CosimError as exc:
                rec.update(status="failed", error=str(exc))
            except Exception as exc:   # a case must never stop the others: record what happened
                rec.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    rec["warnings"] = [str(w.message) for w in caught]
    rec["wall_time"] = time.perf_counter() - t0
    return rec


def _write_series(results_io, result, case, folder) -> str:
    ds = results_io.to_dataset(result)
    coords = {name: value for name, value in case["coords"].items() if not isinstance(value, (list, dict))}
    ds = ds.assign_coords(case_hash=case["hash"], **coords)
    name = f"{case['hash']}.nc"
    _publish(Path(folder) / name, write=lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    return name


# -- the store of finished cases --------------------------------------------------------------------

def store_dir(output: str | os.PathLike) -> Path:
    """Where the per-case records of the sweep written to ``output`` live (``OUT.cases/``)."""
    output = Path(output)
    return output.with_name(output.stem + ".cases")


def series_dir(output: str | os.PathLike) -> Path:
    """Where the per-case time series live (``OUT.series/``, with ``index.json``)."""
    output = Path(output)
    return output.with_name(output.stem + ".series")


def _remove_stale(folder: Path) -> None:
    """Temporary files of processes that no longer run (killed mid-write), once per sweep."""
    for tmp in folder.glob(f".*{TEMP_SUFFIX}"):
        parts = tmp.name[1:].split(".")      # HASH.json.PID.cosim-tmp or HASH.nc.PID.RANDOM.cosim-tmp
        pid = parts[2] if len(parts) >= 4 else ""
        if pid.isdigit() and not files_io._alive(int(pid)):
            tmp.unlink(missing_ok=True)


class Store:
    """One JSON record per finished case, named by its hash, written atomically."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    def path(self, h: str) -> Path:
        return self.folder / f"{h}.json"

    def get(self, h: str) -> dict | None:
        try:
            rec = json.loads(self.path(h).read_text())
        except (OSError, ValueError):
            return None
        return rec if isinstance(rec, dict) and rec.get("hash") == h else None

    def put(self, rec: dict) -> None:
        _publish(self.path(rec["hash"]), json.dumps(rec, sort_keys=True, default=_json_default).encode())


def _publish(path: Path, data: bytes | None = None, write=None) -> None:
    """Atomic write of one small file of a folder holding thousands: a temporary file beside it
    (``.<name>.<pid>.cosim-tmp``, cosim.io.files' pattern, so stale ones are recognised), then a rename.
    Bytes go through four system calls (created with the umask's permissions, no chmod, no scan of
    the folder); ``write(tmp)`` is for files written by a library (cosim.io.files.temporary_path)."""
    if write is not None:
        tmp = temporary_path(path)
        try:
            write(tmp)
            publish(tmp, path)
        except BaseException:
            discard(tmp)
            raise
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}{TEMP_SUFFIX}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0), 0o666)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        discard(tmp)
        raise


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)


def _complete(rec: dict | None, sw: Sweep, series: Path | None) -> bool:
    """A stored record serves this sweep: finished, same version, every metric asked for, the series."""
    if rec is None or rec.get("cosim") != cosim.__version__ or rec.get("status") not in ("ok", "failed", "refused"):
        return False
    if rec["status"] != "ok":
        return True
    if not set(sw.columns) <= set(rec.get("metrics", {})):
        return False
    return series is None or bool(rec.get("series")) and (series / rec["series"]).is_file()


# -- execution on Dask ------------------------------------------------------------------------------

@dataclass
class SweepRun:
    output: Path
    records: dict            # hash -> record
    computed: int            # cases run now
    reused: int              # cases taken from the store
    workers: int
    cluster: str
    wall_time: float
    timings: dict = field(default_factory=dict)   # s: start (cluster or connection), compute, write
    dataset: object = None

    def count(self, status: str) -> int:
        return sum(1 for r in self.records.values() if r["status"] == status)


def run_sweep(sw: Sweep, output: str | os.PathLike, *, scheduler: str | None = None, workers: int | None = None,
              batch: int | None = None, resume: bool = True, progress=None, timeout: float = 30.0) -> SweepRun:
    """Run the sweep's missing cases on Dask and write the results Dataset to ``output`` (netCDF,
    atomically). ``scheduler``: the address of an existing scheduler (``tcp://host:8786``); else a
    ``LocalCluster`` of ``workers`` processes (default: all cores). ``progress(done, total)`` is
    called as cases finish. Ctrl-C stops it; every case finished before is kept in the store."""
    t0 = time.perf_counter()
    output = check_target(output, "sweep results")
    store = Store(store_dir(output))
    series = series_dir(output) if sw.series is not None else None
    for folder in (store.folder, series):
        if folder is not None:
            if folder.exists() and not folder.is_dir():
                raise CosimError(f"cannot keep the sweep's cases in {folder}: it exists and is not a folder")
            folder.mkdir(parents=True, exist_ok=True)
            _remove_stale(folder)
    records: dict[str, dict] = {}
    todo: dict[str, Case] = {}
    for case in sw.cases:
        if case.hash in records or case.hash in todo:
            continue
        rec = store.get(case.hash) if resume else None
        if _complete(rec, sw, series):
            records[case.hash] = rec
        else:
            todo[case.hash] = case
    reused = len(records)
    n_workers, cluster_text = 0, "none (every case from the store)"
    timings = {"start": 0.0, "compute": 0.0}
    if todo:
        def keep(rec):
            if rec.get("cosim") != cosim.__version__ and rec["status"] != "lost":   # a worker of another version
                rec = {**rec, "status": "lost", "error": f"the worker runs cosim {rec.get('cosim')}, this client "
                       f"{cosim.__version__}: install the same version on every worker"}
            records[rec["hash"]] = rec
            if rec["status"] != "lost":
                store.put(rec)
            if progress is not None:
                progress(len(records) - reused, len(todo))
        n_workers, cluster_text = _execute(sw, list(todo.values()), keep, scheduler, workers, batch, series,
                                           timeout, timings)
    t_write = time.perf_counter()
    out = SweepRun(output, records, computed=len(todo), reused=reused, workers=n_workers, cluster=cluster_text,
                   wall_time=t_write - t0, timings=timings)
    ds = to_dataset(sw, records, out)
    atomic_write(output, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    if series is not None:
        index = {"files": [records[c.hash]["series"] for c in sw.cases if records[c.hash].get("series")],
                 "concat_dim": "case", "results": output.name}
        text = json.dumps(index, indent=1)
        atomic_write(series / "index.json", lambda tmp: Path(tmp).write_text(text))
    timings["write"] = time.perf_counter() - t_write
    out.wall_time = time.perf_counter() - t0
    out.dataset = ds
    return out


def _payloads(sw: Sweep, cases: list[Case], batch: int, series: Path | None) -> list[dict]:
    cases = sorted(cases, key=lambda c: c.group)     # one group per batch where possible
    common = {"name": sw.name, "metrics": list(sw.metric_specs), "record": list(sw.record) or ["\0"],
              "imports": list(sw.imports), "series_dir": str(series.resolve()) if series is not None else ""}
    out = []
    for k in range(0, len(cases), batch):
        chunk = [{"hash": c.hash, "scene": c.scene, "group": c.group, "bind": c.bind, "coords": c.coords}
                 for c in cases[k:k + batch]]
        out.append({**common, "cases": chunk})
    return out


def _execute(sw, cases, keep, scheduler, workers, batch, series, timeout, timings) -> tuple[int, str]:
    from distributed import Client, LocalCluster, as_completed
    cluster = None
    t0 = time.perf_counter()
    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{timeout}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise CosimError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        n = sum(client.nthreads().values())
        if n == 0:
            try:
                client.wait_for_workers(1, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                client.close(timeout=timeout)
                raise CosimError(f"the Dask scheduler at {scheduler} has no workers ({exc}); start some with "
                                 f"'dask worker {scheduler} --nthreads 1'") from None
            n = sum(client.nthreads().values())
        text = f"scheduler {scheduler} ({n} worker thread{'s' if n > 1 else ''})"
    else:
        n = workers or os.cpu_count() or 1
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise CosimError(f"--workers {workers!r}: expected a positive number of worker processes")
        import dask
        with dask.config.set({"distributed.worker.profile.enabled": False}):   # its sampler takes the GIL every 10 ms
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=logging.ERROR)
        client = Client(cluster)
        text = f"LocalCluster ({n} worker process{'es' if n > 1 else ''})"
    t1 = time.perf_counter()
    timings["start"] = t1 - t0
    try:
        size = batch or max(1, min(25, math.ceil(len(cases) / (8 * max(n, 1)))))
        payloads = _payloads(sw, cases, size, series)
        token = _digest([time.time_ns(), os.getpid()])[:8]
        futures = {client.submit(_run_packed, pickle.dumps(p), key=f"cosim-sweep-{token}-{k}", pure=False): (p, 0)
                   for k, p in enumerate(payloads)}
        _stop.clear()
        _running.set()
        try:
            pending = as_completed(list(futures))
            for fut in _arrivals(pending):
                payload, attempt = futures.pop(fut)
                try:
                    recs = fut.result()
                except Exception as exc:   # the task was lost (its worker died too often) or its transfer failed
                    fut.release()
                    if attempt < _RETRIES:    # nothing of it was stored: run it again
                        again = client.submit(_run_packed, pickle.dumps(payload), key=f"cosim-sweep-{token}-r{attempt + 1}-"
                                              f"{_digest([c['hash'] for c in payload['cases']])[:8]}", pure=False)
                        futures[again] = (payload, attempt + 1)
                        pending.add(again)
                        continue
                    recs = [_lost(c, exc) for c in payload["cases"]]
                fut.release()
                for rec in recs:
                    keep(rec)
        finally:
            _running.clear()
            if futures:
                client.cancel(list(futures))
            timings["compute"] = time.perf_counter() - t1
    finally:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            client.close(timeout=timeout)
            if cluster is not None:
                cluster.close(timeout=timeout)
    return n, text


_stop = threading.Event()       # set by request_stop(): the sweep stops after the results in hand
_running = threading.Event()


def request_stop() -> bool:
    """Ask the sweep in progress to stop, as Ctrl-C would, between two results (what the CLI's signal
    handlers call: no KeyboardInterrupt lands inside Dask's own event-loop calls). False if none runs."""
    if not _running.is_set():
        return False
    _stop.set()
    return True


def _arrivals(pending):
    """The futures of ``pending`` (distributed.as_completed) as they finish, polling so that a stop
    request is seen within 10 ms; a stop raises KeyboardInterrupt here, in this module's code."""
    while not pending.is_empty():
        if _stop.is_set():
            raise KeyboardInterrupt
        ready = pending.next_batch(block=False)
        if not ready:
            time.sleep(0.005)
        yield from ready
    if _stop.is_set():
        raise KeyboardInterrupt


_RETRIES = 2   # resubmissions of a task whose result did not arrive (beyond Dask's own reruns after a lost worker)


def _lost(case: dict, exc: Exception) -> dict:
    return {"hash": case["hash"], "status": "lost", "error": f"the case's task failed: {type(exc).__name__}: {exc}",
            "metrics": {}, "units": {}, "notes": {}, "warnings": [], "steps": -1, "solve_time": math.nan,
            "wall_time": math.nan, "series": "", "cosim": cosim.__version__}


# -- the results Dataset ----------------------------------------------------------------------------

def to_dataset(sw: Sweep, records: dict, run: SweepRun | None = None):
    """The labelled Dataset: the grid dimensions (then ``sample``), every metric, each case's
    status, message, hash, steps and times; units and attrs (sweep file, base scene, version)."""
    import xarray as xr
    shape, dims = sw.shape, sw.dim_names
    coords = {}
    for d in sw.dims:
        if len(d.axes) == 1:
            coords[d.name] = ((d.name,), _coord(d.axes[0].values), _axis_attrs(d.axes[0]))
        else:
            coords[d.name] = ((d.name,), np.arange(d.size), {"long_name": f"index along the zipped keys of {d.name}"})
            for a in d.axes:
                coords[a.name] = ((d.name,), _coord(a.values), _axis_attrs(a))
    if sw.draws:
        coords["sample"] = (("sample",), np.arange(sw.samples), {"long_name": "Monte Carlo sample"})
        for dr in sw.draws:
            attrs = {**_axis_attrs(dr.axis), "distribution": dr.distribution,
                     **{f"distribution_{k}": v for k, v in dr.parameters.items()}, "seed": sw.seed}
            coords[dr.axis.name] = (("sample",), np.asarray(dr.axis.values), attrs)
    columns = sw.columns
    values = {c: np.full(shape, np.nan) for c in columns}
    status = np.full(shape, STATUS.index("lost"), dtype=np.int8)
    error = np.full(shape, "", dtype=object)
    hashes = np.full(shape, "", dtype=object)
    steps = np.full(shape, -1, dtype=np.int64)
    solve, wall = np.full(shape, np.nan), np.full(shape, np.nan)
    files = np.full(shape, "", dtype=object)
    col_units: dict[str, str] = {}
    for case in sw.cases:
        rec = records.get(case.hash)
        i = case.index
        hashes[i] = case.hash
        if rec is None:
            error[i] = "not run"
            continue
        status[i] = STATUS.index(rec["status"]) if rec["status"] in STATUS else STATUS.index("failed")
        notes = [f"{k}: {v}" for k, v in rec.get("notes", {}).items()] + \
            [f"warning: {w}" for w in rec.get("warnings", [])]
        error[i] = rec.get("error") or "; ".join(notes)
        steps[i] = rec.get("steps", -1)
        solve[i], wall[i] = rec.get("solve_time", np.nan), rec.get("wall_time", np.nan)
        files[i] = rec.get("series", "")
        for c in columns:
            if c in rec.get("metrics", {}):
                v = rec["metrics"][c]
                values[c][i] = np.nan if v is None else v
                col_units.setdefault(c, rec.get("units", {}).get(c, ""))
    docs = {column: metric.doc for metric, _, column in sw.metrics}
    data = {c: (dims, values[c], {"units": col_units.get(c, ""), "long_name": docs[c]}) for c in columns}
    data["status"] = (dims, status, {"long_name": "case status", "flag_values": np.arange(len(STATUS), dtype=np.int8),
                                     "flag_meanings": " ".join(STATUS)})
    data["error"] = (dims, error, {"long_name": "why a case failed or was refused; else why a metric is NaN, "
                                                "and the run's warnings"})
    data["case_hash"] = (dims, hashes, {"long_name": "key of the case's results (merged scene and version)"})
    data["steps"] = (dims, steps, {"long_name": "IDA steps", "units": "1"})
    data["solve_time"] = (dims, solve, {"long_name": "wall time inside the solver loop", "units": "s"})
    data["wall_time"] = (dims, wall, {"long_name": "wall time of the case on its worker", "units": "s"})
    if sw.series is not None:
        data["series_file"] = (dims, files, {"long_name": "time series of the case (in OUT.series/)"})
    counts = collections.Counter(STATUS[s] for s in status.reshape(-1))
    attrs = {"title": f"cosim sweep {sw.name}", "Conventions": "CF-1.10", "cosim_version": cosim.__version__,
             "sweep_name": sw.name, "sweep_description": sw.description, "sweep_path": sw.path,
             "sweep_file": sw.text,
             "base_scene_path": sw.scene_path, "base_scene": sw.scene_text,
             "base_scene_merged": json.dumps(sw.base, sort_keys=True, default=str),
             "metrics": " ".join(columns), "n_cases": len(sw.cases),
             **{f"n_{k}": counts.get(k, 0) for k in STATUS},
             "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    if run is not None:
        attrs.update(cases_computed=run.computed, cases_reused=run.reused, cluster=run.cluster,
                     sweep_wall_time=run.wall_time, sweep_compute_time=run.timings.get("compute", 0.0))
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _coord(values):
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float)
    return np.asarray([json.dumps(v) if isinstance(v, list) else str(v) for v in values], dtype=object)


def _axis_attrs(a: Axis) -> dict:
    out = {"scene_key": a.key}
    if a.unit and a.kind in ("number", "list"):
        out["units"] = a.unit
    return out


def open_series(path: str | os.PathLike, **kwargs):
    """All cases' time series as one Dataset (``xarray.open_mfdataset`` over the files of the
    index, concatenated along ``case`` with each case's sweep coordinates). ``path``: the sweep's
    results file or its ``OUT.series/index.json``."""
    import xarray as xr
    path = Path(path)
    index = path if path.name == "index.json" else series_dir(path) / "index.json"
    try:
        spec = json.loads(index.read_text())
    except (OSError, ValueError) as exc:
        raise CosimError(f"cannot read the series index {index}: {exc}") from None
    files = [index.parent / f for f in spec["files"]]
    if not files:
        raise CosimError(f"{index} lists no time series (no case finished)")
    kwargs.setdefault("combine", "nested")
    kwargs.setdefault("concat_dim", spec.get("concat_dim", "case"))
    kwargs.setdefault("engine", "netcdf4")
    return xr.open_mfdataset(files, **kwargs)


def run_bundled_script(doc: str, name: str, stem: str, noun: str = "cases", argv=None):
    """What the sweep experiments share: parse ``--out DIR``, ``--workers N``, ``--scheduler ADDR``, run
    the bundled sweep ``name`` into ``DIR/stem.nc`` (resuming from its store) and print the count line.
    Returns (sweep, SweepRun, output folder)."""
    import argparse
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--workers", type=int, help="LocalCluster worker processes (default: all cores)")
    ap.add_argument("--scheduler", help="an existing Dask scheduler address")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sw = load(bundled(name))
    done = run_sweep(sw, out / f"{stem}.nc", workers=args.workers, scheduler=args.scheduler)
    print(f"{len(sw.cases)} {noun} ({done.computed} computed on {done.cluster}, {done.reused} from the store) "
          f"in {done.wall_time:.1f} s: {done.count('ok')} ok, {done.count('failed')} failed, "
          f"{done.count('refused')} refused")
    return sw, done, out

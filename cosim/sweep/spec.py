"""The sweep file: read, every problem found and named before anything runs, the cases generated.

The format is described in :mod:`cosim.sweep`.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import fnmatch
import importlib
import math
import os
import re
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.analysis import metrics as metric_registry
from cosim.compiler.assembly import assemble
from cosim.core import units
from cosim.core.component import param_fields
from cosim.core.errors import SceneError
from cosim.io import scene as scene_io
from cosim.solver.simulate import columns
from cosim.sweep.cases import Axis, Case, Dim, Draw, draw_samples, generate

__all__ = ["SweepError", "Sweep", "load", "loads", "bundled", "sweep_path", "BUNDLED", "MAX_CASES"]

BUNDLED = scene_io.BUNDLED / "sweeps"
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


def bundled_in(folder: Path, name: str, noun: str, error=None) -> Path:
    """``folder/NAME.toml``, a file shipped with the package; ``error`` (a SweepError class) names the
    bundled ones when there is none of that name."""
    path = folder / f"{name}.toml"
    if not path.is_file():
        choices = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
        raise (error or SweepError)([(noun, f"no bundled {noun} {name!r} (bundled: {choices})")])
    return path


def file_or_bundled(arg: str, folder: Path, noun: str, error=None) -> Path:
    """A file (a .toml name, an existing file or a path), else the name of a file bundled in ``folder``."""
    path = Path(arg)
    if path.suffix.lower() == ".toml" or path.is_file() or len(path.parts) > 1:
        return path
    return bundled_in(folder, arg, noun, error)


def bundled(name: str) -> Path:
    """A sweep file shipped with the package (``cosim/scenes/sweeps/NAME.toml``)."""
    return bundled_in(BUNDLED, name, "sweep")


def sweep_path(arg: str) -> Path:
    """A sweep file (a .toml name, an existing file or a path), else the name of a bundled sweep."""
    return file_or_bundled(arg, BUNDLED, "sweep")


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
    sw.cases = generate(sw)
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
    name = table.get("scene", "oscillator")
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


_EXPECT = ("expected components.NAME.params.FIELD, solver.SETTING, experiment.SETTING or "
           "environment.pressure|temperature")


def _key_info(sc, key: str) -> tuple[str, str, bool]:
    """(SI unit, kind, bindable) of a scene key path, or ValueError saying what is expected."""
    parts = key.split(".") if isinstance(key, str) else []
    if len(parts) == 4 and parts[0] == "components" and parts[2] == "params":
        return _param_info(sc, parts[1], parts[3])
    if len(parts) == 2 and parts[0] in _SECTION_INFO:
        return _SECTION_INFO[parts[0]](parts[1])
    raise ValueError(f"{key!r} is not a scene value that can be swept ({_EXPECT})")


def _param_info(sc, component: str, name: str) -> tuple[str, str, bool]:
    """A component parameter: choices, a flag, a list or a number (bindable unless structural)."""
    comps = {c.name: c for c in sc.components}
    comp = comps.get(component)
    if comp is None:
        raise ValueError(f"no component {component!r} in the base scene (components: {', '.join(comps)})")
    fields = {f.name: f for f in param_fields(type(comp.params))}
    f = fields.get(name)
    if f is None:
        near = difflib.get_close_matches(name, fields, n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ValueError(f"{comp.type_name} {component!r} has no parameter {name!r} ({hint}has: "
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


def _solver_info(name: str) -> tuple[str, str, bool]:
    names = [f.name for f in dataclasses.fields(scene_io.SolverSettings)]
    if name not in names:
        raise ValueError(f"not a solver setting (settings: {', '.join(names)})")
    if name == "backend":
        return "", "choice:" + "|".join(scene_io.BACKENDS), False
    if name == "linear_solver":
        return "", "choice:" + "|".join(scene_io.LINEAR_SOLVERS), False
    if name in scene_io._SOLVER_INTS:
        return "1", "int", False
    return scene_io._SOLVER_UNITS[name], "number", False


def _experiment_info(name: str) -> tuple[str, str, bool]:
    if name in ("duration", "output_interval"):
        return "s", "number", False
    if name == "compression":
        return "", "bool", False
    if name == "record":
        return "", "other", False
    raise ValueError("not an experiment setting (duration, output_interval, record, compression)")


def _environment_info(name: str) -> tuple[str, str, bool]:
    if name in scene_io._ENVIRONMENT:
        return scene_io._ENVIRONMENT[name][0], "number", False
    raise ValueError(f"not an environment value ({', '.join(scene_io._ENVIRONMENT)})")


_SECTION_INFO = {"solver": _solver_info, "experiment": _experiment_info, "environment": _environment_info}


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
        values = _listed_values(problems, where, entry, unit, kind)
    elif "start" in entry or "stop" in entry or "num" in entry:
        values = _range_values(problems, where, entry, key, unit, kind)
    else:
        problems.append((where, "expected values = [...] or start, stop and num"))
        return None
    if values is None or len(problems) > before:
        return None
    name = entry.get("name") if name_default else None
    if name is None:
        name = key.split(".")[-1]
    return Axis(key, str(name), unit, kind, tuple(values), bindable)


def _listed_values(problems, where, entry, unit, kind) -> list | None:
    """The values of ``values = [...]`` (None for a value with a problem), or None with a problem."""
    if any(k in entry for k in ("start", "stop", "num", "spacing")):
        problems.append((where, "give either values or start/stop/num, not both"))
        return None
    raw = entry["values"]
    if not isinstance(raw, list) or not raw:
        problems.append((f"{where}.values", f"{raw!r}: expected a non-empty list of values"))
        return None
    return [_value(problems, f"{where}.values[{i}]", v, unit, kind) for i, v in enumerate(raw)]


def _range_values(problems, where, entry, key, unit, kind) -> list[float] | None:
    """``num`` values from ``start`` to ``stop``, linear or log spaced (15 significant digits)."""
    if kind != "number":
        problems.append((where, f"start/stop/num need a numeric key; {key} takes {kind.split(':')[0]} values"))
        return None
    before = len(problems)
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
    return [float(f"{v:.15g}") for v in values]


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


_BAD_PARAMETERS = {
    "normal": lambda q: not (q["std"] > 0 and math.isfinite(q["mean"]) and math.isfinite(q["std"])),
    "uniform": lambda q: not (math.isfinite(q["low"]) and math.isfinite(q["high"]) and q["low"] < q["high"]),
    "lognormal": lambda q: not (q["median"] > 0 and q["sigma"] > 0 and math.isfinite(q["median"] * q["sigma"]))}
_NEEDS = {"normal": "a finite mean and std > 0", "uniform": "finite low < high",
          "lognormal": "median > 0 and sigma > 0 (the std of ln x)"}


def _monte_carlo(problems, table, sc):
    """(draws, samples, seed) of the [monte_carlo] table; ([], 1, None) when it has problems."""
    if not isinstance(table, dict):
        problems.append(("monte_carlo", f"expected a table [monte_carlo], got {table!r}"))
        return [], 1, None
    _unknown(problems, "monte_carlo", table, ("samples", "seed", "draw"))
    samples, seed = _sample_count(problems, table), _seed(problems, table)
    items = table.get("draw", [])
    if not isinstance(items, list) or not items:
        problems.append(("monte_carlo.draw", "expected [[monte_carlo.draw]] tables (key, distribution, ...)"))
        return [], 1, None
    specs = [_draw_spec(problems, f"monte_carlo.draw[{i}]", entry, sc) for i, entry in enumerate(items)]
    if samples is None or seed is None or any(s is None for s in specs):
        return [], 1, None
    return draw_samples(specs, samples, seed), samples, seed


def _sample_count(problems, table) -> int | None:
    samples = table.get("samples")
    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_CASES:
        problems.append(("monte_carlo.samples", f"{samples!r}: expected a positive integer number of samples"))
        return None
    return samples


def _seed(problems, table) -> int | None:
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        problems.append(("monte_carlo.seed", f"{seed!r}: expected a non-negative integer (the random seed)"))
        return None
    return seed


def _draw_spec(problems, where, entry, sc) -> tuple[Axis, str, dict] | None:
    """(axis without values, distribution, its parameters in SI) of one [[monte_carlo.draw]]."""
    if not isinstance(entry, dict):
        problems.append((where, f"expected a table, got {entry!r}"))
        return None
    dist = entry.get("distribution")
    if dist not in _DISTRIBUTIONS:
        problems.append((f"{where}.distribution", f"{dist!r}: expected one of {', '.join(_DISTRIBUTIONS)}"))
        return None
    _unknown(problems, where, entry, ("key", "name", "distribution", *_DISTRIBUTIONS[dist]))
    key = entry.get("key")
    try:
        unit, kind, bindable = _key_info(sc, key)
    except ValueError as exc:
        problems.append((f"{where}.key", str(exc)))
        return None
    if kind != "number":
        problems.append((f"{where}.key", f"{key} takes {kind.split(':')[0]} values; a distribution needs a "
                         f"numeric value"))
        return None
    params = _distribution_parameters(problems, where, entry, dist, unit)
    if params is None:
        return None
    return Axis(key, str(entry.get("name") or key.split(".")[-1]), unit, kind, (), bindable), dist, params


def _distribution_parameters(problems, where, entry, dist, unit) -> dict | None:
    """The two parameters of the distribution (SI; sigma of a lognormal in 1), checked, or None."""
    params = {}
    for p in _DISTRIBUTIONS[dist]:
        if p not in entry:
            problems.append((f"{where}.{p}", f"required for a {dist} distribution"))
            continue
        params[p] = _value(problems, f"{where}.{p}", entry[p], "1" if p == "sigma" else unit, "number")
    if len(params) != 2 or any(v is None for v in params.values()):
        return None
    if _BAD_PARAMETERS[dist](params):
        problems.append((where, f"{params}: a {dist} distribution needs {_NEEDS[dist]}"))
        return None
    return params


def _series(problems, value, sc) -> tuple[str, ...] | None:
    if value is False:
        return None
    if value is True:
        return tuple(sc.experiment.record)
    names = _strings(problems, "sweep.series", value)
    return tuple(names) if names else None


def _check_record(problems, sc, record) -> None:
    """Every recorded name or glob must match a variable of the base scene (assembled once)."""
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

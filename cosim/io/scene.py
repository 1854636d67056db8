"""Scenes: TOML files describing components, connections, solver settings and the experiment.

The only module that reads TOML. Values are SI numbers or quoted quantities ("25 kPa");
units are converted by :mod:`cosim.core.units`. Every problem (unknown keys, wrong dimensions,
missing or impossible values) is collected and raised together as one SceneError naming
each key, the value and what is expected -- before anything is assembled or solved.

Layout::

    [meta]        name, description
    [environment] pressure (absolute), temperature: the ambient state every component uses
                  unless its own parameter says otherwise
    [solver]      rtol, atol, backend, max_step, ... (SolverSettings)
    [experiment]  start, duration, output_interval
    [components.NAME]  type = "...", params = { key = value, ... }
    [[connections]]    from = "component.variable", to = "component.input"
    [modules.NAME]     kind, side, first, squares, ...: control modules, expanded into components and
                       connections by cosim/robot/builder.py
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from cosim.core import deadline, units
from cosim.compiler.assembly import Connection, check_wiring
from cosim.core.component import Component, Environment, param_fields, range_problem
from cosim.core.errors import SceneError
from cosim.core.registry import ADAPTERS, COMPONENTS, SECTIONS

BUNDLED = Path(__file__).resolve().parent.parent / "scenes"


@dataclass(frozen=True)
class SolverSettings:
    """IDA settings. Tolerances: rtol, and atol as a fraction of each variable's nominal
    value (atol_i = atol * nominal_i; default atol = rtol)."""

    rtol: float = 1e-6
    atol: float | None = None
    backend: str = "native"             # "native" (compiled, default) or "reference" (sksundae)
    max_step: float = 0.0               # s, 0 = unbounded
    first_step: float = 0.0             # s, 0 = IDA's estimate
    min_step: float = 0.0
    max_order: int = 5
    max_num_steps: int = 100_000        # per output interval
    max_nonlin_iters: int = 4
    max_conv_fails: int = 10
    # restarts after a failed step: consistent re-initialisation at the last good step, as after an
    # event (cosim/solver/native/ida_driver.c), each at a later time than the last; 0 = fail at once
    max_recoveries: int = 100
    calc_init_dt: float = 0.01          # s, IDACalcIC's tout1 - t0 (as scikit-sundae)
    chatter_window: float = 1e-3        # s
    chatter_warn: int = 10              # mode changes of one component within the window: warn
    chatter_max: int = 50               # ... stop with an error
    max_events: int = 200_000           # capacity of the event log
    linear_solver: str = "auto"         # "auto" (from the Jacobian pattern), "dense", "band", "sparse", "block"
    # Newton's convergence test of IDA's corrector (native backend; docs/verification.md, "Robustness"):
    # IDASetNonlinConvCoef (0 = IDA's 0.33), and a floor of the rate constant rate / (1 - rate) that
    # IDA carries from step to step (0 = IDA's own test; > 0 also gives IDACalcIC more iterations)
    nonlin_conv_coef: float = 0.0
    newton_rate_floor: float = 0.0

    @property
    def atol_fraction(self) -> float:
        return self.rtol if self.atol is None else self.atol


_SOLVER_UNITS = {"rtol": "1", "atol": "1", "max_step": "s", "first_step": "s", "min_step": "s",
                 "calc_init_dt": "s", "chatter_window": "s", "nonlin_conv_coef": "1", "newton_rate_floor": "1"}
_SOLVER_INTS = ("max_order", "max_num_steps", "max_nonlin_iters", "max_conv_fails", "chatter_warn",
                "chatter_max", "max_events", "max_recoveries")
BACKENDS = ("native", "reference")
_C_INT_MAX = 2 ** 31 - 1                    # the C driver's int
_INT_LIMITS = {"max_num_steps": 2 ** 62,     # a C long
               "chatter_warn": 10 ** 6, "chatter_max": 10 ** 6}   # the guard keeps that many times per group
# (low, high, reason): outside these the numbers stop meaning anything
_SOLVER_RANGES = {"rtol": (1e-14, 0.1, ""),
                  "atol": (1e-16, 1.0, " (a fraction of each variable's nominal value)"),
                  "calc_init_dt": (1e-9, 1e6, " s (IDACalcIC's look-ahead)"),
                  "nonlin_conv_coef": (0.0, 1.0, " (0: IDA's default 0.33)"),
                  "newton_rate_floor": (0.0, 1e3, " (0: IDA's own convergence test)")}
LINEAR_SOLVERS = ("auto", "dense", "band", "sparse", "block")


@dataclass(frozen=True)
class Experiment:
    duration: float = 10.0          # s: the length of the run, which ends at start + duration
    output_interval: float = 0.01   # s
    record: tuple[str, ...] = ("*",)   # variables to record: names or globs ("valve.*")
    compression: bool = False          # zlib-compress the netCDF variables
    start: float = 0.0              # s: the time the run starts at (time events keep absolute times)
    given: tuple[str, ...] = ()     # the keys the scene set (the rest are defaults)

    @property
    def end(self) -> float:
        """The time the run ends at: ``start + duration``."""
        return self.start + self.duration


@dataclass
class Scene:
    name: str
    description: str
    components: list[Component]
    connections: list[Connection]
    solver: SolverSettings = field(default_factory=SolverSettings)
    experiment: Experiment = field(default_factory=Experiment)
    environment: Environment = field(default_factory=Environment)
    text: str = ""
    path: str = ""
    data: dict = field(default_factory=dict)    # the scene as read, with the overrides merged in


#: bundled names that stand for another bundled scene: ``default`` is the scene ``make run`` runs
ALIASES = {"default": "phototaxis"}


def bundled(name: str = "default") -> Path:
    """Path of a scene shipped with the package (``cosim/scenes/NAME.toml``, or an alias of one)."""
    path = BUNDLED / f"{ALIASES.get(name, name)}.toml"
    if not path.exists():
        choices = ", ".join(sorted([*ALIASES, *(p.stem for p in BUNDLED.glob("*.toml"))]))
        raise SceneError([("scene", f"no bundled scene {name!r} (bundled: {choices})")])
    return path


def load(path: str | Path, overrides: dict | None = None) -> Scene:
    """Read and validate a scene file; ``overrides`` are merged into the TOML table first."""
    path = Path(path)
    try:
        if path.exists() and not path.is_file():
            raise SceneError([("scene", f"cannot read {path}: not a regular file")])
        if path.stat().st_size > _MAX_SCENE_BYTES:
            raise SceneError([("scene", f"{path} is larger than {_MAX_SCENE_BYTES // 2**20} MiB; "
                               f"expected a TOML scene")])
        raw = path.read_bytes()
    except OSError as exc:
        raise SceneError([("scene", f"cannot read {path}: {exc.strerror}")]) from None
    return loads(_decode(raw, path), overrides, source=str(path))


_MAX_SCENE_BYTES = 16 * 2 ** 20


def _decode(raw: bytes, path) -> str:
    """TOML is UTF-8; a UTF-8 or UTF-16 byte-order mark is honoured, anything else is refused."""
    for bom, codec in ((b"\xef\xbb\xbf", "utf-8-sig"), (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16")):
        if raw.startswith(bom):
            try:
                return raw.decode(codec)
            except UnicodeDecodeError:
                break
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError([("scene", f"{path} is not UTF-8 text (byte {exc.start}: {raw[exc.start:exc.start + 1]!r});"
                           f" expected a TOML scene saved as UTF-8")]) from None


def loads(text: str, overrides: dict | None = None, source: str = "<string>") -> Scene:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError([("scene", f"{source} is not valid TOML: {exc}")]) from None
    except RecursionError:
        raise SceneError([("scene", f"{source} nests arrays or tables too deeply to be a scene")]) from None
    except ValueError:   # tomllib refuses an integer of more than 4300 digits (Python's conversion limit)
        raise SceneError([_long_integer(text, source)]) from None
    if overrides:
        data = _merge(data, overrides)
    problems: list[tuple[str, str]] = []
    _unknown(problems, "", data, ("meta", "environment", "solver", "experiment", "components", "connections",
                                  *SECTIONS))
    for section in SECTIONS:   # plug-in tables (the robot's [modules] shorthand): rewrite the data first
        if section in data:
            data = SECTIONS[section](problems, data)
    meta = data.get("meta", {})
    _unknown(problems, "meta", meta, ("name", "description"))
    solver = _solver(problems, data.get("solver", {}))
    experiment = _experiment(problems, data.get("experiment", {}))
    environment = _environment(problems, data.get("environment", {}))
    components = _components(problems, data.get("components", {}), environment)
    connections = _connections(problems, data.get("connections", []))
    listed = data.get("components") if isinstance(data.get("components"), dict) else {}
    failed = frozenset(listed) - {c.name for c in components}
    problems += check_wiring(components, connections, skip=failed)[0]
    problems += _scene_checks(components)
    if problems:
        raise SceneError(problems)
    deadline.check("loading the scene")
    return Scene(name=str(meta.get("name", Path(source).stem)), description=str(meta.get("description", "")),
                 components=components, connections=connections, solver=solver, experiment=experiment,
                 environment=environment, text=text, path=source, data=data)


_INT_DIGITS = 4300   # Python's limit on converting a decimal string to an int (sys.get_int_max_str_digits)
_LONG_DIGITS = re.compile(r"\d[\d_]{%d,}" % (_INT_DIGITS - 1))
_TABLE_HEADER = re.compile(r"^\s*\[+([^\]\n]+)\]+", re.MULTILINE)


def _long_integer(text: str, source: str) -> tuple[str, str]:
    """The problem of a TOML text with an integer too long to convert: its line and its key."""
    found = _LONG_DIGITS.search(text)
    if found is None:
        return "scene", f"{source} holds a number TOML cannot convert"
    line_start = text.rfind("\n", 0, found.start()) + 1
    line = text[line_start:found.start()]
    key = line.split("=", 1)[0].strip() if "=" in line else ""
    table = _TABLE_HEADER.findall(text, 0, line_start)
    if key and table:
        key = f"{table[-1].strip()}.{key}"
    return (units.shorten(key)[1:-1] if key else "scene",
            f"line {text.count(chr(10), 0, found.start()) + 1}: an integer of {found.end() - found.start()} digits; "
            f"expected a number a scene can use (at most {_INT_DIGITS} digits)")


def overrides_from(items: list[str]) -> dict:
    """Nested overrides from "dotted.key=VALUE" strings (VALUE is TOML; a bare word or quantity such
    as 25 kPa is taken as a string), as the CLI's --set gives them."""
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SceneError([("--set", f"{units.shorten(item)}: expected KEY=VALUE")])
        try:
            parsed = tomllib.loads(f"v = {value}")["v"]
        except RecursionError:
            raise SceneError([("--set", f"{key.strip()}: the value nests arrays too deeply")]) from None
        except tomllib.TOMLDecodeError:
            parsed = value  # a bare word or quantity: take it as a string ("25 kPa")
        except ValueError:   # (after its subclass TOMLDecodeError) an integer of more than 4300 digits
            raise SceneError([("--set", f"{units.shorten(key.strip())}: an integer of more than "
                               f"{_INT_DIGITS} digits; expected a number a scene can use")]) from None
        parts = [part.strip() for part in key.strip().split(".")]
        if not all(parts):
            raise SceneError([("--set", f"{units.shorten(item)}: {key.strip()!r} is not a dotted key such as solver.rtol")])
        node = out
        for depth, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise SceneError([("--set", f"{units.shorten(item)}: {'.'.join(parts[:depth + 1])} was already set to a "
                                  f"value, so it cannot hold {'.'.join(parts[depth + 1:])}")])
        if isinstance(node.get(parts[-1]), dict):
            raise SceneError([("--set", f"{units.shorten(item)}: {key.strip()} already holds keys set by another --set")])
        node[parts[-1]] = parsed
    return out


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _unknown(problems, prefix: str, table, allowed) -> None:
    if not isinstance(table, dict):
        problems.append((prefix or "scene", f"expected a table, got {units.shorten(table)}"))
        return
    for key in table:
        if key not in allowed:
            near = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else f" (allowed: {', '.join(allowed)})"
            problems.append((f"{prefix}.{key}" if prefix else key, f"unknown key{hint}"))


def _failed(problems, prefix: str) -> set[str]:
    """Names of the keys under ``prefix`` that already have a problem."""
    return {k[len(prefix) + 1:] for k, _ in problems if k.startswith(prefix + ".")}


def _number(problems, key: str, value, unit: str, *, positive=False, nonnegative=False,
            minimum=None, maximum=None, allow_inf=False, plausible=False) -> float | None:
    try:
        x = units.to_si(value, unit)
    except units.UnitProblem as exc:
        problems.append((key, str(exc)))  # the message repeats the value and says what is expected
        return None
    shown = f"{units.shorten(value)}" if isinstance(value, str) else f"{x:g}"
    problem = range_problem(x, shown, units.describe(unit), positive=positive, nonnegative=nonnegative,
                            minimum=minimum, maximum=maximum, allow_inf=allow_inf,
                            si_unit=unit if plausible else None)
    if problem:
        problems.append((key, problem))
        return None
    return x


def _solver(problems, table) -> SolverSettings:
    names = [f.name for f in dataclasses.fields(SolverSettings)]
    _unknown(problems, "solver", table, names)
    if not isinstance(table, dict):
        return SolverSettings()
    values = {}
    for key, value in table.items():
        x = _solver_value(problems, key, value)
        if x is not _REFUSED:
            values[key] = x
    out = SolverSettings(**values)
    if out.rtol > 1e-3 and "rtol" in values and "rtol" not in _failed(problems, "solver"):
        warnings.warn(f"solver.rtol = {out.rtol:g} is above 1e-3: expect errors of a percent or more (the "
                      f"oscillator's period is 1 % off at 1e-3; docs/results.md, Stress)", UserWarning, stacklevel=4)
    _solver_consistency(problems, out)
    return out


_REFUSED = object()   # a solver value with a problem (or an unknown key): left at its default


def _solver_value(problems, key: str, value):
    """One [solver] value checked (SI for a quantity), or _REFUSED with its problem."""
    k = f"solver.{key}"
    choices = {"backend": BACKENDS, "linear_solver": LINEAR_SOLVERS}.get(key)
    if choices is not None:
        if value not in choices:
            problems.append((k, f"{units.shorten(value)}: expected one of {', '.join(choices)}"))
            return _REFUSED
        return value
    if key in _SOLVER_INTS:
        return _solver_int(problems, key, value)
    if key in _SOLVER_UNITS:
        x = _number(problems, k, value, _SOLVER_UNITS[key],
                    positive=key in ("rtol", "atol", "calc_init_dt", "chatter_window"),
                    nonnegative=True)
        if x is None:
            return _REFUSED
        lo, hi, why = _SOLVER_RANGES.get(key, (None, None, ""))
        if lo is not None and not lo <= x <= hi:
            problems.append((k, f"{x:g} is outside the usable range {lo:g} ... {hi:g}{why}"))
        return x
    return _REFUSED


def _solver_int(problems, key: str, value):
    """An integer [solver] setting within its range, or _REFUSED with its problem."""
    k = f"solver.{key}"
    lowest = 0 if key in ("chatter_warn", "max_recoveries") else 1
    if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
        what = "a non-negative" if lowest == 0 else "a positive"
        problems.append((k, f"{units.shorten(value)}: expected {what} integer"))
    elif key == "max_order" and not 1 <= value <= 5:
        problems.append((k, f"{value}: IDA's BDF order must be between 1 and 5"))
    elif value > _INT_LIMITS.get(key, _C_INT_MAX):
        problems.append((k, f"{units.shorten(value)}: expected at most {_INT_LIMITS.get(key, _C_INT_MAX)} "
                         f"(the solver's integer range)"))
    else:
        return value
    return _REFUSED


def _solver_consistency(problems, out: SolverSettings) -> None:
    """The settings that bound each other: min_step <= max_step, chatter_warn <= chatter_max."""
    if 0 < out.max_step < out.min_step and not {"min_step", "max_step"} & _failed(problems, "solver"):
        problems.append(("solver.min_step", f"{out.min_step:g} s must not exceed max_step = {out.max_step:g} s"))
    if out.chatter_warn > out.chatter_max and not {"chatter_warn", "chatter_max"} & _failed(problems, "solver"):
        problems.append(("solver.chatter_warn", f"{out.chatter_warn} must not exceed chatter_max = {out.chatter_max}"))


def _experiment(problems, table) -> Experiment:
    _unknown(problems, "experiment", table, ("start", "duration", "output_interval", "record", "compression"))
    if not isinstance(table, dict):
        return Experiment()
    values = {}
    if "record" in table:
        rec = table["record"]
        if isinstance(rec, str):
            rec = [rec]
        if not isinstance(rec, list) or not rec or not all(isinstance(r, str) and r.strip() for r in rec):
            problems.append(("experiment.record", f"{table['record']!r}: expected a list of variable names or "
                             f"globs such as [\"valve.*\", \"actuator.pressure\"]"))
        else:
            values["record"] = tuple(r.strip() for r in rec)
    if "compression" in table:
        if not isinstance(table["compression"], bool):
            problems.append(("experiment.compression", f"{table['compression']!r}: expected true or false"))
        else:
            values["compression"] = table["compression"]
    for key in ("duration", "output_interval"):
        if key in table:
            x = _number(problems, f"experiment.{key}", table[key], "s", positive=True)
            if x is not None:
                values[key] = x
    if "start" in table:   # any finite time, negative too (FMI's startTime may be)
        x = _number(problems, "experiment.start", table["start"], "s", minimum=-1e12, maximum=1e12)
        if x is not None:
            values["start"] = x
    out = Experiment(**values, given=tuple(k for k in ("start", "duration", "output_interval") if k in table))
    if {"start", "duration", "output_interval"} & _failed(problems, "experiment"):
        return out  # already reported; comparing with a default would only confuse
    if out.output_interval <= 1e-9 * abs(out.start):
        problems.append(("experiment.start", f"{out.start:g} s: an output interval of {out.output_interval:g} s "
                         f"is below 1e-9 of the start time, where the time grid loses its digits (expected a "
                         f"start time of at most {out.output_interval * 1e9:g} s in magnitude)"))
        return out
    if "output_interval" in values and out.output_interval > out.duration:
        problems.append(("experiment.output_interval",
                         f"{out.output_interval:g} s is longer than the duration {out.duration:g} s "
                         f"(expected an output interval of at most the duration)"))
    elif out.duration / out.output_interval > 1e8:
        problems.append(("experiment.output_interval",
                         f"{out.output_interval:g} s gives more than 100 million output points; use a longer interval"))
    return out


# plausible ranges of the [environment] table (SI): a lab, a mountain, a pressurised room
_ENVIRONMENT = {"pressure": ("Pa", 50e3, 200e3, "50-200 kPa absolute"),
                "temperature": ("K", 200.0, 400.0, "200-400 K")}


def _environment(problems, table) -> Environment:
    """The ``[environment]`` table: ambient absolute pressure and temperature, in plausible ranges.
    (A temperature difference such as "20 delta_degC" is refused by cosim.core.units.)"""
    _unknown(problems, "environment", table, tuple(_ENVIRONMENT))
    if not isinstance(table, dict):
        return Environment()
    values = {}
    for key, (unit, low, high, text) in _ENVIRONMENT.items():
        if key not in table:
            continue
        k, raw = f"environment.{key}", table[key]
        x = _number(problems, k, raw, unit, positive=True)
        if x is None:
            continue
        if not low <= x <= high:
            shown = f"{units.shorten(raw)}" if isinstance(raw, str) else f"{x:g}"
            problems.append((k, f"{shown} = {x:g} {unit} is outside the plausible range {text}"))
            continue
        values[key] = x
    return Environment(**values)


def _warn_ambient(key: str, comp: Component, table: dict, environment: Environment) -> None:
    """Warn when a component's explicitly given ambient parameter disagrees with the environment
    (it keeps its own value; components/ambient.py: ``ambient_params``)."""
    defaults = getattr(comp, "environment_defaults", {})
    for name in getattr(comp, "ambient_params", ()):
        value = getattr(comp.params, name, None)
        env_field = defaults.get(name)
        if name not in table or value is None or env_field is None:
            continue
        env_value = getattr(environment, env_field)
        if not math.isclose(value, env_value, rel_tol=1e-12, abs_tol=0.0):
            unit = _ENVIRONMENT[env_field][0]
            warnings.warn(f"{key}.params.{name} = {value:g} {unit} disagrees with environment.{env_field} = "
                          f"{env_value:g} {unit}; the component keeps its own value", UserWarning, stacklevel=4)


def _components(problems, table, environment: Environment | None = None) -> list[Component]:
    environment = environment or Environment()
    if not isinstance(table, dict):
        problems.append(("components", f"expected a table of components ([components.NAME]), got {units.shorten(table)}"))
        return []
    if not table:
        problems.append(("components", "the scene defines no components (add [components.NAME] tables)"))
        return []
    out = []
    for name, spec in table.items():
        key = f"components.{name}"
        deadline.check(f"reading {units.shorten(key)[1:-1]}")
        if "." in name:
            problems.append((key, "component names must not contain '.'"))
            continue
        if not isinstance(spec, dict):
            problems.append((key, f"expected a table with 'type' and 'params', got {units.shorten(spec)}"))
            continue
        _unknown(problems, key, spec, ("type", "params"))
        type_name = spec.get("type")
        types = [*COMPONENTS, *ADAPTERS]   # names only: a class is imported when a scene uses it
        named = isinstance(type_name, str)
        registry = COMPONENTS if named and type_name in COMPONENTS else ADAPTERS
        cls = registry[type_name] if named and type_name in registry else None
        if type_name is None:
            problems.append((f"{key}.type", f"required: the component type (one of: {', '.join(sorted(types))})"))
            continue
        if cls is None:
            near = difflib.get_close_matches(str(type_name), types, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            problems.append((f"{key}.type", f"{units.shorten(type_name)} is not a component type ({hint}known: "
                             f"{', '.join(sorted(types))})"))
            continue
        loader = getattr(cls, "from_scene", None)
        if loader is not None:   # a component that reads its own table (an FMU: its variables come from its file)
            comp = loader(name, spec.get("params", {}), f"{key}.params", problems, environment)
            if comp is not None:
                out.append(comp)
            continue
        params = _params(problems, f"{key}.params", cls.Params, spec.get("params", {}))
        if params is None:
            continue
        comp = cls(name, params, environment)
        _warn_ambient(key, comp, spec.get("params", {}), environment)
        for pkey, msg in comp.check():
            problems.append((f"{key}.params.{pkey}", msg))
        out.append(comp)
    return out


def _params(problems, key: str, params_type, table):
    fields = {f.name: f for f in param_fields(params_type)}
    before = len(problems)
    _unknown(problems, key, table, tuple(fields))
    if not isinstance(table, dict):
        return None
    values = {}
    for name, f in fields.items():
        meta = f.metadata
        k = f"{key}.{name}"
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                problems.append((k, f"required ({meta['doc']}, {units.describe(meta['unit'])})"))
            continue
        raw = table[name]
        default = _default_of(f)
        if meta["choices"]:
            if raw not in meta["choices"]:
                problems.append((k, f"{units.shorten(raw)}: expected one of {', '.join(map(repr, meta['choices']))}"))
            else:
                values[name] = raw
        elif isinstance(default, bool):
            if not isinstance(raw, bool):
                problems.append((k, f"{units.shorten(raw)}: expected true or false"))
            else:
                values[name] = raw
        elif isinstance(default, tuple):
            if not isinstance(raw, list):
                problems.append((k, f"{units.shorten(raw)}: expected a list of values in {units.describe(meta['unit'])}"))
                continue
            items = [_number(problems, f"{k}[{i}]", v, meta["unit"], positive=meta["positive"],
                             nonnegative=meta["nonnegative"], minimum=meta["minimum"], maximum=meta["maximum"],
                             plausible=True)
                     for i, v in enumerate(raw)]
            if all(x is not None for x in items):
                values[name] = tuple(items)
        else:
            x = _number(problems, k, raw, meta["unit"], positive=meta["positive"], nonnegative=meta["nonnegative"],
                        minimum=meta["minimum"], maximum=meta["maximum"],
                        allow_inf=isinstance(default, float) and math.isinf(default), plausible=True)
            if x is not None:
                values[name] = x
    if len(problems) > before:
        return None
    return params_type(**values)


def _default_of(f: dataclasses.Field):
    """A parameter's default, or for a required one a stand-in of its declared type (to pick the parser)."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    type_name = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
    return {"bool": False, "tuple": ()}.get(type_name.split("[")[0].strip(), None)


def _connections(problems, items) -> list[Connection]:
    if not isinstance(items, list):
        problems.append(("connections", "expected an array of tables ([[connections]])"))
        return []
    out = []
    for i, item in enumerate(items):
        key = f"connections[{i}]"
        if not isinstance(item, dict):
            problems.append((key, f"expected a table with 'from' and 'to', got {units.shorten(item)}"))
            continue
        _unknown(problems, key, item, ("from", "to"))
        src, dst = item.get("from"), item.get("to")
        if not isinstance(src, str) or not isinstance(dst, str):
            problems.append((key, "needs from = \"component.variable\" and to = \"component.input\""))
            continue
        out.append(Connection(src, dst, key))
    return out


def _scene_checks(components: list[Component]) -> list[tuple[str, str]]:
    """Checks across components that need no solving (each component's ``scene_checks``, e.g. can a
    valve ever snap?), keyed like ``check()``'s: components.NAME.params.PARAM (or components.NAME)."""
    problems = []
    for c in components:
        for pkey, msg in c.scene_checks(components):
            problems.append((f"components.{c.name}.params.{pkey}" if pkey else f"components.{c.name}", msg))
    return problems

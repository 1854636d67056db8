"""The Python API: run a scene, look at its results, find the scenes and components there are.

::

    import cosim
    result = cosim.run("oscillator", set={"experiment.duration": "10 s", "solver.rtol": 1e-8})
    result.dataset["actuator.gauge_pressure"]       # an xarray DataArray
    result.plot("oscillator.png")
    result.save("oscillator.nc")

A scene is a bundled name (:func:`scenes`), a TOML file or a :class:`cosim.io.scene.Scene`; ``set`` takes
the dotted keys and values of ``cosim run --set`` (a string value is read as TOML, else kept as text:
``"22 kPa"``). Every problem with them is one :class:`cosim.core.errors.SceneError` naming the key, the
value and what is expected, raised before anything is solved. The heavy modules (the unit registry, the
solver, xarray, matplotlib) are imported by the functions that need them; :mod:`cosim` imports this module
on first use of one of its names, so ``import cosim`` stays cheap.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cosim.core.component import param_fields
from cosim.core.deadline import wall_limit
from cosim.core.errors import CosimError, SceneError
from cosim.core.registry import ADAPTERS, COMPONENTS
from cosim.io import scene as scene_io
from cosim.io.files import safe_name, same_file
from cosim.io.records import RunResult
from cosim.robot import averaged

__all__ = ["run", "load_scene", "scenes", "component_types", "component_type", "Result", "RecordedEvent",
           "ComponentInfo", "ParameterInfo", "scene_path", "overrides", "design"]


# -- scenes -----------------------------------------------------------------------------------------

def scene_path(scene: str | Path | None) -> Path:
    """The file of ``scene``: a path (a ``.toml`` name, an existing file or a path with a folder), else
    the name of a bundled scene (None: the bundled ``default``)."""
    if scene is None:
        return scene_io.bundled("default")
    if not isinstance(scene, (str, Path)):
        raise SceneError([("scene", f"{scene!r}: expected the name of a bundled scene, a scene file or a Scene "
                                    f"(cosim.load_scene), got a {type(scene).__name__}")])
    path = Path(scene)
    if path.suffix.lower() == ".toml" or path.is_file() or len(path.parts) > 1:
        return path
    return scene_io.bundled(str(scene))


def overrides(values: Mapping[str, Any] | None) -> dict:
    """Nested scene overrides from ``{"dotted.key": value}``, as ``--set`` gives them: a string value is
    read as TOML (``"1e-8"``, ``'"membrane"'``) or else kept as text (``"22 kPa"``); other values are used
    as they are (numbers, booleans, lists, tables)."""
    out: dict = {}
    if values is None:
        return out
    if not isinstance(values, Mapping):
        raise SceneError([("set", f"{values!r}: expected a mapping of dotted keys to values, "
                                  f"e.g. {{'solver.rtol': 1e-8}}")])
    for key, value in values.items():
        parts = [part.strip() for part in key.split(".")] if isinstance(key, str) else []
        if not parts or not all(parts):
            raise SceneError([("set", f"{key!r}: expected a dotted key such as 'solver.rtol'")])
        node = out
        for depth, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise SceneError([(f"set[{key!r}]", f"{'.'.join(parts[:depth + 1])} is already set to a value, "
                                                   f"so it cannot hold {'.'.join(parts[depth + 1:])}")])
        if isinstance(node.get(parts[-1]), dict):
            raise SceneError([(f"set[{key!r}]", f"{'.'.join(parts)} already holds keys set by another entry")])
        node[parts[-1]] = _value(value)
    return out


def _value(value):
    """A ``set`` value as a scene reads it (a string as ``--set`` reads it)."""
    if not isinstance(value, str):
        return copy.deepcopy(value)
    try:
        return tomllib.loads(f"v = {value}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        return value   # a bare word or a quantity ("22 kPa"): text


def load_scene(scene: Any = "default", set: Mapping[str, Any] | None = None):  # noqa: A002 - the CLI's --set
    """Read and check a scene.

    Parameters
    ----------
    scene : str, path or Scene
        A bundled name (``"phototaxis"``; see :func:`scenes`), a TOML file, or a loaded Scene (returned as it
        is; ``set`` then needs the name or the file instead).
    set : mapping, optional
        Dotted keys and values, as ``cosim run --set``: ``{"components.valve.params.snap_pressure": "22 kPa"}``.

    Returns
    -------
    cosim.io.scene.Scene

    Raises
    ------
    SceneError
        Every problem at once, each naming the key, the value and what is expected.
    """
    if isinstance(scene, scene_io.Scene):
        if set:
            raise SceneError([("set", f"scene {scene.name!r} is already loaded: give its name or file to apply "
                                      f"set= ({', '.join(map(str, set))})")])
        return scene
    return scene_io.load(scene_path(scene), overrides(set))


def scenes() -> dict[str, str]:
    """The bundled scenes: name -> description (``default`` is the scene ``make run`` runs)."""
    out = {}
    for path in sorted(scene_io.BUNDLED.glob("*.toml")):
        meta = tomllib.loads(path.read_text(encoding="utf-8")).get("meta", {})
        out[path.stem] = str(meta.get("description", ""))
    for alias, target in scene_io.ALIASES.items():
        out[alias] = f"the scene 'make run' runs: {target} ({out.get(target, '')})"
    return dict(sorted(out.items()))


# -- running ----------------------------------------------------------------------------------------

class RecordedEvent(NamedTuple):
    """One event of a run: when, in which component, which event."""

    time: float
    component: str
    name: str


@dataclass(frozen=True, repr=False, eq=False)
class Result(RunResult):
    """The results of :func:`run`: a :class:`cosim.io.records.RunResult` (``result["valve.mode"]``,
    ``result.time``, ``result.attrs``) with the scene it came from and, for a run streamed to a file,
    that file (``path``; the arrays are then read from it on demand).

    ``dataset`` is the xarray Dataset (opened lazily from the file of a streamed run), ``events`` the
    event log, ``stats`` the solver's statistics; :meth:`plot` draws it and :meth:`save` writes it.
    """

    scene: Any = None
    path: Path | None = None
    _cache: dict = field(default_factory=dict, compare=False)

    @property
    def streamed(self) -> bool:
        return self.path is not None

    @property
    def dataset(self):
        """The results as an xarray Dataset (a streamed run's file opened lazily: nothing is read until
        used; :meth:`close` closes it)."""
        if "dataset" not in self._cache:
            from cosim.io import results   # deferred: xarray and netCDF4 are heavy
            self._cache["dataset"] = results.open_results(self.path) if self.streamed else results.to_dataset(self)
        return self._cache["dataset"]

    def __getitem__(self, name: str) -> np.ndarray:
        """The values of variable ``name`` ("component.variable") over time."""
        if self.streamed:
            if name not in self.dataset.data_vars:
                raise KeyError(f"no variable {name!r} (has: {', '.join(map(str, self.dataset.data_vars))})")
            return np.asarray(self.dataset[name].values)
        return super().__getitem__(name)

    @property
    def events(self) -> tuple[RecordedEvent, ...]:
        """The event log: (time s, component, event name) in the order they happened."""
        if not self.streamed:
            return tuple(RecordedEvent(float(t), c, n)
                         for t, c, n in zip(self.event_time, self.event_component, self.event_name))
        ds = self.dataset
        if "event_time" not in ds:
            return ()
        return tuple(RecordedEvent(float(t), str(c), str(n)) for t, c, n in
                     zip(ds["event_time"].values, ds["event_component"].values, ds["event_name"].values))

    @property
    def stats(self) -> dict:
        """The solver's statistics (steps, residual and Jacobian evaluations, events, times in s, backend)."""
        return dict(self.attrs.get("stats", {}))

    def plot(self, path: str | Path | None = None, variables=None, **options) -> Path:
        """Draw the results into ``path`` (default: beside a streamed run's file, else ``<scene>.png`` in the
        current folder) with :func:`cosim.io.plot.plot_dataset`; ``variables`` and ``options`` go to it.
        Returns the file written."""
        from cosim.io.plot import plot_dataset   # deferred: matplotlib is heavy
        if path is None:
            path = self.path.with_suffix(".png") if self.streamed else Path.cwd() / f"{safe_name(self._name)}.png"
        options.setdefault("title", self._name)
        return plot_dataset(self.dataset, path, variables=variables, **options)

    def save(self, path: str | Path) -> Path:
        """Write the results to the netCDF file ``path`` (atomically: a complete file or none) and return it."""
        from cosim.io.results import write_netcdf   # deferred: xarray and netCDF4 are heavy
        if self.streamed and same_file(path, self.path):
            return Path(path)
        return write_netcdf(self.dataset if self.streamed else self, path)

    def close(self) -> None:
        """Close a lazily opened dataset (a streamed run's file)."""
        ds = self._cache.pop("dataset", None)
        if ds is not None:
            ds.close()

    def __enter__(self) -> "Result":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def _name(self) -> str:
        return str(self.attrs.get("scene_name") or getattr(self.scene, "name", "") or "cosim")

    def __repr__(self) -> str:
        where = f"streamed to {self.path}" if self.streamed else f"{len(self.time)} rows, {len(self.variables)} variables"
        return (f"<cosim.Result {self._name!r}: {where}, {self.stats.get('n_events', len(self.event_time))} events, "
                f"{self.attrs.get('status', '?')}>")


def run(scene: Any = "default", set: Mapping[str, Any] | None = None, *,  # noqa: A002 - the CLI's --set
        backend: str | None = None, output: str | Path | None = None, record=None,
        max_wall: float | None = None, progress=None, system=None, model: str = "full",
        cycles: int | None = None):
    """Solve a scene (``model="averaged"``: cycle by cycle, :mod:`cosim.robot.averaged`).

    Parameters
    ----------
    scene : str, path or Scene
        A bundled name (see :func:`scenes`; default ``"default"``, the scene ``make run`` runs), a TOML file,
        or a loaded Scene (:func:`load_scene`).
    set : mapping, optional
        Scene values to change, as ``cosim run --set``: ``{"solver.rtol": 1e-8, "experiment.duration": "20 s"}``.
    backend : {"native", "reference"}, optional
        Overrides ``[solver] backend``.
    output : path, optional
        Stream the results into this netCDF file as they are computed (memory stays flat); the result then
        reads its arrays from the file.
    record : sequence of str, optional
        Variable names or globs to record (default: the scene's ``[experiment] record``).
    max_wall : float, optional
        Stop cleanly after this many seconds of wall-clock time (:class:`cosim.core.errors.Interrupted`).
    progress : callable, optional
        ``progress(t, t_end)``, called after each chunk of output rows.
    system : cosim.compiler.system.System, optional
        An already assembled (or re-bound) system of this scene: skips the assembly.
    model : {"full", "averaged"}, optional
        ``"averaged"``: the cycle-averaged robot (one row per valve or stroke cycle); it takes
        ``backend``, ``output``, ``progress`` and ``cycles`` (default: the cycles in the duration).
    cycles : int, optional
        Cycles the averaged model steps after the first.

    Returns
    -------
    Result
        (``model="averaged"``: an xarray Dataset, written to ``output`` if given.)

    Raises
    ------
    SceneError
        A problem with the scene or ``set``, before anything is solved.
    SolverError
        The integration failed; it names the component and the time, with the partial results.
    """
    from cosim.solver.simulate import run as solve   # deferred: the solver imports the unit registry
    if averaged.check_model(model) == "averaged" or cycles is not None:
        return _averaged(scene, set, model, cycles, backend=backend, output=output, progress=progress,
                         record=record, max_wall=max_wall, system=system)
    with wall_limit(max_wall):   # loading, the body's statics, assembly, compilation and the solve
        sc = load_scene(scene, set)
        raw = solve(sc, backend=backend, system=system, output=output, record=record, max_wall=max_wall,
                    progress=progress)
    path = Path(raw.attrs["output"]) if output is not None and raw.attrs.get("output") else None
    kept = {f.name: getattr(raw, f.name) for f in dataclasses.fields(RunResult)}
    return Result(**kept, scene=sc, path=path)


def _averaged(scene, set, model, cycles, *, backend, output, progress, **unsupported):  # noqa: A002
    """:func:`run` with ``model="averaged"``: every unsupported argument refused by name first."""
    given = [k for k, v in unsupported.items() if v is not None]
    if model != "averaged":
        raise SceneError([("cycles", f"{cycles!r}: only with model='averaged'")])
    if given:
        raise SceneError([(given[0], "not supported with model='averaged' (it records one row per cycle)")])
    sc = load_scene(scene, set)
    ds = averaged.run(sc, cycles, backend=backend, progress=progress)
    if output is not None:
        averaged.save(ds, output)
    return ds


# -- components -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ParameterInfo:
    """One parameter of a component type, as its ``Params`` declares it (SI units)."""

    name: str
    unit: str           # SI ("Pa", "m^3", "1" dimensionless, "" text)
    default: Any        # None when required
    required: bool
    bounds: str         # "> 0", ">= 0", ">= 1", "<= 5", "" (none of its own)
    choices: tuple
    doc: str
    source: str         # where the default comes from


@dataclass(frozen=True)
class ComponentInfo:
    """A component type: its parameters, inputs, outputs and variables (with the default parameters)."""

    type: str
    summary: str        # the first line of its documentation
    doc: str
    parameters: dict[str, ParameterInfo]
    inputs: tuple = ()        # cosim.core.component.Input
    outputs: tuple = ()       # cosim.core.component.Var
    states: tuple = ()
    algebraics: tuple = ()
    note: str = ""            # why the declarations are not listed (an FMU's come from its file)


def _bounds(meta: Mapping) -> str:
    parts = []
    if meta.get("positive"):
        parts.append("> 0")
    elif meta.get("nonnegative"):
        parts.append(">= 0")
    if meta.get("minimum") is not None:
        parts.append(f">= {meta['minimum']:g}")
    if meta.get("maximum") is not None:
        parts.append(f"<= {meta['maximum']:g}")
    return ", ".join(parts)


def _parameters(params_type) -> dict[str, ParameterInfo]:
    out = {}
    for f in param_fields(params_type) if params_type is not None else ():
        meta = f.metadata
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        default = None if required else (f.default if f.default is not dataclasses.MISSING else f.default_factory())
        out[f.name] = ParameterInfo(f.name, str(meta.get("unit", "")), default, required, _bounds(meta),
                                    tuple(meta.get("choices") or ()), str(meta.get("doc", "")),
                                    str(meta.get("source", "")))
    return out


def _describe(type_name: str, cls) -> ComponentInfo:
    doc = " ".join((cls.__doc__ or "").split())
    summary = (cls.__doc__ or "").strip().split("\n\n")[0]
    params = _parameters(getattr(cls, "Params", None))
    try:
        instance = cls(type_name)   # declarations may depend on the parameters: those of the defaults
    except CosimError:   # an adapter (an FMU) needs its file to declare anything
        return ComponentInfo(type_name, " ".join(summary.split()), doc, params,
                             note="its inputs and outputs are those of the file it is given")
    return ComponentInfo(type_name, " ".join(summary.split()), doc, params, tuple(instance.inputs),
                         tuple(instance.outputs), tuple(instance.states), tuple(instance.algebraics))


def component_type(type_name: str) -> ComponentInfo:
    """The component type a scene names with ``type = "<type_name>"``.

    Raises
    ------
    CosimError
        An unknown type, naming the closest ones.
    """
    known = [*COMPONENTS, *ADAPTERS]
    if type_name not in COMPONENTS and type_name not in ADAPTERS:
        text = str(type_name)
        near = [k for k in sorted(known) if text and text in k] or difflib.get_close_matches(text, known, n=3)
        hint = f"did you mean {', '.join(map(repr, near))}? " if near else ""
        raise CosimError(f"{type_name!r} is not a component type ({hint}known: {', '.join(sorted(known))})")
    cls = COMPONENTS[type_name] if type_name in COMPONENTS else ADAPTERS[type_name]
    return _describe(type_name, cls)


def component_types() -> dict[str, ComponentInfo]:
    """Every component type a scene may name: type -> :class:`ComponentInfo` (parameters with unit,
    default, bounds and source; inputs; outputs)."""
    return {name: component_type(name) for name in sorted([*COMPONENTS, *ADAPTERS])}


def design(spec: Any, output: str | Path | None = None, **options):
    """Optimise scene values for objectives of a run: a design file (or a bundled design's name) run
    to its budget on the sweep engine; a :class:`cosim.design.DesignResult` (the evaluations as one
    Dataset, the best evaluation, the best design as a scene file). ``options``: ``set``, ``budget``,
    ``scheduler``, ``workers``, ``resume`` (docs/design_optimisation.md)."""
    import cosim.design as design_package   # deferred: the sweep engine and the optimisers
    return design_package.design(spec, output, **options)

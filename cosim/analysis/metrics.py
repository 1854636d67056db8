"""Scalar metrics of one run: the registry sweeps (``cosim.sweep``) compute per case.

A metric is named in a sweep file as ``"name"`` or ``"name:argument"``: ``"period"`` (of the
scene's only bistable valve), ``"period:valve2"`` (of that valve), ``"final:actuator.extension"``
(the last value of a variable); the result's column is ``name`` or ``name.argument``. Each registered metric declares its unit (SI, or taken from the
variable it reads), what kind of argument it takes, and which variables it needs recorded, so a
sweep records only those (unless the full time series is asked for).

The framework's metrics are the valve's oscillation and the statistics of one variable; the robot's
locomotion (``speed``, ``final_heading``) is :mod:`cosim.robot.metrics`, named here by module path and
loaded on first use. Components, the body model and experiments add their own with :func:`register`::

    from cosim.analysis.metrics import register

    @register("speed", unit="m/s", doc="mean crawling speed", needs=lambda scene, arg: ["body.x"])
    def speed(ctx):
        x = ctx.result["body.x"]
        return (x[-1] - x[0]) / (ctx.result.time[-1] - ctx.result.time[0])

A module that registers metrics is named in the sweep file's ``imports`` so every Dask worker
imports it too. Oscillation metrics reuse :func:`cosim.analysis.oscillation.cycle_metrics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from cosim.analysis.oscillation import cycle_metrics
from cosim.core.registry import LazyRegistry

__all__ = ["Metric", "MetricContext", "METRICS", "ARGUMENTS", "register", "register_argument", "parse",
           "needed_variables", "evaluate", "variable_names", "MetricUnavailable"]


class MetricUnavailable(ValueError):
    """The run has no value for this metric (e.g. fewer than two valve openings): NaN, with the reason."""


@dataclass
class MetricContext:
    """What a metric function sees: the run's results, the case's scene, the argument and a cache
    shared by all metrics of one case (so the cycle analysis runs once)."""

    result: object                # cosim.io.records.RunResult
    scene: object                 # cosim.io.scene.Scene
    arg: str | None
    cache: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Metric:
    name: str
    compute: Callable[[MetricContext], float]
    unit: str | None              # SI unit; None: the unit of the variable named by the argument
    doc: str
    arg: str | None = None        # None | "variable" (required) | a kind of ARGUMENTS (a component; default: the only one)
    needs: Callable | None = None   # (scene, resolved arg) -> variable names to record


#: name -> Metric; an entry may be a ``"module:attribute"`` string until first read: the robot's
#: locomotion metrics live in the application (:mod:`cosim.robot.metrics`), which the framework only names
METRICS = LazyRegistry({
    "speed": "cosim.robot.metrics:SPEED",
    "final_heading": "cosim.robot.metrics:FINAL_HEADING",
})


def variable_names(component) -> set[str]:
    """The names of a component's states, algebraics and outputs."""
    return {v.name for group in ("states", "algebraics", "outputs") for v in getattr(component, group, ())}


#: argument kinds: a metric's ``arg`` names one; (test on a component, what it is called). The robot
#: application adds its own (a body, a heading) with :func:`register_argument` when its metrics load.
ARGUMENTS: dict[str, tuple[Callable, str]] = {
    "valve": (lambda c: c.type_name == "bistable_valve", "bistable valve"),
}


def register_argument(kind: str, test: Callable, what: str) -> None:
    """Make ``kind`` usable as a metric's ``arg``: a component of the scene for which ``test(c)`` holds."""
    ARGUMENTS[kind] = (test, what)


def register(name: str, *, unit: str | None, doc: str, arg: str | None = None, needs: Callable | None = None):
    """Decorator: register ``fn(ctx) -> float`` as metric ``name`` (replacing one of that name)."""
    if not name or ":" in name or not name.replace("_", "").replace(".", "").isalnum():
        raise ValueError(f"metric name {name!r}: expected letters, digits, '_' or '.'")

    def deco(fn):
        METRICS[name] = Metric(name, fn, unit, doc, arg, needs)
        return fn
    return deco


def parse(spec: str, scene) -> tuple[Metric, str | None, str]:
    """(metric, resolved argument, column name) for a sweep file's metric string; ValueError with
    what is expected otherwise. ``scene`` is the base scene (to resolve a default valve)."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"{spec!r}: expected a metric name such as \"period\" or \"final:actuator.pressure\"")
    name, _, arg = spec.strip().partition(":")
    metric = METRICS.get(name)
    if metric is None:
        raise ValueError(f"{name!r} is not a metric (known: {', '.join(sorted(METRICS))})")
    arg = arg.strip() or None
    if metric.arg is None and arg is not None:
        raise ValueError(f"{spec!r}: metric {name!r} takes no argument")
    if metric.arg == "variable" and arg is None:
        raise ValueError(f"{spec!r}: metric {name!r} needs a variable, e.g. \"{name}:actuator.pressure\"")
    if metric.arg in ARGUMENTS:
        test, what = ARGUMENTS[metric.arg]
        found = [c.name for c in scene.components if test(c)]
        if arg is None:
            if len(found) != 1:
                raise ValueError(f"{spec!r}: the scene has {len(found)} {what}s ({', '.join(found) or 'none'}); "
                                 f"name one, e.g. \"{name}:NAME\"")
            arg = found[0]
        elif arg not in found:
            raise ValueError(f"{spec!r}: {arg!r} is not a {what} of the scene ({what}s: {', '.join(found) or 'none'})")
    explicit = ":" in spec
    return metric, arg, (f"{name}.{arg}" if explicit else name)


def needed_variables(parsed, scene) -> list[str]:
    """The variables the parsed metrics read (what a metrics-only case records)."""
    out: list[str] = []
    for metric, arg, _ in parsed:
        names = metric.needs(scene, arg) if metric.needs else ([arg] if metric.arg == "variable" else [])
        out += [n for n in names if n not in out]
    return out


def evaluate(parsed, result, scene) -> tuple[dict[str, float], dict[str, str], dict[str, str]]:
    """(values, units, notes) per column; a metric the run cannot give is NaN with its reason in notes."""
    cache: dict = {}
    values, units, notes = {}, {}, {}
    for metric, arg, column in parsed:
        ctx = MetricContext(result, scene, arg, cache)
        try:
            value = float(metric.compute(ctx))
        except (MetricUnavailable, KeyError, ValueError, IndexError, ZeroDivisionError) as exc:
            value, notes[column] = math.nan, str(exc)
        values[column] = value
        units[column] = metric.unit if metric.unit is not None else _unit_of(result, arg)
    return values, units, notes


def _unit_of(result, name) -> str:
    for v in result.variables:
        if v.name == name:
            return v.unit
    return ""


# -- oscillation of a bistable valve (cosim.analysis.oscillation) -----------------------------------------------

def _cycles(ctx: MetricContext):
    key = ("cycles", ctx.arg)
    if key not in ctx.cache:
        try:
            ctx.cache[key] = cycle_metrics(ctx.result, ctx.arg)
        except ValueError as exc:
            ctx.cache[key] = MetricUnavailable(str(exc))
    found = ctx.cache[key]
    if isinstance(found, Exception):
        raise found
    return found


def _valve_needs(scene, valve):
    return [f"{valve}.sensed_pressure"]


def _cycle_metric(name, attribute, unit, doc):
    register(name, unit=unit, doc=doc, arg="valve", needs=_valve_needs)(
        lambda ctx: getattr(_cycles(ctx), attribute))


_cycle_metric("period", "period", "s", "mean time between valve openings")
_cycle_metric("period_spread", "period_spread", "s", "max - min of the individual periods")
_cycle_metric("rise_time", "rise_time", "s", "mean closed (filling) time per cycle")
_cycle_metric("fall_time", "fall_time", "s", "mean open (venting) time per cycle")
_cycle_metric("peak", "peak", "Pa", "mean maximum gauge pressure per cycle at the valve")
_cycle_metric("trough", "trough", "Pa", "mean minimum gauge pressure per cycle at the valve")
_cycle_metric("first_opening", "first_opening", "s", "time of the valve's first opening")
_cycle_metric("cycles", "cycles", "1", "number of complete cycles measured")


# -- statistics of one recorded variable ------------------------------------------------------------

def _series(ctx: MetricContext) -> np.ndarray:
    data = np.asarray(ctx.result[ctx.arg], dtype=float)
    if data.ndim != 1:
        raise MetricUnavailable(f"{ctx.arg} is an array variable; name one element")
    if data.size == 0:
        raise MetricUnavailable(f"{ctx.arg} has no recorded values")
    return data


_trapezoid = getattr(np, "trapezoid", None) or getattr(np, "trapz")   # numpy 2 renamed it


def _time_mean(ctx: MetricContext) -> float:
    x, t = _series(ctx), np.asarray(ctx.result.time, dtype=float)
    if t.size < 2 or t[-1] <= t[0]:
        return float(x[-1])
    return float(_trapezoid(x, t) / (t[-1] - t[0]))


register("final", unit=None, doc="value of a variable at the end of the run", arg="variable")(
    lambda ctx: _series(ctx)[-1])
register("minimum", unit=None, doc="minimum of a variable over the run", arg="variable")(
    lambda ctx: _series(ctx).min())
register("maximum", unit=None, doc="maximum of a variable over the run", arg="variable")(
    lambda ctx: _series(ctx).max())
register("mean", unit=None, doc="time average of a variable over the run (trapezoidal)", arg="variable")(
    _time_mean)

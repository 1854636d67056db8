"""The robot's locomotion metrics for sweeps: ``speed`` of a body's centre and ``final_heading``.

The framework's metric registry (:data:`cosim.analysis.metrics.METRICS`) names them by module path,
``"cosim.robot.metrics:SPEED"``, and loads this module the first time a sweep asks for one; loading
it also registers the argument kinds they take (a body with a centre position, a body with a heading).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.analysis.metrics import Metric, MetricContext, MetricUnavailable, register_argument, variable_names

__all__ = ["SPEED", "FINAL_HEADING"]

register_argument("body", lambda c: bool({"centre_position", "centre_x"} & variable_names(c)),
                  "body (a component with a centre position)")
register_argument("heading", lambda c: "mean_heading" in variable_names(c), "body with a heading")


def _centre(scene, body) -> list[str]:
    """The variables of the body's centre: its position along x, or its x and y in the plane."""
    comp = next(c for c in scene.components if c.name == body)
    names = variable_names(comp)
    return [f"{body}.centre_position"] if "centre_position" in names else [f"{body}.centre_x", f"{body}.centre_y"]


def _speed(ctx: MetricContext) -> float:
    """Displacement of the body's centre over whole oscillation cycles (first to last opening of the
    scene's only bistable valve; the whole run without one) / their duration; signed along x for a
    one-dimensional body, the straight-line distance for a planar one."""
    r = ctx.result
    t = np.asarray(r.time, dtype=float)
    t0, t1 = (t[0], t[-1]) if t.size else (0.0, 0.0)
    valves = [c.name for c in ctx.scene.components if c.type_name == "bistable_valve"]
    if len(valves) == 1:
        comp, names = np.asarray(r.event_component), np.asarray(r.event_name)
        opens = np.asarray(r.event_time)[(comp == valves[0]) & (names == "snap_open")]
        if len(opens) >= 2:
            t0, t1 = opens[0], opens[-1]
    if not t1 > t0:
        raise MetricUnavailable("the run is too short to measure a speed")
    ends = [np.interp([t0, t1], t, np.asarray(r[name], dtype=float)) for name in _centre(ctx.scene, ctx.arg)]
    if len(ends) == 1:
        return (ends[0][1] - ends[0][0]) / (t1 - t0)
    return math.hypot(*(e[1] - e[0] for e in ends)) / (t1 - t0)


def _final_heading(ctx: MetricContext) -> float:
    return float(np.asarray(ctx.result[f"{ctx.arg}.mean_heading"])[-1])


SPEED = Metric("speed", _speed, "m/s", "mean speed of the body's centre over whole valve cycles", "body",
               lambda scene, body: _centre(scene, body))
FINAL_HEADING = Metric("final_heading", _final_heading, "rad", "heading of the body's midpoint at the end of the run",
                       "heading", lambda scene, body: [f"{body}.mean_heading"])

"""Metrics a design objective needs beyond the sweep's: the air a pump delivered, and how close a
planar robot came to a lamp of the scene's stimuli. Registered in :data:`cosim.analysis.metrics.METRICS`
on import (the design engine names this module in every evaluation's ``imports``, so workers load it)."""

from __future__ import annotations

import numpy as np

from cosim.analysis.metrics import MetricUnavailable, register, register_argument

__all__ = ["air_used", "closest_lamp", "final_lamp_distance"]

register_argument("pump", lambda c: c.type_name == "pump", "pump")
register_argument("planar", lambda c: c.type_name == "planar_gait", "planar gait")


@register("air_used", unit="kg", doc="mass of air the pump delivered over the run", arg="pump",
          needs=lambda scene, pump: [f"{pump}.mass_supplied"])
def air_used(ctx) -> float:
    m = np.asarray(ctx.result[f"{ctx.arg}.mass_supplied"], dtype=float)
    return float(m[-1] - m[0])


def _lamps(ctx):
    worlds = [c for c in ctx.scene.components if c.type_name == "stimuli"]
    if len(worlds) != 1 or not worlds[0].params.lamp_x:
        raise MetricUnavailable("the scene has no stimuli component with a lamp")
    p = worlds[0].params
    return np.asarray(p.lamp_x, dtype=float), np.asarray(p.lamp_y, dtype=float)


def _distances(ctx) -> np.ndarray:
    """Distance of the gait's arc midpoint to each lamp at every output time (times x lamps)."""
    lx, ly = _lamps(ctx)
    x = np.asarray(ctx.result[f"{ctx.arg}.centre_x"], dtype=float)
    y = np.asarray(ctx.result[f"{ctx.arg}.centre_y"], dtype=float)
    return np.hypot(x[:, None] - lx[None, :], y[:, None] - ly[None, :])


def _centre(scene, gait):
    return [f"{gait}.centre_x", f"{gait}.centre_y"]


@register("closest_lamp", unit="m", doc="closest approach of the robot's centre to the last lamp of the scene",
          arg="planar", needs=_centre)
def closest_lamp(ctx) -> float:
    return float(_distances(ctx)[:, -1].min())


@register("final_lamp_distance", unit="m", doc="distance of the robot's centre to the last lamp at the end",
          arg="planar", needs=_centre)
def final_lamp_distance(ctx) -> float:
    return float(_distances(ctx)[-1, -1])

"""Test-only drivers for the feet and the planar gait: a body stroke prescribed in closed form,
so that the gait and feet tests depend on no actuator or body model.

``PrescribedStroke`` outputs, as functions of time only,

    L(t)     = L_min + (L_max - L_min) c(t),        c(t) = (1 - cos(2 pi t / T)) / 2
    alpha(t) = alpha_min + (alpha_max - alpha_min) c(t)

(one smooth extension and contraction per period T, starting at rest at L_min, alpha_min) with
their exact time derivatives, and the axial extension eps = L / L_rest - 1 and its rate for the
lumped feet. With alpha_max / alpha_min = L_max / L_min
the body's curvature alpha / L stays constant (an arc growing along its own circle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.core.component import Component, Equations, Input, Row, Var, param
from cosim.core.expr import cos, sin


@dataclass(frozen=True, kw_only=True)
class PrescribedStrokeParams:
    min_length: float = param(0.14, unit="m", positive=True, doc="body length at the bottom of the stroke",
                              source="test input")
    max_length: float = param(0.154, unit="m", positive=True, doc="body length at the top of the stroke",
                              source="test input")
    rest_length: float = param(0.14, unit="m", positive=True, doc="length at zero extension (eps output)",
                               source="test input")
    min_bending: float = param(0.0, unit="rad", doc="bending angle at the bottom of the stroke", source="test input")
    max_bending: float = param(0.0, unit="rad", doc="bending angle at the top of the stroke", source="test input")
    period: float = param(1.0, unit="s", positive=True, doc="duration T of one stroke", source="test input")


class PrescribedStroke(Component):
    type_name = "prescribed_stroke"
    Params = PrescribedStrokeParams
    outputs = (Var("length", "m", "body length L", 0.1), Var("length_rate", "m/s", "dL/dt", 0.01),
               Var("bending", "rad", "bending angle alpha", 0.1), Var("bending_rate", "rad/s", "d alpha/dt", 0.1),
               Var("extension", "1", "L / L_rest - 1", 0.1), Var("extension_rate", "1/s", "d eps/dt", 0.1))

    def equations(self, s):
        p = s.p
        w = 2.0 * math.pi / p.period
        c = 0.5 * (1.0 - cos(w * s.t))
        dc = 0.5 * w * sin(w * s.t)
        dl, da = p.max_length - p.min_length, p.max_bending - p.min_bending
        length = p.min_length + dl * c
        return Equations(rows=[], outputs={
            "length": length, "length_rate": dl * dc, "bending": p.min_bending + da * c,
            "bending_rate": da * dc, "extension": length / p.rest_length - 1.0,
            "extension_rate": dl * dc / p.rest_length})


def stroke_values(params: PrescribedStrokeParams, t: float) -> dict:
    """The stroke's outputs at time t (floats), for closed-form expectations."""
    w = 2.0 * math.pi / params.period
    c, dc = 0.5 * (1.0 - math.cos(w * t)), 0.5 * w * math.sin(w * t)
    dl, da = params.max_length - params.min_length, params.max_bending - params.min_bending
    return {"length": params.min_length + dl * c, "length_rate": dl * dc,
            "bending": params.min_bending + da * c, "bending_rate": da * dc}



@dataclass(frozen=True, kw_only=True)
class ForceDriveParams:
    damping: float = param(20.0, unit="N*s/m", positive=True, doc="damping c of the drive", source="test input")
    amplitude: float = param(1.0, unit="N", doc="amplitude of the driving force", source="test input")
    frequency: float = param(1.0, unit="Hz", positive=True, doc="frequency of the driving force", source="test input")
    initial_length: float = param(0.14, unit="m", positive=True, doc="body length at t = 0", source="test input")


class ForceDrive(Component):
    """A body length driven by a force, as the actuator drives it: c L' + load = F sin(2 pi f t), with
    the rate L' an algebraic variable (so that it is solved, not differentiated; see test_gait)."""

    type_name = "force_drive"
    Params = ForceDriveParams
    states = (Var("length", "m", "body length L", 0.1),)
    algebraics = (Var("length_rate", "m/s", "dL/dt", 0.01),)
    inputs = (Input("load", "N", "force resisting the extension", summed=True, default=0.0),)
    outputs = (Var("force", "N", "driving force", 1.0),)

    def initial(self):
        return {"length": self.params.initial_length, "length_rate": 0.0}

    def equations(self, s):
        p = s.p
        force = p.amplitude * sin(2.0 * math.pi * p.frequency * s.t)
        return Equations(rows=[Row(s.dx.length - s.z.length_rate, 0.01),
                               Row(p.damping * s.z.length_rate + s.u.load - force, 1.0)],
                         outputs={"force": force})

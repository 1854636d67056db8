"""The actuator's stroke prescribed in time: a kinematic drive for the body, the modules and the gait.

``type = "stroke_drive"`` replaces the pneumatic circuit (pump, valve, actuator) by its measured effect,
the body's axial extension as a smooth periodic function of time,

    eps(t) = eps_min + (eps_max - eps_min) c(t),     c(t) = (1 - cos(2 pi t / T)) / 2,

with its exact rate, and the body length L = L0 (1 + eps) and rate for the planar gait. Use it where
the study is the modules, the environment and the gait rather than the pneumatics (truth tables,
trajectories), or while a pneumatic scene cannot run. Defaults (docs/facts.md): the stroke from the 12 kPa
trough (< 10 % elongation, §2; Gaps 3: 7-9 %) to the snap pressure (Gaps 3: about 19 % at 25 kPa, 17 %
near P_c = 22 kPa), the period of the bundled oscillator (1.6 s, docs/results.md "The Fig. 7 oscillator"; Gaps
5: 2-6 s), L0 = 14 cm (Gaps 2). The sawtooth's slow rise and fast fall are not reproduced (a cosine),
which changes the timing within a cycle, not the stroke per cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.core.component import Component, Equations, Var, param
from cosim.core.expr import cos, sin


@dataclass(frozen=True, kw_only=True)
class StrokeDriveParams:
    min_extension: float = param(0.07, unit="1", minimum=-0.2, maximum=0.8, doc="extension at the stroke's bottom",
                                 source="docs/facts.md §2 (< 10 % at 12 kPa), Gaps 3 (7-9 %)")
    max_extension: float = param(0.17, unit="1", minimum=-0.2, maximum=0.8, doc="extension at the stroke's top",
                                 source="docs/facts.md Gaps 3 (about 14-19 % at 22-25 kPa)")
    period: float = param(1.6, unit="s", positive=True, doc="duration T of one stroke",
                          source="the bundled oscillator's 1.60 s (docs/results.md); docs/facts.md Gaps 5 (2-6 s)")
    rest_length: float = param(0.14, unit="m", positive=True, doc="body length L0 at zero extension",
                               source="docs/facts.md Gaps 2 (14-15 cm)")


class StrokeDrive(Component):
    """The body's extension prescribed in time (module docstring)."""

    type_name = "stroke_drive"
    Params = StrokeDriveParams
    outputs = (Var("extension", "1", "axial extension eps of the body", 0.1),
               Var("extension_rate", "1/s", "d eps/dt", 0.1),
               Var("length", "m", "body length L0 (1 + eps)", 0.1),
               Var("length_rate", "m/s", "dL/dt", 0.01))

    def check(self):
        p = self.params
        if not p.max_extension >= p.min_extension:
            return [("max_extension", f"{p.max_extension:g} must not be below min_extension = {p.min_extension:g}")]
        return []

    def equations(self, s):
        p = s.p
        w = 2.0 * math.pi / p.period
        c = 0.5 * (1.0 - cos(w * s.t))
        dc = 0.5 * w * sin(w * s.t)
        de = p.max_extension - p.min_extension
        eps, rate = p.min_extension + de * c, de * dc
        return Equations(rows=[], outputs={"extension": eps, "extension_rate": rate,
                                           "length": p.rest_length * (1.0 + eps),
                                           "length_rate": p.rest_length * rate})

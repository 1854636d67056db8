"""Two lumped feet joined by the actuator (docs/performance.md §1).

The front and rear feet are point masses M on the ground, joined by the actuator, modelled as
a spring-damper whose rest length is the actuator's length L0 (1 + eps) (eps: the actuator's
axial extension, an input)::

    xf' = vf,   M vf' =  Fa - Fmu(vf)
    xr' = vr,   M vr' = -Fa - Fmu(vr)
    Fa  = ka (L0 (1 + eps) - (xf - xr)) - ca (vf - vr)

with anisotropic, regularised Coulomb friction (forward mu_f < backward mu_b: the feet slide
forward easily and anchor against backward motion, [SM] Fig. S2)::

    Fmu(v) = N (mubar + dmu tanh(v/vs)) tanh(v/vs),   mubar = (mu_f + mu_b)/2,
             dmu = (mu_f - mu_b)/2,   N = M g

(Fmu -> +mu_f N for v >> vs, -> -mu_b N for v << -vs). Fa > 0 compresses the actuator: it is
the force the ground exerts through the feet that resists extension (output ``axial_force``).
The friction power Fmu(vf) vf + Fmu(vr) vr >= 0 is output as ``dissipation``. The law is
components/friction.py's ``"product"`` axis law (its ``creep_velocity`` inverts it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.core.component import Component, Equations, Input, Row, Var, param
from cosim.components.friction import AXIS_LAWS

STANDARD_GRAVITY = 9.80665   # m/s^2 (CGPM 1901, the conventional value)


@dataclass(frozen=True, kw_only=True)
class LumpedFeetParams:
    rest_length: float = param(0.05, unit="m", positive=True,
                               doc="actuator rest length L0 between the feet",
                               source="docs/performance.md §1 L0")
    stiffness: float = param(100.0, unit="N/m", positive=True, doc="axial stiffness ka of the actuator link",
                             source="docs/performance.md §1 ka")
    damping: float = param(3.0, unit="N*s/m", nonnegative=True, doc="axial damping ca of the actuator link",
                           source="docs/performance.md §1 ca")
    foot_mass: float = param(0.1, unit="kg", positive=True, doc="mass M of each foot (normal load N = M g)",
                             source="docs/performance.md §1 M (half the ~0.2 kg robot, docs/facts.md Gaps 2)")
    forward_friction: float = param(0.1, unit="1", nonnegative=True,
                                    doc="Coulomb coefficient mu_f against forward sliding",
                                    source="docs/performance.md §1 mu_f (docs/facts.md Gaps 6 suggests 0.3)")
    backward_friction: float = param(0.8, unit="1", nonnegative=True,
                                     doc="Coulomb coefficient mu_b against backward sliding",
                                     source="docs/performance.md §1 mu_b (docs/facts.md Gaps 6 suggests 1.0)")
    slip_velocity: float = param(1e-4, unit="m/s", positive=True,
                                 doc="regularisation width vs of the tanh friction law",
                                 source="docs/performance.md §1 vs")
    gravity: float = param(STANDARD_GRAVITY, unit="m/s^2", positive=True, doc="gravitational acceleration g",
                           source="standard gravity (CGPM)")


class LumpedFeet(Component):
    """Front and rear foot masses on the ground, joined by the actuator's spring-damper."""

    type_name = "lumped_feet"
    Params = LumpedFeetParams
    friction_law = "product"   # AXIS_LAWS entry: docs/performance.md §1's Fmu, the force resisting the sliding
    states = (Var("front_position", "m", "front foot position xf", 0.05),
              Var("front_velocity", "m/s", "front foot velocity vf", 0.01),
              Var("rear_position", "m", "rear foot position xr", 0.05),
              Var("rear_velocity", "m/s", "rear foot velocity vr", 0.01))
    inputs = (Input("extension", "1", "axial extension eps of the actuator joining the feet", default=0.0),)
    outputs = (Var("axial_force", "N", "compressive force Fa of the actuator link (+ resists extension)", 1.0),
               Var("front_friction", "N", "friction force on the front foot (-Fmu(vf))", 0.1),
               Var("rear_friction", "N", "friction force on the rear foot (-Fmu(vr))", 0.1),
               Var("centre_position", "m", "midpoint of the feet", 0.05),
               Var("gap", "m", "distance xf - xr between the feet", 0.05),
               Var("dissipation", "W", "friction power Fmu(vf) vf + Fmu(vr) vr (>= 0)", 1e-3))

    def check(self):
        p = self.params
        if p.forward_friction == 0.0 and p.backward_friction == 0.0:
            return [("backward_friction", "both friction coefficients are 0: the feet have nothing to push "
                     "against (expected mu_f or mu_b > 0)")]
        return []

    def summary(self, result):
        """How far the feet crawled, for the command line."""
        try:
            t = np.asarray(result.time)
            front = np.asarray(result[f"{self.name}.front_position"])
            rear = np.asarray(result[f"{self.name}.rear_position"])
        except KeyError:
            return []
        if len(t) < 2:
            return []
        return [f"front foot moved {1e3 * (front[-1] - front[0]):.3f} mm, rear foot {1e3 * (rear[-1] - rear[0]):.3f} mm "
                f"in {t[-1] - t[0]:.4g} s"]

    def initial(self):
        # at rest, the link at its rest length (eps = 0 at t = 0; docs/performance.md §1)
        return {"front_position": self.params.rest_length, "front_velocity": 0.0,
                "rear_position": 0.0, "rear_velocity": 0.0}

    def equations(self, s):
        p, x, dx = s.p, s.x, s.dx
        normal = p.foot_mass * p.gravity
        link = (p.stiffness * (p.rest_length * (1.0 + s.u.extension) - (x.front_position - x.rear_position))
                - p.damping * (x.front_velocity - x.rear_velocity))
        law = AXIS_LAWS[self.friction_law]
        fmu_front = law.force(x.front_velocity, normal, p.forward_friction, p.backward_friction, p.slip_velocity)
        fmu_rear = law.force(x.rear_velocity, normal, p.forward_friction, p.backward_friction, p.slip_velocity)
        force_nominal = normal * p.backward_friction + normal * p.forward_friction
        rows = [Row(dx.front_position - x.front_velocity, 0.01),
                Row(p.foot_mass * dx.front_velocity - (link - fmu_front), force_nominal),
                Row(dx.rear_position - x.rear_velocity, 0.01),
                Row(p.foot_mass * dx.rear_velocity - (-link - fmu_rear), force_nominal)]
        outputs = {"axial_force": link, "front_friction": -fmu_front, "rear_friction": -fmu_rear,
                   "centre_position": 0.5 * (x.front_position + x.rear_position),
                   "gap": x.front_position - x.rear_position,
                   "dissipation": fmu_front * x.front_velocity + fmu_rear * x.rear_velocity}
        return Equations(rows=rows, outputs=outputs)

"""A laminar leak (a porous wall, a poor seal): mass flow proportional to the pressure drop."""

from __future__ import annotations

from dataclasses import dataclass

from cosim.component import Component, Equations, Input, Var, param


@dataclass(frozen=True, kw_only=True)
class LeakParams:
    conductance: float = param(1e-12, unit="kg/(s*Pa)", nonnegative=True,
                               doc="laminar mass-flow conductance G (m_dot = G dp)",
                               source="PLACEHOLDER: fit to the pressure decay of a sealed, pressurised actuator")


class Leak(Component):
    """m_dot = G (p_a - p_b): the linear (Hagen-Poiseuille-like) limit of a small restriction."""

    type_name = "leak"
    Params = LeakParams
    inputs = (Input("p_a", "Pa", "absolute pressure on side a"),
              Input("p_b", "Pa", "absolute pressure on side b"))
    outputs = (Var("mass_flow", "kg/s", "leak mass flow from a to b", 1e-6),)

    def equations(self, s):
        return Equations(rows=[], outputs={"mass_flow": s.p.conductance * (s.u.p_a - s.u.p_b)})

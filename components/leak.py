"""A laminar leak (a porous wall, a poor seal): mass flow proportional to the pressure drop."""

from __future__ import annotations

from dataclasses import dataclass

from cosim.core.component import param
from cosim.components.orifice import Restriction


@dataclass(frozen=True, kw_only=True)
class LeakParams:
    conductance: float = param(1e-12, unit="kg/(s*Pa)", nonnegative=True,
                               doc="laminar mass-flow conductance G (m_dot = G dp)",
                               source="PLACEHOLDER: fit to the pressure decay of a sealed, pressurised actuator")


class Leak(Restriction):
    """m_dot = G (p_a - p_b): the linear (Hagen-Poiseuille-like) limit of a small restriction.

    G is a fitted mass conductance at the conditions of the fit; its temperature dependence
    (rho/mu) is not modelled, so the temperature inputs only set the enthalpy flow."""

    type_name = "leak"
    Params = LeakParams

    def flow(self, s):
        return s.p.conductance * (s.u.p_a - s.u.p_b)

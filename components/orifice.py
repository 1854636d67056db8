"""A pneumatic restriction (tubing, fitting, needle valve) with the ISO 6358 flow law."""

from __future__ import annotations

from dataclasses import dataclass

from cosim.component import Component, Equations, Input, Var, param
from components.gas import T_REFERENCE, orifice_mass_flow


@dataclass(frozen=True, kw_only=True)
class OrificeParams:
    conductance: float = param(
        4.5e-11, unit="m^3/(s*Pa)", positive=True,
        doc="ISO 6358 sonic conductance C",
        source="PERFORMANCE.md §1 inlet restriction C_in (Est.: throttled supply, FACTS.md Gaps 5)")
    critical_ratio: float = param(
        0.4, unit="1", minimum=0.0, maximum=0.99,
        doc="ISO 6358 critical pressure ratio b (choked below it)",
        source="PERFORMANCE.md §1; typical b = 0.3-0.5 for tubes and fittings (Lit.)")
    laminar_ratio: float = param(
        0.999, unit="1", minimum=0.5, maximum=0.99999,
        doc="pressure ratio above which the flow is linear in the pressure drop",
        source="DESIGN.md §3 (regularisation, about 0.999)")
    temperature: float = param(T_REFERENCE, unit="K", positive=True,
                               doc="upstream gas temperature", source="isothermal model, 20 degC")


class Restriction(Component):
    """The interface of every restriction: two pressures in, the mass flow from a to b out."""

    inputs = (Input("p_a", "Pa", "absolute pressure on side a"),
              Input("p_b", "Pa", "absolute pressure on side b"))
    outputs = (Var("mass_flow", "kg/s", "mass flow from a to b", 1e-5),)

    def flow(self, s):  # pragma: no cover - interface
        raise NotImplementedError

    def equations(self, s):
        return Equations(rows=[], outputs={"mass_flow": self.flow(s)})


class Orifice(Restriction):
    """Mass flow from side a to side b through an ISO 6358 restriction (either direction)."""

    type_name = "orifice"
    Params = OrificeParams

    def check(self):
        p = self.params
        if not p.critical_ratio < p.laminar_ratio:
            return [("laminar_ratio", f"{p.laminar_ratio} must be above critical_ratio = {p.critical_ratio}")]
        return []

    def flow(self, s):
        p = s.p
        return orifice_mass_flow(s.u.p_a, s.u.p_b, p.conductance, p.critical_ratio, p.laminar_ratio,
                                 p.temperature)

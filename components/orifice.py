"""A pneumatic restriction (tubing, fitting, needle valve) with the ISO 6358 flow law.

Every restriction reads the absolute pressures and gas temperatures of its two sides and
outputs the mass flow from a to b and the enthalpy flow it carries (c_p T_up m_dot, the
upstream side chosen by the flow direction: gas.py ``enthalpy_flow``). Unconnected temperature
inputs are the environment's temperature (``Input.env_default``).
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.core.component import Component, Equations, Input, Var, param
from cosim.components.gas import T_REFERENCE, enthalpy_flow, orifice_mass_flow


def temperature_input(name: str, side: str) -> Input:
    """A gas-temperature input; unconnected, it is the scene's environment temperature."""
    return Input(name, "K", f"gas temperature on {side} (unconnected: the environment's temperature)",
                 default=T_REFERENCE, env_default="temperature")


@dataclass(frozen=True, kw_only=True)
class OrificeParams:
    conductance: float = param(
        4.5e-11, unit="m^3/(s*Pa)", positive=True,
        doc="ISO 6358 sonic conductance C",
        source="docs/performance.md §1 inlet restriction C_in (Est.: throttled supply, docs/facts.md Gaps 5)")
    critical_ratio: float = param(
        0.4, unit="1", minimum=0.0, maximum=0.99,
        doc="ISO 6358 critical pressure ratio b (choked below it)",
        source="docs/performance.md §1; typical b = 0.3-0.5 for tubes and fittings (Lit.)")
    laminar_ratio: float = param(
        0.999, unit="1", minimum=0.5, maximum=0.99999,
        doc="pressure ratio above which the flow is linear in the pressure drop",
        source="docs/design.md §3 (regularisation, about 0.999)")


class Restriction(Component):
    """The interface of every restriction: two pressures and temperatures in, the mass flow
    and enthalpy flow from a to b out."""

    inputs = (Input("p_a", "Pa", "absolute pressure on side a"),
              Input("p_b", "Pa", "absolute pressure on side b"),
              temperature_input("temperature_a", "side a"),
              temperature_input("temperature_b", "side b"))
    outputs = (Var("mass_flow", "kg/s", "mass flow from a to b", 1e-5),
               Var("enthalpy_flow", "W", "enthalpy flow from a to b (c_p T_upstream m_dot)", 3.0))

    def flow(self, s):  # pragma: no cover - interface
        raise NotImplementedError

    def equations(self, s):
        u = s.u
        flow = self.flow(s)
        return Equations(rows=[], outputs={
            "mass_flow": flow,
            "enthalpy_flow": enthalpy_flow(flow, u.p_a, u.p_b, u.temperature_a, u.temperature_b)})


class Orifice(Restriction):
    """Mass flow from side a to side b through an ISO 6358 restriction (either direction):
    m_dot = C rho_0 p_up sqrt(T_0/T_up) phi(p_down/p_up), the upstream side (pressure and
    temperature) chosen by the flow direction, reversal by symmetry (ISO 6358-1, gas.py)."""

    type_name = "orifice"
    Params = OrificeParams

    def check(self):
        p = self.params
        if not p.critical_ratio < p.laminar_ratio:
            return [("laminar_ratio", f"{p.laminar_ratio} must be above critical_ratio = {p.critical_ratio}")]
        return []

    def flow(self, s):
        p, u = s.p, s.u
        return orifice_mass_flow(u.p_a, u.p_b, p.conductance, p.critical_ratio, p.laminar_ratio,
                                 u.temperature_a, u.temperature_b)

"""Air chambers: a mass balance closed by a polytropic pressure-density law.

State: the air mass m; algebraic: the absolute pressure p, with

    m' = m_dot_in - m_dot_out,      0 = V rho(p) - m,      rho(p) polytropic (gas.py)

which is V dp/dt + n p dV/dt = n R T m_dot_net (DESIGN.md §3) and keeps the mass balance
exact. The volume V may depend on the chamber's own variables (actuator.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.component import Component, Equations, Input, Row, Var, param
from components.gas import (GAS_CONSTANT_AIR, P_ATMOSPHERE, T_REFERENCE, polytropic_density,
                            polytropic_temperature)

PRESSURE_NOMINAL = 1e5   # Pa


@dataclass(frozen=True, kw_only=True)
class GasParams:
    """The parameters every chamber shares (inherited by each chamber's Params)."""

    initial_pressure: float = param(P_ATMOSPHERE, unit="Pa", positive=True,
                                    doc="absolute pressure at t = 0", source="starts vented")
    polytropic_index: float = param(1.0, unit="1", minimum=1.0, maximum=1.4,
                                    doc="n of p/rho^n = const: 1 isothermal (default), 1.4 adiabatic",
                                    source="DESIGN.md §3")
    temperature: float = param(T_REFERENCE, unit="K", positive=True,
                               doc="gas temperature at the reference pressure", source="20 degC lab")
    ambient_pressure: float = param(P_ATMOSPHERE, unit="Pa", positive=True,
                                    doc="ambient pressure, the zero of the gauge pressure",
                                    source="standard atmosphere")


MASS_FLOW_INPUTS = (
    Input("mass_flow_in", "kg/s", "mass flows into the chamber", summed=True, default=0.0),
    Input("mass_flow_out", "kg/s", "mass flows out of the chamber", summed=True, default=0.0),
)


class ChamberBase(Component):
    """Shared mass balance and gas law; subclasses define ``volume_expr`` and extra rows."""

    states = (Var("mass", "kg", "air mass in the chamber", 1e-5),)
    algebraics = (Var("pressure", "Pa", "absolute pressure in the chamber", PRESSURE_NOMINAL),)
    inputs = MASS_FLOW_INPUTS
    common_outputs = (
        Var("gauge_pressure", "Pa", "pressure above ambient", 1e4),
        Var("volume", "m^3", "chamber volume", 1e-5),
        Var("temperature", "K", "gas temperature (polytropic)", 300.0),
    )

    def reference_volume(self) -> float:
        raise NotImplementedError

    def mass_nominal(self) -> float:
        p = self.params
        return p.initial_pressure / (GAS_CONSTANT_AIR * p.temperature) * self.reference_volume()

    def nominal(self, var):
        if var == "mass":
            return self.mass_nominal()
        return super().nominal(var)

    def density(self, pressure, s=None):
        """Gas density at ``pressure``; with the symbols ``s`` the reference state is a runtime
        parameter, without them a float (initial values). The index n is structural."""
        p = self.params
        ref_p, ref_t = (s.p.ambient_pressure, s.p.temperature) if s is not None else \
            (p.ambient_pressure, p.temperature)
        return polytropic_density(pressure, p.polytropic_index, ref_p, ref_t)

    def gas_rows(self, s, volume):
        """The mass balance and the gas law rows, and the shared outputs."""
        p = self.params
        m_nom = self.mass_nominal()
        rows = [Row(s.dx.mass - (s.u.mass_flow_in - s.u.mass_flow_out), m_nom / 1.0),
                Row(volume * self.density(s.z.pressure, s) - s.x.mass, m_nom)]
        outputs = {
            "gauge_pressure": s.z.pressure - s.p.ambient_pressure,
            "volume": volume,
            "temperature": polytropic_temperature(s.z.pressure, p.polytropic_index,
                                                  s.p.ambient_pressure, s.p.temperature),
        }
        return rows, outputs


@dataclass(frozen=True, kw_only=True)
class ChamberParams(GasParams):
    volume: float = param(10e-6, unit="m^3", positive=True, doc="chamber volume",
                          source="actuator internal volume 9-14 mL (FACTS.md Gaps 3); PERFORMANCE.md §1 V0")


class Chamber(ChamberBase):
    """A rigid chamber (fixed volume)."""

    type_name = "chamber"
    Params = ChamberParams
    outputs = ChamberBase.common_outputs

    def reference_volume(self):
        return self.params.volume

    def initial(self):
        p = self.params
        return {"mass": p.volume * self.density(p.initial_pressure), "pressure": p.initial_pressure}

    def equations(self, s):
        rows, outputs = self.gas_rows(s, s.p.volume)
        return Equations(rows=rows, outputs=outputs)

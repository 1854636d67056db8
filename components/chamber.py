"""Air chambers: a mass balance closed by a thermal model of the gas (``thermal`` parameter).

``thermal = "polytropic"`` (default). State: the air mass m; algebraic: the absolute pressure p::

    m' = m_dot_in - m_dot_out,      0 = V rho(p) - m,
    rho(p) = rho_0 (p / p_0)^(1/n),  rho_0 = p_0 / (R T_0)

which is V dp/dt + n p dV/dt = n R T m_dot_net (docs/design.md §3) and keeps the mass balance
exact. The polytrope is anchored at the chamber's own initial state (p_0, T_0), so the gas
temperature T = T_0 (p/p_0)^((n-1)/n) starts at T_0; n = 1 is isothermal at T_0, n = 1.4
(= gamma) adiabatic and reversible. n is a runtime parameter (gas.py: polytropic_density).

``thermal = "energy"``: the first law for an open system (a control volume of ideal,
calorically perfect air; Moran & Shapiro, *Fundamentals of Engineering Thermodynamics*,
energy rate balance for a control volume). States: m and p; the temperature follows from the
ideal gas, T = p V / (m R)::

    m' = m_dot_in - m_dot_out
    U' = H_in - H_out + Q - p V',     U = m c_v T = c_v p V / R,     Q = hA (T_wall - T)

written as (c_v/R) V p' + (c_p/R) p V' = H_in - H_out + Q. The enthalpy flows H [W] are
inputs: each restriction (orifice, leak, valve) and pump outputs ``enthalpy_flow``
= c_p T_up m_dot (gas.py: enthalpy_flow), air leaving at the temperature of its upstream
node. For a consistent energy balance wire, for every flow into or out of an energy chamber,
the restriction's ``enthalpy_flow`` next to its ``mass_flow`` and the chamber's ``temperature``
into the restriction's temperature input on the chamber's side. hA = 0 is adiabatic; a large
hA tends to the isothermal chamber at T_wall. With constant (choked) inflow from a reservoir
at T_s into a rigid adiabatic chamber, dp/dt = gamma R T_s m_dot / V (closed form, tested).

The volume V may depend on the chamber's own variables (actuator.py), then with its rate V'.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.core.component import Component, Equations, Input, Row, Var, param
from cosim.components.ambient import UsesEnvironment
from cosim.components.gas import CP_AIR, CV_AIR, GAS_CONSTANT_AIR, polytropic_density, polytropic_temperature

PRESSURE_NOMINAL = 1e5   # Pa
THERMAL_MODELS = ("polytropic", "energy")


@dataclass(frozen=True, kw_only=True)
class GasParams:
    """The parameters every chamber shares (inherited by each chamber's Params)."""

    initial_pressure: float | None = param(None, unit="Pa", positive=True,
                                           doc="absolute pressure at t = 0 (default: the environment's pressure)",
                                           source="starts vented")
    polytropic_index: float = param(1.0, unit="1", minimum=1.0, maximum=1.4,
                                    doc="n of p/rho^n = const (thermal = 'polytropic'): 1 isothermal (default), "
                                        "1.4 adiabatic",
                                    source="docs/design.md §3")
    temperature: float | None = param(None, unit="K", positive=True,
                                      doc="gas temperature at t = 0, the anchor of the polytrope "
                                          "(default: the environment's temperature)",
                                      source="20 degC lab (docs/facts.md; ISO 8778 reference)")
    ambient_pressure: float | None = param(None, unit="Pa", positive=True,
                                           doc="ambient pressure, the zero of the gauge pressure "
                                               "(default: the environment's pressure)",
                                           source="standard atmosphere")
    thermal: str = param("polytropic", unit="", choices=THERMAL_MODELS,
                         doc="gas model: 'polytropic' (p/rho^n = const, no energy state) or 'energy' "
                             "(first law with enthalpy flows and wall heat transfer)",
                         source="docs/design.md §3; first law for a control volume (Moran & Shapiro)")
    heat_transfer: float = param(0.0, unit="W/K", nonnegative=True,
                                 doc="wall heat-transfer conductance hA (thermal = 'energy'); 0 = adiabatic",
                                 source="adiabatic unless measured (Est. for the 10 mL actuator: h about "
                                        "5-10 W/(m^2 K) on about 4.4e-3 m^2 of wall, hA about 0.02-0.05 W/K)")
    wall_temperature: float | None = param(None, unit="K", positive=True,
                                           doc="wall temperature of the heat transfer (thermal = 'energy'; "
                                               "default: the environment's temperature)",
                                           source="walls at room temperature")


MASS_FLOW_INPUTS = (
    Input("mass_flow_in", "kg/s", "mass flows into the chamber", summed=True, default=0.0),
    Input("mass_flow_out", "kg/s", "mass flows out of the chamber", summed=True, default=0.0),
)
ENTHALPY_FLOW_INPUTS = (
    Input("enthalpy_flow_in", "W", "enthalpy flows carried into the chamber (the mass_flow_in connections' "
          "enthalpy_flow)", summed=True, default=0.0),
    Input("enthalpy_flow_out", "W", "enthalpy flows carried out of the chamber (the mass_flow_out "
          "connections' enthalpy_flow)", summed=True, default=0.0),
)
MASS = Var("mass", "kg", "air mass in the chamber", 1e-5)
PRESSURE = Var("pressure", "Pa", "absolute pressure in the chamber", PRESSURE_NOMINAL)


class ChamberBase(UsesEnvironment, Component):
    """Shared mass balance and thermal model; subclasses define the volume and extra rows."""

    environment_defaults = {"initial_pressure": "pressure", "temperature": "temperature",
                            "ambient_pressure": "pressure", "wall_temperature": "temperature"}
    ambient_params = ("ambient_pressure",)
    extra_states: tuple[Var, ...] = ()
    extra_algebraics: tuple[Var, ...] = ()
    extra_inputs: tuple[Input, ...] = ()
    extra_outputs: tuple[Var, ...] = ()
    common_outputs = (
        Var("gauge_pressure", "Pa", "pressure above ambient", 1e4),
        Var("volume", "m^3", "chamber volume", 1e-5),
        Var("temperature", "K", "gas temperature", 300.0),
    )
    energy_outputs = (Var("heat_flow", "W", "heat flow from the wall into the gas", 1.0),)

    @property
    def energy(self) -> bool:
        """The structural choice of the thermal model (True: first law, pressure is a state)."""
        return self.params.thermal == "energy"

    @property
    def states(self):
        return ((MASS, PRESSURE) if self.energy else (MASS,)) + tuple(self.extra_states)

    @property
    def algebraics(self):
        return self.extra_algebraics if self.energy else (PRESSURE, *self.extra_algebraics)

    @property
    def inputs(self):
        return MASS_FLOW_INPUTS + (ENTHALPY_FLOW_INPUTS if self.energy else ()) + tuple(self.extra_inputs)

    @property
    def outputs(self):
        return self.common_outputs + (self.energy_outputs if self.energy else ()) + self.extra_outputs

    def reference_volume(self, s=None):
        """Volume at rest [m^3]: a runtime expression with the symbols ``s``, else a float."""
        raise NotImplementedError

    def mass_nominal(self) -> float:
        p = self.params
        return p.initial_pressure / (GAS_CONSTANT_AIR * p.temperature) * self.reference_volume()

    def mass_scale(self, s):
        """The mass nominal as an expression of runtime parameters (the rows' nominal)."""
        return s.p.initial_pressure / (GAS_CONSTANT_AIR * s.p.temperature) * self.reference_volume(s)

    def nominal(self, var):
        if var == "mass":
            return self.mass_nominal()
        return super().nominal(var)

    def density(self, pressure, s=None):
        """Polytropic gas density at ``pressure``, anchored at the initial state (p_0, T_0): runtime
        parameters with the symbols ``s``, floats without them (initial values)."""
        p = self.params if s is None else s.p
        return polytropic_density(pressure, p.polytropic_index, p.initial_pressure, p.temperature)

    def initial_gas(self, volume: float) -> dict[str, float]:
        """Mass and pressure at t = 0 in ``volume``: m_0 = V rho(p_0) = V p_0 / (R T_0) (any model)."""
        p0 = self.params.initial_pressure
        return {"mass": volume * self.density(p0), "pressure": p0}

    def pressure(self, s):
        """The pressure symbol (a state of the energy model, an algebraic of the polytropic one)."""
        return s.x.pressure if self.energy else s.z.pressure

    def gas_rows(self, s, volume, volume_rate=0.0):
        """The mass balance and the thermal model's row, and the shared outputs."""
        m_nom = self.mass_scale(s)
        pressure = self.pressure(s)
        p0, t0 = s.p.initial_pressure, s.p.temperature
        rows = [Row(s.dx.mass - (s.u.mass_flow_in - s.u.mass_flow_out), m_nom)]
        outputs = {"gauge_pressure": pressure - s.p.ambient_pressure, "volume": volume}
        if self.energy:
            temperature = pressure * volume / (s.x.mass * GAS_CONSTANT_AIR)
            heat = s.p.heat_transfer * (s.p.wall_temperature - temperature)
            rows.append(Row(CV_AIR / GAS_CONSTANT_AIR * volume * s.dx.pressure
                            + CP_AIR / GAS_CONSTANT_AIR * pressure * volume_rate
                            - (s.u.enthalpy_flow_in - s.u.enthalpy_flow_out) - heat,
                            CP_AIR * t0 * m_nom))
            outputs.update(temperature=temperature, heat_flow=heat)
        else:
            rows.append(Row(volume * self.density(pressure, s) - s.x.mass, m_nom))
            outputs["temperature"] = polytropic_temperature(pressure, s.p.polytropic_index, p0, t0)
        return rows, outputs


@dataclass(frozen=True, kw_only=True)
class ChamberParams(GasParams):
    volume: float = param(10e-6, unit="m^3", positive=True, doc="chamber volume",
                          source="actuator internal volume 9-14 mL (docs/facts.md Gaps 3); docs/performance.md §1 V0")


class Chamber(ChamberBase):
    """A rigid chamber (fixed volume)."""

    type_name = "chamber"
    Params = ChamberParams

    def reference_volume(self, s=None):
        return self.params.volume if s is None else s.p.volume

    def initial(self):
        return self.initial_gas(self.params.volume)

    def equations(self, s):
        rows, outputs = self.gas_rows(s, s.p.volume)
        return Equations(rows=rows, outputs=outputs)

"""Boundary conditions of the pneumatic circuit: atmosphere, regulated source, prescribed
pressure and a volumetric pump. Each keeps the mass it has delivered or received as a state,
so that air mass can be balanced over the whole circuit.

The nodes (atmosphere, sources) output their absolute ``pressure`` and the ``temperature`` of
their air, for the restrictions' ISO 6358 law (upstream temperature) and enthalpy flows; the
pump outputs the ``enthalpy_flow`` it delivers. Pressures and temperatures left unset are the
scene's environment (components/ambient.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.core.component import Component, Equations, Input, Row, TimeEvent, Var, param
from cosim.core.expr import where
from cosim.components.ambient import UsesEnvironment
from cosim.components.gas import CP_AIR, P_ATMOSPHERE, RHO_REFERENCE

_MASS_NOMINAL = 1e-4       # kg, a few hundred mL of air: scale of the delivered-mass counters
_FLOW_NOMINAL = 1e-5       # kg/s, about 8 mL/s of air
_TEMPERATURE = Var("temperature", "K", "air temperature of the node", 300.0)


def _counter(name: str, description: str) -> Var:
    return Var(name, "kg", description, _MASS_NOMINAL)


def _ambient_pressure(doc="ambient absolute pressure (default: the environment's pressure)"):
    return param(None, unit="Pa", positive=True, doc=doc, source="standard atmosphere")


def _air_temperature(doc):
    return param(None, unit="K", positive=True, doc=doc + " (default: the environment's temperature)",
                 source="20 degC lab (docs/facts.md; ISO 8778 reference)")


@dataclass(frozen=True, kw_only=True)
class AtmosphereParams:
    pressure: float | None = _ambient_pressure()
    temperature: float | None = _air_temperature("ambient air temperature")


class Atmosphere(UsesEnvironment, Component):
    """Ambient air: a fixed pressure node that counts the air vented into it."""

    type_name = "atmosphere"
    Params = AtmosphereParams
    environment_defaults = {"pressure": "pressure", "temperature": "temperature"}
    ambient_params = ("pressure", "temperature")
    states = (_counter("mass_received", "air mass vented into the atmosphere"),)
    inputs = (Input("mass_flow_in", "kg/s", "mass flows vented into the atmosphere", summed=True, default=0.0),)
    outputs = (Var("pressure", "Pa", "ambient absolute pressure", 1e5), _TEMPERATURE)

    def initial(self):
        return {"mass_received": 0.0}

    def equations(self, s):
        return Equations(rows=[Row(s.dx.mass_received - s.u.mass_flow_in, _FLOW_NOMINAL)],
                         outputs={"pressure": s.p.pressure,
                                  "temperature": s.p.temperature})


@dataclass(frozen=True, kw_only=True)
class PressureSourceParams:
    gauge_pressure: float = param(40e3, unit="Pa", doc="regulated supply pressure above ambient",
                                  source="docs/performance.md §1 (Ps = Patm + 40 kPa)")
    ambient_pressure: float | None = _ambient_pressure()
    temperature: float | None = _air_temperature("temperature of the supplied air")


class _Supply(UsesEnvironment, Component):
    """A pressure node feeding the circuit: its absolute pressure is ambient + ``gauge(s)``,
    and it counts the air drawn from it (its ``mass_flow_out`` connections)."""

    environment_defaults = {"ambient_pressure": "pressure", "temperature": "temperature"}
    ambient_params = ("ambient_pressure",)
    states = (_counter("mass_supplied", "air mass drawn from the source"),)
    inputs = (Input("mass_flow_out", "kg/s", "mass flows drawn from the source", summed=True, default=0.0),)
    outputs = (Var("pressure", "Pa", "supply absolute pressure", 1e5), _TEMPERATURE)

    def gauge(self, s):  # pragma: no cover - interface
        raise NotImplementedError

    def initial(self):
        return {"mass_supplied": 0.0}

    def equations(self, s):
        return Equations(rows=[Row(s.dx.mass_supplied - s.u.mass_flow_out, _FLOW_NOMINAL)],
                         outputs={"pressure": s.p.ambient_pressure + self.gauge(s),
                                  "temperature": s.p.temperature})


class PressureSource(_Supply):
    """A regulated pressure supply (ideal regulator): fixed pressure, counts the air drawn."""

    type_name = "pressure_source"
    Params = PressureSourceParams

    def check(self):
        p = self.params
        if p.ambient_pressure + p.gauge_pressure <= 0:
            return [("gauge_pressure", f"{p.gauge_pressure} Pa gives a non-positive absolute pressure")]
        return []

    def max_gauge_pressure(self) -> float:
        return self.params.gauge_pressure

    def gauge(self, s):
        return s.p.gauge_pressure


def piecewise_linear(x, xs, ys):
    """Linear interpolation through (xs, ys) (symbols or numbers), held constant outside."""
    out = ys[-1]
    for k in range(len(xs) - 1, 0, -1):
        segment = ys[k - 1] + (ys[k] - ys[k - 1]) * (x - xs[k - 1]) / (xs[k] - xs[k - 1])
        out = where(x < xs[k], segment, out)
    return where(x < xs[0], ys[0], out)


@dataclass(frozen=True, kw_only=True)
class PrescribedPressureParams:
    times: tuple = param((0.0, 10.0), unit="s", doc="times of the pressure table (increasing)",
                         source="user schedule (the laboratory's controlled source, docs/facts.md §3)")
    gauge_pressures: tuple = param((0.0, 25e3), unit="Pa", doc="gauge pressure at each time (linear between, held after)",
                                   source="bending tests up to 25 kPa [SM] Figs. S8, S12")
    ambient_pressure: float | None = _ambient_pressure()
    temperature: float | None = _air_temperature("temperature of the supplied air")


class PrescribedPressure(_Supply):
    """A pressure that follows a table in time (e.g. a slow ramp for static bending tests)."""

    type_name = "prescribed_pressure"
    Params = PrescribedPressureParams

    def check(self):
        p = self.params
        out = []
        if len(p.times) != len(p.gauge_pressures) or len(p.times) < 1:
            out.append(("gauge_pressures", f"needs one value per time: {len(p.gauge_pressures)} values "
                        f"for {len(p.times)} times"))
        elif any(b <= a for a, b in zip(p.times, p.times[1:])):
            out.append(("times", f"{list(p.times)} must be strictly increasing"))
        elif any(b - a < 1e-9 * (p.times[-1] - p.times[0]) for a, b in zip(p.times, p.times[1:])):
            out.append(("times", f"{list(p.times)}: consecutive times closer than 1e-9 of the table's span; "
                        f"expected distinct breakpoints (the interpolant divides by the spacing)"))
        if any(p.ambient_pressure + g <= 0 for g in p.gauge_pressures):
            out.append(("gauge_pressures", "every value must give a positive absolute pressure"))
        return out

    def max_gauge_pressure(self) -> float:
        return max(self.params.gauge_pressures)

    def gauge(self, s):
        # the table's times and values are runtime tuple parameters (the length is structural)
        return piecewise_linear(s.t, s.p.times, s.p.gauge_pressures)

    def time_events(self):
        """The table's breakpoints: the solver steps to each kink of the pressure instead of across it."""
        return [TimeEvent(f"breakpoint_{k}", float(t)) for k, t in enumerate(self.params.times)]


@dataclass(frozen=True, kw_only=True)
class PumpParams:
    flow_rate: float = param(1.5e-6, unit="m^3/s", positive=True,
                             doc="free-air delivery at ISO 8778 normal conditions (20 degC, 100 kPa)",
                             source="docs/facts.md Gaps 5 (Est. throttled pump, Q_in about 1-2 mL/s)")
    stall_pressure: float = param(math.inf, unit="Pa", positive=True,
                                  doc="gauge back-pressure at which the delivery falls to zero "
                                      "(linear pump curve); inf = ideal flow source",
                                  source="ideal volumetric source unless a pump curve is known")
    ambient_pressure: float | None = _ambient_pressure()
    temperature: float | None = _air_temperature("temperature of the delivered air")


class Pump(UsesEnvironment, Component):
    """A volumetric air pump: m_dot = rho_n Q (1 - p_gauge / p_stall), rho_n = 1.185 kg/m^3 (ISO 8778).

    The pump curve is always part of the equations (p_stall = inf gives back = 0: the ideal
    source), so the stall pressure is a runtime parameter like every other value. The delivered
    air carries the enthalpy flow c_p T m_dot (T: the pump's ``temperature``)."""

    type_name = "pump"
    Params = PumpParams
    environment_defaults = {"ambient_pressure": "pressure", "temperature": "temperature"}
    ambient_params = ("ambient_pressure",)
    states = (_counter("mass_supplied", "air mass delivered by the pump"),)
    outputs = (Var("mass_flow", "kg/s", "mass flow delivered", _FLOW_NOMINAL),
               Var("enthalpy_flow", "W", "enthalpy flow delivered", 3.0))

    @property
    def inputs(self):
        # wiring is structural: a finite stall pressure needs the outlet pressure connected
        if math.isfinite(self.params.stall_pressure):
            return (Input("outlet_pressure", "Pa", "absolute pressure at the pump outlet"),)
        return (Input("outlet_pressure", "Pa", "absolute pressure at the pump outlet "
                      "(unconnected: the environment's pressure)", default=P_ATMOSPHERE, env_default="pressure"),)

    def max_gauge_pressure(self) -> float:
        return self.params.stall_pressure

    def initial(self):
        return {"mass_supplied": 0.0}

    def equations(self, s):
        back = (s.u.outlet_pressure - s.p.ambient_pressure) / s.p.stall_pressure
        flow = RHO_REFERENCE * s.p.flow_rate * where(back < 1.0, 1.0 - back, 0.0)
        return Equations(rows=[Row(s.dx.mass_supplied - flow, _FLOW_NOMINAL)],
                         outputs={"mass_flow": flow,
                                  "enthalpy_flow": CP_AIR * s.p.temperature * flow})

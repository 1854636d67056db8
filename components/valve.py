"""The soft bistable membrane valve (Rothemund et al. 2018; He et al. 2023 [SM] "Operational
principle of the mechanical bistable valve").

It senses the gauge pressure p_g = p_in - p_out of the chamber it vents. Closed, it holds
until p_g reaches the snap pressure P_c; then it snaps open and vents until p_g has fallen
to the reset pressure P_r, where it snaps shut. Two fidelities share these parameters:

* ``switch``: an ideal hysteresis switch, open/closed as a discrete mode flipped at roots
  found by IDA (thresholds armed one at a time, so a root never sits at zero after a switch);
* ``membrane``: a light, damped bistable (cubic) spring driven by the pressure,

      s' = w,   w' = -2 zeta omega w - omega^2 (s^3 - s - (p_g - P_mid)/K_m),

  with P_mid = (P_c + P_r)/2 and K_m = ((P_c - P_r)/2) / (2/(3 sqrt 3)), so the folds of
  the cubic (where a static branch ends and the membrane must snap) sit exactly at P_c and
  P_r. The vent opening is u = (1 + tanh(s / s_w))/2 (docs/performance.md §1).

Vent flow: ISO 6358 through the conductance C_closed + (C_open - C_closed) u, with the
temperature of the upstream side (``temperature_in``/``temperature_out``; unconnected, the
environment's temperature), and the enthalpy flow it carries (orifice.py, gas.py).

Every parameter acts at run time: P_mid and K_m are derived slots computed from P_c and P_r.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar

import numpy as np

from cosim.core.component import Component, Equations, Event, Input, Row, Var, param
from cosim.core.expr import eq, tanh, where
from cosim.components.gas import enthalpy_flow, orifice_mass_flow
from cosim.components.orifice import temperature_input

FOLD = 2.0 / (3.0 * math.sqrt(3.0))   # |s^3 - s| at its local extrema s = -+1/sqrt(3)


class ValveMode(IntEnum):
    CLOSED = 0
    OPEN = 1


def membrane_law(snap_pressure, reset_pressure):
    """(P_mid, K_m) = ((P_c + P_r)/2, ((P_c - P_r)/2) / FOLD): the cubic's centre and pressure
    scale, folds at P_c and P_r (numbers or runtime symbols)."""
    return 0.5 * (snap_pressure + reset_pressure), 0.5 * (snap_pressure - reset_pressure) / FOLD


class ValveFidelity:
    """How the valve opens (``fidelity``): its states, modes and events, its initial values and the
    vent opening u in [0, 1] from the sensed gauge pressure."""

    name: ClassVar[str]
    states: ClassVar[tuple[Var, ...]] = ()
    modes: ClassVar[type[IntEnum] | None] = None
    events: ClassVar[tuple[Event, ...]] = ()

    def initial(self, params) -> dict[str, float]:
        return {}

    def opening(self, s, gauge):
        """(rows, opening u, is_open, event functions) at the gauge pressure ``gauge``."""
        raise NotImplementedError  # pragma: no cover - interface


class SwitchFidelity(ValveFidelity):
    """An ideal hysteresis switch: open/closed as a discrete mode flipped at roots found by IDA
    (thresholds armed one at a time, so a root never sits at zero after a switch)."""

    name = "switch"
    modes = ValveMode
    events = (Event("snap_open", +1, ((ValveMode.CLOSED, ValveMode.OPEN),)),
              Event("snap_close", -1, ((ValveMode.OPEN, ValveMode.CLOSED),)))

    def opening(self, s, gauge):
        p = s.p
        opening = where(eq(s.mode, float(ValveMode.OPEN)), 1.0, 0.0)
        closed = eq(s.mode, float(ValveMode.CLOSED))
        events = {
            "snap_open": where(closed, gauge - p.snap_pressure, p.reset_pressure - p.snap_pressure),
            "snap_close": where(closed, p.snap_pressure - p.reset_pressure, gauge - p.reset_pressure),
        }
        return [], opening, opening, events


class MembraneFidelity(ValveFidelity):
    """A light, damped bistable (cubic) spring driven by the pressure (module docstring)."""

    name = "membrane"
    states = (Var("position", "1", "membrane position (closed < 0 < open)", 1.0),
              Var("velocity", "1/s", "membrane velocity", 100.0))
    # logged only: times of the membrane passing through its midpoint
    events = (Event("snap_open", +1), Event("snap_close", -1))

    def initial(self, params):
        # static equilibrium at zero gauge pressure on the branch of the initial state
        mid, km = membrane_law(params.snap_pressure, params.reset_pressure)
        roots = np.roots([1.0, 0.0, -1.0, mid / km])
        real = sorted(r.real for r in roots if abs(r.imag) < 1e-9)
        return {"position": real[-1] if params.initially_open else real[0], "velocity": 0.0}

    def opening(self, s, gauge):
        p = s.p
        mid, km = membrane_law(p.snap_pressure, p.reset_pressure)
        pos, vel = s.x.position, s.x.velocity
        omega, zeta = p.natural_frequency, p.damping_ratio
        spring = pos * pos * pos - pos - (gauge - s.derived(mid, "pressure_mid")) / s.derived(km, "pressure_scale")
        rows = [Row(s.dx.position - vel, 100.0),
                Row(s.dx.velocity + 2.0 * zeta * omega * vel + omega * omega * spring, omega * omega)]
        opening = 0.5 * (1.0 + tanh(pos / p.switch_width))
        is_open = where(pos > 0.0, 1.0, 0.0)
        return rows, opening, is_open, {"snap_open": pos, "snap_close": pos}


VALVE_FIDELITIES: dict[str, ValveFidelity] = {f.name: f for f in (SwitchFidelity(), MembraneFidelity())}


@dataclass(frozen=True, kw_only=True)
class BistableValveParams:
    snap_pressure: float = param(22e3, unit="Pa", positive=True,
                                 doc="gauge pressure P_c at which the closed valve snaps open",
                                 source="docs/facts.md Gaps 4 (Est. 20-25 kPa; 22 kPa stays below the 25 kPa buckling limit)")
    reset_pressure: float = param(12e3, unit="Pa", positive=True,
                                  doc="gauge pressure P_r at which the open valve snaps shut",
                                  source="[SM] 'Operational principle': 12 kPa minimum (docs/facts.md §3, H)")
    open_conductance: float = param(2.0e-10, unit="m^3/(s*Pa)", positive=True,
                                    doc="ISO 6358 sonic conductance of the vent when open",
                                    source="docs/performance.md §1 C_v (Est., ~1.6 mm vent tube, docs/facts.md Gaps 5)")
    closed_conductance: float = param(0.0, unit="m^3/(s*Pa)", nonnegative=True,
                                      doc="leak conductance when closed", source="ideal seal")
    critical_ratio: float = param(0.4, unit="1", minimum=0.0, maximum=0.99,
                                  doc="ISO 6358 critical pressure ratio of the vent", source="docs/performance.md §1")
    laminar_ratio: float = param(0.999, unit="1", minimum=0.5, maximum=0.99999,
                                 doc="ratio above which the vent flow is linear", source="docs/design.md §3")
    fidelity: str = param("switch", unit="", choices=("switch", "membrane"),
                          doc="'switch': ideal hysteresis with events; 'membrane': snap-through dynamics",
                          source="docs/design.md §3")
    natural_frequency: float = param(2 * math.pi * 100, unit="rad/s", positive=True,
                                     doc="membrane natural frequency omega (membrane fidelity)",
                                     source="docs/performance.md §1 (Est.: light membrane, 100 Hz)")
    damping_ratio: float = param(1.0, unit="1", positive=True, doc="membrane damping ratio zeta",
                                 source="docs/performance.md §1")
    switch_width: float = param(0.1, unit="1", positive=True,
                                doc="membrane position scale s_w of the smooth vent opening",
                                source="docs/performance.md §1")
    initially_open: bool = param(False, unit="", doc="valve state at t = 0", source="starts closed")


class BistableValve(Component):
    """A bistable membrane valve venting the chamber it senses (two fidelities, one interface)."""

    type_name = "bistable_valve"
    Params = BistableValveParams
    inputs = (Input("p_in", "Pa", "absolute pressure of the sensed and vented chamber"),
              Input("p_out", "Pa", "absolute pressure on the vent side (atmosphere)"),
              temperature_input("temperature_in", "the chamber side"),
              temperature_input("temperature_out", "the vent side"))

    @property
    def fidelity(self) -> ValveFidelity:
        return VALVE_FIDELITIES[self.params.fidelity]

    @property
    def states(self):
        return self.fidelity.states

    @property
    def modes(self):
        return self.fidelity.modes

    @property
    def events(self):
        return self.fidelity.events

    outputs = (Var("mass_flow", "kg/s", "vent mass flow from the chamber to the vent side", 1e-5),
               Var("enthalpy_flow", "W", "enthalpy flow carried by the vent flow", 3.0),
               Var("sensed_pressure", "Pa", "gauge pressure sensed by the membrane", 1e4),
               Var("opening", "1", "vent opening (0 closed, 1 open)", 1.0),
               Var("is_open", "1", "1 when the valve is open", 1.0, integer=True))

    def check(self):
        p = self.params
        if p.reset_pressure >= p.snap_pressure:
            return [("reset_pressure", f"{p.reset_pressure:g} Pa must be below snap_pressure = "
                     f"{p.snap_pressure:g} Pa (the hysteresis gap is what makes the valve oscillate)")]
        if p.closed_conductance >= p.open_conductance:
            return [("closed_conductance", f"{p.closed_conductance:g} must be below open_conductance "
                     f"= {p.open_conductance:g}")]
        if not p.critical_ratio < p.laminar_ratio:
            return [("laminar_ratio", f"{p.laminar_ratio} must be above critical_ratio = {p.critical_ratio}")]
        if p.initially_open and p.fidelity == "membrane":
            return [("initially_open", "true is not possible with fidelity = 'membrane': the membrane starts at "
                     "rest at zero gauge pressure, where only its closed equilibrium exists (reset pressure > 0)")]
        return []

    def diagnose(self, time, values):
        """A valve that stops cycling: over the last third of the run it stayed in one state
        while the sensed pressure settled (an oscillator stall, docs/facts.md Gaps 4)."""
        p = self.params
        late = time >= time[0] + 2.0 * (time[-1] - time[0]) / 3.0
        if late.sum() < 3:
            return []
        is_open, sensed = values["is_open"][late], values["sensed_pressure"][late]
        if np.any(is_open != is_open[0]):
            return []
        gap = p.snap_pressure - p.reset_pressure
        tail = sensed[-max(3, len(sensed) // 10):]
        if np.ptp(tail) > 1e-3 * gap:   # still moving: just slow, not settled
            return []
        level = float(tail[-1])
        if is_open[0] and level > p.reset_pressure:
            return [f"stuck open: the sensed pressure settled at {level / 1e3:.3f} kPa above the reset "
                    f"pressure {p.reset_pressure / 1e3:g} kPa, so the valve cannot snap shut; the vent "
                    f"cannot outflow the supply (raise open_conductance or reduce the supply)"]
        if not is_open[0] and level < p.snap_pressure:
            return [f"stalled closed: the sensed pressure settled at {level / 1e3:.3f} kPa below the snap "
                    f"pressure {p.snap_pressure / 1e3:g} kPa (the supply or a leak balances it); the valve "
                    f"will not open again"]
        return []

    def initial_mode(self):
        return ValveMode.OPEN if self.params.initially_open else ValveMode.CLOSED

    def membrane_constants(self) -> tuple[float, float]:
        """(P_mid, K_m) for the component's numeric parameters (initial values)."""
        return membrane_law(self.params.snap_pressure, self.params.reset_pressure)

    def initial(self):
        return self.fidelity.initial(self.params)

    def equations(self, s):
        p = s.p
        gauge = s.u.p_in - s.u.p_out
        rows, opening, is_open, events = self.fidelity.opening(s, gauge)
        conductance = p.closed_conductance + (p.open_conductance - p.closed_conductance) * opening
        u = s.u
        flow = orifice_mass_flow(u.p_in, u.p_out, conductance, p.critical_ratio, p.laminar_ratio,
                                 u.temperature_in, u.temperature_out)
        return Equations(rows=rows, outputs={"mass_flow": flow, "sensed_pressure": gauge,
                                             "enthalpy_flow": enthalpy_flow(flow, u.p_in, u.p_out, u.temperature_in,
                                                                            u.temperature_out),
                                             "opening": opening, "is_open": is_open},
                         events=events)

    def scene_checks(self, components):
        """Can the valve ever snap? Some supply of the scene must reach above the snap pressure."""
        supplies = [(c.max_gauge_pressure(), c) for c in components]
        supplies = [(p, c) for p, c in supplies if p is not None]
        if not supplies:
            return []
        best, source = max(supplies, key=lambda item: item[0])
        snap = self.params.snap_pressure
        if best > snap:
            return []
        return [("snap_pressure", f"{snap:g} Pa can never be reached: the highest supply pressure in the scene is "
                 f"{best:g} Pa gauge (components.{source.name}); expected a snap pressure below it")]


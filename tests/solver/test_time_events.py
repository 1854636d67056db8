"""Time events (Component.time_events, the driver's stop times): the solver stops exactly at each
scheduled time, applies the transitions and re-initialises; a prescribed table's breakpoints are
stepped to, not across."""

from dataclasses import dataclass

import numpy as np
import pytest
from enum import IntEnum

from cosim.compiler.assembly import Connection
from cosim.core.component import Component, Equations, Input, Row, TimeEvent, Var, param
from cosim.io.scene import Experiment, Scene, SolverSettings
from cosim.solver.simulate import run
from cosim.components.sources import PrescribedPressure, PrescribedPressureParams


class Lamp(IntEnum):
    OFF = 0
    ON = 1


@dataclass(frozen=True, kw_only=True)
class HeaterParams:
    switch_times: tuple = param((0.3, 0.71, 1.234567), unit="s", doc="on, off, on again")
    rate: float = param(2.0, unit="1/s", doc="growth while on")


class Heater(Component):
    """x' = rate while the lamp is on; the lamp follows a schedule of time events."""
    type_name = "heater"
    Params = HeaterParams
    modes = Lamp
    states = (Var("x", "1", "integral of the lamp", 1.0),)

    def initial(self):
        return {"x": 0.0}

    def time_events(self):
        out = []
        for k, t in enumerate(self.params.switch_times):
            on = k % 2 == 0
            out.append(TimeEvent(f"switch_{k}", t, ((Lamp.OFF, Lamp.ON),) if on else ((Lamp.ON, Lamp.OFF),)))
        return out

    def equations(self, s):
        from cosim.core.expr import eq, where
        return Equations(rows=[Row(s.dx.x - where(eq(s.mode, 1.0), s.p.rate, 0.0), 1.0)])


def _on_time(switch, t_end):
    on, total = None, 0.0
    for k, t in enumerate(list(switch) + [t_end]):
        if on is not None:
            total += t - on
            on = None
        elif k % 2 == 0 and k < len(switch):
            on = t
    return total


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_time_events_are_hit_exactly_and_the_integral_is_exact(backend):
    heater = Heater("heater")
    r = run(Scene("lamp", "", [heater], [], SolverSettings(rtol=1e-8), Experiment(duration=2.0, output_interval=0.1)),
            backend=backend)
    np.testing.assert_array_equal(r.event_time, [0.3, 0.71, 1.234567])    # to the bit
    assert list(r.event_name) == ["switch_0", "switch_1", "switch_2"]
    # x is piecewise linear and the solver restarts at each kink: exact to rounding
    assert r["heater.x"][-1] == pytest.approx(2.0 * _on_time((0.3, 0.71, 1.234567), 2.0), rel=1e-12)
    assert r.attrs["stats"]["time_events"] == 3
    # an output time on a scheduled time records the state after the event
    heater2 = Heater("heater", HeaterParams(switch_times=(0.3, 0.7)))
    r2 = run(Scene("lamp", "", [heater2], [], SolverSettings(), Experiment(duration=1.0, output_interval=0.1)),
             backend=backend)
    k = int(np.argmin(abs(r2.time - 0.3)))
    assert r2["heater.mode"][k] == 1 and r2["heater.mode"][k - 1] == 0


@dataclass(frozen=True, kw_only=True)
class IntegratorParams:
    pass


class Integrator(Component):
    type_name = "integrator"
    Params = IntegratorParams
    states = (Var("area", "Pa*s", "integral of the input", 1e5),)
    inputs = (Input("u", "Pa", "integrand"),)

    def initial(self):
        return {"area": 0.0}

    def equations(self, s):
        return Equations(rows=[Row(s.dx.area - s.u.u, 1e5)])


def test_prescribed_breakpoints_are_stepped_to():
    times, values = (0.0, 0.37, 1.1, 1.9), (0.0, 20e3, 5e3, 12e3)
    src = PrescribedPressure("supply", PrescribedPressureParams(times=times, gauge_pressures=values))
    scene = Scene("table", "", [src, Integrator("int")], [Connection("supply.pressure", "int.u")],
                  SolverSettings(rtol=1e-6), Experiment(duration=2.5, output_interval=0.05))
    r = run(scene)
    # closed form: the trapezoid sum of the piecewise-linear table, held after the last point
    exact = sum(0.5 * (values[k] + values[k + 1]) * (times[k + 1] - times[k]) for k in range(3))
    exact += values[-1] * (2.5 - times[-1]) + 101325.0 * 2.5   # absolute pressure: plus the ambient
    # stepping across a kink would cost an error of the order of the tolerance; stepped to, the
    # BDF integrates each linear piece exactly, up to rounding
    assert r["int.area"][-1] == pytest.approx(exact, rel=1e-11)
    assert {t for t in r.event_time} >= {0.37, 1.1, 1.9}


class Door(IntEnum):
    SHUT = 0
    AJAR = 1


class TwoSlots(Component):
    """Two mode slots on one component: the lamp (first slot) and a door (extra slot), each switched
    by its own time event; x' = lamp + 10 door."""
    type_name = "two_slots"
    Params = IntegratorParams
    modes = Lamp
    extra_mode_slots = (("door", Door),)
    states = (Var("x", "1", "integral", 1.0),)

    def initial(self):
        return {"x": 0.0}

    def initial_mode(self):
        return {"mode": int(Lamp.OFF), "door": int(Door.SHUT)}

    def time_events(self):
        return [TimeEvent("lamp_on", 0.25, ((Lamp.OFF, Lamp.ON),)),
                TimeEvent("door_open", 0.5, ((Door.SHUT, Door.AJAR),), slot="door")]

    def equations(self, s):
        from cosim.core.expr import eq, where
        return Equations(rows=[Row(s.dx.x - where(eq(s.mode, 1.0), 1.0, 0.0)
                                   - 10.0 * where(eq(s.modes.door, 1.0), 1.0, 0.0), 1.0)])


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_several_mode_slots_switch_independently(backend):
    r = run(Scene("slots", "", [TwoSlots("c")], [], SolverSettings(rtol=1e-8),
                  Experiment(duration=1.0, output_interval=0.05)), backend=backend)
    assert r["c.mode"][-1] == 1 and r["c.door"][-1] == 1
    assert r["c.door"][int(np.argmin(abs(r.time - 0.45)))] == 0
    # closed form: lamp on for 0.75 s, door open for 0.5 s
    assert r["c.x"][-1] == pytest.approx(0.75 + 10.0 * 0.5, rel=1e-12)


def test_bind_moves_scheduled_times_without_recompiling():
    from cosim.compiler.assembly import assemble
    heater = Heater("heater")
    scene = Scene("lamp", "", [heater], [], SolverSettings(rtol=1e-8), Experiment(duration=2.0, output_interval=0.1))
    base = assemble(scene.components, scene.connections)
    moved = base.bind({"heater.switch_times": (0.2, 0.9, 1.5)})
    assert moved.c_source == base.c_source
    r = run(scene, system=moved)
    np.testing.assert_array_equal(r.event_time, [0.2, 0.9, 1.5])
    assert r["heater.x"][-1] == pytest.approx(2.0 * _on_time((0.2, 0.9, 1.5), 2.0), rel=1e-12)

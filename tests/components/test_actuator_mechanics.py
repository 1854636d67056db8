"""The actuator's force balance (components/actuator.py mechanics = "force_balance", components/tube.py).

Independent paths: the small-strain closed form of the HGO tube, a Newton solve of the wall's
equilibrium against the DAE's rows under a slow pressure ramp, and the energy balance of the wall
(p_g dV = d(wall energy) + F_damp dL) integrated from the recorded outputs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import cosim
from cosim.core.errors import SceneError
from cosim.io.scene import loads
from cosim.components import tube

import scenes

RTOL = 1e-8
V0, L0, T = 10e-6, 0.14, 3e-3
A0 = V0 / L0
C10, K1, K2 = 14e3, 350e3, 0.01


def ramp_scene(*, peak=25e3, duration=10.0, interval=0.005, backend="native", actuator=None, thermal=None):
    actuator = {"rest_volume": V0, "rest_length": L0, "mechanics": "force_balance", **(actuator or {})}
    wiring = [("source.pressure", "inlet.p_a"), ("actuator.pressure", "inlet.p_b"),
              ("inlet.mass_flow", "actuator.mass_flow_in")]
    if thermal:
        actuator["thermal"] = thermal
        wiring += [("inlet.enthalpy_flow", "actuator.enthalpy_flow_in"), ("actuator.temperature", "inlet.temperature_b")]
    return (scenes._head("ramp", duration, interval, RTOL, backend)
            + scenes._component("source", "prescribed_pressure", times=[0.0, duration], gauge_pressures=[0.0, peak])
            + scenes._component("inlet", "orifice", conductance=4.5e-11, critical_ratio=0.4)
            + scenes._component("actuator", "actuator_chamber", **actuator)
            + scenes._connections(wiring))


def test_small_strain_closed_form():
    # Hoop fibres (beta = 90 deg), small strain e, h of W: W ~ C10 (4e^2 + 4h^2 + 4eh) + 4 k1 h^2, so
    # p A0 = A_w C10 (8e + 4h) and 2 p A0 = A_w (C10 (8h + 4e) + 8 k1 h): a 2x2 linear system.
    wall = tube.wall_area(A0, T)
    p = 200.0   # Pa: second-order terms are ~ e ~ 1e-3 relative; the fibres' smoothing (1e-7 in I4) ~ 3e-4
    a = np.array([[8 * C10, 4 * C10], [4 * C10, 8 * C10 + 8 * K1]]) * wall
    e, h = np.linalg.solve(a, [p * A0, 2 * p * A0])
    strain, hoop = tube.free_stretches(p, A0, T, C10, K1, K2, math.pi / 2)
    assert strain == pytest.approx(e, rel=3e-3)
    assert hoop - 1.0 == pytest.approx(h, rel=3e-3)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["native", "reference"])
def test_ramp_follows_the_walls_static_equilibrium(backend):
    # Under a slow ramp the extension is the static equilibrium of the wall with the (small) viscous
    # force as its load: Newton on the wall's energy at every recorded gauge pressure, judged against
    # the solver's own tolerance (atol = rtol * nominal 0.3 of the extension).
    res = cosim.run(loads(ramp_scene(backend=backend, interval=0.25)))
    g, eps, damp = res["actuator.gauge_pressure"], res["actuator.extension"], res["actuator.damping_force"]
    expected = [tube.free_stretches(gi, A0, T, C10, K1, K2, math.radians(85.0), load=di)[0]
                for gi, di in zip(g, damp)]
    err = np.abs(eps - expected) / (RTOL * 0.3 + RTOL * np.abs(eps))
    assert err.max() < 20
    # docs/facts.md §2: the robot's elongation at the valve's 12 kPa minimum stays below 10 %
    assert np.interp(12e3, g, eps) < 0.10
    assert res["actuator.hoop_stretch"].max() < 1.02   # the fibres hold the radius


def test_wall_energy_balance():
    # p_g dV = d(A_w L0 W) + F_damp dL over the ramp (no load): exact for the energy-derived rows.
    res = cosim.run(loads(ramp_scene(interval=0.002)))
    g, vol = res["actuator.gauge_pressure"], res["actuator.volume"]
    work = np.trapezoid(g, vol)
    stored = res["actuator.wall_energy"][-1] - res["actuator.wall_energy"][0]
    damping = np.trapezoid(res["actuator.damping_force"], res["actuator.length"])
    assert work == pytest.approx(stored + damping, rel=2e-4)
    assert damping < 1e-2 * work   # a slow ramp is nearly reversible


def test_energy_chamber_with_force_balance_conserves_mass_and_heats_on_compression():
    res = cosim.run(loads(ramp_scene(thermal="energy", duration=4.0, peak=15e3, interval=0.004)))
    mass_in = np.concatenate([[0.0], np.cumsum(np.diff(res.time) * 0.5 * (res["inlet.mass_flow"][1:]
                                                                          + res["inlet.mass_flow"][:-1]))])
    m = res["actuator.mass"]
    assert np.abs(m - m[0] - mass_in).max() < 1e-4 * mass_in[-1]   # the trapezoid rule's error is ~1e-5
    assert res["actuator.extension"][-1] > 0.05
    assert res["actuator.temperature"].max() > 293.2   # adiabatic filling warms the gas


def test_table_tube_reproduces_the_free_actuator_table():
    pressures, extensions = [0.0, 5e3, 12e3, 20e3, 25e3], [0.0, 0.02, 0.07, 0.13, 0.17]
    res = cosim.run(loads(ramp_scene(interval=0.05, actuator={
        "tube_law": "table", "table_pressure": pressures, "table_extension": extensions})))
    g, eps, damp = res["actuator.gauge_pressure"], res["actuator.extension"], res["actuator.damping_force"]
    # the free actuator balances p_g A0 = p_table(eps) A0 + F_damp, p_table the monotone PCHIP through
    # the (extension, pressure) points (scipy's, an independent implementation)
    from scipy.interpolate import PchipInterpolator
    force_law = PchipInterpolator(extensions, pressures)
    assert np.abs(force_law(eps) - (g - damp / A0)).max() < 1e-8 * 25e3 * 100
    # and it passes through the measured points
    assert np.interp(pressures[2], g, eps) == pytest.approx(extensions[2], abs=2e-4)
    assert "actuator.hoop_stretch" not in [v.name for v in res.variables]


def test_bad_tables_are_refused_before_solving():
    with pytest.raises(SceneError, match="table_extension.*strictly increasing"):
        loads(ramp_scene(actuator={"tube_law": "table", "table_pressure": [0.0, 1e4, 2e4],
                                   "table_extension": [0.0, 0.1, 0.1]}))
    with pytest.raises(SceneError, match="fibre_angle"):
        loads(ramp_scene(actuator={"fibre_angle": "100 deg"}))
    with pytest.raises(SceneError, match="mechanics"):
        loads(ramp_scene(actuator={"mechanics": "spring"}))


def test_buckling_pressure_is_reported():
    with pytest.warns(RuntimeWarning, match="component 'actuator'.*buckling pressure 25 kPa"):
        cosim.run(loads(ramp_scene(peak=28e3, duration=10.0, interval=0.5)))

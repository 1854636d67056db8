"""Pneumatic fidelity: gas temperatures in the ISO 6358 law, the first-law (energy) chamber, the
polytropic chamber anchored at its initial state, and the scene's [environment] table.

Closed forms and hand calculations; solver accuracy judged as in test_verification.py:
max |(y - y_true) / (atol + rtol |y_true|)| < 5 with atol = rtol * nominal (1e5 Pa for pressures).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import cosim
from cosim.core import expr as E
from cosim.core.component import Environment, Symbols
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, load, loads
from cosim.components.chamber import Chamber
from cosim.components.gas import (CP_AIR, CV_AIR, GAS_CONSTANT_AIR as R, HEAT_CAPACITY_RATIO_AIR as GAMMA,
                            P_ATMOSPHERE as PA, RHO_REFERENCE as RHO0, T_REFERENCE as T0, enthalpy_flow,
                            iso6358_mass_flow, orifice_mass_flow, polytropic_density, polytropic_temperature)
from cosim.components.orifice import Orifice

import scenes
from test_components import Allocator

P_NOMINAL = 1e5
BACKENDS = ["native", "reference"]


def solve(text, backend="native"):
    return cosim.run(loads(text), backend=backend)


def pressure_error(p, p_true, rtol):
    return np.abs((p - p_true) / (rtol * P_NOMINAL + rtol * np.abs(p_true))).max()


def _connections(*pairs):
    return scenes._connections(pairs)


# -- the polytropic law with a runtime index -----------------------------------------------

@pytest.mark.parametrize("pressure", [5e4, 101325.0, 2.5e5], ids=["0.5bar", "atm", "2.5bar"])
def test_runtime_index_one_is_the_isothermal_law_exactly(pressure):
    # n is a runtime symbol: at n = 1 the law's where() takes rho = p/(R T) (ideal gas, exact),
    # and the general branch is the same to rounding (rel 1e-15: two roundings against one)
    n = E.symbol("p", 0)
    rho = polytropic_density(pressure, n, 1.2e5, 300.0)
    temperature = polytropic_temperature(pressure, n, 1.2e5, 300.0)
    assert E.evaluate(rho, {("p", 0): 1.0}) == pressure / (R * 300.0)
    assert E.evaluate(temperature, {("p", 0): 1.0}) == 300.0
    general = 1.2e5 / (R * 300.0) * (pressure / 1.2e5) ** (1.0 / 1.0)
    assert general == pytest.approx(pressure / (R * 300.0), rel=2e-16)
    # and the general branch is continuous into n = 1: n = 1 + 1e-9 differs by about 1e-9 ln(p/p0)
    near = E.evaluate(rho, {("p", 0): 1.0 + 1e-9})
    assert near == pytest.approx(pressure / (R * 300.0), rel=2e-9)


def test_polytropic_chamber_is_anchored_at_its_own_initial_state():
    # p/rho^n = const through (p_0, T_0) of the chamber itself: at p_0 the density is p_0/(R T_0)
    # and the temperature T_0 (before, the polytrope went through atmosphere and 20 degC, so a
    # chamber starting at 1.6 bar would have started at 20 degC * (1.6/1.01325)^(2/7) = 334 K)
    tank = Chamber("tank", Chamber.Params(polytropic_index=1.4, initial_pressure=1.6e5, temperature=300.0))
    alloc = Allocator()
    s = Symbols(tank, alloc)
    outputs = tank.equations(s).outputs
    leaves = {**alloc.leaves(), ("var", "tank.pressure"): 1.6e5, ("var", "tank.mass"): 0.0}
    assert E.evaluate(outputs["temperature"], leaves) == pytest.approx(300.0, rel=1e-15)
    init = tank.initial()
    assert init["mass"] == pytest.approx(1.6e5 * 10e-6 / (R * 300.0), rel=1e-15)
    leaves[("var", "tank.pressure")] = 2 * 1.6e5
    assert E.evaluate(outputs["temperature"], leaves) == pytest.approx(300.0 * 2 ** (0.4 / 1.4), rel=1e-14)


# -- ISO 6358 with the upstream temperature ---------------------------------------------------

def test_hot_upstream_scales_the_flow_by_the_root_of_the_temperature_ratio():
    # m = C rho0 p_up sqrt(T0/T_up) phi(r): at 350 K upstream, sqrt(293.15/350) = 0.91519 of the
    # flow at 293.15 K (hand calculation: 293.15/350 = 0.8375714, root 0.9151893)
    ratio = math.sqrt(293.15 / 350.0)
    assert ratio == pytest.approx(0.9151893, rel=1e-7)
    for p_up, p_down in ((6e5, 1e5), (1.3e5, 1e5), (1e5 + 50.0, 1e5)):   # choked, subsonic, laminar
        hot = orifice_mass_flow(p_up, p_down, 2e-10, 0.4, 0.999, 350.0, 293.15)
        cold = orifice_mass_flow(p_up, p_down, 2e-10, 0.4, 0.999, 293.15, 350.0)
        assert hot == pytest.approx(ratio * cold, rel=1e-15)
    # choked: the closed form itself, 2e-10 * 1.185 * 6e5 * 0.91519 = 1.30138e-4 kg/s
    assert orifice_mass_flow(6e5, 1e5, 2e-10, 0.4, 0.999, 350.0, 1.0) == \
        pytest.approx(2e-10 * 1.185 * 6e5 * ratio, rel=1e-15)


def test_reversed_flow_takes_the_temperature_of_side_b():
    # p_b > p_a: side b is upstream, so T_b enters the law (and T_a not at all), by symmetry
    forward = orifice_mass_flow(1.3e5, 1e5, 2e-10, 0.4, 0.999, 350.0, 250.0)
    reverse = orifice_mass_flow(1e5, 1.3e5, 2e-10, 0.4, 0.999, 250.0, 350.0)
    assert reverse == -forward
    assert orifice_mass_flow(1e5, 1.3e5, 2e-10, 0.4, 0.999, 1.0, 350.0) == reverse
    assert forward == iso6358_mass_flow(1.3e5, 1e5, 2e-10, 0.4, 0.999, 350.0)
    # the enthalpy flow follows the same upstream choice: c_p T_up m_dot
    assert enthalpy_flow(forward, 1.3e5, 1e5, 350.0, 250.0) == CP_AIR * 350.0 * forward
    assert enthalpy_flow(reverse, 1e5, 1.3e5, 250.0, 350.0) == CP_AIR * 350.0 * reverse
    assert CP_AIR == pytest.approx(1004.675, rel=1e-15) and CV_AIR == pytest.approx(717.625, rel=1e-15)


def test_orifice_component_uses_its_temperature_inputs():
    orifice = Orifice("vent")
    alloc = Allocator()
    outputs = orifice.equations(Symbols(orifice, alloc)).outputs
    leaves = {**alloc.leaves(), ("in", "vent.p_a"): 3e5, ("in", "vent.p_b"): 1e5,
              ("in", "vent.temperature_a"): 350.0, ("in", "vent.temperature_b"): 293.15}
    flow = E.evaluate(outputs["mass_flow"], leaves)
    assert flow == pytest.approx(4.5e-11 * RHO0 * 3e5 * math.sqrt(T0 / 350.0), rel=1e-15)
    assert E.evaluate(outputs["enthalpy_flow"], leaves) == pytest.approx(CP_AIR * 350.0 * flow, rel=1e-15)
    # unconnected, the temperature inputs are the environment's (Input.env_default)
    assert {i.name: i.env_default for i in orifice.inputs} == {
        "p_a": None, "p_b": None, "temperature_a": "temperature", "temperature_b": "temperature"}


def _venting(temperature, wire_temperature=True, environment=""):
    text = (scenes._head("hot_venting", 0.01, 0.001, 1e-8, "native") + environment
            + scenes._component("tank", "chamber", volume=1e-5, initial_pressure=3e5,
                                **({"temperature": temperature} if temperature else {}))
            + scenes._component("vent", "orifice", conductance=2e-10)
            + scenes._component("atmosphere", "atmosphere")
            + _connections(("tank.pressure", "vent.p_a"), ("atmosphere.pressure", "vent.p_b"),
                           ("vent.mass_flow", "tank.mass_flow_out"), ("vent.mass_flow", "atmosphere.mass_flow_in"),
                           *([("tank.temperature", "vent.temperature_a")] if wire_temperature else [])))
    return solve(text)


def test_hot_chamber_vents_slower_by_the_root_of_the_temperature_ratio():
    # a chamber at 350 K against the same at 293.15 K, both at 3 bar (choked into 1 atm): the
    # initial vent flows are in the ratio sqrt(293.15/350) (exact to rounding), each the closed form
    hot, cold = _venting(350.0)["vent.mass_flow"][0], _venting(293.15)["vent.mass_flow"][0]
    assert hot / cold == pytest.approx(math.sqrt(293.15 / 350.0), rel=1e-14)
    assert cold == pytest.approx(2e-10 * 1.185 * 3e5, rel=1e-14)


def test_unconnected_temperature_input_is_the_environment_temperature():
    # [environment] temperature = 320 K: the chamber's gas (its default) and the vent's unconnected
    # temperature inputs are both at 320 K, so the flow is the 320 K closed form
    env = '[environment]\ntemperature = "320 K"\n\n'
    res = _venting(None, wire_temperature=False, environment=env)
    assert float(res["tank.temperature"][0]) == 320.0
    assert res["vent.mass_flow"][0] == pytest.approx(2e-10 * 1.185 * 3e5 * math.sqrt(293.15 / 320.0), rel=1e-14)


TEMPERATURE_WIRING = {
    "oscillator": [("actuator.temperature", "valve.temperature_in"), ("atmosphere.temperature", "valve.temperature_out")],
    "oscillator_benchmark": [("actuator.temperature", "valve.temperature_in"),
                             ("atmosphere.temperature", "valve.temperature_out"),
                             ("supply.temperature", "inlet.temperature_a"), ("actuator.temperature", "inlet.temperature_b")],
}


@pytest.mark.parametrize("name", ["oscillator", "oscillator_benchmark"])
def test_bundled_scenes_keep_their_results_with_the_temperature_wiring(name):
    # Everything at one temperature: the unconnected temperature inputs are the environment's
    # 20 degC, and wiring the chambers' and nodes' gas temperatures into the ISO 6358 law instead
    # changes nothing (sqrt(T0/T) = 1 exactly), to the last bit.
    from cosim.compiler.assembly import Connection
    plain = cosim.run(load(bundled(name), {"experiment": {"duration": 6.0}}))
    scene = load(bundled(name), {"experiment": {"duration": 6.0}})
    scene.connections += [Connection(a, b, f"temperature[{k}]") for k, (a, b) in enumerate(TEMPERATURE_WIRING[name])]
    wired = cosim.run(scene)
    np.testing.assert_array_equal(wired["actuator.pressure"], plain["actuator.pressure"])
    np.testing.assert_array_equal(np.asarray(wired.event_time), np.asarray(plain.event_time))
    assert len(plain.event_time) >= 2


# -- the energy chamber ---------------------------------------------------------------------------

def _filling(*, supply_temperature=293.15, heat_transfer=0.0, thermal="energy", duration=0.1, rtol=1e-8,
             backend="native", volume=1e-4, conductance=1e-9):
    tank = {"volume": volume, "thermal": thermal}
    if thermal == "energy":
        tank["heat_transfer"] = heat_transfer
    wires = [("supply.pressure", "inlet.p_a"), ("tank.pressure", "inlet.p_b"),
             ("supply.temperature", "inlet.temperature_a"), ("tank.temperature", "inlet.temperature_b"),
             ("inlet.mass_flow", "tank.mass_flow_in"), ("inlet.mass_flow", "supply.mass_flow_out")]
    if thermal == "energy":
        wires.append(("inlet.enthalpy_flow", "tank.enthalpy_flow_in"))
    text = (scenes._head("thermal_filling", duration, duration / 50, rtol, backend)
            + scenes._component("supply", "pressure_source", gauge_pressure=500e3, temperature=supply_temperature)
            + scenes._component("inlet", "orifice", conductance=conductance)
            + scenes._component("tank", "chamber", **tank)
            + _connections(*wires))
    return solve(text, backend)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("supply_temperature", [293.15, 350.0], ids=["20degC", "350K"])
def test_adiabatic_choked_filling_follows_the_closed_form(backend, supply_temperature):
    # Rigid, adiabatic chamber filled from a reservoir at T_s through a choked orifice:
    # m_dot = C rho0 p_s sqrt(T0/T_s) is constant and (c_v/R) V p' = c_p T_s m_dot, so
    # p = p_0 + gamma R T_s m_dot t / V, and T = p V / (m R) with m = m_0 + m_dot t (first law).
    rtol, C, V, ps = 1e-8, 1e-9, 1e-4, PA + 500e3
    res = _filling(supply_temperature=supply_temperature, rtol=rtol, backend=backend)
    t, p = res.time, res["tank.pressure"]
    assert p[-1] < 0.4 * ps                                  # choked throughout
    m_dot = C * RHO0 * ps * math.sqrt(T0 / supply_temperature)
    p_true = PA + GAMMA * R * supply_temperature * m_dot * t / V
    assert pressure_error(p, p_true, rtol) < 5
    m_true = PA * V / (R * T0) + m_dot * t
    np.testing.assert_allclose(res["tank.mass"], m_true, rtol=10 * rtol)
    np.testing.assert_allclose(res["tank.temperature"], p_true * V / (m_true * R), rtol=10 * rtol)
    assert res["tank.temperature"][-1] > T0 + 30.0           # filling heats the gas (towards gamma T_s)
    np.testing.assert_allclose(res["tank.heat_flow"], 0.0, atol=0.0)


def test_large_heat_transfer_tends_to_the_isothermal_chamber():
    # With wall conductance hA the gas stays near T_w. The first law, m c_v T' = m_dot (c_p T_s - c_v T)
    # + hA (T_w - T) (T_s = T_w, constant choked m_dot), has the constant solution
    # T - T_w = m_dot R T_w / (hA + m_dot c_v), to which every solution relaxes with the time constant
    # m c_v / (hA + m_dot c_v) (8-13 ms at hA = 10 W/K, so e^-8 is left after 0.1 s); the (choked) mass
    # flow is the isothermal one, so p / p_iso - 1 is the same. The deviation falls as 1/hA.
    rtol, C, V, ps = 1e-8, 1e-9, 1e-4, PA + 500e3
    m_dot = C * RHO0 * ps
    iso = _filling(thermal="polytropic", rtol=rtol)
    p_iso = iso["tank.pressure"]
    assert pressure_error(p_iso, PA + R * T0 * m_dot * iso.time / V, rtol) < 5
    deviations = []
    for ha in (10.0, 100.0, 1000.0):
        res = _filling(heat_transfer=ha, rtol=rtol)
        dev = res["tank.pressure"][-1] / p_iso[-1] - 1.0
        predicted = m_dot * R / (ha + m_dot * CV_AIR)
        assert dev == pytest.approx(predicted, rel=2e-4 if ha == 10.0 else 1e-8), ha
        deviations.append(dev)
    assert deviations[0] / deviations[1] == pytest.approx(10.0, rel=0.06)
    assert deviations[1] / deviations[2] == pytest.approx(10.0, rel=0.01)
    assert deviations[-1] < 3e-4


@pytest.mark.parametrize("backend", BACKENDS)
def test_sealed_hot_chamber_cools_exponentially_to_the_wall(backend):
    # No flow, m constant: m c_v T' = hA (T_w - T), so T = T_w + (T_0 - T_w) exp(-t/tau) with
    # tau = m c_v / hA, and p = m R T / V (rigid).
    rtol, V, p0, t_gas, ha = 1e-8, 1e-5, 1.2e5, 350.0, 0.01
    text = (scenes._head("cooling", 3.0, 0.02, rtol, backend)
            + scenes._component("tank", "chamber", volume=V, initial_pressure=p0, temperature=t_gas,
                                thermal="energy", heat_transfer=ha))
    res = solve(text, backend)
    m = p0 * V / (R * t_gas)
    tau = m * CV_AIR / ha
    t_true = T0 + (t_gas - T0) * np.exp(-res.time / tau)
    assert res.time[-1] > 3 * tau
    assert pressure_error(res["tank.pressure"], m * R * t_true / V, rtol) < 5
    np.testing.assert_allclose(res["tank.temperature"], t_true, rtol=10 * rtol)
    np.testing.assert_allclose(res["tank.heat_flow"], ha * (T0 - t_true), rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_adiabatic_venting_is_the_isentrope(backend):
    # An adiabatic rigid chamber venting at its own temperature: the gas left inside expands
    # isentropically, T / T_0 = (p / p_0)^((gamma-1)/gamma), and the pressure history is that of
    # the polytropic chamber with n = gamma anchored at the same initial state (same ODE:
    # V p' = -gamma R T m_dot in both). Both vent through ISO 6358 at their upstream temperature.
    rtol, V, p0, t_gas = 1e-8, 1e-5, 3e5, 300.0

    def run(tank):
        wires = [("tank.pressure", "vent.p_a"), ("atmosphere.pressure", "vent.p_b"),
                 ("tank.temperature", "vent.temperature_a"), ("atmosphere.temperature", "vent.temperature_b"),
                 ("vent.mass_flow", "tank.mass_flow_out"), ("vent.mass_flow", "atmosphere.mass_flow_in")]
        if tank.get("thermal") == "energy":
            wires.append(("vent.enthalpy_flow", "tank.enthalpy_flow_out"))
        text = (scenes._head("adiabatic_venting", 1.0, 0.01, rtol, backend)
                + scenes._component("tank", "chamber", volume=V, initial_pressure=p0, temperature=t_gas, **tank)
                + scenes._component("vent", "orifice", conductance=5e-10)
                + scenes._component("atmosphere", "atmosphere")
                + _connections(*wires))
        return solve(text, backend)
    energy, polytropic = run({"thermal": "energy"}), run({"polytropic_index": GAMMA})
    p = energy["tank.pressure"]
    assert p[-1] < PA + 1e3                                   # vented down to the atmosphere
    np.testing.assert_allclose(energy["tank.temperature"], t_gas * (p / p0) ** ((GAMMA - 1) / GAMMA), rtol=1e-7)
    assert pressure_error(p, polytropic["tank.pressure"], rtol) < 10
    assert energy["tank.temperature"][-1] < t_gas - 70.0      # expansion cools: 300 K (1/3)^(2/7) = 219 K


@pytest.mark.parametrize("backend", BACKENDS)
def test_elastic_energy_actuator_balances_internal_energy_work_and_enthalpy(backend):
    # An adiabatic actuator chamber with the linear law eps = p_g / E (V = V0 (1 + eps)) filled by an
    # ideal pump (m_dot = rho_n Q, enthalpy c_p T_s m_dot): the first law integrates in closed form,
    #   U(t) - U_0 + W(t) = c_p T_s m_dot t,  U = c_v p V / R,
    #   W = int p dV = p_a (V - V0) + E (V - V0)^2 / (2 V0)   (p = p_a + E (V/V0 - 1) on the law),
    # which checks the p dV work (V' from the symbolic derivative of the law). m = m_0 + m_dot t.
    rtol, V0, E_mod, Q = 1e-8, 1e-5, 130e3, 1.5e-6
    text = (scenes._head("elastic_energy", 2.0, 0.02, rtol, backend)
            + scenes._component("pump", "pump", flow_rate=Q)
            + scenes._component("act", "actuator_chamber", rest_volume=V0, extension_law="table",
                                table_pressure=[0.0, 100e3], table_extension=[0.0, 100e3 / E_mod],
                                thermal="energy")
            + _connections(("pump.mass_flow", "act.mass_flow_in"), ("pump.enthalpy_flow", "act.enthalpy_flow_in")))
    res = solve(text, backend)
    p, vol, m = res["act.pressure"], res["act.volume"], res["act.mass"]
    m_dot = RHO0 * Q
    assert p[-1] - PA > 15e3                                   # a real extension (about 14 %)
    np.testing.assert_allclose(vol, V0 * (1.0 + (p - PA) / E_mod), rtol=1e-9)
    np.testing.assert_allclose(m, PA * V0 / (R * T0) + m_dot * res.time, rtol=10 * rtol)
    work = PA * (vol - V0) + E_mod * (vol - V0) ** 2 / (2 * V0)
    energy_in = CV_AIR / R * (p * vol - PA * V0) + work
    supplied = CP_AIR * T0 * m_dot * res.time
    scale = CP_AIR * T0 * m_dot * res.time[-1]
    assert np.abs(energy_in - supplied).max() < 20 * rtol * scale
    # the p dV work is a real share of the enthalpy supplied (not a vanishing term)
    assert work[-1] > 0.1 * supplied[-1]
    np.testing.assert_allclose(res["act.temperature"], p * vol / (m * R), rtol=1e-12)


@pytest.mark.parametrize("gauge", [0.0, 8e3, 15e3, 30e3], ids=["0kPa", "8kPa", "15kPa", "30kPa"])
def test_energy_actuator_volume_rate_is_the_law_derivative_times_the_pressure_rate(gauge):
    # The energy row is linear in p': its coefficient is (c_v/R) V + (c_p/R) p V0 d eps/dp, with
    # d eps/dp the symbolic derivative of the tanh law; against a central difference of the law
    # (step 1 Pa: truncation about eps_ppp h^2 / 6, far below rel 1e-6)
    from cosim.components.actuator import ActuatorChamber, tanh_extension
    act = ActuatorChamber("act", ActuatorChamber.Params(thermal="energy"))
    alloc = Allocator()
    row = E.as_expr(act.equations(Symbols(act, alloc)).rows[1].expr)
    p, eps, volume = PA + gauge, 0.1, 10e-6 * 1.1
    leaves = {**alloc.leaves(), ("var", "act.pressure"): p, ("var", "act.mass"): p * volume / (R * T0),
              ("var", "act.extension"): eps, ("der", "act.mass"): 0.0,
              ("in", "act.enthalpy_flow_in"): 0.0, ("in", "act.enthalpy_flow_out"): 0.0}
    at = lambda rate: E.evaluate(row, {**leaves, ("der", "act.pressure"): rate})  # noqa: E731
    coefficient = at(1.0) - at(0.0)
    law = lambda g: tanh_extension(g, 0.34, 15e3, 7e3)  # noqa: E731
    slope = (law(gauge + 1.0) - law(gauge - 1.0)) / 2.0
    expected = CV_AIR / R * volume + CP_AIR / R * p * 10e-6 * slope
    assert coefficient == pytest.approx(expected, rel=1e-6)


# -- the [environment] table ---------------------------------------------------------------------

ENV_SCENE = (scenes._head("environment", 1.0, 0.1, 1e-6, "native")
             + "{environment}"
             + scenes._component("pump", "pump").replace("params = {  }", "params = { {pump} }")
             + scenes._component("actuator", "actuator_chamber")
             + scenes._component("atmosphere", "atmosphere").replace("params = {  }", "params = { {atmosphere} }")
             + _connections(("pump.mass_flow", "actuator.mass_flow_in")))


def env_scene(environment="", pump="", atmosphere=""):
    return (ENV_SCENE.replace("{environment}", f"[environment]\n{environment}\n\n" if environment else "")
            .replace("{pump}", pump).replace("{atmosphere}", atmosphere))


def test_environment_table_sets_every_components_ambient_state():
    sc = loads(env_scene('pressure = "95 kPa"\ntemperature = "30 degC"'))
    assert sc.environment == Environment(pressure=95e3, temperature=303.15)
    comps = {c.name: c for c in sc.components}
    assert all(c.environment == sc.environment for c in sc.components)
    act = comps["actuator"]
    assert act.given_params.ambient_pressure is None            # left to the environment ...
    assert act.environment_fields == {"ambient_pressure", "initial_pressure", "temperature", "wall_temperature"}
    assert act.params.ambient_pressure == 95e3 and act.params.initial_pressure == 95e3   # ... resolved
    assert act.params.temperature == 303.15
    assert act.initial()["pressure"] == 95e3 and act.initial()["extension"] == 0.0   # starts vented
    assert comps["atmosphere"].params.pressure == 95e3
    assert comps["pump"].params.temperature == 303.15
    # ... into the component's own runtime slot, so a value given later changes no equation
    alloc = Allocator()
    s = Symbols(act, alloc)
    gauge = act.equations(s).outputs["gauge_pressure"]
    assert gauge is E.as_expr(s.z.pressure - s.p.ambient_pressure)
    assert alloc.values[alloc.labels.index("actuator.ambient_pressure")] == 95e3


def test_environment_defaults_to_the_standard_atmosphere():
    sc = loads(env_scene())
    assert sc.environment == Environment(pressure=101325.0, temperature=293.15)


@pytest.mark.parametrize("table, key, message", [
    ('pressure = "20 kPa"', "environment.pressure", "outside the plausible range 50-200 kPa"),
    ('pressure = "3 bar"', "environment.pressure", "outside the plausible range"),
    ('pressure = "20 degC"', "environment.pressure", "expected a quantity in Pa"),
    ('temperature = "150 degC"', "environment.temperature", "outside the plausible range 200-400 K"),
    ('temperature = "20 delta_degC"', "environment.temperature", "temperature difference"),
    ('temperature = "293 delta_degC"', "environment.temperature", "temperature difference"),
    ('temperature = "5 kPa"', "environment.temperature", "expected a quantity in K"),
    ('humidity = 0.5', "environment.humidity", "unknown key"),
], ids=["low-pressure", "high-pressure", "pressure-unit", "hot", "delta", "delta-in-range", "temperature-unit",
        "unknown"])
def test_environment_values_are_validated(table, key, message):
    with pytest.raises(SceneError) as info:
        loads(env_scene(table))
    problems = dict(info.value.problems)
    assert key in problems and message in problems[key], problems


def test_component_ambient_value_disagreeing_with_the_environment_warns():
    with pytest.warns(UserWarning, match=r"components\.pump\.params\.ambient_pressure = 100000 Pa disagrees "
                                         r"with environment\.pressure = 95000 Pa"):
        sc = loads(env_scene('pressure = "95 kPa"', pump='ambient_pressure = "100 kPa"'))
    pump = {c.name: c for c in sc.components}["pump"]
    assert pump.params.ambient_pressure == 100e3                # the component keeps its own value
    assert "ambient_pressure" not in pump.environment_fields
    with pytest.warns(UserWarning, match=r"components\.atmosphere\.params\.temperature = 298\.15 K disagrees "
                                         r"with environment\.temperature = 293\.15 K"):
        loads(env_scene(atmosphere='temperature = "25 degC"'))


def test_component_ambient_value_agreeing_with_the_environment_is_silent():
    # the suite turns warnings into errors: loading proves there is none
    sc = loads(env_scene('pressure = "95 kPa"', pump='ambient_pressure = "95000 Pa"',
                         atmosphere='pressure = "0.95 bar", temperature = "20 degC"'))
    assert {c.name: c for c in sc.components}["pump"].params.ambient_pressure == 95e3


def test_environment_pressure_is_the_zero_of_the_gauge_in_a_solve():
    # at 90 kPa ambient the actuator starts vented at 90 kPa: zero gauge pressure, zero extension
    res = cosim.run(loads(env_scene('pressure = "90 kPa"')))
    # (IDACalcIC may move the algebraic pressure within its Newton tolerance: rel 1e-9)
    assert float(res["actuator.pressure"][0]) == pytest.approx(90e3, rel=1e-9)
    assert float(res["actuator.gauge_pressure"][0]) == pytest.approx(0.0, abs=1e-4)
    assert float(res["actuator.extension"][0]) == pytest.approx(0.0, abs=1e-9)
    assert float(res["atmosphere.pressure"][0]) == 90e3

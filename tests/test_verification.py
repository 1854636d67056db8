"""Verification through the real IDA solve: closed forms, quadratures, conservation.

Accuracy is judged against the solver's own tolerances (SciPy test_ivp convention):
max |(y - y_true) / (atol + rtol |y_true|)| < 5, with atol = rtol * nominal (1e5 Pa for
pressures). Quadratures use scipy.integrate.quad at epsrel 1e-13, far below the tolerances.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

import cosim
from cosim.analysis.oscillation import cycle_metrics
from cosim.core.errors import SolverError
from cosim.io.scene import loads
from cosim.components.gas import GAS_CONSTANT_AIR as R, P_ATMOSPHERE as PA, T_REFERENCE as T, orifice_mass_flow

import scenes

BACKENDS = ["native", "reference"]
P_NOMINAL = 1e5  # Pa, the chambers' pressure nominal (atol = rtol * nominal)


def series(result, name):
    return result[name]


def solve(text, backend):
    return cosim.run(loads(text), backend=backend)


def integral(f, a, b, points=()):
    inside = [p for p in points if min(a, b) < p < max(a, b)] or None
    return quad(f, a, b, epsabs=0.0, epsrel=1e-13, limit=400, points=inside)[0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_choked_filling_is_linear_in_time(backend):
    # Choked ISO 6358 flow (p_tank / p_supply <= b) is m_dot = C rho0 p_supply, constant, so an
    # isothermal rigid tank fills linearly: p = p0 + R T C rho0 p_s t / V.
    rtol, C, V, ps = 1e-8, 1e-9, 1e-4, PA + 500e3
    res = solve(scenes.filling(supply_gauge=500e3, conductance=C, volume=V, duration=0.2, interval=0.002,
                               rtol=rtol), backend)
    p = series(res, "tank.pressure")
    assert p[-1] < 0.4 * ps  # stayed choked throughout
    p_true = PA + R * T * C * 1.185 * ps / V * res.time
    err = (p - p_true) / (rtol * P_NOMINAL + rtol * np.abs(p_true))
    assert np.abs(err).max() < 5


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("rtol", [1e-6, 1e-8], ids=["rtol1e-6", "rtol1e-8"])
def test_isothermal_filling_follows_the_quadrature(backend, rtol):
    # dp/dt = R T m_dot(p) / V, so the time to reach p is t(p) = int_p0^p V / (R T m_dot) dp'.
    # Each output (t_k, p_k) is checked by the time the quadrature gives for p_k, converted back
    # to a pressure error with the local slope: dp = f(p_k) (t(p_k) - t_k).
    C, V, ps = 4.5e-11, 10e-6, PA + 40e3
    res = solve(scenes.filling(supply_gauge=40e3, conductance=C, volume=V, duration=3.0, interval=0.01,
                               rtol=rtol), backend)
    p = series(res, "tank.pressure")
    keep = p < PA + 0.97 * 40e3  # the tail approaches p_s asymptotically: the quadrature is singular
    t, p = res.time[keep], p[keep]
    assert len(t) > 50 and p.max() > 0.999 * 0.97 * 40e3 + PA - 50  # crossed choked, subsonic regimes

    def f(x):
        return R * T * orifice_mass_flow(ps, x, C, 0.4, 0.999) / V
    t_q = np.array([integral(lambda x: 1.0 / f(x), PA, pk, points=(0.4 * ps,)) for pk in p])
    dp = np.array([f(pk) for pk in p]) * (t_q - t)
    assert np.abs(dp / (rtol * P_NOMINAL + rtol * p)).max() < 5


@pytest.mark.parametrize("backend", BACKENDS)
def test_isothermal_venting_follows_the_quadrature(backend):
    rtol, C, V, p0 = 1e-8, 2e-10, 10e-6, PA + 60e3
    res = solve(scenes.venting(initial_pressure=p0, conductance=C, volume=V, duration=0.3, interval=0.002,
                               rtol=rtol), backend)
    p = series(res, "tank.pressure")
    keep = p > PA + 500.0  # the laminar tail is exponential; stop before the quadrature is singular
    t, p = res.time[keep], p[keep]

    def f(x):
        return -R * T * orifice_mass_flow(x, PA, C, 0.4, 0.999) / V
    t_q = np.array([integral(lambda x: 1.0 / f(x), p0, pk) for pk in p])
    dp = np.array([f(pk) for pk in p]) * (t_q - t)
    assert np.abs(dp / (rtol * P_NOMINAL + rtol * p)).max() < 5


def _oscillator_quadratures(ps=PA + 40e3, V=10e-6, c_in=4.5e-11, c_v=2e-10, pc=PA + 25e3, pr=PA + 12e3):
    def fill(p):
        return R * T / V * orifice_mass_flow(ps, p, c_in, 0.4, 0.999)

    def vent(p):
        return R * T / V * (orifice_mass_flow(ps, p, c_in, 0.4, 0.999) - orifice_mass_flow(p, PA, c_v, 0.4, 0.999))
    first = integral(lambda p: 1.0 / fill(p), PA, pc, points=(0.4 * ps,))
    rise = integral(lambda p: 1.0 / fill(p), pr, pc)
    fall = integral(lambda p: -1.0 / vent(p), pr, pc)
    return first, rise, fall, fill(pc), vent(pr)


@pytest.mark.parametrize("backend", BACKENDS)
def test_hysteresis_oscillator_period_is_the_sum_of_two_quadratures(backend):
    # A rigid chamber with the switch valve: it fills from P_r to P_c with the valve closed and
    # vents from P_c to P_r with it open, so rise and fall times are two quadratures, and every
    # event time follows from them. Event-time errors are judged as pressure errors through the
    # slope at the threshold (an event time is off by dp / p_dot when the state is off by dp).
    rtol = 1e-8
    first, rise, fall, slope_c, slope_r = _oscillator_quadratures()
    res = solve(scenes.rigid_oscillator(rtol=rtol, duration=10.0), backend)
    t_ev, names = np.array(res.event_time), np.array(res.event_name)
    opens, closes = t_ev[names == "snap_open"], t_ev[names == "snap_close"]
    assert len(opens) >= 20 and np.all(t_ev[1:] > t_ev[:-1])
    assert list(names[:4]) == ["snap_open", "snap_close", "snap_open", "snap_close"]
    atol_c, atol_r = rtol * P_NOMINAL + rtol * (PA + 25e3), rtol * P_NOMINAL + rtol * (PA + 12e3)
    assert abs(opens[0] - first) * slope_c / atol_c < 5
    rises = opens[1:] - closes[: len(opens) - 1]
    falls = closes - opens[: len(closes)]
    assert np.abs(rises - rise).max() * slope_c / atol_c < 10
    assert np.abs(falls - fall).max() * abs(slope_r) / atol_r < 10
    period = np.diff(opens).mean()
    assert period == pytest.approx(rise + fall, rel=100 * rtol)
    # predicted event times from the quadratures alone
    k = np.arange(len(opens))
    assert np.abs(opens - (first + k * (rise + fall))).max() < 1e-5
    assert res.attrs["stats"]["reinits"] == len(t_ev)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("scene_name, fidelity", [("oscillator", "switch"), ("oscillator_benchmark", "switch"),
                                                  ("oscillator_benchmark", "membrane")],
                         ids=["pump-switch", "source-switch", "source-membrane"])
def test_air_mass_is_conserved(backend, scene_name, fidelity):
    # Integrated flows (the sources' and the atmosphere's mass counters) equal the change of
    # the air mass in the actuator, to the solver tolerance of the masses (atol = rtol * nominal).
    from cosim.io.scene import bundled, load
    sc = load(bundled(scene_name), {"experiment": {"duration": 12.0},
                                    "components": {"valve": {"params": {"fidelity": fidelity}}}})
    res = cosim.run(sc, backend=backend)
    m = series(res, "actuator.mass")
    supplied = series(res, "pump.mass_supplied" if scene_name == "oscillator" else "supply.mass_supplied")
    vented = series(res, "atmosphere.mass_received")
    assert vented[-1] > 0.5 * supplied[-1] > 0  # several cycles of real through-flow
    imbalance = (m - m[0]) - (supplied - vented)
    rtol = sc.solver.rtol
    assert np.abs(imbalance).max() < 5 * rtol * (m.max() + supplied[-1])


@pytest.mark.parametrize("backend", BACKENDS)
def test_actuator_gas_law_holds_at_every_output(backend):
    res = solve(cosim.io.scene.bundled("oscillator").read_text(), backend)
    p, m, vol = (series(res, n) for n in ("actuator.pressure", "actuator.mass", "actuator.volume"))
    # isothermal: p V = m R T (residual row of the DAE, satisfied to the Newton tolerance)
    assert np.abs(p * vol - m * R * T).max() / (PA * 13e-6) < 1e-6
    trough = series(res, "actuator.gauge_pressure")[res.time > 10].min()
    assert trough == pytest.approx(12e3, abs=5.0)  # the switch valve resets at P_r = 12 kPa


def _membrane_overshoot(ramp_time, backend):
    res = solve(scenes.valve_on_ramp(ramp_time=ramp_time, fidelity="membrane"), backend)
    t_ev, names = np.array(res.event_time), np.array(res.event_name)
    pg = np.interp(t_ev, [0, ramp_time, 2 * ramp_time], [0, 30e3, 0])
    return pg[names == "snap_open"][0] - 25e3, 12e3 - pg[names == "snap_close"][0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_switch_valve_snaps_exactly_at_its_thresholds(backend):
    ramp = 10.0
    res = solve(scenes.valve_on_ramp(ramp_time=ramp, fidelity="switch"), backend)
    valve = np.array(res.event_component) == "valve"       # (the source logs its table breakpoints too)
    t_ev, names = np.array(res.event_time)[valve], list(np.array(res.event_name)[valve])
    assert names == ["snap_open", "snap_close"]
    # the prescribed ramp crosses 25 kPa at t = 25/30 T and 12 kPa on the way down at (2 - 12/30) T
    assert t_ev == pytest.approx([25 / 30 * ramp, (2 - 12 / 30) * ramp], rel=1e-8)


@pytest.mark.parametrize("backend", BACKENDS)
def test_membrane_thresholds_converge_to_snap_and_reset_pressures_on_slow_ramps(backend):
    # The membrane's folds sit at P_c and P_r; a ramp passes a saddle-node fold with a delay, so the
    # pressure at the snap overshoots by an amount that scales as (ramp rate)^(2/3) and vanishes
    # for slow ramps. Ramps of 30 kPa in 1, 10 and 100 s.
    over = np.array([_membrane_overshoot(T_ramp, backend) for T_ramp in (1.0, 10.0, 100.0)])
    assert np.all(over > 0)                         # the snap always lags the fold
    assert over[-1].max() < 0.005 * (25e3 - 12e3)   # within 0.5 % of the hysteresis gap at 0.3 kPa/s
    ratios = over[:-1] / over[1:]                    # tenfold slower ramp -> 10^(2/3) = 4.64 smaller
    assert ratios == pytest.approx(np.full_like(ratios, 10 ** (2 / 3)), rel=0.08)


@pytest.mark.parametrize("backend", BACKENDS)
def test_chatter_warns_then_stops_naming_component_and_time(backend):
    # A 1 Pa hysteresis gap on a tiny chamber with a wide vent: the valve flips every few us.
    text = scenes.rigid_oscillator(snap=20e3, reset=20e3 - 1.0, volume=1e-7, vent=1e-8, inlet=1e-9,
                                   duration=1.0, interval=0.01, rtol=1e-6,
                                   extra_solver="chatter_window = 1e-3\nchatter_warn = 10\nchatter_max = 40\n")
    with pytest.warns(RuntimeWarning, match="chatter: component 'valve'"):
        with pytest.raises(SolverError) as info:
            solve(text, backend)
    err = info.value
    assert err.component == "valve" and err.time is not None and 0 < err.time < 1.0
    assert "chatter" in str(err) and "valve" in str(err) and "t =" in str(err)
    assert err.partial is not None and len(err.partial.event_time) >= 40


@pytest.mark.parametrize("backend", BACKENDS)
def test_solver_failure_names_component_time_and_keeps_partial_results(backend):
    # Too few steps allowed per output interval: IDA stops (IDA_TOO_MUCH_WORK) part-way.
    text = scenes.rigid_oscillator(duration=10.0, interval=2.0, extra_solver="max_num_steps = 30\n")
    with pytest.raises(SolverError) as info:
        solve(text, backend)
    err = info.value
    assert err.component in {"tank", "valve", "supply", "atmosphere"} and err.time is not None
    assert "t = " in str(err) and err.component in str(err)
    assert err.partial is not None and len(err.partial.time) >= 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_polytropic_choked_filling_follows_the_closed_form(backend):
    # With constant (choked) inflow the density rises linearly, rho = rho0 + m_dot t / V, and the
    # polytropic closure p/rho^n = const gives p = p_ref (rho / rho_ref)^n (n = 1.4, adiabatic).
    rtol, C, V, ps, n = 1e-8, 1e-9, 1e-4, PA + 500e3, 1.4
    text = scenes.filling(supply_gauge=500e3, conductance=C, volume=V, duration=0.1, interval=0.002, rtol=rtol)
    text = text.replace('type = "chamber"\nparams = { ', f'type = "chamber"\nparams = {{ polytropic_index = {n}, ')
    res = solve(text, backend)
    p = series(res, "tank.pressure")
    assert p[-1] < 0.4 * ps
    rho_ref = PA / (R * T)
    rho = rho_ref + C * 1.185 * ps / V * res.time
    p_true = PA * (rho / rho_ref) ** n
    assert np.abs((p - p_true) / (rtol * P_NOMINAL + rtol * p_true)).max() < 5
    temperature = series(res, "tank.temperature")   # T = T_ref (p/p_ref)^((n-1)/n): compression heats
    np.testing.assert_allclose(temperature, T * (p / PA) ** ((n - 1) / n), rtol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_elastic_actuator_choked_filling_follows_the_closed_form(backend):
    # A linear table law eps = p_g / E (two knots: PCHIP is then exactly linear) makes the volume
    # V = V0 (1 + p_g/E); with constant inflow m = m0 + m_dot t = p V / (R T), a quadratic in p.
    rtol, C, V0, E, ps = 1e-8, 1e-9, 1e-5, 130e3, PA + 500e3
    text = (scenes._head("elastic", 0.02, 0.0005, rtol, backend)
            + scenes._component("supply", "pressure_source", gauge_pressure=500e3)
            + scenes._component("inlet", "orifice", conductance=C)
            + scenes._component("act", "actuator_chamber", rest_volume=V0, extension_law="table",
                                table_pressure=[0.0, 100e3], table_extension=[0.0, 100e3 / E])
            + scenes._connections([("supply.pressure", "inlet.p_a"), ("act.pressure", "inlet.p_b"),
                                   ("inlet.mass_flow", "act.mass_flow_in")]))
    res = solve(text, backend)
    p = series(res, "act.pressure")
    assert p[-1] < 0.4 * ps and p[-1] - PA > 50e3  # choked throughout, large extension
    m = V0 * PA / (R * T) + C * 1.185 * ps * res.time
    a, b = V0 / E, V0 * (1.0 - PA / E)
    p_true = (-b + np.sqrt(b * b + 4.0 * a * m * R * T)) / (2.0 * a)
    assert np.abs((p - p_true) / (rtol * P_NOMINAL + rtol * p_true)).max() < 5
    np.testing.assert_allclose(series(res, "act.extension"), (p - PA) / E, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("case, change, expected", [
    ("stuck-open", dict(vent=2e-12), "stuck open"),            # vent far too narrow for the supply
    ("stalled-closed", dict(valve_extra={"closed_conductance": 6e-11}), "stalled closed"),  # a leaky seal
    ("slow-but-moving", dict(supply_gauge=25.5e3, snap=25.4e3), None),
], ids=["stuck-open", "stalled-closed", "slow-but-moving"])
def test_a_stalled_oscillator_is_diagnosed_not_silent(case, change, expected):
    text = scenes.rigid_oscillator(duration=30.0, interval=0.05, rtol=1e-6, **change)
    if expected:
        with pytest.warns(RuntimeWarning, match=f"component 'valve': {expected}"):
            solve(text, "native")
    else:
        # the supply is barely above P_c: filling is slow, but the valve still cycles: no warning
        res = solve(text, "native")
        assert len(res.event_time) >= 2


def test_membrane_tends_to_the_switch_as_it_stiffens():
    # The membrane's extra period is its saddle-node passage delay at the two folds; at a given
    # pressure rate that delay shrinks as omega^(-2/3) (time scale of the fold ~ (rate K / omega^2)^(1/3)
    # over the rate), so ten times the natural frequency divides the excess period by 10^(2/3) = 4.64.
    def period(fidelity, hz=100.0):
        sc = load_benchmark(fidelity, hz)
        m = cycle_metrics(cosim.run(sc), "valve", "actuator.gauge_pressure")
        return m.period
    t_switch = period("switch")
    excess = np.array([period("membrane", hz) - t_switch for hz in (1e3, 1e4, 1e5)])
    assert np.all(excess > 0)
    assert excess[:-1] / excess[1:] == pytest.approx([10 ** (2 / 3)] * 2, rel=0.05)
    assert excess[-1] < 2e-3 * t_switch


def load_benchmark(fidelity, hz):
    from cosim.io.scene import bundled, load
    return load(bundled("oscillator_benchmark"), {
        "experiment": {"duration": 12.0},
        "components": {"valve": {"params": {"fidelity": fidelity, "natural_frequency": 2 * np.pi * hz}}}})


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("v1, v2", [(1e-5, 1e-5), (1e-5, 4e-5)], ids=["equal", "unequal"])
def test_linear_leak_pressure_difference_decays_exponentially(backend, v1, v2):
    # Isothermal ideal gas, m_dot = G (p1 - p2) => d(dp)/dt = -dp / tau, tau = V1 V2 / (G R T (V1 + V2))
    # (the structure of Cantera's test_reactor.py::test_valve2); total mass is conserved.
    rtol, G = 1e-8, 1e-10
    text = (scenes._head("two_chambers", 3.0, 0.01, rtol, backend)
            + scenes._component("one", "chamber", volume=v1, initial_pressure=3e5)
            + scenes._component("two", "chamber", volume=v2, initial_pressure=1e5)
            + scenes._component("leak", "leak", conductance=G)
            + scenes._connections([("one.pressure", "leak.p_a"), ("two.pressure", "leak.p_b"),
                                   ("leak.mass_flow", "one.mass_flow_out"), ("leak.mass_flow", "two.mass_flow_in")]))
    res = solve(text, backend)
    tau = v1 * v2 / (G * R * T * (v1 + v2))
    p_eq = (v1 * 3e5 + v2 * 1e5) / (v1 + v2)      # mass conservation (isothermal)
    decay = np.exp(-res.time / tau)
    assert res.time[-1] > 2 * tau
    for name, p0 in (("one.pressure", 3e5), ("two.pressure", 1e5)):
        p, p_true = series(res, name), p_eq + (p0 - p_eq) * decay
        assert np.abs((p - p_true) / (rtol * P_NOMINAL + rtol * p_true)).max() < 5, name
    total = series(res, "one.mass") + series(res, "two.mass")
    assert np.abs(total - total[0]).max() < rtol * total[0]

"""Components: the protocol contract over the registry, and reference values of the physics."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from cosim.compiler import assembly
from cosim.core import units
from cosim.core import expr as E
from cosim.compiler.assembly import Connection
from cosim.core.component import Environment, Symbols, param_fields
from cosim.core.registry import COMPONENTS, prepare
from cosim.components.actuator import ActuatorChamber, piecewise_cubic, pchip_coefficients, tanh_extension
from cosim.components.gas import (GAS_CONSTANT_AIR, RHO_REFERENCE, T_REFERENCE, iso6358_flow_function,
                            iso6358_mass_flow, orifice_mass_flow, polytropic_density,
                            polytropic_temperature)
from cosim.components.sources import Atmosphere, Pump, piecewise_linear
from cosim.components.valve import FOLD, BistableValve, BistableValveParams

TYPES = sorted(COMPONENTS)

# -- contract over the registry -----------------------------------------------------------

FIELDS = [(t, f.name) for t in TYPES for f in param_fields(COMPONENTS[t].Params)]


def _field(type_name, name):
    return next(f for f in param_fields(COMPONENTS[type_name].Params) if f.name == name)


@pytest.mark.parametrize("type_name, name", FIELDS, ids=[f"{t}.{n}" for t, n in FIELDS])
def test_every_parameter_has_unit_doc_and_source(type_name, name):
    meta = _field(type_name, name).metadata
    assert "unit" in meta
    units.check_unit(meta["unit"])           # raises UnitProblem if pint cannot read it
    assert meta["doc"].strip()
    assert meta["source"].strip()


@pytest.mark.parametrize("type_name", TYPES, ids=TYPES)
def test_instantiates_with_defaults_and_passes_its_own_checks(type_name):
    cls = COMPONENTS[type_name]
    comp = cls("dut")
    assert comp.type_name == type_name
    assert dataclasses.is_dataclass(comp.params)
    with pytest.raises(dataclasses.FrozenInstanceError):
        comp.params.__setattr__(param_fields(cls.Params)[0].name, 0.0)
    assert comp.check() == []


@pytest.mark.parametrize("type_name", TYPES, ids=TYPES)
def test_declared_units_parse(type_name):
    comp = COMPONENTS[type_name]("dut")
    for var in (*comp.states, *comp.algebraics, *comp.outputs, *comp.inputs):
        units.check_unit(var.unit)
    for var in (*comp.states, *comp.algebraics):
        assert comp.nominal(var.name) > 0


# types plus the variants whose declarations depend on parameters
VARIANTS = {t: (t, {}) for t in TYPES}
VARIANTS.update({
    "bistable_valve-membrane": ("bistable_valve", {"fidelity": "membrane"}),
    "actuator_chamber-table": ("actuator_chamber", {"extension_law": "table",
                                                    "table_pressure": (0.0, 5e3, 1e4, 2e4, 3e4),
                                                    "table_extension": (0.0, 0.02, 0.08, 0.25, 0.30)}),
    "chamber-adiabatic": ("chamber", {"polytropic_index": 1.4, "initial_pressure": 1.5e5}),
    "pump-stall": ("pump", {"stall_pressure": 50e3}),
    "prescribed_pressure-3pt": ("prescribed_pressure", {"times": (0.0, 1.0, 2.0),
                                                        "gauge_pressures": (0.0, 3e4, 1e4)}),
    "chamber-own-ambient": ("chamber", {"ambient_pressure": 1e5, "temperature": 300.0, "initial_pressure": 1.2e5}),
    "chamber-energy": ("chamber", {"thermal": "energy", "heat_transfer": 0.05, "initial_pressure": 1.3e5}),
    "actuator_chamber-energy": ("actuator_chamber", {"thermal": "energy", "heat_transfer": 0.02}),
    "actuator_chamber-table-energy": ("actuator_chamber", {"thermal": "energy", "extension_law": "table",
                                                           "table_pressure": (0.0, 5e3, 1e4, 2e4, 3e4),
                                                           "table_extension": (0.0, 0.02, 0.08, 0.25, 0.30),
                                                           "initial_pressure": 101325.0 + 7e3}),
})


def make(variant):
    type_name, overrides = VARIANTS[variant]
    cls = COMPONENTS[type_name]
    return prepare(cls("dut", cls.Params(**overrides)))   # what the application computes for it (the body's statics)


def minimal_system(comp):
    """The component alone, each required input wired to an atmosphere node's pressure."""
    node = Atmosphere("node")
    wires = [Connection("node.pressure", f"dut.{i.name}") for i in comp.inputs if i.default is None]
    return assembly.assemble([comp, node], wires)


class Allocator:
    """Runtime parameter slots as the assembly allocates them: a derived slot (an expression of
    earlier slots) holds its value, evaluated from the slots before it."""

    def __init__(self):
        self.values = []
        self.labels = []
        self.derived = {}

    def __call__(self, label, value, shared=False):
        if isinstance(value, E.Expr) and not value.is_number:
            self.derived[len(self.values)] = value
            value = E.evaluate(value, self.leaves())
        self.values.append(float(E.evaluate(value, {})))
        self.labels.append(label)
        return E.symbol("p", len(self.values) - 1)

    def rebound(self, user_values):
        """The slot values for new user values (a list over all slots; derived slots ignored):
        the derived slots re-evaluated in order, as System.bind does."""
        values = list(user_values)
        for slot, expr in sorted(self.derived.items()):
            values[slot] = E.evaluate(expr, {("p", k): v for k, v in enumerate(values[:slot])})
        return values

    def leaves(self):
        return {("p", k): v for k, v in enumerate(self.values)}


@pytest.mark.parametrize("variant", list(VARIANTS), ids=list(VARIANTS))
def test_equations_have_one_row_per_state_and_algebraic(variant):
    comp = make(variant)
    assert comp.check() == []
    expected = len(comp.states) + len(comp.algebraics)
    alloc = Allocator()
    eqs = comp.equations(Symbols(comp, alloc))
    assert len(eqs.rows) == expected
    # row nominals are numbers or expressions of runtime parameters only, and positive
    assert all(E.symbols_of([E.as_expr(r.nominal)]) == E.symbols_of([E.as_expr(r.nominal)], ("p",))
               for r in eqs.rows)
    assert all(E.evaluate(E.as_expr(r.nominal), alloc.leaves()) > 0 for r in eqs.rows)
    assert set(eqs.outputs) == {v.name for v in comp.outputs}
    assert {e.name for e in comp.events} <= set(eqs.events)

    system = minimal_system(comp)
    assert system.row_component.count("dut") == expected
    assert len(system.functions.residuals) == system.n == expected + 1     # + the node's counter
    for var in (*system.variables, *system.outputs):
        units.check_unit(var.unit)


def _perturbed(params, factor=1.001):
    """Every numeric value (and tuple entry) of ``params`` moved by about 0.1 %, inside its bounds
    and keeping tables increasing; zeros become small positive values; strings, booleans and
    infinities (structural or limits) are kept."""
    changes = {}
    for f in param_fields(type(params)):
        value, meta = getattr(params, f.name), f.metadata
        if isinstance(value, (bool, str)) or value is None or meta.get("structural"):
            continue

        def move(x, zero):
            if x == 0.0:
                return zero
            if not math.isfinite(x):
                return x
            up = x * factor
            return x / factor if meta["maximum"] is not None and up > meta["maximum"] else up
        if isinstance(value, tuple):
            if value:
                changes[f.name] = tuple(move(x, 1e-3 * max(abs(v) for v in value) or 1e-12) for x in value)
        else:
            changes[f.name] = move(value, 1e-12)
    return dataclasses.replace(params, **changes)


def _graph(comp, alloc):
    eqs = comp.equations(Symbols(comp, alloc))
    nodes = [E.as_expr(r.expr) for r in eqs.rows] + [E.as_expr(r.nominal) for r in eqs.rows]
    nodes += [E.as_expr(eqs.outputs[k]) for k in sorted(eqs.outputs)]
    nodes += [E.as_expr(eqs.events[k]) for k in sorted(eqs.events)]
    return nodes


@pytest.mark.parametrize("variant", list(VARIANTS), ids=list(VARIANTS))
def test_equations_do_not_depend_on_parameter_values(variant):
    # "Typed parameters and cheap reruns": every numeric parameter (and the environment) acts at
    # run time, so the equations built for other values are the *same* expression graph (interned
    # nodes: identical objects), with the same slots; only the parameter vector differs, and the
    # derived slots re-evaluated from the new user values give the new vector (what bind does).
    type_name, overrides = VARIANTS[variant]
    cls = COMPONENTS[type_name]
    a = prepare(cls("dut", cls.Params(**overrides)))
    b = prepare(cls("dut", _perturbed(a.params), Environment(pressure=101325.0 * 1.001, temperature=293.15 * 1.001)))
    assert b.check() == []
    alloc_a, alloc_b = Allocator(), Allocator()
    graph_a, graph_b = _graph(a, alloc_a), _graph(b, alloc_b)
    assert alloc_a.labels == alloc_b.labels
    assert all(x is y for x, y in zip(graph_a, graph_b)) and len(graph_a) == len(graph_b)
    # every user slot changed (nothing left at its old value by accident), except kept limits (inf)
    users = [k for k in range(len(alloc_a.values)) if k not in alloc_a.derived]
    # a slot that is not derived must be a user value: a parameter field, a tuple entry or the
    # environment (a number computed in Python from parameters would be a stale copy after bind)
    fields = {f.name for f in param_fields(cls.Params)}
    assert all(alloc_a.labels[k].startswith("environment.")
               or alloc_a.labels[k].split(".", 1)[1].split("[")[0] in fields for k in users), \
        [alloc_a.labels[k] for k in users]
    assert all(alloc_a.values[k] != alloc_b.values[k] or math.isinf(alloc_a.values[k]) for k in users)
    np.testing.assert_allclose(alloc_a.rebound(alloc_b.values), alloc_b.values, rtol=1e-15, atol=0.0)


@pytest.mark.parametrize("variant", list(VARIANTS), ids=list(VARIANTS))
def test_residual_is_finite_at_the_initial_guess_and_algebraic_rows_vanish(variant):
    # initial() is a consistent point: the algebraic rows (gas law, extension law) are zero at it,
    # up to the round-off of rows scaled to O(1) (1e-12 is ~1e4 ulp, far below a real mismatch).
    system = minimal_system(make(variant))
    model = system.python_model()
    res = np.zeros(system.n)
    model["residual"](0.0, system.z0.copy(), np.zeros(system.n), res, [int(m) for m in system.mode0])
    assert np.all(np.isfinite(res))
    np.testing.assert_allclose(res[system.algebraic_idx], 0.0, atol=1e-12)
    outputs = model["outputs"](0.0, system.z0.copy(), np.zeros(system.n), [int(m) for m in system.mode0],
                               [1] * len(system.outputs))
    assert np.all(np.isfinite(outputs))


# -- gas.py: ISO 6358 flow --------------------------------------------------------------------

B, RL = 0.4, 0.999           # ISO 6358 critical ratio of the defaults, laminar_ratio (docs/design.md §3)
PHI_L = math.sqrt(1.0 - ((RL - B) / (1.0 - B)) ** 2)


def test_choked_flow_reference_value():
    # ISO 6358-1 choked flow q_m = C rho0 p_up sqrt(T0/T_up) (r = 1/6 < b): C = 1e-9 m^3/(s Pa),
    # p_up = 6 bar, p_down = 1 bar -> 1.185e-9 * 6e5 = 7.11e-4 kg/s (rounding only: rel 1e-14)
    assert iso6358_mass_flow(6e5, 1e5, 1e-9, B) == pytest.approx(1.185e-9 * 6e5, rel=1e-14)
    assert iso6358_mass_flow(6e5, 1e5, 1e-9, B) == pytest.approx(7.11e-4, rel=1e-14)
    # sqrt(T0/T_up): four times the reference temperature halves the flow (closed form)
    assert iso6358_mass_flow(6e5, 1e5, 1e-9, B, temperature_up=4 * T_REFERENCE) == \
        pytest.approx(0.5 * 7.11e-4, rel=1e-14)
    # choked flow does not depend on the downstream pressure
    assert iso6358_mass_flow(6e5, 2e5, 1e-9, B) == iso6358_mass_flow(6e5, 1e5, 1e-9, B)


@pytest.mark.parametrize("ratio, expected", [
    (0.0, 1.0), (0.2, 1.0), (B, 1.0), (0.7, math.sqrt(0.75)), (1.0, 0.0),
    (RL, PHI_L), (0.9995, PHI_L * 0.5),
], ids=["vacuum", "choked", "at-b", "subsonic-0.7", "no-drop", "at-laminar", "laminar-mid"])
def test_flow_function_values(ratio, expected):
    # closed forms of ISO 6358-1: 1 for r <= b, sqrt(1 - ((r-b)/(1-b))^2) above, and the linear
    # branch phi_l (1 - r)/(1 - r_l) above r_l (0.9995 is halfway to 1); rel 1e-12: round-off
    assert iso6358_flow_function(ratio, B, RL) == pytest.approx(expected, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("at", [B, RL], ids=["b", "laminar_ratio"])
@pytest.mark.parametrize("delta", [1e-6, 1e-9], ids=["1e-6", "1e-9"])
def test_flow_function_is_continuous(at, delta):
    # |phi(x + d) - phi(x - d)| <= 2 d L with L = 100 >= the largest slope of phi (57.7 on the
    # laminar branch): a jump of any size > 2e-4 (d = 1e-6) or 2e-7 (d = 1e-9) fails
    gap = abs(iso6358_flow_function(at + delta, B, RL) - iso6358_flow_function(at - delta, B, RL))
    assert gap <= 2 * delta * 100.0


def test_flow_function_decreases_on_the_subsonic_range():
    r = np.linspace(0.0, 1.0, 2001)
    phi = np.array([iso6358_flow_function(float(x), B, RL) for x in r])
    assert np.all(np.diff(phi) <= 0.0)
    assert phi[0] == 1.0 and phi[-1] == 0.0


PAIRS = [(6e5, 1e5), (1.3e5, 1.0e5), (1.0e5 + 50.0, 1.0e5), (2e5, 1.99e5)]


@pytest.mark.parametrize("p_a, p_b", PAIRS, ids=["choked", "subsonic", "laminar", "near-laminar"])
def test_orifice_flow_is_antisymmetric(p_a, p_b):
    forward = orifice_mass_flow(p_a, p_b, 2e-10, B, RL)
    assert forward > 0.0
    assert orifice_mass_flow(p_b, p_a, 2e-10, B, RL) == -forward
    assert forward == iso6358_mass_flow(p_a, p_b, 2e-10, B, RL)


def test_orifice_flow_is_smooth_through_zero_pressure_drop():
    # Below a drop of (1 - r_l) p = 100 Pa the flow is linear, q = C rho0 phi_l (p_a - p_b)/(1 - r_l)
    # on both sides (closed form), so value and slope are continuous through reversal. Slopes from
    # one-sided differences with 1 Pa steps; round-off in (1 - p_b/p_a) ~ 1e-11 -> rel 1e-6.
    c, p0 = 2e-10, 1.0e5
    q = lambda dp: orifice_mass_flow(p0 + dp, p0, c, B, RL)  # noqa: E731
    slope = c * RHO_REFERENCE * PHI_L / (1.0 - RL)
    assert q(0.0) == 0.0
    right = (q(2.0) - q(1.0)) / 1.0
    left = (q(-1.0) - q(-2.0)) / 1.0
    assert right == pytest.approx(slope, rel=1e-6)
    assert left == pytest.approx(slope, rel=1e-6)
    assert q(0.5) == pytest.approx(0.5 * slope, rel=1e-6)
    assert q(-0.5) == pytest.approx(-0.5 * slope, rel=1e-6)


def test_symbolic_orifice_flow_equals_the_float_function():
    pa, pb = E.symbol("y", 0), E.symbol("y", 1)
    flow = orifice_mass_flow(pa, pb, 2e-10, B, RL)
    for a, b in (*PAIRS, *[(b, a) for a, b in PAIRS], (1e5, 1e5)):
        assert E.evaluate(flow, {("y", 0): a, ("y", 1): b}) == orifice_mass_flow(a, b, 2e-10, B, RL)


# -- gas.py: polytropic law -----------------------------------------------------------------

@pytest.mark.parametrize("pressure", [5e4, 101325.0, 2.5e5], ids=["0.5bar", "atm", "2.5bar"])
def test_isothermal_density_is_ideal_gas(pressure):
    # n = 1: rho = p / (R T) exactly (ideal gas, R = 287.05 J/(kg K), docs/design.md §3)
    assert polytropic_density(pressure, 1.0, 101325.0, 300.0) == pressure / (GAS_CONSTANT_AIR * 300.0)
    assert polytropic_temperature(pressure, 1.0, 101325.0, 300.0) == 300.0


@pytest.mark.parametrize("ratio", [0.5, 2.0, 4.0], ids=["0.5", "2", "4"])
def test_adiabatic_density_follows_the_isentrope(ratio):
    # n = 1.4: rho/rho_ref = (p/p_ref)^(1/1.4) (e.g. 2^(1/1.4) = 1.6406707120152759), rho_ref = p_ref/(R T),
    # and T/T_ref = (p/p_ref)^(0.4/1.4); rel 1e-14 covers the pow round-off
    p_ref, t_ref = 101325.0, T_REFERENCE
    rho_ref = p_ref / (GAS_CONSTANT_AIR * t_ref)
    assert polytropic_density(p_ref, 1.4, p_ref, t_ref) == pytest.approx(rho_ref, rel=1e-15)
    assert polytropic_density(ratio * p_ref, 1.4, p_ref, t_ref) / rho_ref == \
        pytest.approx(ratio ** (1 / 1.4), rel=1e-14)
    assert polytropic_temperature(ratio * p_ref, 1.4, p_ref, t_ref) == \
        pytest.approx(t_ref * ratio ** (0.4 / 1.4), rel=1e-14)
    # ideal gas holds along the polytrope: p = rho R T
    assert ratio * p_ref == pytest.approx(polytropic_density(ratio * p_ref, 1.4, p_ref, t_ref) * GAS_CONSTANT_AIR
                                          * polytropic_temperature(ratio * p_ref, 1.4, p_ref, t_ref), rel=1e-14)
    assert 2.0 ** (1 / 1.4) == pytest.approx(1.6406707120152759, rel=1e-15)


# -- actuator.py: pressure-extension laws ------------------------------------------------------

EPS_MAX, P50, WIDTH = 0.34, 15e3, 7e3      # docs/performance.md §1 eps_max, P50, W


@pytest.mark.parametrize("gauge, expected, tol", [
    (0.0, 0.0, 1e-15),
    (12e3, 0.098, 5e-4),      # docs/performance.md §1 quotes 0.098 (3 digits): |err| < half a unit
    (25e3, 0.32, 5e-3),       # quoted 0.32 (2 digits); exact 0.32128
    (1e6, 0.34, 1e-12),       # saturation eps_max
], ids=["0kPa", "12kPa", "25kPa", "saturation"])
def test_tanh_extension_reference_values(gauge, expected, tol):
    assert tanh_extension(gauge, EPS_MAX, P50, WIDTH) == pytest.approx(expected, abs=tol)


def test_tanh_extension_is_monotone_and_symbolic_equals_float():
    g = np.linspace(-2e4, 1e5, 3001)
    eps = np.array([tanh_extension(float(x), EPS_MAX, P50, WIDTH) for x in g])
    assert np.all(np.diff(eps) > 0.0)
    x = E.symbol("y", 0)
    law = tanh_extension(x, EPS_MAX, P50, WIDTH)
    for v in (0.0, 12e3, 25e3):
        assert E.evaluate(law, {("y", 0): v}) == tanh_extension(v, EPS_MAX, P50, WIDTH)


TABLE_P = [0.0, 5e3, 1e4, 2e4, 3e4]          # a monotone measured-like curve (Pa, -)
TABLE_E = [0.0, 0.02, 0.08, 0.25, 0.30]


def _pchip():
    c = pchip_coefficients(TABLE_P, TABLE_E)
    coeffs = [[c[k, i] for k in range(4)] for i in range(c.shape[1])]
    ref = PchipInterpolator(TABLE_P, TABLE_E)
    slope_left, slope_right = float(ref.derivative()(TABLE_P[0])), float(ref.derivative()(TABLE_P[-1]))
    return coeffs, ref, slope_left, slope_right


def test_pchip_interpolates_the_table_at_the_knots():
    coeffs, _, sl, sr = _pchip()
    for x, yv in zip(TABLE_P[:-1], TABLE_E[:-1]):     # interior knots: c3 = y exactly
        assert piecewise_cubic(x, TABLE_P, coeffs, sl, sr) == yv
    # the last knot is the end of the last cubic, evaluated in floating point: rel 1e-14
    assert piecewise_cubic(TABLE_P[-1], TABLE_P, coeffs, sl, sr) == pytest.approx(TABLE_E[-1], rel=1e-14)


def test_pchip_matches_scipy_and_is_monotone_inside():
    coeffs, ref, sl, sr = _pchip()
    x = np.linspace(TABLE_P[0], TABLE_P[-1], 1501)
    ours = np.array([piecewise_cubic(float(v), TABLE_P, coeffs, sl, sr) for v in x])
    np.testing.assert_allclose(ours, ref(x), rtol=1e-12, atol=1e-15)   # same cubics, other evaluation
    assert np.all(np.diff(ours) >= 0.0)


@pytest.mark.parametrize("side", ["left", "right"], ids=["left", "right"])
def test_pchip_extrapolates_linearly_with_the_end_slope(side):
    coeffs, ref, sl, sr = _pchip()
    f = lambda v: piecewise_cubic(v, TABLE_P, coeffs, sl, sr)  # noqa: E731
    end, slope, step = (TABLE_P[0], sl, -1.0) if side == "left" else (TABLE_P[-1], sr, 1.0)
    for d in (10.0, 1e3, 1e4):
        assert f(end + step * d) == pytest.approx(float(ref(end)) + slope * step * d, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("gauge", [-2e3, 0.0, 2.5e3, 7.5e3, 1.5e4, 2.99e4, 3e4, 4e4],
                         ids=["below", "knot0", "seg0", "seg1", "seg2", "seg3-end", "last-knot", "above"])
def test_actuator_table_law_matches_scipy_pchip(gauge):
    # the component's own coefficients, end slopes (3 c0 h^2 + 2 c1 h + c2) and runtime
    # parameters against scipy's PCHIP and its derivative (independent): rel 1e-12 is round-off
    comp = ActuatorChamber("act", ActuatorChamber.Params(extension_law="table", table_pressure=tuple(TABLE_P),
                                                         table_extension=tuple(TABLE_E)))
    alloc = Allocator()
    law = comp.extension(Symbols(comp, alloc), E.symbol("y", 0))
    value = E.evaluate(law, {**alloc.leaves(), ("y", 0): gauge})
    ref = PchipInterpolator(TABLE_P, TABLE_E)
    lo, hi = TABLE_P[0], TABLE_P[-1]
    if gauge < lo:
        expected = TABLE_E[0] + float(ref.derivative()(lo)) * (gauge - lo)
    elif gauge > hi:
        expected = TABLE_E[-1] + float(ref.derivative()(hi)) * (gauge - hi)
    else:
        expected = float(ref(gauge))
    assert value == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_table_actuator_initial_point_is_consistent_between_knots():
    comp = ActuatorChamber("dut", ActuatorChamber.Params(
        extension_law="table", table_pressure=tuple(TABLE_P), table_extension=tuple(TABLE_E),
        initial_pressure=101325.0 + 7e3))
    system = minimal_system(comp)
    model = system.python_model()
    res = np.zeros(system.n)
    model["residual"](0.0, system.z0.copy(), np.zeros(system.n), res, [])
    np.testing.assert_allclose(res[system.algebraic_idx], 0.0, atol=1e-12)


# -- sources.py ---------------------------------------------------------------------------

@pytest.mark.parametrize("x, expected", [
    (-5.0, 0.0), (0.0, 0.0), (0.5, 5.0), (1.0, 10.0), (2.0, 7.0), (3.0, 4.0), (9.0, 4.0),
], ids=["hold-left", "first", "seg0", "knot", "seg1", "last", "hold-right"])
def test_piecewise_linear_interpolates_and_holds(x, expected):
    xs, ys = [0.0, 1.0, 3.0], [0.0, 10.0, 4.0]
    assert piecewise_linear(x, xs, ys) == expected
    assert E.evaluate(piecewise_linear(E.symbol("t", None), xs, ys), {("t", None): x}) == expected


@pytest.mark.parametrize("gauge, fraction", [(0.0, 1.0), (25e3, 0.5), (50e3, 0.0), (80e3, 0.0)],
                         ids=["free", "half-stall", "stall", "beyond-stall"])
def test_pump_curve(gauge, fraction):
    # m = rho_n Q (1 - p_g/p_stall), 0 beyond the stall (rho_n = 1.185 kg/m^3, ISO 8778)
    pump = Pump("pump", Pump.Params(flow_rate=1.5e-6, stall_pressure=50e3))
    alloc = Allocator()
    flow = pump.equations(Symbols(pump, alloc)).outputs["mass_flow"]
    leaves = {**alloc.leaves(), ("in", "pump.outlet_pressure"): pump.params.ambient_pressure + gauge}
    assert E.evaluate(flow, leaves) == pytest.approx(RHO_REFERENCE * 1.5e-6 * fraction, rel=1e-14, abs=1e-20)


# -- valve.py -----------------------------------------------------------------------------

VALVES = [(22e3, 12e3), (25e3, 12e3), (5e3, 1e3)]


@pytest.mark.parametrize("snap, reset", VALVES, ids=["default", "benchmark", "low"])
def test_membrane_folds_sit_at_snap_and_reset(snap, reset):
    valve = BistableValve("v", BistableValveParams(snap_pressure=snap, reset_pressure=reset, fidelity="membrane"))
    mid, km = valve.membrane_constants()
    # local extrema of s^3 - s at s = -+1/sqrt(3) (roots of 3 s^2 - 1), found numerically here
    crit = np.roots([3.0, 0.0, -1.0])
    extrema = sorted(float(s ** 3 - s) for s in crit.real)
    assert (reset - mid) / km == pytest.approx(extrema[0], rel=1e-12)
    assert (snap - mid) / km == pytest.approx(extrema[1], rel=1e-12)
    assert extrema[1] == pytest.approx(FOLD, rel=1e-14)

    # discriminant of s^3 - s - q (q = (p - P_mid)/K_m): 4 - 27 q^2; > 0 (three equilibria, bistable)
    # strictly between P_r and P_c, < 0 outside, zero at both folds
    def disc(pg):
        q = (pg - mid) / km
        return 4.0 - 27.0 * q * q

    gap = snap - reset
    assert abs(disc(snap)) < 1e-12 and abs(disc(reset)) < 1e-12
    for pg in (reset + 1e-3 * gap, 0.5 * (snap + reset), snap - 1e-3 * gap):
        assert disc(pg) > 0.0
        assert sum(abs(r.imag) < 1e-9 for r in np.roots([1.0, 0.0, -1.0, -(pg - mid) / km])) == 3
    for pg in (reset - 1e-3 * gap, snap + 1e-3 * gap, 0.0):
        assert disc(pg) < 0.0


def test_membrane_starts_on_its_closed_equilibrium():
    valve = BistableValve("v", BistableValveParams(fidelity="membrane"))
    mid, km = valve.membrane_constants()
    s0 = valve.initial()["position"]
    assert s0 < -1.0 / math.sqrt(3.0)                         # the closed (lower) branch
    assert s0 ** 3 - s0 - (0.0 - mid) / km == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("snap, reset", [(12e3, 12e3), (12e3, 15e3)], ids=["equal", "above"])
def test_check_rejects_reset_not_below_snap(snap, reset):
    problems = BistableValve("v", BistableValveParams(snap_pressure=snap, reset_pressure=reset)).check()
    assert [key for key, _ in problems] == ["reset_pressure"]


def test_check_accepts_a_hysteresis_gap():
    assert BistableValve("v", BistableValveParams(snap_pressure=12.001e3, reset_pressure=12e3)).check() == []


def test_registry_names_each_class_by_its_type_name():
    """The registry's lazy entries ("module:Class") name each class under its own type_name."""
    from cosim.core.registry import ADAPTERS
    for registry in (COMPONENTS, ADAPTERS):
        for name in registry:
            assert registry[name].type_name == name

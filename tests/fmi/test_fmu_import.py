"""FMU import (cosim.fmi.importer): FMUs built here from the project's C sources (tests/fmus/) run inside the
DAE on both backends and must match closed forms, fmpy's own simulation of the same FMU, and the
same equations written as a native component.

* a bouncing ball (state event with a state reset): impact times in closed form;
* a time-event staircase (nextEventTime): events exactly at 1, 2, 3 s, x(t) piecewise quadratic;
* a driven damped oscillator (linear, known solution; output in kPa, scaled to SI at the boundary);
* Van der Pol with directional derivatives: the Jacobian block against finite differences;
* an fmi-ls-dae FMU: algebraic variable and residual in the DAE, closed form;
* Co-Simulation: a sampled component whose error falls linearly with the communication step.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="FMU support is the optional extra .[fmu] (fmpy is not installed)")

from cosim.compiler.assembly import Connection, assemble  # noqa: E402
from cosim.core.component import Component, Equations, Row, Var, param  # noqa: E402
from cosim.fmi.importer.component import FmuComponent, FmuParams  # noqa: E402
from cosim.solver.problem import make_problem  # noqa: E402
from cosim.io.scene import Experiment, Scene, SolverSettings  # noqa: E402
from cosim.solver.simulate import run  # noqa: E402
from source_models import Constant, ConstantParams  # noqa: E402  (a constant source component)

from fmus import build as fmu_build  # noqa: E402  (tests/fmus/build.py)

BACKENDS = ("native", "reference")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmus")
    out = {}
    for model in ("bouncing", "stair", "linear", "vanderpol", "decay"):
        for version in (2, 3):
            out[model, version] = fmu_build.build(model, version, d)
    out["vanderpol_fd", 3] = fmu_build.build("vanderpol", 3, d, identifier="vanderpolfd3", dd=False)
    return out


class OscillatorNative(Component):
    """linear.c's equations as a native component (the independent path)."""
    type_name = "oscillator_native"
    Params = ConstantParams
    states = (Var("x1", "1", "position", 1.0), Var("x2", "1", "velocity", 1.0))
    from cosim.core.component import Input
    inputs = (Input("u", "1", "force"),)

    def initial(self):
        return {"x1": 0.0, "x2": 0.0}

    def equations(self, s):
        return Equations(rows=[Row(s.dx.x1 - s.x.x2, 1.0), Row(s.dx.x2 + 4.0 * s.x.x1 + 0.4 * s.x.x2 - s.u.u, 1.0)])


def fmu(name, path, **kw):
    params = dict(kw.pop("params", {}))
    return FmuComponent(name, FmuParams(path=str(path), **params, **kw))


def scene(components, connections=(), duration=2.0, interval=0.01, rtol=1e-8):
    return Scene("fmu", "", list(components), [Connection(a, b) for a, b in connections],
                 SolverSettings(rtol=rtol), Experiment(duration=duration, output_interval=interval))


def bounce_times(n, h0=1.0, g=9.81, e=0.7):
    t = math.sqrt(2 * h0 / g)
    v, out = g * t, [t]
    for _ in range(n - 1):
        v *= e
        out.append(out[-1] + 2 * v / g)
    return np.array(out)


def fmpy_run(path, stop, interval, names, rtol=1e-10):
    return fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=stop, output_interval=interval,
                             relative_tolerance=rtol, output=names)


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("backend", BACKENDS)
def test_state_event_with_state_reset_matches_the_closed_form_and_fmpy(fmus, backend, version):
    r = run(scene([fmu("ball", fmus["bouncing", version])], duration=2.0), backend=backend)
    expected = bounce_times(4)
    assert len(r.event_time) == 4 and set(r.event_component) == {"ball"}
    assert set(r.event_name) == {"h" if version == 3 else "indicator0"}   # FMI 3 names its indicators
    np.testing.assert_allclose(r.event_time, expected, rtol=1e-6)
    h = np.asarray(r["ball.h"])
    assert h.min() >= -1e-6                      # the reset keeps the ball above the floor
    ref = fmpy_run(fmus["bouncing", version], 2.0, 0.01, ["h"])
    away = np.array([np.min(np.abs(t - expected)) > 0.02 for t in r.time])   # not across an impact
    np.testing.assert_allclose(h[away], np.interp(r.time[away], ref["time"], ref["h"]), atol=2e-5)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("backend", BACKENDS)
def test_time_events_are_stop_times_and_the_staircase_integrates_exactly(fmus, backend, version):
    r = run(scene([fmu("stair", fmus["stair", version])], duration=3.5, interval=0.05), backend=backend)
    assert list(r.event_time) == [1.0, 2.0, 3.0]       # to the bit: stop times, not located roots
    assert r.attrs["stats"]["time_events"] == 3
    t = r.time
    k = np.floor(t + 1e-12)
    np.testing.assert_allclose(r["stair.x"], k * (k - 1) / 2 + k * (t - k), atol=1e-9)
    ref = fmpy_run(fmus["stair", version], 3.5, 0.05, ["x", "y"])
    np.testing.assert_allclose(np.interp(t, ref["time"], ref["x"]), r["stair.x"], atol=1e-6)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("backend", BACKENDS)
def test_linear_fmu_matches_its_closed_form_its_native_twin_and_scales_units(fmus, backend, version):
    comps = [Constant("src", ConstantParams(value=2.0)), fmu("osc", fmus["linear", version])]
    r = run(scene(comps, [("src.u", "osc.u")], duration=4.0, interval=0.02), backend=backend)
    t, s = r.time, 0.2
    w = math.sqrt(4.0 - s * s)
    exact = 2.0 / 4.0 * (1 - np.exp(-s * t) * (np.cos(w * t) + s / w * np.sin(w * t)))
    x1 = np.asarray(r["osc.x1"])
    np.testing.assert_allclose(x1, exact, atol=2e-6)
    np.testing.assert_allclose(r["osc.y"], 1000.0 * x1, rtol=1e-7, atol=1e-6)    # kPa -> Pa at the boundary
    from cosim.core.units import same_dimension
    unit = next(v.unit for v in r.variables if v.name == "osc.y")
    assert unit != "kPa" and same_dimension(unit, "Pa")
    twin = run(scene([Constant("src", ConstantParams(value=2.0)), OscillatorNative("osc")], [("src.u", "osc.u")],
                     duration=4.0, interval=0.02), backend=backend)
    np.testing.assert_allclose(x1, twin["osc.x1"], atol=1e-7)


def test_unwired_inputs_keep_their_start_values_and_parameters_are_set(fmus):
    r = run(scene([fmu("osc", fmus["linear", 3], params={"parameters": (("k", 9.0),)})], duration=60.0,
                  interval=0.5))
    np.testing.assert_allclose(r["osc.x1"][-1], 1.0 / 9.0, rtol=1e-4)   # u = start 1, k = 9: x1 -> 1/9


def test_fmi2_and_fmi3_builds_of_one_model_agree_bitwise(fmus):
    a = run(scene([fmu("vdp", fmus["vanderpol", 2])], duration=5.0))
    b = run(scene([fmu("vdp", fmus["vanderpol", 3])], duration=5.0))
    assert a.attrs["stats"]["steps"] == b.attrs["stats"]["steps"]
    np.testing.assert_array_equal(a["vdp.x1"], b["vdp.x1"])


@pytest.mark.parametrize("model", ["bouncing", "vanderpol", "linear"])
def test_both_backends_take_the_same_steps(fmus, model):
    comps = [fmu("m", fmus[model, 3])]
    a = run(scene(comps, duration=2.0), backend="native")
    b = run(scene([fmu("m", fmus[model, 3])], duration=2.0), backend="reference")
    for key in ("steps", "res_evals", "jac_evals", "n_events"):
        assert a.attrs["stats"][key] == b.attrs["stats"][key], key
    for name in ("m.x1", "m.h"):
        if name in [v.name for v in a.variables]:
            np.testing.assert_allclose(a[name], b[name], rtol=1e-12, atol=1e-14)


def _jacobians(path, t, y, yp, cj):
    from cosim.solver.native.backend import build as build_native
    system = assemble([fmu("vdp", path)], [])
    pb = make_problem(system, SolverSettings(rtol=1e-8), 1.0, 0.1)
    session = build_native(system.c_source).session(pb)
    session.start(system.z0, np.zeros(system.n), system.mode0)
    return system, session.jacobian(t, y, yp, cj), session


def test_directional_derivatives_fill_the_jacobian_block_as_finite_differences_would(fmus):
    x = np.array([1.3, -0.7, 1.3])     # physical x1, x2, y
    xp = np.array([-0.7, 0.4, 0.0])
    system = assemble([fmu("vdp", fmus["vanderpol", 3])], [])
    nom, rnom = np.asarray(system.nominal), np.asarray(system.row_nominal)
    sys_dd, j_dd, _ = _jacobians(fmus["vanderpol", 3], 0.5, x / nom, xp / nom, 10.0)
    sys_fd, j_fd, _ = _jacobians(fmus["vanderpol_fd", 3], 0.5, x / nom, xp / nom, 10.0)
    assert sys_dd.blocks[0].python.L.has_dd and not sys_fd.blocks[0].python.L.has_dd
    np.testing.assert_allclose(j_dd, j_fd, rtol=1e-6, atol=1e-7)
    # the finite differences cover the declared dependencies only (ModelStructure: der(x1) on x2, y on
    # x1, der(x2) on x1, x2, u): undeclared entries are exact zeros
    fd = np.zeros((3, 3))
    fd[sys_fd.rowidx, np.repeat(np.arange(3), np.diff(sys_fd.colptr))] = j_fd
    mask = np.asarray(sys_fd.blocks[0].python.L.mask).reshape(3, 3).T
    np.testing.assert_array_equal(mask, [[1, 1, 0], [1, 1, 0], [1, 0, 1]])
    assert fd[0, 2] == fd[1, 2] == fd[2, 1] == 0.0
    J_fd = sys_fd.blocks[0].python.jacobian(0.5, x.copy(), xp.copy(), 10.0)   # the reference path's
    np.testing.assert_allclose(J_fd, fd * rnom[:, None] / nom[None, :], rtol=1e-12, atol=1e-15)
    # analytic (physical): rows x1' - x2, x2' - f, y - x1; columns x1, x2, y
    mu, x1, x2, cj = 1.0, 1.3, -0.7, 10.0
    exact = np.array([[cj, -1.0, 0.0], [2 * mu * x1 * x2 + 1.0, cj - mu * (1 - x1 * x1), 0.0], [-1.0, 0.0, 1.0]])
    dense = np.zeros((3, 3))
    cols = np.repeat(np.arange(3), np.diff(sys_dd.colptr))
    dense[sys_dd.rowidx, cols] = j_dd
    np.testing.assert_allclose(dense, exact * nom[None, :] / rnom[:, None], rtol=1e-12)
    # the reference path's block (fmpy's getDirectionalDerivative) gives the same numbers
    J = sys_dd.blocks[0].python.jacobian(0.5, x.copy(), xp.copy(), cj)
    np.testing.assert_allclose(J, exact, rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
def test_directional_derivatives_and_finite_differences_give_the_same_trajectory(fmus, backend):
    a = run(scene([fmu("vdp", fmus["vanderpol", 3])], duration=8.0), backend=backend)
    b = run(scene([fmu("vdp", fmus["vanderpol_fd", 3])], duration=8.0), backend=backend)
    np.testing.assert_allclose(a["vdp.x1"], b["vdp.x1"], atol=2e-6)
    np.testing.assert_allclose(a.event_time, b.event_time, rtol=1e-6)   # the logged indicator crossings
    ref = fmpy_run(fmus["vanderpol", 3], 8.0, 0.01, ["x1"])
    np.testing.assert_allclose(a["vdp.x1"], np.interp(a.time, ref["time"], ref["x1"]), atol=5e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_fmi_ls_dae_algebraic_variables_and_residuals_join_the_dae(fmus, backend):
    comp = fmu("d", fmus["decay", 3])
    assert [v.name for v in comp.states] == ["x"] and [v.name for v in comp.algebraics] == ["a"]
    r = run(scene([comp], duration=2.0, interval=0.02), backend=backend)
    system = assemble([fmu("d", fmus["decay", 3])], [])
    assert system.variables[system.index("d.a")].kind == "algebraic"
    t = r.time
    np.testing.assert_allclose(r["d.x"], np.exp(-2 * t), rtol=2e-6, atol=1e-9)
    np.testing.assert_allclose(r["d.a"], 2 * np.exp(-2 * t), rtol=2e-6, atol=1e-9)
    # fmpy runs the same FMU in its ODE mode (dae = false): the same solution
    ref = fmpy_run(fmus["decay", 3], 2.0, 0.02, ["x"])
    np.testing.assert_allclose(r["d.x"], np.interp(t, ref["time"], ref["x"]), rtol=1e-5, atol=1e-9)


def test_a_system_with_an_fmu_reruns_from_a_reset_fmu(fmus):
    s = scene([fmu("stair", fmus["stair", 3])], duration=2.5, interval=0.5)
    system = assemble(s.components, s.connections)
    a = run(s, system=system)
    b = run(s, system=system)
    assert list(a.event_time) == list(b.event_time) == [1.0, 2.0]
    np.testing.assert_array_equal(a["stair.x"], b["stair.x"])


def _cs_error(path, h, backend="native"):
    comps = [Constant("src", ConstantParams(value=2.0)),
             fmu("osc", path, params={"interface": "CoSimulation", "communication_step": h})]
    r = run(scene(comps, [("src.u", "osc.u")], duration=4.0, interval=0.04), backend=backend)
    t, s = r.time, 0.2
    w = math.sqrt(4.0 - s * s)
    exact = 2.0 / 4.0 * (1 - np.exp(-s * t) * (np.cos(w * t) + s / w * np.sin(w * t)))
    return r, np.max(np.abs(np.asarray(r["osc.y"]) / 1000.0 - exact))


@pytest.mark.slow
def test_co_simulation_fmu_is_a_sampled_component_with_first_order_error_in_the_step(fmus):
    errors = [_cs_error(fmus["linear", 3], h)[1] for h in (0.04, 0.02, 0.01)]
    # outputs are held between communication points: error ~ |y'| h, halving with h
    assert errors[0] > errors[1] > errors[2] > 0
    np.testing.assert_allclose(np.array(errors[:2]) / np.array(errors[1:]), 2.0, rtol=0.15)
    r, _ = _cs_error(fmus["linear", 3], 0.04)
    assert r.attrs["stats"]["time_events"] == 100   # communication points 0.04 k in (0, 4]: the one at t_end too
    ref, _ = _cs_error(fmus["linear", 3], 0.04, backend="reference")
    np.testing.assert_allclose(r["osc.y"], ref["osc.y"], rtol=1e-12, atol=1e-12)
    two, _ = _cs_error(fmus["linear", 2], 0.04)
    np.testing.assert_allclose(r["osc.y"], two["osc.y"], rtol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_event_iteration_runs_to_a_fixed_point_and_its_cap_is_a_clear_error(fmus, backend):
    from cosim.core.errors import SolverError
    # each event asks for 3 more rounds: within the cap the result is the plain staircase
    ok = run(scene([fmu("stair", fmus["stair", 3], params={"parameters": (("extra_rounds", 3),)})],
                   duration=2.5, interval=0.5), backend=backend)
    assert list(ok.event_time) == [1.0, 2.0]
    np.testing.assert_allclose(ok["stair.x"][-1], 0 + 1 + 0.5 * 2, atol=1e-9)
    capped = scene([fmu("stair", fmus["stair", 2], params={"parameters": (("extra_rounds", 5),),
                                                             "max_event_iterations": 3})], duration=2.5)
    with pytest.raises(SolverError) as info:
        run(capped, backend=backend)
    assert info.value.component == "stair" and info.value.time == pytest.approx(1.0)
    assert "did not reach a fixed point in 3 rounds" in str(info.value)


class Outputs(Component):
    """An output of parameters only (as an atmosphere's pressure) and one of a state."""
    type_name = "outputs"
    Params = ConstantParams
    states = (Var("s", "1", "a decaying state", 1.0),)
    outputs = (Var("held", "1", "the parameter", 1.0), Var("moving", "1", "twice the state", 1.0))

    def initial(self):
        return {"s": 1.0}

    def equations(self, s):
        return Equations(rows=[Row(s.dx.s + s.x.s, 1.0)], outputs={"held": s.p.value, "moving": 2.0 * s.x.s})


@pytest.mark.parametrize("backend", BACKENDS)
def test_inputs_fed_by_output_expressions_read_an_algebraic_copy(fmus, backend):
    # an output of parameters only (as an atmosphere's pressure) and one of a state (as an orifice's flow)
    held = run(scene([Outputs("src", ConstantParams(value=2.0)), fmu("osc", fmus["linear", 3])],
                     [("src.held", "osc.u")], duration=4.0, interval=0.02), backend=backend)
    const = run(scene([Constant("src", ConstantParams(value=2.0)), fmu("osc", fmus["linear", 3])],
                      [("src.u", "osc.u")], duration=4.0, interval=0.02), backend=backend)
    np.testing.assert_allclose(held["osc.x1"], const["osc.x1"], atol=1e-6)   # u = 2 in both
    assert "osc__inputs.u" in [v.name for v in held.variables]
    moving = run(scene([Outputs("src"), fmu("osc", fmus["linear", 3])], [("src.moving", "osc.u")],
                       duration=4.0, interval=0.02), backend=backend)
    twin = run(scene([Outputs("src"), OscillatorNative("osc")], [("src.moving", "osc.u")],
                     duration=4.0, interval=0.02), backend=backend)
    np.testing.assert_allclose(moving["osc.x1"], twin["osc.x1"], atol=1e-6)   # driven by 2 exp(-t)
    assert np.ptp(moving["osc__inputs.u"]) > 1.9     # the copy follows 2 exp(-t)


def test_two_instances_of_one_fmu_in_a_scene_are_independent(fmus):
    comps = [Constant("src", ConstantParams(value=2.0)), fmu("a", fmus["linear", 3]),
             fmu("b", fmus["linear", 3], params={"parameters": (("k", 9.0), ("c", 1.2))})]
    r = run(scene(comps, [("src.u", "a.u"), ("src.u", "b.u")], duration=4.0, interval=0.02))
    t = r.time
    for name, k, c in (("a", 4.0, 0.4), ("b", 9.0, 1.2)):
        s = c / 2
        w = math.sqrt(k - s * s)
        exact = 2.0 / k * (1 - np.exp(-s * t) * (np.cos(w * t) + s / w * np.sin(w * t)))
        np.testing.assert_allclose(r[f"{name}.x1"], exact, atol=2e-6)


@pytest.mark.parametrize("unit, base, expected", [
    ("Pa", None, ("Pa", 1.0)), ("bar", None, ("kilogram/meter/second^2", 1e5)),
    ("kPa", (("kg", 1), ("m", -1), ("s", -2)), ("kg*m^-1*s^-2", 1e3)), ("", None, ("1", 1.0)),
])
def test_fmu_units_map_to_si_with_their_factor(unit, base, expected):
    from cosim.fmi.importer.archive import BaseUnit, FmuInfo, Variable
    from cosim.fmi.importer.component import si_unit
    from cosim.core.units import same_dimension
    units = {unit: BaseUnit(base, 1e3) if base else None}
    info = FmuInfo(Path("t.fmu"), 3, "", "", {}, [], units, [], [], 0, {})
    got = si_unit(info, Variable("v", 1, "Float64", "output", "continuous", None, None, unit))
    assert got[0] == expected[0] and got[1] == pytest.approx(expected[1], rel=1e-15)
    assert same_dimension(got[0], expected[0])


def test_fmu_units_with_an_offset_are_refused_at_the_boundary():
    from cosim.fmi.importer.archive import BaseUnit, FmuError, FmuInfo, Variable
    from cosim.fmi.importer.component import si_unit
    for units in ({"degC": BaseUnit((("K", 1),), 1.0, 273.15)}, {"degC": None}):
        info = FmuInfo(Path("t.fmu"), 3, "", "", {}, [], units, [], [], 0, {})
        with pytest.raises(FmuError, match="offset"):
            si_unit(info, Variable("T", 1, "Float64", "output", "continuous", None, None, "degC"))


def test_fmu_settings_are_structural_for_bind(fmus):
    # the block holds them (communication step, iteration cap): a rebind could not reach it, so it is refused
    from cosim.core.errors import SceneError
    s = scene([Constant("src"), fmu("osc", fmus["linear", 3], params={"interface": "CoSimulation",
                                                                      "communication_step": 0.01})],
              [("src.u", "osc.u")])
    system = assemble(s.components, s.connections)
    for key, value in (("osc.communication_step", 0.02), ("osc.parameters", (("k", 9.0),))):
        with pytest.raises(SceneError) as info:
            system.bind({key: value})
        assert "structural" in str(info.value)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("backend", BACKENDS)
def test_an_fmu_that_fails_stops_the_run_with_a_message_naming_it(fmus, backend, version):
    from cosim.core.errors import SolverError
    s = scene([fmu("stair", fmus["stair", version], params={"parameters": (("fail_after", 1.5),)})],
              duration=3.0, interval=0.1)
    with pytest.raises(SolverError) as info:
        run(s, backend=backend)
    assert info.value.component == "stair"
    assert info.value.time == pytest.approx(1.5, abs=0.2)
    assert info.value.partial is not None and info.value.partial.time[-1] <= 1.5 + 1e-9

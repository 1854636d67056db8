"""Typed parameters and cheap reruns: System.bind, pickling, and what a run records."""

import json
import pickle

import numpy as np
import pytest

from cosim.io import scene as scene_io
from cosim.compiler.assembly import assemble
from cosim.core.errors import SceneError
from cosim.solver.simulate import run

NEW = {"valve.snap_pressure": 20e3, "valve.reset_pressure": 11e3, "pump.flow_rate": 2.0e-6}


def _default(overrides=None):
    return scene_io.load(scene_io.bundled("oscillator"), overrides)


def _fresh():
    return _default({"components": {"valve": {"params": {"snap_pressure": 20e3, "reset_pressure": 11e3}},
                                    "pump": {"params": {"flow_rate": 2.0e-6}}},
                     "experiment": {"duration": "8 s"}})


@pytest.mark.parametrize("fidelity", ["switch", "membrane"])
def test_a_bound_system_runs_exactly_like_a_freshly_assembled_one(fidelity):
    over = {"components": {"valve": {"params": {"fidelity": fidelity}}}, "experiment": {"duration": "8 s"}}
    sc = _default(over)
    base = assemble(sc.components, sc.connections)
    bound = base.bind(NEW)
    fresh_scene = _default({**over, "components": {"valve": {"params": {"fidelity": fidelity, "snap_pressure": 20e3,
                                                                       "reset_pressure": 11e3}},
                                                  "pump": {"params": {"flow_rate": 2.0e-6}}}})
    fresh = assemble(fresh_scene.components, fresh_scene.connections)
    assert bound.c_source == base.c_source == fresh.c_source          # nothing to recompile
    np.testing.assert_array_equal(bound.params, fresh.params)
    np.testing.assert_array_equal(bound.z0, fresh.z0)
    a, b = run(sc, system=bound), run(fresh_scene, system=fresh)
    assert a.attrs["stats"]["steps"] == b.attrs["stats"]["steps"]
    np.testing.assert_array_equal(a["actuator.pressure"], b["actuator.pressure"])
    np.testing.assert_array_equal(a.event_time, b.event_time)
    assert json.loads(a.attrs["parameters"])["valve"]["snap_pressure"] == 20e3


def test_bind_refuses_structural_and_out_of_range_values_naming_the_key():
    sc = _default()
    system = assemble(sc.components, sc.connections)
    with pytest.raises(SceneError) as info:
        system.bind({"valve.fidelity": "membrane", "valve.snap_pressure": -5.0, "nothing.x": 1.0})
    text = str(info.value)
    assert "components.valve.params.fidelity" in text and "structural" in text
    assert "components.valve.params.snap_pressure" in text
    assert "nothing.x" in text
    with pytest.raises(SceneError) as info:     # a component's own cross-check (P_r < P_c)
        system.bind({"valve.reset_pressure": 30e3})
    assert "reset_pressure" in str(info.value)


def test_scene_and_system_pickle():
    sc = _default()
    system = assemble(sc.components, sc.connections)
    sc2 = pickle.loads(pickle.dumps(sc))
    system2 = pickle.loads(pickle.dumps(system))
    assert system2.c_source == system.c_source
    np.testing.assert_array_equal(system2.params, system.params)
    assert [c.name for c in sc2.components] == [c.name for c in sc.components]


def test_overrides_are_recorded_in_the_results():
    sc = _default(scene_io.overrides_from(["components.valve.params.snap_pressure=\"21 kPa\"",
                                           "experiment.duration=\"3 s\""]))
    r = run(sc)
    assert json.loads(r.attrs["parameters"])["valve"]["snap_pressure"] == pytest.approx(21e3)
    merged = json.loads(r.attrs["scene_merged"])
    assert merged["components"]["valve"]["params"]["snap_pressure"] == "21 kPa"
    assert merged["experiment"]["duration"] == "3 s"


def test_record_selects_variables_and_skips_outputs():
    sc = _default({"experiment": {"duration": "3 s", "record": ["valve.*", "actuator.pressure"]}})
    r = run(sc)
    names = {v.name for v in r.variables}
    assert "actuator.pressure" in names and "valve.sensed_pressure" in names
    assert not any(n.startswith("pump.") for n in names)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["native", "reference"])
def test_one_recorded_output_has_the_bits_of_all_recorded(backend):
    """The native model computes a component's outputs together (one block per component, when any of
    them is wanted; the reference backend one by one): recording one gait output alone gives the same
    bits as recording everything."""
    crawler = scene_io.bundled("crawler")
    base = {"experiment": {"duration": "2 s"}, "solver": {"backend": backend}}
    alone = run(scene_io.load(crawler, {**base, "experiment": {**base["experiment"],
                                                               "record": ["gait.axial_force", "body.strain_load"]}}))
    every = run(scene_io.load(crawler, base))
    assert {v.name for v in alone.variables} >= {"gait.axial_force", "body.strain_load"}
    assert "gait.dissipation" not in {v.name for v in alone.variables}
    for name in ("gait.axial_force", "body.strain_load"):
        np.testing.assert_array_equal(alone[name], every[name])


def test_parameter_only_terms_are_folded_into_slots_that_bind_recomputes():
    """The model's parameter-only subexpressions (the HGO tube's cos and sin of its fibre angle, ...)
    are computed once per parameter set (System.hoisted), not in every residual call: none is left in the
    generated residual, each slot holds its expression's value, and a bound system (a new fibre angle
    and friction) has the slots and runs of a freshly assembled one, to the bit."""
    import re
    from cosim.compiler.assembly import evaluate_params
    from cosim.core.expr import symbols_of
    crawler = scene_io.bundled("crawler")
    over = {"experiment": {"duration": "3 s"}}
    system = assemble(*_parts(scene_io.load(crawler, over)))
    assert len(system.hoisted) > 50
    for k, expr in system.hoisted:
        assert all(s.payload[0] == "p" for s in symbols_of([expr]))
        assert system.params[k] == evaluate_params(expr, system.params)
    residual = system.c_source[system.c_source.index("void cosim_residual"):system.c_source.index("cosim_jacobian")]
    assert not re.search(r"\b(sin|cos|sqrt|exp|pow)\(p\[\d+\]\)", residual)
    new = {"actuator.fibre_angle": 1.40, "gait.backward_friction": 0.9}
    bound = system.bind(new)
    fresh_scene = scene_io.load(crawler, {**over, "components": {"actuator": {"params": {"fibre_angle": 1.40}},
                                                                 "gait": {"params": {"backward_friction": 0.9}}}})
    fresh = assemble(*_parts(fresh_scene))
    assert bound.c_source == fresh.c_source
    np.testing.assert_array_equal(bound.params, fresh.params)
    a, b = run(fresh_scene, system=bound), run(fresh_scene, system=fresh)
    np.testing.assert_array_equal(a["actuator.pressure"], b["actuator.pressure"])
    np.testing.assert_array_equal(a["gait.x"], b["gait.x"])


def _parts(sc):
    return sc.components, sc.connections


def test_a_folded_term_of_a_zero_parameter_is_cs_inf_not_an_exception():
    """A parameter-only term is folded at assembly, even in a branch that is never taken: a division by
    a parameter set to 0 there must give C's inf (as the generated code would compute), not stop the
    assembly with ZeroDivisionError; the run takes the other branch and is exact."""
    from dataclasses import dataclass
    from cosim.core.component import Component, Equations, Row, Var, param
    from cosim.core import expr as E
    from cosim.io.scene import Experiment, Scene, SolverSettings

    @dataclass(frozen=True, kw_only=True)
    class P:
        rate: float = param(1.0, unit="1/s", doc="decay rate")
        gain: float = param(0.0, unit="1", nonnegative=True, doc="a gain only the unused branch divides by")

    class Decay(Component):
        type_name = "test_folded_decay"
        Params = P
        states = (Var("x", "1", "decaying value", 1.0),)

        def initial(self):
            return {"x": 1.0}

        def equations(self, s):
            unused = s.x.x * (1.0 / s.p.gain)           # 1 / 0 = inf, folded, never taken
            rhs = E.where(E.lt(s.x.x, -1.0), unused, -s.p.rate * s.x.x)
            return Equations(rows=[Row(s.dx.x - rhs, 1.0)], outputs={})

    comp = Decay("d", P())
    system = assemble([comp], [])
    assert any(np.isinf(system.params[k]) for k, _ in system.hoisted)
    res = run(Scene("folded", "", [comp], [], SolverSettings(rtol=1e-8), Experiment(duration=1.0, output_interval=0.5)))
    np.testing.assert_allclose(res["d.x"], np.exp(-np.asarray(res.time)), rtol=1e-6)

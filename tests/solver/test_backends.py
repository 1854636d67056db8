"""The two solver backends (compiled driver, scikit-sundae reference) have the same semantics:
the same IDA call sequence on bitwise-identical residuals, so the same steps, counters, events
and -- to far below the solver tolerance -- the same solution."""

from __future__ import annotations

import numpy as np
import pytest

import cosim
from cosim.io.scene import bundled, load, loads

import scenes

CASES = {
    "default-switch": lambda: load(bundled("oscillator"), {"experiment": {"duration": 15.0}}),
    "default-membrane": lambda: load(bundled("oscillator"), {
        "experiment": {"duration": 15.0}, "components": {"valve": {"params": {"fidelity": "membrane"}}}}),
    "benchmark-switch-rtol1e-4": lambda: load(bundled("oscillator_benchmark"), {"solver": {"rtol": 1e-4}}),
    "benchmark-membrane": lambda: load(bundled("oscillator_benchmark"), {
        "components": {"valve": {"params": {"fidelity": "membrane"}}}}),
    "filling-polytropic": lambda: loads(scenes.filling(supply_gauge=40e3, conductance=4.5e-11, volume=1e-5,
                                                      duration=2.0).replace(
        'type = "chamber"\nparams = { ', 'type = "chamber"\nparams = { polytropic_index = 1.4, ')),
    "valve-ramp-root-on-output": lambda: loads(scenes.valve_on_ramp(ramp_time=1.0, fidelity="switch")),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_backends_take_the_same_steps_and_agree(case):
    sc = CASES[case]()
    native = cosim.run(sc, backend="native")
    assert native.attrs["backend"] == "native", native.attrs["backend_fallback"]
    ref = cosim.run(sc, backend="reference")
    sn, sr = native.attrs["stats"], ref.attrs["stats"]
    for key in ("steps", "res_evals", "jac_evals", "nonlin_iters", "err_test_fails", "n_events", "reinits",
                "spurious_roots"):
        assert sn[key] == sr[key], key
    assert sn["steps"] > 0
    np.testing.assert_array_equal(native.time, ref.time)
    assert list(native.event_name) == list(ref.event_name)
    np.testing.assert_allclose(native.event_time, ref.event_time, rtol=1e-12, atol=0)
    rtol = sc.solver.rtol
    for a, b in zip(native.variables, ref.variables):
        assert a.name == b.name
        scale = max(np.abs(b.data).max(), 1e-30)
        # far tighter than the solver tolerance (identical arithmetic; only libm could differ)
        assert np.abs(a.data - b.data).max() <= 1e-3 * rtol * scale, a.name


def test_scene_outputs_are_the_same_expression_in_both_backends():
    sc = load(bundled("oscillator"), {"experiment": {"duration": 5.0}})
    native = cosim.run(sc, backend="native")
    ref = cosim.run(sc, backend="reference")
    for name in ("valve.mass_flow", "actuator.gauge_pressure", "valve.is_open"):
        a = next(v.data for v in native.variables if v.name == name)
        b = next(v.data for v in ref.variables if v.name == name)
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_inconsistent_algebraic_guesses_are_made_consistent_by_calc_ic(backend):
    # IDACalcIC(IDA_YA_YDP_INIT) keeps the differential states (the air mass) and solves the
    # algebraics (pressure, extension) and all derivatives: a 30 % wrong pressure guess and a zero
    # extension guess at 20 kPa must come back as the gas law and the extension law say.
    from cosim.solver.simulate import build
    sc = load(bundled("oscillator"), {"experiment": {"duration": 0.5},
                                   "components": {"actuator": {"params": {"initial_pressure": "121.325 kPa"}}}})
    system = build(sc)
    good = cosim.run(sc, system=system, backend=backend)
    bad = system.z0.copy()
    bad[system.index("actuator.pressure")] *= 1.3
    bad[system.index("actuator.extension")] = 0.0
    system.z0 = bad
    fixed = cosim.run(sc, system=system, backend=backend)
    assert fixed["actuator.pressure"][0] == pytest.approx(121325.0, rel=1e-8)
    assert fixed["actuator.extension"][0] == pytest.approx(good["actuator.extension"][0], rel=1e-8)
    assert fixed["actuator.mass"][0] == good["actuator.mass"][0]     # differential state untouched

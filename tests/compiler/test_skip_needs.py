"""Skipping what a scene does not need (cosim.compiler.needs): which components are assembled,
that the kept ones carry exactly their equations, and what `cosim check` says about the rest."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from cosim.cli import main
from cosim.compiler.assembly import assemble
from cosim.compiler.wiring import Connection
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, load, loads
from cosim.solver.simulate import run

# what each bundled component type's unknowns describe (the physical kinds of a scene)
KIND = {"pump": "pneumatic", "pressure_source": "pneumatic", "orifice": "pneumatic", "atmosphere": "pneumatic",
        "actuator_chamber": "pneumatic", "bistable_valve": "pneumatic", "lumped_feet": "feet",
        "planar_gait": "planar", "kirigami_body": "planar", "stroke_drive": "planar",
        "lce_strip": "thermal", "control_module": "thermal", "stimuli": "thermal"}


def unknowns_per_kind(system) -> Counter:
    types = {c.name: c.type_name for c in system.components}
    return Counter(KIND[types[v.component]] for v in system.variables)


@pytest.mark.parametrize("name", ["oscillator", "oscillator_benchmark"])
def test_pressure_only_scenes_carry_no_planar_or_thermal_unknowns(name):
    sc = load(bundled(name))
    kinds = unknowns_per_kind(assemble(sc.components, sc.connections, record=sc.experiment.record))
    assert kinds["pneumatic"] >= 4
    assert kinds["planar"] == 0 and kinds["thermal"] == 0


def test_the_robot_carries_all_three_kinds():
    # the counter tells them apart: the whole robot has pneumatic, planar and thermal unknowns
    sc = load(bundled("phototaxis"))
    kinds = unknowns_per_kind(assemble(sc.components, sc.connections, record=("actuator.pressure",)))
    assert kinds["pneumatic"] and kinds["planar"] and kinds["thermal"]


def test_recording_everything_skips_nothing():
    for name in ("oscillator", "oscillator_benchmark", "phototaxis", "crawler", "lce_kinetics"):
        sc = load(bundled(name))
        system = assemble(sc.components, sc.connections, record=sc.experiment.record)
        assert system.skipped == ()
        assert [c.name for c in system.components] == [c.name for c in sc.components]


def test_feet_nothing_reads_are_skipped_and_the_record_brings_them_back():
    sc = load(bundled("oscillator_benchmark"))
    reduced = assemble(sc.components, sc.connections, record=("actuator.pressure",))
    assert [name for name, _ in reduced.skipped] == ["feet"]
    assert "add \"feet.*\" to it to keep it" in reduced.skipped[0][1]
    assert not any(v.component == "feet" for v in reduced.variables)
    assert all(not c.target.startswith("feet.") for c in reduced.connections)
    back = assemble(sc.components, sc.connections, record=("actuator.pressure", "feet.front_position"))
    assert back.skipped == () and any(v.component == "feet" for v in back.variables)


def test_kept_components_keep_their_equations_bit_for_bit():
    # two paths: the reduced system's residual against the full one's rows of the kept components,
    # at the initial point and at a perturbed one
    sc = load(bundled("oscillator_benchmark"))
    full = assemble(sc.components, sc.connections)
    reduced = assemble(sc.components, sc.connections, record=("actuator.pressure",))
    keep = [full.index(v.name) for v in reduced.variables]
    assert [full.variables[i] for i in keep] == list(reduced.variables)
    mf, mr = full.python_model(), reduced.python_model()
    rng = np.random.default_rng(3)
    for scale in (0.0, 0.1):
        z = full.z0 * (1 + scale * rng.standard_normal(full.n))
        zp = scale * rng.standard_normal(full.n)
        rf, rr = np.zeros(full.n), np.zeros(reduced.n)
        mf["residual"](0.3, z, zp, rf, full.mode0.copy())
        mr["residual"](0.3, z[keep], zp[keep], rr, reduced.mode0.copy())
        assert np.array_equal(rf[keep], rr)


def test_a_skipped_run_keeps_the_recorded_behaviour():
    # the kept oscillator does not read the feet: same valve events; the solver's error norm runs
    # over fewer unknowns, so times agree to the tolerance (rtol 1e-6 of a 20 s run), not bitwise
    sc = load(bundled("oscillator_benchmark"))
    full = run(sc, record=["actuator.pressure", "feet.*"])
    reduced = run(sc, record=["actuator.pressure"])
    assert reduced.variable_names == ("actuator.pressure",)
    assert reduced.event_name == full.event_name and len(full.event_time) > 10
    assert np.max(np.abs(reduced.event_time - full.event_time)) < 1e-4
    assert reduced.attrs["stats"]["steps"] < full.attrs["stats"]["steps"]


def test_events_and_readers_are_needs():
    # pump.* only: the valve has events, it reads the actuator, which reads the pump; the
    # atmosphere feeds the valve's outlet: nothing can go
    sc = load(bundled("oscillator"))
    system = assemble(sc.components, sc.connections, record=("pump.*",))
    assert system.skipped == ()


def test_a_component_read_only_by_skipped_ones_is_skipped_and_a_record_brings_the_chain_back():
    # a spare pump filling a closed tank beside the oscillator: nothing the oscillator needs reads them
    text = bundled("oscillator").read_text() + """
[components.spare]
type = "pump"

[components.tank]
type = "chamber"
params = { volume = "5 mL" }

[[connections]]
from = "spare.mass_flow"
to = "tank.mass_flow_in"
"""
    sc = loads(text)
    system = assemble(sc.components, sc.connections, record=("actuator.pressure",))
    why = dict(system.skipped)
    assert list(why) == ["spare", "tank"]
    assert "only skipped components read it (tank)" in why["spare"]
    assert "nothing reads its variables" in why["tank"]
    plain = load(bundled("oscillator"))
    assert system.n == assemble(plain.components, plain.connections).n
    back = assemble(sc.components, sc.connections, record=("actuator.pressure", "tank.pressure"))
    assert back.skipped == ()


def test_binding_a_skipped_component_names_it():
    sc = load(bundled("oscillator_benchmark"))
    reduced = assemble(sc.components, sc.connections, record=("actuator.pressure",))
    with pytest.raises(SceneError, match="feet.+was not assembled"):
        reduced.bind({"feet.foot_mass": 0.1})
    assert reduced.bind({"valve.snap_pressure": 26e3}).n == reduced.n


def test_a_broken_scene_is_judged_whole_whatever_it_records():
    sc = load(bundled("oscillator_benchmark"))
    cons = list(sc.connections) + [Connection("actuator.pressure", "feet.no_such_input")]
    for record in (("*",), ("actuator.pressure",)):
        with pytest.raises(SceneError, match="feet.no_such_input"):
            assemble(sc.components, cons, record=record)


def test_exposed_variables_are_needs():
    sc = load(bundled("oscillator_benchmark"))
    system = assemble(sc.components, sc.connections, exposed=frozenset({"feet.front_position"}),
                      record=("actuator.pressure",))
    assert system.skipped == ()


def test_check_reports_what_is_skipped_and_why(capsys):
    assert main(["check", "oscillator_benchmark", "--set", 'experiment.record=["actuator.pressure"]']) == 0
    out = capsys.readouterr().out
    assert "1 components skipped (not assembled):" in out
    assert "feet: no recorded variable, no event and nothing reads its variables" in out
    assert "5 unknowns" in out
    assert main(["check", "oscillator_benchmark"]) == 0
    assert "skipped" not in capsys.readouterr().out


def test_the_jacobian_pattern_carries_no_structural_zero():
    # every scalar entry of the pattern is a derivative that is not identically zero, and the
    # pattern holds exactly the scalar and element entries (nothing else is stored)
    for name in ("oscillator_benchmark", "phototaxis", "crawler"):
        sc = load(bundled(name))
        system = assemble(sc.components, sc.connections)
        entries = system.functions.jacobian
        assert all(not (e.op == "num" and e.payload == 0.0) for _, e in entries)
        for k in system.functions.kernels:
            assert all(not (e.op == "num" and e.payload == 0.0) for _, e in k.jacobian)
        slots = {s for s, _ in entries} | {int(s) for t in system.elements for s in t.jac.ravel()}
        assert slots == set(range(system.nnz))


def test_a_record_entry_naming_nothing_is_refused_before_anything_is_skipped():
    sc = load(bundled("oscillator_benchmark"))
    with pytest.raises(SceneError, match=r"experiment.record.+'actuater.pressure' matches no variable.+"
                                         r"did you mean actuator.pressure"):
        assemble(sc.components, sc.connections, record=("actuater.pressure", "valve.*"))

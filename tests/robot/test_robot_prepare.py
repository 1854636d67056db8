"""The robot application prepares the body and the modules (cosim/robot/prepare.py): the statics are
solved there and handed to the components as data; the components only build expressions from them.
Also the typed pieces around it: the fidelity strategies, the shared body geometry, whole counts, the
stimuli's records and the [modules] expansion's records."""

import numpy as np
import pytest

from cosim.compiler.assembly import assemble
from cosim.components.body import (FIDELITIES, GEOMETRY, BodyCurve, BodyGeometry, Fidelity, KirigamiBody,
                                   KirigamiBodyParams, LatticeEquilibrium)
from cosim.components.environment import Stimuli, StimuliParams, lamps, sensing_sites, windows
from cosim.components.modules import ControlModule, ControlModuleParams
from cosim.core.component import Symbols, param_fields
from cosim.core.errors import SceneError
from cosim.core.registry import PREPARERS, prepare
from cosim.io.scene import loads
from cosim.robot import builder
from cosim.robot import prepare as robot_prepare
from cosim.robot.body_table import body_table
from cosim.robot.statics import StaticsError

SMALL = dict(n_width=4, n_length=5)


def _symbols(comp):
    return Symbols(comp, lambda label, value, shared=False: value)


def test_an_unprepared_body_names_itself_and_what_it_lacks():
    body = KirigamiBody("body", KirigamiBodyParams(**SMALL))
    assert not body.prepared
    with pytest.raises(RuntimeError, match="'body'.*curve"):
        body.equations(_symbols(body))
    lattice = KirigamiBody("lat", KirigamiBodyParams(fidelity="lattice", **SMALL))
    with pytest.raises(RuntimeError, match="'lat'.*equilibrium"):
        lattice.initial()
    module = ControlModule("mod")
    with pytest.raises(RuntimeError, match="'mod'"):
        module.resistance(None, 0.1)


def test_the_registry_prepares_each_fidelity_with_what_it_needs():
    assert set(PREPARERS) >= {"kirigami_body", "control_module"}
    table = prepare(KirigamiBody("body", KirigamiBodyParams(**SMALL)))
    assert isinstance(table.curve, BodyCurve) and table.equilibrium is None and table.prepared
    stored = body_table(table.lattice_key())
    np.testing.assert_array_equal(table.curve.force, stored.force)
    np.testing.assert_array_equal(table.curve.bending, stored.bending)
    assert all(isinstance(v, float) for v in table.curve.extension)
    lattice = prepare(KirigamiBody("lat", KirigamiBodyParams(fidelity="lattice", **SMALL)))
    assert lattice.curve is None and isinstance(lattice.equilibrium, LatticeEquilibrium)
    assert len(lattice.equilibrium.q) == 3 * lattice.lattice.n_squares
    init = lattice.initial()
    assert set(init) == {v.name for v in lattice.algebraics}
    assert prepare(ControlModule("lock", ControlModuleParams(kind=6))).curve is None   # a lock has no strip


def test_a_module_shares_the_free_body_curve_of_its_geometry():
    module = prepare(ControlModule("mod", ControlModuleParams(n_length=10)))
    body = prepare(KirigamiBody("body", KirigamiBodyParams(n_length=10)))
    assert module.curve == body.curve
    assert module.params.geometry == body.params.geometry


def test_a_failed_statics_solve_is_a_scene_error_naming_the_component(monkeypatch):
    def fail(key):
        raise StaticsError("no convergence")
    monkeypatch.setattr(robot_prepare, "curve_of", fail)
    with pytest.raises(SceneError) as info:
        assemble([KirigamiBody("body", KirigamiBodyParams(**SMALL))], [])
    assert "components.body" in str(info.value) and "statics failed (no convergence)" in str(info.value)


def test_fidelities_are_strategies_chosen_by_name():
    choices = next(f for f in param_fields(KirigamiBodyParams) if f.name == "fidelity").metadata["choices"]
    assert choices == tuple(FIDELITIES) == ("lattice", "table", "sector")
    assert all(isinstance(f, Fidelity) for f in FIDELITIES.values())
    for name, strategy in FIDELITIES.items():
        assert KirigamiBody("b", KirigamiBodyParams(fidelity=name)).fidelity is strategy


def test_body_and_modules_share_one_geometry():
    body_fields = {f.name: f for f in param_fields(KirigamiBodyParams)}
    module_fields = {f.name: f for f in param_fields(ControlModuleParams)}
    assert set(GEOMETRY) <= set(body_fields) and set(GEOMETRY) <= set(module_fields)
    for name in GEOMETRY:
        assert module_fields[name].default == body_fields[name].default
    assert KirigamiBodyParams().geometry == BodyGeometry.of(ControlModuleParams())


def test_counts_from_a_scene_are_ints():
    scene = loads('[components.body]\ntype = "kirigami_body"\n'
                  'params = { n_width = 4, n_length = 6.0, constraint_side = "left", constraint_first = 1, '
                  'constraint_count = 3, table_points = 20 }\n')
    p = scene.components[0].params
    for name in ("n_width", "n_length", "constraint_first", "constraint_count", "table_points"):
        assert type(getattr(p, name)) is int
    m = ControlModuleParams(first=5.0, squares=4.0, n_width=4.0)
    assert (type(m.first), type(m.squares), type(m.n_width)) == (int, int, int)


def test_the_stimuli_entries_are_records():
    world = Stimuli("world", StimuliParams(lamp_power=(600.0, 300.0), lamp_x=(1.0, 0.0), lamp_y=(0.0, 2.0),
                                           lamp_on=(0.0, 5.0), lamp_off=(), site_x=(0.07,), site_y=(0.015,),
                                           site_normal=(1.57,)))
    first, second = lamps(world.params, world.count("lamp"))
    assert first.position == (1.0, 0.0, 0.0) and first.target == (0.0, 0.0, 0.0) and second.power == 300.0
    assert [(w.slot, w.on, w.off) for w in windows(world.params)] == [("lamp_0", 0.0, None), ("lamp_1", 5.0, None)]
    (site,) = sensing_sites(world.params, world.count("site"))
    assert (site.x, site.y, site.z, site.normal) == (0.07, 0.015, 0.0, 1.57)


def test_the_module_expansion_numbers_sites_after_the_scene_own():
    data = {"modules": {"m": {"kind": 1, "side": "right"}},
            "components": {"body": {"type": "kirigami_body", "params": {"n_width": 6}},
                           "act": {"type": "actuator_chamber"},
                           "s": {"type": "stimuli", "params": {"site_x": [0.0, 0.1], "site_y": [0.0, 0.0],
                                                               "site_normal": [0.0, 0.0]}}},
            "connections": [{"from": "act.extension", "to": "body.extension"},
                            {"from": "act.extension_rate", "to": "body.extension_rate"}]}
    problems = []
    out = builder.expand(problems, data)
    assert problems == []
    assert out["components"]["m"]["params"]["n_width"] == 6 and out["components"]["m"]["params"]["side"] == "right"
    assert {"from": "s.irradiance_2", "to": "m_strip.irradiance"} in out["connections"]
    assert {"from": "s.temperature_2", "to": "m_strip.ambient_temperature"} in out["connections"]
    assert len(out["components"]["s"]["params"]["site_x"]) == 3
    spec = builder._module_spec(problems, "m", data["modules"]["m"])
    assert spec == builder.ModuleSpec("m", 1, "right", 5, 4, None, data["modules"]["m"])

"""Control modules (components/modules.py) and the [modules] shorthand (cosim/robot/builder.py): the partial
constraint's balance against its closed forms, the rigid lock against the body's own rigid constraint,
exact rates, the module kinds' directions, and the loader's messages."""

from __future__ import annotations

import math

import numpy as np
import pytest

import cosim
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, load, loads
from cosim.components.bending import sector_bending
from strip_length import scene as bench_scene


def _module_scene(modules: str, fidelity="table", heat="145 degC", duration=20.0, extra="") -> str:
    head, _, _ = bench_scene(45.0, 24.0, duration).partition("[modules.m]")
    head = head.replace('fidelity = "table"', f'fidelity = "{fidelity}"')
    head = head.replace('heat_temperature = ["24 degC"]', f'heat_temperature = ["{heat}"]')
    return head + modules + extra


@pytest.fixture(scope="module")
def hot_45():
    sc = loads(bench_scene(45.0, 145.0))
    return sc, cosim.run(sc)


@pytest.mark.slow
def test_hot_strip_balance_is_the_force_balance(hot_45):
    """At every output the constrained squares' extension solves F_r(e) + T(S(e)) = F_r(eps), with the
    strip's tension from its own outputs (two paths: the DAE's row and a float root-find)."""
    sc, res = hot_45
    module = next(c for c in sc.components if c.name == "m")
    from cosim.components.materials import taut
    p = module.params
    for i in (5, 100, -1):
        eps, e = float(res["actuator.extension"][i]), float(res["m.local_extension"][i])
        k, rest = float(res["m_strip.stiffness"][i]), float(res["m_strip.rest_length"][i])

        def residual(x):
            return (module.resistance(p, x) + k * taut(module.span_of(p, x) - rest) - module.resistance(p, eps))
        lo, hi = -0.05, eps
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if residual(mid) < 0 else (lo, mid)
        assert e == pytest.approx(0.5 * (lo + hi), abs=1e-6)
        assert float(res["m_strip.tension"][i]) == pytest.approx(k * taut(module.span_of(p, e) - rest), rel=1e-6)
    # hot: the strip (rest 29.5 mm < the 31.1 mm closed span) holds the squares about shut: nearly the lock
    eps = float(res["actuator.extension"][-1])
    rigid = sector_bending(1.0 + eps, 1.0, 4, 4)
    assert float(res["body.bending"][-1]) == pytest.approx(rigid, rel=0.05)
    assert float(res["m.constraint"][-1]) > 0.95


def test_bending_rate_is_the_derivative_of_bending(hot_45):
    """body.bending_rate (exact, from the module's implicit rate) = d alpha/dt of the recorded alpha."""
    _, res = hot_45
    t, a, r = res.time, np.asarray(res["body.bending"]), np.asarray(res["body.bending_rate"])
    numeric = np.gradient(a, t)
    inner = slice(5, -5)
    assert np.max(np.abs(numeric[inner] - r[inner])) < 1e-3 * np.max(np.abs(r)) + 1e-5


def test_cold_strip_is_slack():
    """A 55 mm strip at 24 degC never reaches its span: the body stays straight (smooth tail only)."""
    res = cosim.run(loads(bench_scene(55.0, 24.0)))
    assert np.max(np.abs(res["body.bending"])) < math.radians(0.05)
    assert np.max(np.abs(res["m_strip.tension"])) < 1e-3


@pytest.mark.slow
def test_lock_equals_the_bodys_rigid_constraint():
    """Module 6 (sector fidelity) is the closed form, and the body's own rigid 1 x 4 constraint agrees."""
    lock = loads(_module_scene('[modules.lock]\nkind = 6\nside = "right"\nfirst = 5\nsquares = 4\n', "sector"))
    names = {c.name for c in lock.components}
    assert "lock" in names and not any(n.startswith("lock_") for n in names)
    res = cosim.run(lock)
    eps = np.asarray(res["actuator.extension"])
    assert np.allclose(res["body.bending"], -sector_bending(1.0 + eps, 1.0, 4, 4), rtol=1e-12, atol=1e-15)
    rigid = cosim.run(loads(_module_scene("", "sector").replace('constraint_side = "none"',
                                                                 'constraint_side = "right"')))
    # the rigid body's force comes from the constrained lattice's table (a stiffer body): compare at equal eps
    eps_rigid = np.asarray(rigid["actuator.extension"])
    inside = eps < eps_rigid[-1]
    assert np.allclose(np.interp(eps[inside], eps_rigid, rigid["body.bending"]), res["body.bending"][inside],
                       rtol=1e-4, atol=1e-7)


@pytest.mark.slow
def test_module_2_steers_away_and_module_3_has_two_strips():
    text = _module_scene('[modules.away]\nkind = 2\nside = "left"\nfirst = 5\nsquares = 4\n'
                         'strip = { initial_temperature = "145 degC" }\n')
    res = cosim.run(loads(text))
    assert float(res["body.bending"][-1]) < -math.radians(3.0)       # heat on the left, turns right
    sc = loads(_module_scene('[modules.eyes]\nkind = 3\nfirst = 5\nsquares = 4\n'))
    names = {c.name for c in sc.components}
    assert {"eyes_left", "eyes_right", "eyes_left_strip", "eyes_right_strip"} <= names
    stimuli = next(c for c in sc.components if c.name == "stimuli")
    assert [round(math.degrees(v)) for v in stimuli.params.site_normal] == [45, -45]


def test_scene_without_modules_has_no_thermal_states():
    from cosim.solver.simulate import build
    system = build(load(bundled("crawler")))
    names = [v.name for v in system.variables]
    assert names   # the crawler's own states are there
    assert not any("temperature" in n or "local_extension" in n for n in names)
    assert all(c.type_name not in ("lce_strip", "control_module", "stimuli") for c in system.components)


@pytest.mark.parametrize("module, key, words", [
    ('kind = 8\nside = "left"', "modules.m.kind", "expected one of"),
    ('kind = 4\nfiller = 3', "modules.m.filler", "expected a table"),
    ('kind = 9', "modules.m.kind", "expected one of"),
    ('kind = 1\nside = "up"', "modules.m.side", "'left' or 'right'"),
    ('kind = 1\nsqares = 4', "modules.m.sqares", "did you mean 'squares'"),
    ('kind = 1\nfirst = nan', "modules.m.first", "whole number"),
    ('kind = 1\nsquares = inf', "modules.m.squares", "whole number"),
    ('kind = 1\nsite_normal = "x"', "modules.m.site_normal", "cannot read"),
    ('kind = 1\nfirst = 12\nsquares = 4', "components.m.params.squares", "run past"),
    ('kind = 1\nstrip = { length = "-3 mm" }', "components.m_strip.params.length", ""),
])
def test_bad_modules_are_refused_by_key(module, key, words):
    with pytest.raises(SceneError) as err:
        loads(_module_scene(f"[modules.m]\n{module}\n"))
    text = str(err.value)
    assert key in text and words in text


@pytest.mark.slow
@pytest.mark.parametrize("kind, region", [(4, "water"), (5, "solvent")])
def test_swelling_modules_bend_toward_their_side(kind, region):
    """Module 4 (hydrogel, soaked) / 5 (PDMS) on the left in their liquid: the weave shortens and holds
    the left squares (bending > 0), and the woven strip's rest length is L (1 - kappa s)."""
    world = (f'[components.stimuli]\ntype = "stimuli"\nparams = {{ {region}_x = [0.07], {region}_y = [0.0], '
             f'{region}_radius = ["1 m"] }}\n')
    text = _module_scene(f'[modules.m]\nkind = {kind}\nside = "left"\nfirst = 5\nsquares = 4\n'
                         'filler = { initial_uptake = 1.0 }\n')
    head, _, rest = text.partition("[components.stimuli]")
    text = head + world + rest[rest.index("[modules.m]"):]
    res = cosim.run(loads(text))
    strain = np.asarray(res["m_filler.swelling_strain"])
    assert strain[-1] == pytest.approx(0.2 if kind == 4 else 0.3, rel=1e-3)
    assert np.allclose(res["m_strip.rest_length"], 0.045 * (1.0 - strain), rtol=1e-12)
    # hydrogel (1.2 swelling: rest 36 mm) is taut only above ~16 % strain, PDMS (1.3: 31.5 mm) from the start
    assert float(res["body.bending"][-1]) > math.radians(0.5 if kind == 4 else 5.0)
    # the rate, away from the squares' contact band |e| < 2e-3 (its C1 ramp bends the rate within a few
    # hundredths of a second, finer than the 0.1 s output the numerical derivative sees)
    t, a, r = res.time, np.asarray(res["body.bending"]), np.asarray(res["body.bending_rate"])
    e = np.asarray(res["m.local_extension"])
    far = np.convolve(np.abs(e) > 2e-3, np.ones(5), "same") == 5
    far[:2] = far[-2:] = False
    assert far.sum() > 20
    assert np.max(np.abs(np.gradient(a, t)[far] - r[far])) < 1e-3 * np.max(np.abs(r)) + 1e-5

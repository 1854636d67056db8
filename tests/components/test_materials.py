"""Responsive materials (components/materials.py): closed forms of the lumped heat balance and the
first-order uptakes, judged against the solver's own tolerances; the transition, stiffness and
tension laws against their definitions and [SM] numbers; the Fig. S18 timing; a scene without
materials assembles no thermal states; bad input refused before solving.

Accuracy measure as in test_verification.py: max |(y - y_true)/(atol + rtol |y_true|)| < 5 with
atol = rtol * nominal (300 K for temperatures, 1 for fractions).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, load, loads
from cosim.solver.simulate import build
from cosim.components.materials import (LCE_MATERIALS, STEFAN_BOLTZMANN, actuation_strain, mask_transmittance,
                                  stiffness_scale, taut, transition_fraction)

ROOT = Path(__file__).resolve().parents[2]
T_ROOM = 297.15            # 24 degC
RTOL = 1e-8
BACKENDS = ["native", "reference"]


def error(y, y_true, nominal, rtol=RTOL):
    return np.abs((y - y_true) / (rtol * nominal + rtol * np.abs(y_true))).max()


def bench(film: str = 'material = "cnt_lce"', world: str = "", duration: float = 300.0, rtol: float = RTOL,
          extra: str = "", dt: float = 1.0):
    """One lamp 320 mm from a film facing it (on 0-120 s unless ``world`` says otherwise)."""
    world = world or ('lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = ["320 mm"], lamp_off = ["120 s"], '
                      'site_x = [0.0], site_y = [0.0], site_normal = ["90 deg"]')
    return loads(f"""
[environment]
temperature = "24 degC"
[solver]
rtol = {rtol}
[experiment]
duration = {duration}
output_interval = {dt}
[components.world]
type = "stimuli"
params = {{ {world} }}
[components.film]
type = "lce_strip"
params = {{ {film} }}
[[connections]]
from = "world.irradiance_0"
to = "film.irradiance"
[[connections]]
from = "world.temperature_0"
to = "film.ambient_temperature"
{extra}
""")


# -- the heat balance -------------------------------------------------------------------------

@pytest.mark.parametrize("backend", BACKENDS)
def test_step_response_is_the_first_order_closed_form_on_and_off(backend):
    # the linear law (radiation folded into h = 40 W/(m^2 K), the alternative calibration of Fig. S18)
    # convection chosen so that with the conduction to the body, g = 3.14 W/(m^2 K), the loss is 40 in all
    g = end_conduction_closed_form()
    r = cosim.run(bench(f'material = "cnt_lce", radiation = false, heat_transfer = {40.0 - g!r}'), backend=backend)
    e = float(r["world.irradiance_0"][0])
    tau = 1100.0 * 1500.0 * 1e-3 / 40.0                 # rho c t / (h + g) = 41.25 s
    dT = 0.9 * e / 40.0                                  # eta E / (h + g)
    t = r.time
    on = T_ROOM + dT * (1.0 - np.exp(-np.minimum(t, 120.0) / tau))
    truth = np.where(t <= 120.0, on, T_ROOM + (on - T_ROOM) * np.exp(-(t - 120.0) / tau))
    assert error(r["film.temperature"], truth, 300.0) < 5
    assert list(r.event_time) == [120.0]


def end_conduction_closed_form(k=0.2, t=1e-3, length=0.045, h0=25.0):
    """Two fins from the strip's mid-point to its clamped ends, per irradiated area: 2 k t m tanh(m L/2)/L."""
    m = math.sqrt(h0 / (k * t))
    return 2.0 * k * t * m * math.tanh(m * length / 2.0) / length


def test_radiation_option_settles_where_the_full_balance_does():
    # the default losses (natural convection 2 x 1.42 (dT/H)^(1/4), conduction g, radiation from both
    # faces): the steady state solves eta E = (h(dT) + g) dT + eps sigma 2 (T^4 - T_a^4)
    r = cosim.run(bench('material = "cnt_lce"', duration=900.0,
                        world='lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = ["320 mm"], site_x = [0.0], '
                              'site_y = [0.0], site_normal = ["90 deg"]'))
    e = float(r["world.irradiance_0"][0])
    g = end_conduction_closed_form()
    lo, hi = T_ROOM, 600.0
    for _ in range(200):        # bisection on the monotone balance
        mid = 0.5 * (lo + hi)
        dT = mid - T_ROOM
        h = 2 * 1.42 * (math.sqrt(dT * dT + 1.0) / 0.015) ** 0.25
        net = 0.9 * e - (h + g) * dT - 0.9 * STEFAN_BOLTZMANN * 2 * (mid ** 4 - T_ROOM ** 4)
        lo, hi = (mid, hi) if net > 0 else (lo, mid)
    assert r["film.temperature"][-1] == pytest.approx(lo, rel=1e-6)
    # and radiation cools: cooler than the same losses without it
    assert lo < T_ROOM + 0.9 * e / (2 * 1.42 * ((lo - T_ROOM) / 0.015) ** 0.25 + g)


# -- the transition, stiffness and tension laws ------------------------------------------------

def test_transition_is_zero_at_the_reference_smooth_and_saturating():
    centre, width = 353.15, 16.0
    assert transition_fraction(T_ROOM, centre, width, T_ROOM) == 0.0
    temps = np.linspace(250.0, 500.0, 251)
    f = np.array([transition_fraction(T, centre, width, T_ROOM) for T in temps])
    s0 = 1.0 / (1.0 + math.exp(-(T_ROOM - centre) / width))
    closed = (1.0 / (1.0 + np.exp(-(temps - centre) / width)) - s0) / (1.0 - s0)
    np.testing.assert_allclose(f, closed, rtol=1e-13, atol=1e-15)
    assert np.all(np.diff(f) > 0) and f[-1] > 0.9998
    # docs/facts.md Gaps 8: centred at ~80 degC, 30-40 % above ~120 degC
    eps = lambda T: actuation_strain(T, 0.35, centre, width, T_ROOM)
    assert eps(centre) == pytest.approx(0.35 * (0.5 - s0) / (1 - s0), rel=1e-14)
    assert 0.30 <= eps(393.15) <= 0.35 and eps(418.15) > 0.34
    # solvent and heat combine as 1 - (1 - f)(1 - phi): either alone is itself, both saturate
    assert actuation_strain(T_ROOM, 0.35, centre, width, T_ROOM, 1.0) == pytest.approx(0.35, rel=1e-15)
    both = actuation_strain(centre, 0.35, centre, width, T_ROOM, 0.5)
    assert both == pytest.approx(0.35 * (1 - (1 - eps(centre) / 0.35) * 0.5), rel=1e-14)


@pytest.mark.parametrize("material, hot, cold_force, hot_force", [
    ("cnt_lce", 418.15, 50.0, 10.0),     # [SM] Fig. S19A: 50 N -> 10 N, 24 -> 145 degC
    ("lce", 423.15, 60.0, 10.0),         # [SM] Fig. S20A: 60 N -> 10 N, 24 -> 150 degC
])
def test_stiffness_falls_from_the_cold_to_the_hot_force(material, hot, cold_force, hot_force):
    m = LCE_MATERIALS[material]
    ratio = m.hot_force / m.cold_force
    assert (m.cold_force, m.hot_force, m.hot_temperature) == (cold_force, hot_force, hot)
    scale = lambda T: stiffness_scale(T, ratio, hot, 353.15, 16.0, T_ROOM)
    assert scale(T_ROOM) == 1.0
    assert cold_force * scale(hot) == pytest.approx(hot_force, rel=1e-14)
    temps = np.linspace(T_ROOM, 500.0, 50)
    s = np.array([scale(T) for T in temps])
    assert np.all(np.diff(s) < 0) and s[-1] > 0


def test_strip_outputs_blocked_tension_and_slack_span():
    # heated by a heat source to 145 degC (the film sits at its centre), clamped (span unconnected)
    hot = ('heat_temperature = ["145 degC"], heat_x = [0.0], heat_y = [0.0], site_x = [0.0], site_y = [0.0], '
           'site_normal = ["90 deg"]')
    r = cosim.run(bench(world=hot, duration=600.0))
    T = r["film.temperature"][-1]
    assert T == pytest.approx(418.15, rel=1e-6)
    eps = r["film.actuation_strain"][-1]
    scale = r["film.stiffness_scale"][-1]
    assert r["film.max_force"][-1] == pytest.approx(10.0, rel=1e-5)
    # blocked force E(T) A eps / (1 - eps): 4.7 N (the 1.8 N scale of [SM] Fig. S23C is of that order);
    # the smooth ramp adds delta^2 / (4 x) to the stretch x = L eps, 1e-5 of it here
    x = 0.045 * eps
    k = 3e6 * scale * 15e-3 * 1e-3 / (0.045 * (1 - eps))
    assert r["film.tension"][-1] == pytest.approx(k * 0.5 * (x + math.sqrt(x * x + 1e-8)), rel=1e-12)
    assert r["film.tension"][-1] == pytest.approx(k * x, rel=2e-5)
    assert r["film.rest_length"][-1] == pytest.approx(0.045 * (1 - eps), rel=1e-14)
    # cold, the strip is slack at its own length: the ramp leaves delta / 2 of stretch at x = 0
    assert r["film.tension"][0] == pytest.approx(3e6 * 15e-6 / 0.045 * 0.5e-4, rel=1e-12)
    assert taut(-0.01) == pytest.approx(0.25e-8 / 0.01, rel=1e-4) and taut(0.01) == pytest.approx(0.01 + 0.25e-8 / 0.01, rel=1e-4)


# -- first-order uptakes --------------------------------------------------------------------

@pytest.mark.parametrize("backend", BACKENDS)
def test_pristine_lce_contracts_in_toluene_with_first_order_uptake(backend):
    solvent = ('solvent_x = [0.0], solvent_y = [0.0], solvent_radius = ["100 mm"], solvent_on = ["10 s"], '
               'solvent_off = ["400 s"], site_x = [0.0], site_y = [0.0], site_normal = ["90 deg"]')
    extra = '[[connections]]\nfrom = "world.solvent_0"\nto = "film.solvent"'
    r = cosim.run(bench('material = "lce"', world=solvent, duration=800.0, extra=extra), backend=backend)
    t, w = r.time, r["world.solvent_0"][20]
    assert w == pytest.approx(1.0, abs=1e-8)
    tau = 120.0
    up = w * (1 - np.exp(-np.clip(t - 10.0, 0.0, None) / tau))
    phi400 = w * (1 - math.exp(-390.0 / tau))
    truth = np.where(t <= 400.0, up, phi400 * np.exp(-(t - 400.0) / tau))
    assert error(r["film.solvent_uptake"], truth, 1.0) < 5
    # at room temperature the strain is the solvent's alone: eps_max phi
    np.testing.assert_allclose(r["film.actuation_strain"], 0.35 * r["film.solvent_uptake"], rtol=1e-12, atol=1e-15)
    assert list(r.event_name) == ["solvent_0_on", "solvent_0_off"]


def _swelling(material, liquid, extra_params=""):
    return loads(f"""
[solver]
rtol = {RTOL}
[experiment]
duration = 3000.0
output_interval = 10.0
[components.world]
type = "stimuli"
params = {{ {liquid}_x = [0.0], {liquid}_y = [0.0], {liquid}_radius = ["0.1 m"], {liquid}_off = ["1000 s"],
            site_x = [0.0], site_y = [0.0], site_normal = [0.0] }}
[components.strip]
type = "swelling_strip"
params = {{ material = "{material}" {extra_params} }}
[[connections]]
from = "world.{liquid}_0"
to = "strip.exposure"
""".replace("\n            ", " "))


@pytest.mark.parametrize("material, liquid, tau, ratio", [("hydrogel", "water", 2400.0, 1.2),
                                                          ("pdms", "solvent", 240.0, 1.3)])
def test_swelling_is_first_order_uptake_with_its_own_time_constant(material, liquid, tau, ratio):
    r = cosim.run(_swelling(material, liquid, ', release_time_constant = "100 s"'))
    t = r.time
    w = r[f"world.{liquid}_0"][0]
    phi_off = w * (1 - math.exp(-1000.0 / tau))
    truth = np.where(t <= 1000.0, w * (1 - np.exp(-t / tau)), phi_off * np.exp(-(t - 1000.0) / 100.0))
    assert error(r["strip.uptake"], truth, 1.0) < 5
    np.testing.assert_allclose(r["strip.swelling_strain"], (ratio - 1) * r["strip.uptake"], rtol=1e-14)
    assert r["strip.swollen_length"].max() == pytest.approx(0.045 * (1 + (ratio - 1) * phi_off), rel=1e-6)


def test_mask_transmittance_rises_with_temperature():
    cold, hot = 0.05, 0.9
    assert mask_transmittance(T_ROOM, cold, hot, 353.15, 16.0, T_ROOM) == cold
    assert mask_transmittance(500.0, cold, hot, 353.15, 16.0, T_ROOM) == pytest.approx(hot, abs=1e-3)
    # a masked strip under the lamp: cold mask passes 5 %, so the strip barely warms; the mask's own
    # low absorptance keeps it below the transition under light alone ([SM] Fig. S35: light only -> straight)
    masked = bench(extra="""
[components.mask]
type = "lce_mask"
[[connections]]
from = "world.irradiance_0"
to = "mask.irradiance"
[[connections]]
from = "world.temperature_0"
to = "mask.ambient_temperature"
[[connections]]
from = "mask.transmittance"
to = "film.transmittance"
""", duration=120.0)
    r = cosim.run(masked)
    e = float(r["world.irradiance_0"][0])
    assert r["mask.temperature"][-1] < 353.15
    tm = r["mask.transmittance"]
    assert tm[0] == pytest.approx(cold, rel=1e-12) and np.all(np.diff(tm) >= 0)
    assert r["film.temperature"][-1] < T_ROOM + 0.9 * tm.max() * e / 25.0 + 1e-9


# -- Fig. S18 ---------------------------------------------------------------------------------

def _experiment():
    spec = importlib.util.spec_from_file_location("lce_kinetics", ROOT / "experiments" / "lce_kinetics.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)     # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("law", ["radiation", "linear"])
def test_fig_s18_strain_is_steady_about_100_s_after_on_and_zero_within_160_s_after_off(law):
    exp = _experiment()
    linear = {f"film_{d}": {"params": {"radiation": False, "heat_transfer": 40.0}} for d in exp.DISTANCES_MM}
    r = cosim.run(load(bundled("lce_kinetics"), {"components": linear} if law == "linear" else None))
    rows = {d: exp.kinetics(r, d) for d in exp.DISTANCES_MM}
    # [SM] Fig. S18A: steady ~100 s after light on (the 320 mm reference distance within +-25 s; all
    # three between 40 and 150 s), back to zero (< 2 % of the plateau, a trace's visible zero) within
    # 160 s after light off. (< 1 % takes up to 171 s at 420 mm since natural convection weakens near
    # the room's temperature: docs/validation.md carries both.)
    assert 75.0 <= rows[320].steady_95 <= 125.0
    for k in rows.values():
        assert 40.0 <= k.steady_95 <= 150.0
        assert k.zero_2 <= 160.0
        assert k.zero_2 >= 60.0          # a gradual return, not a jump
    # nearer is brighter, hotter and contracts more; the plateau saturates near eps_max = 0.35
    assert rows[270].plateau > rows[320].plateau > rows[420].plateau
    assert 0.30 < rows[320].plateau < 0.35
    # inverse square with the aperture's near field R_e^2 = R_a^2 (m + 1)/2 (components/environment.py)
    near2 = 0.05 ** 2 * (math.log(2.0) / -math.log(math.cos(math.radians(30.0))) + 1.0) / 2.0
    assert rows[270].irradiance / rows[420].irradiance == pytest.approx((0.42 ** 2 + near2) / (0.27 ** 2 + near2),
                                                                        rel=1e-12)


# -- structure and refusals -------------------------------------------------------------------

def test_a_scene_without_materials_has_no_thermal_states():
    plain = build(load(bundled("oscillator")))
    assert not [v.name for v in plain.variables if v.name.endswith(".temperature") and v.kind == "state"]
    assert not [v.name for v in plain.variables if "uptake" in v.name]
    with_film = build(bench())
    assert [v.name for v in with_film.variables if v.kind == "state"] == ["film.temperature"]
    pristine = build(bench('material = "lce"'))
    assert [v.name for v in pristine.variables if v.kind == "state"] == ["film.temperature", "film.solvent_uptake"]


@pytest.mark.parametrize("film, key, words", [
    ('material = "graphene"', "material", "expected one of"),
    ('material = "lce", absorptance = 1.5', "absorptance", "at most 1"),
    ('transition_temperature = "10 degC"', "transition_temperature", "above the reference"),
    ('heat_transfer = -4.0', "heat_transfer", "positive"),
    ('hot_temperature = "20 degC"', "hot_temperature", "above the reference"),
    ('transition_width = "16 delta_degC"', "transition_width", ""),
])
def test_bad_material_input_is_refused_before_solving(film, key, words):
    with pytest.raises(SceneError) as info:
        bench(film)
    text = str(info.value)
    assert f"components.film.params.{key}" in text and words in text


def test_bad_swelling_input_is_refused():
    with pytest.raises(SceneError) as info:
        _swelling("cellulose", "water")
    assert "components.strip.params.material" in str(info.value)
    with pytest.raises(SceneError) as info:
        _swelling("pdms", "solvent", ", swelling_ratio = 0.8")
    assert "components.strip.params.swelling_ratio" in str(info.value)

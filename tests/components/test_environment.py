"""The environment (components/environment.py): lamps, heat sources, regions and the sensing geometry.

Closed forms of the irradiance (inverse square, the cos^m beam, one-sided incidence), the heat field
and the regions, evaluated from the component's own output expressions (no solving); the schedules
as time events of a solved run; the loop closed through the robot's pose (a turning robot's left
site sees the lamp only while the lamp is on its left); bad input refused before solving.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

import cosim
from cosim.core import expr as E
from cosim.core.component import Component, Environment, Equations, Symbols, Var, param
from cosim.core.errors import SceneError
from cosim.io.scene import Experiment, Scene, SolverSettings, loads
from cosim.compiler.assembly import Connection
from cosim.components.environment import (Stimuli, StimuliParams, body_to_world, heat_profile, irradiance,
                                    region_fraction)

from test_components import Allocator

P, EFF, HALF = 600.0, 0.85, math.radians(30.0)
M = math.log(2.0) / -math.log(math.cos(HALF))          # cos^m(30 deg) = 1/2
PEAK = EFF * P * (M + 1.0) / (2.0 * math.pi)           # W/sr on the axis
APERTURE = 0.05                                        # m, the lamps' default aperture radius R_a
LEFT = math.pi / 2


def near2(m=M):
    """R_e^2 = R_a^2 (m + 1)/2 of the finite aperture (components/environment.py)."""
    return APERTURE ** 2 * (m + 1.0) / 2.0


def on_axis(d):
    return PEAK / (d ** 2 + near2())


def world(**params) -> Stimuli:
    return Stimuli("world", StimuliParams(**params), Environment(temperature=297.15))


def sense(comp: Stimuli, pose=(0.0, 0.0, 0.0), modes=None) -> dict[str, float]:
    """The component's outputs evaluated at a pose (x, y, heading[, bending, length]; default a straight
    0.14 m body), with every entry switched as ``modes`` says (default: all on)."""
    alloc = Allocator()
    s = Symbols(comp, alloc)
    outputs = comp.equations(s).outputs
    leaves = alloc.leaves()
    for name, value in zip(("x", "y", "heading", "bending", "length"), (*pose, 0.0, 0.14)[:5] if len(pose) == 3
                           else pose):
        leaves[("in", f"world.{name}")] = value
    for slot, _ in comp.mode_slots:
        leaves[("modevar", ("world", slot))] = float((modes or {}).get(slot, 1))
    return {k: E.evaluate(v, leaves) for k, v in outputs.items()}


def one_site(normal=LEFT, **lamp):
    base = dict(lamp_power=(P,), lamp_x=(0.0,), lamp_y=(0.32,), site_x=(0.0,), site_y=(0.0,),
                site_z=(0.0,), site_normal=(normal,))
    return world(**{**base, **lamp})


# -- the irradiance ---------------------------------------------------------------------------

@pytest.mark.parametrize("d", [0.2, 0.27, 0.32, 0.42, 1.5])
def test_on_axis_irradiance_is_the_beam_peak_over_distance_squared(d):
    # the lamp at (0, d) aims at the origin (default target), the site there faces it
    out = sense(one_site(lamp_y=(d,)))
    assert out["irradiance_0"] == pytest.approx(on_axis(d), rel=1e-12)   # the directions' 1e-6 R_a softening
    # far from the aperture, the inverse square of the beam peak: I(0)/d^2 to within R_e^2/d^2
    assert out["irradiance_0"] * d ** 2 / PEAK == pytest.approx(1.0, abs=1.01 * near2() / d ** 2)
    # 600 W at 320 mm: 4.31 kW/m^2, 0.934 of the bare inverse square's 4.61 (docs/facts.md Gaps 12)
    assert on_axis(0.32) == pytest.approx(4306.5, rel=1e-5)


def test_irradiance_is_the_beam_gain_times_the_isotropic_lamp():
    # the calibration factor stated: E d^2 = G eta_r P / (4 pi) far away, G = 2 (m + 1) = 11.6 at 30 deg
    from cosim.components.environment import GAIN_BOUNDS, beam_gain
    assert beam_gain(HALF) == pytest.approx(2.0 * (M + 1.0), rel=1e-15) == pytest.approx(11.64, abs=0.01)
    far = sense(one_site(lamp_y=(30.0,)))["irradiance_0"]
    assert far * 30.0 ** 2 == pytest.approx(beam_gain(HALF) * EFF * P / (4.0 * math.pi), rel=1e-5)
    assert GAIN_BOUNDS[0] <= beam_gain(HALF) <= GAIN_BOUNDS[1]
    # the bounds: a Lambertian (60 deg) lamp is 4, a 15 deg spot 42
    assert beam_gain(math.radians(60.0)) == pytest.approx(4.0, rel=1e-12)
    assert beam_gain(math.radians(15.0)) == pytest.approx(41.99, abs=0.005)


def test_at_the_aperture_the_irradiance_is_its_exitance():
    # on the axis at r -> 0 the finite aperture delivers its mean exitance eta_r P/(pi R_a^2) (65 kW/m^2),
    # for every beam; a Lambertian beam is the uniform disc's exact law M R^2/(r^2 + R^2) at every distance
    exitance = EFF * P / (math.pi * APERTURE ** 2)
    for half in (HALF, math.radians(15.0), math.radians(60.0)):
        near = sense(one_site(lamp_y=(1e-4,), lamp_half_angle=(half,)))["irradiance_0"]   # 0.1 mm away
        assert near == pytest.approx(exitance, rel=1e-5)
    for d in (0.01, 0.05, 0.2):
        lam = sense(one_site(lamp_y=(d,), lamp_half_angle=(math.radians(60.0),)))["irradiance_0"]
        assert lam == pytest.approx(exitance * APERTURE ** 2 / (d ** 2 + APERTURE ** 2), rel=1e-6)


def test_inverse_square_between_two_distances_and_superposition():
    near, far = (sense(one_site(lamp_y=(d,)))["irradiance_0"] for d in (0.27, 0.42))
    assert near / far == pytest.approx((0.42 ** 2 + near2()) / (0.27 ** 2 + near2()), rel=1e-12)
    # two lamps add: the same two lamps as one scene's two entries, both aimed at the site
    both = sense(world(lamp_power=(P, P), lamp_x=(0.0, 0.0), lamp_y=(0.27, 0.42), site_x=(0.0,),
                       site_y=(0.0,), site_z=(0.0,), site_normal=(LEFT,)))["irradiance_0"]
    assert both == pytest.approx(near + far, rel=1e-12)


def test_a_site_senses_only_from_its_own_side():
    lamp_left = dict(lamp_y=(0.32,))
    assert sense(one_site(normal=-LEFT, **lamp_left))["irradiance_0"] == 0.0      # facing right: shaded
    assert sense(one_site(normal=LEFT, **lamp_left))["irradiance_0"] > 0.0
    # oblique incidence: the normal 60 deg off the ray gives cos 60 = 1/2 of the facing value
    tilted = sense(one_site(normal=LEFT - math.radians(60.0), **lamp_left))["irradiance_0"]
    assert tilted == pytest.approx(0.5 * on_axis(0.32), rel=1e-12)
    # a normal exactly perpendicular to the ray (grazing): nothing
    assert sense(one_site(normal=0.0, **lamp_left))["irradiance_0"] == pytest.approx(0.0, abs=1e-9)


def test_beam_spread_halves_the_intensity_at_the_half_angle_and_is_dark_behind():
    # the lamp at the origin aims along +x; sites on a 0.4 m circle, each facing the lamp
    d = 0.4
    for angle, expected in ((0.0, 1.0), (HALF, 0.5), (math.radians(60.0), math.cos(math.radians(60.0)) ** M),
                            (math.radians(120.0), 0.0), (math.pi, 0.0)):
        x, y = d * math.cos(angle), d * math.sin(angle)
        comp = world(lamp_power=(P,), lamp_x=(0.0,), lamp_y=(0.0,), lamp_target_x=(1.0,), lamp_target_y=(0.0,),
                     site_x=(x,), site_y=(y,), site_z=(0.0,), site_normal=(angle + math.pi,))
        assert sense(comp)["irradiance_0"] == pytest.approx(expected * on_axis(d), rel=1e-13, abs=1e-12)
    # a narrower beam concentrates the same power: the on-axis value grows with m + 1
    narrow = sense(one_site(lamp_half_angle=(math.radians(15.0),)))["irradiance_0"]
    m15 = math.log(2.0) / -math.log(math.cos(math.radians(15.0)))
    assert narrow / on_axis(0.32) == pytest.approx((m15 + 1.0) / (M + 1.0) * (0.32 ** 2 + near2())
                                                   / (0.32 ** 2 + near2(m15)), rel=1e-13)


def test_the_beam_carries_the_radiated_power():
    # integrate I(theta) over the forward hemisphere numerically: eta_r P (the profile's normalisation)
    theta = np.linspace(0.0, math.pi / 2, 200_001)
    intensity = PEAK * np.cos(theta) ** M
    power = np.trapezoid(intensity * 2 * math.pi * np.sin(theta), theta)
    assert power == pytest.approx(EFF * P, rel=1e-9)


def test_lamp_height_enters_the_distance_but_not_the_side():
    # a lamp 0.24 m above a site 0.32 m away horizontally, aimed at it: r = 0.4, incidence 0.32/0.4
    comp = one_site(lamp_z=(0.24,), lamp_target_z=(0.0,))
    assert sense(comp)["irradiance_0"] == pytest.approx(on_axis(0.4) * 0.32 / 0.4, rel=1e-12)


# -- pose, heat, regions ----------------------------------------------------------------------

def test_body_to_world_rotates_and_translates():
    x, y = body_to_world(0.1, -0.2, math.pi / 2, 0.03, 0.01)
    assert (x, y) == (pytest.approx(0.1 - 0.01), pytest.approx(-0.2 + 0.03))


def test_the_pose_moves_the_sites_and_swaps_the_sides():
    # lamp at (0, 0.32); a left site (body y = +20 mm) and a right site (-20 mm)
    comp = world(lamp_power=(P,), lamp_x=(0.0,), lamp_y=(0.32,), site_x=(0.0, 0.0), site_y=(0.02, -0.02),
                 site_z=(0.0, 0.0), site_normal=(LEFT, -LEFT))
    ahead = sense(comp, pose=(0.0, 0.0, 0.0))
    assert ahead["irradiance_1"] == 0.0
    # the lamp aims at the origin and the left site sits on that axis (x = 0), 0.30 m from the lamp
    assert ahead["irradiance_0"] == pytest.approx(on_axis(0.30), rel=1e-13)
    turned = sense(comp, pose=(0.0, 0.0, math.pi))      # heading 180 deg: the right site now faces the lamp
    assert turned["irradiance_0"] == 0.0
    assert turned["irradiance_1"] == pytest.approx(on_axis(0.30), rel=1e-13)
    # translation: the robot 0.1 m nearer the lamp
    near = sense(comp, pose=(0.0, 0.1, 0.0))
    assert near["irradiance_0"] == pytest.approx(on_axis(0.20), rel=1e-12)


def test_heat_source_raises_the_local_ambient_with_a_gaussian_profile():
    comp = world(heat_temperature=(418.15,), heat_x=(0.1,), heat_y=(0.0,), heat_radius=(0.05,),
                 site_x=(0.0, 0.0), site_y=(0.0, 0.05), site_z=(0.0, 0.0), site_normal=(LEFT, LEFT))
    out = sense(comp, pose=(0.05, 0.0, 0.0))      # site 0 at the distance R from the centre
    assert out["temperature_0"] == pytest.approx(297.15 + 121.0 * math.exp(-0.5), rel=1e-12)
    assert out["temperature_1"] == pytest.approx(297.15 + 121.0 * math.exp(-1.0), rel=1e-12)   # d = R sqrt 2
    assert sense(comp, pose=(0.1, 0.0, 0.0))["temperature_0"] == pytest.approx(418.15, rel=1e-15)
    # off: the environment's temperature exactly
    assert sense(comp, modes={"heat_0": 0})["temperature_0"] == 297.15
    assert heat_profile(0.0, 0.0, 0.05) == 1.0


def test_regions_are_smooth_discs_and_unite():
    # on the rim: 1/2 up to the centre regularisation, d = sqrt(R^2 + (w/1000)^2) = R + 1.25e-10 m
    assert region_fraction(0.1, 0.0, 0.1, 0.005) == pytest.approx(0.5 - 0.5 * 1.25e-10 / 0.005, rel=1e-6)
    assert region_fraction(0.0, 0.0, 0.1, 0.005) == pytest.approx(1.0, abs=1e-8)          # centre: tanh(-20)
    assert region_fraction(0.2, 0.0, 0.1, 0.005) < 1e-17                                  # far outside
    comp = world(water_x=(0.0, 0.1), water_y=(0.0, 0.0), water_radius=(0.1, 0.1), solvent_x=(1.0,),
                 solvent_y=(0.0,), solvent_radius=(0.05,), site_x=(0.0,), site_y=(0.0,), site_z=(0.0,),
                 site_normal=(LEFT,))
    out = sense(comp, pose=(0.1, 0.0, 0.0))       # on the first disc's rim, at the second's centre
    f1, f2 = region_fraction(0.1, 0.0, 0.1, 0.005), region_fraction(0.0, 0.0, 0.1, 0.005)
    assert out["water_0"] == pytest.approx(1 - (1 - f1) * (1 - f2), rel=1e-15)
    assert out["solvent_0"] < 1e-17
    assert sense(comp, pose=(1.0, 0.0, 0.0))["solvent_0"] == pytest.approx(1.0, abs=1e-8)


# -- schedules (time events) and the loop through the pose ------------------------------------

def _scene(components, connections=(), duration=10.0, dt=0.5, rtol=1e-8):
    return Scene("env", "", components, [Connection(a, b, f"c{k}") for k, (a, b) in enumerate(connections)],
                 SolverSettings(rtol=rtol), Experiment(duration=duration, output_interval=dt))


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_schedules_switch_exactly_at_their_times(backend):
    comp = world(lamp_power=(P, P), lamp_x=(0.0, 0.0), lamp_y=(0.32, 0.42), lamp_on=(1.25, 0.0),
                 lamp_off=(3.7, 6.123456789), heat_temperature=(400.0,), heat_x=(0.0,), heat_y=(0.0,),
                 heat_on=(2.5,), site_x=(0.0,), site_y=(0.0,), site_z=(0.0,), site_normal=(LEFT,))
    # (a scene needs one state: the turning robot at rate 0 carries it)
    r = cosim.run(_scene([comp, TurningRobot("robot", TurningRobot.Params(rate=0.0))], duration=8.0, dt=0.25),
                  backend=backend)
    assert list(r.event_time) == [1.25, 2.5, 3.7, 6.123456789]          # to the bit
    assert list(r.event_name) == ["lamp_0_on", "heat_0_on", "lamp_0_off", "lamp_1_off"]
    t, e = r.time, r["world.irradiance_0"]
    expected = np.where((t >= 1.25) & (t < 3.7), on_axis(0.32), 0.0) + np.where(t < 6.123456789, on_axis(0.42), 0.0)
    np.testing.assert_allclose(e, expected, rtol=1e-12)
    np.testing.assert_array_equal(r["world.temperature_0"], np.where(t >= 2.5, 400.0, 297.15))


class TurningRobot(Component):
    """A test stand-in for the gait: a robot at a fixed point turning at a constant rate."""

    @dataclass(frozen=True, kw_only=True)
    class Params:
        rate: float = param(0.5, unit="rad/s", doc="turn rate")

    type_name = "turning_robot"
    states = (Var("heading", "rad", "heading", 1.0),)

    def initial(self):
        return {"heading": 0.0}

    def equations(self, s):
        from cosim.core.component import Row
        return Equations(rows=[Row(s.dx.heading - s.p.rate, 1.0)])


def test_the_loop_closes_through_the_pose_a_turning_robot_sees_the_lamp_from_one_side():
    # lamp due left of the robot (0, 0.32), aimed at it; a left-facing site at the robot's centre:
    # E(psi) = E0 max(0, cos psi) as the robot turns (the site's normal is psi + 90 deg)
    comp = world(lamp_power=(P,), lamp_x=(0.0,), lamp_y=(0.32,), site_x=(0.0,), site_y=(0.0,), site_z=(0.0,),
                 site_normal=(LEFT,))
    r = cosim.run(_scene([comp, TurningRobot("robot")], [("robot.heading", "world.heading")],
                         duration=4 * math.pi, dt=0.05))
    psi = r["robot.heading"]
    np.testing.assert_allclose(psi, 0.5 * r.time, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(r["world.irradiance_0"], on_axis(0.32) * np.maximum(np.cos(psi), 0.0),
                               rtol=1e-12, atol=1e-9 * on_axis(0.32))
    assert (r["world.irradiance_0"] == 0.0).sum() > 0.4 * len(psi)       # the far half of each turn: dark


# -- refusals -----------------------------------------------------------------------------------

def _load(params: str, film: bool = False):
    return loads(f"""
[components.world]
type = "stimuli"
params = {{ {params} }}
""" + ('[components.film]\ntype = "lce_strip"\n' if film else ""))


@pytest.mark.parametrize("params, key, words", [
    ('lamp_power = ["-600 W"], lamp_x = [0.0], lamp_y = [0.3]', "lamp_power[0]", "positive"),
    ('lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = [0.3], lamp_on = ["5 s"], lamp_off = ["2 s"]',
     "lamp_off[0]", "later than"),
    ('lamp_power = ["600 W", "600 W"], lamp_x = [0.0], lamp_y = [0.3, 0.4]', "lamp_x", "one value per entry"),
    ('lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = [0.3], lamp_half_angle = ["1 deg", "2 deg"]',
     "lamp_half_angle", "expected 1"),
    ('lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = [0.0], lamp_target_x = [0.0], lamp_target_y = [0.0]',
     "lamp_target_x[0]", "aims at itself"),
    ('site_x = [0.0], site_y = [0.0]', "site_normal", "one value per entry"),
    ('heat_temperature = ["150 degC"], heat_x = [0.0], heat_y = [0.0], heat_on = ["-1 s"]', "heat_on[0]",
     "negative"),
    ('lamp_power = ["600 W"], lamp_x = ["1 kg"], lamp_y = [0.3]', "lamp_x[0]", ""),
])
def test_bad_input_is_refused_before_solving_with_the_key_named(params, key, words):
    with pytest.raises(SceneError) as info:
        _load(params, film=True)
    text = str(info.value)
    assert f"components.world.params.{key}" in text and words in text


def test_a_scene_with_stimuli_loads_with_units():
    scene = _load('lamp_power = ["600 W"], lamp_x = ["0 mm"], lamp_y = ["320 mm"], lamp_off = ["4 min"], '
                  'site_x = ["10 mm"], site_y = ["20 mm"], site_normal = ["90 deg"]', film=True)
    comp = scene.components[0]
    assert comp.params.lamp_off == (240.0,) and comp.params.site_normal == (pytest.approx(LEFT),)
    assert comp.params.lamp_half_angle == (pytest.approx(HALF),) and comp.params.lamp_target_z == (0.0,)
    assert [te.time for te in comp.time_events()] == [240.0]


def test_bind_moves_a_lamp_switch_and_its_power_without_recompiling():
    from cosim.compiler.assembly import assemble
    comp = world(lamp_power=(P,), lamp_x=(0.0,), lamp_y=(0.32,), lamp_on=(1.0,), lamp_off=(3.0,), site_x=(0.0,),
                 site_y=(0.0,), site_z=(0.0,), site_normal=(LEFT,))
    scene = _scene([comp, TurningRobot("robot", TurningRobot.Params(rate=0.0))], duration=5.0, dt=0.5)
    base = assemble(scene.components, scene.connections)
    moved = base.bind({"world.lamp_off": (2.25,), "world.lamp_power": (300.0,)})
    assert moved.c_source == base.c_source
    r = cosim.run(scene, system=moved)
    assert list(r.event_time) == [1.0, 2.25]
    t = r.time
    np.testing.assert_allclose(r["world.irradiance_0"], np.where((t >= 1.0) & (t < 2.25), on_axis(0.32) / 2, 0.0),
                               rtol=1e-12)
    # a switch moved to t = 0 removes the 'on' event: a structural change, refused with the component named
    with pytest.raises(SceneError, match="components.world"):
        base.bind({"world.lamp_on": (0.0,)})


def test_a_site_inside_the_lamp_stays_finite():
    # the robot driven into the lamp: finite, and never above the aperture's exitance (65 kW/m^2)
    comp = one_site()
    exitance = EFF * P / (math.pi * APERTURE ** 2)
    for dy in (0.0, 1e-9, 1e-4, 0.01):
        out = sense(comp, pose=(0.0, 0.32 - dy, 0.0))
        assert math.isfinite(out["irradiance_0"]) and 0.0 <= out["irradiance_0"] <= exitance * (1.0 + 1e-12)
    # 6 cm away the aperture law holds as anywhere else
    assert sense(comp, pose=(0.0, 0.32 - 0.06, 0.0))["irradiance_0"] == pytest.approx(on_axis(0.06), rel=1e-6)


def test_a_scene_of_stimuli_alone_is_refused_before_solving():
    with pytest.raises(SceneError, match="components.world: the scene has nothing to solve"):
        _load('lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = [0.3], site_x = [0.0], site_y = [0.0], '
              'site_normal = [0.0]')


def test_sites_ride_the_bent_body_and_their_normals_turn_with_it():
    from cosim.components.environment import arc_point
    # a body of length 0.14 m bent by alpha: the circle of radius L/alpha through the rear end
    L, alpha, s, b = 0.14, math.radians(15.0), 0.07, 0.02
    kappa = alpha / L
    x, y, phi = arc_point(L, alpha, s, b)
    assert phi == pytest.approx(kappa * s, rel=1e-15)
    assert x == pytest.approx(math.sin(kappa * s) / kappa - b * math.sin(kappa * s), rel=1e-12)
    assert y == pytest.approx((1 - math.cos(kappa * s)) / kappa + b * math.cos(kappa * s), rel=1e-12)
    # the series branch joins the exact one, and a straight body is the rigid frame
    for a in (0.9e-4 * L / s, 1.1e-4 * L / s):
        xs, ys, _ = arc_point(L, a, s, b)
        k = a / L
        assert xs == pytest.approx(math.sin(k * s) / k - b * math.sin(k * s), rel=1e-13)
        assert ys == pytest.approx((1 - math.cos(k * s)) / k + b * math.cos(k * s), rel=1e-8)
    assert arc_point(L, 0.0, s, b) == (s, b, 0.0)
    # the lamp due left; a left-facing site at the middle of the body turns away from it by phi
    comp = world(lamp_power=(P,), lamp_x=(0.07,), lamp_y=(1.0,), lamp_target_x=(0.07,), lamp_target_y=(0.0,),
                 site_x=(s,), site_y=(0.0,), site_z=(0.0,), site_normal=(LEFT,))
    px, py = math.sin(kappa * s) / kappa, (1 - math.cos(kappa * s)) / kappa
    dx, dy = 0.07 - px, 1.0 - py
    r = math.hypot(dx, dy)
    n = (math.cos(LEFT + kappa * s), math.sin(LEFT + kappa * s))
    cos_theta = dy / r                      # the beam points along -y
    expected = PEAK * cos_theta ** M * (n[0] * dx + n[1] * dy) / r / (r ** 2 + near2())
    assert sense(comp, pose=(0.0, 0.0, 0.0, alpha, L))["irradiance_0"] == pytest.approx(expected, rel=1e-13)

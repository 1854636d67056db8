"""The robot's world: lamps, heat sources, water and solvent regions, and what a module senses.

One component, ``type = "stimuli"``, holds every stimulus of a scene as data (parallel lists, one
entry per lamp, heat source or region; the counts are structural, every value a runtime parameter)
and the body-frame *sites* where modules sit. Given the robot's pose (x, y, heading of the rear end:
inputs, from the planar gait; unconnected they are 0, a bench test in the world frame) and the
body's shape (its bending alpha and length L: the sites ride the body's arc, their normals turn with
it; unconnected, a straight body) it outputs, for each site k, what that site senses:

* ``irradiance_k`` [W/m^2]: the sum over the lamps that are on of
  E = I(theta) * max(0, n . u) / r^2 -- inverse-square falloff, the lamp's beam profile I(theta)
  (theta between the lamp's axis and the ray to the site) and the incidence on the site's own side
  (u the unit vector from the site to the lamp, n the site's outward horizontal normal: the body
  shades a module from a lamp on the other side, n . u <= 0);
* ``temperature_k`` [K]: the local ambient temperature, the scene's [environment] temperature raised
  by every heat source that is on (a Gaussian field around a floor point);
* ``water_k``, ``solvent_k`` [1]: how far the site is immersed in water / solvent (toluene), 0..1,
  from smoothly bounded discs on the floor.

Each entry switches on at ``*_on`` and off at ``*_off`` (one window per entry; a lamp switched
several times is several entries at the same place). Every switch is a time event: the solver stops
exactly there and the entry's on/off mode flips (mode slots ``lamp_0``, ``heat_0``, ``water_0``,
``solvent_0``, ...). A scene without this component assembles none of it; the component itself has
no states (the materials in components/materials.py carry the kinetics).

Beam profile (a reflector lamp): I(theta) = eta_r P (m + 1)/(2 pi) cos^m(theta) for theta < 90 deg,
0 behind the lamp, so that the radiated power over the forward hemisphere is eta_r P exactly; the
exponent follows from the beam's half-intensity half-angle theta_h, cos^m(theta_h) = 1/2, i.e.
m = ln 2 / (-ln cos theta_h) (the Lambertian m = 1 is theta_h = 60 deg). Source: the generalised
Lambertian (Phong) emitter, e.g. Moreno & Sun, Opt. Express 16, 1808 (2008).

The lamp from its electrical power up (docs/facts.md Gaps 12): eta_r P is what it radiates (the radiant
efficiency of a halogen lamp), and the one calibration factor is the beam's on-axis gain over an
isotropic lamp of the same radiated power, G = I(0) 4 pi / (eta_r P) = 2 (m + 1) (:func:`beam_gain`):
11.6 for the 30 deg half-angle of the Fig. S18 calibration, bounded by 4 (a bare lamp before a flat
mirror, m = 1) and 42 (a 15 deg spot): :data:`GAIN_BOUNDS`. Near the lamp the inverse-square law is
replaced by the finite aperture's (radius R_a): E = I(theta) cos(incidence) / (r^2 + R_e^2) with
R_e^2 = R_a^2 (m + 1)/2, which is inverse square far away (relative change R_e^2/r^2) and at r -> 0
the mean exitance eta_r P/(pi R_a^2) of the aperture, the most a passive reflector can deliver; for the
Lambertian m = 1 it is the exact on-axis irradiance of a uniform disc, M R_a^2/(r^2 + R_a^2).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import IntEnum

from cosim.components.gait import body_point, body_to_world
from cosim.core import expr as E
from cosim.core.component import Component, Equations, Input, TimeEvent, Var, param

_POSITION = dict(unit="m", minimum=-1e3, maximum=1e3)


class Switch(IntEnum):
    OFF = 0
    ON = 1


# -- the physics (cosim.core.expr; every function also works on floats) -----------------------------

def arc_point(length, bending, s, b):
    """Point of a body bent into a circular arc (total turning alpha over its length L, curvature
    alpha/L, docs/design.md §3 "the body is an arc"): at arc length s from the rear end and offset b to the
    left, in the rear end's frame, with the tangent's turn phi = alpha s / L there:
    (s sin(phi)/phi - b sin(phi), s (1 - cos(phi))/phi + b cos(phi)), phi. The gait's arc
    (components.gait.body_point) at arc fraction s / L: the one place the body's geometry is written."""
    px, py, _, _ = body_point(length, bending, s / length, b)
    return px, py, bending * s / length


def beam_exponent(half_angle):
    """m of the cos^m beam from its half-intensity half-angle: cos^m(theta_h) = 1/2."""
    return math.log(2.0) / -E.log(E.cos(half_angle))


#: the beam gain 2 (m + 1) of a reflector lamp: from a bare lamp before a flat mirror (Lambertian,
#: m = 1) to a 15 deg half-angle spot (docs/facts.md Gaps 12)
GAIN_BOUNDS = (4.0, 42.0)


def beam_gain(half_angle):
    """On-axis intensity over that of an isotropic lamp radiating the same power, G = 2 (m + 1)."""
    return 2.0 * (beam_exponent(half_angle) + 1.0)


def near_field_radius2(aperture, exponent):
    """R_e^2 = R_a^2 (m + 1)/2: E(r = 0) on the axis is then the aperture's mean exitance eta_r P/(pi R_a^2)."""
    return aperture * aperture * (exponent + 1.0) / 2.0


def lamp_intensity(power, efficiency, exponent, cos_theta):
    """Radiant intensity [W/sr] at angle theta off the lamp's axis:
    I = eta_r P (m + 1)/(2 pi) cos^m theta for cos theta > 0, else 0 (the back of the reflector)."""
    peak = efficiency * power * (exponent + 1.0) / (2.0 * math.pi)
    return E.where(E.gt(cos_theta, 0.0), peak * E.power(E.maximum(cos_theta, 1e-12), exponent), 0.0)


def irradiance(power, efficiency, half_angle, lamp, target, site, normal, aperture):
    """Irradiance [W/m^2] of one lamp on a site facing the horizontal unit vector ``normal``.

    lamp, target, site: (x, y, z) [m] of the lamp, the point it aims at and the site.
    E = I(theta) max(0, n . u) / (r^2 + R_e^2): r the lamp-site distance, u = (lamp - site)/r,
    cos theta = a . (site - lamp)/r with a the lamp's unit axis, R_e the aperture's near-field radius
    (module docstring: inverse square far from the aperture, its exitance at it). The directions use r
    softened by 1e-6 R_a, which only keeps a site at the lamp's centre finite (and its derivatives too)."""
    dx, dy, dz = (lamp[k] - site[k] for k in range(3))
    r2 = dx * dx + dy * dy + dz * dz
    r = E.sqrt(r2 + (1e-6 * aperture) ** 2)
    ax, ay, az = (target[k] - lamp[k] for k in range(3))
    a = E.sqrt(ax * ax + ay * ay + az * az)
    cos_theta = -(ax * dx + ay * dy + az * dz) / (a * r)
    facing = E.maximum((normal[0] * dx + normal[1] * dy) / r, 0.0)
    exponent = beam_exponent(half_angle)
    intensity = lamp_intensity(power, efficiency, exponent, cos_theta)
    return intensity * facing / (r2 + near_field_radius2(aperture, exponent))


def heat_profile(dx, dy, radius):
    """Shape of a heat source's ambient field, exp(-d^2 / (2 R^2)) at floor distance d (1 at the
    centre, 0.61 at d = R): the local ambient temperature is T_env + (T_source - T_env) times this."""
    return E.exp(-(dx * dx + dy * dy) / (2.0 * radius * radius))


def region_fraction(dx, dy, radius, edge):
    """Immersion 0..1 of a point at floor offset (dx, dy) from a disc's centre:
    (1 - tanh((d - R)/w))/2 with d = sqrt(dx^2 + dy^2 + (w/1000)^2) (smooth at the centre):
    1 inside, 1/2 on the rim, 0 outside, over a band of width about w."""
    d = E.sqrt(dx * dx + dy * dy + (1e-3 * edge) ** 2)
    return 0.5 * (1.0 - E.tanh((d - radius) / edge))


def union(fractions):
    """Combined exposure to several regions, 1 - prod(1 - f_i): 0..1, smooth, each alone itself."""
    out = 1.0
    for f in fractions:
        out = out * (1.0 - f)
    return 1.0 - out


# -- the component ----------------------------------------------------------------------------

def _list(unit, doc, source="scene data", **bounds):
    return param((), unit=unit, doc=doc, source=source, **bounds)


@dataclass(frozen=True, kw_only=True)
class StimuliParams:
    lamp_power: tuple = _list("W", "electrical power of each lamp", "600 W lamp [SM] Figs. S24, S31", positive=True,
                              maximum=1e5)
    lamp_x: tuple = _list(doc="lamp position x (world frame)", **_POSITION)
    lamp_y: tuple = _list(doc="lamp position y (world frame)", **_POSITION)
    lamp_z: tuple = _list(doc="lamp height above the floor (default 0: level with the sites)", **_POSITION)
    lamp_target_x: tuple = _list(doc="point the lamp aims at, x (default: the world origin)", **_POSITION)
    lamp_target_y: tuple = _list(doc="point the lamp aims at, y (default: the world origin)", **_POSITION)
    lamp_target_z: tuple = _list(doc="point the lamp aims at, z (default: the lamp's height, a level beam)",
                                 **_POSITION)
    lamp_half_angle: tuple = _list("rad", "half-intensity half-angle of the beam (default 30 deg, a reflector "
                                   "lamp; beam gain 2 (m + 1) = 11.6)", "calibrated to Fig. S18 within docs/facts.md "
                                   "Gaps 12's bounds (gain 4-42)", minimum=1e-3, maximum=1.5)
    lamp_efficiency: tuple = _list("1", "radiated fraction of the electrical power (default 0.85)",
                                   "Lit. (L) halogen/incandescent lamps radiate 80-90 % of their input",
                                   positive=True, maximum=1.0)
    lamp_on: tuple = _list("s", "time each lamp switches on (default 0: on from the start)", nonnegative=True)
    lamp_off: tuple = _list("s", "time each lamp switches off (omitted: never)", nonnegative=True)
    lamp_aperture: float = param(0.05, unit="m", positive=True, maximum=1.0,
                                 doc="radius R_a of the lamps' exit aperture (reflector opening): near it the "
                                     "irradiance tends to the aperture's exitance instead of the inverse-square law",
                                 source="Est. (docs/facts.md Gaps 12: a 600 W reflector lamp opens about 100 mm)")
    heat_temperature: tuple = _list("K", "ambient temperature at the centre of each heat source",
                                    "Est.: the modules were tested up to 145 degC ([SM] Figs. S21-S23)")
    heat_x: tuple = _list(doc="heat source centre x (world frame)", **_POSITION)
    heat_y: tuple = _list(doc="heat source centre y (world frame)", **_POSITION)
    heat_radius: tuple = _list("m", "heat source field radius R (Gaussian; default 50 mm)", positive=True,
                               maximum=1e3)
    heat_on: tuple = _list("s", "time each heat source switches on (default 0)", nonnegative=True)
    heat_off: tuple = _list("s", "time each heat source switches off (omitted: never)", nonnegative=True)
    water_x: tuple = _list(doc="water region (disc) centre x", **_POSITION)
    water_y: tuple = _list(doc="water region (disc) centre y", **_POSITION)
    water_radius: tuple = _list("m", "water region radius", positive=True, maximum=1e3)
    water_on: tuple = _list("s", "time each water region appears (default 0)", nonnegative=True)
    water_off: tuple = _list("s", "time each water region is removed (omitted: never)", nonnegative=True)
    solvent_x: tuple = _list(doc="solvent (toluene) region centre x", **_POSITION)
    solvent_y: tuple = _list(doc="solvent (toluene) region centre y", **_POSITION)
    solvent_radius: tuple = _list("m", "solvent region radius", positive=True, maximum=1e3)
    solvent_on: tuple = _list("s", "time each solvent region appears (default 0)", nonnegative=True)
    solvent_off: tuple = _list("s", "time each solvent region is removed (omitted: never)", nonnegative=True)
    region_edge: float = param(0.005, unit="m", positive=True, doc="width of the regions' smooth rim",
                               source="Est. (a wetted margin of a few mm)")
    site_x: tuple = _list(doc="sensing site: arc length from the body's rear end (forward; straight body: body "
                                 "frame x)", **_POSITION)
    site_y: tuple = _list(doc="sensing site: offset to the left of the body's centre line (straight body: body "
                                 "frame y)", **_POSITION)
    site_z: tuple = _list(doc="sensing site height (default 0: level with the lamps' default height)", **_POSITION)
    site_normal: tuple = _list("rad", "direction of the site's outward normal relative to the body's local tangent "
                               "(+90 deg = facing left, -90 deg = right)", minimum=-10.0, maximum=10.0)


_DEFAULTS = {"lamp_z": 0.0, "lamp_half_angle": math.radians(30.0), "lamp_efficiency": 0.85, "lamp_on": 0.0,
             "heat_radius": 0.05, "heat_on": 0.0, "water_on": 0.0, "solvent_on": 0.0, "site_z": 0.0}

#: family -> (its required lists, its optional lists: a per-entry default, or omitted for none)
_LISTS = {
    "lamp": (("lamp_power", "lamp_x", "lamp_y"),
             ("lamp_z", "lamp_target_x", "lamp_target_y", "lamp_target_z", "lamp_half_angle", "lamp_efficiency",
              "lamp_on", "lamp_off")),
    "heat": (("heat_temperature", "heat_x", "heat_y"), ("heat_radius", "heat_on", "heat_off")),
    "water": (("water_x", "water_y", "water_radius"), ("water_on", "water_off")),
    "solvent": (("solvent_x", "solvent_y", "solvent_radius"), ("solvent_on", "solvent_off")),
    "site": (("site_x", "site_y", "site_normal"), ("site_z",)),
}
SWITCHED = ("lamp", "heat", "water", "solvent")   # the families with on/off windows (and mode slots)


# -- the entries as records (values: the component's floats, or runtime symbols of ``s.p``) --------------

@dataclass(frozen=True)
class Lamp:
    power: object
    efficiency: object
    half_angle: object
    position: tuple     # (x, y, z)
    target: tuple       # (x, y, z) it aims at


@dataclass(frozen=True)
class HeatSource:
    temperature: object
    x: object
    y: object
    radius: object


@dataclass(frozen=True)
class Region:
    """A water or solvent disc on the floor."""

    x: object
    y: object
    radius: object


@dataclass(frozen=True)
class SensingSite:
    x: object           # arc length from the rear end
    y: object           # offset to the left
    z: object           # height
    normal: object      # outward normal relative to the body's local tangent


@dataclass(frozen=True)
class Window:
    """When entry ``index`` of a ``family`` is on: from ``on`` to ``off`` (None: never off)."""

    family: str
    index: int
    on: float
    off: float | None

    @property
    def slot(self) -> str:
        return f"{self.family}_{self.index}"


def lamps(p, n: int) -> list[Lamp]:
    """The ``n`` lamps of the parameters ``p`` (the component's, or its runtime slots ``s.p``, which hold
    no empty list: hence the count from the component)."""
    return [Lamp(p.lamp_power[k], p.lamp_efficiency[k], p.lamp_half_angle[k], (p.lamp_x[k], p.lamp_y[k], p.lamp_z[k]),
                 (p.lamp_target_x[k], p.lamp_target_y[k], p.lamp_target_z[k])) for k in range(n)]


def heat_sources(p, n: int) -> list[HeatSource]:
    return [HeatSource(p.heat_temperature[k], p.heat_x[k], p.heat_y[k], p.heat_radius[k]) for k in range(n)]


def water_regions(p, n: int) -> list[Region]:
    return [Region(p.water_x[k], p.water_y[k], p.water_radius[k]) for k in range(n)]


def solvent_regions(p, n: int) -> list[Region]:
    return [Region(p.solvent_x[k], p.solvent_y[k], p.solvent_radius[k]) for k in range(n)]


def sensing_sites(p, n: int) -> list[SensingSite]:
    return [SensingSite(p.site_x[k], p.site_y[k], p.site_z[k], p.site_normal[k]) for k in range(n)]


def windows(p) -> list[Window]:
    """Every switched entry's window, family by family (:data:`SWITCHED`; ``p``: the component's
    parameters, with their defaults filled)."""
    out = []
    for family, on, off in (("lamp", p.lamp_on, p.lamp_off), ("heat", p.heat_on, p.heat_off),
                            ("water", p.water_on, p.water_off), ("solvent", p.solvent_on, p.solvent_off)):
        out += [Window(family, k, t, off[k] if off else None) for k, t in enumerate(on)]
    return out


class Stimuli(Component):
    """Lamps, heat sources, water and solvent regions, and the sensing sites (module docstring)."""

    type_name = "stimuli"
    Params = StimuliParams
    inputs = (Input("x", "m", "robot position x (world frame; from the gait)", default=0.0),
              Input("y", "m", "robot position y (world frame; from the gait)", default=0.0),
              Input("heading", "rad", "robot heading psi at the rear end (+ = counter-clockwise; from the gait)",
                    default=0.0),
              Input("bending", "rad", "total turning alpha of the body's arc (+ left; from the body): the sites "
                    "ride the arc", default=0.0),
              Input("length", "m", "body length L between the rear and front ends (from the actuator)",
                    default=0.14))

    def __init__(self, name, params=None, environment=None):
        super().__init__(name, params, environment)
        self.given_params = self.params
        self.problems = self._lengths()
        if not self.problems:
            self.params = dataclasses.replace(self.params, **self._filled())

    # -- declarations ---------------------------------------------------------------------------
    def count(self, family: str) -> int:
        """The number of entries of ``family`` (lamp, heat, water, solvent, site)."""
        return len(getattr(self.params, _LISTS[family][0][0]))

    def _lengths(self) -> list[tuple[str, str]]:
        out = []
        for family, (required, optional) in _LISTS.items():
            n = self.count(family)
            for k in (*required, *optional):
                m = len(getattr(self.params, k))
                if k in required and m != n:
                    out.append((k, f"{m} values for {n} {family} entries (one value per entry expected)"))
                elif k not in required and m not in (0, n):
                    out.append((k, f"{m} values for {n} {family} entries (expected {n}, or none for the default)"))
        return out

    def _filled(self) -> dict:
        """Omitted optional lists as their per-entry defaults (so that every value is a runtime slot):
        a lamp aims level (at its own height) at the world origin unless told otherwise."""
        p, out = self.params, {}
        for family, (_, optional) in _LISTS.items():
            n = self.count(family)
            for k in optional:
                if n and not k.endswith("_off") and not getattr(p, k):
                    out[k] = (_DEFAULTS[k],) * n if k in _DEFAULTS else None
        if "lamp_target_z" in out:
            out["lamp_target_z"] = out.get("lamp_z", p.lamp_z)
        for k in ("lamp_target_x", "lamp_target_y"):
            if k in out:
                out[k] = (0.0,) * self.count("lamp")
        return out

    def check(self):
        if self.problems:
            return self.problems
        out = []
        for w in windows(self.params):
            if w.off is not None and not w.off > w.on:
                out.append((f"{w.family}_off[{w.index}]", f"{w.off:g} s must be later than {w.family}_on[{w.index}] = "
                            f"{w.on:g} s (a schedule's times must increase; a second window is a second entry)"))
        for k, lamp in enumerate(lamps(self.params, self.count("lamp"))):
            if math.hypot(*(t - x for t, x in zip(lamp.target, lamp.position))) < 1e-6:
                out.append((f"lamp_target_x[{k}]", "the lamp aims at itself: give a target point away from the lamp"))
        return out

    def scene_checks(self, components):
        # the stimuli have no states: a scene of nothing else has no equations to integrate
        if all(not (c.states or c.algebraics) for c in components):
            return [("", "the scene has nothing to solve: stimuli only describe the world; add what responds "
                     "to them (lce_strip, lce_mask, swelling_strip) or the robot")]
        return []

    @property
    def extra_mode_slots(self):
        return tuple((f"{family}_{k}", Switch) for family in SWITCHED for k in range(self.count(family)))

    @property
    def outputs(self):
        out = []
        for k in range(self.count("site")):
            out += [Var(f"irradiance_{k}", "W/m^2", f"irradiance on site {k} (its own side)", 1e3),
                    Var(f"temperature_{k}", "K", f"local ambient temperature at site {k}", 300.0),
                    Var(f"water_{k}", "1", f"immersion of site {k} in water (0..1)", 1.0),
                    Var(f"solvent_{k}", "1", f"immersion of site {k} in solvent (0..1)", 1.0)]
        return tuple(out)

    def initial_mode(self):
        return {w.slot: int(Switch.ON if w.on <= 0.0 else Switch.OFF) for w in windows(self.params)}

    def time_events(self):
        out = []
        for w in windows(self.params):
            if w.on > 0.0:
                out.append(TimeEvent(f"{w.slot}_on", float(w.on), ((Switch.OFF, Switch.ON),), w.slot))
            if w.off is not None:
                out.append(TimeEvent(f"{w.slot}_off", float(w.off), ((Switch.ON, Switch.OFF),), w.slot))
        return out

    # -- equations ------------------------------------------------------------------------------
    def sensed(self, s, xb, yb, zb, normal_angle):
        """What a site at arc length xb from the rear end, offset yb to the left and height zb, facing
        ``normal_angle`` relative to the body's local tangent, senses, as expressions: (irradiance,
        ambient temperature, water, solvent). The one place the sensing geometry is written."""
        p = s.p
        along, across, turn = arc_point(s.u.length, s.u.bending, xb, yb)
        px, py = body_to_world(s.u.x, s.u.y, s.u.heading, along, across)
        direction = s.u.heading + turn + normal_angle
        normal = (E.cos(direction), E.sin(direction))

        def on(family, k):
            return E.eq(s.modes[f"{family}_{k}"], float(Switch.ON))

        light = 0.0
        for k, lamp in enumerate(lamps(p, self.count("lamp"))):
            e = irradiance(lamp.power, lamp.efficiency, lamp.half_angle, lamp.position, lamp.target,
                           (px, py, zb), normal, p.lamp_aperture)
            light = light + E.where(on("lamp", k), e, 0.0)
        temperature = s.env.temperature
        for k, heat in enumerate(heat_sources(p, self.count("heat"))):
            rise = (heat.temperature - s.env.temperature) * heat_profile(px - heat.x, py - heat.y, heat.radius)
            temperature = temperature + E.where(on("heat", k), rise, 0.0)
        wet = {family: union(E.where(on(family, k), region_fraction(px - r.x, py - r.y, r.radius, p.region_edge), 0.0)
                             for k, r in enumerate(discs))
               for family, discs in (("water", water_regions(p, self.count("water"))),
                                     ("solvent", solvent_regions(p, self.count("solvent"))))}
        return light, temperature, wet["water"], wet["solvent"]

    def equations(self, s):
        outputs = {}
        for k, site in enumerate(sensing_sites(s.p, self.count("site"))):
            light, temperature, water, solvent = self.sensed(s, site.x, site.y, site.z, site.normal)
            outputs.update({f"irradiance_{k}": light, f"temperature_{k}": temperature,
                            f"water_{k}": water, f"solvent_{k}": solvent})
        return Equations(rows=[], outputs=outputs)

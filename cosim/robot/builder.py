"""The scene shorthand for control modules: ``[modules.NAME]`` tables expanded into components and
connections, in one place (used by cosim/io/scene.py before the components are read).

    [modules.left]
    kind = 1            # 1-7 (components/modules.py); 3 = the two-strip phototaxis module
    side = "left"       # edge it is mounted on (kind 3: ignored, one strip per edge)
    first = 5           # first square under it (0 = rearmost column)
    squares = 4         # squares N_d it spans
    length = "45 mm"    # strip length (every kind but the lock; default 45 mm, [SM] Fig. S21)
    site_normal = "90 deg"   # optional: the strip's face relative to the body's tangent (default +-90, kind 3 +-45)
    strip = { ... }     # optional extra lce_strip parameters
    mask = { ... }      # optional extra lce_mask parameters (kind 7)
    filler = { ... }    # optional extra swelling_strip parameters (kinds 4, 5: initial_uptake = 1 for soaked)
    module = { ... }    # optional extra control_module parameters (anchor_offset, closing_stiffness)

For each module (NAME; kind 3 gives NAME_left and NAME_right) it adds a ``control_module`` NAME with the
body's geometry copied, an ``lce_strip`` NAME_strip (CNT-LCE; pristine LCE for kind 2) or, for kinds 4
and 5, a ``woven_strip`` NAME_strip with its ``swelling_strip`` NAME_filler (hydrogel in water, PDMS in
toluene: the site's water_k / solvent_k), an ``lce_mask`` NAME_mask (kind 7), a sensing site on the stimuli component (created as ``stimuli`` if the scene has
none) at the module's squares and side, and the connections: the body's extension (from what feeds
``body.extension``) into the module, span -> strip -> tension (slope, rate) -> module, shortening
(rate) -> the body's summed input of the constrained edge, the site's irradiance and ambient
temperature (solvent for kind 2) -> the strip (the masked strip of kind 7 sees the light through the
mask and the scene's ambient temperature: the mask insulates it, docs/facts.md §10 AND), and the robot's
pose, bending and length into the stimuli unless the scene wires them already. A scene without
``[modules]`` is left as it is: it assembles none of these states.
"""

from __future__ import annotations

import copy
import difflib
import math
from dataclasses import dataclass, field

from cosim.core import units
from cosim.components.bending import pitch
from cosim.components.body import GEOMETRY, KirigamiBodyParams
from cosim.components.modules import KINDS, SIDES, STRIP_KINDS, SWELLING_KINDS, constrained_edge

_KEYS = ("kind", "side", "first", "squares", "length", "site_normal", "strip", "mask", "filler", "module")
_TABLES = ("strip", "mask", "filler", "module")
_DEFAULT_BODY = KirigamiBodyParams()


# -- the records the expansion works with ------------------------------------------------------------

@dataclass(frozen=True)
class ModuleSpec:
    """One ``[modules.NAME]`` table, checked (``normal``: the site normal [rad], None for the kind's default)."""

    name: str
    kind: int
    side: str
    first: int
    squares: int
    normal: float | None
    table: dict

    def extra(self, key: str) -> dict:
        """The optional parameter table ``key`` (strip, mask, filler, module) of the scene."""
        return self.table.get(key, {})


@dataclass(frozen=True)
class RobotBody:
    """The scene's kirigami body as the modules see it: its name, its geometry parameters as written
    (copied into each module: :data:`cosim.components.body.GEOMETRY`), what feeds its extension, and
    the rest pitch and width that place the sensing sites."""

    name: str
    geometry: dict
    extension: str
    extension_rate: str
    rest_pitch: float
    n_width: float


@dataclass(frozen=True)
class Site:
    """A sensing site on the stimuli component: arc length x, offset y (body frame) and outward normal."""

    x: float
    y: float
    normal: float


@dataclass(frozen=True)
class SiteOutput:
    """What sensing site ``site`` (numbered among this expansion's sites) senses: the stimuli
    component's ``<variable>_<k>`` once the component and the sites before these are known."""

    site: int
    variable: str


@dataclass
class Expansion:
    """What the modules add: components, links (in order: summed inputs add in it) and sites."""

    components: dict = field(default_factory=dict)
    links: list[tuple[str | SiteOutput, str]] = field(default_factory=list)
    sites: list[Site] = field(default_factory=list)

    def link(self, source: str | SiteOutput, target: str) -> None:
        self.links.append((source, target))

    def site(self, site: Site) -> int:
        self.sites.append(site)
        return len(self.sites) - 1


# -- reading the scene --------------------------------------------------------------------------------

def _single(problems, comps: dict, type_name: str, key: str, required: bool) -> str | None:
    names = [n for n, spec in comps.items() if isinstance(spec, dict) and spec.get("type") == type_name]
    if len(names) > 1:
        problems.append((key, f"the scene has {len(names)} {type_name} components ({', '.join(names)}); the module "
                         f"shorthand expects one"))
        return None
    if not names:
        if required:
            problems.append((key, f"modules need a {type_name} component in the scene (none found)"))
        return None
    return names[0]


def _source_of(connections: list, target: str) -> str | None:
    for con in connections:
        if isinstance(con, dict) and con.get("to") == target:
            return con.get("from")
    return None


def _si(value, unit: str, default: float) -> float:
    try:
        return float(units.to_si(value, unit))
    except Exception:   # the component's own parameter check reports it with its key
        return default


def _robot_body(problems, comps: dict, connections: list) -> RobotBody | None:
    """The scene's one kirigami body, fed by the actuator's extension (a problem if not)."""
    body = _single(problems, comps, "kirigami_body", "modules", required=True)
    if body is None:
        return None
    params = comps[body].get("params", {}) if isinstance(comps[body].get("params", {}), dict) else {}
    extension = _source_of(connections, f"{body}.extension")
    extension_rate = _source_of(connections, f"{body}.extension_rate")
    if extension is None or extension_rate is None:
        problems.append(("modules", f"modules read the body's extension: connect {body}.extension and "
                         f"{body}.extension_rate (from the actuator) first"))
        return None
    d = _DEFAULT_BODY
    side_length = _si(params.get("square_side", d.square_side), "m", d.square_side)
    phi0 = _si(params.get("opening_angle", d.opening_angle), "rad", d.opening_angle)
    n_width = _si(params.get("n_width", d.n_width), "1", d.n_width)
    return RobotBody(body, {k: params[k] for k in GEOMETRY if k in params}, extension, extension_rate,
                     pitch(phi0, side_length), n_width)


def _unknown_keys(problems, key: str, spec: dict) -> None:
    for k in spec:
        if k not in _KEYS:
            near = difflib.get_close_matches(k, _KEYS, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else f" (allowed: {', '.join(_KEYS)})"
            problems.append((f"{key}.{k}", f"unknown key{hint}"))


def _bad_placement(problems, key: str, spec: dict, first, squares) -> bool:
    """Report a first square or count that is not a whole number in range, or an extra table that is
    not a table; True if any."""
    bad = False
    for k, v in (("first", first), ("squares", squares)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v != int(v) \
                or v < (0 if k == "first" else 2) or v > 10_000:
            problems.append((f"{key}.{k}", f"{v!r}: expected a whole number "
                             f"{'>= 0' if k == 'first' else '>= 2'} (a square of the body)"))
            bad = True
    for k in _TABLES:
        if k in spec and not isinstance(spec[k], dict):
            problems.append((f"{key}.{k}", f"{spec[k]!r}: expected a table of parameters"))
            bad = True
    return bad


#: what the shorthand sets in each control module itself: its own keys, and the body's geometry
_SET_BY_SHORTHAND = ("kind", "side", "first", "squares")


def _overridden(problems, key: str, table) -> bool:
    """Report a ``module = {...}`` table that sets what the shorthand sets (``module = {kind = 1}`` inside
    a kind-3 module would silently make it another module); True if any."""
    if not isinstance(table, dict):
        return False
    bad = False
    for k in table:
        if k in _SET_BY_SHORTHAND:
            problems.append((f"{key}.module.{k}", f"set by the shorthand itself: give it as {key}.{k}, not in "
                             f"its module table"))
            bad = True
        elif k in GEOMETRY:
            problems.append((f"{key}.module.{k}", "the module's squares are the body's: set it in the body's "
                             "params (the shorthand copies it)"))
            bad = True
    return bad


def _module_spec(problems, name: str, spec) -> ModuleSpec | None:
    """The checked ``[modules.NAME]`` table; None (and problems naming ``modules.NAME.key``) if unusable."""
    key = f"modules.{name}"
    if not isinstance(spec, dict):
        problems.append((key, f"expected a table (kind, side, first, squares, ...), got {spec!r}"))
        return None
    _unknown_keys(problems, key, spec)
    kind = spec.get("kind")
    if isinstance(kind, bool) or kind not in KINDS:
        problems.append((f"{key}.kind", f"{kind!r}: expected one of {', '.join(map(str, KINDS))} "
                         f"([SM] Figs. S46-S51)"))
        return None
    side = spec.get("side", "left")
    if side not in SIDES:
        problems.append((f"{key}.side", f"{side!r}: expected 'left' or 'right'"))
        return None
    first, squares = spec.get("first", 5), spec.get("squares", 4)
    if _bad_placement(problems, key, spec, first, squares):
        return None
    if _overridden(problems, key, spec.get("module")):
        return None
    normal = None
    if "site_normal" in spec:
        try:
            normal = float(units.to_si(spec["site_normal"], "rad"))
        except units.UnitProblem as exc:
            problems.append((f"{key}.site_normal", str(exc)))
            return None
    return ModuleSpec(name, int(kind), side, int(first), int(squares), normal, spec)


# -- building ---------------------------------------------------------------------------------------

def _add_module(problems, comps: dict, out: Expansion, body: RobotBody, spec: ModuleSpec) -> None:
    """The control module(s) of ``spec`` (kind 3: one per edge), each with its strip and sensing site."""
    strips = ((("left", f"{spec.name}_left"), ("right", f"{spec.name}_right")) if spec.kind == 3
              else ((spec.side, spec.name),))
    for mount, mod in strips:
        taken = [n for n in (mod, f"{mod}_strip", f"{mod}_mask", f"{mod}_filler") if n in comps or n in out.components]
        if taken:
            problems.append((f"modules.{spec.name}", f"the expanded component name {taken[0]!r} is already used "
                             f"in the scene"))
            continue
        out.components[mod] = {"type": "control_module", "params": {
            **body.geometry, "kind": spec.kind, "side": mount, "first": spec.first, "squares": spec.squares,
            **spec.extra("module")}}
        out.link(body.extension, f"{mod}.extension")
        out.link(body.extension_rate, f"{mod}.extension_rate")
        edge = constrained_edge(spec.kind, mount)
        for var in ("shortening", "shortening_rate", "shortening_gain"):
            out.link(f"{mod}.{var}", f"{body.name}.{var}_{edge}")
        if spec.kind in STRIP_KINDS:
            _add_strip(out, spec, mod)
            _add_site(out, body, spec, mount, mod)


def _add_strip(out: Expansion, spec: ModuleSpec, mod: str) -> None:
    """The module's strip (CNT-LCE, pristine LCE, or a woven strip with its swelling filler) and its
    tension into the module."""
    strip = f"{mod}_strip"
    length = {"length": spec.table["length"]} if "length" in spec.table else {}
    if spec.kind in SWELLING_KINDS:
        out.components[strip] = {"type": "woven_strip", "params": {**length, **spec.extra("strip")}}
        filler = f"{mod}_filler"
        out.components[filler] = {"type": "swelling_strip", "params": {"material": SWELLING_KINDS[spec.kind][0],
                                                                       **spec.extra("filler")}}
        for var in ("swelling_strain", "swelling_strain_rate"):
            out.link(f"{filler}.{var}", f"{strip}.{var}")
    else:
        out.components[strip] = {"type": "lce_strip", "params": {"material": "lce" if spec.kind == 2 else "cnt_lce",
                                                                 **length, **spec.extra("strip")}}
    out.link(f"{mod}.span", f"{strip}.span")
    for var in ("tension", "tension_slope", "tension_rate"):
        out.link(f"{strip}.{var}", f"{mod}.{var}")


def _add_site(out: Expansion, body: RobotBody, spec: ModuleSpec, mount: str, mod: str) -> None:
    """The module's sensing site (over its squares, on its edge) and what the strip (or its filler, or
    its mask) reads from it."""
    sign = 1.0 if mount == "left" else -1.0
    face = spec.normal if spec.normal is not None else math.radians(45.0 if spec.kind == 3 else 90.0)
    p0 = body.rest_pitch
    k = out.site(Site((spec.first + 0.5 * spec.squares) * p0, sign * 0.5 * (body.n_width - 1.0) * p0,
                      sign * abs(face)))
    strip = f"{mod}_strip"
    if spec.kind in SWELLING_KINDS:
        out.link(SiteOutput(k, SWELLING_KINDS[spec.kind][1]), f"{mod}_filler.exposure")
    elif spec.kind == 7:
        mask = f"{mod}_mask"
        out.components[mask] = {"type": "lce_mask", "params": dict(spec.extra("mask"))}
        out.link(SiteOutput(k, "irradiance"), f"{mask}.irradiance")
        out.link(SiteOutput(k, "temperature"), f"{mask}.ambient_temperature")
        out.link(SiteOutput(k, "irradiance"), f"{strip}.irradiance")
        out.link(f"{mask}.transmittance", f"{strip}.transmittance")
    else:
        out.link(SiteOutput(k, "irradiance"), f"{strip}.irradiance")
        out.link(SiteOutput(k, "temperature"), f"{strip}.ambient_temperature")
    if spec.kind == 2:
        out.link(SiteOutput(k, "solvent"), f"{strip}.solvent")


def _stimuli_params(problems, comps: dict, out: Expansion) -> tuple[str, dict] | None:
    """The stimuli component (created as ``stimuli`` if the scene has none) and its params table."""
    stimuli = _single(problems, comps, "stimuli", "modules", required=False)
    if stimuli is None:
        stimuli = "stimuli"
        if stimuli in comps or stimuli in out.components:
            problems.append(("modules", "the scene has a component named 'stimuli' that is not of type stimuli"))
            return None
        comps[stimuli] = {"type": "stimuli", "params": {}}
    params = comps[stimuli].setdefault("params", {})
    if not isinstance(params, dict):
        return None
    return stimuli, params


def _append_sites(params: dict, sites: list[Site]) -> int:
    """Append ``sites`` to the stimuli's site lists; the number of sites the scene had before."""
    start = len(params.get("site_x", [])) if isinstance(params.get("site_x", []), list) else 0
    for name, values in (("site_x", [s.x for s in sites]), ("site_y", [s.y for s in sites]),
                         ("site_normal", [s.normal for s in sites])):
        old = params.get(name, [])
        params[name] = (list(old) if isinstance(old, list) else []) + values
    if "site_z" in params and isinstance(params["site_z"], list):
        params["site_z"] = list(params["site_z"]) + [0.0] * len(sites)
    return start


def _feed_stimuli(problems, comps: dict, connections: list, body: RobotBody, stimuli: str) -> None:
    """Wire the robot's pose, bending and length into the stimuli unless the scene wires them already."""
    gait = _single(problems, comps, "planar_gait", "modules", required=False)
    wired = {con.get("to") for con in connections if isinstance(con, dict)}
    feeds = {"bending": f"{body.name}.bending"}
    if gait is not None:
        feeds.update(x=f"{gait}.x", y=f"{gait}.y", heading=f"{gait}.heading")
        length = _source_of(connections, f"{gait}.length")
        if length is not None:
            feeds["length"] = length
    for inp, src in feeds.items():
        if f"{stimuli}.{inp}" not in wired:
            connections.append({"from": src, "to": f"{stimuli}.{inp}"})


def _wire_sites(problems, comps: dict, connections: list, body: RobotBody, out: Expansion) -> bool:
    """Add the sites to the stimuli component, then every link (site outputs numbered after the scene's
    own sites) and the stimuli's feeds; False if the stimuli component is unusable."""
    found = _stimuli_params(problems, comps, out)
    if found is None:
        return False
    stimuli, params = found
    start = _append_sites(params, out.sites)
    for source, target in out.links:
        if isinstance(source, SiteOutput):
            source = f"{stimuli}.{source.variable}_{source.site + start}"
        connections.append({"from": source, "to": target})
    _feed_stimuli(problems, comps, connections, body, stimuli)
    return True


def expand(problems: list, data: dict) -> dict:
    """``data`` (the parsed TOML) with its ``[modules]`` expanded (module docstring); problems are
    appended as (key, message) naming ``modules.NAME.key``."""
    modules = data.get("modules")
    if modules is None:
        return data
    if not isinstance(modules, dict):
        problems.append(("modules", f"expected a table of modules ([modules.NAME]), got {modules!r}"))
        return data
    data = copy.deepcopy(data)
    del data["modules"]
    comps = data.setdefault("components", {})
    connections = data.setdefault("connections", []) if isinstance(comps, dict) else None
    if not isinstance(connections, list):
        return data     # the loader reports it
    body = _robot_body(problems, comps, connections)
    if body is None:
        return data
    out = Expansion()
    for name, spec in modules.items():
        module = _module_spec(problems, name, spec)
        if module is not None:
            _add_module(problems, comps, out, body, module)
    if out.sites:
        if not _wire_sites(problems, comps, connections, body, out):
            return data
    else:
        connections.extend({"from": a, "to": b} for a, b in out.links)
    comps.update(out.components)
    return data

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

from cosim.core import units
from cosim.components.bending import pitch
from cosim.components.body import KirigamiBodyParams
from cosim.components.modules import KINDS, SIDES, STRIP_KINDS, SWELLING_KINDS, constrained_edge

_KEYS = ("kind", "side", "first", "squares", "length", "site_normal", "strip", "mask", "filler", "module")
_COPIED = ("n_width", "n_length", "square_side", "opening_angle", "hinge_thickness", "hinge_length",
           "layer_thickness", "c10")
_DEFAULT_BODY = KirigamiBodyParams()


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
    if not isinstance(comps, dict):
        return data     # the loader reports it
    connections = data.setdefault("connections", [])
    if not isinstance(connections, list):
        return data
    body = _single(problems, comps, "kirigami_body", "modules", required=True)
    if body is None:
        return data
    body_params = comps[body].get("params", {}) if isinstance(comps[body].get("params", {}), dict) else {}
    extension = _source_of(connections, f"{body}.extension")
    extension_rate = _source_of(connections, f"{body}.extension_rate")
    if extension is None or extension_rate is None:
        problems.append(("modules", f"modules read the body's extension: connect {body}.extension and "
                         f"{body}.extension_rate (from the actuator) first"))
        return data
    geometry = {k: body_params[k] for k in _COPIED if k in body_params}
    side_length = _si(body_params.get("square_side", _DEFAULT_BODY.square_side), "m", _DEFAULT_BODY.square_side)
    phi0 = _si(body_params.get("opening_angle", _DEFAULT_BODY.opening_angle), "rad", _DEFAULT_BODY.opening_angle)
    n_width = _si(body_params.get("n_width", _DEFAULT_BODY.n_width), "1", _DEFAULT_BODY.n_width)
    p0 = pitch(phi0, side_length)

    stimuli = _single(problems, comps, "stimuli", "modules", required=False)
    sites: list[tuple[float, float, float]] = []
    new: dict = {}
    links: list[tuple[str, str]] = []

    def link(a, b):
        links.append((a, b))

    for name, spec in modules.items():
        key = f"modules.{name}"
        if not isinstance(spec, dict):
            problems.append((key, f"expected a table (kind, side, first, squares, ...), got {spec!r}"))
            continue
        for k in spec:
            if k not in _KEYS:
                near = difflib.get_close_matches(k, _KEYS, n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else f" (allowed: {', '.join(_KEYS)})"
                problems.append((f"{key}.{k}", f"unknown key{hint}"))
        kind = spec.get("kind")
        if isinstance(kind, bool) or kind not in KINDS:
            problems.append((f"{key}.kind", f"{kind!r}: expected one of {', '.join(map(str, KINDS))} "
                             f"([SM] Figs. S46-S51)"))
            continue
        kind = int(kind)
        side = spec.get("side", "left")
        if side not in SIDES:
            problems.append((f"{key}.side", f"{side!r}: expected 'left' or 'right'"))
            continue
        first, squares = spec.get("first", 5), spec.get("squares", 4)
        bad = False
        for k, v in (("first", first), ("squares", squares)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v != int(v) \
                    or v < (0 if k == "first" else 2) or v > 10_000:
                problems.append((f"{key}.{k}", f"{v!r}: expected a whole number "
                                 f"{'>= 0' if k == 'first' else '>= 2'} (a square of the body)"))
                bad = True
        for k in ("strip", "mask", "filler", "module"):
            if k in spec and not isinstance(spec[k], dict):
                problems.append((f"{key}.{k}", f"{spec[k]!r}: expected a table of parameters"))
                bad = True
        if bad:
            continue
        normal = None
        if "site_normal" in spec:
            try:
                normal = float(units.to_si(spec["site_normal"], "rad"))
            except units.UnitProblem as exc:
                problems.append((f"{key}.site_normal", str(exc)))
                continue
        strips = (("left", f"{name}_left"), ("right", f"{name}_right")) if kind == 3 else ((side, name),)
        for mount, mod in strips:
            taken = [n for n in (mod, f"{mod}_strip", f"{mod}_mask", f"{mod}_filler") if n in comps or n in new]
            if taken:
                problems.append((key, f"the expanded component name {taken[0]!r} is already used in the scene"))
                continue
            mparams = {**geometry, "kind": kind, "side": mount, "first": first, "squares": squares, **spec.get("module", {})}
            new[mod] = {"type": "control_module", "params": mparams}
            link(extension, f"{mod}.extension")
            link(extension_rate, f"{mod}.extension_rate")
            edge = constrained_edge(kind, mount)
            link(f"{mod}.shortening", f"{body}.shortening_{edge}")
            link(f"{mod}.shortening_rate", f"{body}.shortening_rate_{edge}")
            link(f"{mod}.shortening_gain", f"{body}.shortening_gain_{edge}")
            if kind not in STRIP_KINDS:
                continue
            strip = f"{mod}_strip"
            length = {"length": spec["length"]} if "length" in spec else {}
            if kind in SWELLING_KINDS:
                new[strip] = {"type": "woven_strip", "params": {**length, **spec.get("strip", {})}}
                filler = f"{mod}_filler"
                new[filler] = {"type": "swelling_strip", "params": {"material": SWELLING_KINDS[kind][0],
                                                                    **spec.get("filler", {})}}
                for out in ("swelling_strain", "swelling_strain_rate"):
                    link(f"{filler}.{out}", f"{strip}.{out}")
            else:
                sparams = {"material": "lce" if kind == 2 else "cnt_lce", **length, **spec.get("strip", {})}
                new[strip] = {"type": "lce_strip", "params": sparams}
            link(f"{mod}.span", f"{strip}.span")
            for out in ("tension", "tension_slope", "tension_rate"):
                link(f"{strip}.{out}", f"{mod}.{out}")
            sign = 1.0 if mount == "left" else -1.0
            face = normal if normal is not None else math.radians(45.0 if kind == 3 else 90.0)
            k = len(sites)
            sites.append(((first + 0.5 * squares) * p0, sign * 0.5 * (n_width - 1.0) * p0, sign * abs(face)))
            site = f"{{stimuli}}.%s_{k}"
            if kind in SWELLING_KINDS:
                link(site % SWELLING_KINDS[kind][1], f"{mod}_filler.exposure")
            elif kind == 7:
                mask = f"{mod}_mask"
                new[mask] = {"type": "lce_mask", "params": dict(spec.get("mask", {}))}
                link(site % "irradiance", f"{mask}.irradiance")
                link(site % "temperature", f"{mask}.ambient_temperature")
                link(site % "irradiance", f"{strip}.irradiance")
                link(f"{mask}.transmittance", f"{strip}.transmittance")
            else:
                link(site % "irradiance", f"{strip}.irradiance")
                link(site % "temperature", f"{strip}.ambient_temperature")
            if kind == 2:
                link(site % "solvent", f"{strip}.solvent")
    if sites:
        if stimuli is None:
            stimuli = "stimuli"
            if stimuli in comps or stimuli in new:
                problems.append(("modules", "the scene has a component named 'stimuli' that is not of type stimuli"))
                return data
            comps[stimuli] = {"type": "stimuli", "params": {}}
        params = comps[stimuli].setdefault("params", {})
        if not isinstance(params, dict):
            return data
        start = len(params.get("site_x", [])) if isinstance(params.get("site_x", []), list) else 0
        for field, j in (("site_x", 0), ("site_y", 1), ("site_normal", 2)):
            old = params.get(field, [])
            params[field] = (list(old) if isinstance(old, list) else []) + [s[j] for s in sites]
        if "site_z" in params and isinstance(params["site_z"], list):
            params["site_z"] = list(params["site_z"]) + [0.0] * len(sites)
        for a, b in links:
            a = a.replace("{stimuli}", stimuli)
            if a.startswith(f"{stimuli}.") and a.rsplit("_", 1)[-1].isdigit():
                var, k = a.rsplit("_", 1)
                a = f"{var}_{int(k) + start}"
            connections.append({"from": a, "to": b})
        gait = _single(problems, comps, "planar_gait", "modules", required=False)
        wired = {con.get("to") for con in connections if isinstance(con, dict)}
        feeds = {"bending": f"{body}.bending"}
        if gait is not None:
            feeds.update(x=f"{gait}.x", y=f"{gait}.y", heading=f"{gait}.heading")
            length = _source_of(connections, f"{gait}.length")
            if length is not None:
                feeds["length"] = length
        for inp, src in feeds.items():
            if f"{stimuli}.{inp}" not in wired:
                connections.append({"from": src, "to": f"{stimuli}.{inp}"})
    else:
        connections.extend({"from": a, "to": b} for a, b in links)
    comps.update(new)
    return data

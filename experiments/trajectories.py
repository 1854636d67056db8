"""Trajectories of the robot with control modules ([SM] Figs. S24-S30): toward light or heat, away from
heat or toluene, toward a switching lamp.

The robot of the bundled ``phototaxis`` scene (stroke_drive 7 -> 17 % every 3 s, 4 x 14 table body,
planar gait) with, per case, its modules (cosim/robot/builder.py, squares 5-8) and stimuli beside the path (as in
experiments/truth_tables.py: a row of four 600 W lamps 200 mm to the left, a 150 degC heat field
centred 200 mm to the left, or a liquid on the left, below):

* ``toward_light``   module 1 (CNT-LCE) left, lamps left           -> turns left  ([SM] Figs. S24, S32)
* ``toward_heat``    module 1 left, heat left                       -> turns left  (Fig. S33)
* ``away_heat``      module 2 (pristine LCE) left, heat left        -> turns right (Fig. S23, Movie S4)
* ``away_toluene``   module 2 left, toluene on the left             -> turns right (Fig. S23D)
* ``switching_lamp`` the bundled phototaxis_stroke scene (module 3; lamp ahead-left 0-150 s, then
                      ahead-right) -> left, then right (Fig. S25)
* ``switching_lamp_pneumatic`` the bundled phototaxis scene (`make run`: the pneumatic robot on
                      body-wide feet; left lamp 0-90 s, then the right one) -> left, then right
* ``toward_water``   module 4 (hydrogel, soaked 2 h before: uptake 1) left, water on the left
                                                                    -> turns left  (Figs. S27, S29)
* ``toward_toluene`` module 5 (PDMS, soaked 15 min before: uptake 1) left, toluene on the left
                                                                    -> turns left  (Figs. S28, S30)
* ``none``           the same robot and lamps without modules       -> straight

The liquid regions are 50 m discs whose edge runs 8 mm left of the centre line (only the left module
is immersed); they run 300 s (PDMS takes toluene up with tau 4 min, pristine LCE with 2 min). Writes
``trajectories.nc`` (a group per case: time, centre x/y, heading, the strips' temperatures) and
``trajectories.png``, and prints per case the
heading change (from 0 and from 50 s), the distance crawled, the largest strip temperature and whether a
strip passed its rated or degradation temperature (components/materials.py: a logged event), and
checks the turn's direction (beyond 5 deg from 50 s on; 2 deg in the liquids, whose edge the robot
crosses as it turns: self-limiting).

    python experiments/trajectories.py [--out DIR]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import xarray as xr

import cosim
from cosim.io.files import atomic_write
from cosim.robot import truth_table
from cosim.io.scene import bundled, loads
import truth_tables as tt

DURATION = 150.0
TOLUENE = '[components.world]\ntype = "stimuli"\nparams = { solvent_x = ["0.4 m"], solvent_y = ["50.008 m"], ' \
          'solvent_radius = ["50 m"] }\n'
CASES = {   # name: (world, modules, expected sign of the turn, what it shows)
    "toward_light": ("light", tt.LEFT.format(kind=1), +1, "module 1, lamps left"),
    "toward_heat": ("heat", tt.LEFT.format(kind=1), +1, "module 1, heat left"),
    "away_heat": ("heat", tt.LEFT.format(kind=2), -1, "module 2, heat left"),
    "away_toluene": ("toluene", tt.LEFT.format(kind=2), -1, "module 2, toluene left"),
    "toward_water": ("water", tt.LEFT.format(kind=4) + "filler = { initial_uptake = 1.0 }\n", +1,
                     "module 4 soaked, water left"),
    "toward_toluene": ("toluene", tt.LEFT.format(kind=5) + "filler = { initial_uptake = 1.0 }\n", +1,
                       "module 5 soaked, toluene left"),
    "none": ("light", "", 0, "no module, lamps left"),
}


def case_text(world: str, modules: str) -> str:
    text = bundled("phototaxis_stroke").read_text()
    head, rest = text.split("[components.world]", 1)
    tail = rest[rest.index("[[connections]]"):]
    # toluene is slow: pristine LCE takes it up with tau 120 s (components/materials.py)
    duration = 300.0 if world in ("toluene", "water") else DURATION
    head = head.replace('duration = "300 s"', f'duration = "{duration:g} s"')
    body = TOLUENE if world == "toluene" else (TOLUENE.replace("solvent", "water") if world == "water"
                                                else tt._world())
    return head + body + "\n" + modules + "\n" + tail


def _overrides(world: str, text: str) -> dict:
    """Leave only this case's stimulus on (the lamps or the heat)."""
    if world in ("toluene", "water"):
        return {}
    import tomllib
    given = tomllib.loads(text)["components"]["world"]["params"]
    inputs = {"A": int(world == "heat"), "B": int(world == "light"), "C": 0}
    return truth_table.overrides_for(inputs, tt.STIMULI, "world", DURATION, given)


def _switch_time(text: str) -> float:
    """When a switching-lamp scene turns its first lamp off [s]."""
    import tomllib
    from cosim.core import units
    return float(units.to_si(tomllib.loads(text)["components"]["world"]["params"]["lamp_off"][0], "s"))


def run_case(text: str, overrides: dict | None = None):
    res = cosim.run(loads(text, overrides or {}))
    t = np.asarray(res.time)
    strips = [v.name for v in res.variables if v.name.endswith("_strip.temperature")]
    data = {"x": np.asarray(res["gait.centre_x"]), "y": np.asarray(res["gait.centre_y"]),
            "heading": np.asarray(res["gait.mean_heading"])}
    for name in strips:
        data[name.replace(".", "_")] = np.asarray(res[name])
    # the strips' rating flags (components/materials.py: logged events; the run also warned)
    data["flags"] = sorted({f"{c} {n}" for c, n in zip(res.event_component, res.event_name)
                            if n in ("over_rated", "degrading")})
    return t, data


def summary(t, d) -> dict:
    psi = d["heading"]
    temps = [v for k, v in d.items() if k.endswith("_temperature")]
    flags = d.get("flags", [])
    return {"turn": math.degrees(psi[-1] - psi[0]), "turn_late": math.degrees(psi[-1] - np.interp(50.0, t, psi)),
            "distance_cm": 100.0 * float(np.sum(np.hypot(np.diff(d["x"]), np.diff(d["y"])))),
            "t_max_c": max((float(np.max(v)) - 273.15 for v in temps), default=float("nan")),
            "flags": ("degraded" if any(f.endswith("degrading") for f in flags) else
                      "over rated" if flags else "-")}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = {}
    for name, (world, modules, _, _) in CASES.items():
        text = case_text(world, modules)
        runs[name] = run_case(text, _overrides(world, text))
    runs["switching_lamp"] = run_case(bundled("phototaxis_stroke").read_text())
    runs["switching_lamp_pneumatic"] = run_case(bundled("phototaxis").read_text())
    switch = {name: _switch_time(bundled(scene).read_text())
              for name, scene in (("switching_lamp", "phototaxis_stroke"), ("switching_lamp_pneumatic", "phototaxis"))}
    nc = out / "trajectories.nc"
    for k, (name, (t, d)) in enumerate(runs.items()):
        ds = xr.Dataset({key: (("time",), v, {"units": "rad" if key == "heading" else ("K" if "temperature" in key
                                                                                       else "m")})
                         for key, v in d.items() if key != "flags"}, coords={"time": ("time", t, {"units": "s"})},
                        attrs={"case": name, "source": "experiments/trajectories.py",
                               "rating_flags": ", ".join(d["flags"]) or "none"})
        truth_table.save_group(nc, ds, name, append=k > 0)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11, 4.2), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    print("case           | what                     | turn 0-end | turn 50 s-end | crawled | strip T max | flag       "
          "| expected")
    ok = True
    for k, (name, (t, d)) in enumerate(runs.items()):
        s = summary(t, d)
        sign = CASES[name][2] if name in CASES else None
        what = CASES[name][3] if name in CASES else (
            "module 3, lamp left then right" + (" (pneumatic)" if name.endswith("pneumatic") else ""))
        if sign is None:
            half = np.searchsorted(t, switch[name])
            first, second = (math.degrees(d["heading"][half] - d["heading"][0]),
                             math.degrees(d["heading"][-1] - d["heading"][half]))
            verdict = first > 0 > second
            expect = f"left then right ({first:+.1f}, {second:+.1f} deg)"
        else:
            # a robot steering away from toluene leaves the region and stops turning: 2 deg suffices there
            least = 2.0 if name in ("away_toluene", "toward_water", "toward_toluene") else 5.0
            verdict = (abs(s["turn_late"]) < 1.0) if sign == 0 else (sign * s["turn_late"] > least)
            expect = {1: "left", -1: "right", 0: "straight"}[sign]
        ok &= verdict
        print(f"{name:14s} | {what:24s} | {s['turn']:+8.1f}   | {s['turn_late']:+9.1f}     | {s['distance_cm']:5.1f} cm"
              f" | {s['t_max_c']:7.0f} C  | {s['flags']:10s} | {expect}: {'yes' if verdict else 'NO'}")
        ax1.plot(100 * d["x"], 100 * d["y"], color=f"C{k}", label=name)
        ax2.plot(t, np.degrees(d["heading"]), color=f"C{k}", label=name)
    ax1.set_xlabel("x [cm]")
    ax1.set_ylabel("y [cm]")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=7)
    ax1.set_title("body midpoint (start at the origin, heading +x)", fontsize=9)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("heading [deg] (+ left)")
    ax2.grid(alpha=0.3)
    png = atomic_write(out / "trajectories.png", lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    print(f"wrote {nc} and {png}")
    if not ok:
        raise SystemExit(1)
    return runs


if __name__ == "__main__":
    main()

"""Repeatability of a light-steered trajectory ([SM] Fig. S24: 20 runs, the same lighting, 600 W at 320 mm).

The robot of the bundled ``phototaxis`` scene with module 1 (CNT-LCE, squares 5-8) on its left and the
row of four 600 W lamps of experiments/truth_tables.py 320 mm to the left of its path, run 20 times for
150 s with the run-to-run scatter a hand-built robot and a re-placed lamp would have (normal draws,
seeded; standard deviations, all Est.):

    strip length           0.5 mm   (cut by hand, 45 mm nominal)
    strip T_NI             2 K      (batch to batch)
    film heat transfer h   5 %      (air currents)
    lamp row distance      5 mm     (placed by hand, 320 mm nominal)
    initial heading        1 deg    (the robot set down by hand)
    forward friction mu_f  5 %      (the floor)

Writes ``repeatability.nc`` (the draws, each run's trajectory and end point) and ``repeatability.png``
(the 20 trajectories and their end points), and prints the end points' spread: standard deviation of
x, y and heading, the largest distance between two end points, and the same for the unperturbed robot
(zero spread) as a check.

    python experiments/repeatability.py [--out DIR] [--runs 20] [--seed 1]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import xarray as xr

import cosim
from cosim.io.files import atomic_write
from cosim.io.scene import bundled, loads
import truth_tables as tt

DURATION = 150.0
OFFSET = 0.32
SCATTER = {   # name: (standard deviation, unit)
    "strip_length": (0.5e-3, "m"), "transition_temperature": (2.0, "K"), "heat_transfer": (0.05, "relative"),
    "lamp_offset": (5e-3, "m"), "initial_heading": (math.radians(1.0), "rad"), "forward_friction": (0.05, "relative"),
}
NOMINAL = {"strip_length": 0.045, "transition_temperature": 353.15, "heat_transfer": 25.0, "lamp_offset": OFFSET,
           "initial_heading": 0.0, "forward_friction": 0.3}


def scene_text(lamp_offset: float) -> str:
    text = bundled("phototaxis_stroke").read_text()
    head, rest = text.split("[components.world]", 1)
    tail = rest[rest.index("[[connections]]"):]
    head = head.replace('duration = "300 s"', f'duration = "{DURATION:g} s"')
    return head + tt._world(lamp_offset) + "\n" + tt.LEFT.format(kind=1) + "\n" + tail


def draw(rng, runs: int) -> dict:
    out = {}
    for name, (sd, kind) in SCATTER.items():
        z = rng.standard_normal(runs)
        out[name] = NOMINAL[name] * (1.0 + sd * z) if kind == "relative" else NOMINAL[name] + sd * z
    return out


def run_one(values: dict):
    import tomllib
    from cosim.robot import truth_table
    text = scene_text(values["lamp_offset"])
    given = tomllib.loads(text)["components"]["world"]["params"]
    overrides = truth_table.overrides_for({"A": 0, "B": 1, "C": 0}, tt.STIMULI, "world", DURATION, given)
    overrides["components"]["gait"] = {"params": {"initial_heading": values["initial_heading"],
                                                  "forward_friction": values["forward_friction"]}}
    # the strip is made by the module shorthand: its parameters go in the module's table
    text = text.replace("[modules.left]\n", "[modules.left]\nstrip = { length = %r, transition_temperature = %r, "
                        "heat_transfer = %r }\n" % (values["strip_length"], values["transition_temperature"],
                                                   values["heat_transfer"]))
    res = cosim.run(loads(text, overrides))
    return (np.asarray(res.time), np.asarray(res["gait.centre_x"]), np.asarray(res["gait.centre_y"]),
            np.asarray(res["gait.mean_heading"]))


def spread(x, y, psi) -> dict:
    pts = np.stack([x, y], axis=1)
    d = np.sqrt(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1))
    return {"sd_x_mm": 1e3 * float(np.std(x, ddof=1)), "sd_y_mm": 1e3 * float(np.std(y, ddof=1)),
            "sd_heading_deg": math.degrees(float(np.std(psi, ddof=1))), "max_pair_mm": 1e3 * float(d.max()),
            "mean_heading_deg": math.degrees(float(np.mean(psi)))}


def main(argv=None) -> xr.Dataset:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    if args.runs < 2:
        ap.error("--runs: expected at least 2")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    draws = draw(np.random.default_rng(args.seed), args.runs)
    trajectories = [run_one({k: float(v[i]) for k, v in draws.items()}) for i in range(args.runs)]
    nominal = [run_one(dict(NOMINAL)) for _ in range(2)]
    n = min(len(tr[0]) for tr in trajectories)
    t = trajectories[0][0][:n]
    xs = np.array([tr[1][:n] for tr in trajectories])
    ys = np.array([tr[2][:n] for tr in trajectories])
    hs = np.array([tr[3][:n] for tr in trajectories])
    s = spread(xs[:, -1], ys[:, -1], hs[:, -1])
    s0 = spread(np.array([r[1][-1] for r in nominal]), np.array([r[2][-1] for r in nominal]),
                np.array([r[3][-1] for r in nominal]))
    ds = xr.Dataset(
        {**{f"draw_{k}": (("run",), v, {"long_name": f"drawn {k}", "scatter_sd": SCATTER[k][0],
                                        "scatter_kind": SCATTER[k][1]}) for k, v in draws.items()},
         "x": (("run", "time"), xs, {"units": "m", "long_name": "body midpoint x"}),
         "y": (("run", "time"), ys, {"units": "m", "long_name": "body midpoint y"}),
         "heading": (("run", "time"), hs, {"units": "rad", "long_name": "midpoint heading (+ left)"})},
        coords={"run": np.arange(args.runs), "time": ("time", t, {"units": "s"})},
        attrs={"title": "repeatability of a light-steered trajectory ([SM] Fig. S24)", "seed": args.seed,
               "source": "experiments/repeatability.py", "cosim_version": cosim.__version__,
               **{k: v for k, v in s.items()}})
    nc = atomic_write(out / "repeatability.nc", lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(10, 4), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    for i in range(args.runs):
        ax1.plot(100 * xs[i], 100 * ys[i], lw=0.8, color="C0", alpha=0.6)
    ax1.plot(100 * xs[:, -1], 100 * ys[:, -1], "o", ms=3, color="C3", label="end points")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_xlabel("x [cm]")
    ax1.set_ylabel("y [cm]")
    ax1.set_title(f"{args.runs} runs, lamps 320 mm left (module 1)", fontsize=9)
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    ax2.plot(1e3 * (xs[:, -1] - xs[:, -1].mean()), 1e3 * (ys[:, -1] - ys[:, -1].mean()), "o", color="C3")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("end x - mean [mm]")
    ax2.set_ylabel("end y - mean [mm]")
    ax2.set_title(f"end points: sd x {s['sd_x_mm']:.1f} mm, y {s['sd_y_mm']:.1f} mm, "
                  f"heading {s['sd_heading_deg']:.2f} deg", fontsize=9)
    ax2.grid(alpha=0.3)
    png = atomic_write(out / "repeatability.png", lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    print("scatter (sd): " + ", ".join(f"{k} {v[0]:g} {v[1]}" for k, v in SCATTER.items()))
    print(f"end points of {args.runs} runs after {DURATION:g} s: mean heading {s['mean_heading_deg']:+.1f} deg, "
          f"sd x {s['sd_x_mm']:.1f} mm, sd y {s['sd_y_mm']:.1f} mm, sd heading {s['sd_heading_deg']:.2f} deg, "
          f"largest distance between two end points {s['max_pair_mm']:.1f} mm")
    print(f"unperturbed robot run twice: largest distance {s0['max_pair_mm']:.2g} mm (deterministic)")
    print(f"wrote {nc} and {png}")
    return ds


if __name__ == "__main__":
    main()

"""The cycle-averaged model against the full model on the bundled robot scenes (issue 19, item 3).

For each scene and horizon N (valve or stroke cycles), the averaged model steps N cycles
(:func:`cosim.robot.averaged.run`) and the full model runs to the averaged model's last cycle; the full
run's pose is interpolated at the averaged rows' times. Printed per case: how the cycles were
obtained, the heading error [deg] and the position error [% of the distance crawled, the full run's
path length] at the last cycle and their maxima over the run, the wall times end to end and without
the setup both share (assembly, compilation), and the speed-ups.

    python benchmarks/averaged.py [--cycles 100 1000] [--scenes phototaxis crawler phototaxis_stroke] [--write-docs]

``--write-docs`` writes the table into docs/averaged.md (its ``generated:averaged`` block).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import xarray  # noqa: F401 - imported once before any timing (the averaged Dataset needs it)

import cosim
from cosim.robot import averaged
from docs_tables import write_generated   # beside this script (on sys.path when run as one)

SCENES = ("phototaxis", "crawler", "phototaxis_stroke")


def full_run(scene: str, t_end: float):
    """The full model to ``t_end``: (time, x, y, heading, wall s, solve s)."""
    wall0 = time.perf_counter()
    res = cosim.run(scene, set={"experiment.duration": f"{t_end} s"},
                    record=["gait.x", "gait.y", "gait.heading"])
    wall = time.perf_counter() - wall0
    return res.time, res["gait.x"], res["gait.y"], res["gait.heading"], wall, float(res.stats["solve_time"])


def compare(scene: str, cycles: int, tolerances=None) -> dict:
    """One row of the table."""
    sc = cosim.load_scene(scene, set={"experiment.duration": "1e6 s"})   # the lamps' own windows stay
    ds = averaged.run(sc, cycles, tolerances=tolerances)
    t = ds["time"].values
    tf, xf, yf, hf, wall_full, solve_full = full_run(scene, float(t[-1]) + 0.05)
    xi, yi, hi = (np.interp(t, tf, v) for v in (xf, yf, hf))
    path = float(np.sum(np.hypot(np.diff(xf), np.diff(yf))[tf[1:] <= t[-1]]))
    pos = np.hypot(ds["x"].values - xi, ds["y"].values - yi)
    head = np.degrees(np.abs(ds["heading"].values - hi))
    step_wall = ds.attrs["step_time"]
    return {"scene": scene, "cycles": cycles, "computed": ds.attrs["n_computed"], "reused": ds.attrs["n_reused"],
            "fallback": ds.attrs["n_fallback"], "distance": path, "head_end": head[-1], "head_max": head.max(),
            "pos_end": 100 * pos[-1] / path, "pos_max": 100 * pos.max() / path, "wall_full": wall_full,
            "wall_avg": ds.attrs["wall_time"], "solve_full": solve_full, "step_avg": step_wall,
            "speedup": wall_full / ds.attrs["wall_time"], "speedup_solve": solve_full / max(step_wall, 1e-9)}


def table(rows) -> str:
    head = ("| scene | cycles | computed / reused / fallback | crawled [m] | heading err end / max [deg] "
            "| position err end / max [% of crawled] | wall full / averaged [s] | speed-up | "
            "solve full / stepping [s] | speed-up (no setup) |\n|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['cycles']} | {r['computed']} / {r['reused']} / {r['fallback']} | "
                     f"{r['distance']:.3f} | {r['head_end']:.3g} / {r['head_max']:.3g} | "
                     f"{r['pos_end']:.3g} / {r['pos_max']:.3g} | {r['wall_full']:.2f} / {r['wall_avg']:.2f} | "
                     f"{r['speedup']:.1f}x | {r['solve_full']:.2f} / {r['step_avg']:.2f} | "
                     f"{r['speedup_solve']:.1f}x |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, nargs="+", default=[100, 1000])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/averaged.md")
    args = ap.parse_args(argv)
    rows = [compare(s, n) for s in args.scenes for n in args.cycles]
    text = table(rows)
    print(text)
    if args.write_docs:
        write_generated("averaged", text.splitlines())
    return 0 if all(math.isfinite(r["pos_end"]) for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())

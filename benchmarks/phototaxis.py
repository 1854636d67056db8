"""The bundled phototaxis scenes (module 3, lamp switched left -> right; the pneumatic robot, 210 s,
and the prescribed-stroke one, 300 s): wall time, steps and unknowns with the body as a table and as
the 4 x 14 lattice in the DAE (native backend); a run the solver stops is reported as such.

    python benchmarks/phototaxis.py [--repeat 3]

Prints, per fidelity: unknowns (differential + algebraic), IDA steps, Jacobians, solve time and us per
step (best of --repeat warm runs), the whole run's wall time (load, assembly, build or cache hit,
solve, recording) and the final heading.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import cosim
from cosim.io.scene import bundled, load
from cosim.solver.simulate import build


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    from cosim.core.errors import SolverError
    print("scene             | body    | unknowns (diff + alg) | steps  | Jacobians | solve s | us/step | "
          "wall s (load+assemble+solve) | final heading deg")
    for name in ("phototaxis", "phototaxis_stroke"):
        for fidelity in ("table", "lattice"):
            overrides = {"components": {"body": {"params": {"fidelity": fidelity}}}}
            system = build(load(bundled(name), overrides))
            n_diff = int(np.sum(system.id == 1))
            best, walls, failed = None, [], None
            for _ in range(max(1, args.repeat)):
                t0 = time.perf_counter()
                try:
                    res = cosim.run(load(bundled(name), overrides))
                except SolverError as exc:
                    failed = str(exc).split(":")[0] + ": " + str(exc).split("]")[0].split("[")[-1]
                    break
                walls.append(time.perf_counter() - t0)
                stats = res.attrs["stats"]
                if best is None or stats["solve_time"] < best["solve_time"]:
                    best = stats
            head = f"{name:17s} | {fidelity:7s} | {len(system.variables):5d} ({n_diff} + {len(system.variables) - n_diff})"
            if failed:
                print(f"{head} | {failed}")
                continue
            print(f"{head} | {best['steps']:6d} | {best['jac_evals']:5d} | {best['solve_time']:.3f} | "
                  f"{1e6 * best['solve_time'] / best['steps']:.1f} | {min(walls):.2f} | "
                  f"{math.degrees(float(res['gait.mean_heading'][-1])):+.2f}")


if __name__ == "__main__":
    main()

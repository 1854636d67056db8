"""What the design studies of experiments/ share: run a bundled design and the plain grid of the same
budget, print the throughput, check the best design by a plain run of its scene file, and count the
evaluations each needs to reach a target."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

from cosim.analysis import metrics as registry
from cosim.io import scene as scene_io
from cosim.solver.simulate import run
from cosim.design import run_design
from cosim.design.spec import bundled, load

__all__ = ["run_study", "rerun_metric", "evaluations_to_reach"]


def rerun_metric(scene_file: Path, metric: str) -> float:
    """The metric of a plain run of a scene file (every variable recorded, as ``cosim run``)."""
    sc = scene_io.load(scene_file)
    parsed = registry.parse(metric, sc)
    values, _, _ = registry.evaluate([parsed], run(sc), sc)
    return values[parsed[2]]


def evaluations_to_reach(evaluations, column: str, better, target: float) -> int | None:
    """1 + the index of the first feasible ok evaluation whose ``column`` reaches ``target``; None if none."""
    for k, e in enumerate(evaluations):
        v = e.metrics.get(column)
        if e.status == "ok" and e.violation == 0 and v is not None and not math.isnan(v) and better(v, target):
            return k + 1
    return None


def run_study(doc: str, name: str, stem: str, *, objective: str, reach: float | None = None,
              target: float | None = None, argv=None) -> int:
    """Run the study; ``reach``: a fraction of the best value found (maximised objective), ``target``:
    an absolute value to come under (minimised objective). Exit status 1 if the check fails."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--budget", type=int, help="evaluations (default: the design file's)")
    ap.add_argument("--workers", type=int, help="LocalCluster worker processes (default: all cores)")
    ap.add_argument("--scheduler", help="an existing Dask scheduler address")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    spec = load(bundled(name))
    if args.budget is not None:
        spec.budget = args.budget
    column = next(o.column for o in spec.objectives if o.metric.split(":")[0] == objective)
    done = run_design(spec, out / f"{stem}.nc", scheduler=args.scheduler, workers=args.workers)
    grid = run_design(dataclasses.replace(spec, method="grid"), out / f"{stem}_grid.nc",
                      scheduler=args.scheduler, workers=args.workers)
    print(f"{spec.method}: {len(done.run.evaluations)} evaluations ({done.run.computed} computed on {done.run.cluster}, "
          f"{done.run.reused} from the store) in {done.run.wall_time:.1f} s; "
          f"{done.evaluations_per_second:.2f} evaluations/s, parallel efficiency {done.parallel_efficiency:.2f}")
    if done.best is None:
        print("no evaluation succeeded")
        return 1
    best = done.best.metrics[column]
    again = rerun_metric(done.scene_file, spec.objectives[0].metric)
    same = again == best
    print(f"best: " + ", ".join(f"{p.name} = {x:.6g} {p.unit}" for p, x in zip(spec.parameters, done.best.x))
          + f"; {column} = {best:.6g}; a plain run of {done.scene_file.name}: {again:.6g} "
          f"({'identical' if same else 'DIFFERENT'})")
    goal = next(o.goal for o in spec.objectives if o.column == column)
    if reach is not None:
        found = [e.metrics.get(column) for r in (done, grid) for e in r.run.evaluations
                 if e.status == "ok" and e.violation == 0 and e.metrics.get(column) is not None]
        level = reach * max(found)
        better = (lambda v, t: v >= t) if goal == "max" else (lambda v, t: v <= t)
    else:
        level, better = target, (lambda v, t: v <= t)
    n_design = evaluations_to_reach(done.run.evaluations, column, better, level)
    n_grid = evaluations_to_reach(grid.run.evaluations, column, better, level)
    print(f"evaluations to reach {column} {'>=' if goal == 'max' else '<='} {level:.4g}: {spec.method} "
          f"{n_design or 'not reached'}, grid of {len(grid.run.evaluations)} {n_grid or 'not reached'} "
          f"(grid best {grid.best.metrics[column] if grid.best else float('nan'):.4g})")
    ok = same and (target is None or better(best, target))
    print("check:", "passed" if ok else "FAILED")
    return 0 if ok else 1

"""Design toward a target: free scene values with bounds, objectives and constraints as run metrics,
searched by CMA-ES, Nelder-Mead, TPE or NSGA-II (or a plain grid), each batch of evaluations run as
cases on the sweep engine and kept in its case store (an interrupted design, rerun, recomputes
nothing); one results Dataset and the best design as a runnable scene. docs/design_optimisation.md.

A design file (TOML)::

    [design]
    scene = "oscillator"            # a bundled scene or a scene file, as a sweep's
    method = "cmaes"                # cmaes | nelder-mead | tpe | nsga2 | grid
    budget = 40                     # evaluations
    batch = 8                       # evaluations per batch (CMA-ES population, NSGA-II generation)
    seed = 1

    [set]                           # fixed changes to the base scene, as a sweep's ([[connect]] too)
    experiment.duration = "20 s"

    [[parameter]]
    key = "components.valve.params.snap_pressure"    # any numeric value a sweep can vary; keys = [...] tie several
    low = "16 kPa"
    high = "28 kPa"

    [[objective]]
    metric = "period"               # a run metric (cosim.analysis.metrics), as a sweep names it
    goal = "target"                 # min | max | target
    target = "2.5 s"

    [[constraint]]
    metric = "air_used"
    max = "1 g"

Stands beside :mod:`cosim.robot`, on :mod:`cosim.sweep`.
"""

from __future__ import annotations

import os
import sys
import time
import types
from dataclasses import dataclass
from pathlib import Path

from cosim.core.errors import CosimError
from cosim.design import metrics as _metrics   # noqa: F401 - registers the design's metrics
from cosim.design.engine import DesignRun, Evaluation, Evaluator
from cosim.design.methods import run_method
from cosim.design.results import best, front, to_dataset, write_scene
from cosim.design.spec import METHODS, Design, DesignError, bundled, design_path, load, loads
from cosim.io.files import atomic_write, check_target

__all__ = ["Design", "DesignError", "DesignResult", "load", "loads", "bundled", "design_path", "run_design",
           "METHODS", "Evaluation", "front", "best", "design"]


@dataclass
class DesignResult:
    design: Design
    output: Path
    scene_file: Path | None
    best: Evaluation | None
    run: DesignRun
    dataset: object

    @property
    def evaluations_per_second(self) -> float:
        computed = sum(n for n, _ in self.run.timings)
        wall = sum(t for _, t in self.run.timings)
        return computed / wall if wall > 0 else float("nan")

    @property
    def parallel_efficiency(self) -> float:
        """Busy time of the workers (each computed case's wall time) / (workers x wall time of the
        batches that computed): 1 when every worker computes all the time."""
        busy = sum(e.wall_time for e in self.run.evaluations if e.computed)
        wall = sum(t for _, t in self.run.timings)
        return busy / (self.run.workers * wall) if wall > 0 and self.run.workers else float("nan")


def run_design(design: Design, output: str | os.PathLike, *, scheduler: str | None = None,
               workers: int | None = None, resume: bool = True) -> DesignResult:
    """Run the design's method to its budget; write the Dataset to ``output`` (netCDF) and the best
    design beside it (``OUT.best.toml``). Evaluations are kept in ``OUT.evaluations.cases/``."""
    output = check_target(output, "design results")
    t0 = time.perf_counter()
    evaluate = Evaluator(design, output, scheduler=scheduler, workers=workers, resume=resume)
    try:
        run_method(design, evaluate)
    finally:
        evaluate.close()
    evs = evaluate.evaluations
    run = DesignRun(evs, evaluate.computed, evaluate.reused, evaluate.cluster_text, time.perf_counter() - t0,
                    evaluate.compute_time, evaluate.n_workers, evaluate.timings)
    b = best(evs)
    ds = to_dataset(design, run, b)
    atomic_write(output, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    scene_file = None
    if b is not None:
        scene_file = write_scene(design, evs[b], output.with_name(output.stem + ".best.toml"))
    elif not evs:
        raise CosimError("the design ran no evaluation")
    return DesignResult(design, output, scene_file, evs[b] if b is not None else None, run, ds)


def design(spec: "str | os.PathLike | Design", output: str | os.PathLike | None = None, *,
           set: dict | None = None, budget: int | None = None,   # noqa: A002 - the CLI's --set
           scheduler: str | None = None, workers: int | None = None, resume: bool = True) -> DesignResult:
    """Load a design file (or a bundled design's name), check it, and run it (:func:`run_design`).

    ``set``: scene values changed for every evaluation (``{"experiment.duration": "20 s"}``), as the
    file's [set]; ``budget`` overrides [design].budget; ``output`` defaults to ``<name>.nc`` here."""
    if not isinstance(spec, Design):
        overrides = {}
        for key, value in (set or {}).items():
            node = overrides
            *head, last = str(key).split(".")
            for part in head:
                node = node.setdefault(part, {})
            node[last] = value
        spec = load(design_path(str(spec)), overrides or None)
    if budget is not None:
        if isinstance(budget, bool) or not isinstance(budget, int) or not 1 <= budget <= 100_000:
            raise DesignError([("design.budget", f"{budget!r}: expected an integer from 1 to 100000")])
        spec.budget = budget
    out = Path(output) if output is not None else Path.cwd() / f"{spec.name}.nc"
    return run_design(spec, out, scheduler=scheduler, workers=workers, resume=resume)


class _CallableModule(types.ModuleType):
    """``cosim.design(...)`` is the API's design call, and ``cosim.design`` is also this package once
    imported (Python sets the attribute): the package itself is made callable so both are one."""

    def __call__(self, *args, **kwargs):
        return design(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule

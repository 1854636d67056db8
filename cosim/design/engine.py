"""Running a design: the method proposes points in batches, each batch runs as cases on the sweep
engine (:func:`cosim.sweep.run_sweep`, one case store), so a design run again takes every finished
evaluation from the store: the methods are seeded, so they propose the same points again and only
the missing ones are computed."""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.core.errors import CosimError
from cosim.sweep import Dim, Store, run_sweep, store_dir
from cosim.sweep.cases import generate
from cosim.sweep.store import complete

__all__ = ["Evaluation", "Evaluator", "DesignRun", "score"]

FAILED = 1e300      # the score of a failed or refused run: worse than any design (the methods rank)


@dataclass
class Evaluation:
    index: int
    batch: int
    x: tuple                 # SI, per parameter
    hash: str
    status: str
    error: str
    metrics: dict
    scene: dict
    score: float = math.nan
    violation: float = 0.0
    values: list = field(default_factory=list)   # the objectives as minimised
    wall_time: float = math.nan                  # of the case on its worker (s)
    computed: bool = False                       # run now (not taken from the store)


@dataclass
class DesignRun:
    evaluations: list
    computed: int
    reused: int
    cluster: str
    wall_time: float
    compute_time: float
    workers: int
    timings: list = field(default_factory=list)    # (cases computed, wall s) per batch that computed


def score(design, metrics: dict) -> tuple[list[float], float]:
    """(objective values to minimise, constraint violation) of one run's metrics; a NaN metric gives
    FAILED. Violations are relative to the bound (absolute for a zero bound)."""
    values = []
    for o in design.objectives:
        v = metrics.get(o.column, math.nan)
        v = math.nan if v is None else float(v)
        values.append(FAILED if math.isnan(v) else v if o.goal == "min" else -v if o.goal == "max"
                      else abs(v - o.target))
    violation = 0.0
    for c in design.constraints:
        v = metrics.get(c.column, math.nan)
        v = math.nan if v is None else float(v)
        if math.isnan(v):
            violation += 1.0
            continue
        for bound, excess in ((c.low, c.low - v), (c.high, v - c.high)):
            if math.isfinite(bound) and excess > 0:
                violation += excess / (abs(bound) or 1.0)
    return values, violation


class Evaluator:
    """Runs points (SI, one value per parameter) as cases of the design's base sweep."""

    def __init__(self, design, output: Path, scheduler=None, workers=None, resume=True):
        self.design, self.scheduler, self.workers, self.resume = design, scheduler, workers, resume
        self.work = Path(output).with_name(Path(output).stem + ".evaluations.nc")
        self.store = Store(store_dir(self.work))
        self.evaluations: list[Evaluation] = []
        self.computed = self.reused = 0
        self.cluster_text, self.n_workers = "none (every evaluation from the store)", 0
        self.compute_time, self.timings = 0.0, []
        self._cluster = self._client = None

    def point(self, u) -> tuple:
        """A point of the unit cube -> parameter values (SI, 12 significant digits; integers rounded)."""
        out = []
        for p, ui in zip(self.design.parameters, u):
            x = p.low + float(np.clip(ui, 0.0, 1.0)) * (p.high - p.low)
            out.append(int(round(x)) if p.integer else float(f"{x:.12g}"))
        return tuple(out)

    def unit(self, x) -> np.ndarray:
        return np.array([(xi - p.low) / (p.high - p.low) for p, xi in zip(self.design.parameters, x)])

    def __call__(self, points: list[tuple]) -> list[Evaluation]:
        """Evaluate a batch of points (SI); the evaluations in order (a repeated point is run once)."""
        if not points:
            return []
        d = self.design
        axes = tuple(dataclasses.replace(a, name=f"{p.name}.{j}" if len(p.axes) > 1 else p.name,
                                         values=tuple(x[k] for x in points))
                     for k, p in enumerate(d.parameters) for j, a in enumerate(p.axes))
        sw = dataclasses.replace(d.sweep, dims=[Dim("evaluation", axes)], draws=[], samples=1)
        sw.cases = generate(sw)
        missing = [c for c in sw.cases if not (self.resume and complete(self.store.get(c.hash), sw, None))]
        scheduler = self.scheduler or (self._local() if missing else None)
        fresh = {c.hash for c in missing}
        t0 = time.perf_counter()
        done = run_sweep(sw, self.work, scheduler=scheduler, resume=self.resume)
        if done.computed:
            self.timings.append((done.computed, time.perf_counter() - t0))
            self.compute_time += done.timings.get("compute", 0.0)
            self.cluster_text = self.cluster_text if self.scheduler is None and self._cluster else done.cluster
            self.n_workers = max(self.n_workers, done.workers)
        self.computed += done.computed
        self.reused += done.reused
        batch = 1 + max((e.batch for e in self.evaluations), default=-1)
        out = []
        for x, case in zip(points, sw.cases):
            rec = done.records[case.hash]
            computed = case.hash in fresh        # a point repeated in the batch ran once
            fresh.discard(case.hash)
            metrics = dict(rec.get("metrics", {}))
            values, violation = score(d, metrics)
            ev = Evaluation(len(self.evaluations), batch, tuple(x), case.hash, rec["status"], rec.get("error", ""),
                            metrics, case.scene, violation=violation, wall_time=float(rec.get("wall_time", math.nan)),
                            computed=computed)
            ev.score = sum(values) + (1e3 * violation if len(values) == 1 else 0.0)
            ev.values = values
            self.evaluations.append(ev)
            out.append(ev)
        return out

    def _local(self) -> str:
        """A LocalCluster started on the first batch that has something to compute, kept for the run."""
        if self._cluster is None:
            from distributed import LocalCluster   # heavy: only when evaluations run
            n = self.workers or os.cpu_count() or 1
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise CosimError(f"--workers {self.workers!r}: expected a positive number of worker processes")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                             dashboard_address=":0", silence_logs=logging.ERROR)
            self.cluster_text = f"LocalCluster ({n} worker process{'es' if n > 1 else ''})"
            self.n_workers = n
        return self._cluster.scheduler_address

    def close(self) -> None:
        if self._cluster is not None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._cluster.close(timeout=30)
            self._cluster = None

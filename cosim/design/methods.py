"""The search methods, each from an established library, all proposing points of the unit cube
(each parameter scaled to its bounds) in batches to an :class:`~cosim.design.engine.Evaluator`:

* ``cmaes`` -- CMA-ES (``cma``): global, derivative-free, rank-based (robust to the discontinuous
  objectives that valve events give), a whole generation per batch;
* ``nelder-mead`` -- ``scipy.optimize.minimize(method="Nelder-Mead")`` with bounds: local; its first
  simplex is run as one batch, then one point at a time;
* ``tpe`` and ``nsga2`` -- optuna's TPE and NSGA-II samplers (ask and tell, a batch of trials at once;
  NSGA-II for a front of several objectives, constraints through its ``constraints_func``);
* ``grid`` -- the plain grid of the same budget, the baseline.
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np

__all__ = ["run_method"]


class _Budget(Exception):
    """The budget is spent: the local method stops with the best point seen."""


def run_method(design, evaluate) -> None:
    """Drive ``evaluate`` (an Evaluator) with the design's method until its budget is spent."""
    {"cmaes": _cmaes, "nelder-mead": _nelder_mead, "tpe": _optuna, "nsga2": _optuna, "grid": _grid}[design.method](
        design, evaluate)


def _start(design, evaluate) -> np.ndarray:
    return evaluate.unit([p.start for p in design.parameters])


def _cmaes(design, evaluate) -> None:
    import cma   # optional (the design extra), loaded when the method runs
    n = len(design.parameters)
    opts = {"bounds": [0.0, 1.0], "seed": design.seed, "verbose": -9, "popsize": max(design.batch, 2),
            "tolfun": 0.0, "tolx": 1e-9, "tolflatfitness": 10**6}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # cma warns on a one-parameter problem and on flat fitness
        es = cma.CMAEvolutionStrategy(list(_start(design, evaluate)) if n > 1 else [*_start(design, evaluate), 0.5],
                                      design.sigma, opts)
        left = design.budget
        while left > 0 and not es.stop():
            asked = es.ask()
            us = asked[:left]
            evs = evaluate([evaluate.point(u[:n]) for u in us])
            left -= len(evs)
            if len(evs) < len(asked):
                break
            es.tell(asked, [e.score for e in evs])


def _nelder_mead(design, evaluate) -> None:
    from scipy.optimize import minimize   # heavy: loaded when the method runs
    n = len(design.parameters)
    u0 = _start(design, evaluate)
    simplex = np.array([u0] + [np.clip(u0 + design.sigma * np.eye(n)[k] * (1 if u0[k] < 0.5 else -1), 0, 1)
                               for k in range(n)])
    seen: dict[tuple, float] = {}
    first = evaluate([evaluate.point(u) for u in simplex[:design.budget]])
    for e in first:
        seen[e.x] = e.score

    def f(u):
        x = evaluate.point(u)
        if x not in seen:
            if len(evaluate.evaluations) >= design.budget:
                raise _Budget
            seen[x] = evaluate([x])[0].score
        return seen[x]
    if len(first) < n + 1:
        return
    try:
        minimize(f, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * n,
                 options={"initial_simplex": simplex, "maxfev": 10 * design.budget, "xatol": 1e-6, "fatol": 0.0})
    except _Budget:
        pass


def _optuna(design, evaluate) -> None:
    import optuna   # optional (the design extra), loaded when the method runs
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    names = [f"u{k}" for k in range(len(design.parameters))]
    multi = len(design.objectives) > 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")    # optuna flags constraints_func and multi-objective TPE as experimental
        if design.method == "nsga2":
            sampler = optuna.samplers.NSGAIISampler(seed=design.seed, population_size=max(design.batch, 2),
                                                    constraints_func=lambda t: t.user_attrs["violation"])
        else:
            sampler = optuna.samplers.TPESampler(seed=design.seed, n_startup_trials=min(10, design.budget))
        study = optuna.create_study(sampler=sampler, directions=["minimize"] * len(design.objectives))
        study.enqueue_trial({k: float(u) for k, u in zip(names, _start(design, evaluate))})
        left = design.budget
        while left > 0:
            trials = [study.ask() for _ in range(min(design.batch, left))]
            us = [[t.suggest_float(k, 0.0, 1.0) for k in names] for t in trials]
            evs = evaluate([evaluate.point(u) for u in us])
            for t, e in zip(trials, evs):
                t.set_user_attr("violation", [e.violation])
                study.tell(t, e.values if multi else e.score)
            left -= len(evs)


def _grid(design, evaluate) -> None:
    """As many points as the budget allows: k per axis, then one more along the first axes while the
    product stays within the budget (24 evaluations of 3 parameters: 3 x 3 x 2)."""
    n = len(design.parameters)
    counts = [max(1, int(math.floor(design.budget ** (1.0 / n) + 1e-9)))] * n
    for k in range(n):
        if math.prod(counts) // counts[k] * (counts[k] + 1) <= design.budget:
            counts[k] += 1
    axes = [[0.5] if c == 1 else list(np.linspace(0.0, 1.0, c)) for c in counts]
    points = [evaluate.point(u) for u in itertools.product(*axes)]
    for start in range(0, len(points), max(design.batch, 1)):
        evaluate(points[start:start + design.batch])

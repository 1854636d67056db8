"""The results of a design as one xarray Dataset (netCDF): every evaluation (parameters, objective and
constraint metrics, the score minimised, feasibility, status, case hash, batch), the best so far (the
history), the front of a multi-objective design; the best design as a runnable scene TOML."""

from __future__ import annotations

import datetime
import json
import math
from pathlib import Path

import numpy as np

from cosim.core.version import __version__
from cosim.design import toml
from cosim.io.files import atomic_write
from cosim.sweep import STATUS

__all__ = ["best", "front", "to_dataset", "write_scene"]


def best(evaluations) -> int | None:
    """Index of the best feasible ok evaluation (least score; of several objectives, the first one's
    best), else the least violation; None if none ran."""
    ok = [e for e in evaluations if e.status == "ok" and all(math.isfinite(v) and v < 1e299 for v in e.values)]
    if not ok:
        return None
    return min(ok, key=lambda e: (e.violation > 0, e.violation, e.values[0] if len(e.values) > 1 else e.score,
                                  e.index)).index


def front(evaluations) -> np.ndarray:
    """Which evaluations are on the (feasible, ok) Pareto front of the objectives minimised."""
    vals = [np.asarray(e.values) if e.status == "ok" and e.violation == 0 else None for e in evaluations]
    on = np.zeros(len(evaluations), dtype=bool)
    for i, v in enumerate(vals):
        if v is not None and v.max() < 1e299:
            on[i] = not any(w is not None and np.all(w <= v) and np.any(w < v) for w in vals)
    return on


def to_dataset(design, run, best_index):
    import xarray as xr   # heavy: loaded when the Dataset is made
    evs = run.evaluations
    dim = ("evaluation",)
    data = {}
    for k, p in enumerate(design.parameters):
        data[p.name] = (dim, np.array([e.x[k] for e in evs], dtype=float),
                        {"units": p.unit, "scene_key": " ".join(a.key for a in p.axes), "low": p.low, "high": p.high})
    for column, role in [(o.column, "objective") for o in design.objectives] + \
            [(c.column, "constraint") for c in design.constraints]:
        data[column] = (dim, np.array([_num(e.metrics.get(column)) for e in evs]),
                        {"units": design.units.get(column, ""), "role": role})
    scores = np.array([e.score for e in evs])
    data["score"] = (dim, scores, {"long_name": "value minimised (objective, or its distance to the target; "
                                                "+1e3 x violation with constraints; 1e300 for a failed run)"})
    data["best_so_far"] = (dim, np.minimum.accumulate(scores) if len(evs) else scores,
                           {"long_name": "least score up to this evaluation (the convergence history)"})
    data["violation"] = (dim, np.array([e.violation for e in evs]), {"long_name": "relative constraint violation"})
    data["feasible"] = (dim, np.array([e.violation == 0 for e in evs]))
    data["pareto"] = (dim, front(evs), {"long_name": "on the feasible front of the objectives"})
    data["status"] = (dim, np.array([STATUS.index(e.status) if e.status in STATUS else 1 for e in evs], dtype=np.int8),
                      {"flag_values": np.arange(len(STATUS), dtype=np.int8), "flag_meanings": " ".join(STATUS)})
    data["error"] = (dim, np.array([e.error for e in evs], dtype=object))
    data["case_hash"] = (dim, np.array([e.hash for e in evs], dtype=object))
    data["batch"] = (dim, np.array([e.batch for e in evs], dtype=np.int64))
    attrs = {"title": f"cosim design {design.name}", "cosim_version": __version__, "design_name": design.name,
             "design_method": design.method, "design_file": design.text, "design_budget": design.budget,
             "parameters": " ".join(p.name for p in design.parameters),
             "objectives": " ".join(o.column for o in design.objectives),
             "objective_goals": " ".join(o.goal for o in design.objectives),
             "constraints": " ".join(c.column for c in design.constraints),
             "evaluations_computed": run.computed, "evaluations_reused": run.reused, "cluster": run.cluster,
             "design_wall_time": run.wall_time,
             "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    if best_index is not None:
        b = evs[best_index]
        attrs.update(best_evaluation=best_index, best_score=b.score, best_case_hash=b.hash,
                     best_metrics=json.dumps(b.metrics, sort_keys=True),
                     best_parameters=json.dumps(dict(zip([p.name for p in design.parameters], b.x))))
    return xr.Dataset(data, coords={"evaluation": np.arange(len(evs))}, attrs=attrs)


def _num(v) -> float:
    return math.nan if v is None else float(v)


def write_scene(design, evaluation, path: Path) -> Path:
    """The evaluated scene (the base scene with the design's values, in SI) as a scene TOML."""
    scene = json.loads(json.dumps(evaluation.scene))
    scene.setdefault("meta", {})["name"] = f"{design.name}_best"
    header = (f"The best design of {design.name} ({design.method}, evaluation {evaluation.index}, case "
              f"{evaluation.hash}), written by cosim {__version__}; quantities in SI.\n" +
              "\n".join(f"{p.name} = {x!r} {p.unit}" for p, x in zip(design.parameters, evaluation.x)) + "\n" +
              "\n".join(f"{k} = {v!r}" for k, v in sorted(evaluation.metrics.items())))
    text = toml.dumps(scene, header)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    return path

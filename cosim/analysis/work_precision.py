"""Work-precision of any scene (``cosim bench``): run time against error over a tolerance sweep.

The scene is solved at each ``rtol`` (atol = rtol x each variable's nominal, as always) and once at a
tight reference tolerance; each run is compared with the reference on the common output grid:

* ``error``: the largest, over the states and algebraic variables, of max_t |y - y_ref| divided by the
  larger of the variable's own magnitude (max_t |y_ref|) and its nominal; the variable it comes from;
* ``event shift``: the largest |t_event - t_event_ref| over the events, in order, when both runs logged
  the same events (else the two counts);
* wall = the integration (the median of ``repeats`` runs of the same built system), IDA's steps and us
  per step.

A failed run is a row that says so; nothing is asserted about time (benchmarks/work_precision.py does
the same for the docs/performance.md oscillator with its own error measures and anchors).
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, replace

import numpy as np

from cosim.core.errors import CosimError, Interrupted, SceneError
from cosim.solver.simulate import build, run

#: the tolerances swept by default, and the reference's
RTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
REFERENCE_RTOL = 1e-10


@dataclass(frozen=True)
class Row:
    rtol: float
    wall: float = float("nan")
    steps: int = 0
    error: float = float("nan")
    worst: str = ""
    event_shift: float = float("nan")
    events: int = 0
    failure: str = ""


def check_rtols(rtols, reference: float) -> list[tuple[str, str]]:
    """Problems with the tolerances, as (key, message)."""
    out = []
    if not rtols:
        out.append(("rtol", "expected at least one tolerance"))
    for r in list(rtols) + [reference]:
        if not (isinstance(r, float) and np.isfinite(r) and 1e-14 <= r <= 1e-1):
            out.append(("rtol", f"{r!r}: expected a number between 1e-14 and 0.1"))
    if not out and reference >= min(rtols):
        out.append(("reference_rtol", f"{reference:g}: expected below the tightest swept rtol ({min(rtols):g})"))
    return out


def _with_rtol(scene, rtol: float):
    return replace(scene, solver=replace(scene.solver, rtol=rtol, atol=None))


def solve(scene, repeats: int = 1):
    """(system, the last result, the median integration time of ``repeats`` runs of one built system)."""
    system = build(scene)
    res = run(scene, system=system)
    walls = [res.attrs["stats"]["solve_time"]]
    for _ in range(repeats - 1):
        res = run(scene, system=system)
        walls.append(res.attrs["stats"]["solve_time"])
    return system, res, statistics.median(walls)


def _error(system, res, ref) -> tuple[float, str]:
    nominal = {v.name: abs(float(n)) for v, n in zip(system.variables, system.nominal)}
    worst, name = 0.0, ""
    for a, b in zip(res.variables, ref.variables):
        if a.kind not in ("state", "algebraic") or a.name != b.name:
            continue
        x, y = np.asarray(a.data, dtype=float), np.asarray(b.data, dtype=float)
        n = min(len(x), len(y))
        if n == 0:
            continue
        nom = nominal.get(a.name, nominal.get(f"{a.name}[0]", 1.0))     # a vector variable: its first element's
        scale = max(float(np.abs(y[:n]).max()), nom)
        e = float(np.abs(x[:n] - y[:n]).max()) / (scale if scale > 0 else 1.0)
        if not (e <= worst):        # NaN wins
            worst, name = e, a.name
    return worst, name


def work_precision(scene, rtols=RTOLS, reference_rtol: float = REFERENCE_RTOL, repeats: int = 1) -> list[Row]:
    """The rows of the table for ``scene`` (a loaded :class:`cosim.io.scene.Scene`)."""
    rtols = [float(r) for r in rtols]
    problems = check_rtols(rtols, float(reference_rtol))
    if repeats < 1:
        problems.append(("repeats", f"{repeats!r}: expected at least 1"))
    if problems:
        raise SceneError(problems)
    _, ref, _ = solve(_with_rtol(scene, float(reference_rtol)), 1)
    rows = []
    for rtol in rtols:
        try:
            system, res, wall = solve(_with_rtol(scene, rtol), repeats)
        except Interrupted:          # Ctrl-C, SIGTERM: stop the whole bench, not just this row
            raise
        except CosimError as exc:
            rows.append(Row(rtol=rtol, failure=str(exc).splitlines()[0]))
            continue
        error, worst = _error(system, res, ref)
        ta, tb = np.asarray(res.event_time), np.asarray(ref.event_time)
        same = len(ta) == len(tb) and list(res.event_name) == list(ref.event_name)
        shift = float(np.abs(ta - tb).max()) if same and len(ta) else (0.0 if same else float("nan"))
        st = res.attrs["stats"]
        rows.append(Row(rtol=rtol, wall=wall, steps=int(st["steps"]), error=error, worst=worst,
                        event_shift=shift, events=len(ta)))
    return rows


def table(rows: list[Row], reference_rtol: float) -> str:
    lines = [f"errors against rtol {reference_rtol:g} on the output grid (relative to each variable's magnitude)",
             f"{'rtol':>8} {'wall [s]':>10} {'steps':>9} {'us/step':>8} {'error':>9}  {'event shift [s]':>15}  "
             "worst variable"]
    for r in rows:
        if r.failure:
            lines.append(f"{r.rtol:8.0e}  failed: {r.failure}")
            continue
        shift = f"{r.event_shift:15.2e}" if np.isfinite(r.event_shift) else f"{'(counts differ)':>15}"
        lines.append(f"{r.rtol:8.0e} {r.wall:10.4f} {r.steps:9d} {1e6 * r.wall / max(r.steps, 1):8.2f} "
                     f"{r.error:9.2e}  {shift}  {r.worst}")
    return "\n".join(lines)

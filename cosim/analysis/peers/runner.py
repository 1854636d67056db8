"""The work-precision sweep with the peers (``cosim bench --peers``): every case at every rtol on our
two backends and each installed peer, against our native run at a tight reference tolerance.

A row: wall (the integration; ours the median of ``repeats``, the peers' one run), steps (or the
right-hand side calls where a peer reports no steps), the four errors of
:func:`~cosim.analysis.peers.common.errors`, and the peer's wall over native's at the same pressure
error and at the same distance error (native's curve interpolated log-log; ``~``: extrapolated).
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np

from cosim.analysis import work_precision as bench
from cosim.analysis.peers import casadi_idas, common, fmpy_cvode, scipy_ivp
from cosim.core.errors import CosimError, Interrupted
from cosim.io.files import atomic_write
from cosim.io.scene import bundled, load
from cosim.solver.simulate import build

RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
REFERENCE_RTOL = 1e-11
PEERS = ("reference", "scipy", "casadi", "fmpy", "fonsim")


def _scene(case: common.Case, rtol: float, backend: str = "native"):
    return load(bundled(case.scene), {"solver": {"rtol": rtol, "backend": backend},
                                      "experiment": {"duration": case.duration, "output_interval": case.interval}})


def _ours(case, rtol, backend, repeats) -> common.PeerRun:
    try:
        _, res, wall = bench.solve(_scene(case, rtol, backend), repeats)
    except Interrupted:
        raise
    except CosimError as exc:
        return common.PeerRun(backend, rtol, failure=str(exc).splitlines()[0])
    return common.from_result(backend, rtol, res, wall)


def sweep(cases=tuple(common.CASES), rtols=RTOLS, peers=PEERS, repeats: int = 1, budget: float = 60.0,
          make_fmu=None, say=print) -> list[dict]:
    """The rows of every case (names of :data:`common.CASES`), rtol and peer; ``make_fmu(scene, path)``
    exports the FMU for FMPy (None: FMPy is skipped); ``say`` gets a line per skipped peer and row."""
    rows = []
    for name in cases:
        case = common.CASES[name]
        ref_rtol, ref = _reference(case)
        if ref.failure:
            say(f"{name}: the reference run failed at every rtol down to {ref_rtol:g}: {ref.failure}")
            continue
        ref_scene = _scene(case, ref_rtol)
        system = build(ref_scene)
        y0 = np.array([ref.values[v.name][0] for v in system.variables]) / system.nominal
        runners = _runners(name, case, ref_scene, system, y0, peers, budget, make_fmu, say)
        mine = []
        for rtol in [r for r in rtols if r > ref_rtol]:
            for peer, fn in [("native", lambda r: _ours(case, r, "native", repeats))] + runners:
                run = fn(rtol)
                row = {"case": name, "peer": run.peer, "rtol": rtol, "wall": run.wall, "steps": run.steps,
                       "calls": run.calls, "inside": run.inside, "failure": run.failure, "reference_rtol": ref_rtol}
                if not run.failure:
                    row.update(common.errors(run, ref, case))
                mine.append(row)
        _ratios(mine)
        say(f"{name}: {case.duration:g} s simulated, reference: native at rtol {ref_rtol:g}")
        for row in mine:
            say(line(row))
        rows += mine
    return rows


def _reference(case: common.Case):
    """(rtol, run) of the tightest native run that finishes, from :data:`REFERENCE_RTOL` up to 1e-9."""
    for rtol in (REFERENCE_RTOL, 1e-10, 1e-9):
        ref = _ours(case, rtol, "native", 1)
        if not ref.failure:
            break
    return rtol, ref


def _runners(name, case, scene, system, y0, peers, budget, make_fmu, say) -> list:
    out = []
    if "reference" in peers:
        out.append(("reference", lambda r: _ours(case, r, "reference", 1)))
    if "scipy" in peers and not case.explicit:
        say(f"scipy: skipped on {name}: its DAE has no explicit ODE form along the run (dF/d(y'_d, y_a) "
            "singular in the gait's stick phases)")
    elif "scipy" in peers:
        out += [(m, lambda r, m=m: scipy_ivp.run(system, scene.solver, y0, case.duration, case.interval, r, m,
                                                 budget=budget)) for m in scipy_ivp.METHODS]
    if "casadi" in peers:
        if casadi_idas.available():
            out.append(("casadi", lambda r: casadi_idas.run(system, scene.solver, y0, case.duration,
                                                            case.interval, r, budget=budget)))
        else:
            say("casadi: not installed (pip install 'cosim-softrobot[peers]'): skipped")
    if "fmpy" in peers:
        out += _fmpy(name, case, scene, make_fmu, say)
    if "fonsim" in peers and name == "oscillator":
        say("fonsim: skipped: its restrictor is a turbulent orifice (diameter, loss coefficient), not the "
            "ISO 6358 conductance of these equations, and it has no snapping valve (see docs/peers.md)")
    return out


def _fmpy(name, case, scene, make_fmu, say) -> list:
    if make_fmu is None or not fmpy_cvode.available():
        say("fmpy: not installed or no FMU exporter given: skipped")
        return []
    import fmpy   # deferred: fmpy is heavy and optional
    folder = tempfile.mkdtemp(prefix=f"cosim-peers-{name}-")
    path = make_fmu(scene, os.path.join(folder, f"{name}.fmu"))
    unzipped = fmpy.extract(str(path), os.path.join(folder, "unzipped"))
    names = sorted({*case.distance, case.pressure})
    return [("fmpy", lambda r: fmpy_cvode.run(unzipped, names, case.duration, case.interval, r))]


def _ratios(rows: list[dict]) -> None:
    """Each row's wall over native's at its matched pressure and distance errors."""
    for row in rows:
        native = [r for r in rows if r["case"] == row["case"] and r["peer"] == "native" and not r["failure"]]
        for m in ("pressure", "distance"):
            ratio, inside = common.matched_ratio(row.get(m, math.nan), row["wall"],
                                                 [(r[m], r["wall"]) for r in native])
            row[f"x_{m}"] = ratio
            row[f"x_{m}_inside"] = inside


def _num(x, fmt=".1e") -> str:
    return format(x, fmt) if isinstance(x, (int, float)) and math.isfinite(x) else ""


def line(row: dict) -> str:
    """The markdown row of one run."""
    if row["failure"]:
        return f"| {row['case']} | {row['peer']} | {row['rtol']:g} | failed: {row['failure']} | | | | | | | |"
    work = str(row["steps"]) if row["steps"] >= 0 else (f"({row['calls']} calls)" if row["calls"] >= 0 else "")
    ratios = [("" if row.get(f"x_{m}_inside", True) else "~") + _num(row.get(f"x_{m}", math.nan), ".2f")
              if math.isfinite(row.get(f"x_{m}", math.nan)) else "" for m in ("pressure", "distance")]
    inside = f" ({row['inside']:.3g} in it)" if math.isfinite(row.get("inside", math.nan)) else ""
    return (f"| {row['case']} | {row['peer']} | {row['rtol']:g} | {row['wall']:.4g}{inside} | {work} | "
            f"{_num(row['distance'])} | {_num(row['period'])} | {_num(row['events'])} | "
            f"{_num(row['pressure'] / 1e3)} | {ratios[0]} | {ratios[1]} |")


HEADER = ["| case | peer | rtol | wall s | steps | err distance | err period | err events s | err p kPa | "
          "x native @ err p | x native @ err distance |", "|---|---|---|---|---|---|---|---|---|---|---|"]


def table(rows: list[dict]) -> list[str]:
    return HEADER + [line(r) for r in rows]


def plot(rows: list[dict], path) -> None:
    """Wall against pressure error, log-log, one panel per case."""
    import matplotlib   # deferred: matplotlib is heavy
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = plt.subplots(1, max(len(cases), 1), figsize=(5 * max(len(cases), 1), 4.2), squeeze=False)
    for ax, case in zip(axes[0], cases):
        mine = [r for r in rows if r["case"] == case and not r["failure"]]
        for k, peer in enumerate(dict.fromkeys(r["peer"] for r in mine)):
            pts = sorted((r["pressure"] / 1e3, r["wall"]) for r in mine if r["peer"] == peer and r["pressure"] > 0)
            if pts:
                ax.loglog(*zip(*pts), "o-" if peer == "native" else "s--", color=f"C{k}", label=peer)
        ax.set(title=case, xlabel="max pressure error [kPa]", ylabel="wall [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)


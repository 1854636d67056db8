"""Work-precision: run time against error for the docs/performance.md §1 oscillator, as docs/performance.md measured
its anchors (section 2), so that our solver paths stand in the same table as the peers measured there.

The 7-state model with the two lumped feet (bundled ``oscillator_benchmark``), 100 valve cycles: 141 s for
the discrete switch, 156 s for the membrane (docs/performance.md: 101 openings each), 0.05 s outputs. For each
valve fidelity and rtol (atol = rtol x each variable's nominal), on the native backend (and, with
--reference, scikit-sundae's IDA on the generated Python model), against our own rtol 1e-10 run:

* ``err x_f`` = |xf(T) - xf_ref(T)| / (xf_ref(T) - xf(0)), relative to the distance crawled;
* ``err period`` = relative error of the mean period over the complete cycles;
* ``err p`` = max |p - p_ref| on the common output grid, kPa (dominated by the switching times' drift);
* wall = the integration (median of --repeats; the model is built first), IDA's steps, residual calls
  and Jacobians;
* ``x C+jac`` = our wall divided by docs/performance.md's ``C+jac`` anchor (its C driver with the analytic
  Jacobian on the same SUNDIALS libraries) interpolated log-log at the same ``err p``; ``~``: outside
  the anchor's measured range (extrapolated). The peers' walls at a matched error are in docs/performance.md
  section 3 (scipy solve_ivp LSODA/BDF/Radau: 60-400 x C+jac; scikit-sundae with Python callbacks 25-65 x);
  the peers run side by side on the same equations, with events, are benchmarks/peers.py (docs/peers.md).

Writes work_precision.png (wall against err p, log-log, with the anchor) into --out.

    python benchmarks/work_precision.py [--repeats 3] [--reference] [--out DIR] [--write-docs]

``--write-docs`` writes the table into docs/results.md (its ``generated:work_precision`` block).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

import oscillator   # benchmarks/oscillator.py: the same scene
from docs_tables import write_generated   # beside this script
from cosim.analysis import work_precision as bench
from cosim.analysis.oscillation import cycle_metrics
from cosim.core.errors import CosimError

DURATION = {"switch": 141.0, "membrane": 156.0}     # docs/performance.md §1: 101 openings = 100 cycles
RTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
#: docs/performance.md §3, variant C+jac (err p kPa, wall s) at rtol 1e-4, 1e-6, 1e-8
ANCHOR = {"switch": ((1.9, 0.0331), (3.2e-2, 0.0696), (2.2e-4, 0.124)),
          "membrane": ((1.1, 0.0567), (2.5e-2, 0.112), (3.8e-4, 0.223))}


def solve(fidelity: str, rtol: float, backend: str, repeats: int):
    _, res, wall = bench.solve(oscillator.scene(fidelity, backend, rtol, DURATION[fidelity]), repeats)
    return res, wall


def errors(res, ref) -> dict:
    xf, xr = np.asarray(res["feet.front_position"]), np.asarray(ref["feet.front_position"])
    p, pr = np.asarray(res["actuator.gauge_pressure"]), np.asarray(ref["actuator.gauge_pressure"])
    m, mr = cycle_metrics(res, "valve", "actuator.gauge_pressure"), cycle_metrics(ref, "valve", "actuator.gauge_pressure")
    n = min(len(p), len(pr))
    return {"x": abs(xf[-1] - xr[-1]) / (xr[-1] - xr[0]), "period": abs(m.period - mr.period) / mr.period,
            "p": float(np.abs(p[:n] - pr[:n]).max()) / 1e3, "cycles": m.cycles}


def anchor_ratio(fidelity: str, err_p: float, wall: float) -> str:
    """Our wall over the C+jac anchor's, log-log interpolated at the same err p ('~': extrapolated)."""
    pts = sorted(ANCHOR[fidelity])                       # increasing err p
    le, lw = np.log([e for e, _ in pts]), np.log([w for _, w in pts])
    x = math.log(err_p) if err_p > 0 else le[0]
    k = int(np.clip(np.searchsorted(le, x) - 1, 0, len(le) - 2))
    w_anchor = math.exp(lw[k] + (lw[k + 1] - lw[k]) * (x - le[k]) / (le[k + 1] - le[k]))
    mark = "" if le[0] <= x <= le[-1] else "~"
    return f"{mark}{wall / w_anchor:.2f}"


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--reference", action="store_true", help="also scikit-sundae's IDA (slow: ~20x)")
    ap.add_argument("--out", default=".", help="folder for work_precision.png")
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/results.md")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    backends = ("native", "reference") if args.reference else ("native",)
    rows = []
    lines = [f"wall: the integration, median of {args.repeats} (reference rows: 1 run); load average "
             f"{os.getloadavg()[0]:.2f} at the start, {os.cpu_count()} cores", "",
             "| backend | valve | rtol | wall s | err x_f | err period | err p kPa | steps | residual calls | "
             "Jacobians | x C+jac @ matched err p |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    for fidelity in ("switch", "membrane"):
        ref, _ = solve(fidelity, 1e-10, "native", 1)
        for backend in backends:
            for rtol in RTOLS:
                try:
                    res, wall = solve(fidelity, rtol, backend, args.repeats if backend == "native" else 1)
                except CosimError as exc:
                    lines.append(f"| {backend} | {fidelity} | {rtol:g} | failed: {exc} | | | | | | | |")
                    print(lines[-1], flush=True)
                    continue
                e, st = errors(res, ref), res.attrs["stats"]
                calls = st["res_evals"] + (st.get("lin_res_evals") or 0)
                row = {"backend": backend, "valve": fidelity, "rtol": rtol, "wall": wall, **e,
                       "steps": st["steps"], "res": calls, "jac": st["jac_evals"]}
                row["x_anchor"] = anchor_ratio(fidelity, e["p"], wall)
                rows.append(row)
                lines.append(f"| {backend} | {fidelity} | {rtol:g} | {wall:.4g} | {e['x']:.1e} | {e['period']:.1e} | "
                             f"{e['p']:.1e} | {st['steps']} | {calls} | {st['jac_evals']} | {row['x_anchor']} |")
                print(lines[-1], flush=True)
    if args.write_docs:
        write_generated("work_precision", lines)
    plot(rows, Path(args.out) / "work_precision.png")
    return rows


def plot(rows, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from cosim.io.files import atomic_write
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for fidelity, colour in (("switch", "C0"), ("membrane", "C1")):
        for backend, marker in (("native", "o-"), ("reference", "s--")):
            mine = [r for r in rows if r["valve"] == fidelity and r["backend"] == backend]
            if mine:
                ax.loglog([r["p"] for r in mine], [r["wall"] for r in mine], marker, color=colour,
                          label=f"cosim {backend}, {fidelity}")
        e, w = zip(*sorted(ANCHOR[fidelity]))
        ax.loglog(e, w, "x:", color=colour, label=f"docs/performance.md C+jac anchor, {fidelity}")
    ax.set_xlabel("max pressure error [kPa] (against rtol 1e-10)")
    ax.set_ylabel("wall time of 100 cycles [s]")
    ax.set_title("work-precision: the docs/performance.md §1 oscillator")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=120))
    plt.close(fig)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""Robustness of the whole robot at ordinary tolerances: the bundled robot scenes (phototaxis, crawler,
phototaxis_stroke) with the body as a table and as the lattice in the DAE, on both feet laws (the
coupled law, ``coupling = "velocity"``, and the per-axis regularised law, ``coupling = "axes"``), at
rtol 1e-3 ... 1e-8 and output intervals 1 ms ... 2 s (native backend).

    python benchmarks/robustness.py [--horizon 20] [--full] [--scenes crawler,phototaxis]
                                    [--bodies table,lattice] [--laws coupled,axes]

Prints one Markdown row per run: completed or stopped (time, component, reason), IDA steps, recovery
restarts, consistent-initialisation retries and the wall time of the run. The default grid is every
rtol at a 10 ms output interval plus every output interval at rtol 1e-4 (the issue's failing
tolerance); ``--full`` runs the whole product. The scenes' own [solver] sections are kept except for
rtol (and its atol) so that what is measured is what a user who loosens rtol gets; ``--solver
newton_rate_floor=5`` adds a [solver] value to every run (docs/verification.md, "Robustness").
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import cosim
from cosim.core.errors import CosimError, SolverError
from cosim.io.scene import bundled, load
from docs_tables import printed, write_printed   # beside this script (on sys.path when run as one)

RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
INTERVALS = (1e-3, 1e-2, 0.1, 2.0)
LAWS = {"coupled": "velocity", "axes": "axes"}


def overrides(body: str, law: str, rtol: float, interval: float, horizon: float, extra=None) -> dict:
    """The scene overrides of one run (``extra``: more component parameters, name -> params)."""
    comps = {"body": {"params": {"fidelity": body}}, "gait": {"params": {"coupling": LAWS[law]}}}
    for name, params in (extra or {}).items():
        comps.setdefault(name, {"params": {}})["params"].update(params)
    return {"solver": {"rtol": rtol}, "components": comps,
            "experiment": {"duration": horizon, "output_interval": interval}}


def run_one(name: str, over: dict) -> dict:
    """One run: a dict with status ('completed', 'stopped', 'refused'), where/why, steps, recoveries,
    IC retries, wall time, final heading [deg] and crawl distance [m]."""
    t0 = time.perf_counter()
    out = {"status": "completed", "why": "", "steps": 0, "recoveries": 0, "ic_retries": 0,
           "heading": math.nan, "distance": math.nan}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # the recovery note: counted below
            res = cosim.run(load(bundled(name), over))
        stats = res.attrs["stats"]
    except SolverError as exc:
        out.update(status="stopped", why=_reason(exc))
        stats = exc.partial.attrs.get("stats", {}) if exc.partial is not None else {}
        res = None
    except CosimError as exc:
        out.update(status="refused", why=str(exc).splitlines()[0][:110])
        stats, res = {}, None
    out["wall"] = time.perf_counter() - t0
    out["steps"] = int(stats.get("steps", 0) or 0)
    out["recoveries"] = int(stats.get("recoveries", 0) or 0)
    out["ic_retries"] = int(stats.get("ic_retries", 0) or 0)
    if res is not None:
        cx, cy = res["gait.centre_x"], res["gait.centre_y"]
        out["heading"] = math.degrees(float(res["gait.mean_heading"][-1]))
        out["distance"] = math.hypot(float(cx[-1] - cx[0]), float(cy[-1] - cy[0]))
    return out


def _reason(exc: SolverError) -> str:
    where = f"t = {exc.time:.4g} s" if exc.time is not None else "t = ?"
    text = str(exc).split(": ", 1)[-1].replace("\n", " ")
    return f"{where}, {exc.component or '?'}: {text[:120]}"


def grid(full: bool):
    """(rtol, interval) pairs of the sweep."""
    if full:
        return [(r, dt) for r in RTOLS for dt in INTERVALS]
    pairs = [(r, 1e-2) for r in RTOLS]
    return pairs + [(1e-4, dt) for dt in INTERVALS if dt != 1e-2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon", type=float, default=20.0, help="duration of each run [s]")
    ap.add_argument("--full", action="store_true", help="every rtol x every output interval")
    ap.add_argument("--scenes", default="phototaxis,crawler,phototaxis_stroke")
    ap.add_argument("--bodies", default="table,lattice")
    ap.add_argument("--laws", default="coupled,axes")
    ap.add_argument("--rtols", default="", help="comma-separated rtols (default: the grid's)")
    ap.add_argument("--solver", action="append", default=[], metavar="KEY=VALUE",
                    help="a further [solver] value for every run, e.g. newton_rate_floor=5 (repeatable)")
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/verification.md (its block robustness)")
    args = ap.parse_args(argv)
    with printed() as lines:
        _sweep(args)
    if args.write_docs:
        write_printed("robustness", lines)


def _sweep(args) -> None:
    pairs = grid(args.full)
    solver = {k: float(v) if k != "backend" else v for k, v in (kv.split("=", 1) for kv in args.solver)}
    if args.rtols:
        wanted = [float(r) for r in args.rtols.split(",")]
        pairs = [(r, 1e-2) for r in wanted]
    print(f"## Robot robustness ({args.horizon:g} s horizon, native backend{''.join(f', {k} = {v:g}' for k, v in solver.items())})\n")
    print("| scene | body | feet law | rtol | output s | result | steps | recoveries | IC retries | wall s | "
          "heading deg | distance mm |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    totals = {"completed": 0, "stopped": 0, "refused": 0, "recovered": 0}
    for name in args.scenes.split(","):
        for body in args.bodies.split(","):
            for law in args.laws.split(","):
                for rtol, dt in pairs:
                    over = overrides(body, law, rtol, dt, args.horizon)
                    over["solver"].update(solver)
                    r = run_one(name, over)
                    totals[r["status"]] += 1
                    totals["recovered"] += r["status"] == "completed" and r["recoveries"] > 0
                    result = r["status"] if r["status"] == "completed" else f"{r['status']}: {r['why']}"
                    print(f"| {name} | {body} | {law} | {rtol:g} | {dt:g} | {result} | {r['steps']} | "
                          f"{r['recoveries']} | {r['ic_retries']} | {r['wall']:.2f} | {r['heading']:+.3f} | "
                          f"{1e3 * r['distance']:.3f} |", flush=True)
    print(f"\ncompleted {totals['completed']} (of which {totals['recovered']} with recovery restarts), "
          f"stopped {totals['stopped']}, refused {totals['refused']}")


if __name__ == "__main__":
    main()

"""The robot crawling straight ([SM] Fig. S2: about 1 cm per actuation cycle), no modules.

The bundled ``crawler`` scene: the pump and bistable valve of the oscillator scene drive the
force-balance actuator (HGO tube), which stretches the 4 x 14 kirigami body on two anisotropic
frictional contacts (planar gait). Runs the body as a table and as the lattice in the DAE, side by
side, writes ``crawl_straight_<fidelity>.nc`` and ``crawl_straight.png`` and prints, per fidelity,
the valve period, the distance per cycle (cm), the speed (cm/min), the heading change and the
difference between the two fidelities, next to docs/facts.md's estimates (about 1 cm per cycle, 10-30
cm/min, Gaps 6).

Then the same robot with a rigid 1 x N_d constraint on its left edge (N_d = 2 ... 5, table body,
centred): the heading change per cycle and the turning radius on the scene's body-wide feet (a rear
and a front pair at +-2 cm, coupled friction law), on point feet at the ends of the spine (the
gait's defaults: independent axes, imposed bending, as the crawler had before), and the body's
bending swing alpha_max - alpha_min over a cycle (what an anchored end that keeps its orientation
turns by), next to docs/facts.md Gaps 7's estimate (alpha(P_c) - alpha(P_min) from the annular-sector
formula with lambda 1.09 -> 1.19: about 1.5 deg per cycle for N_d = 2 and 4.4 for N_d = 4).

    python experiments/crawl_straight.py [--out DIR] [--cycles 20] [--friction switched|regularised]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cosim.components.gait import point_feet as gait_point_feet
import cosim
from cosim.analysis.oscillation import cycle_metrics
from cosim.io.plot import plot_traces
from cosim.io.scene import bundled, load
from cosim.solver.simulate import save
from docs_block import printed, write_printed   # beside this script (on sys.path when run as one)


def crawl_metrics(res, period: float) -> dict:
    """Distance per cycle and speed from whole cycles after the first (the start-up), heading drift."""
    t, x, y = res.time, res["gait.centre_x"], res["gait.centre_y"]
    opens = [e for e, comp, name in zip(res.event_time, res.event_component, res.event_name)
             if comp == "valve" and name == "snap_open"]
    if len(opens) < 3:
        raise RuntimeError(f"only {len(opens)} valve openings: run longer")
    t0, t1 = opens[1], opens[-1]
    x0, x1 = np.interp(t0, t, x), np.interp(t1, t, x)
    y0, y1 = np.interp(t0, t, y), np.interp(t1, t, y)
    cycles = len(opens) - 2
    step = float(np.hypot(x1 - x0, y1 - y0)) / cycles
    heading = res["gait.mean_heading"]
    return {"cycles": cycles, "period": period, "cm_per_cycle": 100.0 * step,
            "cm_per_min": 100.0 * step / period * 60.0,
            "heading_change_deg": float(np.degrees(heading[-1] - heading[0])),
            "distance_cm": 100.0 * float(np.hypot(x[-1] - x[0], y[-1] - y[0]))}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--cycles", type=int, default=20, help="valve cycles to simulate (about)")
    ap.add_argument("--friction", default="regularised", choices=("switched", "regularised"))
    ap.add_argument("--write-docs", action="store_true",
                    help="write what it prints into docs/results.md (its block crawl_straight)")
    args = ap.parse_args(argv)
    with printed() as lines:
        result = _run(args)
    if args.write_docs:
        write_printed("crawl_straight", lines, fenced=True)
    return result


def _run(args):
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, metrics = {}, {}
    for fidelity in ("table", "lattice"):
        scene = load(bundled("crawler"), {
            "experiment": {"duration": 1.6 * (args.cycles + 1), "output_interval": "5 ms"},
            "components": {"body": {"params": {"fidelity": fidelity}},
                           "gait": {"params": {"friction": args.friction}}}})
        res = cosim.run(scene)
        nc, _ = save(res, out / f"crawl_straight_{fidelity}.nc")
        cyc = cycle_metrics(res, "valve", "actuator.gauge_pressure")
        m = crawl_metrics(res, cyc.period)
        st = res.attrs["stats"]
        m.update(steps=int(st["steps"]), solve_time=float(st["solve_time"]), unknowns=int(st["unknowns"]))
        results[fidelity], metrics[fidelity] = res, m
        print(f"{fidelity} body: {m['cycles']} cycles of {m['period']:.4f} s: {m['cm_per_cycle']:.3f} cm/cycle, "
              f"{m['cm_per_min']:.1f} cm/min, heading change {m['heading_change_deg']:+.3g} deg "
              f"({m['steps']} steps, {m['solve_time']:.3f} s in IDA) -> {nc}")
    tb, lt = metrics["table"], metrics["lattice"]
    print(f"table - lattice: {tb['cm_per_cycle'] - lt['cm_per_cycle']:+.4f} cm/cycle "
          f"({100 * (tb['cm_per_cycle'] / lt['cm_per_cycle'] - 1):+.3f} %), period {tb['period'] - lt['period']:+.2e} s")
    print("docs/facts.md: about 1 cm per cycle ([SM] Fig. S2), 10-30 cm/min (Gaps 6, Est.)")
    turning = {}
    point_feet = gait_point_feet()
    for n_d, feet in [(n, f) for n in (2, 3, 4, 5) for f in ("wide", "point")]:
        if feet == "point" and args.friction == "switched":
            continue
        gait = {"friction": args.friction}
        if args.friction == "switched":     # the coupled law is the regularised one's
            gait.update(coupling="axes")
        scene = load(bundled("crawler"), {
            "experiment": {"duration": 1.6 * 11, "output_interval": "10 ms"},
            "components": {"body": {"params": {"fidelity": "table", "constraint_side": "left",
                                               "constraint_first": (14 - n_d) // 2, "constraint_count": n_d}},
                           "gait": {"params": {**gait, **(point_feet if feet == "point" else {})}}}})
        res = cosim.run(scene)
        cyc = cycle_metrics(res, "valve", "actuator.gauge_pressure")
        opens = [t for t, c, n in zip(res.event_time, res.event_component, res.event_name)
                 if c == "valve" and n == "snap_open"]
        psi = np.interp([opens[1], opens[-1]], res.time, res["gait.mean_heading"])
        per_cycle = float(np.degrees(psi[1] - psi[0])) / (len(opens) - 2)
        m = crawl_metrics(res, cyc.period)
        alpha = np.degrees(res["body.bending"])
        radius = m["cm_per_cycle"] / np.radians(per_cycle) if per_cycle else float("inf")   # cm
        lo, hi = float(alpha[len(alpha) // 2:].min()), float(alpha[len(alpha) // 2:].max())
        turning[n_d, feet] = {"deg_per_cycle": per_cycle, "radius_cm": radius, "cm_per_cycle": m["cm_per_cycle"],
                              "alpha_range_deg": (lo, hi), "swing_deg": hi - lo}
        print(f"N_d = {n_d}, {feet} feet: heading {per_cycle:+.3f} deg/cycle ({per_cycle / (hi - lo):.0%} of the "
              f"bending swing {hi - lo:.2f} deg, alpha {lo:.2f}..{hi:.2f} deg), {m['cm_per_cycle']:.3f} cm/cycle, "
              f"turning radius {radius:.0f} cm")
    metrics["turning"] = turning
    print("docs/facts.md Gaps 7 (Est.): about 1.5 deg/cycle for N_d = 2, 4.4 deg/cycle for N_d = 4 (rigid 1 x 4, "
          "the sector formula's alpha between lambda 1.09 and 1.19)")
    png = plot_traces({f"{k} body": (r.time, r["gait.centre_x"]) for k, r in results.items()},
                      out / "crawl_straight.png", ylabel="body centre x [cm]", scale=100.0,
                      title="Straight crawl: pump + valve + HGO actuator + 4 x 14 kirigami body on two feet")
    print(f"wrote {png}")
    return metrics


if __name__ == "__main__":
    main()

"""Stress: the docs/performance.md §1 oscillator (with the lumped feet) at tolerance extremes, with a very stiff
membrane, with the snap pressure close to the supply, and over 10^4 cycles (native backend); and the
whole robot (the bundled crawler, table body) with friction widths down to 1e-6 m/s and a membrane valve
up to 10^4 x stiffer, each completed or stopped with its diagnosis (component, time, reason).

Prints tables (no assertions): steps, wall time, period and its error against a tight
reference (rtol 1e-11) -- a first work-precision view.

    python benchmarks/stress.py [--cycles 10000] [--robot-only]
"""

from __future__ import annotations

import argparse
import math
import time

import cosim
from cosim.analysis.oscillation import cycle_metrics
from cosim.core.errors import CosimError
from cosim.io.scene import bundled, load
from docs_tables import printed, write_printed   # beside this script (on sys.path when run as one)


def scene(**over):
    solver = {k: over.pop(k) for k in ("rtol",) if k in over}
    experiment = {"duration": over.pop("duration", 30.0), "output_interval": over.pop("output_interval", 0.05)}
    params = {"valve": {"params": over.pop("valve", {})}, "supply": {"params": over.pop("supply", {})}}
    return load(bundled("oscillator_benchmark"), {"solver": solver, "experiment": experiment, "components": params})


def period_of(sc):
    t0 = time.perf_counter()
    res = cosim.run(sc)
    wall = time.perf_counter() - t0
    return res, cycle_metrics(res, "valve", "actuator.gauge_pressure"), wall


def tolerance_sweep():
    print("## Tolerance extremes (30 s, native backend)\n")
    print("| valve | rtol | steps | residual calls | solve s | period s | period rel. error |")
    print("|---|---|---|---|---|---|---|")
    for fidelity in ("switch", "membrane"):
        ref = period_of(scene(rtol=1e-11, valve={"fidelity": fidelity}))[1].period
        for rtol in (1e-3, 1e-4, 1e-6, 1e-8, 1e-10):
            try:
                res, m, _ = period_of(scene(rtol=rtol, valve={"fidelity": fidelity}))
            except CosimError as exc:
                print(f"| {fidelity} | {rtol:g} | failed: {exc} | | | | |")
                continue
            st = res.attrs["stats"]
            print(f"| {fidelity} | {rtol:g} | {st['steps']} | {st['res_evals']} | {st['solve_time']:.4f} | "
                  f"{m.period:.7f} | {abs(m.period - ref) / ref:.1e} |")


def stiff_membrane():
    print("\n## Stiff membranes (rtol 1e-6, 30 s, 1 ms outputs for peak and trough)\n")
    print("| natural frequency | steps | solve s | period s | peak kPa | trough kPa |")
    print("|---|---|---|---|---|---|")
    for hz in (100, 1_000, 10_000, 100_000):
        res, m, _ = period_of(scene(rtol=1e-6, output_interval=0.001,
                                    valve={"fidelity": "membrane", "natural_frequency": 2 * math.pi * hz}))
        st = res.attrs["stats"]
        print(f"| {hz} Hz | {st['steps']} | {st['solve_time']:.4f} | {m.period:.5f} | {m.peak / 1e3:.3f} | "
              f"{m.trough / 1e3:.3f} |")
    res, m, _ = period_of(scene(rtol=1e-6, output_interval=0.001, valve={"fidelity": "switch"}))
    print(f"| switch (limit) | {res.attrs['stats']['steps']} | {res.attrs['stats']['solve_time']:.4f} | "
          f"{m.period:.5f} | {m.peak / 1e3:.3f} | {m.trough / 1e3:.3f} |")


def near_supply():
    print("\n## Snap pressure close to the 40 kPa supply (switch, rtol 1e-6)\n")
    print("| P_s - P_c | duration s | steps | first opening s | period s |")
    print("|---|---|---|---|---|")
    for margin in (15e3, 1e3, 100.0, 10.0):
        sc = scene(rtol=1e-6, duration=300.0, output_interval=0.5, valve={"snap_pressure": 40e3 - margin})
        res, m, _ = period_of(sc)
        print(f"| {margin:g} Pa | 300 | {res.attrs['stats']['steps']} | {m.first_opening:.3f} | {m.period:.4f} |")


def long_run(cycles: int):
    print(f"\n## Long run: {cycles} cycles (switch, rtol 1e-6, 1 s outputs)\n")
    sc = scene(rtol=1e-6, duration=1.3872 * cycles + 1.5, output_interval=1.0)
    res, m, wall = period_of(sc)
    st = res.attrs["stats"]
    opens = [t for t, n in zip(res.event_time, res.event_name) if n == "snap_open"]
    first, last = opens[1] - opens[0], opens[-1] - opens[-2]
    print("| cycles | steps | events | solve s | whole run s | us/step | first period s | last period s |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| {m.cycles} | {st['steps']} | {st['n_events']} | {st['solve_time']:.3f} | {wall:.3f} | "
          f"{1e6 * st['solve_time'] / st['steps']:.2f} | {first:.7f} | {last:.7f} |")


def robot_run(solver: dict, components: dict, duration: float = 10.0) -> str:
    """One crawler run: 'completed: steps, recoveries, crawl' or 'stopped: where, component, why'."""
    over = {"solver": {"rtol": 1e-6, "max_recoveries": 0, **solver}, "components": components,
            "experiment": {"duration": duration, "output_interval": 0.01}}
    t0 = time.perf_counter()
    try:
        res = cosim.run(load(bundled("crawler"), over))
    except CosimError as exc:
        where = f"t = {exc.time:.4g} s" if getattr(exc, "time", None) is not None else "before solving"
        return f"stopped: {where}, {getattr(exc, 'component', None) or '?'}: {str(exc).split(': ', 1)[-1][:110]} |  |  |"
    st = res.attrs["stats"]
    cx = res["gait.centre_x"]
    return (f"completed | {st['steps']} | {time.perf_counter() - t0:.2f} | "
            f"{1e3 * float(cx[-1] - cx[0]):.3f} mm")


def robot_stress():
    print("\n## Whole robot (crawler, table body, rtol 1e-6, 10 s, newton_rate_floor 5 vs IDA's own test)\n")
    print("| case | Newton test | result | steps | wall s | crawl |")
    print("|---|---|---|---|---|---|")
    omega0 = 2 * math.pi * 100.0
    cases = [(f"slip_velocity {w:g} m/s", {"gait": {"params": {"slip_velocity": w}}}) for w in (1e-4, 1e-5, 1e-6)]
    cases += [(f"membrane valve, stiffness x {k:g}",
               {"valve": {"params": {"fidelity": "membrane", "natural_frequency": omega0 * math.sqrt(k)}}})
              for k in (1.0, 10.0, 1e2, 1e3, 1e4)]
    for label, components in cases:
        for test, solver in (("floored", {"newton_rate_floor": 5.0}), ("IDA's", {})):
            print(f"| {label} | {test} | {robot_run(solver, components)} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=10_000)
    ap.add_argument("--robot-only", action="store_true", help="only the whole-robot stress table")
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/results.md (its block stress)")
    args = ap.parse_args(argv)
    with printed() as lines:
        robot_stress()
        if not args.robot_only:
            tolerance_sweep()
            stiff_membrane()
            near_supply()
            long_run(args.cycles)
    if args.write_docs:
        if args.robot_only:
            ap.error("--write-docs writes every table: leave out --robot-only")
        write_printed("stress", lines)


if __name__ == "__main__":
    main()

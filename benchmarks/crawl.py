"""Benchmark: 100 valve cycles of the straight crawl (scene ``crawler``) with the table body and with
the full 4 x 14 lattice in the DAE, against the feet-only oscillator (``oscillator_benchmark``).

Prints per case: wall time of the integration (median of --repeats; the model is built first),
IDA steps, µs per step, unknowns, the linear solver, and the cold compile time (a fresh cache
folder: code generation + gcc), next to the issue's targets (table body within 2x the feet-only
oscillator's cost; the lattice under 3 s for 100 cycles and under 3 s cold compile).

The feet-only oscillator and the table body run alternately (one of each per repeat) and their ratio
is the median of the per-repeat ratios: this VM's speed changes between processes and within seconds
(the same build takes 0.085 s or 0.12 s for the table crawl), so cases measured one after the other can
differ by 1.5x for no reason in the code. The load average is printed with the table.

    python benchmarks/crawl.py [--repeats 5] [--cycles 100] [--friction switched] [--no-lattice]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import cosim.components.gait
import cosim
from cosim.io.scene import bundled, load
from cosim.solver.simulate import build
from docs_tables import machine_note, write_generated   # beside this script (on sys.path when run as one)


def exact_cycles(make, cycles: int):
    """``make(duration)``'s scene cut at the valve's (cycles + 1)-th opening: the first fill, then exactly
    ``cycles`` whole valve cycles, whatever the case's period (the crawl's 1.31 s, the oscillator's
    1.39 s), so that every case is timed over the same number of cycles (one trial run finds the time)."""
    res = cosim.run(make(2.0 * (cycles + 2)))     # periods here are 1.2-1.6 s
    opens = [t for t, comp, name in zip(res.event_time, res.event_component, res.event_name)
             if comp == "valve" and name == "snap_open"]
    if len(opens) < cycles + 1:
        raise RuntimeError(f"only {len(opens)} valve openings in the trial run of {2.0 * (cycles + 2):g} s, need "
                           f"{cycles + 1} (a period above 2 s?)")
    return make(float(opens[cycles]))


def crawler(fidelity: str, cycles: int, friction: str, point_feet: bool = False):
    # point feet: the gait's simplest form (the crawler before the body-wide feet)
    gait = {"friction": friction, **(cosim.components.gait.point_feet() if point_feet else {})}
    return exact_cycles(lambda duration: load(bundled("crawler"), {
        "experiment": {"duration": duration, "output_interval": 0.05},
        "components": {"body": {"params": {"fidelity": fidelity}}, "gait": {"params": gait}}}), cycles)


def oscillator(cycles: int):
    return exact_cycles(lambda duration: load(bundled("oscillator_benchmark"), {
        "experiment": {"duration": duration, "output_interval": 0.05}}), cycles)


def cold_compile(scene) -> float:
    """Seconds to assemble, generate and compile the scene's model into an empty cache."""
    old = os.environ.get("COSIM_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["COSIM_CACHE_DIR"] = tmp
        try:
            from cosim.solver.native import backend as native_backend
            t0 = time.perf_counter()
            system = build(scene)
            native_backend.build(system.c_source)   # the cache key includes the folder: a real compile
            return time.perf_counter() - t0
        finally:
            if old is None:
                os.environ.pop("COSIM_CACHE_DIR", None)
            else:
                os.environ["COSIM_CACHE_DIR"] = old


def measure_together(cases: list[tuple[str, object]], repeats: int) -> list[dict]:
    """Cold compile of each case, then ``repeats`` rounds that run every case once (after a warm-up run
    each), so that the machine's changing speed reaches all cases alike."""
    colds = [cold_compile(scene) for _, scene in cases]
    systems = [build(scene) for _, scene in cases]
    last = [cosim.run(scene, system=system) for (_, scene), system in zip(cases, systems)]
    walls = [[] for _ in cases]
    for _ in range(repeats):
        for i, ((_, scene), system) in enumerate(zip(cases, systems)):
            last[i] = cosim.run(scene, system=system)
            walls[i].append(last[i].attrs["stats"]["solve_time"])
    rows = []
    for (label, _), cold, res, w in zip(cases, colds, last, walls):
        st = res.attrs["stats"]
        wall = statistics.median(w)
        rows.append({"case": label, "wall": wall, "walls": w, "steps": int(st["steps"]),
                     "us_step": 1e6 * wall / max(1, st["steps"]), "unknowns": int(st["unknowns"]),
                     "solver": st["linear_solver"], "cold": cold, "events": int(st["n_events"])})
    return rows


def measure(label: str, scene, repeats: int) -> dict:
    return measure_together([(label, scene)], repeats)[0]


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cycles", type=int, default=100)
    ap.add_argument("--friction", default="regularised", choices=("switched", "regularised"))
    ap.add_argument("--no-lattice", action="store_true", help="only the feet-only oscillator and the table body")
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/results.md (its block crawl)")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.cycles < 1:
        ap.error("--repeats and --cycles must be at least 1")
    rows = measure_together([("feet-only oscillator (oscillator_benchmark)", oscillator(args.cycles)),
                             (f"crawl, table body ({args.friction})", crawler("table", args.cycles, args.friction)),
                             ("  the same on two point feet", crawler("table", args.cycles, args.friction, True))],
                            args.repeats)
    if not args.no_lattice:
        rows.append(measure(f"crawl, 4x14 lattice in the DAE ({args.friction})",
                            crawler("lattice", args.cycles, args.friction), args.repeats))
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"{args.cycles} valve cycles after the first fill (each case cut at its own 101st opening), native backend, rtol 1e-6, median of {args.repeats}; load average {load}")
    print(f"{'case':<46} {'wall [s]':>9} {'steps':>8} {'us/step':>8} {'unknowns':>8} {'solver':>7} {'events':>7} "
          f"{'cold compile [s]':>16}")
    for r in rows:
        print(f"{r['case']:<46} {r['wall']:9.3f} {r['steps']:8d} {r['us_step']:8.2f} {r['unknowns']:8d} "
              f"{r['solver']:>7} {r['events']:7d} {r['cold']:16.2f}")
    base, table, point = rows[:3]
    for what, case in (("body-wide feet (the scene's)", table), ("two point feet", point)):
        ratios = sorted(t / b for t, b in zip(case["walls"], base["walls"]))
        print(f"table body / feet-only oscillator, {what}: {statistics.median(ratios):.2f}x, median of the "
              f"per-repeat ratios (range {ratios[0]:.2f}-{ratios[-1]:.2f}; target <= 2x)")
    if not args.no_lattice:
        lattice = rows[3]
        print(f"lattice: {lattice['wall']:.2f} s for {args.cycles} cycles (target < 3 s), cold compile "
              f"{lattice['cold']:.2f} s (target < 3 s)")
    if args.write_docs:
        write_generated("crawl", docs_table(rows, args))
    return rows


def docs_table(rows: list[dict], args) -> list[str]:
    """The table of docs/results.md: every case, then the table body's cost over the oscillator's."""
    lines = [f"{args.cycles} valve cycles after the first fill, native backend, rtol 1e-6, {args.friction} "
             f"friction, median of {args.repeats}; {machine_note()}", "",
             "| case | wall s | steps | µs/step | unknowns | linear solver | events | cold compile s |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['case'].strip()} | {r['wall']:.3f} | {r['steps']} | {r['us_step']:.2f} | {r['unknowns']} | "
              f"{r['solver']} | {r['events']} | {r['cold']:.2f} |" for r in rows]
    lines += ["", "| table body / feet-only oscillator | median of the per-repeat ratios | range |", "|---|---|---|"]
    for what, case in (("body-wide feet (the scene's)", rows[1]), ("two point feet", rows[2])):
        ratios = sorted(t / b for t, b in zip(case["walls"], rows[0]["walls"]))
        lines.append(f"| {what} | {statistics.median(ratios):.2f}x | {ratios[0]:.2f}-{ratios[-1]:.2f} |")
    return lines


if __name__ == "__main__":
    from cosim.core.errors import CosimError
    try:
        main()
    except (CosimError, RuntimeError) as exc:   # a case that cannot run: say which, no traceback
        raise SystemExit(f"benchmarks/crawl.py: {exc}")

"""Rerun cost: the per-run overhead outside IDA after System.bind (new parameter values, same
structure) for the bundled oscillator scene, on the native backend.

overhead = (bind + run wall time) - time inside the solver loop; median of many reruns.

    python benchmarks/rerun.py [--runs 200]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from cosim.io import scene as scene_io
from cosim.compiler.assembly import assemble
from cosim.solver.simulate import run
from docs_tables import printed, write_printed   # beside this script (on sys.path when run as one)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/results.md (its block rerun)")
    args = ap.parse_args(argv)
    with printed() as lines:
        _measure(args.runs)
    if args.write_docs:
        write_printed("rerun", [f"median of {args.runs} reruns", "", *lines])
    return 0


def _measure(runs: int) -> None:
    sc = scene_io.load(scene_io.bundled("oscillator"), {"experiment": {"duration": "10 s", "output_interval": "50 ms"}})
    t0 = time.perf_counter()
    base = assemble(sc.components, sc.connections)
    assembly = time.perf_counter() - t0
    run(sc, system=base)   # build or load the compiled model once
    binds, overheads, solves = [], [], []
    for k in range(runs):
        snap = 20e3 + 10.0 * k
        t0 = time.perf_counter()
        system = base.bind({"valve.snap_pressure": snap})
        t1 = time.perf_counter()
        r = run(sc, system=system)
        t2 = time.perf_counter()
        binds.append(t1 - t0)
        solves.append(r.attrs["stats"]["solve_time"])
        overheads.append((t2 - t0) - r.attrs["stats"]["solve_time"])
    ms = lambda xs: 1e3 * statistics.median(xs)  # noqa: E731
    print("| oscillator scene, 10 s | median ms |")
    print("|---|---|")
    print(f"| assemble (for comparison) | {1e3 * assembly:.2f} |")
    print(f"| bind | {ms(binds):.3f} |")
    print(f"| overhead outside IDA per rerun (bind + problem + session + packaging) | {ms(overheads):.3f} |")
    print(f"| inside the solver loop | {ms(solves):.3f} |")


if __name__ == "__main__":
    sys.exit(main())

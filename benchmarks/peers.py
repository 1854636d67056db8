"""Peers side by side: `cosim bench --peers` with the table and the work-precision plot written into docs/.

The oscillator (20 s), the crawler and the phototaxis robot (5 s each) at rtol 1e-3 ... 1e-9 on our
native and reference backends, SciPy solve_ivp (BDF, Radau, LSODA), CasADi IDAS and FMPy's CVode
(each skipped with a line if not installed), against our native run at rtol 1e-11 (1e-10 where that
fails). See cosim/analysis/peers/runner.py for the columns.

    python benchmarks/peers.py [--rtol R ...] [--cases oscillator,crawler] [--budget 60] [--write-docs]

``--write-docs`` writes the table into docs/peers.md (its ``generated:peers`` block) and the plot
into docs/peers.png.
"""

from __future__ import annotations

import argparse
import os
import sys

from docs_tables import DOCS, write_generated   # beside this script
from cosim.analysis.peers import common, runner
from cosim.fmi.exporter import export_fmu


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtol", action="append", type=float)
    ap.add_argument("--cases", default=",".join(common.CASES))
    ap.add_argument("--budget", type=float, default=60.0, help="wall seconds per peer run")
    ap.add_argument("--repeats", type=int, default=3, help="native runs per rtol (the median)")
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args(argv)
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in common.CASES]
    if unknown or args.budget <= 0 or args.repeats < 1:
        ap.error(f"--cases: expected some of {', '.join(common.CASES)}; --budget > 0; --repeats >= 1")
    said = []

    def say(text):
        said.append(text)
        print(text, flush=True)

    print("\n".join(runner.HEADER))
    rows = runner.sweep(cases, args.rtol or runner.RTOLS, repeats=args.repeats, budget=args.budget,
                        make_fmu=lambda sc, path: export_fmu(sc, path), say=say)
    lines = [f"load average {os.getloadavg()[0]:.2f} at the end, {os.cpu_count()} cores, Python "
             f"{sys.version.split()[0]}; native: median of {args.repeats}, the peers one run each", ""]
    lines += [s for s in said if not s.startswith("|")] + [""] + runner.table(rows)
    if args.write_docs:
        write_generated("peers", lines)
        runner.plot(rows, DOCS / "peers.png")
    return rows


if __name__ == "__main__":
    main()

"""Element kernels and linear solvers: compile time and cost per step against size.

The conduction chain of tests/element_models.py written as two element kernels (node, link):
for 10, 100, 1 000 and 10 000 nodes, the cold compile time (a fresh cache each time), the
generated source size, and µs per IDA step with the dense (up to 1 000 unknowns), band and
sparse (SuperLU_MT, COLAMD ordering) linear solvers on the native backend. For comparison, the
same chain written as scalar rows (one expression per row) for the sizes that compile in time.

    python benchmarks/elements.py [--sizes 10 100 1000 10000]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))   # the tests' element models

from cosim.solver.native import backend as native_backend  # noqa: E402
from cosim.compiler.assembly import assemble  # noqa: E402
from cosim.io.scene import Experiment, Scene, SolverSettings  # noqa: E402
from cosim.solver.simulate import run  # noqa: E402
from element_models import ChainElements, ChainParams, ChainScalar  # noqa: E402
from docs_tables import printed, write_printed  # noqa: E402  (beside this script)


def _cold_compile(system) -> float:
    with tempfile.TemporaryDirectory() as d:
        old = os.environ.get("COSIM_CACHE_DIR")
        os.environ["COSIM_CACHE_DIR"] = d
        try:
            model = native_backend.build(system.c_source)
            return model.compile_seconds
        finally:
            if old is None:
                os.environ.pop("COSIM_CACHE_DIR")
            else:
                os.environ["COSIM_CACHE_DIR"] = old


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000])
    ap.add_argument("--scalar-max", type=int, default=1000, help="largest scalar-row chain to compile")
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/results.md (its block elements)")
    args = ap.parse_args(argv)
    with printed() as lines:
        _table(args)
    if args.write_docs:
        write_printed("elements", lines)
    return 0


def _table(args) -> None:
    print("| form | unknowns | assemble s | C source kB | cold compile s | solver | steps | µs/step |")
    print("|---|---|---|---|---|---|---|---|")
    for form, cls in (("kernels", ChainElements), ("scalar rows", ChainScalar)):
        for n in args.sizes:
            if cls is ChainScalar and n > args.scalar_max:
                continue
            comp = cls("chain", ChainParams(count=n))
            t0 = time.perf_counter()
            system = assemble([comp], [])
            t_asm = time.perf_counter() - t0
            compile_s = _cold_compile(system)
            for solver in ("dense", "band", "sparse"):
                if solver == "dense" and n > 1000:
                    continue
                sc = Scene("chain", "", [comp], [], SolverSettings(rtol=1e-6, linear_solver=solver),
                           Experiment(duration=50.0, output_interval=1.0))
                r = run(sc, system=system)
                st = r.attrs["stats"]
                print(f"| {form} | {n} | {t_asm:.3f} | {len(system.c_source) / 1024:.1f} | {compile_s:.2f} | "
                      f"{solver} | {st['steps']} | {1e6 * st['solve_time'] / max(st['steps'], 1):.1f} |")


if __name__ == "__main__":
    sys.exit(main())

"""The kirigami body in a crawl: cost per step of the in-DAE 4 x 14 lattice against the table.

The docs/performance.md §1 oscillator with feet (bundled ``oscillator_benchmark``), the actuator in
force balance and a ``kirigami_body`` (1 x 4 rigid constraint on the left) loading it, for a
given number of valve cycles (two valve events each), rtol 1e-6, auto linear solver. Prints
unknowns, bandwidths, solver, steps, Jacobians, wall time and µs per step per fidelity (median
of --repeat runs), and the lattice model's cold compile time (a fresh cache).

    python benchmarks/kirigami_body.py [--cycles 100] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))   # sibling scripts by bare name

from cosim.solver.native import backend as native_backend  # noqa: E402
from cosim.io.scene import bundled, loads  # noqa: E402
from cosim.solver.simulate import build, run  # noqa: E402
from ramp_scenes import body_block  # noqa: E402

def crawl_scene(fidelity: str, duration: float) -> str:
    text = bundled("oscillator_benchmark").read_text()
    text = text.replace('type = "actuator_chamber"\nparams = { ', 'type = "actuator_chamber"\nparams = { mechanics = "force_balance", ')
    text = text.replace('duration = "20 s"', f'duration = "{duration} s"')
    if 'mechanics = "force_balance"' not in text or f'duration = "{duration} s"' not in text:
        raise SystemExit("the bundled oscillator_benchmark scene changed: update benchmarks/kirigami_body.py")
    return text + body_block(f'fidelity = "{fidelity}", constraint_side = "left"')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    # the period with the body: measure it once on the table model
    probe = run(loads(crawl_scene("table", 20.0)))
    valve = [t for t, c in zip(probe.event_time, probe.event_component) if c == "valve"]
    period = 2.0 * (valve[-1] - valve[0]) / max(len(valve) - 1, 1)     # two valve events per cycle
    duration = round(args.cycles * period, 3)
    print(f"valve period with the body ~ {period:.4f} s: {args.cycles} cycles = {duration} s simulated")
    print("| fidelity | unknowns | bandwidths | solver | steps | Jacobians | events | wall s | µs/step |")
    print("|---|---|---|---|---|---|---|---|---|")
    for fidelity in ("table", "lattice"):
        scene = loads(crawl_scene(fidelity, duration))
        system = build(scene)
        walls, r = [], None
        for _ in range(args.repeat):
            r = run(scene, system=system)
            walls.append(r.attrs["stats"]["solve_time"])
        st = r.attrs["stats"]
        wall = statistics.median(walls)
        print(f"| {fidelity} | {system.n} | {system.bandwidths()} | {r.attrs['solver']['linear_solver']} | {st['steps']} | "
              f"{st['jac_evals']} | {st['n_events']} | {wall:.3f} | {1e6 * wall / st['steps']:.1f} |")
        if fidelity == "lattice":
            with tempfile.TemporaryDirectory() as d:
                old = os.environ.get("COSIM_CACHE_DIR")
                os.environ["COSIM_CACHE_DIR"] = d
                try:
                    t0 = time.perf_counter()
                    model = native_backend.build(system.c_source)
                    print(f"lattice model: C source {len(system.c_source) / 1024:.0f} kB, cold compile "
                          f"{model.compile_seconds:.2f} s ({time.perf_counter() - t0:.2f} s wall)")
                finally:
                    if old is None:
                        os.environ.pop("COSIM_CACHE_DIR")
                    else:
                        os.environ["COSIM_CACHE_DIR"] = old
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark: the oscillator of docs/performance.md §1 (the 7-state model with the two lumped feet) on both backends.

100 valve cycles (141 s simulated, 0.05 s outputs) at rtol 1e-6 with the switch and the
membrane valve. Prints, per backend: wall time of the integration (median of 5; the model is
built and cached first), IDA steps, residual calls, us per step and per residual call, the
period and the crawl per cycle ((xf(end) - xf(0)) / complete cycles, as docs/performance.md §1), and the time to a first result in a fresh Python process with a cold and a warm compile cache.

    python benchmarks/oscillator.py [--repeats 5] [--skip-cold] [--write-docs]

``--write-docs`` writes the tables into docs/results.md (its ``generated:oscillator`` block).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import cosim
from cosim.analysis.oscillation import cycle_metrics
from cosim.io.scene import bundled, load
from cosim.solver.simulate import build
from docs_tables import write_generated   # beside this script (on sys.path when run as one)

DURATION = 141.0  # s: 101 openings = 100 cycles of the discrete valve (docs/performance.md §1)


def scene(fidelity: str, backend: str, rtol: float = 1e-6, duration: float = DURATION):
    return load(bundled("oscillator_benchmark"), {
        "solver": {"rtol": rtol, "backend": backend},
        "experiment": {"duration": duration, "output_interval": 0.05},
        "components": {"valve": {"params": {"fidelity": fidelity}}}})


def measure(fidelity: str, backend: str, repeats: int) -> dict:
    sc = scene(fidelity, backend)
    system = build(sc)
    res = cosim.run(sc, system=system)          # warm-up: compile (native) and import costs
    walls = []
    for _ in range(repeats):
        res = cosim.run(sc, system=system)
        walls.append(res.attrs["stats"]["solve_time"])
    st = res.attrs["stats"]
    wall = statistics.median(walls)
    calls = st["res_evals"] + (st.get("lin_res_evals") or 0)
    m = cycle_metrics(res, "valve", "actuator.gauge_pressure")
    return {"fidelity": fidelity, "backend": res.attrs["backend"], "wall": wall, "steps": st["steps"],
            "res": calls, "jac": st["jac_evals"], "events": st["n_events"], "reinits": st["reinits"],
            "us_step": 1e6 * wall / st["steps"], "us_res": 1e6 * wall / calls, "period": m.period,
            "cycles": m.cycles, "crawl": (res["feet.front_position"][-1] - res["feet.front_position"][0]) / m.cycles}


def first_result(cache_dir: str) -> float:
    code = ("import time; t = time.perf_counter(); import cosim; "
            "from cosim.io.scene import bundled; r = cosim.run(bundled('oscillator_benchmark')); "
            "print(time.perf_counter() - t, r.attrs['stats']['build_time'], r.attrs['stats']['cache_hit'])")
    env = dict(os.environ, COSIM_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    total = time.perf_counter() - t0
    inside, build_s, hit = out.stdout.split()
    return total, float(inside), float(build_s), hit == "True"


def table(rows: list[dict], repeats: int) -> list[str]:
    lines = [f"{DURATION:g} s simulated, rtol 1e-6, integration only, median of {repeats}; load average "
             f"{os.getloadavg()[0]:.2f}, {os.cpu_count()} cores, Python {sys.version.split()[0]}", "",
             "| valve | backend | wall s | steps | residual calls | Jacobians | events | µs/step | µs/residual | "
             "period s | crawl mm/cycle |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['fidelity']} | {r['backend']} | {r['wall']:.4f} | {r['steps']} | {r['res']} | {r['jac']} | "
              f"{r['events']} | {r['us_step']:.2f} | {r['us_res']:.2f} | {r['period']:.5f} | {1e3 * r['crawl']:.3f} |"
              for r in rows]
    for f in ("switch", "membrane"):
        nat, ref = (next(r for r in rows if r["fidelity"] == f and r["backend"] == b) for b in ("native", "reference"))
        lines.append(f"\n{f}: reference / native wall = {ref['wall'] / nat['wall']:.1f}x; "
                     f"same steps: {nat['steps'] == ref['steps']}")
    return lines


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--skip-cold", action="store_true", help="skip the fresh-process timings")
    ap.add_argument("--write-docs", action="store_true", help="write the tables into docs/results.md")
    args = ap.parse_args(argv)
    rows = [measure(f, b, args.repeats) for f in ("switch", "membrane") for b in ("native", "reference")]
    lines = table(rows, args.repeats)
    if not args.skip_cold:
        with tempfile.TemporaryDirectory() as cache:
            cold = first_result(cache)
            warm = first_result(cache)
        lines += ["", "Time to a first result in a fresh process (import + load + assemble + build + solve, "
                  "the 20 s scene):", "", "| compile cache | process wall s | inside Python s | compiling s |",
                  "|---|---|---|---|"]
        lines += [f"| {name} (cache hit: {hit}) | {total:.2f} | {inside:.2f} | {build_s:.3f} |"
                  for name, (total, inside, build_s, hit) in (("cold", cold), ("warm", warm))]
    print("\n".join(lines))
    if args.write_docs:
        write_generated("oscillator", lines)
    return rows


if __name__ == "__main__":
    main()

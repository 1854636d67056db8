"""Benchmark: µs per IDA step of the Fig. 7 oscillator with the built-in valve against the same scene
with the valve as an FMU (exported by cosim.fmi.exporter, imported as Model Exchange), on both
backends. On the native backend the FMU is called from C (cosim/fmi/importer/me_block.c); on the reference
backend through fmpy. 100 valve cycles (265 s simulated), rtol 1e-6, integration time only (the
models are built and cached first; the two scenes' runs interleaved; --repeats runs each on the
native backend, a third of that on the slow reference).

    python benchmarks/fmu.py [--repeats 9] [--fmi 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from cosim.solver.simulate import build, run

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))   # sibling scripts by bare name
import fmu_valve  # noqa: E402

DURATION = 265.5   # s: 100 cycles of the oscillator scene's 2.655 s period


def measure_pair(scenes: dict, backend: str, repeats: int) -> dict:
    """Integration time of each scene, the runs interleaved (A, B, A, B, ...) so that a machine shared
    with other jobs loads both alike; median and minimum per scene."""
    systems = {k: build(sc) for k, sc in scenes.items()}
    for k, sc in scenes.items():
        run(sc, system=systems[k], backend=backend)   # warm-up (compile, imports)
    walls = {k: [] for k in scenes}
    last = {}
    for _ in range(repeats):
        for k, sc in scenes.items():
            last[k] = run(sc, system=systems[k], backend=backend)
            walls[k].append(last[k].attrs["stats"]["solve_time"])
    out = {}
    for k, res in last.items():
        st = res.attrs["stats"]
        wall = statistics.median(walls[k])
        calls = st["res_evals"] + (st.get("lin_res_evals") or 0)
        out[k] = {"wall": wall, "steps": st["steps"], "res": calls, "jac": st["jac_evals"], "events": st["n_events"],
                  "us_step": 1e6 * wall / st["steps"], "us_res": 1e6 * wall / calls,
                  "us_step_min": 1e6 * min(walls[k]) / st["steps"]}
    return out


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--fmi", type=int, default=3, choices=(2, 3))
    args = ap.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="fmu-bench-"))
    path = fmu_valve.export_valve(folder, args.fmi)
    rows = []
    for backend in ("native", "reference"):
        scenes = {"built-in": fmu_valve.native_scene(DURATION),
                  f"FMU (FMI {args.fmi} ME)": fmu_valve.with_fmu_valve(path, duration=DURATION)}
        n = args.repeats if backend == "native" else max(1, args.repeats // 3)
        for label, m in measure_pair(scenes, backend, n).items():
            rows.append({"valve": label, "backend": backend, "repeats": n, **m})
    print(f"Fig. 7 oscillator (oscillator scene), {DURATION:g} s simulated, rtol 1e-6, integration only, runs of the "
          f"two valves interleaved (median; min in brackets)\n")
    print("| valve | backend | runs | wall s | steps | residual calls | Jacobians | events | µs/step | µs/residual |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['valve']} | {r['backend']} | {r['repeats']} | {r['wall']:.4f} | {r['steps']} | {r['res']} | "
              f"{r['jac']} | {r['events']} | {r['us_step']:.2f} ({r['us_step_min']:.2f}) | {r['us_res']:.2f} |")
    for backend in ("native", "reference"):
        a, b = (r for r in rows if r["backend"] == backend)
        print(f"\n{backend}: the FMU valve costs {b['us_step'] / a['us_step']:.2f}x the built-in valve per IDA step "
              f"(medians; {b['us_step_min'] / a['us_step_min']:.2f}x of the minima)")
    return rows


if __name__ == "__main__":
    main()

"""Benchmark: µs per IDA step of the Fig. 7 oscillator with the built-in valve against the same scene
with the valve as an FMU (exported by cosim.fmu_export, imported as Model Exchange), on both
backends. On the native backend the FMU is called from C (cosim/fmu/me_block.c); on the reference
backend through fmpy. 100 valve cycles (265 s simulated, 0.05 s outputs), rtol 1e-6, integration
time only (median of --repeats; the model is built and cached first).

    python benchmarks/fmu.py [--repeats 5] [--fmi 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from cosim.simulate import build, run

sys.path.insert(0, str(Path(__file__).parent.parent / "experiments"))
import fmu_valve  # noqa: E402

DURATION = 265.5   # s: 100 cycles of the default scene's 2.655 s period


def measure(scene, backend: str, repeats: int) -> dict:
    system = build(scene)
    res = run(scene, system=system, backend=backend)   # warm-up (compile, imports)
    walls = []
    for _ in range(repeats):
        res = run(scene, system=system, backend=backend)
        walls.append(res.attrs["stats"]["solve_time"])
    st = res.attrs["stats"]
    wall = statistics.median(walls)
    calls = st["res_evals"] + (st.get("lin_res_evals") or 0)
    return {"wall": wall, "steps": st["steps"], "res": calls, "jac": st["jac_evals"], "events": st["n_events"],
            "us_step": 1e6 * wall / st["steps"], "us_res": 1e6 * wall / calls}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--fmi", type=int, default=3, choices=(2, 3))
    args = ap.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="fmu-bench-"))
    path = fmu_valve.export_valve(folder, args.fmi)
    rows = []
    for backend in ("native", "reference"):
        for label, scene in (("built-in", fmu_valve.native_scene(DURATION)),
                             (f"FMU (FMI {args.fmi} ME)", fmu_valve.with_fmu_valve(path, duration=DURATION))):
            rows.append({"valve": label, "backend": backend, **measure(scene, backend, args.repeats)})
    print(f"Fig. 7 oscillator (default scene), {DURATION:g} s simulated, rtol 1e-6, median of {args.repeats} "
          f"(integration only)\n")
    print("| valve | backend | wall s | steps | residual calls | Jacobians | events | µs/step | µs/residual |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['valve']} | {r['backend']} | {r['wall']:.4f} | {r['steps']} | {r['res']} | {r['jac']} | "
              f"{r['events']} | {r['us_step']:.2f} | {r['us_res']:.2f} |")
    for backend in ("native", "reference"):
        a, b = (r for r in rows if r["backend"] == backend)
        print(f"\n{backend}: the FMU valve costs {b['us_step'] / a['us_step']:.2f}x the built-in valve per IDA step")
    return rows


if __name__ == "__main__":
    main()

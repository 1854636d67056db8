"""Benchmark: the cost of running an FMU's code in a worker process (isolation = "process") against
calling it in-process (isolation = "inline"), per block call, on the native and the reference backend:
the Van der Pol and bouncing-ball test FMUs (tests/fmus/, FMI 3 ME) and the whole oscillator scene
exported as one FMU by cosim.fmi.exporter (FMI 3 ME). Integration time only (the worker's start is in
the assembly), the inline and isolated runs interleaved; median of --repeats runs (a third of them on
the slow reference backend). The results of the two are checked to be bitwise equal.

    python benchmarks/fmu_isolation.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

from cosim.fmi.importer import worker
from cosim.io import scene as scene_io
from cosim.solver.simulate import build, run

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))          # the test FMUs' builder, by bare name
sys.path.insert(0, str(ROOT / "experiments"))
from fmus import build as fmu_build  # noqa: E402
import fmu_valve  # noqa: E402

TEST_SCENE = """[solver]
rtol = 1e-8
[experiment]
duration = "{duration} s"
output_interval = "10 ms"
[components.m]
type = "fmu"
params = {{ path = "{path}", isolation = "{iso}" }}
"""


#: experiments/fmu_valve.py's oscillator_fmu_scene (ME, 30 s), with the isolation key
OSC_SCENE = """[solver]
rtol = 1e-6
[experiment]
duration = "30 s"
output_interval = "5 ms"
[components.osc]
type = "fmu"
params = {{ path = "{path}", interface = "ModelExchange", outputs = ["actuator.gauge_pressure"], isolation = "{iso}", \
nominals = {{ "actuator.gauge_pressure" = 1e4, "pump.mass_supplied" = 1e-5, "atmosphere.mass_received" = 1e-5 }} }}
"""


def scenes(folder: Path) -> dict:
    """(label, duration) -> {isolation: Scene} for the three FMUs."""
    out = {}
    for model, duration in (("vanderpol", 60.0), ("bouncing", 2.0)):
        path = fmu_build.build(model, 3, folder)
        out[f"{model} (test FMU)"] = {iso: scene_io.loads(TEST_SCENE.format(duration=duration, path=path, iso=iso))
                                      for iso in ("inline", "process")}
    osc = fmu_valve.export_oscillator(folder, 3)
    out["oscillator (cosim export)"] = {iso: scene_io.loads(OSC_SCENE.format(path=osc, iso=iso))
                                        for iso in ("inline", "process")}
    return out


def measure(pair: dict, backend: str, repeats: int) -> dict:
    systems = {k: build(sc) for k, sc in pair.items()}
    walls = {k: [] for k in pair}
    last = {}
    for k, sc in pair.items():
        run(sc, system=systems[k], backend=backend)   # warm-up
    trips = ctypes.c_long.in_dll(worker.library(), "cosim_iso_round_trips")
    for _ in range(repeats):
        for k, sc in pair.items():
            before = trips.value
            last[k] = run(sc, system=systems[k], backend=backend)
            walls[k].append(last[k].attrs["stats"]["solve_time"])
            if k == "process":
                n_trips = trips.value - before
    a, b = last["inline"], last["process"]
    same = all(np.array_equal(x.data, y.data) for x, y in zip(a.variables, b.variables)) and np.array_equal(a.time,
                                                                                                          b.time)
    st = a.attrs["stats"]
    calls = st["res_evals"] + (st.get("lin_res_evals") or 0)
    med = {k: statistics.median(v) for k, v in walls.items()}
    return {"steps": st["steps"], "res": calls, "trips": n_trips, "same": same, "inline": 1e6 * med["inline"] / calls,
            "process": 1e6 * med["process"] / calls, "extra": 1e6 * (med["process"] - med["inline"]) / n_trips}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="fmu-isolation-bench-"))
    rows = []
    for label, pair in scenes(folder).items():
        for backend in ("native", "reference"):
            n = args.repeats if backend == "native" else max(1, args.repeats // 3)
            rows.append({"fmu": label, "backend": backend, "runs": n, **measure(pair, backend, n)})
    print("| FMU | backend | runs | steps | residual calls | block calls to the worker | µs/residual inline | "
          "µs/residual worker | extra µs per block call | bitwise equal |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['fmu']} | {r['backend']} | {r['runs']} | {r['steps']} | {r['res']} | {r['trips']} | "
              f"{r['inline']:.2f} | {r['process']:.2f} | {r['extra']:.1f} | {'yes' if r['same'] else 'NO'} |")
    print(f"\nload average while measured: {', '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    return rows


if __name__ == "__main__":
    main()

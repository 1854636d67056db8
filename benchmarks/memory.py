"""Memory of long runs: results are streamed to the netCDF file chunk by chunk.

For 10^3, 10^4 and 4x10^4 valve cycles of the bundled `oscillator_benchmark` scene (docs/performance.md
§1 without the feet; period 1.3872 s), recorded every 10 ms with every variable, each run in a
fresh process: peak resident memory, wall time, rows and file size; then the file is opened
lazily with xarray (dask chunks) and one variable's mean is computed chunk by chunk.

    python benchmarks/memory.py [--cycles 1000 10000 40000] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PERIOD = 1.3872   # s, the switch valve's period in this scene (README, docs/performance.md §1)

CHILD = r"""
import json, resource, sys, time
from cosim.io import scene as scene_io
from cosim.solver.simulate import run
cycles, out = float(sys.argv[1]), sys.argv[2]
sc = scene_io.load(scene_io.bundled("oscillator_benchmark"),
                   {"experiment": {"duration": cycles * %r, "output_interval": 0.01}})
t0 = time.perf_counter()
r = run(sc, output=out)
wall = time.perf_counter() - t0
print(json.dumps({"wall": wall, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "rows": r.attrs["stats"]["n_done"], "steps": r.attrs["stats"]["steps"],
                  "solve": r.attrs["stats"]["solve_time"]}))
""" % PERIOD


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=float, nargs="+", default=[1e3, 1e4, 4e4])
    ap.add_argument("--out", default=None, help="folder for the files (default: a temporary one, removed)")
    args = ap.parse_args(argv)
    folder = Path(args.out or tempfile.mkdtemp(prefix="cosim-memory-"))
    folder.mkdir(parents=True, exist_ok=True)
    print("| cycles | simulated s | rows | steps | wall s | solve s | peak RSS MB | file MB | lazy mean of actuator.pressure |")
    print("|---|---|---|---|---|---|---|---|---|")
    import xarray as xr
    for cycles in args.cycles:
        nc = folder / f"memory_{int(cycles)}.nc"
        proc = subprocess.run([sys.executable, "-c", CHILD, str(cycles), str(nc)], capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        m = json.loads(proc.stdout.strip().splitlines()[-1])
        t0 = time.perf_counter()
        with xr.open_dataset(nc, engine="netcdf4", chunks={"time": 1 << 18}) as ds:
            lazy = ds["actuator.pressure"].mean().compute().item()
        lazy_s = time.perf_counter() - t0
        size = nc.stat().st_size / 2 ** 20
        print(f"| {int(cycles)} | {cycles * PERIOD:.0f} | {m['rows']} | {m['steps']} | {m['wall']:.2f} | "
              f"{m['solve']:.2f} | {m['rss_mb']:.0f} | {size:.0f} | {lazy:.1f} Pa ({lazy_s:.2f} s) |")
        if args.out is None:
            nc.unlink()
    if args.out is None:
        os.rmdir(folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())

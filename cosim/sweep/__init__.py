"""Design sweeps: a base scene, axes over any scene value, Monte Carlo draws; each case a scene run
on a Dask cluster; one labelled xarray Dataset of per-case metrics.

A sweep file (TOML)::

    [sweep]
    scene = "oscillator"              # a bundled scene, or a scene file (relative to this file)
    metrics = ["period", "rise_time", "fall_time", "peak", "trough"]   # cosim.analysis.metrics
    series = false                    # true: keep each case's time series ([experiment] record), or a list
    imports = []                      # modules registering more metrics (imported by every worker too)

    [set]                             # fixed changes to the base scene (any scene key)
    experiment.duration = "20 s"
    components.feet = { type = "lumped_feet" }    # components can be added ...

    [[connect]]                       # ... and connections added to the scene's own
    from = "actuator.extension"
    to = "feet.extension"

    [[grid]]                          # one dimension per [[grid]]; several [[grid]]s are crossed
    key = "components.valve.params.snap_pressure"
    values = ["18 kPa", "20 kPa", "22 kPa"]       # or start/stop/num (spacing = "linear" | "log")

    [[grid]]                          # zipped: these keys move together along one dimension
    name = "thresholds"
    zip = [{ key = "components.valve.params.reset_pressure", values = ["10 kPa", "12 kPa"] },
           { key = "components.valve.params.open_conductance", start = "1e-10 m^3/(s*Pa)", stop = "3e-10 m^3/(s*Pa)", num = 2 }]

    [monte_carlo]                     # a `sample` dimension, crossed with the grid
    samples = 100
    seed = 1
    [[monte_carlo.draw]]
    key = "components.valve.params.snap_pressure"
    distribution = "normal"           # mean, std | "uniform": low, high | "lognormal": median, sigma (of ln)
    mean = "22 kPa"
    std = "0.5 kPa"

Every problem of the sweep file (unknown keys or key paths, bad units, distributions) is refused
before anything runs, naming the key. A case whose scene is invalid (say reset >= snap pressure at
one grid point) is *refused*, a case whose run fails is *failed*; both are recorded with their
message and the other cases complete.

Cases are keyed by a hash of their merged scene (quantities in SI) and the package version; each
completed case is stored at once as ``OUT.cases/<hash>.json`` (atomically), so an interrupted
sweep, run again, recomputes only the missing cases. Cases that differ only in numeric component
parameters, solver settings or the experiment share one assembled model: each worker assembles
(and compiles, through the on-disk cache) it once and rebinds the parameters per case
(``System.bind``).

The package, by job: :mod:`~cosim.sweep.spec` (read and check the sweep file),
:mod:`~cosim.sweep.cases` (the grid and Monte Carlo cases, their hashes),
:mod:`~cosim.sweep.store` (the on-disk case store), :mod:`~cosim.sweep.runner` (the Dask workers and
their model cache), :mod:`~cosim.sweep.dataset` (the labelled results Dataset).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.sweep.cases import Axis, Case, Dim, Draw, case_hash
from cosim.sweep.dataset import open_series, to_dataset
from cosim.sweep.runner import SweepRun, payloads, request_stop, run_case, run_cases, run_sweep
from cosim.sweep.spec import BUNDLED, MAX_CASES, Sweep, SweepError, bundled, load, loads, sweep_path
from cosim.sweep.store import STATUS, Store, series_dir, store_dir

__all__ = ["SweepError", "Sweep", "load", "loads", "run_sweep", "run_cases", "to_dataset", "open_series",
           "bundled", "store_dir", "series_dir", "STATUS", "sweep_path", "request_stop", "run_case", "payloads",
           "case_hash", "SweepRun", "Store", "Axis", "Case", "Dim", "Draw", "BUNDLED", "MAX_CASES",
           "run_bundled_script"]

#: the name tests and benchmarks/sweep.py call to batch cases for :func:`run_cases`
_payloads = payloads


def run_bundled_script(doc: str, name: str, stem: str, noun: str = "cases", argv=None):
    """What the sweep experiments share: parse ``--out DIR``, ``--workers N``, ``--scheduler ADDR``, run
    the bundled sweep ``name`` into ``DIR/stem.nc`` (resuming from its store) and print the count line.
    Returns (sweep, SweepRun, output folder)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--workers", type=int, help="LocalCluster worker processes (default: all cores)")
    ap.add_argument("--scheduler", help="an existing Dask scheduler address")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sw = load(bundled(name))
    done = run_sweep(sw, out / f"{stem}.nc", workers=args.workers, scheduler=args.scheduler)
    print(f"{len(sw.cases)} {noun} ({done.computed} computed on {done.cluster}, {done.reused} from the store) "
          f"in {done.wall_time:.1f} s: {done.count('ok')} ok, {done.count('failed')} failed, "
          f"{done.count('refused')} refused")
    return sw, done, out

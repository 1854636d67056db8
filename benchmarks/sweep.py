"""Sweep throughput on Dask: the bundled 200-case oscillator sweep (``oscillator_benchmark``: the
Fig. 7 oscillator of the oscillator scene, 30 s, snap pressure x supply flow) in this process one case
after another, then on a LocalCluster of 1 and of 2 worker processes.

Throughput = cases / wall time of ``run_sweep`` (every case computed: ``resume=False``) on a warm
cluster (one sweep run first, so the workers have imported cosim and built their model), runs on
the 1- and 2-worker clusters interleaved; the clusters' start-up is reported apart. Parallel
efficiency(n) = throughput(n) / (n x throughput(1)) within one repeat.
Per-case overhead outside the solve = a case's wall time on its worker minus its time inside the
solver loop (load and check the case's scene, rebind, session, metrics), and the client's share per
case (Dask messaging, the per-case store file, the Dataset) = (compute wall x workers - sum of
the cases' worker wall times) / cases.

    python benchmarks/sweep.py [--sweep oscillator_benchmark] [--repeats 5] [--workers 2] [--duration "300 s"]

Before each repeat the machine's parallel capacity is measured (a CPU-bound loop alone and in 2
processes at once): on a shared machine the sweep cannot scale beyond it.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from cosim import sweep


def _serial(sw) -> tuple[float, list[dict]]:
    payload = sweep._payloads(sw, sw.cases, len(sw.cases), None)[0]
    sweep.run_cases({**payload, "cases": payload["cases"][:1]})       # build / load the model once
    t0 = time.perf_counter()
    recs = sweep.run_cases(payload)
    return time.perf_counter() - t0, recs


def _spin(_=None) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(3_000_000):
        x += i
    return time.perf_counter() - t0


_BARRIER = None


def _init(barrier) -> None:
    global _BARRIER
    _BARRIER = barrier


def _spin_together(_=None) -> float:
    _BARRIER.wait()        # every process of the pool holds one task: they spin at the same time
    return _spin()


def capacity(pool, n: int) -> float:
    """How many cores' worth of CPU n processes get at once right now: n x (one alone) / (n at once)."""
    single = min(pool.apply(_spin) for _ in range(2))
    together = min(max(pool.map(_spin_together, range(n), chunksize=1)) for _ in range(2))
    return n * single / together


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default="oscillator_benchmark", help="bundled sweep name or sweep file")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2, help="the parallel cluster's worker processes")
    ap.add_argument("--duration", help="override the simulated time of every case, e.g. \"300 s\"")
    args = ap.parse_args(argv)
    import multiprocessing
    from distributed import LocalCluster
    overrides = {"experiment": {"duration": args.duration}} if args.duration else None
    sw = sweep.load(sweep.sweep_path(args.sweep), overrides)
    n, w = len(sw.cases), args.workers
    wall, recs = _serial(sw)
    solve = statistics.median(r["solve_time"] for r in recs)
    over = statistics.median(r["wall_time"] - r["solve_time"] for r in recs)
    print(f"sweep {sw.name}: {n} cases; median solve {1e3 * solve:.2f} ms, median overhead outside the "
          f"solve {1e3 * over:.2f} ms per case; in this process one by one {wall:.3f} s ({n / wall:.0f} cases/s)")
    ctx = multiprocessing.get_context("spawn")
    rows = []
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        pool = stack.enter_context(ctx.Pool(w, initializer=_init, initargs=(ctx.Barrier(w),)))
        starts, clusters = {}, {}
        for workers in (1, w):
            t0 = time.perf_counter()
            clusters[workers] = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                silence_logs=logging.ERROR))
            starts[workers] = time.perf_counter() - t0
        for k in range(args.repeats + 1):   # the first warms the workers up
            row = {"capacity": capacity(pool, w)}
            for workers, cluster in clusters.items():
                done = sweep.run_sweep(sw, Path(tmp) / f"w{workers}_{k}.nc", scheduler=cluster.scheduler_address,
                                       resume=False)
                assert done.count("ok") == n, f"{n - done.count('ok')} cases not ok"
                row[workers] = done
            if k:
                rows.append(row)
    print(f"LocalCluster start-up: {starts[1]:.2f} s (1 worker), {starts[w]:.2f} s ({w} workers)")
    print()
    print(f"| repeat | machine capacity, {w} processes | 1 worker: wall s | cases/s | {w} workers: wall s | cases/s | "
          f"parallel efficiency | overhead outside the solve ms/case (1 / {w}) | client share ms/case (1 / {w}) |")
    print("|---|---|---|---|---|---|---|---|---|")
    effs = []
    for k, row in enumerate(rows, 1):
        one, many = row[1], row[w]
        eff = (n / many.wall_time) / (w * n / one.wall_time)
        effs.append((row["capacity"], eff))

        def overhead(d):
            return 1e3 * statistics.median(r["wall_time"] - r["solve_time"] for r in d.records.values())

        def client(d):
            return 1e3 * (d.timings["compute"] * d.workers - sum(r["wall_time"] for r in d.records.values())) / n
        print(f"| {k} | {row['capacity']:.2f} cores | {one.wall_time:.3f} | {n / one.wall_time:.0f} | "
              f"{many.wall_time:.3f} | {n / many.wall_time:.0f} | {100 * eff:.0f} % | {overhead(one):.2f} / "
              f"{overhead(many):.2f} | {client(one):.2f} / {client(many):.2f} |")
    best = max(effs, key=lambda ce: ce[0])
    print(f"\nmedian efficiency {100 * statistics.median(e for _, e in effs):.0f} %; at the highest capacity "
          f"({best[0]:.2f} cores) {100 * best[1]:.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())

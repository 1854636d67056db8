"""Sweep throughput on Dask: the bundled 200-case oscillator sweep (``oscillator_benchmark``:
PERFORMANCE.md §1 oscillator, 20 s, snap pressure x supply pressure) in this process one case
after another, then on a LocalCluster of 1 and 2 worker processes.

Throughput = cases / wall time of ``run_sweep`` (every case computed: ``resume=False``) on a warm
cluster (one sweep run first, so the workers have imported cosim and built their model), runs on
the 1- and 2-worker clusters interleaved; the clusters' start-up is reported apart. Parallel efficiency(n) = throughput(n) / (n x throughput(1)).
Per-case overhead outside the solve = a case's wall time on its worker minus its time inside the
solver loop (load and check the case's scene, rebind, session, metrics), and the client's share per
case (Dask messaging, the per-case store file, the Dataset) = (compute wall x workers - sum of
the cases' worker wall times) / cases.

    python benchmarks/sweep.py [--sweep oscillator_benchmark] [--repeats 3] [--workers 1 2] [--duration "300 s"]

The machine's own parallel capacity is measured first (a CPU-bound loop in 1 and in 2 processes at
once): on a shared machine the sweep cannot scale beyond it.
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
    for i in range(4_000_000):
        x += i
    return time.perf_counter() - t0


def capacity(n: int) -> float:
    """How many cores' worth of CPU n processes get at once right now (n x single / parallel time;
    1 by definition for one process)."""
    import multiprocessing
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(n) as pool:
        pool.map(_spin, range(n))     # start-up
        single = min(pool.map(_spin, [None]) for _ in range(3))[0]
        together = min(max(pool.map(_spin, range(n))) for _ in range(3))
    return n * single / together


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default="oscillator_benchmark", help="bundled sweep name or sweep file")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--duration", help="override the simulated time of every case, e.g. \"300 s\"")
    args = ap.parse_args(argv)
    from distributed import LocalCluster
    overrides = {"experiment": {"duration": args.duration}} if args.duration else None
    sw = sweep.load(sweep.sweep_path(args.sweep), overrides)
    n = len(sw.cases)
    cap = {w: capacity(w) if w > 1 else 1.0 for w in args.workers}
    print("machine capacity now (CPU-bound loop, n processes at once): "
          + ", ".join(f"{w} -> {c:.2f} cores" for w, c in cap.items()) + f"; load average {os.getloadavg()[0]:.2f}")
    wall, recs = _serial(sw)
    solve = statistics.median(r["solve_time"] for r in recs)
    over = statistics.median(r["wall_time"] - r["solve_time"] for r in recs)
    print(f"sweep {sw.name}: {n} cases; median solve {1e3 * solve:.2f} ms, median overhead outside the "
          f"solve {1e3 * over:.2f} ms per case (in this process)")
    print()
    print("| where | workers | cluster start s | sweep wall s (median / best) | cases/s (median / best) | "
          "parallel efficiency (median / best) | worker overhead ms/case | client share ms/case |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| this process, one by one | — | — | {wall:.3f} | {n / wall:.0f} | — | {1e3 * over:.2f} | — |")
    runs: dict[int, list] = {w: [] for w in args.workers}
    starts = {}
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        clusters = {}
        for workers in args.workers:
            t0 = time.perf_counter()
            clusters[workers] = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                silence_logs=logging.ERROR))
            starts[workers] = time.perf_counter() - t0
        for k in range(args.repeats + 1):   # interleaved, so load from elsewhere hits both alike; the first warms up
            for workers, cluster in clusters.items():
                done = sweep.run_sweep(sw, Path(tmp) / f"w{workers}_{k}.nc", scheduler=cluster.scheduler_address,
                                       resume=False)
                assert done.count("ok") == n, f"{n - done.count('ok')} cases not ok"
                if k:
                    runs[workers].append(done)
    rates = {w: (n / statistics.median(r.wall_time for r in rs), n / min(r.wall_time for r in rs))
             for w, rs in runs.items()}
    one = rates.get(1)
    for workers, rs in runs.items():
        walls = sorted(r.wall_time for r in rs)
        mid = min(rs, key=lambda r: abs(r.wall_time - statistics.median(walls)))
        worker_over = statistics.median(r["wall_time"] - r["solve_time"] for r in mid.records.values())
        client = (mid.timings["compute"] * workers - sum(r["wall_time"] for r in mid.records.values())) / n
        med, best = rates[workers]
        eff = (f"{100 * med / (workers * one[0]):.0f} % / {100 * best / (workers * one[1]):.0f} %" if one else "—")
        print(f"| LocalCluster | {workers} | {starts[workers]:.2f} | {statistics.median(walls):.3f} / {walls[0]:.3f} | "
              f"{med:.0f} / {best:.0f} | {eff} | {1e3 * worker_over:.2f} | {1e3 * client:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

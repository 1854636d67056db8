"""Memory of long runs, end to end: ``cosim run`` streams its results to the netCDF file and draws its
summaries (and plots) from the file without loading all of it.

Each case is one ``cosim run`` in a fresh process; its peak resident memory is the child's own
(``os.wait4``'s resource usage), next to its wall time, rows and file size and the issue's target
(< 300 MB):

- ``oscillator_benchmark`` (period 1.3872 s) over 10^3 and 10^4 valve cycles, every variable every
  10 ms, with its summaries (``--no-plot``);
- ``phototaxis`` over 2 000 s at 10 ms, with its plots and without, and ``cosim plot`` of that file
  (its figure and its trajectory figure: every line decimated to the extremes of each pixel-wide
  time interval, read from the file a chunk at a time).

    python benchmarks/memory.py [--cycles 1000 10000] [--phototaxis 2000] [--out DIR] [--write-docs]

``--write-docs`` writes the table into docs/startup.md (its ``generated:memory`` block).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from docs_tables import write_generated   # beside this script (on sys.path when run as one)

PERIOD = 1.3872   # s, the switch valve's period in this scene (docs/performance.md §1)
TARGET_MB = 300


def _cosim() -> list[str]:
    script = Path(sys.executable).with_name("cosim")
    return [str(script)] if script.exists() else [sys.executable, "-m", "cosim"]


def cases(cycles: list[float], phototaxis: float) -> list[tuple[str, list[str]]]:
    """(label, arguments of ``cosim run`` without -o); ``plot`` first: ``cosim plot`` of the file
    the case before wrote."""
    out = []
    for n in cycles:
        duration = f"experiment.duration={n * PERIOD:.6g}"
        out.append((f"oscillator_benchmark, {n:.0f} cycles, summaries",
                    ["oscillator_benchmark", "--no-plot", "--set", duration, "--set", "experiment.output_interval=0.01"]))
    if phototaxis:
        span = ["--set", f"experiment.duration={phototaxis:g}", "--set", "experiment.output_interval=0.01"]
        out.append((f"phototaxis, {phototaxis:g} s, summaries and plots", ["phototaxis", *span]))
        out.append((f"phototaxis, {phototaxis:g} s, summaries", ["phototaxis", "--no-plot", *span]))
        out.append(("cosim plot of that file (and its trajectory figure)", ["plot"]))
    return out


def measure(args: list[str], nc: Path, before: Path | None = None) -> dict:
    """Run ``cosim run ARGS -o NC`` (``cosim plot BEFORE -o NC.png`` for ``["plot"]``) in a child; its
    wall time, peak RSS (MB) and what it wrote."""
    log = nc.with_suffix(".log")
    command = ["plot", str(before), "-o", str(nc.with_suffix(".png"))] if args == ["plot"] \
        else ["run", *args, "-o", str(nc)]
    t0 = time.perf_counter()
    with open(log, "w") as sink:
        proc = subprocess.Popen([*_cosim(), *command], stdout=sink, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)   # the child's own resource usage, its peak RSS
        proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"cosim {' '.join(command)} failed:\n{log.read_text()}")
    return {"wall": wall, "rss_mb": usage.ru_maxrss / 1024,
            "file_mb": nc.stat().st_size / 2 ** 20 if nc.exists() else 0.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=float, nargs="*", default=[1e3, 1e4])
    ap.add_argument("--phototaxis", type=float, default=2000.0, help="simulated s of phototaxis (0: none)")
    ap.add_argument("--out", default=None, help="folder for the files (default: a temporary one, removed)")
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/startup.md")
    args = ap.parse_args(argv)
    folder = Path(args.out or tempfile.mkdtemp(prefix="cosim-memory-"))
    folder.mkdir(parents=True, exist_ok=True)
    lines = [f"load average {os.getloadavg()[0]:.2f} at the start; target: peak RSS < {TARGET_MB} MB", "",
             "| case | wall s | peak RSS MB | file MB |", "|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    for k, (label, run_args) in enumerate(cases(args.cycles, args.phototaxis)):
        nc = folder / f"case{k}.nc"
        m = measure(run_args, nc, folder / f"case{k - 1}.nc")
        lines.append(f"| {label} | {m['wall']:.1f} | {m['rss_mb']:.0f} | {m['file_mb']:.0f} |")
        print(lines[-1], flush=True)
        for path in folder.glob(f"case{k - 1}.*"):   # kept until now: a plot case draws its file
            if args.out is None:
                path.unlink()
    if args.out is None:
        shutil.rmtree(folder, ignore_errors=True)
    if args.write_docs:
        write_generated("memory", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())

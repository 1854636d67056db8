"""Start-up: what a user waits for, end to end, warm (the native model already built and cached).

Times, each in a fresh process and as the median of --repeats: ``python -c "import cosim"``,
``cosim --help`` and ``cosim run oscillator_benchmark --no-plot`` (a 0.06 s solve: the rest is start-up
and the summaries), next to the issue's targets (0.3 s, 0.2 s, 1.0 s). The machine is shared: the load
average is printed before and after, and the spread (min to max) beside each median. Then the ten
slowest imports of the run (``python -X importtime``), to show where the remaining time goes.

    python benchmarks/startup.py [--repeats 7] [--write-docs]

``--write-docs`` writes the table into docs/startup.md (its ``generated:startup`` block).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from docs_tables import write_generated   # beside this script (on sys.path when run as one)

TARGETS = {"import cosim": 0.3, "cosim --help": 0.2, "cosim run oscillator_benchmark --no-plot": 1.0}


def _cosim() -> list[str]:
    """The installed command beside this Python (as a user runs it), else ``python -m cosim``."""
    script = Path(sys.executable).with_name("cosim")
    return [str(script)] if script.exists() else [sys.executable, "-m", "cosim"]


def commands(out: Path) -> dict[str, list[str]]:
    cosim = _cosim()
    return {"import cosim": [sys.executable, "-c", "import cosim"],
            "cosim --help": [*cosim, "--help"],
            "cosim run oscillator_benchmark --no-plot": [*cosim, "run", "oscillator_benchmark", "--no-plot",
                                                         "-o", str(out)]}


def wall(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def slowest_imports(cmd: list[str], env: dict, n: int = 10) -> list[tuple[float, str]]:
    """The ``n`` largest cumulative import times of a top-level import (s, module)."""
    python_cmd = [sys.executable, "-X", "importtime", "-m", "cosim", *cmd[1:]] if cmd[0] != sys.executable \
        else [sys.executable, "-X", "importtime", *cmd[1:]]
    err = subprocess.run(python_cmd, capture_output=True, text=True, env=env).stderr
    rows = []
    for line in err.splitlines():
        if line.startswith("import time:") and "|" in line:
            _, cumulative, name = line.split("|")
            if cumulative.strip().isdigit() and name.startswith(" ") and not name.startswith("  "):
                rows.append((int(cumulative) / 1e6, name.strip()))
    return sorted(rows, reverse=True)[:n]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/startup.md")
    args = ap.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="cosim-startup-"))
    env = dict(os.environ)
    cmds = commands(folder / "oscillator_benchmark.nc")
    for cmd in cmds.values():      # warm: the model built and cached, the files in the page cache
        wall(cmd, env)
    load0 = os.getloadavg()[0]
    times = {name: [] for name in cmds}
    for _ in range(args.repeats):  # interleaved, so a burst of load spreads over all three
        for name, cmd in cmds.items():
            times[name].append(wall(cmd, env))
    load1 = os.getloadavg()[0]
    lines = [f"load average {load0:.2f} before, {load1:.2f} after; median of {args.repeats} runs each, "
             f"{os.cpu_count()} cores", "",
             "| command | median s | min - max s | target s |", "|---|---|---|---|"]
    for name, ts in times.items():
        lines.append(f"| `{name}` | {statistics.median(ts):.3f} | {min(ts):.3f} - {max(ts):.3f} | "
                     f"{TARGETS[name]:.1f} |")
    lines += ["", "slowest top-level imports of `cosim run oscillator_benchmark --no-plot` (cumulative s):", ""]
    lines += [f"    {s:.3f}  {name}" for s, name in slowest_imports(cmds["cosim run oscillator_benchmark "
                                                                        "--no-plot"], env)]
    print("\n".join(lines))
    if args.write_docs:
        write_generated("startup", lines)
    shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

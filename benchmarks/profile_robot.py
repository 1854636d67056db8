"""Where the phototaxis robot's steps and microseconds go (native backend, table body).

    python benchmarks/profile_robot.py [--scene phototaxis] [--duration 210] [--no-perf]

Prints three tables:

1. the driver's counters (IDA steps, residual evaluations, Jacobian evaluations = linear-solver
   setups of the direct solver, Newton iterations = linear solves, root-function evaluations,
   events, re-initialisations, error-test and convergence failures), in total, per valve cycle
   and per step;
2. where the solve's CPU time goes, from ``perf record`` sampling the solve only (perf's control
   fifo switches it on after the assembly and the build, off after the run): the generated model
   (residual, Jacobian, root functions, outputs), the linear algebra (LU factorisation and
   solves), IDA's own work (error test, norms, interpolation, root finding), the elementary
   functions (pow, sincos, exp, which the model calls) and Python (chunks handed to the sink:
   the recording);
3. the recording: the run with every variable recorded against one with a single variable,
   both at the scene's output interval.

Without perf (or with ``--no-perf``) table 2 is left out. Times are CPU samples, not wall
time: on a loaded machine the shares hold, the absolute microseconds do not.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

import cosim
from cosim.io.scene import bundled, load
from cosim.solver.simulate import build

RATE = 2000   # perf samples per second of CPU

# symbol -> bucket of table 2 (first match of a prefix wins; the rest is "other")
BUCKETS = (
    ("model: residual", ("cosim_residual", "res_wrapper", "model_residual")),
    ("model: Jacobian", ("cosim_jacobian", "jac_wrapper", "model_jacobian")),
    ("model: root functions", ("cosim_events", "root_wrapper", "model_events")),
    ("model: outputs (recording)", ("cosim_outputs",)),
    ("linear algebra: LU and solves", ("dense_", "SUNDlsMat_dense", "SUNLinSol", "SUNMat", "cosim_dense")),
    ("IDA: root finding", ("IDARcheck", "IDARootfind", "idaRoot")),
    ("IDA: steps, error test, Newton", ("IDA", "ida", "N_V", "SUNNonlinSol", "Vaxpy", "VScale", "VLin")),
    ("elementary functions (libm)", ("__ieee754", "__sincos", "__sin", "__cos", "__exp", "__log", "pow", "exp",
                                     "log", "sin", "cos", "tan", "atan", "sqrt", "__atan", "__tan")),
    ("Python (chunks, sink, recording)", ("_Py", "Py", "py", "gc_", "visit_", "tuple", "list", "dict", "unicode",
                                          "set_", "_aligned", "PyArray", "npy", "array_")),
)


def scene(name: str, duration: float | None, record=None):
    overrides = {"experiment": {"duration": duration}} if duration else {}
    if record:
        overrides.setdefault("experiment", {})["record"] = list(record)
    return load(bundled(name), overrides)


def child(args) -> None:
    """The profiled process: assemble, build and warm up, then run once with perf enabled."""
    sc = scene(args.scene, args.duration)
    system = build(sc)
    cosim.run(sc, system=system)                       # the compiled model is built and cached
    ctl = os.open(args.ctl, os.O_WRONLY) if args.ctl else None
    ack = os.open(args.ack, os.O_RDONLY) if args.ack else None
    if ctl is not None:
        os.write(ctl, b"enable\n")
        os.read(ack, 5)
    res = cosim.run(sc, system=system)
    if ctl is not None:
        os.write(ctl, b"disable\n")
        os.read(ack, 5)
    print(json.dumps({k: v for k, v in res.attrs["stats"].items() if isinstance(v, (int, float))}))


def counters(st: dict) -> list[str]:
    cycles = max(1.0, st["n_events"] / 2.0)            # a valve cycle: one opening and one closing
    rows = [("IDA steps", st["steps"]), ("residual evaluations", st["res_evals"]),
            ("Jacobian evaluations (= LU setups)", st["jac_evals"]), ("Newton iterations (= linear solves)",
                                                                     st["nonlin_iters"]),
            ("root-function evaluations", st["root_evals"]), ("events", st["n_events"]),
            ("re-initialisations", st["reinits"]), ("error-test failures", st["err_test_fails"]),
            ("Newton convergence failures", st["nonlin_conv_fails"])]
    lines = [f"{cycles:.0f} valve cycles, solve {st['solve_time']:.3f} s, recording {st['record_time']:.3f} s",
             "", "| counter | total | per valve cycle | per step |", "|---|---|---|---|"]
    lines += [f"| {what} | {n} | {n / cycles:.1f} | {n / max(1, st['steps']):.3f} |" for what, n in rows]
    return lines


def bucket_of(symbol: str) -> str:
    for name, prefixes in BUCKETS:
        if symbol.startswith(prefixes):
            return name
    return "other (kernel, libc, loader)"


def perf_table(report: str, st: dict, rate: float) -> list[str]:
    """Table 2 from ``perf report -n`` lines (share %, samples, [.], symbol) sampled at ``rate`` Hz:
    CPU microseconds, so a loaded machine does not inflate them."""
    samples: dict[str, int] = {}
    for line in report.splitlines():
        parts = line.split()
        if len(parts) < 4 or not parts[0].endswith("%") or not parts[1].isdigit():
            continue
        samples[bucket_of(parts[-1])] = samples.get(bucket_of(parts[-1]), 0) + int(parts[1])
    total = max(1, sum(samples.values()))
    steps = max(1, st["steps"])
    lines = [f"perf: {total} CPU samples of the run at {rate:g} Hz, {1e6 * total / rate / steps:.2f} us of CPU per "
             f"step", "", "| where | share % | us of CPU per step |", "|---|---|---|"]
    for name, n in sorted(samples.items(), key=lambda kv: -kv[1]):
        lines.append(f"| {name} | {100 * n / total:.1f} | {1e6 * n / rate / steps:.2f} |")
    return lines


def profile(args) -> list[str] | None:
    perf = shutil.which("perf")
    if args.no_perf or not perf:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        ctl, ack, data = (os.path.join(tmp, n) for n in ("ctl", "ack", "perf.data"))
        os.mkfifo(ctl)
        os.mkfifo(ack)
        cmd = [perf, "record", "-q", "-F", str(RATE), "-e", "cpu-clock", "-D", "-1", "--control",
               f"fifo:{ctl},{ack}", "-o", data, sys.executable, __file__, "--child", "--scene", args.scene,
               "--ctl", ctl, "--ack", ack] + (["--duration", str(args.duration)] if args.duration else [])
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            print(f"perf failed ({out.stderr.strip()[-200:]}): table 2 left out")
            return None
        st = json.loads(out.stdout.strip().splitlines()[-1])
        rep = subprocess.run([perf, "report", "-n", "-i", data, "--sort", "sym", "--stdio"], capture_output=True,
                             text=True)
        return perf_table(rep.stdout, st, RATE)


def recording(args) -> list[str]:
    lines = ["| recorded | variables | solve s | recording s | recording / solve |", "|---|---|---|---|---|"]
    for label, record in (("everything", None), ("gait.x only", ("gait.x",))):
        sc = scene(args.scene, args.duration, record)
        system = build(sc)
        cosim.run(sc, system=system)
        res = cosim.run(sc, system=system, record=list(record) if record else None)
        st = res.attrs["stats"]
        lines.append(f"| {label} | {len(res.variables)} | {st['solve_time']:.3f} | {st['record_time']:.3f} | "
                     f"{st['record_time'] / st['solve_time']:.1%} |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="phototaxis")
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scene's)")
    ap.add_argument("--no-perf", action="store_true")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--ctl", help=argparse.SUPPRESS)
    ap.add_argument("--ack", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args)
        return
    sc = scene(args.scene, args.duration)
    system = build(sc)
    cosim.run(sc, system=system)
    st = cosim.run(sc, system=system).attrs["stats"]
    print(f"{args.scene}: {system.n} unknowns, {system.nnz} Jacobian entries, linear solver "
          f"{st['linear_solver']}, load average {os.getloadavg()[0]:.2f}\n")
    print("\n".join(counters(st)) + "\n")
    table = profile(args)
    if table:
        print("\n".join(table) + "\n")
    print("\n".join(recording(args)))


if __name__ == "__main__":
    main()

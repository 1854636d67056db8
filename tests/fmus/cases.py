"""The import cases of docs/fmu.md's table: each FMU built here (tests/fmus/), run through cosim's
importer, and its error against a closed form.

``python tests/fmus/cases.py`` prints the table (the docs carry its output); the tests
(tests/fmi/test_fmu_import_types.py) call :func:`run_case` for every case and backend and bound
each error. Every closed form is exact arithmetic of the model, so the errors are round-off,
apart from the Float32 output (24-bit precision).
"""

from __future__ import annotations

import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if __package__ in (None, ""):   # run as a script: tests/ on the path, as conftest.py puts it for the tests
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.compiler.assembly import Connection  # noqa: E402
from cosim.fmi.importer.component import FmuComponent, FmuParams  # noqa: E402
from cosim.io.scene import Experiment, Scene, SolverSettings  # noqa: E402
from cosim.solver.simulate import run  # noqa: E402
from fmus import build as fmu_build  # noqa: E402
from source_models import Constant, ConstantParams  # noqa: E402


@dataclass(frozen=True)
class Case:
    name: str          # what is checked
    types: str         # the FMI types involved
    model: str         # tests/fmus model
    interface: str     # ModelExchange | CoSimulation
    version: int       # FMI 2 or 3
    bound: float       # the largest error the tests accept
    stop_at: int = 0   # > 0: the FMU asks to terminate at t = stop_at s (the run must end there, completed)


def _fmu(name, path, **kw):
    return FmuComponent(name, FmuParams(path=str(path), **kw))


def _scene(components, connections=(), duration=3.5, interval=0.25, rtol=1e-8):
    return Scene("fmu-case", "", list(components), [Connection(a, b) for a, b in connections],
                 SolverSettings(rtol=rtol), Experiment(duration=duration, output_interval=interval))


def _staircase(t):
    k = np.floor(np.asarray(t) + 1e-12)
    return k


def _ended(r, stop_at: int) -> float:
    """0 if the run ended as it should: completed at stop_at with the FMU's reason (when stop_at > 0),
    else at its stop time; inf otherwise."""
    if not stop_at:
        return 0.0
    ok = r.attrs["status"] == "ok" and "terminate the simulation" in r.attrs["message"]
    return abs(float(r.time[-1]) - stop_at) if ok else math.inf


def counter_error(path, interface, backend, version, stop_at=0) -> float:
    """count = floor(t), odd = count mod 2, level = count / 2, total = count 2^40 (FMI 3): the largest
    difference over every row (0 when exact)."""
    kw = dict(interface="CoSimulation", communication_step=0.25) if interface == "CoSimulation" else {}
    if stop_at:
        kw["parameters"] = (("stop_at", stop_at),)
    r = run(_scene([_fmu("c", path, **kw)]), backend=backend)
    k = _staircase(r.time)
    err = [np.abs(np.asarray(r["c.count"]) - k), np.abs(np.asarray(r["c.odd"]) - k % 2),
           np.abs(np.asarray(r["c.level"]) - 0.5 * k)]
    if version == 3:
        err.append(np.abs(np.asarray(r["c.total"]) - k * 2.0 ** 40) / 2.0 ** 40)
    return float(max(max(e.max() for e in err), _ended(r, stop_at)))


def typed_error(path, counter, backend) -> float:
    """x' = u k with u = 2.5 (Float32 input) and k = the counter's count (a discrete Int32 input):
    x = u (k (k - 1) / 2 + k (t - k)); the largest relative error of x and of the Float32 y = x."""
    comps = [Constant("src", ConstantParams(value=2.5)), _fmu("c", counter), _fmu("ty", path)]
    r = run(_scene(comps, [("src.u", "ty.u"), ("c.count", "ty.k")], rtol=1e-6), backend=backend)
    t = r.time
    k = _staircase(t)
    x = 2.5 * (k * (k - 1) / 2 + k * (t - k))
    scale = np.maximum(np.abs(x), 1.0)
    return float(max(np.max(np.abs(np.asarray(r["ty.x"]) - x) / scale),
                     np.max(np.abs(np.asarray(r["ty.y"]) - x) / scale)))


def dahlquist_error(path, interface, backend, stop_at=0) -> float:
    """CS, explicit Euler at h = 0.1: x(t_n) = 0.9^n at every row, the last one 0.9^100, the largest
    relative error; ME: x = e^-t, the largest absolute error (x0 = 1)."""
    if interface == "CoSimulation":
        kw = dict(parameters=(("stop_at", stop_at),)) if stop_at else {}
        r = run(_scene([_fmu("d", path, interface="CoSimulation", communication_step=0.1, **kw)], duration=10.0,
                       interval=0.1), backend=backend)
        exact = 0.9 ** np.rint(np.asarray(r.time) / 0.1)
        return float(max(np.max(np.abs(np.asarray(r["d.x"]) - exact) / exact), _ended(r, stop_at)))
    r = run(_scene([_fmu("d", path)], duration=10.0, interval=0.1, rtol=1e-10), backend=backend)
    return float(np.max(np.abs(np.asarray(r["d.x"]) - np.exp(-np.asarray(r.time)))))   # absolute: x0 = 1


def silent_error(path, backend) -> float:
    """No state, nothing the DAE carries (a String output): the run goes on with the FMU's time as
    its one unknown; the error of that time and of the event times (1, 2, 3 s)."""
    r = run(_scene([_fmu("s", path)]), backend=backend)
    ev = np.asarray(r.event_time, float)
    if len(ev) != 3:
        return math.inf
    return float(max(np.max(np.abs(np.asarray(r["s.fmu_time"]) - r.time)), np.max(np.abs(ev - [1.0, 2.0, 3.0]))))


CASES = (
    Case("staircase counter, no states", "Int32, Boolean, UInt64, discrete Float64", "counter", "ModelExchange", 3, 0.0),
    Case("staircase counter, no states", "Integer, Boolean, discrete Real", "counter", "ModelExchange", 2, 0.0),
    Case("staircase counter, no states", "Int32, Boolean, UInt64, discrete Float64", "counter", "CoSimulation", 3, 0.0),
    Case("staircase counter, no states", "Integer, Boolean, discrete Real", "counter", "CoSimulation", 2, 0.0),
    Case("Float32 input, discrete Int32 input (event mode), Float32 output", "Float32, Int32", "typed",
         "ModelExchange", 3, 2.0 ** -23),
    Case("Dahlquist, explicit Euler, h = 0.1: x(10) = 0.9^100", "Float64", "dahlquist", "CoSimulation", 3, 1e-13),
    Case("Dahlquist, explicit Euler, h = 0.1: x(10) = 0.9^100", "Real", "dahlquist", "CoSimulation", 2, 1e-13),
    Case("Dahlquist, x = exp(-t), rtol 1e-10 (absolute error)", "Float64", "dahlquist", "ModelExchange", 3, 1e-8),
    Case("nothing the DAE carries (String output only)", "String", "silent", "ModelExchange", 3, 1e-12),
    Case("terminateSimulation at t = 2 s (event iteration): ends there, completed", "Int32, Boolean", "counter",
         "ModelExchange", 3, 0.0, stop_at=2),
    Case("terminateSimulation at t = 2 s (event iteration): ends there, completed", "Integer, Boolean", "counter",
         "ModelExchange", 2, 0.0, stop_at=2),
    Case("terminateSimulation in doStep to t = 2 s: ends there, completed, x = 0.9^20", "Float64", "dahlquist",
         "CoSimulation", 3, 1e-13, stop_at=2),
    Case("terminateSimulation (Discard, fmi2Terminated) in doStep to t = 2 s: ends there, x = 0.9^20", "Real",
         "dahlquist", "CoSimulation", 2, 1e-13, stop_at=2),
)


def run_case(case: Case, backend: str, folder) -> float:
    """The case's error on ``backend``, its FMUs built into ``folder``."""
    path = fmu_build.build(case.model, case.version, folder)
    if case.model == "counter":
        return counter_error(path, case.interface, backend, case.version, case.stop_at)
    if case.model == "typed":
        return typed_error(path, fmu_build.build("counter", 3, folder), backend)
    if case.model == "dahlquist":
        return dahlquist_error(path, case.interface, backend, case.stop_at)
    return silent_error(path, backend)


def table() -> str:
    rows = ["| case | types | interface | FMI | native error | reference error |", "|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory(prefix="cosim-fmu-cases-") as d:
        for c in CASES:
            errs = [run_case(c, b, d) for b in ("native", "reference")]
            rows.append(f"| {c.name} | {c.types} | {c.interface} | {c.version}.0 | "
                        + " | ".join(f"{e:.1e}" for e in errs) + " |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(table())

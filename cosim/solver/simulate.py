"""Run a scene: assemble, open a solver session, advance it in chunks and hand every chunk to
a sink (memory for short runs, the netCDF file for long ones), then report.

``run(scene)`` returns the results in memory; ``run(scene, output="OUT.nc")`` streams them to
the file as they are computed (memory stays flat whatever the duration) and returns a
:class:`RunResult` holding the attributes only. Both raise :class:`SolverError` naming the
component and the time on failure, with the partial results (in memory, or ``OUT.partial.nc``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fnmatch
import json
import re
import signal
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from cosim.core.version import __version__
from cosim.io import scene as scene_io
from cosim.compiler.assembly import System, assemble
from cosim.core.deadline import wall_limit
from cosim.core.errors import Interrupted, SceneError, SolverError
from cosim.io.files import OutputError
from cosim.solver.native import build as native_build
from cosim.solver.problem import Problem, make_problem
from cosim.solver.abi import BLOCK_FAILED
from cosim.solver.blocks import call_limits
from cosim.io.records import ComponentColumns, RunResult, VariableRecord, VariableSpec

BACKENDS = ("native", "reference")
_ARRAY_NAME = re.compile(r"^(.*)\[(\d+)\]$")


def build(scene) -> System:
    """Assemble a Scene (or a path to one) into a System."""
    if not isinstance(scene, scene_io.Scene):
        scene = scene_io.load(scene)
    return assemble(scene.components, scene.connections)


# -- what is recorded -----------------------------------------------------------------------------

@dataclasses.dataclass
class Column:
    """One recorded variable: where its values come from (y indices, an output, a mode slot)."""

    spec: VariableSpec
    source: str                 # "y" | "output" | "mode"
    index: np.ndarray           # indices into y, outputs or modes
    scale: np.ndarray | None    # nominals (for y)


def columns(system: System, record=("*",)) -> list[Column]:
    """The recorded variables: every state, algebraic, mode and output whose name matches one of
    ``record`` (names or globs); ``name[k]`` variables of one component form one array variable."""
    def wanted(name):
        return any(fnmatch.fnmatchcase(name, pat) for pat in record)

    groups: dict[str, list[int]] = {}
    order: list[tuple[str, str]] = []
    for i, v in enumerate(system.variables):
        m = _ARRAY_NAME.match(v.name)
        base = m.group(1) if m else v.name
        if not (wanted(v.name) or wanted(base)):
            continue
        if base not in groups:
            groups[base] = []
            order.append(("y", base))
        groups[base].append(i)
    out: list[Column] = []
    for _, base in order:
        idx = np.array(groups[base])
        v = system.variables[idx[0]]
        size = None if len(idx) == 1 and not _ARRAY_NAME.match(v.name) else len(idx)
        out.append(Column(VariableSpec(base, v.component, v.unit, v.description, v.kind, "f8", (), size),
                          "y", idx, system.nominal[idx]))
    for k, name in enumerate(system.mode_components):
        slot = system.mode_slot_names[k] if system.mode_slot_names else "mode"
        full = f"{name}.{slot}"
        if wanted(full):
            out.append(Column(VariableSpec(full, name, "1", f"discrete mode {slot} of {name}", "mode", "i4",
                                           system.mode_names[k]), "mode", np.array([k]), None))
    for j, v in enumerate(system.outputs):
        if wanted(v.name):
            out.append(Column(VariableSpec(v.name, v.component, v.unit, v.description, "output",
                                           "i4" if v.integer else "f8"), "output", np.array([j]), None))
    return out


def _values(cols: list[Column], chunk: dict, outs: np.ndarray) -> dict[str, np.ndarray]:
    data = {}
    for c in cols:
        if c.source == "y":
            block = chunk["y"][:, c.index] * c.scale
            data[c.spec.name] = block if c.spec.size is not None else block[:, 0]
        elif c.source == "mode":
            data[c.spec.name] = chunk["modes"][:, c.index[0]].astype(np.int32)
        else:
            col = outs[:, c.index[0]]
            data[c.spec.name] = np.rint(col).astype(np.int32) if c.spec.dtype == "i4" else col
    return data


# -- sinks ------------------------------------------------------------------------------------------

class MemorySink:
    """Collects the chunks in memory and packs a RunResult."""

    def __init__(self, specs, attrs):
        self.specs = specs
        self.attrs = attrs
        self.t: list[np.ndarray] = []
        self.data: dict[str, list[np.ndarray]] = {s.name: [] for s in specs}
        self.events: list[tuple] = []
        self.rows = 0

    def append(self, t, data):
        self.t.append(t)
        for k, v in data.items():
            self.data[k].append(v)
        self.rows += len(t)

    def append_events(self, times, comps, names):
        self.events += list(zip(times, comps, names))

    def result(self, attrs) -> RunResult:
        t = np.concatenate(self.t) if self.t else np.zeros(0)
        records = []
        for s in self.specs:
            parts = self.data[s.name]
            shape = (0,) if s.size is None else (0, s.size)
            data = np.concatenate(parts) if parts else np.zeros(shape, dtype=s.dtype)
            records.append(VariableRecord(s.name, s.component, s.unit, s.long_name, s.kind, data, s.flag_meanings))
        ev = self.events
        return RunResult(time=t, variables=tuple(records), event_time=np.array([e[0] for e in ev], dtype=float),
                         event_component=tuple(e[1] for e in ev), event_name=tuple(e[2] for e in ev),
                         attrs={**self.attrs, **attrs})


class FileSink:
    """Streams the chunks into the netCDF file (cosim.io.results.StreamWriter)."""

    def __init__(self, path, specs, attrs, compression=False, strlen=64):
        from cosim.io.results import StreamWriter   # deferred: netCDF4 and xarray are heavy
        self.writer = StreamWriter(path, specs, attrs, compression=compression, event_strlen=strlen)
        self.attrs = attrs
        self.rows = 0
        self.path = Path(path)

    def append(self, t, data):
        self.writer.append(t, data)
        self.rows += len(t)

    def append_events(self, times, comps, names):
        if len(times):
            self.writer.append_events(np.asarray(times, float), list(comps), list(names))

    def finish(self, attrs, ok: bool):
        self.writer.update_attrs(attrs)
        return self.writer.close(final=ok)

    def abort(self):
        try:
            self.writer.close(final=False)
        except Exception:  # already closed
            pass


# -- sessions ---------------------------------------------------------------------------------------

def open_session(system: System, problem: Problem, backend: str, info: dict):
    """A solver session on ``backend``; falls back to the reference backend (recorded in ``info``)
    when the native library cannot be built or loaded."""
    if backend not in BACKENDS:
        raise SceneError([("solver.backend", f"{backend!r}: expected one of {', '.join(BACKENDS)}")])
    if backend == "native":
        try:
            t0 = time.perf_counter()
            model = native_build.build(system.c_source)
            info["build_time"] = time.perf_counter() - t0
            info["compile_time"] = model.compile_seconds
            info["cache_hit"] = bool(model.cached)
            session = model.session(problem)
        except native_build.NativeUnavailable as exc:
            info["fallback"] = f"native backend unavailable ({exc}); used the reference backend"
        else:
            info["backend"] = "native"
            return session
    from cosim.solver.reference import ReferenceSession   # deferred: it imports sksundae
    info["backend"] = "reference"
    return ReferenceSession(system, problem)


def _chunk_rows(n: int) -> int:
    return int(max(64, min(8192, 2 ** 21 // max(8 * n, 1))))


@dataclasses.dataclass
class _Setup:
    """A run ready to advance: the assembled system, its problem, the open session and the sink."""

    scene: scene_io.Scene
    system: System
    problem: Problem
    session: object
    cols: list
    want: np.ndarray            # 1 for each output recorded
    attrs: dict
    info: dict                  # the backend chosen, its fallback, build times
    sink: object                # MemorySink | FileSink
    wall0: float
    t_assembled: float


def run_experiment(scene) -> scene_io.Experiment:
    """The experiment a run of ``scene`` uses: the scene's own, except for a scene that is only a
    wrapper around one FMU (a single component whose model description has a <DefaultExperiment>)
    and sets neither ``start`` nor ``duration``: it runs from the FMU's startTime to its stopTime
    (each only when given, finite and, for the stop, after the start), with an output every stepSize
    when the scene sets no ``output_interval`` (and the step fits the run, with at most 1e8 rows)."""
    exp = scene.experiment
    if len(scene.components) != 1 or {"start", "duration"} & set(exp.given):
        return exp
    info = getattr(scene.components[0], "info", None)
    start, stop, step = getattr(info, "default_experiment", (None, None, None))
    if start is None and stop is None:
        return exp
    t0 = exp.start if start is None else start
    duration = stop - t0 if stop is not None and stop > t0 else exp.duration
    interval = exp.output_interval
    if "output_interval" not in exp.given and step is not None and 0.0 < step <= duration \
            and duration / step <= 1e8:
        interval = step
    interval = min(interval, duration)
    if interval <= 1e-9 * abs(t0):   # the scene's own grid check, for the FMU's times
        raise SceneError([("experiment.start", f"the FMU's DefaultExperiment startTime {t0:g} s with an output "
                           f"interval of {interval:g} s: the time grid would lose its digits (set "
                           f"[experiment] start, duration and output_interval)")])
    return dataclasses.replace(exp, start=t0, duration=duration, output_interval=interval)


def _setup(scene, backend, system, output, record) -> _Setup:
    """Assemble (unless given), make the problem, open the session and the sink."""
    if not isinstance(scene, scene_io.Scene):
        scene = scene_io.load(scene)
    settings = scene.solver
    chosen = backend or settings.backend
    wall0 = time.perf_counter()
    exp = run_experiment(scene)
    if system is None:   # an FMU is set up with the run's stop time (its start time reaches it at its start)
        for c in scene.components:
            # not a Co-Simulation FMU: its importer takes a step from the stop time itself (the
            # communication point at the end acts), which an FMU told the stop time must refuse
            if hasattr(c, "stop_time") and not getattr(c, "cs", False):
                c.stop_time = exp.end
    # what nothing records or reads is not assembled (cosim.compiler.needs)
    system = system or assemble(scene.components, scene.connections, record=tuple(record or exp.record))
    t_assembled = time.perf_counter()
    problem = make_problem(system, settings, exp.duration, exp.output_interval, exp.start)
    info = {"requested": chosen, "fallback": ""}
    session = open_session(system, problem, chosen, info)
    cols = columns(system, tuple(record or exp.record))
    want = np.zeros(len(system.outputs), dtype=np.int32)
    for c in cols:
        if c.source == "output":
            want[c.index[0]] = 1
    attrs = _attrs(scene, system, settings, problem, info)
    specs = [c.spec for c in cols]
    if output is not None:
        strlen = max([64] + [len(x.encode()) for ev in system.events for x in (ev.component, ev.name)])
        sink = FileSink(output, specs, attrs, exp.compression, strlen)
    else:
        sink = MemorySink(specs, attrs)
    return _Setup(scene, system, problem, session, cols, want, attrs, info, sink, wall0, t_assembled)


def run(scene, *, backend: str | None = None, system: System | None = None, output=None,
        record=None, max_wall: float | None = None, progress=None) -> RunResult:
    """Solve ``scene`` (a Scene or a path). With ``output`` the results stream into that netCDF
    file and the returned RunResult carries the attributes only (``attrs['output']``)."""
    with wall_limit(max_wall) as limit:   # with the caller's (the CLI's, from loading): the earlier end
        setup = _setup(scene, backend, system, output, record)
    try:
        status, message, t_integrate, t_record, t_now = _advance(setup, limit, progress)
    except BaseException:
        if isinstance(setup.sink, FileSink):
            setup.sink.abort()
        setup.session.close()
        raise
    stats = _final_stats(setup, status, message, t_integrate, t_record)
    finished = status == 1
    final = {"stats": {k: v for k, v in stats.items() if k != "message"},
             "status": "ok" if finished else "failed", "message": stats["message"]}
    result, path = _result(setup, final, finished, stats["message"])
    _report(setup, status, stats, result, path, t_now)
    if output is None:
        _diagnose(setup.system, result)
    return result


def _final_stats(setup: _Setup, status, message, t_integrate, t_record) -> dict:
    """The session's counters with the run's status, timings and backend; closes the session."""
    info, system = setup.info, setup.system
    stats = dict(setup.session.stats())
    setup.session.close()
    stats["message"] = message or stats.get("message", "")
    stats.update(status=0 if status == 1 else status, n_done=setup.sink.rows,
                 wall_time=time.perf_counter() - setup.wall0, assembly_time=setup.t_assembled - setup.wall0,
                 solve_time=t_integrate, record_time=t_record, build_time=info.get("build_time", 0.0),
                 compile_time=info.get("compile_time", 0.0), cache_hit=info.get("cache_hit", False),
                 backend=info.get("backend", ""), fallback=info["fallback"],
                 linear_solver=setup.problem.linear_solver, unknowns=system.n)
    return stats


def _result(setup: _Setup, final: dict, finished: bool, message: str):
    """The RunResult (in memory, or the attributes of the completed file) and the file's path."""
    sink = setup.sink
    if not isinstance(sink, FileSink):
        return sink.result(final), None
    try:
        with _deferred_signals():   # a second Ctrl-C must not cut the file's closing short
            path = sink.finish(final, finished)
    except (OSError, RuntimeError) as exc:
        sink.abort()
        raise OutputError(f"{message or 'the results were computed'}, but the file could not be "
                          f"completed ({exc}); nothing was kept") from None
    result = RunResult(time=np.zeros(0), variables=(), event_time=np.zeros(0), event_component=(),
                       event_name=(), attrs={**setup.attrs, **final, "output": str(path) if path else ""})
    return result, path


def _report(setup: _Setup, status, stats, result, path, t_now) -> None:
    """Raise for a stopped or failed run; warn about chatter and recovery restarts."""
    settings, system = setup.scene.solver, setup.system
    if status == STOP_WRITE:
        raise OutputError(f"{stats['message']}; the rows written before are in {path}" if path else stats["message"])
    if status in (STOP_WALL, STOP_INTERRUPT):
        raise Interrupted(stats["message"], time=t_now, partial=result, by_signal=status == STOP_INTERRUPT)
    warn_event = stats.get("warn_event")
    if warn_event is not None and int(warn_event) >= 0:
        ev = system.events[int(warn_event)]
        warnings.warn(f"chatter: component '{ev.component}' had more than "
                      f"{settings.chatter_warn} times within {settings.chatter_window:g} s "
                      f"(event {ev.name}, t = {stats['warn_time']:.9g} s)", RuntimeWarning, stacklevel=3)
    if status != 1:
        raise _failure(system, stats, result, settings)
    if int(stats.get("recoveries", 0) or 0):
        warnings.warn(recovery_note(stats), RuntimeWarning, stacklevel=3)


def recovery_note(stats) -> str:
    """The line that reports a run's recovery restarts (solver.max_recoveries)."""
    return (f"solver: {int(stats['recoveries'])} recovery restart(s) after failed steps (the first at "
            f"t = {float(stats['recovery_time']):.9g} s): each went on from a consistent re-initialisation "
            f"at IDA's last good step (or, where none was found there, at the last output or event before "
            f"it), as after an event; a tighter rtol may avoid them "
            f"([solver] max_recoveries = 0 stops at the first failure instead)")


STOP_WALL, STOP_INTERRUPT, STOP_WRITE = -200, -201, -202
_stop = threading.Event()      # set by request_stop(): the running loop ends after its chunk
_running = threading.Event()


def request_stop() -> bool:
    """Ask the run in progress to stop after its current chunk, as Ctrl-C would (what the CLI's
    signal handlers call: no exception lands in the middle of a write). False if none runs."""
    if not _running.is_set():
        return False
    _stop.set()
    return True


def _advance(setup: _Setup, limit, progress):
    """Start the session and advance it chunk by chunk into the sink until it finishes, fails, is
    interrupted (Ctrl-C; SIGTERM where the CLI maps it) or passes its deadline ``limit``.
    Returns (status, message, seconds integrating, seconds recording, last time reached)."""
    session, system, problem = setup.session, setup.system, setup.problem
    status, message, t_integrate, t_now = 0, "", 0.0, problem.t0
    t0 = time.perf_counter()
    _running.set()      # a stop requested during another run's last chunk stops this one: it was not lost
    # an isolated FMU's call that hangs is stopped by the deadline or a signal (cosim.solver.blocks)
    deadline = None if limit is None else time.monotonic() + limit.remaining()
    try:
        with call_limits(deadline):
            status = session.start(system.z0, np.zeros(system.n), system.mode0)
            rows = _chunk_rows(system.n)
            while status == 0:
                ta = time.perf_counter()
                chunk = session.advance(rows)
                t_integrate += time.perf_counter() - ta
                status = chunk["status"]
                values = None
                if len(chunk["t"]):
                    t_now = float(chunk["t"][-1])
                    values = _chunk_values(setup, chunk)
                try:
                    _record(setup, chunk, values)
                except (OSError, RuntimeError) as exc:   # a full disk, a vanished folder, an HDF5 error
                    status, message = STOP_WRITE, f"cannot write the results ({exc}; is the disk full?)"
                    break
                if progress is not None:
                    progress(t_now, problem.t_end)
                status, message = _check_limits(status, message, limit)
    except KeyboardInterrupt:
        status, message = STOP_INTERRUPT, "interrupted"
    finally:
        _running.clear()
    return status, message, t_integrate, time.perf_counter() - t0 - t_integrate, t_now


def _chunk_values(setup: _Setup, chunk: dict) -> dict[str, np.ndarray]:
    """The recorded variables of a chunk's rows (the outputs evaluated on them)."""
    want = setup.want
    outs = setup.session.outputs(chunk["t"], chunk["y"], chunk["yp"], chunk["modes"], want) \
        if want.any() else np.zeros((len(chunk["t"]), len(want)))
    return _values(setup.cols, chunk, outs)


def _record(setup: _Setup, chunk: dict, values) -> None:
    """Hand a chunk's rows (their recorded ``values``) and events to the sink."""
    system = setup.system
    if len(chunk["t"]):
        setup.sink.append(chunk["t"], values)
    if len(chunk["event_time"]):
        idx = chunk["event_index"]
        setup.sink.append_events(chunk["event_time"], [system.events[i].component for i in idx],
                                 [system.events[i].name for i in idx])


def _check_limits(status, message, limit):
    """(status, message) after a chunk: the wall-clock limit or a stop request end a running run."""
    # a run that failed once the limit or a signal came counts as stopped: an isolated FMU's hung
    # call is killed then (cosim.solver.blocks.call_limits) and the block fails
    stoppable = status == 0 or status == BLOCK_FAILED or status < 0
    if limit is not None and limit.expired() and stoppable:
        status, message = STOP_WALL, "" if status else f"wall-clock limit of {limit.seconds:g} s reached"
    elif _stop.is_set() and stoppable:
        _stop.clear()   # acted on
        status, message = STOP_INTERRUPT, "" if status else "interrupted"
    return status, message


@contextlib.contextmanager
def _deferred_signals():
    """Hold SIGINT/SIGTERM while a file is being closed and renamed; re-deliver them afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    old = {sig: signal.signal(sig, lambda s, f: caught.append(s)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if caught:
            raise KeyboardInterrupt


def _attrs(scene, system, settings, problem, info) -> dict:
    parameters = {c.name: {f.name: _plain(getattr(c.params, f.name)) for f in dataclasses.fields(c.params)}
                  for c in system.components}
    return {
        "title": scene.name,
        "scene_name": scene.name,
        "scene_description": scene.description,
        "cosim_version": __version__,
        "backend": info.get("backend", ""),
        "backend_requested": info["requested"],
        "backend_fallback": info["fallback"],
        "solver": {"rtol": settings.rtol, "atol_fraction": settings.atol_fraction,
                   "max_step": settings.max_step, "max_order": settings.max_order,
                   "calc_init_dt": settings.calc_init_dt, "linear_solver": problem.linear_solver,
                   "jacobian": "analytic (symbolic)"},
        "n_variables": system.n,
        "jacobian_nonzeros": problem.nnz,
        "structure_hash": system.structure_hash,
        "scene": scene.text,
        "scene_merged": json.dumps(scene.data, sort_keys=True, default=str),
        "parameters": json.dumps(parameters, sort_keys=True),
        "scene_path": scene.path,
    }


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return str(value)


def _diagnose(system, result) -> None:
    """Warn about what each component finds in the finished run (RuntimeWarning)."""
    diagnose(system.components, result)


def diagnose(components, result) -> None:
    """Warn (RuntimeWarning) about what each of ``components`` finds in the finished run ``result``
    (a RunResult, or a :class:`cosim.io.results.StoredResult` of a streamed file, which ``cosim run``
    passes: each component reads only the variables it looks at)."""
    if len(result.time) < 3:
        return
    for comp in components:
        values = ComponentColumns(result, comp.name)
        try:
            findings = comp.diagnose(result.time, values)
        except KeyError:   # a variable it needs was not recorded
            continue
        for finding in findings:
            warnings.warn(f"component '{comp.name}': {finding}", RuntimeWarning, stacklevel=3)


def _failure(system, stats, partial, settings) -> SolverError:
    status = int(stats["status"])
    t_fail = stats.get("t_fail")
    t_fail = None if t_fail is None or not np.isfinite(t_fail) else float(t_fail)
    if status in (2, 3) and int(stats.get("fail_event", -1)) >= 0:
        ev = system.events[int(stats["fail_event"])]
        what = (f"chatter: more than {settings.chatter_max} events of one component within {settings.chatter_window:g} s "
                f"(a Zeno-like cascade of events)" if status == 2 else
                f"the event log is full ({settings.max_events} events); raise solver.max_events or shorten the run")
        return SolverError(f"{what} (event {ev.name})", component=ev.component, time=t_fail, partial=partial)
    block = int(stats.get("fail_block", -1))
    if block >= 0 and block < len(system.blocks):
        return SolverError(stats.get("message") or "external block failed", component=system.blocks[block].component,
                           time=t_fail, partial=partial)
    var = int(stats.get("fail_var", -1))
    comp = system.variables[var].component if 0 <= var < system.n else None
    # native: the variable with the largest weighted local error estimate; reference (whose
    # wrapper hides it): the variable changing fastest relative to its tolerance
    detail = f" (most suspect variable: {system.variables[var].name})" if comp else ""
    msg = stats.get("message") or f"IDA returned {status}"
    hint = ""
    if t_fail is not None and int(stats.get("steps", 0)) < 20 and settings.first_step == 0.0:
        # IDA's own first step ignores how stiff the start is (stuck feet, an actuator starting from rest)
        hint = "; it failed in the first steps: try a small first step, e.g. [solver] first_step = \"1 ns\""
    recoveries = int(stats.get("recoveries", 0) or 0)
    if recoveries:
        hint += f" (after {recoveries} recovery restart(s), the first at t = {float(stats['recovery_time']):.9g} s)"
    return SolverError(f"{msg}{detail}{hint}", component=comp, time=t_fail, partial=partial)


def save(result: RunResult, path: str | Path, png: str | Path | None = None) -> tuple[Path, Path | None]:
    """Write the netCDF file (atomically) and optionally the PNG plot."""
    from cosim.io import plot, results   # deferred: matplotlib, netCDF4 and xarray are heavy
    ds = results.to_dataset(result)
    nc = results.write_netcdf(ds, path)
    out_png = plot.plot_dataset(ds, png) if png else None
    return nc, out_png

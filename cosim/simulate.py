"""Run a scene: assemble, integrate with the chosen backend, and package the results.

``run(scene)`` is the one entry point used by the CLI, the experiments, the benchmarks
and the tests.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

import cosim
from cosim import scene as scene_io
from cosim.assembly import System, assemble
from cosim.errors import SolverError
from cosim.records import RunResult, VariableRecord


def output_times(duration: float, interval: float) -> np.ndarray:
    n = int(np.floor(duration / interval * (1 + 1e-12)))
    t = np.arange(n + 1) * interval
    if duration - t[-1] > 1e-9 * interval:
        t = np.append(t, duration)
    t[-1] = duration
    return t


def build(scene) -> System:
    """Assemble a Scene (or a path to one) into a System."""
    if not isinstance(scene, scene_io.Scene):
        scene = scene_io.load(scene)
    return assemble(scene.components, scene.connections)


def run(scene, *, backend: str | None = None, system: System | None = None) -> RunResult:
    """Solve ``scene`` (a Scene or a path); raises SolverError (with partial results) on failure."""
    if not isinstance(scene, scene_io.Scene):
        scene = scene_io.load(scene)
    settings = scene.solver
    chosen = backend or settings.backend
    wall0 = time.perf_counter()
    system = system or assemble(scene.components, scene.connections)
    t_assembled = time.perf_counter()
    t_out = output_times(scene.experiment.duration, scene.experiment.output_interval)
    info = {"requested": chosen, "fallback": ""}
    raw, evaluate_outputs = _integrate(system, settings, t_out, chosen, info)
    wall = time.perf_counter() - wall0
    stats = dict(raw["stats"])
    k = int(stats["n_done"])
    z, zp, modes = raw["y"], raw["yp"], raw["modes"]
    outs = evaluate_outputs(t_out[:k], z, zp, modes)
    stats.update(wall_time=wall, assembly_time=t_assembled - wall0, solve_time=info.get("solve_time", 0.0),
                 build_time=info.get("build_time", 0.0), cache_hit=info.get("cache_hit", False),
                 backend=info.get("backend", ""), fallback=info["fallback"])
    result = _package(scene, system, settings, t_out[:k], z, zp, modes, outs, raw, stats, info)
    status = int(stats["status"])
    if status == 0:
        _diagnose(system, result)
    warn_event = stats.get("warn_event")
    if warn_event is not None and int(warn_event) >= 0:
        ev = system.events[int(stats["warn_event"])]
        warnings.warn(f"chatter: component '{ev.component}' changed mode more than "
                      f"{settings.chatter_warn} times within {settings.chatter_window:g} s "
                      f"(event {ev.name}, t = {stats['warn_time']:.9g} s)", RuntimeWarning, stacklevel=2)
    if status != 0:
        raise _failure(system, stats, result, settings)
    return result


def _integrate(system, settings, t_out, chosen, info):
    if chosen == "native":
        from cosim import native_backend
        try:
            t0 = time.perf_counter()
            model = native_backend.build(system.c_source)
            info["build_time"] = time.perf_counter() - t0
            info["cache_hit"] = bool(model.cached)
        except native_backend.NativeUnavailable as exc:
            info["fallback"] = f"native backend unavailable ({exc}); used the reference backend"
            chosen = "reference"
        else:
            info["backend"] = "native"
            t0 = time.perf_counter()
            raw = model.solve(**_native_problem(system, settings, t_out))
            info["solve_time"] = time.perf_counter() - t0

            def outputs(t, z, zp, modes):
                if not len(system.outputs):
                    return np.empty((len(t), 0))
                return model.outputs_batch(t, z, zp, system.params, modes, len(system.outputs))
            return raw, outputs
    from cosim import codegen, solve
    info["backend"] = "reference"
    fns = codegen.load_python(system.python_source())
    t0 = time.perf_counter()
    raw = solve.solve(system, settings, t_out, fns)
    info["solve_time"] = time.perf_counter() - t0

    def outputs(t, z, zp, modes):
        f = fns["outputs"]
        rows = [f(ti, zi, zpi, [int(m) for m in mi]) for ti, zi, zpi, mi in zip(t, z, zp, modes)]
        return np.array(rows, dtype=float).reshape(len(t), len(system.outputs))
    return raw, outputs


def _diagnose(system, result) -> None:
    """Warn about what each component finds in the finished run (RuntimeWarning)."""
    if len(result.time) < 3:
        return
    for comp in system.components:
        prefix = f"{comp.name}."
        values = {v.name[len(prefix):]: v.data for v in result.variables if v.name.startswith(prefix)}
        for finding in comp.diagnose(result.time, values):
            warnings.warn(f"component '{comp.name}': {finding}", RuntimeWarning, stacklevel=3)


def _native_problem(system, settings, t_out) -> dict:
    return dict(
        n=system.n, atol=np.full(system.n, settings.atol_fraction), id=system.id, t_out=t_out,
        params=system.params, mode0=system.mode0, y0=system.z0, yp0=np.zeros(system.n),
        rtol=settings.rtol, first_step=settings.first_step, min_step=settings.min_step,
        max_step=settings.max_step, calc_init_dt=settings.calc_init_dt, max_order=settings.max_order,
        max_nonlin_iters=settings.max_nonlin_iters, max_conv_fails=settings.max_conv_fails,
        max_num_steps=settings.max_num_steps,
        ev_direction=[e.direction for e in system.events],
        ev_mode_index=[e.mode_slot for e in system.events],
        transitions=[list(e.transitions) for e in system.events],
        chatter_window=settings.chatter_window, chatter_warn=settings.chatter_warn,
        chatter_max=settings.chatter_max, max_events=settings.max_events,
        n_outputs=len(system.outputs))


def _package(scene, system, settings, t, z, zp, modes, outs, raw, stats, info) -> RunResult:
    records = []
    y = z * system.nominal
    for i, v in enumerate(system.variables):
        records.append(VariableRecord(v.name, v.component, v.unit, v.description, v.kind, y[:, i]))
    for k, name in enumerate(system.mode_components):
        records.append(VariableRecord(f"{name}.mode", name, "1", f"discrete mode of {name}", "mode",
                                      modes[:, k].astype(np.int32), system.mode_names[k]))
    for j, v in enumerate(system.outputs):
        data = outs[:, j]
        kind = "output"
        if v.integer:
            data = np.rint(data).astype(np.int32)
        records.append(VariableRecord(v.name, v.component, v.unit, v.description, kind, data))
    idx = raw["event_index"].astype(int)
    attrs = {
        "title": scene.name,
        "scene_name": scene.name,
        "scene_description": scene.description,
        "cosim_version": cosim.__version__,
        "backend": info.get("backend", ""),
        "backend_requested": info["requested"],
        "backend_fallback": info["fallback"],
        "solver": {"rtol": settings.rtol, "atol_fraction": settings.atol_fraction,
                   "max_step": settings.max_step, "max_order": settings.max_order,
                   "calc_init_dt": settings.calc_init_dt, "linear_solver": "dense",
                   "jacobian": "analytic (symbolic)"},
        "stats": {k: v for k, v in stats.items() if k not in ("message",)},
        "status": "ok" if int(stats["status"]) == 0 else "failed",
        "message": stats.get("message", ""),
        "n_variables": system.n,
        "structure_hash": system.structure_hash,
        "scene": scene.text,
        "scene_path": scene.path,
    }
    return RunResult(time=np.asarray(t, float), variables=tuple(records),
                     event_time=raw["event_time"].astype(float),
                     event_component=tuple(system.events[i].component for i in idx),
                     event_name=tuple(system.events[i].name for i in idx), attrs=attrs)


def _failure(system, stats, partial, settings) -> SolverError:
    status = int(stats["status"])
    t_fail = stats.get("t_fail")
    if status in (1, 2) and int(stats.get("fail_event", -1)) >= 0:
        ev = system.events[int(stats["fail_event"])]
        what = (f"chatter: more than {settings.chatter_max} mode changes within {settings.chatter_window:g} s "
                f"(a Zeno-like cascade of events)" if status == 1 else
                f"the event log is full ({settings.max_events} events); raise solver.max_events or shorten the run")
        return SolverError(f"{what} (event {ev.name})", component=ev.component, time=t_fail, partial=partial)
    var = int(stats.get("fail_var", -1))
    comp = system.variables[var].component if 0 <= var < system.n else None
    # native: the variable with the largest weighted local error estimate; reference (whose
    # wrapper hides it): the variable changing fastest relative to its tolerance
    detail = f" (most suspect variable: {system.variables[var].name})" if comp else ""
    msg = stats.get("message") or f"IDA returned {status}"
    return SolverError(f"{msg}{detail}", component=comp, time=t_fail, partial=partial)


def save(result: RunResult, path: str | Path, png: str | Path | None = None) -> tuple[Path, Path | None]:
    """Write the netCDF file (atomically) and optionally the PNG plot."""
    from cosim import results, plot
    ds = results.to_dataset(result)
    nc = results.write_netcdf(ds, path)
    out_png = plot.plot_dataset(ds, png) if png else None
    return nc, out_png

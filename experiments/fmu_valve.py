"""The Fig. 7 oscillator with its valve replaced by an FMU of the same valve, and the whole oscillator
as one FMU: exported by cosim (``cosim.fmi.exporter``), then imported back (``type = "fmu"``), as
Model Exchange inside the DAE (native and reference backends, FMI 3.0 and 2.0) and as Co-Simulation
at several communication steps. Prints the period, the event times and the pressure trace against
the native components; writes ``fmu_valve.nc`` (per run: period, its error, the event-time and
pressure errors, and the pressure trace on the native run's grid) and ``fmu_valve.png`` into --out.

    python experiments/fmu_valve.py [--out DIR] [--duration 30] [--rtol 1e-6]
"""

from __future__ import annotations

import argparse
import re
import tempfile
import time
from pathlib import Path

import numpy as np

import cosim
from cosim.io import scene as scenes
from cosim.io.files import atomic_write
from cosim.solver.simulate import run

P_ATM = 101325.0
FMU_VALVE = ('[components.valve]\ntype = "fmu"\nparams = {{ path = "{path}", interface = "{interface}", '
             'outputs = ["valve.mass_flow"], nominals = {{ "valve.mass_flow" = 1e-5 }}{extra} }}\n')


def export_valve(folder: Path, fmi_version: int) -> Path:
    from cosim.fmi.exporter import export_fmu
    return export_fmu(scenes.bundled("oscillator"), folder / f"valve{fmi_version}.fmu", components=["valve"],
                      fmi_version=fmi_version)


def with_fmu_valve(path: Path, interface="ModelExchange", step=None, duration=30.0, rtol=1e-6) -> scenes.Scene:
    """The oscillator scene with its valve replaced by the FMU at ``path``, the connections renamed to the
    FMU's variables (the atmosphere's pressure, an output of parameters only, is held by the block)."""
    text = scenes.bundled("oscillator").read_text()
    extra = f', communication_step = "{step} s"' if step else ""
    text = re.sub(r'\[components\.valve\]\ntype = "bistable_valve"\nparams = \{[^\n]*\}\n',
                  FMU_VALVE.format(path=path, interface=interface, extra=extra), text)
    text = text.replace('to = "valve.p_in"', 'to = "valve.valve.p_in"')
    text = text.replace('to = "valve.p_out"', 'to = "valve.valve.p_out"')
    text = text.replace('from = "valve.mass_flow"', 'from = "valve.valve.mass_flow"')
    return scenes.loads(text, overrides={"solver": {"rtol": rtol}, "experiment": {"duration": f"{duration} s"}})


def export_oscillator(folder: Path, fmi_version: int) -> Path:
    from cosim.fmi.exporter import export_fmu
    return export_fmu(scenes.bundled("oscillator"), folder / f"oscillator{fmi_version}.fmu", fmi_version=fmi_version)


def oscillator_fmu_scene(path: Path, interface="ModelExchange", step=None, duration=30.0, rtol=1e-6):
    """The whole oscillator as one FMU (no inputs), its actuator's gauge pressure brought out."""
    nominals = '"actuator.gauge_pressure" = 1e4'
    if interface == "ModelExchange":   # the masses it integrates (their start values are 0)
        nominals += ', "pump.mass_supplied" = 1e-5, "atmosphere.mass_received" = 1e-5'
    extra = f', communication_step = "{step} s"' if step else ""
    text = (f'[meta]\nname = "oscillator_fmu"\n[solver]\nrtol = {rtol!r}\n[experiment]\nduration = "{duration} s"\n'
            f'output_interval = "5 ms"\n[components.osc]\ntype = "fmu"\nparams = {{ path = "{path}", '
            f'interface = "{interface}", outputs = ["actuator.gauge_pressure"], nominals = {{ {nominals} }}{extra} }}\n')
    return scenes.loads(text)


def native_scene(duration=30.0, rtol=1e-6) -> scenes.Scene:
    return scenes.load(scenes.bundled("oscillator"), overrides={"solver": {"rtol": rtol},
                                                            "experiment": {"duration": f"{duration} s"}})


def pressure(result) -> np.ndarray:
    """The actuator's absolute pressure, from the scene's actuator or from an oscillator FMU."""
    names = [v.name for v in result.variables]
    if "actuator.pressure" in names:
        return np.asarray(result["actuator.pressure"])
    return np.asarray(result["osc.actuator.gauge_pressure"]) + P_ATM


def rising_crossings(result, level=17e3) -> np.ndarray:
    """Times at which the actuator's gauge pressure rises through ``level`` (interpolated)."""
    t = np.asarray(result.time)
    g = pressure(result) - P_ATM
    i = np.where((g[:-1] < level) & (g[1:] >= level))[0]
    return t[i] + (level - g[i]) / (g[i + 1] - g[i]) * (t[i + 1] - t[i])


def compare(fmu_result, ref, rtol) -> dict:
    """Event times, period and pressure trace of an FMU run against the built-in valve's run. The
    pressure tolerance allows the timing the event tolerance allows: |dp| <= 10 rtol (|p| + |p'| t)."""
    out = {}
    ev = np.array([t for t, n in zip(fmu_result.event_time, fmu_result.event_name) if n != "communication_point"])
    if len(ev) == len(ref.event_time) and len(ev):
        out["event_error"] = float(np.max(np.abs(ev - ref.event_time) / np.maximum(ref.event_time, 1e-300)))
    c, cr = rising_crossings(fmu_result), rising_crossings(ref)
    if len(c) >= 2 and len(cr) >= 2:
        out["period"] = float(np.diff(c).mean())
        out["period_error"] = abs(out["period"] - np.diff(cr).mean()) / np.diff(cr).mean()
    t = np.asarray(ref.time)
    p, q = pressure(ref), pressure(fmu_result)
    dp = np.gradient(p, t)
    out["pressure_error"] = float(np.max(np.abs(q - p) / (np.abs(p) + np.abs(dp) * t)))
    return out


def dataset(labels, backends, metrics, traces, ref):
    """The runs' metrics and pressure traces (on the built-in valve's grid) as one dataset."""
    import xarray as xr   # deferred: writing the dataset only
    t = np.asarray(ref.time)
    names = ("period", "period_error", "event_error", "pressure_error")
    units = {"period": "s", "period_error": "1", "event_error": "1", "pressure_error": "1"}
    long = {"period": "mean period of the actuator's gauge pressure rising through 17 kPa",
            "period_error": "relative period error against the built-in valve",
            "event_error": "max |event time error| / event time (Model Exchange: the valve's own events)",
            "pressure_error": "max |dp| / (|p| + |p'| t) against the built-in valve"}
    data = {k: (("run",), np.array([m.get(k, np.nan) for m in metrics]), {"units": units[k], "long_name": long[k]})
            for k in names}
    data["pressure"] = (("run", "time"), np.array([np.interp(t, tt, pp) for tt, pp in traces]),
                        {"units": "Pa", "long_name": "actuator absolute pressure"})
    data["pressure_builtin"] = (("time",), pressure(ref), {"units": "Pa", "long_name": "built-in valve"})
    return xr.Dataset(data, coords={"run": ("run", list(labels)), "backend": ("run", list(backends)),
                                    "time": ("time", t, {"units": "s"})},
                      attrs={"title": "the oscillator's valve as an FMU, and the whole oscillator as one",
                             "source": "experiments/fmu_valve.py", "cosim_version": cosim.__version__})


def save_figure(ds, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg   # deferred: plotting only
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11, 3.8), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax, bx = fig.subplots(1, 2)
    t = ds.time.values
    ax.plot(t, (ds.pressure_builtin.values - P_ATM) / 1e3, "k", lw=2, label="built-in valve")
    for k, label in enumerate(ds.run.values):
        if ds.backend.values[k] == "native":
            ax.plot(t, (ds.pressure.values[k] - P_ATM) / 1e3, lw=0.8, label=str(label))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("actuator gauge pressure [kPa]")
    ax.legend(fontsize=6)
    y = np.arange(len(ds.run))
    bx.barh(y, np.maximum(ds.pressure_error.values, 1e-17), color="C0")
    bx.set_yticks(y, [f"{r} ({b})" for r, b in zip(ds.run.values, ds.backend.values)], fontsize=6)
    bx.set_xscale("log")
    bx.set_xlabel("pressure error against the built-in valve")
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder (the dataset and the figure)")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--rtol", type=float, default=1e-6)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix="fmu-valve-"))   # the exported FMUs
    fmus = {v: export_valve(folder, v) for v in (3, 2)}
    whole = export_oscillator(folder, 3)
    ref = run(native_scene(args.duration, args.rtol))
    cr = rising_crossings(ref)
    print(f"built-in valve: period {np.diff(cr).mean():.6f} s, {len(ref.event_time)} events, "
          f"{ref.attrs['stats']['steps']} steps (rtol {args.rtol:g}, {args.duration:g} s)")
    print("| valve | backend | period s | rel. period error | max event-time error / t | pressure error | wall s |")
    print("|---|---|---|---|---|---|---|")
    rows = [(f"FMU ME, FMI {v}", b, dict(path=fmus[v])) for v in (3, 2) for b in ("native", "reference")]
    rows += [(f"FMU CS, FMI 3, h = {h * 1e3:g} ms", "native", dict(path=fmus[3], interface="CoSimulation", step=h))
             for h in (1e-2, 1e-3, 1e-4)]
    rows += [("oscillator FMU ME, FMI 3", b, dict(path=whole, whole=True)) for b in ("native", "reference")]
    rows += [("oscillator FMU CS, FMI 3, h = 1 ms", "native", dict(path=whole, interface="CoSimulation", step=1e-3,
                                                                   whole=True))]
    metrics, traces = [], []
    for label, backend, kw in rows:
        t0 = time.perf_counter()
        make = oscillator_fmu_scene if kw.pop("whole", False) else with_fmu_valve
        r = run(make(duration=args.duration, rtol=args.rtol, **kw), backend=backend)
        wall = time.perf_counter() - t0
        m = compare(r, ref, args.rtol)
        metrics.append(m)
        traces.append((np.asarray(r.time), pressure(r)))
        print(f"| {label} | {backend} | {m.get('period', float('nan')):.6f} | {m.get('period_error', float('nan')):.1e} | "
              f"{m.get('event_error', float('nan')):.1e} | {m['pressure_error']:.1e} | {wall:.2f} |")
    print(f"(10 x rtol = {10 * args.rtol:.0e}; CS runs log no valve events: the valve switches inside the FMU)")
    ds = dataset([r[0] for r in rows], [r[1] for r in rows], metrics, traces, ref)
    nc = atomic_write(out / "fmu_valve.nc", lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    png = save_figure(ds, out / "fmu_valve.png")
    print(f"wrote {nc} and {png}")
    return ds


if __name__ == "__main__":
    main()

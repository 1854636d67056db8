"""Every bundled scene exported as one FMU (FMI 3.0 and 2.0, Model Exchange and Co-Simulation) and run
by three importers -- cosim's own (``type = "fmu"``, native backend), FMPy (``simulate_fmu`` with its
default CVode settings) and the C host ``tests/fmu_host/host.c`` (SUNDIALS CVode at the scene's rtol,
no Python) -- on a short horizon per scene, against the native run of the same scene on the same
output grid. The error of a run is the largest over the compared outputs of
max_t |y_importer - y_native| / max(max_t |y_native|, its nominal). Writes the dataset (.nc), a figure and the table;
``--write-docs`` puts the table into docs/fmu.md (between the fmu-exchange markers).

    python experiments/fmu_exchange.py [--out DIR] [--scenes oscillator,crawler] [--write-docs]
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.io import scene as scenes
from cosim.solver.simulate import run

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))   # the C host's build-and-run helpers (tests/fmu_host/run.py)
from fmu_host.run import compile_host, run_host  # noqa: E402

#: scene -> (horizon s, output interval s, compared outputs): long enough for the first events
#: (valve openings, breakaways, the lamps' switch in lce_kinetics), short enough for a test
CASES = {
    "oscillator": (6.0, 0.005, ["actuator.gauge_pressure"]),
    "oscillator_benchmark": (4.0, 0.05, ["actuator.gauge_pressure", "feet.centre_position"]),
    "crawler": (3.0, 0.01, ["actuator.gauge_pressure", "gait.centre_x"]),
    "lce_kinetics": (300.0, 0.5, ["film_270.actuation_strain", "film_420.actuation_strain"]),
    "phototaxis": (2.0, 0.05, ["actuator.gauge_pressure", "gait.centre_x", "gait.mean_heading"]),
    "phototaxis_stroke": (6.0, 0.1, ["gait.centre_x", "gait.mean_heading"]),
}
IMPORTERS = ("cosim", "fmpy", "host")
INTERFACES = ("ModelExchange", "CoSimulation")
VERSIONS = (3, 2)
DOC_BEGIN = "<!-- fmu-exchange table: python experiments/fmu_exchange.py --write-docs -->"
DOC_END = "<!-- end of fmu-exchange table -->"


def native_scene(name: str) -> scenes.Scene:
    stop, dt, _ = CASES[name]
    return scenes.load(scenes.bundled(name), overrides={"experiment": {"duration": f"{stop} s",
                                                                       "output_interval": f"{dt} s"}})


def export(name: str, folder: Path) -> dict:
    """{FMI version: path} of the scene's FMUs, on the case's horizon (its DefaultExperiment)."""
    from cosim.fmi.exporter import export_fmus   # deferred: needs the fmu extra
    return export_fmus(native_scene(name), {v: Path(folder) / f"{name}-{v}.fmu" for v in VERSIONS})


def _import_scene(name: str, path: Path, interface: str) -> scenes.Scene:
    stop, dt, outs = CASES[name]
    base = native_scene(name)
    step = f', communication_step = "{dt} s"' if interface == "CoSimulation" else ""
    listed = ", ".join(f'"{o}"' for o in outs)
    text = (f'[meta]\nname = "{name}_fmu"\n[solver]\nrtol = {base.solver.rtol!r}\n[experiment]\n'
            f'duration = "{stop} s"\noutput_interval = "{dt} s"\n[components.x]\ntype = "fmu"\n'
            f'params = {{ path = "{path}", interface = "{interface}", outputs = [{listed}]{step} }}\n')
    return scenes.loads(text)


def run_importer(importer: str, name: str, path: Path, interface: str, host=None) -> tuple[np.ndarray, dict]:
    """(time, {output: values}) of one importer on the FMU at ``path``."""
    stop, dt, outs = CASES[name]
    if importer == "cosim":
        res = run(_import_scene(name, path, interface))
        return np.asarray(res.time), {o: np.asarray(res[f"x.{o}"]) for o in outs}
    if importer == "fmpy":
        from fmpy import simulate_fmu   # deferred: the optional fmu extra
        r = simulate_fmu(str(path), fmi_type=interface, stop_time=stop, output_interval=dt, output=outs)
        keep = _grid_rows(np.asarray(r["time"]), dt)
        return np.asarray(r["time"])[keep], {o: np.asarray(r[o])[keep] for o in outs}
    rows = run_host(host, path, "me" if interface == "ModelExchange" else "cs", stop, dt, outs,
                    rtol=native_scene(name).solver.rtol)
    keep = _grid_rows(rows[:, 0], dt)
    return rows[keep, 0], {o: rows[keep, 1 + k] for k, o in enumerate(outs)}


def _grid_rows(t: np.ndarray, dt: float) -> np.ndarray:
    """The rows on the output grid (the C host and FMPy's Model Exchange also record the rows before
    and after each event): the last row at each grid time."""
    on = np.abs(t / dt - np.round(t / dt)) < 1e-9
    last = np.r_[t[1:] != t[:-1], True]
    return np.flatnonzero(on & last)


def nominals(path: Path) -> dict[str, float]:
    """The FMU's nominals (the components' typical magnitudes, the simulator's tolerance scales)."""
    from fmpy import read_model_description   # deferred: the optional fmu extra
    return {v.name: float(v.nominal) for v in read_model_description(str(path)).modelVariables
            if getattr(v, "nominal", None) is not None}


def error(native, t: np.ndarray, values: dict, scale: dict | None = None) -> float:
    """max over the outputs of max_t |y - y_native| / max(max_t |y_native|, nominal), on the native
    grid (the nominal: an output that stays far below its typical magnitude, a heading of 1e-6 rad
    before the lamp acts, is compared on the scale the tolerances use)."""
    tn = np.asarray(native.time)
    if len(t) != len(tn) or np.max(np.abs(t - tn)) > 1e-9 * max(1.0, tn[-1]):
        raise ValueError(f"output grid differs from the native one ({len(t)} rows, native {len(tn)})")
    worst = 0.0
    for name, y in values.items():
        ref = np.asarray(native[name])
        size = max(float(np.max(np.abs(ref))), (scale or {}).get(name, 0.0), 1e-300)
        worst = max(worst, float(np.max(np.abs(y - ref))) / size)
    return worst


def measure(names, folder: Path) -> list[dict]:
    host = compile_host(folder)
    rows = []
    for name in names:
        native = run(native_scene(name))
        paths = export(name, folder)
        scale = nominals(paths[3])
        for version in VERSIONS:
            for interface in INTERFACES:
                row = {"scene": name, "version": version, "interface": interface}
                for importer in IMPORTERS:
                    t0 = time.perf_counter()
                    try:
                        t, values = run_importer(importer, name, paths[version], interface, host)
                        row[importer] = error(native, t, values, scale)
                    except Exception as exc:   # a failing importer is a result of this table
                        row[importer] = f"fails: {str(exc).splitlines()[0][:80]}"
                    row[f"{importer}_s"] = time.perf_counter() - t0
                rows.append(row)
                print(row, flush=True)
    return rows


def _cell(v) -> str:
    return f"{v:.1e}" if isinstance(v, float) else str(v)


def table(rows: list[dict]) -> str:
    lines = ["| scene (horizon) | FMI | interface | cosim import | FMPy | C host (CVode) |", "|---|---|---|---|---|---|"]
    for r in rows:
        stop, dt, _ = CASES[r["scene"]]
        lines.append(f"| {r['scene']} ({stop:g} s, every {dt:g} s) | {r['version']}.0 | {r['interface']} | "
                     + " | ".join(_cell(r[i]) for i in IMPORTERS) + " |")
    return "\n".join(lines)


def write_docs(text: str, doc: Path = ROOT / "docs" / "fmu.md") -> None:
    body = doc.read_text()
    if DOC_BEGIN not in body or DOC_END not in body:
        raise SystemExit(f"{doc}: the markers {DOC_BEGIN!r} ... {DOC_END!r} are missing")
    pattern = re.escape(DOC_BEGIN) + r".*?" + re.escape(DOC_END)
    doc.write_text(re.sub(pattern, lambda _: f"{DOC_BEGIN}\n{text}\n{DOC_END}", body, flags=re.S))


def save(rows: list[dict], out: Path) -> tuple[Path, Path]:
    """The dataset (one error per scene, version, interface and importer) and its figure."""
    import matplotlib   # deferred: plotting only
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import xarray as xr  # deferred: the dataset only
    scenes_ = sorted({r["scene"] for r in rows}, key=list(CASES).index)
    err = np.full((len(scenes_), len(VERSIONS), len(INTERFACES), len(IMPORTERS)), np.nan)
    for r in rows:
        for k, imp in enumerate(IMPORTERS):
            if isinstance(r[imp], float):
                err[scenes_.index(r["scene"]), VERSIONS.index(r["version"]), INTERFACES.index(r["interface"]), k] = r[imp]
    ds = xr.Dataset({"error": (("scene", "fmi_version", "interface", "importer"), err,
                               {"long_name": "max relative output error against the native run", "units": "1"})},
                    coords={"scene": scenes_, "fmi_version": list(VERSIONS), "interface": list(INTERFACES),
                            "importer": list(IMPORTERS)})
    out.mkdir(parents=True, exist_ok=True)
    nc = out / "fmu_exchange.nc"
    ds.to_netcdf(nc)
    fig, ax = plt.subplots(figsize=(8, 4))
    x = np.arange(len(scenes_))
    for k, imp in enumerate(IMPORTERS):
        for j, iface in enumerate(INTERFACES):
            vals = np.fmax.reduce(err[:, :, j, k], axis=1)   # NaN: the importer failed
            ax.scatter(x + 0.12 * (2 * k + j - 2.5), np.maximum(vals, 1e-17), label=f"{imp} {iface}",
                       marker="o" if j == 0 else "s")
    ax.set_yscale("log")
    ax.set_xticks(x, scenes_, rotation=20)
    ax.set_ylabel("max relative error vs native (0 plotted at 1e-17)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    png = out / "fmu_exchange.png"
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return nc, png


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results"))
    ap.add_argument("--scenes", default=",".join(CASES))
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args(argv)
    names = [s for s in args.scenes.split(",") if s]
    unknown = [s for s in names if s not in CASES]
    if unknown:
        raise SystemExit(f"--scenes: {', '.join(unknown)}: expected some of {', '.join(CASES)}")
    rows = measure(names, Path(tempfile.mkdtemp(prefix="fmu-exchange-")))
    text = table(rows)
    print(text)
    nc, png = save(rows, args.out)
    print(f"wrote {nc} and {png}")
    if args.write_docs:
        write_docs(text)
    return rows


if __name__ == "__main__":
    main()

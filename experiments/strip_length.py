"""Which strip length constrains ([SM] Figs. S21, S23; docs/facts.md §7): 35, 45 and 55 mm CNT-LCE strips at 24-145 degC.

The robot of experiments/bending_vs_pressure.py (prescribed pressure ramping to 25 kPa, force-balance
actuator, 4 x 14 table body) carries one control module of kind 1 on its left edge (squares 5-8,
components/modules.py), its CNT-LCE strip held at a temperature (a heat source over the robot at that
temperature, the strip starting there: a steady strip). For each strip length and temperature it
records alpha, the constrained squares' extension and the module's ``constraint`` fraction (0 free, 1
as a rigid lock) against pressure, and the bench force of Fig. S23C: the strip's tension with the
module's squares held at 25 % strain (the strip's stiffness and rest length from the run, the span
from the module's geometry, the taut ramp of components/materials.py), next to the 1.8 N scale.

Acceptance ([SM] "Effect of the length of LCE strips"): 35 mm constrains even at 24 degC, 55 mm fails
even at 145 degC, 45 mm constrains only when hot. "Constrains" here: the bench force at 25 % strain
reaches Fig. S23C's 1.8 N. Writes ``strip_length.nc`` and ``strip_length.png``, prints both tables.

    python experiments/strip_length.py [--out DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import xarray as xr

import cosim
from cosim.io.files import atomic_write
from cosim.io.scene import loads
from cosim.components.materials import taut
from bending_vs_pressure import RAMP, scene as bending_scene

LENGTHS_MM = (35.0, 45.0, 55.0)
TEMPERATURES_C = (24.0, 60.0, 100.0, 145.0)
THRESHOLD = 1.8          # N, [SM] Fig. S23C: the module's force at 25 % kirigami strain (24 degC)
BENCH_STRAIN = 0.25
PRESSURES = np.linspace(0.0, 24e3, 49)


def scene(length_mm: float, temperature_c: float, duration: float = RAMP) -> str:
    """The robot of experiments/bending_vs_pressure.py (4 x 14 table body, no rigid constraint) with a
    heat source over it and module 1 on the left."""
    text = bending_scene(4, 14, 4, "table").replace('constraint_side = "left"', 'constraint_side = "none"')
    text = text.replace(f"duration = {RAMP}", f"duration = {duration}", 1)
    return text + f"""
[components.stimuli]
type = "stimuli"
params = {{ heat_temperature = ["{temperature_c:g} degC"], heat_x = [0.07], heat_y = [0.0], heat_radius = ["10 m"] }}
[modules.m]
kind = 1
side = "left"
first = 5
squares = 4
length = "{length_mm:g} mm"
strip = {{ initial_temperature = "{temperature_c:g} degC", reference_temperature = "24 degC" }}
"""


def bench_force(res, module) -> float:
    """Fig. S23C's rig: the module's squares held at 25 % strain; the strip's tension across that span
    (its stiffness E(T) A/L_r and rest length from the run's last point, components/materials.py's ramp)."""
    span = module.span_of(module.params, BENCH_STRAIN)
    stiffness = float(res["m_strip.stiffness"][-1])
    rest = float(res["m_strip.rest_length"][-1])
    return stiffness * taut(span - rest)


def run_case(length_mm, temperature_c):
    sc = loads(scene(length_mm, temperature_c))
    module = next(c for c in sc.components if c.name == "m")
    t0 = time.perf_counter()
    res = cosim.run(sc)
    wall = time.perf_counter() - t0
    g = res["actuator.gauge_pressure"]
    keep = np.concatenate([[True], np.diff(g) > 0])
    cols = {k: np.interp(PRESSURES, g[keep], np.asarray(res[v])[keep]) for k, v in (
        ("bending", "body.bending"), ("extension", "actuator.extension"), ("local", "m.local_extension"),
        ("constraint", "m.constraint"), ("tension", "m_strip.tension"))}
    cols["bending"] = np.degrees(cols["bending"])
    return cols, bench_force(res, module), float(res["m_strip.rest_length"][-1]), float(
        res["m_strip.temperature"][-1]) - 273.15, wall


def verdicts(bench: np.ndarray) -> dict:
    """The three acceptance statements of [SM] Fig. S21 from the bench forces (length x temperature)."""
    hot, cold = -1, 0
    i35, i45, i55 = (LENGTHS_MM.index(v) for v in (35.0, 45.0, 55.0))
    return {"35 mm constrains at 24 degC": bool(bench[i35, cold] >= THRESHOLD),
            "55 mm fails at 145 degC": bool(bench[i55, hot] < THRESHOLD),
            "45 mm slack at 24 degC": bool(bench[i45, cold] < THRESHOLD),
            "45 mm constrains at 145 degC": bool(bench[i45, hot] >= THRESHOLD)}


def save_figure(ds: xr.Dataset, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(13, 3.8), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(LENGTHS_MM) + 1)
    for ax, length in zip(axes, LENGTHS_MM):
        for k, temp in enumerate(TEMPERATURES_C):
            ax.plot(ds.pressure / 1e3, ds.bending.sel(length=length, temperature=temp), color=f"C{k}",
                    label=f"{temp:g} degC")
        ax.plot(ds.pressure / 1e3, ds.rigid_bending, "k:", label="rigid 1x4 (sector)")
        ax.set_title(f"{length:g} mm CNT-LCE strip, module 1 (left)", fontsize=9)
        ax.set_xlabel("gauge pressure [kPa]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("bending alpha [deg]")
    axes[0].legend(fontsize=7)
    ax = axes[-1]
    for j, length in enumerate(LENGTHS_MM):
        ax.plot(TEMPERATURES_C, ds.bench_force.sel(length=length), "o-", label=f"{length:g} mm")
    ax.axhline(THRESHOLD, color="k", ls="--", lw=0.8, label="1.8 N (Fig. S23C)")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_xlabel("strip temperature [degC]")
    ax.set_ylabel("strip force at 25 % strain [N]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def main(argv=None) -> xr.Dataset:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shape = (len(LENGTHS_MM), len(TEMPERATURES_C))
    fields = {k: np.full(shape + (PRESSURES.size,), np.nan) for k in
              ("bending", "extension", "local", "constraint", "tension")}
    bench, rest, temps = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    wall = 0.0
    for i, length in enumerate(LENGTHS_MM):
        for j, temp in enumerate(TEMPERATURES_C):
            cols, bench[i, j], rest[i, j], temps[i, j], w = run_case(length, temp)
            wall += w
            for k, v in cols.items():
                fields[k][i, j] = v
    from cosim.components.bending import sector_bending
    rigid = np.degrees(sector_bending(1.0 + fields["extension"][0, 0], 1.0, 4, 4))
    dims = ("length", "temperature", "pressure")
    ds = xr.Dataset(
        {"bending": (dims, fields["bending"], {"units": "degree", "long_name": "bending alpha (+ left)"}),
         "extension": (dims, fields["extension"], {"units": "1", "long_name": "body extension"}),
         "local_extension": (dims, fields["local"], {"units": "1", "long_name": "constrained squares' extension"}),
         "constraint": (dims, fields["constraint"], {"units": "1", "long_name": "(eps - e)/eps: 0 free, 1 rigid"}),
         "tension": (dims, fields["tension"], {"units": "N", "long_name": "strip tension in the robot"}),
         "rigid_bending": (("pressure",), rigid, {"units": "degree", "long_name": "rigid 1x4 lock, sector law"}),
         "bench_force": (("length", "temperature"), bench,
                         {"units": "N", "long_name": "strip force with the module's squares at 25 % strain"}),
         "rest_length": (("length", "temperature"), rest, {"units": "m", "long_name": "strip rest length"})},
        coords={"length": ("length", list(LENGTHS_MM), {"units": "mm"}),
                "temperature": ("temperature", list(TEMPERATURES_C), {"units": "degC"}),
                "pressure": ("pressure", PRESSURES, {"units": "Pa", "long_name": "actuator gauge pressure"})},
        attrs={"title": "strip length study ([SM] Figs. S21, S23C)", "threshold_N": THRESHOLD,
               "source": "experiments/strip_length.py", "cosim_version": cosim.__version__})
    checks = verdicts(bench)
    ds.attrs.update({k.replace(" ", "_"): int(v) for k, v in checks.items()})
    nc = atomic_write(out / "strip_length.nc", lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    png = save_figure(ds, out / "strip_length.png")
    print(f"bench: strip force [N] with the module's squares at 25 % strain (threshold {THRESHOLD} N, Fig. S23C)")
    print("  length | " + " | ".join(f"{t:>6g} degC" for t in TEMPERATURES_C) + " | rest length at 24 / 145 degC")
    for i, length in enumerate(LENGTHS_MM):
        print(f"  {length:4g} mm | " + " | ".join(f"{bench[i, j]:11.3g}" for j in range(len(TEMPERATURES_C)))
              + f" | {1e3 * rest[i, 0]:.1f} / {1e3 * rest[i, -1]:.1f} mm")
    top = PRESSURES.size - 1
    print(f"robot: alpha [deg] / constraint fraction at {PRESSURES[top] / 1e3:g} kPa "
          f"(eps {fields['extension'][0, 0, top]:.3f}; rigid lock {rigid[top]:.2f} deg)")
    for i, length in enumerate(LENGTHS_MM):
        print(f"  {length:4g} mm | " + " | ".join(
            f"{fields['bending'][i, j, top]:5.2f} / {fields['constraint'][i, j, top]:4.2f}"
            for j in range(len(TEMPERATURES_C))))
    for k, v in checks.items():
        print(f"  {k}: {'yes' if v else 'NO'}")
    print(f"wall time {wall:.1f} s for {len(LENGTHS_MM) * len(TEMPERATURES_C)} runs; wrote {nc} and {png}")
    return ds


if __name__ == "__main__":
    main()

"""CNT-LCE film under a lamp ([SM] Fig. S18A): light on for 240 s, then off, at 270, 320 and 420 mm.

The paper: "After 100 s, the actuation strain reaches a constant value ... When the light is switched
off, the actuation strain drops to 0 within 160 s." Runs the bundled scene ``lce_kinetics`` (three
benches, one lamp and one film each: components/environment.py, components/materials.py), writes
``lce_kinetics.nc``, ``lce_kinetics.png`` (strain) and ``lce_kinetics_temperature.png`` (in the
current folder, or --out DIR) and prints, per distance, the irradiance, the peak temperature, the
plateau strain, the time to 95 % and 98 % of the plateau after light on and the time to fall below
2 % and 1 % of it after light off.

    python experiments/lce_kinetics.py [--out DIR]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import cosim
from cosim.io.plot import plot_traces
from cosim.io.scene import bundled, load
from cosim.solver.simulate import save

DISTANCES_MM = (270, 320, 420)
LIGHT_OFF = 240.0    # s, [SM] Fig. S18A


@dataclass(frozen=True)
class Kinetics:
    distance: float        # m
    irradiance: float      # W/m^2 on the film while the lamp is on
    peak_temperature: float  # K
    plateau: float         # strain when the light goes off
    steady_95: float       # s after light on to 95 % of the plateau
    steady_98: float
    zero_2: float          # s after light off to below 2 % of the plateau
    zero_1: float


def _first(t, mask) -> float:
    return float(t[np.argmax(mask)]) if mask.any() else float("nan")


def kinetics(result, distance_mm: int, t_off: float = LIGHT_OFF) -> Kinetics:
    """The Fig. S18 timing of one bench of the ``lce_kinetics`` scene (linear interpolation is not
    needed: the output interval is 0.5 s)."""
    t = result.time
    strain = result[f"film_{distance_mm}.actuation_strain"]
    plateau = float(np.interp(t_off, t, strain))
    on, off = t <= t_off, t > t_off
    return Kinetics(distance_mm * 1e-3, float(result[f"bench_{distance_mm}.irradiance_0"][0]),
                    float(result[f"film_{distance_mm}.temperature"].max()), plateau,
                    _first(t, on & (strain >= 0.95 * plateau)), _first(t, on & (strain >= 0.98 * plateau)),
                    _first(t, off & (strain < 0.02 * plateau)) - t_off,
                    _first(t, off & (strain < 0.01 * plateau)) - t_off)


def table(rows: list[Kinetics]) -> str:
    head = (f"{'lamp':>7} {'irradiance':>12} {'T max':>8} {'plateau':>8} {'95 % at':>8} {'98 % at':>8} "
            f"{'<2 % after off':>15} {'<1 % after off':>15}")
    lines = [head, f"{'mm':>7} {'mW/cm^2':>12} {'degC':>8} {'strain':>8} {'s':>8} {'s':>8} {'s':>15} {'s':>15}"]
    for k in rows:
        lines.append(f"{k.distance * 1e3:7.0f} {k.irradiance / 10:12.1f} {k.peak_temperature - 273.15:8.1f} "
                     f"{k.plateau:8.3f} {k.steady_95:8.1f} {k.steady_98:8.1f} {k.zero_2:15.1f} {k.zero_1:15.1f}")
    return "\n".join(lines)


def main(argv=None) -> list[Kinetics]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = cosim.run(load(bundled("lce_kinetics")))
    nc, _ = save(res, out / "lce_kinetics.nc")
    rows = [kinetics(res, d) for d in DISTANCES_MM]
    print(f"Fig. S18A: CNT-LCE film, 600 W lamp on for {LIGHT_OFF:g} s ({res.attrs['backend']} backend, "
          f"{res.attrs['stats']['steps']} steps) -> {nc}")
    print("default: natural convection 2 x 1.42 (dT/H)^(1/4), conduction to the body 3.1 W/(m^2 K) and radiation "
          "(eps 0.9, both faces)")
    print(table(rows))
    linear = {f"film_{d}": {"params": {"radiation": False, "heat_transfer": 40.0}} for d in DISTANCES_MM}
    lin = cosim.run(load(bundled("lce_kinetics"), {"components": linear}))
    print("alternative: the linear law, h = 40 W/(m^2 K) (radiation linearised into h; tau = rho c t / h = 41 s)")
    print(table([kinetics(lin, d) for d in DISTANCES_MM]))
    print("[SM]: steady about 100 s after light on; back to 0 within 160 s after light off")
    strain = {f"{d} mm": (res.time, res[f"film_{d}.actuation_strain"]) for d in DISTANCES_MM}
    png = plot_traces(strain, out / "lce_kinetics.png", ylabel="actuation strain [%]", scale=100.0,
                      title="CNT-LCE film under a 600 W lamp, on 0-240 s ([SM] Fig. S18A)")
    temp = {f"{d} mm": (res.time, res[f"film_{d}.temperature"] - 273.15) for d in DISTANCES_MM}
    png_t = plot_traces(temp, out / "lce_kinetics_temperature.png", ylabel="film temperature [degC]",
                        title="Film temperature (lumped; cf. [SM] Fig. S18B)",
                        hlines={"T_NI": 80.0})
    print(f"wrote {png} and {png_t}")
    return rows


if __name__ == "__main__":
    main()

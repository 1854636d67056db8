"""Bending angle against pressure with rigid constraints ([SM] Figs. S7, S8, S11-S13).

A prescribed pressure ramps to 25 kPa (quasi-static, 20 s) into the force-balance actuator
(components/actuator.py), which stretches a kirigami body carrying a rigid 1 x N_d constraint on its
left edge (N_d = 2 ... 8, centred along the body). The bending angle alpha comes from three models of
the same body (components/body.py): the annular-sector formula ("sector", [SM] Eq. 20 with the
constrained squares closed), the lattice's statics tabulated ("table") and the lattice in the DAE
("lattice"), for the 4 x 10, 4 x 14 and 6 x 14 bodies of Fig. S12. Writes
``bending_vs_pressure.nc`` (alpha on a pressure grid, dims body x n_d x fidelity x pressure) and
``bending_vs_pressure.png``, and prints alpha at 15 and 25 kPa and the table's largest difference
from the lattice.

    python experiments/bending_vs_pressure.py [--out DIR] [--quick]

``--quick``: the 4 x 14 body only, N_d = 2, 4, 6.

Then Fig. S13: the 1 x 4 constraint moved along the 4 x 14 body (first square 0 ... 10), alpha at
24 kPa from the table and the lattice (the sector formula does not see the position), printed and
stored as ``bending_position`` in the same file.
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
from ramp_scenes import PEAK, RAMP, ramp_scene  # noqa: F401 (RAMP: strip_length's)
from docs_block import printed, write_printed   # beside this script (on sys.path when run as one)

PRESSURES = np.linspace(0.0, 24e3, 49)       # grid the runs are sampled on [Pa]
BODIES = {"4x10": (4, 10), "4x14": (4, 14), "6x14": (6, 14)}
FIDELITIES = ("sector", "table", "lattice")


def scene(n_width: int, n_length: int, n_d: int, fidelity: str, first: int | None = None) -> str:
    first = (n_length - n_d) // 2 if first is None else first
    return ramp_scene(f"bending_{n_width}x{n_length}_nd{n_d}_{fidelity}", rtol=1e-6, interval="0.1 s",
                      body=f'fidelity = "{fidelity}", n_width = {n_width}, n_length = {n_length}, '
                           f'constraint_side = "left", constraint_first = {first}, constraint_count = {n_d}')


def run_case(n_width, n_length, n_d, fidelity, first=None):
    t0 = time.perf_counter()
    res = cosim.run(loads(scene(n_width, n_length, n_d, fidelity, first)))
    g, alpha, eps = res["actuator.gauge_pressure"], res["body.bending"], res["actuator.extension"]
    return (np.interp(PRESSURES, g, np.degrees(alpha)), np.interp(PRESSURES, g, eps),
            time.perf_counter() - t0, int(res.attrs["stats"]["steps"]))


def save_figure(ds: xr.Dataset, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    bodies = list(ds.body.values)
    fig = Figure(figsize=(4.2 * len(bodies), 3.8), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(bodies), squeeze=False)[0]
    styles = {"sector": ":", "table": "-", "lattice": "--"}
    for ax, body in zip(axes, bodies):
        for k, n_d in enumerate(ds.n_d.values):
            colour = f"C{k}"
            for fid in ds.fidelity.values:
                y = ds.bending.sel(body=body, n_d=n_d, fidelity=fid).values
                if np.all(np.isnan(y)):
                    continue
                ax.plot(ds.pressure.values / 1e3, y, styles[str(fid)], color=colour,
                        label=f"N_d={n_d}" if fid == "table" else None)
        ax.set_title(f"{body} body, rigid 1 x N_d constraint (left)", fontsize=9)
        ax.set_xlabel("gauge pressure [kPa]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("bending angle alpha [deg] (dotted sector, solid table, dashed lattice)")
    axes[0].legend(fontsize=7)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def main(argv=None) -> xr.Dataset:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--quick", action="store_true", help="4 x 14 only, N_d = 2, 4, 6")
    ap.add_argument("--write-docs", action="store_true",
                    help="write what it prints into docs/results.md (its block bending_vs_pressure)")
    args = ap.parse_args(argv)
    with printed() as lines:
        result = _run(args)
    if args.write_docs:
        write_printed("bending_vs_pressure", lines, fenced=True)
    return result


def _run(args):
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bodies = {"4x14": BODIES["4x14"]} if args.quick else BODIES
    counts = [2, 4, 6] if args.quick else list(range(2, 9))
    shape = (len(bodies), len(counts), len(FIDELITIES), PRESSURES.size)
    bending, extension = np.full(shape, np.nan), np.full(shape, np.nan)
    cost = {}
    for i, (label, (nw, nl)) in enumerate(bodies.items()):
        for j, n_d in enumerate(counts):
            for k, fid in enumerate(FIDELITIES):
                a, e, wall, steps = run_case(nw, nl, n_d, fid)
                bending[i, j, k], extension[i, j, k] = a, e
                cost[(label, n_d, fid)] = (wall, steps)
    firsts = list(range(0, 11, 2)) if args.quick else list(range(0, 11))
    position = np.full((len(firsts), 2), np.nan)
    for i, first in enumerate(firsts):
        for k, fid in enumerate(("table", "lattice")):
            position[i, k] = run_case(4, 14, 4, fid, first)[0][-1]
    ds = xr.Dataset(
        {"bending_position": (("first_square", "position_fidelity"), position,
                              {"units": "degree", "long_name": f"bending at {PRESSURES[-1] / 1e3:.0f} kPa of the 4 x 14 "
                                                                "body with a 1 x 4 constraint starting at first_square"}),
         "bending": (("body", "n_d", "fidelity", "pressure"), bending,
                     {"units": "degree", "long_name": "bending angle alpha of the body (+ left)"}),
         "extension": (("body", "n_d", "fidelity", "pressure"), extension,
                       {"units": "1", "long_name": "axial extension of the actuator and body"})},
        coords={"body": list(bodies), "n_d": counts, "fidelity": list(FIDELITIES), "first_square": firsts,
                "position_fidelity": ["table", "lattice"],
                "pressure": ("pressure", PRESSURES, {"units": "Pa", "long_name": "actuator gauge pressure"})},
        attrs={"title": "bending angle vs pressure with rigid constraints ([SM] Figs. S7, S8, S11-S13)",
               "source": "experiments/bending_vs_pressure.py", "cosim_version": cosim.__version__})
    nc = atomic_write(out / "bending_vs_pressure.nc", lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    png = save_figure(ds, out / "bending_vs_pressure.png")
    i15, i25 = np.searchsorted(PRESSURES, 15e3), PRESSURES.size - 1
    print(f"alpha [deg] at 15 kPa and {PRESSURES[-1] / 1e3:.0f} kPa (sector / table / lattice):")
    for label in bodies:
        for n_d in counts:
            row = ds.bending.sel(body=label, n_d=n_d)
            cells = " | ".join(f"{row.sel(fidelity=f).values[i15]:5.2f} {row.sel(fidelity=f).values[i25]:5.2f}"
                               for f in FIDELITIES)
            print(f"  {label} N_d={n_d}: {cells}")
    diff = np.nanmax(np.abs(ds.bending.sel(fidelity="table") - ds.bending.sel(fidelity="lattice")).values)
    print(f"largest |table - lattice| = {diff:.3g} deg over all bodies, N_d and pressures")
    print(f"Fig. S13, 4 x 14, 1 x 4 constraint along the body, alpha [deg] at {PRESSURES[-1] / 1e3:.0f} kPa "
          f"(table / lattice; the sector formula gives {ds.bending.sel(body='4x14', n_d=4, fidelity='sector').values[-1]:.2f} "
          f"wherever it sits):" if "4x14" in bodies and 4 in counts else "Fig. S13 (alpha [deg], table / lattice):")
    for first, (a_t, a_l) in zip(firsts, position):
        print(f"  first square {first:2d}: {a_t:6.2f} / {a_l:6.2f}")
    walls = {f: sum(w for (_, _, ff), (w, _) in cost.items() if ff == f) for f in FIDELITIES}
    print("wall time per fidelity (s, incl. compile): " + ", ".join(f"{f} {w:.1f}" for f, w in walls.items()))
    print(f"wrote {nc} and {png}")
    return ds


if __name__ == "__main__":
    main()

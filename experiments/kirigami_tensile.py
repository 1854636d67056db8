"""Tensile deformation of the rotating-squares lattice ([SM] Fig. S4B-C).

4 x 14 squares, initially closed (theta0 = pi/4), U1 = V1 = U2 = 0 on the first column's middle
squares, a horizontal force F (normalised by K_l a, shared by the last column's middle squares)
in +x; the extension eps = (L - L0)/L0 of the loaded squares' mean position against |F|, by
arc-length continuation (cosim/robot/statics.py). Fig. S4B: K2 = 0.02 with K1 in {0.01, 0.1, 0.2,
0.5, 1}; Fig. S4C: K1 = 0.2 with K2 in {0.01, 0.02, 0.03, 0.05}. Writes ``kirigami_tensile.nc``
and ``kirigami_tensile.png`` (current folder or --out DIR) and prints the extension at a few
forces, for both corner patterns (``chirality``: the printed Eqs. 1-6's, the default, and its mirror).

Conventions (printed beside the table): F is the total force on the two loaded squares, F/2 on each;
the extension is the mean x-displacement of those two squares over the reference length (N_L - 1) a.

    python experiments/kirigami_tensile.py [--out DIR] [--max-force 0.5] [--chirality both]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from cosim.components.kirigami import CHIRALITIES, Lattice
from cosim.robot.statics import LatticeStatics, arc_length

SERIES = ([("S4B", k1, 0.02) for k1 in (0.01, 0.1, 0.2, 0.5, 1.0)]
          + [("S4C", 0.2, k2) for k2 in (0.01, 0.02, 0.03, 0.05)])


CONVENTIONS = ("F = total normalised force F/(K_l a) on the last column's two middle squares (F/2 on each, +x); "
               "extension = mean x-displacement of those two squares / ((N_L - 1) a); U1 = V1 = U2 = 0 on the "
               "first column's middle squares; theta0 = pi/4 (closed); the supplement's linear hinge springs "
               "(hinge_law = springs)")


def tensile_curve(k1: float, k2: float, max_force: float, n_width=4, n_length=14, chirality="printed"):
    """(force, extension) along the equilibrium path from F = 0 to ``max_force``."""
    lattice = Lattice(n_width, n_length, theta0=math.pi / 4, chirality=chirality, hinge_law="springs")
    statics = LatticeStatics(lattice, (1.0, k1, k2))
    residual, jacobian = statics.force_problem()
    path = arc_length(residual, jacobian, np.zeros(len(statics.free)), 0.0, max_force, step=0.02,
                      max_step=0.1, y_scale=lattice.length)
    return path.load, np.array([statics.extension(statics.full(y)) for y in path.states])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--max-force", type=float, default=0.5, help="largest normalised force |F|/(K_l a)")
    ap.add_argument("--points", type=int, default=101, help="forces on the output grid")
    ap.add_argument("--chirality", choices=("both",) + CHIRALITIES, default="both", help="corner pattern(s)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    grid = np.linspace(0.0, args.max_force, args.points)
    curves = {}
    print("conventions: " + CONVENTIONS)
    for chirality in CHIRALITIES if args.chirality == "both" else (args.chirality,):
        for fig, k1, k2 in SERIES:
            t0 = time.perf_counter()
            force, eps = tensile_curve(k1, k2, args.max_force, chirality=chirality)
            if not np.all(np.diff(force) > 0):
                raise SystemExit(f"the tensile path of K1 = {k1:g}, K2 = {k2:g} folded: no extension-force table")
            curves[(fig, k1, k2, chirality)] = np.interp(grid, force, eps)   # force rises monotonically
            print(f"{chirality:8s} Fig. {fig}  K1 = {k1:<5g} K2 = {k2:<5g}: {len(force):4d} points in "
                  f"{time.perf_counter() - t0:.2f} s; " + ", ".join(
                      f"eps(F={f:g}) = {100 * np.interp(f, force, eps):5.1f} %" for f in (0.05, 0.1, 0.2, args.max_force)))
    for line in trends(grid, curves):
        print(line)
    nc = _write(out / "kirigami_tensile.nc", grid, curves)
    png = _plot(out / "kirigami_tensile.png", grid, curves)
    print(f"wrote {nc} and {png}")
    return curves


def trends(grid, curves, force=0.1):
    """The supplement's Fig. S4 trends at ``force``, one line per corner pattern: the extension's spread
    over K1 (K2 = 0.02) and over K2 (K1 = 0.2) relative to its mean, and whether it falls as K2 rises."""
    out = []
    for chirality in dict.fromkeys(k[3] for k in curves):
        at = {k[:3]: float(np.interp(force, grid, v)) for k, v in curves.items() if k[3] == chirality}
        by_k1 = [v for k, v in at.items() if k[0] == "S4B"]
        by_k2 = [at[k] for k in sorted((k for k in at if k[0] == "S4C"), key=lambda k: k[2])]
        spread = lambda v: (max(v) - min(v)) / np.mean(v)  # noqa: E731
        out.append(f"{chirality:8s} trends at F = {force:g}: eps spread over K1 {100 * spread(by_k1):.1f} % "
                   f"(supplement: K1 matters little), over K2 {100 * spread(by_k2):.0f} %, falls as K2 rises: "
                   f"{all(a > b for a, b in zip(by_k2, by_k2[1:]))}")
    return out


def _write(path, grid, curves):
    import xarray as xr
    from cosim.io.files import atomic_write
    keys = list(curves)
    ds = xr.Dataset(
        {"extension": (("series", "force"), np.array([curves[k] for k in keys]),
                       {"units": "1", "long_name": "extension (L - L0)/L0 of the loaded squares"}),
         "k1": (("series",), np.array([k[1] for k in keys]), {"units": "1", "long_name": "K1 = K_s/K_l"}),
         "chirality": (("series",), np.array([k[3] for k in keys])),
         "k2": (("series",), np.array([k[2] for k in keys]), {"units": "1", "long_name": "K2 = K_theta/(K_l a^2)"}),
         "figure": (("series",), np.array([k[0] for k in keys]))},
        coords={"force": ("force", grid, {"units": "1", "long_name": "normalised force |F|/(K_l a)"})},
        attrs={"title": "Tensile deformation of a 4 x 14 rotating-squares lattice ([SM] Fig. S4B-C)",
               "theta0": math.pi / 4, "boundary_conditions": "U1 = V1 = U2 = 0 (first column's middle squares)",
               "conventions": CONVENTIONS})
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))


def _plot(path, grid, curves):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from cosim.io.files import atomic_write
    fig = Figure(figsize=(10, 4), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, panel, label in ((axes[0], "S4B", "K1"), (axes[1], "S4C", "K2")):
        for (f, k1, k2, chirality), eps in curves.items():
            if f == panel:
                ax.plot(grid, 100 * eps, "-" if chirality == "printed" else "--",
                        label=f"{label} = {k1 if label == 'K1' else k2:g} ({chirality})")
        ax.set_xlabel("total normalised force |F| / (K_l a) on the two loaded squares")
        ax.set_ylabel("extension of the loaded squares [%]")
        ax.set_title(f"Fig. {panel}: " + ("K2 = 0.02" if panel == "S4B" else "K1 = 0.2"), fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


if __name__ == "__main__":
    main()

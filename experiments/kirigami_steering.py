"""Constraint-driven steering of the rotating-squares lattice ([SM] Fig. S5B-D).

4 x 14 squares, theta0 = pi/4, two constrained squares at the centre of the bottom row (the
hinge between them 1000x stiffer in torsion), U1 = V1 = U2 = 0 on the first column's middle
squares, and a follower force F on the last column's middle squares at gamma = lambda alpha to
the last column's normal (lambda = 0: always normal to it; lambda = 1: horizontal; [SM] writes
"lambda = 0" for both cases, a typo, and names the parameter gamma in the figure). The steering
angle alpha (the last column's normal against the x axis; negative: toward the constrained,
right-hand side) against |F| by arc-length continuation, which follows the path through the
force maximum where a near-follower load curls the lattice. Series: lambda in {0, 0.1, 0.2, 0.5,
1} (K1 = 0.2, K2 = 0.02), K2 in {0.01, 0.02, 0.03, 0.05} (K1 = 0.2, lambda = 0.1), K1 in {0.1,
0.2, 0.5} (K2 = 0.02, lambda = 0.1). Writes ``kirigami_steering.nc`` and ``kirigami_steering.png``
and prints |alpha| at a few forces, for both corner patterns (``chirality``: the printed Eqs. 1-6's, the
default, and its mirror), with the conventions (:data:`CONVENTIONS`) beside the table and the
supplement's trends (alpha falls as K2 and lambda rise, K1 matters little).

    python experiments/kirigami_steering.py [--out DIR] [--max-force 0.3] [--max-angle 60] [--chirality both]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from cosim.components.kirigami import CHIRALITIES, Constraint, Lattice
from cosim.robot.statics import LatticeStatics, arc_length

SERIES = ([("gamma", 0.2, 0.02, lam) for lam in (0.0, 0.1, 0.2, 0.5, 1.0)]
          + [("K2", 0.2, k2, 0.1) for k2 in (0.01, 0.02, 0.03, 0.05)]
          + [("K1", k1, 0.02, 0.1) for k1 in (0.1, 0.2, 0.5)])


CONVENTIONS = ("F = total normalised force F/(K_l a) on the last column's two middle squares (F/2 on each); "
               "follower rule: F at gamma = lambda alpha to the last column's normal, i.e. at (1 - lambda) alpha to "
               "the x axis, re-evaluated at every equilibrium (lambda = 0 normal to the end, 1 horizontal); "
               "alpha = angle between the x axis and the normal of the line from the last column's bottom square "
               "to its top square (+ left; the constraint is on the bottom/right row, so alpha < 0); extension = "
               "mean x-displacement of the two loaded squares / ((N_L - 1) a); U1 = V1 = U2 = 0; constrained "
               "hinge torsion x1000; the supplement's linear hinge springs (hinge_law = springs)")
REPORT_FORCE = 0.05     # the force of the trend lines (inside every path's rising branch)


def steering_path(k1, k2, follow, max_force, max_angle, n_width=4, n_length=14, chirality="printed"):
    """(force, alpha, extension) along the equilibrium path until ``max_force`` or |alpha| > max_angle."""
    first = n_length // 2 - 1
    lattice = Lattice(n_width, n_length, theta0=math.pi / 4, constraints=(Constraint("right", first, 2),),
                      chirality=chirality, hinge_law="springs")
    statics = LatticeStatics(lattice, (1.0, k1, k2))
    residual, jacobian = statics.force_problem(follow=follow)
    path = arc_length(residual, jacobian, np.zeros(len(statics.free)), 0.0, max_force, step=0.02, max_step=0.1,
                      y_scale=lattice.length,
                      stop=lambda y, lam: abs(statics.angle(statics.full(y))[0]) > max_angle)
    qs = [statics.full(y) for y in path.states]
    return path.load, np.array([statics.angle(q)[0] for q in qs]), np.array([statics.extension(q) for q in qs])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--max-force", type=float, default=0.3, help="largest normalised force |F|/(K_l a)")
    ap.add_argument("--max-angle", type=float, default=60.0, help="stop a path beyond this |alpha| [deg]")
    ap.add_argument("--chirality", choices=("both",) + CHIRALITIES, default="both", help="corner pattern(s)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    print("conventions: " + CONVENTIONS)
    for chirality in CHIRALITIES if args.chirality == "both" else (args.chirality,):
        for name, k1, k2, lam in SERIES:
            t0 = time.perf_counter()
            force, alpha, eps = steering_path(k1, k2, lam, args.max_force, math.radians(args.max_angle),
                                              chirality=chirality)
            paths[(name, k1, k2, lam, chirality)] = (force, alpha, eps)
            at = [f"|alpha|(F={f:g}) = {math.degrees(abs(a)):5.2f} deg" if a is not None
                  else f"F={f:g} not reached" for f, a in ((f, alpha_at(force, alpha, f)) for f in (0.02, 0.05, 0.1))]
            print(f"{chirality:8s} {name:5s} K1 = {k1:<4g} K2 = {k2:<5g} lambda = {lam:<4g}: {len(force):4d} points, "
                  f"{time.perf_counter() - t0:.2f} s; " + ", ".join(at))
    for line in trends(paths):
        print(line)
    nc = _write(out / "kirigami_steering.nc", paths)
    png = _plot(out / "kirigami_steering.png", paths)
    print(f"wrote {nc} and {png}")
    return paths


def alpha_at(force, alpha, f):
    """alpha at force ``f`` on the path's rising branch (up to its force maximum), None beyond it."""
    rising = force[: int(np.argmax(force)) + 1]
    return float(np.interp(f, rising, alpha[:len(rising)])) if f <= rising[-1] else None


def trends(paths, force=REPORT_FORCE):
    """The supplement's Fig. S5 trends at ``force``, per corner pattern: |alpha| against lambda, K2 and K1."""
    out = []
    for chirality in dict.fromkeys(k[4] for k in paths):
        for varied, index in (("lambda", 3), ("K2", 2), ("K1", 1)):
            name = "gamma" if varied == "lambda" else varied
            rows = sorted((k[index], alpha_at(*paths[k][:2], force)) for k in paths if k[0] == name and k[4] == chirality)
            values = [abs(a) for _, a in rows if a is not None]
            falls = all(a > b for a, b in zip(values, values[1:]))
            out.append(f"{chirality:8s} |alpha|(F = {force:g}) against {varied}: "
                       + ", ".join(f"{v:g}: {math.degrees(abs(a)):.2f} deg" if a is not None else f"{v:g}: -"
                                   for v, a in rows)
                       + (f"; falls as {varied} rises: {falls}" if varied != "K1" else
                          f"; spread {100 * (max(values) - min(values)) / np.mean(values):.0f} % of the mean"))
    return out


def _write(path, paths):
    import xarray as xr
    from cosim.io.files import atomic_write
    keys = list(paths)
    n = max(len(v[0]) for v in paths.values())

    def padded(j):
        out = np.full((len(keys), n), np.nan)
        for i, k in enumerate(keys):
            out[i, :len(paths[k][j])] = paths[k][j]
        return out
    ds = xr.Dataset(
        {"force": (("series", "point"), padded(0), {"units": "1", "long_name": "normalised force |F|/(K_l a)"}),
         "steering": (("series", "point"), padded(1), {"units": "rad", "long_name": "steering angle alpha (+ left)"}),
         "extension": (("series", "point"), padded(2), {"units": "1", "long_name": "extension of the loaded squares"}),
         "k1": (("series",), np.array([k[1] for k in keys]), {"units": "1"}),
         "k2": (("series",), np.array([k[2] for k in keys]), {"units": "1"}),
         "direction": (("series",), np.array([k[3] for k in keys]), {"units": "1", "long_name": "lambda in gamma = lambda alpha"}),
         "chirality": (("series",), np.array([k[4] for k in keys])),
         "varied": (("series",), np.array([k[0] for k in keys]))},
        attrs={"title": "Steering of a 4 x 14 lattice by two constrained squares ([SM] Fig. S5B-D)",
               "theta0": math.pi / 4, "constraint": "2 squares at the centre of the bottom row, torsion x1000",
               "conventions": CONVENTIONS})
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))


def _plot(path, paths):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from cosim.io.files import atomic_write
    fig = Figure(figsize=(13, 4), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    for ax, varied in zip(axes, ("gamma", "K2", "K1")):
        for (name, k1, k2, lam, chirality), (force, alpha, _) in paths.items():
            if name == varied:
                value = {"gamma": lam, "K2": k2, "K1": k1}[varied]
                ax.plot(force, np.degrees(np.abs(alpha)), "-" if chirality == "printed" else "--",
                        label=f"{'lambda' if varied == 'gamma' else varied} = {value:g} ({chirality})")
        ax.set_xlabel("total normalised force |F| / (K_l a) on the two loaded squares")
        ax.set_ylabel("steering angle |alpha| [deg]")
        ax.set_title({"gamma": "direction (K1 0.2, K2 0.02)", "K2": "K2 (K1 0.2, lambda 0.1)",
                      "K1": "K1 (K2 0.02, lambda 0.1)"}[varied], fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


if __name__ == "__main__":
    main()

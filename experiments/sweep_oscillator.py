"""The oscillator over its design space: period, rise (filling) and fall (venting) times of the
Fig. 7 oscillator (bundled scene ``default``) over the valve's snap pressure x the pump's supply
flow, as one sweep on Dask (bundled sweep ``oscillator``: 7 x 6 cases), and the crawling speed of
two lumped feet driven by the actuator (``speed``, cosim.analysis.metrics).

Writes ``sweep_oscillator.nc`` (the labelled dataset; finished cases in ``sweep_oscillator.cases/``,
so a second run only reads them) and ``sweep_oscillator.png`` (heat maps), in the current folder
or --out DIR, and prints the period and speed tables.

    python experiments/sweep_oscillator.py [--out DIR] [--workers N | --scheduler tcp://host:8786]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim import sweep
from cosim.io.files import atomic_write


def main(argv=None):
    sw, done, out = sweep.run_bundled_script(__doc__, "oscillator", "sweep_oscillator", "cases", argv)
    ds = done.dataset
    snap = ds["snap_pressure"].values / 1e3
    flow = ds["flow_rate"].values * 1e6
    print("period [s]      " + " ".join(f"{q:7.2f}" for q in flow) + "   <- supply flow [mL/s]")
    for i, p in enumerate(snap):
        print(f"  P_c {p:5.1f} kPa  " + " ".join(f"{v:7.3f}" for v in ds["period"].values[i]))
    if "speed" in ds:
        print("speed [mm/s]    " + " ".join(f"{q:7.2f}" for q in flow))
        for i, p in enumerate(snap):
            print(f"  P_c {p:5.1f} kPa  " + " ".join(f"{1e3 * v:7.2f}" for v in ds["speed"].values[i]))
    png = plot(ds, out / "sweep_oscillator.png")
    print(f"wrote {out / 'sweep_oscillator.nc'} and {png}")
    return ds


def plot(ds, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    panels = [(name, label) for name, label in (("period", "period [s]"), ("rise_time", "rise (filling) [s]"),
                                                ("fall_time", "fall (venting) [s]"), ("speed", "speed [mm/s]"))
              if name in ds]
    snap, flow = ds["snap_pressure"].values / 1e3, ds["flow_rate"].values * 1e6
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8), constrained_layout=True)
    for ax, (name, label) in zip(np.atleast_1d(axes), panels):
        values = ds[name].values.T * (1e3 if name == "speed" else 1.0)      # rows: flow, columns: snap
        mesh = ax.pcolormesh(snap, flow, values, shading="nearest", cmap="viridis")
        for j, q in enumerate(flow):
            for i, p in enumerate(snap):
                if np.isfinite(values[j, i]):
                    ax.text(p, q, f"{values[j, i]:.2f}", ha="center", va="center", fontsize=6, color="w")
        ax.set_yscale("log")
        ax.set_yticks(flow, [f"{q:.2f}" for q in flow])
        ax.minorticks_off()
        ax.set_xlabel("snap pressure P_c [kPa]")
        ax.set_ylabel("supply flow [mL/s]")
        ax.set_title(label)
        fig.colorbar(mesh, ax=ax)
    fig.suptitle("Fig. 7 oscillator over snap pressure x supply flow (P_r 12 kPa, 10 mL actuator)")
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=130))
    plt.close(fig)
    return path


if __name__ == "__main__":
    main()

"""``cosim plot DESIGN.nc``: the convergence (score and best so far against evaluation) and, for two
parameters, the evaluations over the parameter plane coloured by score with the path of the best so
far; for several objectives, the evaluations in objective space with the front."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_design", "is_design"]


def is_design(ds) -> bool:
    return "design_name" in ds.attrs


def plot_design(ds, path, title: str | None = None) -> Path:
    import matplotlib   # heavy: loaded when a figure is drawn
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    params = str(ds.attrs.get("parameters", "")).split()
    objectives = str(ds.attrs.get("objectives", "")).split()
    second = len(params) == 2 or len(objectives) >= 2
    fig, axes = plt.subplots(1, 2 if second else 1, figsize=(11 if second else 6, 4.5), squeeze=False)
    score = np.asarray(ds["score"], dtype=float)
    shown = np.where(score < 1e299, score, np.nan)
    ax = axes[0, 0]
    n = np.arange(score.size)
    ax.plot(n, shown, ".", color="0.6", label="evaluation")
    ax.plot(n, np.where(np.asarray(ds["best_so_far"]) < 1e299, ds["best_so_far"], np.nan), "-", color="C0",
            label="best so far")
    if np.nanmin(shown, initial=np.inf) > 0:
        ax.set_yscale("log")
    ax.set(xlabel="evaluation", ylabel="score (minimised)", title="convergence")
    ax.legend()
    if len(objectives) >= 2:
        _front(axes[0, 1], ds, objectives[:2])
    elif len(params) == 2:
        _plane(axes[0, 1], ds, params, shown)
    fig.suptitle(title or ds.attrs.get("design_name", ""))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _plane(ax, ds, params, shown) -> None:
    x, y = (np.asarray(ds[p], dtype=float) for p in params)
    sc = ax.scatter(x, y, c=shown, cmap="viridis_r", s=25)
    best = np.minimum.accumulate(np.where(np.isnan(shown), np.inf, shown))
    steps = [0] + [k for k in range(1, len(best)) if best[k] < best[k - 1]] if len(best) else []
    ax.plot(x[steps], y[steps], "-o", color="C3", ms=3, label="path of the best")
    ax.figure.colorbar(sc, ax=ax, label="score")
    ax.set(xlabel=f"{params[0]} [{ds[params[0]].attrs.get('units', '')}]",
           ylabel=f"{params[1]} [{ds[params[1]].attrs.get('units', '')}]", title="objective map and search path")
    ax.legend()


def _front(ax, ds, objectives) -> None:
    a, b = (np.asarray(ds[o], dtype=float) for o in objectives)
    ok = np.asarray(ds["feasible"], dtype=bool)
    on = np.asarray(ds["pareto"], dtype=bool)
    ax.plot(a[~ok], b[~ok], "x", color="0.6", label="infeasible")
    ax.plot(a[ok], b[ok], ".", color="C0", label="feasible")
    order = np.argsort(a[on])
    ax.plot(a[on][order], b[on][order], "-o", color="C3", label="front")
    ax.set(xlabel=f"{objectives[0]} [{ds[objectives[0]].attrs.get('units', '')}]",
           ylabel=f"{objectives[1]} [{ds[objectives[1]].attrs.get('units', '')}]", title="evaluations and front")
    ax.legend()

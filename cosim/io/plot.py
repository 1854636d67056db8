"""Quick-look plots of a results dataset (PNG, Agg backend, no screen).

This and :mod:`cosim.robot.view` (the robot from above) are the modules of :mod:`cosim` that import
matplotlib.  It uses
the Agg canvas directly (no pyplot), so it never touches a display and
leaves no global figure state behind.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cosim.io.files import atomic_write
from cosim.io.results import read_dataset

__all__ = ["plot_dataset", "main_plot", "plot_traces"]

MAX_OTHER_PANELS = 8
_PLOT_KINDS = ("state", "algebraic", "output")
_DPI = 120


def _label(var) -> str:
    long_name = str(var.attrs.get("long_name", "") or "")
    component = str(var.attrs.get("component", "") or "")
    if long_name and component:
        return f"{component}: {long_name}"
    return long_name or str(var.name)


def _is_float(var) -> bool:
    return np.issubdtype(var.dtype, np.floating)


def _constant(var) -> bool:
    values = np.asarray(var.values, dtype=float)
    return values.size == 0 or bool(np.all(values == values.flat[0]))


def _select(ds, variables: Sequence[str] | None):
    """Return (pressure_names, pressure_is_gauge, other_names, mode_names, n_skipped)."""
    if variables is None:
        names = [n for n in ds.data_vars if "time" in ds[n].dims and ds[n].ndim == 1]
    else:
        missing = [n for n in variables if n not in ds.data_vars]
        if missing:
            raise KeyError(f"variables not in dataset: {', '.join(missing)}")
        names = list(variables)

    def units(n):
        return str(ds[n].attrs.get("units", ""))

    gauge = [n for n in names if n.endswith(".gauge_pressure") and _is_float(ds[n])]
    pa = [n for n in names if units(n) == "Pa" and _is_float(ds[n])]
    pressure, is_gauge = (gauge, True) if gauge else (pa, False)

    modes = [n for n in names if ds[n].attrs.get("kind") == "mode"]
    others = [
        n for n in names
        if n not in pa and n not in gauge and n not in modes
        and _is_float(ds[n]) and ds[n].attrs.get("kind", "output") in _PLOT_KINDS
        and (variables is not None or not _constant(ds[n]))   # a flat line says nothing
    ]
    skipped = max(0, len(others) - MAX_OTHER_PANELS)
    return pressure, is_gauge, others[:MAX_OTHER_PANELS], modes, skipped


def _save_atomic(fig: Figure, png_path: Path) -> Path:
    FigureCanvasAgg(fig)
    return atomic_write(png_path, lambda tmp: fig.savefig(tmp, format="png", dpi=_DPI))


def plot_dataset(ds, png_path, variables: Sequence[str] | None = None,
                 title: str | None = None) -> Path:
    """Plot a results dataset to ``png_path`` and return the path.

    Top panel: pressures in kPa (gauge if ``*.gauge_pressure`` exist,
    otherwise absolute ``Pa`` variables), with event times as faint vertical
    lines.  Then one panel per other float state/algebraic/output variable
    (at most 8, dataset order) and a thin step panel for mode variables.
    """
    png_path = Path(png_path)
    pressure, is_gauge, others, modes, skipped = _select(ds, variables)
    t = np.asarray(ds["time"].values, dtype=float) if "time" in ds.variables else None

    panels = _panels(pressure, others, modes)
    height = 1.0 + sum(1.8 * r for _, _, r in panels)
    fig = Figure(figsize=(10.0, min(height, 24.0)), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False,
                        gridspec_kw={"height_ratios": [r for _, _, r in panels]})[:, 0]
    for ax, (kind, payload, _) in zip(axes, panels):
        _draw_panel(ax, kind, payload, ds, t, is_gauge)
        ax.grid(True, alpha=0.3)
    for te in _event_times(ds):
        axes[0].axvline(te, color="0.5", alpha=0.3, linewidth=0.8, zorder=0)

    if skipped:
        fig.text(0.995, 0.005, f"({skipped} more variables not shown)",
                 ha="right", va="bottom", fontsize="x-small", color="0.4")
    axes[-1].set_xlabel("time [s]")
    fig_title = title if title is not None else ds.attrs.get("scene_name")
    if fig_title:
        fig.suptitle(str(fig_title))
    try:
        return _save_atomic(fig, png_path)
    finally:
        fig.clear()


def _panels(pressure, others, modes) -> list[tuple[str, object, float]]:
    """The panel layout: (kind, payload, height ratio) from the top."""
    panels: list[tuple[str, object, float]] = []
    if pressure:
        panels.append(("pressure", pressure, 2.0))
    panels.extend(("other", n, 1.0) for n in others)
    if modes:
        panels.append(("mode", modes, 0.6))
    if not panels:
        panels.append(("empty", None, 1.0))
    return panels


def _event_times(ds) -> list[float]:
    """The dataset's finite event times (none without an ``event_time`` variable)."""
    if "event_time" not in ds.variables:
        return []
    return [float(x) for x in np.asarray(ds["event_time"].values).ravel() if np.isfinite(x)]


def _draw_panel(ax, kind: str, payload, ds, t, is_gauge: bool) -> None:
    """Draw one panel of :func:`plot_dataset` (its kind and payload from :func:`_panels`)."""
    if kind == "pressure":
        for n in payload:
            ax.plot(t, np.asarray(ds[n].values, dtype=float) / 1e3, label=_label(ds[n]))
        ax.set_ylabel("gauge pressure [kPa]" if is_gauge
                      else "pressure [kPa, absolute]")
        ax.legend(loc="best", fontsize="small")
    elif kind == "other":
        var = ds[payload]
        ax.plot(t, np.asarray(var.values, dtype=float))
        ax.set_ylabel(f"{payload} [{var.attrs.get('units', '')}]", fontsize="small")
    elif kind == "mode":
        _draw_modes(ax, payload, ds, t)
    else:
        ax.text(0.5, 0.5, "no variables to plot", ha="center", va="center",
                transform=ax.transAxes)


def _draw_modes(ax, names, ds, t) -> None:
    """Mode variables as steps; their flag meanings label the axis when all share them."""
    meanings = None
    for n in names:
        ax.step(t, np.asarray(ds[n].values), where="post", label=n)
        fm = str(ds[n].attrs.get("flag_meanings", ""))
        meanings = fm.split() if meanings is None else (
            meanings if meanings == fm.split() else [])
    if meanings:
        ax.set_yticks(range(len(meanings)), meanings, fontsize="small")
    ax.set_ylabel("mode", fontsize="small")
    ax.legend(loc="best", fontsize="x-small")


def main_plot(nc_path, png_path=None) -> Path:
    """CLI helper for ``cosim plot OUT.nc``: read the file, write OUT.png."""
    nc_path = Path(nc_path)
    png_path = nc_path.with_suffix(".png") if png_path is None else Path(png_path)
    ds = read_dataset(nc_path)
    return plot_dataset(ds, png_path, title=ds.attrs.get("scene_name") or nc_path.name)


def plot_traces(traces: dict, png_path, *, ylabel: str, scale: float = 1.0, title: str | None = None,
                hlines: dict | None = None, zoom: tuple[float, float] | None = None,
                xlabel: str = "time [s]") -> Path:
    """Overlay several (time, values) traces: the whole run on top and, if ``zoom`` is given,
    the interval (t0, t1) below. ``scale`` multiplies the values (e.g. 1e-3 for Pa -> kPa)."""
    fig = Figure(figsize=(10, 6.5 if zoom else 3.8), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2 if zoom else 1, 1, squeeze=False)[:, 0]
    for ax, window in zip(axes, [None, zoom] if zoom else [None]):
        for label, (t, y) in traces.items():
            t = np.asarray(t)
            sel = slice(None) if window is None else (t >= window[0]) & (t <= window[1])
            ax.plot(t[sel], np.asarray(y)[sel] * scale, label=label, lw=1.2)
        for name, value in (hlines or {}).items():
            ax.axhline(value, color="0.5", lw=0.8, ls="--")
            ax.annotate(name, (1.0, value), xycoords=("axes fraction", "data"), fontsize=8,
                        ha="left", va="center", color="0.4")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel(xlabel)
    if title:
        axes[0].set_title(title, fontsize=10)
    return _save_atomic(fig, Path(png_path))

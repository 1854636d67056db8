"""Plots of a results dataset: a run's time series or a sweep's metrics (Agg canvas, no screen).

The figure's format follows its file's suffix (:data:`FIGURE_FORMATS`); any other suffix is
refused before anything is drawn.  The panels follow what the dataset is:

* a robot (a ``planar_gait`` in the run's scene): pressure over the run and over its last few
  valve cycles, extension, heading, module temperatures, light, each component's modes (with
  their flag names) and the centre's path from above;
* any other run: pressures, then the other varying variables (cumulative masses left out) and
  each component's modes;
* a sweep (written by ``cosim sweep``): each metric as a curve over a one-axis sweep or as a map
  over a two-axis one.

``variables`` (globs such as ``"gait.*"``) picks the variables instead and ``window`` a time
interval.  Events are one rug of ticks on the top panel, however many there are.

A line never needs more points than the figure has pixels: each variable is read from the file a
chunk of rows at a time (a lazily opened file is never loaded whole) and reduced to the first,
last, smallest and largest sample of each of ``buckets`` equal time intervals (:func:`decimate`).
The extremes of every interval are kept, so the envelope of fast cycles, the axis limits and the
steps of the modes are those of the full-resolution figure.

This and :mod:`cosim.robot.view` are the modules of :mod:`cosim` that import matplotlib.  They use
the Agg canvas and the Figure API directly (no pyplot), so they never touch a display and leave no
global figure state behind.
"""

from __future__ import annotations

import fnmatch
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cosim.core.errors import CosimError
from cosim.io.files import atomic_write
from cosim.io.results import read_dataset

__all__ = ["FIGURE_FORMATS", "PlotError", "SelectionError", "figure_format", "select_variables", "time_window",
           "robot_gait", "is_sweep", "build_figure", "sweep_figure", "save_figure", "plot_dataset", "main_plot",
           "plot_traces", "decimate", "Columns", "BUCKETS"]

#: figure formats written, by file suffix
FIGURE_FORMATS = ("png", "svg", "pdf")
MAX_OTHER_PANELS = 8
ZOOM_CYCLES = 3          # valve cycles in the robot's pressure zoom
_PLOT_KINDS = ("state", "algebraic", "output")
_GAIT_TYPE = "planar_gait"
_DPI = 120
_ZERO_CELSIUS = 273.15   # K
#: time intervals a line is reduced to (about the widest figure's width in pixels: 13 in at 120 dpi)
BUCKETS = 1600
_CHUNK_ROWS = 1 << 17    # rows read from the file at a time (1 MB of float64)


class PlotError(CosimError, ValueError):
    """A figure that cannot be drawn: an unknown format, a dataset of no known kind, an empty window."""


class SelectionError(PlotError, KeyError):
    """Variable globs that match nothing."""

    __str__ = Exception.__str__   # the message as written (KeyError would quote it)


@dataclass(frozen=True)
class Panel:
    """One time panel: variables drawn as lines (``scale`` and ``offset`` convert to the label's
    unit), a component's modes as steps, or a zoom on the interval ``zoom``."""

    kind: str                     # "lines", "modes" or "empty"
    names: tuple[str, ...] = ()
    ylabel: str = ""
    height: float = 1.0
    scale: float = 1.0
    offset: float = 0.0
    zoom: tuple[float, float] | None = None


# -- decimation -------------------------------------------------------------------------------------

def _bucket_ids(t: np.ndarray, buckets: int) -> np.ndarray:
    """The time interval of each sample: ``buckets`` equal intervals from t[0] to t[-1]."""
    span = float(t[-1] - t[0]) if t.size else 0.0
    if not (span > 0.0 and math.isfinite(span)):
        return np.zeros(t.size, dtype=np.int64)
    ids = np.floor((t - t[0]) * (buckets / span)).astype(np.int64)
    return np.clip(ids, 0, buckets - 1)


def _first_where(mask: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """The first index of each segment at which ``mask`` holds (segments without one: none)."""
    idx = np.flatnonzero(mask)
    _, first = np.unique(segment[idx], return_index=True)
    return idx[first]


def _kept(ids: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Sorted indices of the samples kept of ``y`` (one row per sample; a 2-D ``y`` keeps the union
    over its columns), ``ids`` the non-decreasing interval of each sample: in each interval its
    first and last sample, the first smallest and largest finite value and the first non-finite
    one (a gap in the line stays a gap)."""
    n = ids.size
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    segment = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, n]))
    picks = [starts, np.r_[starts[1:] - 1, n - 1]]
    for col in np.asarray(y, dtype=float).reshape(n, -1).T:
        finite = np.isfinite(col)
        low, high = np.where(finite, col, np.inf), np.where(finite, col, -np.inf)
        lo, hi = np.minimum.reduceat(low, starts), np.maximum.reduceat(high, starts)
        picks += [_first_where(finite & (low == lo[segment]), segment),
                  _first_where(finite & (high == hi[segment]), segment), _first_where(~finite, segment)]
    return np.unique(np.concatenate(picks))


def decimate(t, y, buckets: int = BUCKETS) -> np.ndarray:
    """Indices of the samples of ``y(t)`` a line of ``buckets`` pixels needs: of each of ``buckets``
    equal time intervals from t[0] to t[-1], its first and last sample and the first of its
    smallest and largest finite values (and its first non-finite one). A 2-D ``y`` (one row per
    sample) keeps the union over its columns, as a path drawn from two variables needs.

    The interval's extremes are kept, so the decimated line has the same envelope (and axis
    limits) as the full one; samples in between that draw on the same pixel column are dropped.
    """
    t = np.asarray(t, dtype=float)
    if not (isinstance(buckets, (int, np.integer)) and buckets >= 1):
        raise PlotError(f"buckets {buckets!r}: expected a positive integer")
    return _kept(_bucket_ids(t, int(buckets)), np.asarray(y, dtype=float).reshape(t.size, -1))


class Columns:
    """The time series a figure draws, read from ``ds`` (lazily opened or in memory) a chunk of rows
    at a time and decimated (:func:`decimate`) to ``buckets`` intervals of the time span or of a
    zoom's; ``buckets=None`` reads every sample. Only the time coordinate is held whole; what was
    read is remembered (it is a few thousand points a variable)."""

    def __init__(self, ds, buckets: int | None = BUCKETS):
        if buckets is not None and not (isinstance(buckets, (int, np.integer)) and buckets >= 1):
            raise PlotError(f"buckets {buckets!r}: expected a positive integer or None")
        self.ds = ds
        self.buckets = buckets
        self.time = np.asarray(ds["time"].values, dtype=float)
        self._read: dict = {}

    def _rows(self, zoom) -> tuple[int, int]:
        if zoom is None:
            return 0, self.time.size
        return (int(np.searchsorted(self.time, zoom[0], "left")),
                int(np.searchsorted(self.time, zoom[1], "right")))

    def _chunk(self, name: str, a: int, b: int) -> np.ndarray:
        return np.asarray(self.ds[name].isel(time=slice(a, b)).values, dtype=float)

    def read(self, names: Sequence[str], zoom: tuple[float, float] | None = None):
        """(time, {name: values}) of the samples kept for ``names`` together (the union of each
        one's), within the times ``zoom`` if given."""
        key = (tuple(names), zoom)
        if key not in self._read:
            self._read[key] = self._decimated(tuple(names), *self._rows(zoom))
        return self._read[key]

    def line(self, name: str, zoom: tuple[float, float] | None = None):
        """(time, values) of one variable, decimated on its own."""
        t, values = self.read((name,), zoom)
        return t, values[name]

    def _decimated(self, names, a: int, b: int):
        t = self.time[a:b]
        if self.buckets is None or t.size <= 4 * self.buckets:   # as many points as pixels: all of them
            return t, {n: self._chunk(n, a, b) for n in names}
        ids = _bucket_ids(t, self.buckets)
        rows, parts = [], {n: [] for n in names}
        for start in range(0, t.size, _CHUNK_ROWS):
            stop = min(start + _CHUNK_ROWS, t.size)
            chunk = {n: self._chunk(n, a + start, a + stop) for n in names}
            keep = _kept(ids[start:stop], np.column_stack([chunk[n] for n in names]))
            rows.append(start + keep)
            for n in names:
                parts[n].append(chunk[n][keep])
        return t[np.concatenate(rows)], {n: np.concatenate(parts[n]) for n in names}

    def constant(self, name: str) -> bool:
        """Whether the variable has one value throughout (its extremes are kept, so this is exact)."""
        values = self.line(name)[1]
        return values.size == 0 or bool(np.all(values == values[0]))

    def rises(self, name: str) -> np.ndarray:
        """Times at which the variable (a mode) steps up, every one: read in chunks, not decimated."""
        out, last = [], None
        for start in range(0, self.time.size, _CHUNK_ROWS):
            stop = min(start + _CHUNK_ROWS, self.time.size)
            values = self._chunk(name, start, stop)
            joined = values if last is None else np.r_[last, values]
            up = np.flatnonzero(np.diff(joined) > 0) + (start + (0 if last is None else -1) + 1)
            out.append(self.time[up])
            last = values[-1:] if values.size else last
        return np.concatenate(out) if out else np.zeros(0)


# -- what is asked ----------------------------------------------------------------------------------

def figure_format(path, accepted: Sequence[str] = FIGURE_FORMATS, what: str = "plot") -> str:
    """The format named by ``path``'s suffix (lower case, no dot); a :class:`PlotError` naming the
    suffix and the accepted ones if it is none of ``accepted``."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix in accepted:
        return suffix
    why = f"the suffix '.{suffix}' is not a format this writes" if suffix else "no suffix names its format"
    raise PlotError(f"cannot write the {what} to {path}: {why} (use {', '.join('.' + a for a in accepted)})")


def _time_names(ds) -> list[str]:
    return [n for n in ds.data_vars if ds[n].dims == ("time",)]


def select_variables(ds, patterns: Sequence[str], names: Sequence[str] | None = None) -> list[str]:
    """The variables (of ``names``, default every time series) matching any of the glob
    ``patterns``, in dataset order; a :class:`SelectionError` for a glob that matches none."""
    names = _time_names(ds) if names is None else list(names)
    unmatched = [p for p in patterns if not fnmatch.filter(names, p)]
    if unmatched:
        raise SelectionError(f"no variable matches {', '.join(repr(p) for p in unmatched)} "
                             f"(variables: {', '.join(names[:12])}{' ...' if len(names) > 12 else ''})")
    return [n for n in names if any(fnmatch.fnmatchcase(n, p) for p in patterns)]


def time_window(ds, window: tuple[float, float]):
    """The samples and events of ``ds`` with ``t0 <= time <= t1`` (lazily, if ``ds`` was opened
    lazily); a :class:`PlotError` for an empty or reversed window or one outside the data."""
    t0, t1 = (float(w) for w in window)
    if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
        raise PlotError(f"time window {t0:g} to {t1:g} s: expected two finite times T0 < T1")
    if "time" not in ds.variables:
        raise PlotError("a time window needs a time series (this dataset has no time)")
    t = np.asarray(ds["time"].values, dtype=float)
    inside = np.flatnonzero((t >= t0) & (t <= t1))
    if inside.size == 0:
        span = f"{t[0]:g} to {t[-1]:g} s" if t.size else "no samples"
        raise PlotError(f"time window {t0:g} to {t1:g} s holds no sample (the data covers {span})")
    ds = ds.isel(time=slice(int(inside[0]), int(inside[-1]) + 1))
    if "event_time" in ds.variables and "event" in ds.dims:
        te = np.asarray(ds["event_time"].values, dtype=float)
        ds = ds.isel(event=np.flatnonzero((te >= t0) & (te <= t1)))
    return ds


# -- what the dataset is ----------------------------------------------------------------------------

def robot_gait(ds) -> str | None:
    """The name of the run's planar gait (the robot's body on the ground), or None."""
    try:
        scene = json.loads(str(ds.attrs.get("scene_merged", "") or "{}"))
    except ValueError:
        return None
    components = scene.get("components") if isinstance(scene, dict) else None
    if not isinstance(components, dict):
        return None
    gaits = sorted(n for n, c in components.items() if isinstance(c, dict) and c.get("type") == _GAIT_TYPE)
    return gaits[0] if gaits else None


def is_sweep(ds) -> bool:
    """Whether ``ds`` is a sweep's results (cases over axes) rather than one run's time series."""
    return "time" not in ds.dims and ("sweep_name" in ds.attrs or "metrics" in ds.attrs)


def _label(var) -> str:
    long_name = str(var.attrs.get("long_name", "") or "")
    component = str(var.attrs.get("component", "") or "")
    if long_name and component:
        return f"{component}: {long_name}"
    return long_name or str(var.name)


def _units(ds, name) -> str:
    return str(ds[name].attrs.get("units", ""))


def _is_float(var) -> bool:
    return np.issubdtype(var.dtype, np.floating)


def _pressures(ds, names) -> tuple[list[str], bool]:
    """The gauge pressures among ``names`` if any (True), else the absolute ones in Pa (False)."""
    gauge = [n for n in names if n.endswith(".gauge_pressure") and _is_float(ds[n])]
    if gauge:
        return gauge, True
    return [n for n in names if _units(ds, n) == "Pa" and _is_float(ds[n])], False


def _pressure_panel(ds, names, zoom=None) -> list[Panel]:
    pressure, gauge = _pressures(ds, names)
    if not pressure:
        return []
    label = "gauge pressure [kPa]" if gauge else "pressure [kPa, absolute]"
    return [Panel("lines", tuple(pressure), label, 2.0 if zoom is None else 1.5, 1e-3, zoom=zoom)]


def _mode_panels(ds, names) -> list[Panel]:
    """One step panel per component with modes among ``names``."""
    modes = [n for n in names if ds[n].attrs.get("kind") == "mode"]
    by_component: dict[str, list[str]] = {}
    for n in modes:
        by_component.setdefault(str(ds[n].attrs.get("component", "") or n.split(".")[0]), []).append(n)
    return [Panel("modes", tuple(group), f"{component} mode", 0.4 + 0.3 * len(group))
            for component, group in by_component.items()]


# -- the panels -------------------------------------------------------------------------------------

def _selected_panels(ds, names) -> list[Panel]:
    """Panels of the variables asked for: pressures together, one panel per other float variable."""
    pressure = _pressure_panel(ds, names)
    drawn = set(pressure[0].names) if pressure else set()
    others = [Panel("lines", (n,), f"{n} [{_units(ds, n)}]") for n in names
              if n not in drawn and _is_float(ds[n]) and ds[n].attrs.get("kind") != "mode"]
    return pressure + others + _mode_panels(ds, names)


def _default_panels(ds, cols: Columns) -> tuple[list[Panel], int]:
    """Pressures, the other varying variables but cumulative masses (at most 8), the modes; and
    how many were left out."""
    names = _time_names(ds)
    pressure = _pressure_panel(ds, names)
    drawn = set(pressure[0].names) if pressure else set()
    _, gauge = _pressures(ds, names)
    others = [n for n in names
              if n not in drawn and not (gauge and _units(ds, n) == "Pa") and _is_float(ds[n])
              and ds[n].attrs.get("kind", "output") in _PLOT_KINDS and _units(ds, n) != "kg"
              and not cols.constant(n)]
    panels = pressure + [Panel("lines", (n,), f"{n} [{_units(ds, n)}]") for n in others[:MAX_OTHER_PANELS]]
    return panels + _mode_panels(ds, names), max(0, len(others) - MAX_OTHER_PANELS)


def _cycle_zoom(ds, names, cols: Columns) -> tuple[float, float] | None:
    """The last :data:`ZOOM_CYCLES` cycles of the mode that switches most (the valve's), if the run
    has more than that."""
    best = np.zeros(0)
    for n in names:
        if ds[n].attrs.get("kind") == "mode":
            rising = cols.rises(n)
            best = rising if rising.size > best.size else best
    if best.size <= ZOOM_CYCLES:
        return None
    return float(best[-ZOOM_CYCLES - 1]), float(best[-1])


def _robot_panels(ds, gait: str, cols: Columns) -> list[Panel]:
    """Pressure (with a zoom on its last cycles), extension, heading, module temperatures, light
    and each component's modes."""
    names = _time_names(ds)
    floats = [n for n in names if _is_float(ds[n])]
    zoom = _cycle_zoom(ds, names, cols)
    panels = _pressure_panel(ds, floats) + (_pressure_panel(ds, floats, zoom) if zoom else [])
    extension = [n for n in floats if n.endswith(".extension")]
    if extension:
        panels.append(Panel("lines", tuple(extension), "extension [-]"))
    heading = next((f"{gait}.{k}" for k in ("mean_heading", "heading") if f"{gait}.{k}" in ds.data_vars), None)
    if heading:
        panels.append(Panel("lines", (heading,), "heading [deg]", scale=180.0 / math.pi))
    temperatures = [n for n in floats if _units(ds, n) == "K" and ds[n].attrs.get("kind") == "state"]
    if temperatures:
        panels.append(Panel("lines", tuple(temperatures), "temperature [degC]", offset=-_ZERO_CELSIUS))
    light = [n for n in floats if _units(ds, n) == "W/m^2" and not cols.constant(n)]
    if light:
        panels.append(Panel("lines", tuple(light), "irradiance [W/m^2]"))
    return panels + _mode_panels(ds, names)


# -- drawing ----------------------------------------------------------------------------------------

def _draw_lines(ax, panel: Panel, ds, cols: Columns) -> None:
    for n in panel.names:
        t, values = cols.line(n, panel.zoom)   # a zoom reads only its window
        ax.plot(t, values * panel.scale + panel.offset, label=_label(ds[n]) if len(panel.names) > 1 else None)
    ax.set_ylabel(panel.ylabel, fontsize="small")
    if panel.zoom is not None:
        ax.set_title(f"last {ZOOM_CYCLES} cycles ({panel.zoom[0]:.4g} to {panel.zoom[1]:.4g} s)",
                     fontsize="small", loc="left")
    if len(panel.names) > 1:
        ax.legend(loc="best", fontsize="x-small")


def _draw_modes(ax, panel: Panel, ds, cols: Columns) -> None:
    """Each mode in its own lane of steps, its ticks named by its flag meanings."""
    ticks, labels, base = [], [], 0.0
    for n in panel.names:
        t, values = cols.line(n)
        meanings = str(ds[n].attrs.get("flag_meanings", "")).split()
        flags = np.asarray(ds[n].attrs.get("flag_values", np.arange(len(meanings))), dtype=float).ravel()
        if len(flags) != len(meanings) or not meanings:
            flags = np.unique(values[np.isfinite(values)])
            meanings = [f"{v:g}" for v in flags]
        lane = np.searchsorted(np.sort(flags), values)   # the flags' rank: evenly spaced whatever their values
        ax.step(t, base + lane, where="post", lw=1.0)
        short = n.split(".", 1)[-1] if len(panel.names) > 1 else ""
        ticks.extend(base + np.arange(len(flags)))
        labels.extend(f"{short} {m}".strip() for _, m in sorted(zip(flags, meanings)))
        base += len(flags) + 0.5
    ax.set_yticks(ticks, labels, fontsize="x-small")
    ax.set_ylim(-0.4, max(base - 0.1, 0.6))
    ax.set_ylabel(panel.ylabel, fontsize="small")


def _event_rug(ax, ds) -> None:
    """Every event time as one tick at the foot of ``ax``: one artist, however many events."""
    if "event_time" not in ds.variables:
        return
    te = np.asarray(ds["event_time"].values, dtype=float).ravel()
    te = te[np.isfinite(te)]
    if te.size:
        ax.vlines(te, 0.0, 0.06, transform=ax.get_xaxis_transform(), color="0.35", lw=0.6,
                  label=f"{te.size} events")


def _draw_path(ax, cols: Columns, gait: str) -> None:
    """The robot's centre seen from above, in cm (decimated in x and y together: the path's extent
    is kept)."""
    _, xy = cols.read((f"{gait}.centre_x", f"{gait}.centre_y"))
    x, y = xy[f"{gait}.centre_x"] * 100.0, xy[f"{gait}.centre_y"] * 100.0
    ax.plot(x, y, color="k", lw=1.0)
    ax.plot(x[:1], y[:1], "o", color="0.5", label="start")
    ax.plot(x[-1:], y[-1:], "o", color="tab:orange", label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x [cm]", ylabel="y [cm]", title="centre's path")
    ax.legend(loc="best", fontsize="x-small")
    ax.grid(True, alpha=0.3)


def _time_figure(ds, cols: Columns, panels: list[Panel], path_of: str | None, title, note: str) -> Figure:
    """The panels stacked over a shared time axis; the path (if ``path_of``) in a column beside."""
    panels = panels or [Panel("empty")]
    height = min(1.0 + sum(1.6 * p.height for p in panels), 24.0)
    fig = Figure(figsize=(13.0 if path_of else 10.0, height), layout="constrained")
    grid = fig.add_gridspec(len(panels), 2 if path_of else 1, height_ratios=[p.height for p in panels],
                            **({"width_ratios": [2.6, 1.0]} if path_of else {}))
    axes, first = [], None
    for i, panel in enumerate(panels):
        ax = fig.add_subplot(grid[i, 0], sharex=first if panel.zoom is None else None)
        first = ax if first is None and panel.zoom is None else first
        if panel.kind == "lines":
            _draw_lines(ax, panel, ds, cols)
        elif panel.kind == "modes":
            _draw_modes(ax, panel, ds, cols)
        else:
            ax.text(0.5, 0.5, "no variables to plot", ha="center", va="center", transform=ax.transAxes)
        ax.grid(True, alpha=0.3)
        axes.append(ax)
    _event_rug(axes[0], ds)
    axes[-1].set_xlabel("time [s]")
    if path_of:
        _draw_path(fig.add_subplot(grid[: max(1, min(len(panels), 3)), 1]), cols, path_of)
    if note:
        fig.text(0.995, 0.005, note, ha="right", va="bottom", fontsize="x-small", color="0.4")
    if title:
        fig.suptitle(str(title))
    return fig


# -- sweeps -----------------------------------------------------------------------------------------

def _sweep_metrics(ds, variables) -> list[str]:
    numeric = [n for n in ds.data_vars if np.issubdtype(ds[n].dtype, np.number)]
    if variables:
        return select_variables(ds, variables, numeric)
    listed = str(ds.attrs.get("metrics", "")).split()
    return [n for n in listed if n in numeric]


def _axis(ds, dim: str) -> tuple[np.ndarray, str, list[str] | None]:
    """Positions along ``dim``, its label and tick labels (None when the positions are the values):
    the dimension's own numbers, else the first numeric key zipped or drawn along it, else indices."""
    candidates = [dim] + [c for c in ds.coords if c != dim and ds[c].dims == (dim,)]
    for c in candidates:
        if c in ds.coords and np.issubdtype(ds[c].dtype, np.number) and not (c == dim and len(candidates) > 1):
            unit = str(ds[c].attrs.get("units", ""))
            return np.asarray(ds[c].values, dtype=float), f"{c} [{unit}]" if unit else c, None
    labels = [str(v) for v in ds[dim].values] if dim in ds.coords else None
    return np.arange(ds.sizes[dim], dtype=float), dim, labels


def _sweep_dims(ds, metrics) -> list[str]:
    dims = [d for d in ds[metrics[0]].dims if ds.sizes[d] > 1]
    if len(dims) not in (1, 2):
        name = ds.attrs.get("sweep_name", "")
        raise PlotError(f"cannot plot the sweep{f' {name!r}' if name else ''}: its metrics vary over {len(dims)} "
                        f"dimensions ({', '.join(dims) or 'none'}); curves need one and maps two")
    return dims


def _draw_curve(ax, ds, name, dim) -> None:
    x, xlabel, ticks = _axis(ds, dim)
    y = np.asarray(ds[name].squeeze().values, dtype=float)
    order = np.argsort(x, kind="stable")
    ax.plot(x[order], y[order], "o" if dim == "sample" else "o-", ms=3.5)
    if ticks is not None:
        ax.set_xticks(x, ticks, fontsize="x-small", rotation=30)
    ax.set(xlabel=xlabel, ylabel=f"[{_units(ds, name)}]", title=name)
    ax.grid(True, alpha=0.3)


def _draw_map(fig, ax, ds, name, dims) -> None:
    """The metric over two sweep axes, one cell per case (by index: grids need not be regular)."""
    (ys, ylabel, _), (xs, xlabel, _) = _axis(ds, dims[0]), _axis(ds, dims[1])
    z = np.ma.masked_invalid(np.asarray(ds[name].squeeze().transpose(*dims).values, dtype=float))
    mesh = ax.pcolormesh(np.arange(xs.size), np.arange(ys.size), z, shading="nearest", cmap="viridis")
    ax.set_xticks(np.arange(xs.size), [f"{v:.3g}" for v in xs], fontsize="x-small", rotation=30)
    ax.set_yticks(np.arange(ys.size), [f"{v:.3g}" for v in ys], fontsize="x-small")
    ax.set(xlabel=xlabel, ylabel=ylabel, title=name)
    fig.colorbar(mesh, ax=ax, label=f"[{_units(ds, name)}]")


def sweep_figure(ds, variables: Sequence[str] | None = None, title: str | None = None) -> Figure:
    """A sweep's metrics (or the numeric ``variables`` matching the globs): one curve per metric
    over a one-axis sweep, one map per metric over a two-axis one; a :class:`PlotError` otherwise."""
    metrics = _sweep_metrics(ds, variables)
    if not metrics:
        raise PlotError("the sweep has no metric to plot (give --vars to choose its variables)")
    dims = _sweep_dims(ds, metrics)
    metrics = [m for m in metrics if [d for d in ds[m].dims if ds.sizes[d] > 1] == dims]
    cols = min(3, len(metrics))
    rows = math.ceil(len(metrics) / cols)
    fig = Figure(figsize=(4.2 * cols, 3.4 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, name in zip(axes, metrics):
        if len(dims) == 1:
            _draw_curve(ax, ds, name, dims[0])
        else:
            _draw_map(fig, ax, ds, name, dims)
    for ax in axes[len(metrics):]:
        fig.delaxes(ax)
    fig.suptitle(str(title or ds.attrs.get("title") or "sweep"))
    return fig


# -- the entry points -------------------------------------------------------------------------------

def build_figure(ds, variables: Sequence[str] | None = None, title: str | None = None,
                 window: tuple[float, float] | None = None, buckets: int | None = BUCKETS) -> Figure:
    """The figure of a results dataset (see the module docstring) without writing it.

    Parameters
    ----------
    ds : xarray.Dataset
        A run's results (as read by :func:`cosim.io.results.read_dataset` or ``open_results``) or
        a sweep's.
    variables : sequence of str, optional
        Globs on variable names (``"gait.*"``); default: the panels chosen for the dataset.
    title : str, optional
        Default: the scene's name.
    window : (float, float), optional
        Only the times ``t0 <= t <= t1`` [s].
    buckets : int or None, optional
        Each line is reduced to the extremes of this many equal time intervals (:func:`decimate`;
        a zoom panel: of its own span); None draws every sample.
    """
    if is_sweep(ds):
        if window is not None:
            raise PlotError("a sweep result has no time: --window applies to a run's results")
        return sweep_figure(ds, variables, title)
    if "time" not in ds.dims:
        raise PlotError("neither a run's time series nor a sweep's metrics: expected a file written by "
                        "'cosim run' or 'cosim sweep'")
    if window is not None:
        ds = time_window(ds, window)
    title = title if title is not None else ds.attrs.get("scene_name")
    gait = robot_gait(ds)
    cols = Columns(ds, buckets)
    if variables is not None:
        return _time_figure(ds, cols, _selected_panels(ds, select_variables(ds, variables)), None, title, "")
    if gait is not None and f"{gait}.centre_x" in ds.data_vars and f"{gait}.centre_y" in ds.data_vars:
        return _time_figure(ds, cols, _robot_panels(ds, gait, cols), gait, title, "")
    panels, skipped = _default_panels(ds, cols)
    note = f"({skipped} more variables not shown: choose with --vars)" if skipped else ""
    return _time_figure(ds, cols, panels, None, title, note)


def save_figure(fig: Figure, path, dpi: int = _DPI) -> Path:
    """Write ``fig`` atomically in the format its suffix names (:func:`figure_format`)."""
    path = Path(path)
    fmt = figure_format(path)
    FigureCanvasAgg(fig)
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))
    finally:
        fig.clear()


def plot_dataset(ds, path, variables: Sequence[str] | None = None, title: str | None = None,
                 window: tuple[float, float] | None = None, buckets: int | None = BUCKETS) -> Path:
    """Draw :func:`build_figure` to ``path`` (png, svg or pdf, by its suffix) and return the path.
    The format is checked before anything is drawn."""
    figure_format(path)
    return save_figure(build_figure(ds, variables, title, window, buckets), path)


def main_plot(nc_path, png_path=None) -> Path:
    """``cosim plot OUT.nc`` without options: read the file, write OUT.png (or ``png_path``)."""
    nc_path = Path(nc_path)
    png_path = nc_path.with_suffix(".png") if png_path is None else Path(png_path)
    figure_format(png_path)
    ds = read_dataset(nc_path)
    return plot_dataset(ds, png_path, title=ds.attrs.get("scene_name") or nc_path.name)


def plot_traces(traces: dict, png_path, *, ylabel: str, scale: float = 1.0, title: str | None = None,
                hlines: dict | None = None, zoom: tuple[float, float] | None = None,
                xlabel: str = "time [s]") -> Path:
    """Overlay several (time, values) traces: the whole run on top and, if ``zoom`` is given,
    the interval (t0, t1) below. ``scale`` multiplies the values (e.g. 1e-3 for Pa -> kPa).
    The format follows ``png_path``'s suffix (png, svg or pdf)."""
    figure_format(png_path)
    fig = Figure(figsize=(10, 6.5 if zoom else 3.8), constrained_layout=True)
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
    return save_figure(fig, Path(png_path))

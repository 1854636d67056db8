"""The robot seen from above: its outline, its path and its world, as a figure and as a GIF.

A results file of a scene with a ``planar_gait`` component (components/gait.py) records the rear
end's pose (``gait.x``, ``gait.y``, ``gait.heading``) and the arc's front and midpoint. The body's
length L and bending alpha are the gait's *inputs*, which are not recorded themselves: they are
read from the variables the scene connects to them (``scene_merged`` attribute: the
``[[connections]]`` into ``<gait>.length`` and ``<gait>.bending``, e.g. ``actuator.length`` and
``body.bending``), or are the inputs' defaults when unconnected. Nothing here names a component:
the gait is found by its type (the first ``planar_gait`` in name order), the body by its type too.

Outline. The body's centre line is the gait's own arc (``components.gait.arc_point``, the formula
the DAE uses: no second copy of the geometry) sampled at ``OUTLINE_POINTS`` arc fractions from the
rear (0) to the front (1); the outline is that arc offset by +-width/2 to the left and right. The
width is the ``kirigami_body``'s n_width x square_side (the body whose bending feeds the gait, else
the scene's first ``kirigami_body``), else ``DEFAULT_WIDTH``.

World. A ``stimuli`` component (components/environment.py) is drawn from its recorded parameters
(the ``parameters`` attribute, SI, the loader's defaults filled in): lamps as a star at their floor
position with a wedge of their beam (half-intensity half-angle) towards their target point, heat
sources as a dashed disc of their field radius R, water (blue) and solvent (purple) regions as
their discs. An entry is *on* as its recorded mode says (``stimuli.lamp_0``, ...), or, when the
mode was not recorded, inside its [on, off) window. On: filled; off: outline only. Stimuli
farther than ``FAR_FACTOR`` robot spans (at least ``FAR_MIN`` m) from the robot are left out of
the view and listed in a note instead.

Renderers (matplotlib's Agg canvas and Figure API, no pyplot state; files written atomically):

* :func:`trajectory_figure` -- the centre's path, the outline at the contracted pose of every k-th
  stroke cycle (cycles from the length's upward crossings of its mid-stroke value; k such that at
  most ``MAX_OUTLINES`` are drawn; a run of fewer than two cycles: every "nice" time interval
  instead), coloured by time, with heading arrows (mean heading psi + alpha/2 at the midpoint),
  the start and end outlines, the stimuli as they are at the end; equal axes in cm.
* :func:`animate` -- a GIF (matplotlib.animation.PillowWriter) of the crawl: frames at evenly
  spaced times, ``fps`` frames per second of GIF at ``speed`` simulated seconds per second, at
  most ``MAX_FRAMES`` frames (a longer run plays faster than asked: the returned info says how
  fast); each frame shows the recorded sample nearest its time (no interpolation), the path so
  far, a time stamp and the stimuli switching. GIF delays are whole centiseconds (fps 30 plays as
  1/0.03 s), and players treat delays under 20 ms as 100 ms, hence fps <= ``MAX_FPS``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon, Wedge
from PIL import Image

from cosim.components.gait import PlanarGait, arc_point
from cosim.core.errors import CosimError
from cosim.io.files import atomic_write
from cosim.io.plot import decimate, figure_format

__all__ = ["ViewError", "RobotTrack", "Stimulus", "robot_track", "centreline", "outline", "outline_indices",
           "frame_times", "trajectory_figure", "animate", "AnimationInfo", "DEFAULT_WIDTH", "MAX_FRAMES"]

DEFAULT_WIDTH = 0.04       # m: the bundled 4 x 10 mm kirigami body, when the scene has no kirigami_body
OUTLINE_POINTS = 41        # arc fractions sampled along the outline
MAX_OUTLINES = 12          # outlines drawn on the trajectory figure (besides start and end)
MAX_FRAMES = 300           # frames of an animation at most (a longer run plays faster)
MAX_FPS = 50.0             # GIF delays are centiseconds; players slow anything under 2 cs to 10 cs
FAR_FACTOR, FAR_MIN = 5.0, 0.5    # stimuli farther than max(FAR_FACTOR x robot span, FAR_MIN m) not in view
CM = 100.0                 # the figures are in cm
TRAJECTORY_SIZE, TRAJECTORY_DPI = (8.0, 6.5), 120
GIF_SIZE, GIF_DPI = (6.4, 4.8), 100          # 640 x 480 pixels
_GAIT_TYPE, _BODY_TYPE, _STIMULI_TYPE = "planar_gait", "kirigami_body", "stimuli"
_POSE = ("x", "y", "heading", "centre_x", "centre_y", "mean_heading", "front_x", "front_y")
_FAMILY_STYLE = {"lamp": ("gold", "lamp"), "heat": ("tab:red", "heat source"),
                 "water": ("tab:blue", "water"), "solvent": ("tab:purple", "solvent")}


class ViewError(CosimError):
    """A results file that cannot be drawn as a robot (says which file and what is missing)."""


@dataclass(frozen=True)
class Stimulus:
    """One lamp, heat source, water or solvent region at floor position (x, y) [m]."""
    family: str                      # "lamp" | "heat" | "water" | "solvent"
    index: int
    x: float
    y: float
    radius: float | None = None      # heat field radius / region radius [m]
    direction: float | None = None   # lamp: floor angle of its beam [rad] (None: aimed straight down)
    half_angle: float | None = None  # lamp: half-intensity half-angle [rad]
    reach: float | None = None       # lamp: floor distance to its target [m]
    active: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))   # on, per time sample

    @property
    def label(self) -> str:
        return f"{self.family} {self.index}"


@dataclass
class RobotTrack:
    """What the renderers draw: the pose and shape over time (SI), the width and the stimuli."""
    source: str
    scene: str
    gait: str
    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    length: np.ndarray
    bending: np.ndarray
    centre_x: np.ndarray
    centre_y: np.ndarray
    mean_heading: np.ndarray
    front_x: np.ndarray
    front_y: np.ndarray
    width: float
    width_from: str
    length_from: str
    bending_from: str
    stimuli: list[Stimulus]
    notes: list[str]

    def outline(self, i: int) -> np.ndarray:
        return outline(self.x[i], self.y[i], self.heading[i], self.length[i], self.bending[i], self.width)


# -- geometry --------------------------------------------------------------------------------------

def centreline(x, y, heading, length, bending, n: int = OUTLINE_POINTS, offset: float = 0.0) -> np.ndarray:
    """(n, 3) array of (px, py, tangent heading) along the body's arc from the rear end (row 0) to
    the front end (row n-1), ``offset`` [m] to the left: components.gait.arc_point on floats."""
    x, y, heading, length, bending, offset = map(float, (x, y, heading, length, bending, offset))
    return np.array([arc_point(x, y, heading, length, bending, float(s), offset) for s in np.linspace(0.0, 1.0, n)])


def outline(x, y, heading, length, bending, width, n: int = OUTLINE_POINTS) -> np.ndarray:
    """Closed outline (2n, 2) of a body of ``width``: the left edge rear -> front, then the right
    edge front -> rear."""
    left = centreline(x, y, heading, length, bending, n, 0.5 * float(width))[:, :2]
    right = centreline(x, y, heading, length, bending, n, -0.5 * float(width))[:, :2]
    return np.vstack([left, right[::-1]])


# -- reading a results file ------------------------------------------------------------------------

def _json_attr(ds, key, source):
    raw = ds.attrs.get(key)
    if raw is None:
        return None
    try:
        return json.loads(str(raw))
    except ValueError:
        raise ViewError(f"{source}: the '{key}' attribute is not valid JSON (expected a results file written by "
                        f"'cosim run')") from None


def _values(ds, name) -> np.ndarray:
    """A variable's values, read without keeping a copy in ``ds`` (a lazily opened file's columns
    would otherwise stay in memory as long as the dataset is open)."""
    var = ds[name]
    return np.asarray(var.isel({d: slice(None) for d in var.dims}).values)


def _series(ds, name, source, n, why):
    if name not in ds.variables:
        raise ViewError(f"{source}: no variable '{name}' ({why}); expected it recorded (check [experiment] "
                        f"record)")
    values = np.asarray(_values(ds, name), dtype=float)
    if values.shape != (n,):
        raise ViewError(f"{source}: '{name}' has shape {values.shape}, expected one value per time sample ({n})")
    return values


def _input_series(ds, connections, gait, name, source, n):
    """Values of the gait's input ``name`` over time: the variable connected to it, else its default."""
    target = f"{gait}.{name}"
    for item in connections:
        if isinstance(item, dict) and item.get("to") == target and isinstance(item.get("from"), str):
            src = item["from"]
            return _series(ds, src, source, n, f"connected to {target}"), src
    default = next(i.default for i in PlanarGait.inputs if i.name == name)
    return np.full(n, float(default)), f"the input's default {default:g}"


def _number(value, what, source):
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ViewError(f"{source}: {what} = {value!r} is not a number") from None
    if not math.isfinite(out):
        raise ViewError(f"{source}: {what} = {value!r} is not finite")
    return out


def _width(components, parameters, bending_from, source):
    bodies = sorted(n for n, c in components.items() if isinstance(c, dict) and c.get("type") == _BODY_TYPE)
    feeder = bending_from.split(".", 1)[0]
    body = feeder if feeder in bodies else (bodies[0] if bodies else None)
    if body is None:
        return DEFAULT_WIDTH, f"default {DEFAULT_WIDTH * CM:g} cm (no {_BODY_TYPE})"
    p = (parameters or {}).get(body)
    if not isinstance(p, dict) or "n_width" not in p or "square_side" not in p:
        return DEFAULT_WIDTH, f"default {DEFAULT_WIDTH * CM:g} cm (parameters of '{body}' not recorded)"
    count = _number(p["n_width"], f"{body}.n_width", source)
    side = _number(p["square_side"], f"{body}.square_side", source)
    if not (count > 0.0 and side > 0.0):
        raise ViewError(f"{source}: body '{body}' has n_width {count:g} and square_side {side:g} m; expected "
                        f"positive values (the width is their product)")
    return count * side, f"{body}: {count:g} x {side * 1e3:g} mm"


def _stimuli(ds, components, parameters, time, source, notes):
    out = []
    for name in sorted(n for n, c in components.items() if isinstance(c, dict) and c.get("type") == _STIMULI_TYPE):
        p = (parameters or {}).get(name)
        if not isinstance(p, dict):
            notes.append(f"stimuli '{name}' not drawn: its parameters are not recorded")
            continue

        def values(key, count, default=None):
            raw = p.get(key)
            if raw is None or (isinstance(raw, list) and not raw):
                return [default] * count
            if not isinstance(raw, list) or len(raw) != count:
                raise ViewError(f"{source}: {name}.{key} = {raw!r}: expected a list of {count} numbers")
            return [_number(v, f"{name}.{key}[{k}]", source) for k, v in enumerate(raw)]

        for family in ("lamp", "heat", "water", "solvent"):
            xs = p.get(f"{family}_x") or []
            if not isinstance(xs, list):
                raise ViewError(f"{source}: {name}.{family}_x = {xs!r}: expected a list of numbers")
            count = len(xs)
            if not count:
                continue
            x, y = values(f"{family}_x", count), values(f"{family}_y", count)
            on, off = values(f"{family}_on", count, 0.0), values(f"{family}_off", count, math.inf)
            radius = values("heat_radius" if family == "heat" else f"{family}_radius", count) \
                if family != "lamp" else [None] * count
            for k in range(count):
                mode = f"{name}.{family}_{k}"
                recorded = _values(ds, mode) if mode in ds.variables else None
                if recorded is not None and recorded.shape == time.shape:
                    active = recorded == 1          # components.environment.Switch.ON
                else:
                    active = (time >= on[k]) & (time < off[k])
                extra = {}
                if family == "lamp":
                    tx, ty = values("lamp_target_x", count, 0.0)[k], values("lamp_target_y", count, 0.0)[k]
                    half = values("lamp_half_angle", count, math.radians(30.0))[k]
                    reach = math.hypot(tx - x[k], ty - y[k])
                    extra = dict(direction=math.atan2(ty - y[k], tx - x[k]) if reach > 1e-9 else None,
                                 half_angle=half, reach=reach)
                out.append(Stimulus(family, k, x[k], y[k], radius=radius[k], active=active, **extra))
    return out


def robot_track(ds, source: str = "results") -> RobotTrack:
    """The robot of a results dataset (xarray, as read by cosim.io.results.read_dataset/open_results).
    Raises ViewError when the file does not describe a robot on a planar gait."""
    scene = _json_attr(ds, "scene_merged", source)
    if not isinstance(scene, dict):
        raise ViewError(f"{source}: no scene recorded (attribute 'scene_merged'); expected a results file written "
                        f"by 'cosim run'")
    components = scene.get("components")
    components = components if isinstance(components, dict) else {}
    connections = scene.get("connections")
    connections = connections if isinstance(connections, list) else []
    gaits = sorted(n for n, c in components.items() if isinstance(c, dict) and c.get("type") == _GAIT_TYPE)
    name = str(ds.attrs.get("scene_name", "") or "")
    if not gaits:
        raise ViewError(f"{source}: the scene{f' {name!r}' if name else ''} has no {_GAIT_TYPE} component "
                        f"(components: {', '.join(sorted(components)) or 'none'}); expected a robot on a planar gait")
    gait = gaits[0]
    if "time" not in ds.variables:
        raise ViewError(f"{source}: no 'time' coordinate; expected a results file written by 'cosim run'")
    time = np.asarray(_values(ds, "time"), dtype=float)
    n = time.size
    if n == 0:
        raise ViewError(f"{source}: no time samples recorded: nothing to draw")
    pose = {k: _series(ds, f"{gait}.{k}", source, n, f"the pose of the gait '{gait}'") for k in _POSE}
    length, length_from = _input_series(ds, connections, gait, "length", source, n)
    bending, bending_from = _input_series(ds, connections, gait, "bending", source, n)
    good = np.isfinite(time) & np.isfinite(length) & np.isfinite(bending)
    for v in pose.values():
        good &= np.isfinite(v)
    if not good.any():
        raise ViewError(f"{source}: no time sample has a finite pose of '{gait}'")
    notes = [] if good.all() else [f"{int((~good).sum())} samples with non-finite values left out"]
    if np.any(length[good] <= 0.0):
        i = int(np.argmax(length[good] <= 0.0))
        raise ViewError(f"{source}: body length {length[good][i]:g} m at t = {time[good][i]:g} s ({length_from}); "
                        f"expected a positive length")
    parameters = _json_attr(ds, "parameters", source)
    parameters = parameters if isinstance(parameters, dict) else None
    width, width_from = _width(components, parameters, bending_from, source)
    stimuli = _stimuli(ds, components, parameters, time, source, notes)
    keep = slice(None) if good.all() else good    # no copies of a long run's columns when all are finite
    stimuli = [replace(s, active=s.active[keep]) for s in stimuli]
    return RobotTrack(source=source, scene=name, gait=gait, time=time[keep], length=length[keep],
                      bending=bending[keep], **{k: v[keep] for k, v in pose.items()}, width=width,
                      width_from=width_from, length_from=length_from, bending_from=bending_from,
                      stimuli=stimuli, notes=notes)


# -- what to draw when ------------------------------------------------------------------------------

def _nice_step(span: float, count: int) -> float:
    raw = span / max(count, 1)
    base = 10.0 ** math.floor(math.log10(raw))
    return next(m * base for m in (1.0, 2.0, 5.0, 10.0) if m * base >= raw * (1 - 1e-12))


def outline_indices(track: RobotTrack, max_outlines: int = MAX_OUTLINES) -> tuple[list[int], str]:
    """Samples at which the trajectory figure draws the outline, and a caption. Stroke cycles are
    the intervals between the length's upward crossings of its mid-stroke value (the extension
    phase starting); each cycle is drawn at its contracted pose (shortest length). Fewer than two
    cycles: evenly spaced "nice" times."""
    L, t = track.length, track.time
    lo, hi = float(L.min()), float(L.max())
    if hi - lo > 1e-9 * hi:
        mid = 0.5 * (lo + hi)
        ups = np.flatnonzero((L[:-1] < mid) & (L[1:] >= mid)) + 1
        if len(ups) >= 3:
            cycles = [int(a + np.argmin(L[a:b])) for a, b in zip(ups[:-1], ups[1:])]
            k = math.ceil(len(cycles) / max_outlines)
            chosen = cycles[::k]
            every = "each" if k == 1 else f"every {k}th"
            return chosen, f"outline at the shortest length between {every} pair of the {len(ups)} stroke starts"
    span = float(t[-1] - t[0])
    if span <= 0.0:
        return [0], "one sample"
    step = _nice_step(span, max_outlines)
    marks = t[0] + step * np.arange(int(span // step) + 1)
    idx = sorted({int(np.argmin(np.abs(t - m))) for m in marks})
    return idx, f"outline every {step:g} s"


def frame_times(t0: float, t1: float, fps: float, speed: float, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Times of the animation frames: every speed/fps simulated seconds from t0 to t1 (the last frame
    at t1), at most ``max_frames`` (then evenly spaced over [t0, t1], so the run plays faster)."""
    span = t1 - t0
    if span <= 0.0:
        return np.array([t0])
    count = min(max_frames, int(math.floor(span / speed * fps + 1e-9)) + 1)
    return np.linspace(t0, t1, max(count, 2))


def _check_rate(fps, speed):
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and 1.0 <= fps <= MAX_FPS):
        raise ViewError(f"fps {fps!r}: expected a frame rate between 1 and {MAX_FPS:g} frames per second")
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0.0):
        raise ViewError(f"speed {speed!r}: expected a positive number of simulated seconds per second")


# -- drawing ----------------------------------------------------------------------------------------

def _robot_box(track: RobotTrack, indices) -> tuple[np.ndarray, np.ndarray]:
    pts = [np.column_stack([track.x, track.y]), np.column_stack([track.front_x, track.front_y])]
    pts += [track.outline(i) for i in indices]
    allp = np.vstack(pts)
    return allp.min(axis=0), allp.max(axis=0)


def _view(track: RobotTrack, indices):
    """Axis limits [m] (equal scales) covering the robot and the stimuli near it; the far ones."""
    lo, hi = _robot_box(track, indices)
    span = float(max(hi - lo)) + track.width
    centre = 0.5 * (lo + hi)
    far_limit = max(FAR_FACTOR * span, FAR_MIN)
    near, far = [], []
    for s in track.stimuli:
        (near if math.hypot(s.x - centre[0], s.y - centre[1]) <= far_limit else far).append(s)
    for s in near:
        r = min(s.radius or 0.0, far_limit)
        lo = np.minimum(lo, [s.x - r, s.y - r])
        hi = np.maximum(hi, [s.x + r, s.y + r])
    pad = 0.08 * float(max(hi - lo)) + track.width
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad), near, far, float(max(hi - lo))


def _stimulus_artists(ax, s: Stimulus, on: bool, span: float):
    """Draw one stimulus (cm); returns the artists whose look follows on/off."""
    colour, _ = _FAMILY_STYLE[s.family]
    x, y = s.x * CM, s.y * CM
    arts = []
    if s.family == "lamp":
        if s.direction is not None:
            r = CM * min(s.reach, 0.5 * span) if s.reach else CM * 0.5 * span
            w = Wedge((x, y), max(r, 1.0), math.degrees(s.direction - s.half_angle),
                      math.degrees(s.direction + s.half_angle), facecolor=colour, edgecolor="darkgoldenrod", lw=0.8,
                      zorder=1)
            ax.add_patch(w)
            arts.append(("wedge", w))
        (m,) = ax.plot([x], [y], marker="*", ms=16, mec="0.2", mew=0.8, ls="none", zorder=6)
        arts.append(("marker", m))
        ax.annotate(s.label, (x, y), xytext=(6, 6), textcoords="offset points", fontsize=7, color="0.3")
    else:
        c = Circle((x, y), CM * s.radius, facecolor=colour, edgecolor=colour, lw=1.0,
                   ls="--" if s.family == "heat" else "-", zorder=0)
        ax.add_patch(c)
        arts.append(("disc", c))
        if s.family == "heat":
            ax.plot([x], [y], marker="P", ms=8, color=colour, ls="none", zorder=6)
    _switch(arts, on, colour)
    return arts


def _switch(arts, on: bool, colour):
    for kind, a in arts:
        if kind == "marker":
            a.set_markerfacecolor(colour if on else "none")
        elif kind == "wedge":
            a.set_alpha(0.25 if on else 0.5)
            a.set_fill(on)
            a.set_linestyle("-" if on else ":")
        else:
            a.set_alpha(0.2 if on else 0.5)
            a.set_fill(on)


def _legend_handles(track: RobotTrack, near):
    handles = [Line2D([], [], color="k", lw=1.2, label="path of the centre"),
               Patch(facecolor="none", edgecolor="0.5", ls="--", label="start"),
               Patch(facecolor="tab:orange", alpha=0.5, edgecolor="tab:orange", label="end")]
    for fam in ("lamp", "heat", "water", "solvent"):
        if any(s.family == fam for s in near):
            colour, label = _FAMILY_STYLE[fam]
            if fam == "lamp":
                handles.append(Line2D([], [], marker="*", ms=12, mfc=colour, mec="0.2", ls="none",
                                      label="lamp (filled: on)"))
            else:
                handles.append(Patch(facecolor=colour, alpha=0.3, edgecolor=colour, label=f"{label} (filled: on)"))
    return handles


def _arrow(ax, track, i, colour, length_fraction=0.35):
    L = track.length[i]
    bx, by, h = track.centre_x[i], track.centre_y[i], track.mean_heading[i]
    tip = ((bx + length_fraction * L * math.cos(h)) * CM, (by + length_fraction * L * math.sin(h)) * CM)
    return ax.annotate("", xy=tip, xytext=(bx * CM, by * CM),
                       arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.0, shrinkA=0, shrinkB=0), zorder=5)


def _finish_axes(ax, xlim, ylim):
    ax.set_xlim(xlim[0] * CM, xlim[1] * CM)
    ax.set_ylim(ylim[0] * CM, ylim[1] * CM)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    ax.grid(True, alpha=0.3)


def _far_note(far):
    return "; ".join(f"{s.label} at ({s.x * CM:.3g}, {s.y * CM:.3g}) cm" for s in far[:4]) + \
        (f" and {len(far) - 4} more" if len(far) > 4 else "")


def trajectory_figure(ds, png, *, source: str | None = None, title: str | None = None) -> Path:
    """Draw the robot's trajectory (module docstring) to ``png`` (written atomically, in the format its
    suffix names: png, svg or pdf); returns the path."""
    fmt = figure_format(png, what="trajectory figure")
    track = robot_track(ds, source or str(png))
    indices, caption = outline_indices(track)
    last = len(track.time) - 1
    xlim, ylim, near, far, span = _view(track, sorted({0, last, *indices}))
    fig = Figure(figsize=TRAJECTORY_SIZE, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for s in near:
        _stimulus_artists(ax, s, bool(s.active[-1]), span)
    norm = Normalize(float(track.time[0]), float(track.time[-1]) if last else float(track.time[0]) + 1.0)
    cmap = fig.colorbar(ScalarMappable(norm=norm, cmap="viridis"), ax=ax, label="time [s]", shrink=0.8).cmap
    for i in indices:
        ax.add_patch(Polygon(track.outline(i) * CM, closed=True, facecolor="none", edgecolor=cmap(norm(track.time[i])),
                             lw=0.9, zorder=3))
        _arrow(ax, track, i, cmap(norm(track.time[i])))
    ax.add_patch(Polygon(track.outline(0) * CM, closed=True, facecolor="none", edgecolor="0.5", ls="--", lw=1.0,
                         zorder=3))
    ax.add_patch(Polygon(track.outline(last) * CM, closed=True, facecolor="tab:orange", alpha=0.5,
                         edgecolor="tab:orange", lw=1.2, zorder=4))
    _arrow(ax, track, last, "tab:orange")
    for xs, ys, style in ((track.centre_x, track.centre_y, dict(color="k", lw=1.2, zorder=4)),
                          (track.x, track.y, dict(color="0.6", lw=0.6, zorder=2)),
                          (track.front_x, track.front_y, dict(color="0.6", lw=0.6, ls=":", zorder=2))):
        drawn = decimate(track.time, np.column_stack([xs, ys]))   # the path's extent kept, a point per pixel
        ax.plot(xs[drawn] * CM, ys[drawn] * CM, **style)
    _finish_axes(ax, xlim, ylim)
    ax.legend(handles=_legend_handles(track, near), loc="best", fontsize="small")
    moved = math.hypot(track.centre_x[-1] - track.centre_x[0], track.centre_y[-1] - track.centre_y[0])
    duration = float(track.time[-1] - track.time[0])
    heading = math.degrees(track.mean_heading[-1] - track.mean_heading[0])
    fig.suptitle(title if title is not None else (track.scene or track.source))
    ax.set_title(f"centre moved {moved * CM:.3g} cm in {duration:.4g} s"
                 + (f" ({moved / duration * 1e3:.3g} mm/s)" if duration > 0 else "")
                 + f", heading turned {heading:+.3g} deg", fontsize="small")
    notes = [f"{caption}; width {track.width_from}",
             f"length from {track.length_from}; bending from {track.bending_from}"] + track.notes
    if far:
        notes.append(f"not in view: {_far_note(far)}")
    fig.supxlabel("\n".join(notes), fontsize="x-small", color="0.35")   # inside the constrained layout
    try:
        return atomic_write(Path(png), lambda tmp: fig.savefig(tmp, format=fmt, dpi=TRAJECTORY_DPI))
    finally:
        fig.clear()


@dataclass(frozen=True)
class AnimationInfo:
    path: Path
    frames: int
    fps: float
    speed: float        # simulated seconds per second of GIF, as played (>= the requested speed)
    size: tuple[int, int]


class _GifWriter(PillowWriter):
    """PillowWriter that keeps each frame as a palette image (a quarter of the memory of RGB) and
    names the format (the atomic temporary file has no .gif suffix)."""

    def grab_frame(self, **savefig_kwargs):
        super().grab_frame(**savefig_kwargs)
        self._frames[-1] = self._frames[-1].convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE)

    def finish(self):
        self._frames[0].save(self.outfile, format="GIF", save_all=True, append_images=self._frames[1:],
                             duration=int(1000 / self.fps), loop=0)


def animate(ds, gif, fps: float = 20.0, speed: float = 1.0, *, source: str | None = None,
            max_frames: int = MAX_FRAMES) -> AnimationInfo:
    """Write the crawl as a GIF (module docstring); returns what was written."""
    figure_format(gif, ("gif",), "animation")
    _check_rate(fps, speed)
    track = robot_track(ds, source or str(gif))
    t = track.time
    times = frame_times(float(t[0]), float(t[-1]), float(fps), float(speed), max_frames)
    samples = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    before = np.clip(samples - 1, 0, len(t) - 1)
    samples = np.where(np.abs(t[before] - times) <= np.abs(t[samples] - times), before, samples)
    xlim, ylim, near, far, span = _view(track, sorted(set(samples.tolist())))
    step = float(times[1] - times[0]) if len(times) > 1 else 1.0
    digits = min(6, max(0, math.ceil(-math.log10(step) - 1e-9)))

    fig = Figure(figsize=GIF_SIZE, dpi=GIF_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    switches = [(s, _stimulus_artists(ax, s, bool(s.active[samples[0]]), span)) for s in near]
    ax.plot(track.centre_x * CM, track.centre_y * CM, color="0.8", lw=0.8, zorder=2)
    (trail,) = ax.plot([], [], color="k", lw=1.2, zorder=4)
    body = Polygon(track.outline(samples[0]) * CM, closed=True, facecolor="tab:orange", alpha=0.6,
                   edgecolor="tab:orange", lw=1.2, zorder=4)
    ax.add_patch(body)
    arrow = _arrow(ax, track, samples[0], "k")
    stamp = ax.text(0.02, 0.97, "", transform=ax.transAxes, ha="left", va="top", fontsize=10, family="monospace",
                    bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.85))
    _finish_axes(ax, xlim, ylim)
    fig.suptitle(track.scene or track.source, fontsize=10)
    if far:
        fig.supxlabel(f"not in view: {_far_note(far)}", fontsize="x-small", color="0.35")
    fig.canvas.draw()
    fig.set_layout_engine(None)   # the first frame's layout for all (no jitter), and no layout pass per frame
    writer = _GifWriter(fps=fps)

    def write(tmp):
        with writer.saving(fig, tmp, dpi=GIF_DPI):
            for time, i in zip(times, samples):
                body.set_xy(track.outline(i) * CM)
                trail.set_data(track.centre_x[: i + 1] * CM, track.centre_y[: i + 1] * CM)
                L, h = track.length[i], track.mean_heading[i]
                arrow.xy = ((track.centre_x[i] + 0.35 * L * math.cos(h)) * CM,
                            (track.centre_y[i] + 0.35 * L * math.sin(h)) * CM)
                arrow.set_position((track.centre_x[i] * CM, track.centre_y[i] * CM))
                for s, arts in switches:
                    _switch(arts, bool(s.active[i]), _FAMILY_STYLE[s.family][0])
                stamp.set_text(f"t = {time:.{digits}f} s")
                writer.grab_frame()

    try:
        path = atomic_write(Path(gif), write)
    finally:
        fig.clear()
    played = (float(t[-1] - t[0]) / ((len(times) - 1) / fps)) if len(times) > 1 else float(speed)
    return AnimationInfo(path, len(times), float(fps), played, tuple(writer.frame_size))

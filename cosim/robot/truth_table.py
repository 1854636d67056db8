"""Truth tables of control modules: run a robot under every combination of named stimuli and classify
each trajectory as left, straight or right from its heading change ([SM] Figs. S31-S39, docs/facts.md §10).

A *stimulus* is a name (``"A"``) bound to entries of the scene's stimuli component (``("lamp", 0)``,
``("heat", 0)``, ...). The scene lists every entry switched on from the start; a combination leaves the
entries of its active stimuli as they are and switches the others on only after the run's end (their
``*_on`` time past the duration), so each row is the same scene with other inputs -- nothing else
changes. Each row is classified from the heading change of the body's midpoint tangent
(``gait.mean_heading``, end minus its value at the settling time ``settle``, + = left):

    left      if  delta psi >  threshold
    right     if  delta psi < -threshold
    straight  otherwise

with the threshold 10 deg by default (DEFAULT_THRESHOLD: the straight crawl drifts by far less, a
bent robot turns by several degrees a cycle, docs/facts.md Gaps 7). The table is a list of rows
(inputs as 0/1 per stimulus, heading change, class, expected class if given), printed by
:func:`format_table`, saved by :func:`save` (netCDF: one trajectory per row, dims row x time) and
drawn by :func:`figure` (the trajectories of all rows, one panel per row).
"""

from __future__ import annotations

import itertools
import math
import shutil
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.core.errors import SceneError
from cosim.io.files import atomic_write
from cosim.io.scene import loads
from cosim.solver.simulate import run as simulate

DEFAULT_THRESHOLD = math.radians(10.0)
CLASSES = ("left", "straight", "right")


def classify(heading_change: float, threshold: float = DEFAULT_THRESHOLD) -> str:
    """'left', 'straight' or 'right' from a heading change [rad] (+ left) against ``threshold``."""
    if not (threshold > 0 and math.isfinite(threshold)):
        raise ValueError(f"threshold {threshold!r}: expected a positive angle in rad")
    if heading_change > threshold:
        return "left"
    if heading_change < -threshold:
        return "right"
    return "straight"


@dataclass
class Row:
    inputs: dict[str, int]
    heading_change: float
    outcome: str
    expected: str | None = None
    time: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    x: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    y: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    heading: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @property
    def matches(self) -> bool | None:
        return None if self.expected is None else self.outcome == self.expected

    @property
    def label(self) -> str:
        return " ".join(f"{k}={v}" for k, v in self.inputs.items())


def combinations(names) -> list[dict[str, int]]:
    """Every 0/1 assignment of the stimuli ``names``, in binary order (all off first)."""
    names = list(names)
    return [dict(zip(names, bits)) for bits in itertools.product((0, 1), repeat=len(names))]


def overrides_for(inputs: dict[str, int], stimuli: dict, component: str, duration: float, given: dict) -> dict:
    """Scene overrides that switch off (on after ``duration``) the entries of the inactive stimuli.
    ``given``: the stimuli component's params as written (lists), to keep the other entries' values."""
    params: dict = {}
    for name, active in inputs.items():
        if active:
            continue
        for family, k in stimuli[name]:
            key = f"{family}_on"
            count = len(given.get(f"{family}_x", given.get(f"{family}_power", [])))
            values = list(params.get(key, given.get(key, [0.0] * count)))
            values[k] = 2.0 * duration + 1.0
            params[key] = values
            off = given.get(f"{family}_off")
            if off:
                offs = list(params.get(f"{family}_off", off))
                offs[k] = 3.0 * duration + 2.0
                params[f"{family}_off"] = offs
    return {"components": {component: {"params": params}}} if params else {}


def run(text: str, stimuli: dict[str, list[tuple[str, int]]], *, expected: dict | None = None,
        threshold: float = DEFAULT_THRESHOLD, settle: float = 0.0, off: dict | None = None,
        component: str | None = None, runner=None) -> list[Row]:
    """Run the scene ``text`` for every combination of ``stimuli`` (name -> [(family, index), ...]) and
    classify each trajectory. ``expected``: {inputs tuple (0/1 per stimulus, in the order given):
    class}. ``settle`` [s]: the heading change is taken from this time to the end (the strips' thermal
    response first: docs/facts.md §8, steady about 100 s after a step). ``off``: more stimuli of the scene
    (same form) kept off in every row (not inputs of this table). ``runner``: how a scene is solved
    (default :func:`cosim.solver.simulate.run`, what :func:`cosim.run` calls)."""
    runner = runner or simulate
    data = tomllib.loads(text)
    comps = data.get("components", {})
    names = [n for n, spec in comps.items() if spec.get("type") == "stimuli"]
    component = component or (names[0] if len(names) == 1 else None)
    if component is None or component not in comps:
        raise SceneError([("stimuli", f"expected one stimuli component in the scene (found {names or 'none'}); "
                           f"name it with component=")])
    given = comps[component].get("params", {})
    off = dict(off or {})
    for name, entries in (*stimuli.items(), *off.items()):
        for family, k in entries:
            count = len(given.get(f"{family}_x", []))
            if not 0 <= k < count:
                raise SceneError([(f"stimuli.{name}", f"({family!r}, {k}): the scene's {component} has {count} "
                                   f"{family} entries")])
    base = loads(text)
    duration = base.experiment.duration
    order = list(stimuli)
    rows = []
    for inputs in combinations(order):
        scene = loads(text, overrides_for({**inputs, **{n: 0 for n in off}}, {**stimuli, **off}, component,
                                          duration, given))
        res = runner(scene)
        t = np.asarray(res.time)
        psi = np.asarray(res["gait.mean_heading"])
        if not 0.0 <= settle < t[-1]:
            raise ValueError(f"settle = {settle:g} s: expected a time within the run (0 ... {t[-1]:g} s)")
        change = float(psi[-1] - np.interp(settle, t, psi))
        want = None if expected is None else expected.get(tuple(inputs[n] for n in order))
        rows.append(Row(inputs, change, classify(change, threshold), want, t, np.asarray(res["gait.centre_x"]),
                        np.asarray(res["gait.centre_y"]), psi))
    return rows


def format_table(title: str, rows: list[Row]) -> str:
    names = list(rows[0].inputs) if rows else []
    head = " ".join(f"{n:>3}" for n in names) + " | heading change | outcome  | expected | match"
    lines = [title, head, "-" * len(head)]
    for r in rows:
        match = "" if r.matches is None else ("yes" if r.matches else "NO")
        lines.append(" ".join(f"{r.inputs[n]:>3}" for n in names)
                     + f" | {math.degrees(r.heading_change):+10.1f} deg | {r.outcome:<8} | {r.expected or '-':<8} | {match}")
    return "\n".join(lines)


def to_dataset(title: str, rows: list[Row], threshold: float = DEFAULT_THRESHOLD):
    """One Dataset: per row the inputs, heading change, outcome and expectation, and the trajectory
    (x, y, heading on the first row's time grid; rows share the scene's output grid)."""
    import xarray as xr   # deferred: a heavy optional dependency
    names = list(rows[0].inputs)
    n = min(len(r.time) for r in rows)
    t = rows[0].time[:n]
    ds = xr.Dataset(
        {**{f"input_{k}": (("row",), [r.inputs[k] for r in rows], {"long_name": f"stimulus {k} on (1) or off (0)"})
            for k in names},
         "heading_change": (("row",), [r.heading_change for r in rows], {"units": "rad", "long_name": "end - start"}),
         "outcome": (("row",), [r.outcome for r in rows]),
         "expected": (("row",), [r.expected or "" for r in rows]),
         "x": (("row", "time"), np.array([r.x[:n] for r in rows]), {"units": "m", "long_name": "body midpoint x"}),
         "y": (("row", "time"), np.array([r.y[:n] for r in rows]), {"units": "m", "long_name": "body midpoint y"}),
         "heading": (("row", "time"), np.array([r.heading[:n] for r in rows]), {"units": "rad"})},
        coords={"row": [r.label for r in rows], "time": ("time", t, {"units": "s"})},
        attrs={"title": title, "threshold_rad": threshold,
               "classification": "left if heading change > threshold, right if < -threshold, else straight"})
    return ds


def figure(title: str, rows: list[Row], path: Path, lamps=()) -> Path:
    """The trajectories of every row (one panel a row), start marked, outcome in the title."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg   # deferred: a heavy optional dependency
    from matplotlib.figure import Figure
    fig = Figure(figsize=(2.6 * len(rows), 2.9), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(rows), squeeze=False)[0]
    span = max(max(np.ptp(r.x), np.ptp(r.y)) for r in rows) * 0.6 + 0.05
    for ax, r in zip(axes, rows):
        ax.plot(r.x, r.y, color="C0" if r.matches in (None, True) else "C3")
        ax.plot(r.x[:1], r.y[:1], "ko", ms=3)
        for lx, ly, active in lamps(r) if callable(lamps) else ():
            ax.plot([lx], [ly], "*", color="orange" if active else "0.8", ms=9)
        cx, cy = 0.5 * (r.x.min() + r.x.max()), 0.5 * (r.y.min() + r.y.max())
        ax.set_xlim(cx - span, cx + span)
        ax.set_ylim(cy - span, cy + span)
        ax.set_aspect("equal")
        ax.set_title(f"{r.label}\n{r.outcome} ({math.degrees(r.heading_change):+.0f} deg)"
                     + ("" if r.expected is None else f", expected {r.expected}"), fontsize=8)
        ax.tick_params(labelsize=6)
    fig.suptitle(title, fontsize=9)
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, format="png", dpi=100))


def save_group(path: Path, ds, group: str, append: bool) -> Path:
    """Write ``ds`` as netCDF group ``group`` of ``path`` atomically (a copy of the file so far plus the
    group, then renamed), creating the file unless ``append``."""
    path = Path(path)

    def write(tmp):
        if append:
            shutil.copyfile(path, tmp)
        ds.to_netcdf(tmp, mode="a" if append else "w", group=group, engine="netcdf4")
    return atomic_write(path, write)

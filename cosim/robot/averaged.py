"""The cycle-averaged robot: the slow state stepped one valve (or stroke) cycle at a time.

A cycle runs from one anchor to the next: just before the valve snaps open (a pneumatic robot) or
a whole period of a prescribed stroke. The slow state is the pose (rear end x, y, heading psi) and
the states of the responsive parts (``lce_strip``, ``lce_mask``, ``swelling_strip``); the inputs at
the robot are the stimuli's outputs (irradiance, ambient temperature, immersion per site) and the
lamps' mode slots. One cycle of the full DAE from a slow state gives its map: the displacement in
the body frame (forward, left, turn), the change of the slow states and the period. The map is
cached under the slow state and the inputs quantised to tolerances and reused while they stay in
one cell; the full model is run again on a miss (``computed``, stored) and always (``fallback``,
not stored) where the averaging does not hold: a time event (a lamp switching) within the cycle,
an input that moves by more than its tolerance over the cycle, a period that changes by more than
``period_tol`` from the last one. Poses are stepped as ``p += R(psi) d_body``.

The fast state (pressures, extension, contact velocities) between computed cycles is the last
computed cycle's end, with the slow entries set: the robot's dynamics are invariant under a rigid
motion of the plane, so a cycle from any pose is the rotated cycle from the origin.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cosim.compiler.assembly import assemble
from cosim.core.errors import SceneError, SolverError
from cosim.io.scene import Scene
from cosim.solver.problem import make_problem
from cosim.solver.simulate import open_session

MODELS = ("full", "averaged")
#: component types whose states are slow (their time constants are tens of valve cycles)
SLOW_TYPES = ("lce_strip", "lce_mask", "swelling_strip")
SOURCES = ("computed", "reused", "fallback")
MAX_CYCLES = 10 ** 6
#: a cycle ends this many (first) periods before its anchor event (the snap is the next cycle's first act)
EPS = 1e-5
#: the rerun to a cycle's end starts from an output row at least this many spans before the anchor
LEAD = 0.02


@dataclasses.dataclass(frozen=True)
class Tolerances:
    """Cell sizes of the cache and the fallback thresholds."""

    state: float = 2e-4        # slow states, relative to their nominals (0.06 K of a strip's 300 K)
    irradiance: float = 0.01   # relative, on log(1 + E / (1 W/m^2))
    jump: float = 0.2          # inputs moving more than this (relative) within a cycle force the full model
    period: float = 0.02       # relative change of the period that forces the full model

    def check(self) -> None:
        for name in ("state", "irradiance", "jump", "period"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SceneError([(f"tolerances.{name}", f"{value!r}: expected a positive number")])


@dataclasses.dataclass
class _Cycle:
    """One cycle's map: body-frame displacement, slow-state change, period, end fast state."""

    d_body: tuple         # forward, left [m], turn [rad]
    d_slow: list
    period: float
    end: tuple            # (z, zp, modes) at the cycle's end
    inputs_end: np.ndarray


class _Robot:
    """An assembled scene with its compiled model and the indices of the slow state."""

    def __init__(self, scene, backend):
        self.scene = scene
        self.system = assemble(scene.components, scene.connections)
        sysm = self.system
        names = [v.name for v in sysm.variables]
        gait = [c.name for c in scene.components if _kind(c) == "planar_gait"]
        if not gait:
            raise SceneError([("model", "'averaged': the scene has no planar_gait (no pose to step)")])
        self.pose = np.array([names.index(f"{gait[0]}.{v}") for v in ("x", "y", "heading")])
        slow_comps = {c.name for c in scene.components if _kind(c) in SLOW_TYPES}
        self.slow = np.array([i for i, v in enumerate(sysm.variables)
                              if v.component in slow_comps and v.kind == "state"], dtype=int)
        self.slow_names = [names[i] for i in self.slow]
        self.inputs = np.array([k for k, o in enumerate(sysm.outputs) if o.component in _stimuli(scene)
                                and o.name.split(".")[-1].split("_")[0] in ("irradiance", "temperature",
                                                                             "water", "solvent")], dtype=int)
        self.input_names = [sysm.outputs[k].name for k in self.inputs]
        self.irr = np.array(["irradiance" in n for n in self.input_names], dtype=bool)
        self.strain = [k for k, o in enumerate(sysm.outputs) if o.component in slow_comps
                       and o.name.endswith(("actuation_strain", "swelling_strain"))]
        self.lamp_slots = [k for k, name in enumerate(sysm.mode_slot_names)
                           if sysm.mode_components[k] in _stimuli(scene)]
        self.anchor, self.stroke_period = _anchor(scene, sysm)
        self.te_list = [float(ev.time) for ev in sysm.events[sysm.n_root_events:]]
        settings = dataclasses.replace(scene.solver, backend=backend or scene.solver.backend)
        self.base = make_problem(sysm, settings, 1.0, 1.0)
        self.info: dict = {"requested": settings.backend, "fallback": ""}
        self.session = open_session(sysm, self.base, settings.backend, self.info)
        self.want = np.zeros(len(sysm.outputs), dtype=np.int32)
        self.want[list(self.inputs) + self.strain] = 1
        self.steps = 0
        self.lead = 0.0         # s before the anchor where a cycle ends (set by the first cycle)

    def _session(self, pb):
        """A session on ``pb``: the compiled model's (built once, in ``__init__``) or the reference."""
        model = getattr(self.session, "model", None)
        return model.session(pb) if model is not None else open_session(self.system, pb, "reference", {})

    def outputs(self, t, state) -> np.ndarray:
        """The stimuli's and the strips' outputs at ``state`` (the others NaN; none asked: no call)."""
        if not self.want.any():
            return np.full(len(self.want), np.nan)
        z, zp, m = state
        return self.session.outputs(np.array([t]), z[None, :], zp[None, :], m[None, :], self.want)[0]

    def _run(self, t0, t_end, rows, state, stop_at_anchor):
        """Integrate from ``state`` at t0 towards t_end: (time of the first anchor event after t0 or
        None, the last output row at least ``LEAD`` periods before it as (t, state), the end state).
        A cycle starts just before an anchor: that one (within 1e-4 of t_end - t0) is not the next."""
        pb = dataclasses.replace(self.base, t0=t0, t_end=t_end, dt=(t_end - t0) / rows, n_out=rows + 1)
        self.session.close()
        self.session = self._session(pb)
        status, last, hit = self.session.start(*state), (t0, state), None
        while status == 0 and hit is None:
            chunk = self.session.advance(2)   # the anchor found at most 2 rows (3 % of a cycle) late
            status = chunk["status"]
            found = chunk["event_time"][(chunk["event_index"] == self.anchor)
                                        & (chunk["event_time"] > t0 + 1e-4 * (t_end - t0))]
            hit = float(found[0]) if len(found) else None
            limit = np.inf if hit is None else hit - LEAD * (t_end - t0)
            before = np.flatnonzero(chunk["t"] < limit)
            if len(before):
                j = before[-1]
                last = (float(chunk["t"][j]), (chunk["y"][j].copy(), chunk["yp"][j].copy(), chunk["modes"][j].copy()))
        self.steps += int(self.session.stats().get("steps", 0))
        if hit is None and status != 1:
            msg = self.session.stats().get("message", "")
            raise SolverError(f"averaged model: the full model failed in the cycle from t = {t0:.6g} s ({msg})")
        return hit, last, (None if stop_at_anchor else self.session.state()[1:])

    def cycle_end(self, t0, state, period_guess) -> tuple[float, tuple]:
        """The next anchor after t0 and the state ``EPS`` periods before it: the anchor found on a
        coarse output grid, then the last row well before it run on to the end (a fraction of a
        cycle; again from further back if that run meets the anchor first)."""
        if self.anchor < 0:
            t_next = t0 + self.stroke_period
            return t_next, self._run(t0, t_next, 4, state, False)[2]
        span = 1.5 * period_guess
        for _ in range(6):
            t_hit, (t_row, row), _ = self._run(t0, t0 + span, 95, state, True)
            if t_hit is not None:
                break
            span *= 2.0
        else:
            raise SolverError(f"averaged model: no valve cycle within {span:.3g} s from t = {t0:.6g} s "
                              f"(the valve is stalled; run the full model)")
        # one lead time for the whole run, so that the cycles' lengths are their periods exactly
        self.lead = self.lead or EPS * period_guess
        for lead in (self.lead, 100 * self.lead):
            t_end = t_hit - lead
            early, _, end = self._run(t_row, t_end, 1, row, False)
            if early is None:
                return t_end, end
        raise SolverError(f"averaged model: the valve snapped before t = {t_end:.9g} s in a rerun of the cycle "
                          f"from t = {t0:.6g} s (the cycle's end is not reproducible; tighten [solver] rtol)")


def _kind(component) -> str:
    return str(getattr(component, "type_name", ""))


def _stimuli(scene):
    return {c.name for c in scene.components if _kind(c) == "stimuli"}


def _anchor(scene, system):
    """(index of the valve's snap_open event, -1) or (-1, the stroke drive's period)."""
    for k, ev in enumerate(system.events[:system.n_root_events]):
        if ev.name == "snap_open":
            return k, 0.0
    for c in scene.components:
        if _kind(c) == "stroke_drive":
            return -1, float(c.params.period)
    raise SceneError([("model", "'averaged': the scene has neither a valve that snaps open nor a stroke "
                                "drive (no cycle to average over)")])


def _rotate(vx, vy, angle):
    c, s = math.cos(angle), math.sin(angle)
    return c * vx - s * vy, s * vx + c * vy


class _Stepper:
    """The cycle-by-cycle loop over a :class:`_Robot`: the cache, the fallback tests, the rows."""

    def __init__(self, robot: _Robot, tol: Tolerances):
        self.r, self.tol = robot, tol
        self.nom = robot.system.nominal
        out_nom = np.array([o.nominal for o in robot.system.outputs])
        self.out_nom = out_nom[robot.inputs]
        self.in_cell = np.where(robot.irr, 1.0, tol.state * self.out_nom)
        # plain floats for the per-cycle work (numpy's overhead on a few numbers dominates a reused cycle)
        self.slow_cell = (tol.state * self.nom[robot.slow]).tolist()
        self.irr_at = np.flatnonzero(robot.irr).tolist()
        self.rest_at = [(k, c) for k, c in enumerate(self.in_cell.tolist()) if not robot.irr[k]]
        self.log_cell = math.log1p(tol.irradiance)
        self.pose_in = [(int(i), float(self.nom[i])) for i in robot.pose]
        self.slow_in = [(int(i), float(self.nom[i])) for i in robot.slow]
        self.row_outs = [int(k) for k in robot.strain] + [int(k) for k in robot.inputs]
        self.cache: dict = {}
        self.rows: list = []
        self.outs = None

    def slow_of(self, state):
        """(pose, slow states) of ``state`` in SI, as lists."""
        z = state[0].tolist()
        return [z[i] * c for i, c in self.pose_in], [z[i] * c for i, c in self.slow_in]

    def key(self, slow, inputs, modes):
        """The cache key: the slow states, the inputs (irradiance on a log grid) and the lamps' modes."""
        values = inputs.tolist()
        return (tuple(round(v / c) for v, c in zip(slow, self.slow_cell)),
                tuple(round(math.log1p(max(values[k], 0.0)) / self.log_cell) for k in self.irr_at),
                tuple(round(values[k] / c) for k, c in self.rest_at),
                tuple(int(modes[k]) for k in self.r.lamp_slots))

    def moved(self, a, b) -> bool:
        """Whether the inputs moved by more than ``jump`` between ``a`` and ``b`` (relative for the
        irradiance, of the nominal for the others)."""
        if a is None or b is None or not len(a):
            return False
        ea, eb = a[self.r.irr], b[self.r.irr]
        jump = np.abs(np.log1p(np.maximum(ea, 0.0)) - np.log1p(np.maximum(eb, 0.0))) > math.log1p(self.tol.jump)
        other = np.abs(a[~self.r.irr] - b[~self.r.irr]) > self.tol.jump * self.out_nom[~self.r.irr]
        return bool(jump.any() or other.any())

    def switch_within(self, t0, t1) -> bool:
        return any(t0 < te <= t1 for te in self.r.te_list)

    def full(self, t, state, period):
        """One cycle of the full model: (t_next, end state, the cycle's map)."""
        t_next, end = self.r.cycle_end(t, state, period)
        pose0, slow0 = self.slow_of(state)
        pose1, slow1 = self.slow_of(end)
        dx, dy = _rotate(pose1[0] - pose0[0], pose1[1] - pose0[1], -pose0[2])
        inputs_end = self.r.outputs(t_next, end)[self.r.inputs]
        return t_next, end, _Cycle((dx, dy, pose1[2] - pose0[2]), [b - a for a, b in zip(slow0, slow1)],
                                   t_next - t, end, inputs_end)

    def reuse(self, state, cyc: _Cycle):
        """The state after the cached cycle ``cyc`` from ``state``: the pose stepped by the rotated
        displacement, the slow states by their change, the fast state the cycle's end."""
        pose0, slow0 = self.slow_of(state)
        z, zp, m = (a.copy() for a in cyc.end)
        dx, dy = _rotate(cyc.d_body[0], cyc.d_body[1], pose0[2])
        heading = pose0[2] + cyc.d_body[2]
        ix, iy, ih = self.r.pose
        turn = heading - z[ih] * self.nom[ih]          # the end's velocities turn with the heading
        vx, vy = _rotate(zp[ix] * self.nom[ix], zp[iy] * self.nom[iy], turn)
        zp[ix], zp[iy] = vx / self.nom[ix], vy / self.nom[iy]
        z[ix], z[iy], z[ih] = (pose0[0] + dx) / self.nom[ix], (pose0[1] + dy) / self.nom[iy], heading / self.nom[ih]
        for (i, c), v, d in zip(self.slow_in, slow0, cyc.d_slow):
            z[i] = (v + d) / c
        return z, zp, m

    def record(self, t, state, source, period):
        """Append the row of (t, state); keep its outputs for the cycle that starts there."""
        pose, slow = self.slow_of(state)
        self.outs = self.r.outputs(t, state)
        outs = self.outs.tolist()
        self.rows.append([t, *pose, period, SOURCES.index(source), *slow, *(outs[k] for k in self.row_outs)])

    def step(self, t, state, period, inputs_prev):
        """One cycle from (t, state): (t_next, state, source, period, inputs at the start)."""
        pose, slow = self.slow_of(state)
        inputs = self.outs[self.r.inputs]       # recorded at this state
        forced = self.switch_within(t, t + 1.2 * period) or self.moved(inputs_prev, inputs)
        key = self.key(slow, inputs, state[2])
        if not forced and key in self.cache:
            cyc = self.cache[key]
            return t + cyc.period, self.reuse(state, cyc), "reused", cyc.period, inputs
        t_next, end, cyc = self.full(t, state, period)
        forced = (forced or abs(cyc.period - period) > self.tol.period * period
                  or self.moved(inputs, cyc.inputs_end))
        if not forced:
            self.cache[key] = cyc
        return t_next, end, "fallback" if forced else "computed", cyc.period, inputs


def run(scene, cycles: int | None = None, *, backend: str | None = None,
        tolerances: Tolerances | Mapping[str, Any] | None = None, progress=None):
    """Run ``scene`` with the cycle-averaged model.

    Parameters
    ----------
    scene : cosim.io.scene.Scene
        A robot scene: a planar gait driven by a snapping valve or a prescribed stroke.
    cycles : int, optional
        Cycles to step after the first (the start from rest, run with the full model); default: as
        many as fit in the scene's ``[experiment] duration``.
    backend : str, optional
        The full model's backend (default: the scene's).
    tolerances : Tolerances or mapping, optional
        Cache cells and fallback thresholds (``state``, ``irradiance``, ``period``).
    progress : callable, optional
        ``progress(t, t_end)`` after each cycle.

    Returns
    -------
    xarray.Dataset
        One row per cycle (dimension ``cycle``): ``time``, ``x``, ``y``, ``heading``, ``period``,
        ``source`` (0 computed, 1 reused, 2 fallback), the slow states, strains and inputs at the
        robot; attributes: counts per source (``n_computed`` ...), ``full_model_steps``,
        ``wall_time``, its ``setup_time`` (assembly, compilation) and ``step_time`` (the cycles) in s, ``lead_time`` (a row's
        time is this long before the valve's snap).
    """
    if not isinstance(scene, Scene):
        raise SceneError([("scene", f"{scene!r}: expected a loaded Scene (cosim.load_scene); cosim.run(..., "
                                    f"model='averaged') takes a name or a file")])
    tol = _tolerances(tolerances)
    n = _cycles(cycles)
    wall0 = time.perf_counter()
    robot = _Robot(scene, backend)
    robot.setup_time = time.perf_counter() - wall0
    try:
        return _loop(robot, tol, n, scene.experiment.duration, progress, wall0)
    finally:
        robot.session.close()


def _loop(robot, tol, n, duration, progress, wall0):
    st = _Stepper(robot, tol)
    sysm = robot.system
    state = (sysm.z0.copy(), np.zeros(sysm.n), sysm.mode0.copy())
    guess = robot.stroke_period or 2.0
    t, state = robot.cycle_end(0.0, state, guess)     # from rest to the first anchor
    period, inputs, k = t, None, 0
    st.record(t, state, "computed", period)
    while (k < n) if n is not None else (t + 0.5 * period < duration):
        t, state, source, period, inputs = st.step(t, state, period, inputs)
        st.record(t, state, source, period)
        k += 1
        if progress is not None:
            progress(t, duration if n is None else float("nan"))
    robot.step_time = time.perf_counter() - wall0 - robot.setup_time
    return _dataset(robot, st, time.perf_counter() - wall0)


def _tolerances(value) -> Tolerances:
    if value is None:
        return Tolerances()
    if isinstance(value, Tolerances):
        tol = value
    elif isinstance(value, Mapping):
        known = {f.name for f in dataclasses.fields(Tolerances)}
        bad = [k for k in value if k not in known]
        if bad:
            raise SceneError([(f"tolerances.{bad[0]}", f"unknown key: expected one of {', '.join(sorted(known))}")])
        tol = Tolerances(**value)
    else:
        raise SceneError([("tolerances", f"{value!r}: expected a mapping of state, irradiance, period")])
    tol.check()
    return tol


def _cycles(value) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= MAX_CYCLES:
        raise SceneError([("cycles", f"{value!r}: expected a whole number of cycles from 1 to {MAX_CYCLES}")])
    return int(value)


def check_model(model) -> str:
    """``model`` if it names a model (``full``, ``averaged``), else a SceneError naming the key."""
    if model not in MODELS:
        raise SceneError([("model", f"{model!r}: expected one of {', '.join(MODELS)}")])
    return model


def _dataset(robot, st, wall):
    import xarray as xr   # deferred: xarray is heavy
    rows = np.array(st.rows, dtype=float)
    names = (["time", "x", "y", "heading", "period", "source"] + robot.slow_names
             + [robot.system.outputs[k].name for k in robot.strain] + robot.input_names)
    data = {name: ("cycle", rows[:, j]) for j, name in enumerate(names)}
    data["source"] = ("cycle", rows[:, 5].astype(np.int8))
    ds = xr.Dataset(data)
    ds["source"].attrs.update(flag_values=np.arange(len(SOURCES), dtype=np.int8), flag_meanings=" ".join(SOURCES))
    for name, unit in (("time", "s"), ("x", "m"), ("y", "m"), ("heading", "rad"), ("period", "s")):
        ds[name].attrs["units"] = unit
    counts = {s: int(np.sum(rows[:, 5] == j)) for j, s in enumerate(SOURCES)}
    ds.attrs.update(model="averaged", scene_name=robot.scene.name, full_model_steps=robot.steps,
                    wall_time=wall, setup_time=robot.setup_time, step_time=robot.step_time, lead_time=robot.lead, backend=robot.info.get("backend", ""), cache_entries=len(st.cache),
                    **{f"n_{s}": c for s, c in counts.items()})
    return ds


def save(ds, path) -> Path:
    """Write ``ds`` to the netCDF file ``path`` atomically (a complete file or none)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        ds.to_netcdf(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path

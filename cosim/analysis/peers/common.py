"""What every peer adapter shares: the cases, one run's record, the error measures, the DAE seen
through our generated Python model, and the speed ratio at a matched error.

Every peer integrates the same equations: the residual F(t, y, y', modes) = 0 of the assembled scene
(solver-scaled variables y = value / nominal), started from the consistent initial state of our own
tight reference run (so no peer is judged on its initialisation), with the valve's snaps and the
lamps' switches applied by our event rules (:mod:`cosim.solver.events`) at the times each peer
locates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cosim.compiler import codegen
from cosim.solver import events as ev_rules
from cosim.solver.problem import make_problem


@dataclass(frozen=True)
class Case:
    """A bundled scene and the variables its error measures read."""

    scene: str                          # bundled scene name
    duration: float                     # s simulated
    distance: tuple[str, ...]           # position variables: the distance crawled is their displacement
    pressure: str = "actuator.pressure"
    period_event: str = "snap_open"     # the period is the mean interval between these events
    interval: float = 0.05              # s between outputs
    explicit: bool = True               # dF/d(y'_d, y_a) regular along the run: the ODE form exists


#: the cases of ``cosim bench --peers`` (short horizons: the Python-callback peers are slow)
CASES = {
    "oscillator": Case("oscillator_benchmark", 10.0, ("feet.front_position",)),
    # the robots' quasi-static gait balance makes dF/d(y'_d, y_a) singular within 0.15 s (measured):
    # no ODE form for solve_ivp there
    "crawler": Case("crawler", 3.0, ("gait.x", "gait.y"), explicit=False),
    "phototaxis": Case("phototaxis", 3.0, ("gait.x", "gait.y"), explicit=False),
}


@dataclass
class PeerRun:
    """One peer run: its output grid, the variables' (unscaled) values there, the events it located."""

    peer: str
    rtol: float
    wall: float = float("nan")
    steps: int = -1                     # -1: the peer does not report them
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    values: dict = field(default_factory=dict)
    event_times: list = field(default_factory=list)
    event_names: list = field(default_factory=list)
    failure: str = ""
    calls: int = -1                     # right-hand side / residual calls (-1: not reported)
    inside: float = float("nan")        # s of the wall spent inside the peer's own calls (NaN: all of it)


def from_result(peer: str, rtol: float, res, wall: float) -> PeerRun:
    """A :class:`PeerRun` of one of our own results (``cosim.io.results.RunResult``)."""
    values = {v.name: np.asarray(v.data, dtype=float) for v in res.variables if v.kind in ("state", "algebraic")}
    return PeerRun(peer, rtol, wall, int(res.attrs["stats"]["steps"]), np.asarray(res.time, dtype=float), values,
                   [float(x) for x in res.event_time], [str(x) for x in res.event_name])


# -- error measures -----------------------------------------------------------------------------------

MEASURES = ("distance", "period", "events", "pressure")


def distance(run: PeerRun, case: Case) -> float:
    """The displacement of the case's position variables from the first to the last output [m]."""
    return math.sqrt(sum((run.values[n][-1] - run.values[n][0]) ** 2 for n in case.distance))


def period(run: PeerRun, case: Case) -> float:
    """The mean interval between the case's period events [s] (NaN with fewer than two)."""
    ts = [t for t, n in zip(run.event_times, run.event_names) if n == case.period_event]
    return (ts[-1] - ts[0]) / (len(ts) - 1) if len(ts) > 1 else float("nan")


def errors(run: PeerRun, ref: PeerRun, case: Case) -> dict:
    """The four errors of ``run`` against ``ref``: relative distance and period, the largest event-time
    shift [s] (NaN when the event lists differ or the peer logs none), the largest pressure error on the
    common output grid [Pa]."""
    d, dr = distance(run, case), distance(ref, case)
    p, pr = run.values[case.pressure], ref.values[case.pressure]
    n = min(len(p), len(pr))
    same = bool(run.event_names) and list(run.event_names) == list(ref.event_names)
    shift = float(np.abs(np.subtract(run.event_times, ref.event_times)).max()) if same else float("nan")
    return {"distance": abs(d - dr) / abs(dr) if dr else abs(d - dr),
            "period": abs(period(run, case) - period(ref, case)) / period(ref, case),
            "events": shift, "pressure": float(np.abs(p[:n] - pr[:n]).max()) if n else float("nan")}


def matched_ratio(peer_err: float, peer_wall: float, native: list[tuple[float, float]]) -> tuple[float, bool]:
    """The peer's wall over native's at the same error: native's (error, wall) points interpolated
    log-log at ``peer_err``; (ratio, True if within native's measured error range, else extrapolated
    from its two nearest points). NaN when there is nothing to compare."""
    pts = sorted((e, w) for e, w in native if e > 0 and w > 0 and math.isfinite(e) and math.isfinite(w))
    if not (peer_err > 0 and math.isfinite(peer_err) and peer_wall > 0) or not pts:
        return float("nan"), False
    if len(pts) == 1:
        return peer_wall / pts[0][1], peer_err == pts[0][0]
    le, lw = np.log([e for e, _ in pts]), np.log([w for _, w in pts])
    x = math.log(peer_err)
    k = int(np.clip(np.searchsorted(le, x) - 1, 0, len(le) - 2))
    span = le[k + 1] - le[k]
    lw_at = lw[k] if span == 0 else lw[k] + (lw[k + 1] - lw[k]) * (x - le[k]) / span
    return peer_wall / math.exp(lw_at), bool(le[0] <= x <= le[-1])


# -- the DAE through the generated Python model -------------------------------------------------------

class Dae:
    """The assembled scene's residual, Jacobian and event functions (the generated Python model),
    its event rules, and a Newton solve that eliminates y' of the differential and y of the algebraic
    variables (index 1: dF/d(y'_d, y_a) is regular), which turns the DAE into the ODE x' = f(t, x)
    of the differential variables x that explicit-form integrators need."""

    def __init__(self, system, settings, duration: float, interval: float):
        self.system = system
        self.pb = make_problem(system, settings, duration, interval)
        pb = self.pb
        self.fns = codegen.bind_python(system.python_source(), params=pb.params, nominal=pb.nominal,
                                       row_nominal=pb.row_nominal, colptr=pb.colptr, rowidx=pb.rowidx,
                                       element_tables=pb.element_tables, linear_solver="dense")
        self.n = pb.n
        self.dif = np.flatnonzero(np.asarray(pb.id) == 1.0)
        self.alg = np.flatnonzero(np.asarray(pb.id) == 0.0)
        self.modes = [int(m) for m in system.mode0]
        self.counters = {"n_events": 0, "spurious_roots": 0, "warn_event": -1, "warn_time": float("nan"),
                         "message": "", "fail_event": -1, "fail_block": -1}
        self.state = ev_rules.new_state(pb, self.modes, self.counters)
        self.log = ev_rules.EventLog()
        self.actions = _Actions(self.fns)
        self.z = np.zeros(self.n)          # the last Newton solution (y'_d, y_a): the next guess
        self.calls = 0
        self._jz = None                    # the chord Newton's matrix
        self._last = (None, None)          # the last (t, x) completed and its (y, y')

    def residual(self, t, y, yp) -> np.ndarray:
        r = np.zeros(self.n)
        self.fns["residual"](t, y, yp, r, self.modes)
        return r

    def jacobian(self, t, y, yp, cj) -> np.ndarray:
        jj = np.zeros((self.n, self.n))
        self.fns["jacobian"](t, y, yp, None, cj, jj, self.modes)
        return jj

    def event_values(self, t, y, yp) -> np.ndarray:
        g = np.zeros(self.pb.n_root_events)
        self.fns["events"](t, y, yp, g, self.modes)
        return g

    def start(self, y0: np.ndarray) -> np.ndarray:
        """Scaled y0 after the time events due at t0; sets the Newton guess from y0."""
        y0 = np.array(y0, dtype=float)
        ev_rules.initial_time_events(self.pb, self.state, y0, np.zeros(self.n), self.actions)
        self.z[self.alg] = y0[self.alg]
        self._jz, self._last = None, (None, None)
        return y0

    def _newton_matrix(self, t, y, yp) -> np.ndarray:
        j0, j1 = self.jacobian(t, y, yp, 0.0), self.jacobian(t, y, yp, 1.0)
        j0[:, self.dif] = j1[:, self.dif] - j0[:, self.dif]
        return j0

    def complete(self, t: float, x: np.ndarray, tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
        """(y, y') for the differential values x at t, by a chord Newton on F = 0 in (y'_d, y_a): the
        matrix dF/d(y'_d, y_a) of an earlier call is reused while it converges fast (the Jacobian costs
        far more than the residual), and re-evaluated when it does not."""
        key = (float(t), np.asarray(x, dtype=float).tobytes())
        if key == self._last[0]:                 # the event functions ask at the step just taken
            return self._last[1]
        self.calls += 1
        y, yp, z = np.zeros(self.n), np.zeros(self.n), self.z.copy()
        y[self.dif] = x
        for k in range(40):
            y[self.alg], yp[self.dif] = z[self.alg], z[self.dif]
            if self._jz is None or k >= 2:       # the old matrix converges slowly here: full Newton
                self._jz = self._newton_matrix(t, y, yp)
            try:
                step = np.linalg.solve(self._jz, self.residual(t, y, yp))
            except np.linalg.LinAlgError:
                raise ArithmeticError(f"dF/d(y'_d, y_a) is singular at t={float(t)!r}: not index 1 in the "
                                      "explicit form there") from None
            z = z - step
            if np.all(np.abs(step) <= tol * (1.0 + np.abs(z))):
                break
        else:
            raise ArithmeticError(f"the algebraic Newton solve did not converge at t={float(t)!r}")
        self.z = z
        y[self.alg], yp[self.dif] = z[self.alg], z[self.dif]
        self._last = (key, (y, yp))
        return y, yp

    def root_fired(self, t: float, y: np.ndarray, yp: np.ndarray, fired: list) -> bool:
        """Our rules for the root events ``fired`` (their directions) at t, on y in place: True if the
        state or a mode changed."""
        self._jz, self._last = None, (None, None)     # a new mode: a new Newton matrix
        return ev_rules.handle_roots(self.pb, self.state, fired, t, y, yp, self.actions, self.log).changed

    def time_event(self, t: float, y: np.ndarray, yp: np.ndarray) -> None:
        """The scheduled time events due at t (the lamps), on y in place, logged."""
        pb, st = self.pb, self.state
        self._jz, self._last = None, (None, None)
        while st.te_next < len(pb.te_time) and pb.te_time[st.te_next] <= t:
            k = pb.n_root_events + st.te_next
            changed, _ = ev_rules.apply_event(pb, st, k, int(pb.te_action[st.te_next]), t, y, yp, self.actions)
            if changed is not None:
                self.log.add(self.counters, t, k, 0)
            st.te_next += 1

    def next_time_event(self) -> float:
        st = self.state
        return float(self.pb.te_time[st.te_next]) if st.te_next < len(self.pb.te_time) else math.inf

    def logged(self) -> tuple[list, list]:
        """(times, names) of the events logged so far."""
        names = [self.system.events[k].name for k in self.log.index]
        return list(self.log.time), names

    def unscaled(self, ys: np.ndarray) -> dict:
        """Variable name -> values, from scaled rows ``ys`` (one per output time)."""
        ys = np.asarray(ys, dtype=float).reshape(-1, self.n)
        return {v.name: ys[:, i] * float(self.pb.nominal[i]) for i, v in enumerate(self.system.variables)}


class _Actions:
    """Resets through the generated model (no external blocks in the peers' cases)."""

    def __init__(self, fns):
        self.fns = fns

    def reset(self, index, t, y, yp, modes):
        self.fns["reset"](index, t, y, yp, modes)

    def block_update(self, block, t, y, yp):
        raise NotImplementedError("external blocks are not offered to the peers")

    def block_error(self, block):
        return ""

    def block_quiet(self, block):
        return False


def output_grid(duration: float, interval: float) -> np.ndarray:
    n = int(round(duration / interval))
    return np.linspace(0.0, n * interval, n + 1)

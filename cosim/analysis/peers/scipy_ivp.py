"""SciPy's ``solve_ivp`` (BDF, Radau, LSODA) on the generated right-hand side.

The scene's DAE has algebraic variables (the chamber pressure, the actuator's extension, the gait's
rates), so the right-hand side of the differential variables is f(t, x) = y'_d from a Newton solve of
F(t, y, y') = 0 in (y'_d, y_a) per call (:meth:`~cosim.analysis.peers.common.Dae.complete`), on the
generated Python model with its analytic Jacobian. Root events are ``solve_ivp`` event functions
(terminal, with our directions); the integration restarts after each, and at every scheduled time
event. atol = rtol x each variable's nominal, as our backends (the variables are scaled by it).
"""

from __future__ import annotations

import time

import numpy as np

from cosim.analysis.peers.common import Dae, PeerRun, output_grid

METHODS = ("BDF", "Radau", "LSODA")


class _Budget(Exception):
    """The run went over its wall-time budget."""


def _event_function(dae: Dae, k: int, direction: int):
    def g(t, x):
        y, yp = dae.complete(t, x)
        return dae.event_values(t, y, yp)[k]
    g.terminal, g.direction = True, float(direction)
    return g


def run(system, settings, y0, duration: float, interval: float, rtol: float, method: str,
        budget: float = 60.0) -> PeerRun:
    """Integrate with ``solve_ivp(method=...)`` from the scaled consistent ``y0``; a run over ``budget``
    seconds of wall time stops and says so."""
    from scipy.integrate import solve_ivp   # deferred: scipy is heavy

    dae = Dae(system, settings, duration, interval)
    y = dae.start(y0)
    grid = output_grid(duration, interval)
    x = y[dae.dif]
    t0 = time.perf_counter()

    def rhs(t, xx):
        if time.perf_counter() - t0 > budget:
            raise _Budget
        return dae.complete(t, xx)[1][dae.dif]

    events = [_event_function(dae, k, int(d)) for k, d in enumerate(dae.pb.ev_direction)]
    rows, t, calls = [y.copy()], 0.0, 0
    atol = rtol * np.ones(len(x))
    try:
        while t < grid[-1]:
            t_end = min(grid[-1], dae.next_time_event())
            want = grid[(grid > t) & (grid <= t_end)]
            sol = solve_ivp(rhs, (t, t_end), x, method=method, t_eval=want if len(want) else None, rtol=rtol,
                            atol=atol, events=events or None)
            if sol.status < 0:
                return PeerRun(f"scipy {method}", rtol, failure=f"t={t:.6g}: {sol.message}")
            calls += int(sol.nfev)
            for k in range(len(sol.t) if len(want) else 0):
                rows.append(dae.complete(sol.t[k], sol.y[:, k])[0])
            if sol.status == 1:                       # a root: our rules at the located time
                k = next(i for i, te in enumerate(sol.t_events) if len(te))
                t, x = float(sol.t_events[k][0]), sol.y_events[k][0]
                yy, yyp = dae.complete(t, x)
                fired = [0] * len(events)
                fired[k] = int(dae.pb.ev_direction[k]) or 1
                dae.root_fired(t, yy, yyp, fired)
                x = yy[dae.dif]
            else:
                t, x = t_end, sol.y[:, -1]
                if t_end < grid[-1] or dae.next_time_event() <= t_end:
                    yy, yyp = dae.complete(t, x)
                    dae.time_event(t, yy, yyp)
                    x = yy[dae.dif]
    except _Budget:
        return PeerRun(f"scipy {method}", rtol, failure=f"over the {budget:g} s budget at t={t:.6g}")
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        return PeerRun(f"scipy {method}", rtol, failure=str(exc))
    wall = time.perf_counter() - t0
    times, names = dae.logged()
    # solve_ivp reports no step count: its right-hand side calls (nfev) are the work measure given
    return PeerRun(f"scipy {method}", rtol, wall, -1, grid[:len(rows)], dae.unscaled(np.array(rows)),
                   times, names, calls=calls)

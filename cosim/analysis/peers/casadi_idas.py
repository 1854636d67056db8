"""CasADi's IDAS on the scene's residual rebuilt from our expression graph in CasADi SX.

Every node of the generated residual (:class:`cosim.compiler.codegen.ModelFunctions`) becomes its
SX operation (piecewise nodes: ``if_else``); parameters enter as numbers, the modes and the segment's
start and length as integrator parameters. The implicit DAE F(t, y, y') = 0 is given to CasADi in its
semi-explicit form with x = y_d, z = (y'_d, y_a): dx/dtau = dt z_d, 0 = F(t0 + tau dt, (x, z_a), (z_d, 0))
(the same index-1 structure IDA sees). CasADi's integrator has no root-finding events, so the run goes
segment by segment: integrate over the output points, evaluate our event functions there and, at a
sign change in an event's direction, locate the root by Illinois regula falsi on re-integrations from
the last output point (to 1e-12 s), apply our event rules and restart IDAS there. Its JIT
(``jit=True``, the system C compiler) is used where it builds; the row says whether it did. The wall
includes our Python event checks between the calls; the time inside CasADi's calls is reported too.
"""

from __future__ import annotations

import math
import time

import numpy as np

from cosim.core.expr import walk
from cosim.analysis.peers.common import Dae, PeerRun, output_grid

_ROOT_TOL = 1e-12      # s: the located event time's bracket


def available() -> bool:
    try:
        import casadi  # noqa: F401  (deferred: optional extra `peers`)
    except ImportError:
        return False
    return True


def to_sx(roots, ca, leaf):
    """CasADi SX of expression ``roots`` (cosim.core.expr nodes), leaves mapped by ``leaf(payload)``."""
    unary = {"neg": lambda a: -a, "tanh": ca.tanh, "sqrt": ca.sqrt, "exp": ca.exp, "log": ca.log, "sin": ca.sin,
             "cos": ca.cos, "atan": ca.atan, "abs": ca.fabs, "cosh": ca.cosh, "sinh": ca.sinh, "not": ca.logic_not,
             "bool": lambda a: a}
    binary = {"add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b,
              "div": lambda a, b: a / b, "pow": _power(ca), "lt": lambda a, b: a < b, "le": lambda a, b: a <= b,
              "gt": lambda a, b: a > b, "ge": lambda a, b: a >= b, "eq": lambda a, b: a == b,
              "ne": lambda a, b: a != b, "and": ca.logic_and, "or": ca.logic_or}
    memo: dict = {}
    for node in walk(roots):
        if node.op == "num":
            memo[node] = float(node.payload)
        elif node.op == "sym":
            memo[node] = leaf(node.payload)
        elif node.op == "where":
            c, a, b = (memo[x] for x in node.args)
            memo[node] = ca.if_else(c, a, b)
        elif node.op in unary:
            memo[node] = unary[node.op](memo[node.args[0]])
        elif node.op in binary:
            memo[node] = binary[node.op](memo[node.args[0]], memo[node.args[1]])
        else:
            raise ValueError(f"no CasADi form for the operation {node.op!r}")
    return [memo[r] for r in roots]


def _power(ca):
    def power(a, b):
        return a * a if isinstance(b, float) and b == 2.0 else ca.power(a, b)
    return power


class _Model:
    """The SX model and its two integrators (over the output points, and to one end time)."""

    def __init__(self, dae: Dae, rtol: float, per_call: int, jit: bool):
        import casadi as ca   # deferred: optional extra `peers`
        n, dif, alg = dae.n, dae.dif, dae.alg
        nd = len(dif)
        x, z = ca.SX.sym("x", nd), ca.SX.sym("z", n)
        tau, par = ca.SX.sym("tau"), ca.SX.sym("par", 2 + dae.pb.n_modes)
        y = [None] * n
        yp = [0.0] * n
        for k, i in enumerate(dif):
            y[i], yp[i] = x[k], z[k]
        for k, i in enumerate(alg):
            y[i] = z[nd + k]
        params = [float(v) for v in dae.pb.params]
        t = par[0] + tau * par[1]

        def leaf(payload):
            kind, key = payload
            return {"y": lambda: y[key], "yp": lambda: yp[key], "p": lambda: params[key],
                    "mode": lambda: par[2 + key], "t": lambda: t}[kind]()

        res = to_sx(list(dae.system.functions.residuals), ca, leaf)
        zz = ca.vertcat(*[z[k] for k in range(nd)], *[z[nd + k] for k in range(len(alg))])
        problem = {"x": x, "z": zz, "p": par, "t": tau, "ode": par[1] * zz[:nd], "alg": ca.vertcat(*res)}
        # max_num_steps is per call (at most 1 s simulated): it bounds a stalled call's wall time
        opts = {"reltol": rtol, "abstol": rtol, "calc_ic": False, "max_num_steps": 50_000}
        if jit:
            opts.update(jit=True, compiler="shell", jit_options={"flags": ["-O2"], "verbose": False})
        self.ca, self.nd, self.inside = ca, nd, 0.0
        self.one = ca.integrator("one", "idas", problem, 0.0, [1.0], opts)
        self.many = ca.integrator("many", "idas", problem, 0.0, list(np.arange(1, per_call + 1) / per_call), opts)

    def call(self, f, x, z, t0, dt, modes):
        start = time.perf_counter()
        out = f(x0=x, z0=z, p=[t0, dt, *modes])
        self.inside += time.perf_counter() - start
        st = f.stats()
        return np.array(out["xf"]), np.array(out["zf"]), int(st.get("nsteps", 0) or 0)


def run(system, settings, y0, duration: float, interval: float, rtol: float, per_call: int = 20,
        jit: bool = True, budget: float = 60.0) -> PeerRun:
    """Integrate with CasADi's IDAS segment by segment (see the module) from the scaled ``y0``."""
    dae = Dae(system, settings, duration, interval)
    y = dae.start(y0)
    name = "casadi IDAS" + (" (jit)" if jit else "")
    try:
        model = _Model(dae, rtol, per_call, jit)
    except Exception as exc:      # noqa: BLE001  (a JIT without a working compiler: CasADi's own errors)
        if jit:
            return run(system, settings, y0, duration, interval, rtol, per_call, False, budget)
        return PeerRun(name, rtol, failure=f"could not build the CasADi model: {str(exc).splitlines()[0]}")
    t0 = time.perf_counter()
    try:
        rows, steps = _integrate(dae, model, y, output_grid(duration, interval), interval, per_call, t0, budget)
    except (RuntimeError, ArithmeticError) as exc:
        return PeerRun(name, rtol, failure=str(exc).splitlines()[0][:200])
    wall = time.perf_counter() - t0
    times, names = dae.logged()
    return PeerRun(name, rtol, wall, steps, output_grid(duration, interval), dae.unscaled(np.array(rows)),
                   times, names, inside=model.inside)


def _complete(dae, x, z):
    y, yp = np.zeros(dae.n), np.zeros(dae.n)
    nd = len(dae.dif)
    y[dae.dif], yp[dae.dif] = x.ravel(), z[:nd].ravel()
    y[dae.alg] = z[nd:].ravel()
    return y, yp


def _consistent(dae, t, x, z_old) -> np.ndarray:
    """z = (y'_d, y_a) consistent with x after an event (our Newton); IDAS's last z where that Newton
    has no regular matrix (IDAS then corrects it in its first step)."""
    try:
        y, yp = dae.complete(t, x)
    except ArithmeticError:
        return np.asarray(z_old, dtype=float).ravel()
    return np.concatenate([yp[dae.dif], y[dae.alg]])


def _crossing(dae, g0, g1) -> list:
    """The directions of the root events whose functions change sign from g0 to g1 as they must."""
    out = []
    for d, a, b in zip(dae.pb.ev_direction, g0, g1):
        up, down = a < 0 <= b, a > 0 >= b
        out.append(1 if up and d >= 0 else (-1 if down and d <= 0 else 0))
    return out


def _integrate(dae, model, y, grid, interval, per_call, t0, budget):
    """The output rows and IDAS's steps; RuntimeError (CasADi's) on a failed integration."""
    nd = len(dae.dif)
    t, x = 0.0, y[dae.dif].copy()
    z = _consistent(dae, 0.0, x, np.concatenate([np.zeros(nd), y[dae.alg]]))
    rows, steps, k = [y.copy()], 0, 1            # k: the next output point
    while k < len(grid):
        if time.perf_counter() - t0 > budget:
            raise RuntimeError(f"over the {budget:g} s budget at t={t:.6g}")
        t_next_ev = dae.next_time_event()
        aligned = abs(t - grid[k - 1]) < 1e-12 and grid[min(k + per_call - 1, len(grid) - 1)] <= t_next_ev \
            and k + per_call - 1 < len(grid)
        if aligned:
            xs, zs, s = model.call(model.many, x, z, t, per_call * interval, dae.modes)
            ts = grid[k:k + per_call]
        else:
            t_end = min(grid[k], t_next_ev)
            xs, zs, s = model.call(model.one, x, z, t, t_end - t, dae.modes)
            ts = np.array([t_end])
        steps += s
        g_prev = dae.event_values(t, *_complete(dae, x, z))
        for j, tj in enumerate(ts):
            yy, yyp = _complete(dae, xs[:, j], zs[:, j])
            g = dae.event_values(tj, yy, yyp)
            fired = _crossing(dae, g_prev, g)
            if any(fired):
                t, x, z, s = _locate(dae, model, t, x, z, tj, fired)
                steps += s
                yy, yyp = _complete(dae, x, z)
                dae.root_fired(t, yy, yyp, fired)
                x = yy[dae.dif]
                z = _consistent(dae, t, x, z)
                break
            t, x, z, g_prev = tj, xs[:, j], zs[:, j], g
            if k < len(grid) and abs(tj - grid[k]) < 1e-12:
                rows.append(yy)
                k += 1
            if tj >= t_next_ev:
                dae.time_event(tj, yy, yyp)
                x, z = yy[dae.dif], _consistent(dae, tj, yy[dae.dif], zs[:, j])
                break
    return rows, steps


def _locate(dae, model, ta, xa, za, tb, fired):
    """Illinois regula falsi for the first fired event's root in (ta, tb]: (t, x, z, steps)."""
    k = next(i for i, d in enumerate(fired) if d)
    ga = dae.event_values(ta, *_complete(dae, xa, za))[k]
    xb, zb, steps = model.call(model.one, xa, za, ta, tb - ta, dae.modes)
    gb = dae.event_values(tb, *_complete(dae, xb, zb))[k]
    lo, hi, side = ta, tb, 0
    best = (tb, xb, zb)
    for _ in range(100):
        if hi - lo <= _ROOT_TOL * max(1.0, abs(hi)):
            break
        tm = hi - gb * (hi - lo) / (gb - ga) if gb != ga else 0.5 * (lo + hi)
        tm = min(max(tm, lo + 0.01 * (hi - lo)), hi - 0.01 * (hi - lo)) if not math.isfinite(tm) else tm
        xm, zm, s = model.call(model.one, xa, za, ta, tm - ta, dae.modes)
        steps += s
        gm = dae.event_values(tm, *_complete(dae, xm, zm))[k]
        if (gm >= 0) == (gb >= 0):
            hi, gb, best = tm, gm, (tm, xm, zm)
            ga, side = (ga / 2, 1) if side == 1 else (ga, 1)
        else:
            lo, ga = tm, gm
            gb, side = (gb / 2, -1) if side == -1 else (gb, -1)
    t, x, z = best
    return t, x[:, -1] if x.ndim > 1 else x, z[:, -1] if z.ndim > 1 else z, steps

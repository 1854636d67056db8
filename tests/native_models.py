"""Helpers for the driver tests: hand-written C models on the ABI of cosim/solver/native/cosim_model.h,
models written as expressions (generated C and Python alike), a :class:`cosim.solver.problem.Problem`
from keyword arguments, and running a session (native or reference) to the end."""

from __future__ import annotations

import textwrap
import types
from dataclasses import dataclass

import numpy as np

from cosim.compiler import codegen
from cosim.core import expr as E
from cosim.solver.problem import Problem, output_count

HEADER = """\
#include <math.h>
#include <string.h>
#include "cosim_model.h"
#define UNUSED(x) (void)(x)
"""

_SIG = "const cosim_ctx *c, double t, const double *y, const double *yp"
_PROLOGUE = ("const double *p = c->p; const int *mode = c->mode;\n"
             "  UNUSED(p); UNUSED(mode); UNUSED(t); UNUSED(y); UNUSED(yp);")


def model_src(residual: str, jacobian: str, events: str = "", outputs: str = "", reset: str = "") -> str:
    """A model C file from the bodies of the five ABI functions. The bodies see ``p`` and ``mode``
    (from the context), ``J`` (= ``jv``: with the dense pattern of :func:`dense_pattern`,
    ``J[j*n+i]`` is the entry of row i, column j), ``want`` (outputs) and ``k`` (reset)."""
    return textwrap.dedent(HEADER) + f"""
void cosim_residual({_SIG}, double *res) {{
  {_PROLOGUE}
  {residual}
}}
void cosim_jacobian({_SIG}, double cj, double *jv) {{
  double *J = jv;
  {_PROLOGUE} UNUSED(cj); UNUSED(J);
  {jacobian}
}}
void cosim_events({_SIG}, double *g) {{
  {_PROLOGUE} UNUSED(g);
  {events}
}}
void cosim_outputs({_SIG}, const int *want, double *out) {{
  {_PROLOGUE} UNUSED(want); UNUSED(out);
  {outputs}
}}
void cosim_reset(const cosim_ctx *c, int k, double t, double *y, const double *yp) {{
  {_PROLOGUE} UNUSED(k);
  {reset}
}}
"""


def dense_pattern(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Full CSC pattern: column j holds rows 0..n-1 at slots j*n .. j*n+n-1."""
    return (np.arange(n + 1, dtype=np.int32) * n, np.tile(np.arange(n, dtype=np.int32), n))


def bandwidths(colptr, rowidx) -> tuple[int, int]:
    cols = np.repeat(np.arange(len(colptr) - 1), np.diff(colptr))
    d = np.asarray(rowidx) - cols
    return int(max(0, -d.min(initial=0))), int(max(0, d.max(initial=0)))


@dataclass(frozen=True)
class Event:
    """One event and its action: a mode transition on ``slot`` (from, to) pairs, a reset."""

    direction: int = 0
    slot: int = -1
    transitions: tuple = ()
    reset: int = -1


def problem(n: int = 1, *, t_end: float = 1.0, dt: float = 0.1, rtol: float = 1e-6, atol=1e-8, id=None,
            params=(), n_modes: int = 0, n_outputs: int = 0, events=(), time_events=(), pattern=None,
            linear_solver: str = "dense", **overrides) -> Problem:
    """A Problem with sensible defaults. ``events``: root events (:class:`Event`);
    ``time_events``: (time, Event) pairs, sorted by time; action k belongs to event k (root
    events first, as :func:`cosim.solver.problem.make_problem` numbers them). ``pattern``: (colptr,
    rowidx), dense by default."""
    colptr, rowidx = pattern if pattern is not None else dense_pattern(n)
    mu, ml = bandwidths(colptr, rowidx)
    actions = list(events) + [ev for _, ev in time_events]
    slot, start, count, frm, to = [], [], [], [], []
    for ev in actions:
        slot.append(ev.slot)
        start.append(len(frm))
        count.append(len(ev.transitions))
        frm += [a for a, _ in ev.transitions]
        to += [b for _, b in ev.transitions]
    i32 = lambda a: np.asarray(a, dtype=np.int32).ravel()  # noqa: E731
    kw = dict(
        n=n, n_modes=n_modes, n_outputs=n_outputs, n_root_events=len(events),
        n_out=output_count(t_end, dt), t0=0.0, dt=float(dt), t_end=float(t_end), rtol=float(rtol),
        atol=np.broadcast_to(np.asarray(atol, dtype=float), (n,)).copy(),
        id=np.ones(n) if id is None else np.asarray(id, dtype=float),
        first_step=0.0, min_step=0.0, max_step=0.0, calc_init_dt=0.01, max_order=5, max_nonlin_iters=4,
        max_conv_fails=10, max_num_steps=20000, linear_solver=linear_solver, mu=mu, ml=ml, ordering=3,
        colptr=i32(colptr), rowidx=i32(rowidx),
        ev_direction=i32([ev.direction for ev in events]), ev_action=i32(range(len(events))),
        te_time=np.array([t for t, _ in time_events], dtype=float),
        te_action=i32(range(len(events), len(actions))),
        act_slot=i32(slot), act_trans_start=i32(start), act_trans_count=i32(count), trans_from=i32(frm),
        trans_to=i32(to), act_reset=i32([ev.reset for ev in actions]), act_block=i32([-1] * len(actions)),
        chatter_window=0.0, chatter_warn=0, chatter_max=0, max_events=1000,
        params=np.asarray(params, dtype=float).ravel(), nominal=np.ones(n), row_nominal=np.ones(n),
        element_tables=(), blocks=())
    unknown = set(overrides) - set(kw)
    if unknown:
        raise TypeError(f"unknown Problem fields {sorted(unknown)}")
    kw.update(overrides)
    return Problem(**kw)


def run(session, y0, yp0=None, mode0=(), chunk: int | None = None, want=None) -> dict:
    """Start ``session`` and advance it in chunks of ``chunk`` rows (default: all) to the end
    (or the stop); rows, modes and the event log concatenated, the final stats, outputs if
    ``want``."""
    n = session.n
    if chunk is None:
        chunk = (session.problem if hasattr(session, "problem") else session.pb).n_out
    yp0 = np.zeros(n) if yp0 is None else yp0
    start = session.start(np.asarray(y0, float), np.asarray(yp0, float), np.asarray(mode0, np.int32))
    parts = []
    status = start
    calls = 0
    while status == 0:
        c = session.advance(chunk)
        calls += 1
        parts.append(c)
        status = c["status"]
        if status == 0 and not len(c["t"]) and not len(c["event_time"]):
            raise AssertionError("advance returned RUNNING without progress")

    def cat(key, shape, dtype=float):
        return np.concatenate([c[key] for c in parts]) if parts else np.zeros(shape, dtype)

    out = dict(start_status=start, status=status, calls=calls, t=cat("t", (0,)), y=cat("y", (0, n)),
               yp=cat("yp", (0, n)), modes=cat("modes", (0, session.n_modes), np.int32),
               event_time=cat("event_time", (0,)), event_index=cat("event_index", (0,), np.int32),
               event_direction=cat("event_direction", (0,), np.int32), stats=session.stats())
    if want is not None:
        out["outputs"] = session.outputs(out["t"], out["y"], out["yp"], out["modes"], want)
    return out


# -- models as expressions: the same equations as generated C (native) and Python (reference) --

def y(i): return E.symbol("y", i)
def yp(i): return E.symbol("yp", i)
def p(k): return E.symbol("p", k)
def mode(k): return E.symbol("mode", k)


T = E.symbol("t", None)
CJ = E.symbol("cj", None)


def functions(residuals, *, events=(), outputs=(), resets=(), n_params=0, n_modes=0, kernels=(),
              extra_entries=()):
    """ModelFunctions of scalar ``residuals`` (expressions of y, yp, p, mode, t), with the
    Jacobian dF/dy + cj dF/dyp derived symbolically, and its CSC pattern (the nonzero entries
    plus ``extra_entries`` (row, column), e.g. those of element kernels). A row may be None
    (written by ``kernels`` only). Returns (fns, colptr, rowidx)."""
    n = len(residuals)
    entries = {}
    for i, row in enumerate(residuals):
        if row is None:          # a row written by element kernels only
            continue
        for j in range(n):
            d = E.as_expr(E.derivative(row, y(j)) + CJ * E.derivative(row, yp(j)))
            if not (d.op == "num" and d.payload == 0.0):
                entries[(j, i)] = d                     # keyed (column, row): CSC order
    keys = sorted(set(entries) | {(j, i) for i, j in extra_entries})
    colptr = np.zeros(n + 1, dtype=np.int32)
    for j, _ in keys:
        colptr[j + 1] += 1
    colptr = np.cumsum(colptr).astype(np.int32)
    rowidx = np.array([i for _, i in keys], dtype=np.int32)
    slot = {k: s for s, k in enumerate(keys)}
    jac = tuple((slot[k], e) for k, e in sorted(entries.items()))
    fns = codegen.ModelFunctions(n=n, n_params=n_params, n_modes=n_modes, residuals=tuple(residuals),
                                 jacobian=jac, nnz=len(keys), events=tuple(events), outputs=tuple(outputs),
                                 resets=tuple(tuple(r) for r in resets), kernels=tuple(kernels))
    return fns, colptr, rowidx


def slot_of(colptr, rowidx, i: int, j: int) -> int:
    """The slot of entry (row i, column j) in a CSC pattern."""
    lo, hi = int(colptr[j]), int(colptr[j + 1])
    hits = np.nonzero(np.asarray(rowidx[lo:hi]) == i)[0]
    if not len(hits):
        raise KeyError((i, j))
    return lo + int(hits[0])


def reference_session(fns, prob):
    """The scikit-sundae reference session on the generated Python of ``fns`` (it needs only the
    system's ``python_source()`` when there are no external blocks)."""
    from cosim.solver.reference import ReferenceSession
    source = codegen.python_source(fns)
    shim = types.SimpleNamespace(python_source=lambda: source, functions=fns)
    return ReferenceSession(shim, prob)

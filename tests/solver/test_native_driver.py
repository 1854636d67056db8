"""The native IDA driver (cosim/solver/native/ida_driver.c) behind its handle, through the ctypes front
end (cosim/solver/native/backend.py: NativeModel.session(problem) -> start / advance / stats / outputs /
residual / jacobian / set_params / close), and the reference session (cosim/solver/reference.py)
that mirrors it.

Models are hand-written C on the ABI of cosim/solver/native/cosim_model.h (tests/native_models.py), or
expressions whose generated C and Python drive the two backends. Problems are built directly.

Covered:
* accuracy against closed forms: exponential decay, an index-1 DAE after consistent
  initialisation (IDACalcIC), a relay oscillator's event log, a bouncing ball with a state
  reset at the root, x' = u with time-scheduled mode changes, the heat equation by lines;
* bitwise agreement with scikit-sundae: a raw sksundae loop and the ReferenceSession (rows,
  events, counters);
* events: directions, logging events, spurious roots, a mode switch exactly at an output time, a
  time event at an output time (the row holds the post-event state), event-log-full, chatter;
* failures: a failing step keeps the rows, IDACalcIC failure message;
* the session: chunked advancing is bitwise chunk-size independent, the event buffer of
  cosim_advance is respected, set_params + start equals a fresh session, residual/Jacobian
  evaluation, outputs only where wanted;
* linear solvers: dense, band and sparse take the same steps and agree to rounding;
* the build: cache (in process and on disk), concurrent builds, compile errors and missing ABI
  functions -> NativeUnavailable.
"""

import ctypes
import math
import os
import subprocess
import sys
import textwrap
import uuid

import numpy as np
import pytest

from cosim.compiler import codegen
from cosim.core import expr as E
from cosim.solver.native import backend as nb
from cosim.solver.native import library as native_library

import native_models as M
from native_models import Event, T, mode, p, y, yp

TESTS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ROOT = os.path.dirname(TESTS)
EPS = np.finfo(float).eps


@pytest.fixture(scope="module", autouse=True)
def toolchain(tmp_path_factory):
    if nb.compiler() is None:
        pytest.skip("no C compiler")
    try:
        nb.find_sundials()
    except nb.NativeUnavailable as exc:
        pytest.skip(f"SUNDIALS libraries not available: {exc.reason}")
    if os.environ.get("COSIM_CACHE_DIR"):     # share the caller's compiled-model cache
        yield
        return
    os.environ["COSIM_CACHE_DIR"] = str(tmp_path_factory.mktemp("cosim_native_cache"))
    yield
    os.environ.pop("COSIM_CACHE_DIR", None)


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    """A cache directory of this test alone (nothing else builds into it)."""
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    return tmp_path


_models = {}


def get_model(src) -> nb.NativeModel:
    if src not in _models:
        _models[src] = nb.build(src)
    return _models[src]


def solve(src, prob, y0, yp0=None, mode0=(), **kw) -> dict:
    session = get_model(src).session(prob)
    try:
        return M.run(session, y0, yp0, mode0, **kw)
    finally:
        session.close()


# ---------------------------------------------------------------------------------------------
# models
# ---------------------------------------------------------------------------------------------
# y' = -k y  ->  y = y(0) exp(-k t)
DECAY = M.model_src(
    residual="res[0] = yp[0] + p[0]*y[0];",
    jacobian="J[0] = p[0] + cj;",
    outputs="if (want[0]) out[0] = 2.0*y[0]; if (want[1]) out[1] = t + (double)mode[0];",
)

# y0' = -k y1 ; 0 = y1 - 2 y0   ->  y0 = y0(0) exp(-2 k t), y1 = 2 y0
DAE = M.model_src(
    residual="res[0] = yp[0] + p[0]*y[1]; res[1] = y[1] - 2.0*y[0];",
    jacobian=("J[0*2+0] = cj; J[1*2+0] = p[0];"      # d res0 / d y0, d y1
              " J[0*2+1] = -2.0; J[1*2+1] = 1.0;"),   # d res1 / d y0, d y1
)

# relay oscillator: x' = a - u b, u flips 0->1 when x rises through 1 and 1->0 when x falls
# through 0 (arming root functions), plus a logging root at t = 0.8 (no action) and a
# never-matching ("spurious") transition at x = 0.5.
RELAY_A, RELAY_B, RELAY_LOG = 1.0, 3.0, 0.8
RELAY = M.model_src(
    residual="res[0] = yp[0] - (p[0] - (double)mode[0]*p[1]);",
    jacobian="J[0] = cj;",
    events=("g[0] = mode[0] == 0 ? y[0] - 1.0 : -1.0;"
            " g[1] = mode[0] == 1 ? y[0] : 1.0;"
            " g[2] = t - 0.8;"
            " g[3] = y[0] - 0.5;"),
    outputs="if (want[0]) out[0] = y[0]; if (want[1]) out[1] = (double)mode[0];",
)
RELAY_EVENTS = [Event(1, 0, ((0, 1),)), Event(-1, 0, ((1, 0),)), Event(0), Event(1, 0, ((7, 0),))]

# Zeno relay: x' = 1 - 2u, thresholds +-w(t), w = 1 - c t shrink to 0 at t = 1/c
CHATTER = M.model_src(
    residual="res[0] = yp[0] - (1.0 - 2.0*(double)mode[0]);",
    jacobian="J[0] = cj;",
    events=("double w = 1.0 - p[0]*t;"
            " g[0] = mode[0] == 0 ? y[0] - w : -1.0;"
            " g[1] = mode[0] == 1 ? y[0] + w : 1.0;"),
)

NANMODEL = M.model_src(
    residual="res[0] = yp[0] + p[0]*y[0] + (t > 1.0 ? NAN : 0.0);",
    jacobian="J[0] = p[0] + cj;",
)

# x' = 1 + u; a root at t = 1 switches u 0 -> 1
CLOCK = M.model_src(
    residual="res[0] = yp[0] - (1.0 + (double)mode[0]);",
    jacobian="J[0] = cj;",
    events="g[0] = t - 1.0;",
)

# x' = u, u switched by time events (te_time / te_action)
SWITCH = M.model_src(
    residual="res[0] = yp[0] - (double)mode[0];",
    jacobian="J[0] = cj;",
    outputs="if (want[0]) out[0] = (double)mode[0];",
)

# bouncing ball: h' = v, v' = -g; at h = 0 falling, reset 0: v := -e v
BALL = M.model_src(
    residual="res[0] = yp[0] - y[1]; res[1] = yp[1] + p[0];",
    jacobian="J[0*2+0] = cj; J[1*2+0] = -1.0; J[1*2+1] = cj;",
    events="g[0] = y[0];",
    reset="if (k == 0) y[1] = -p[1] * y[1];",
)

# x' = 1 with a logging root every 0.1 s (sin(10 pi (t - 0.05)) = 0 at 0.05, 0.15, ...)
PULSE = M.model_src(
    residual="res[0] = yp[0] - 1.0;",
    jacobian="J[0] = cj;",
    events="g[0] = sin(31.41592653589793 * (t - 0.05));",
)


def relay_problem(**kw):
    kw.setdefault("events", RELAY_EVENTS)
    return M.problem(1, t_end=9.7, dt=0.1, rtol=1e-8, atol=1e-10, params=[RELAY_A, RELAY_B], n_modes=1,
                     n_outputs=2, **kw)


# ---------------------------------------------------------------------------------------------
def test_find_sundials_and_compiler():
    libs = nb.find_sundials()
    for k in ("core", "ida", "nvecserial", "sunmatrixdense", "sunlinsoldense", "sunmatrixband",
              "sunlinsolband", "sunmatrixsparse", "sunlinsolsuperlumt"):
        assert os.path.isfile(libs[k]), k
    assert os.path.isdir(libs["libdir"])
    assert nb.compiler()


def test_decay_accuracy_and_outputs():
    k, rtol, atol = 0.5, 1e-6, 1e-8
    prob = M.problem(1, t_end=3.0, dt=0.06, rtol=rtol, atol=atol, params=[k], n_modes=1, n_outputs=2)
    r = solve(DECAY, prob, [1.0], mode0=[3], want=[1, 1])
    st = r["stats"]
    assert r["status"] == 1 and st["status"] == 1 and st["message"] == ""
    assert st["n_done"] == 51 == prob.n_out and r["y"].shape == (51, 1)
    t_out = np.array([prob.output_time(i) for i in range(prob.n_out)])
    assert np.array_equal(r["t"], t_out) and r["t"][-1] == 3.0
    y_true = np.exp(-k * t_out)                       # closed form of y' = -k y
    err = np.abs((r["y"][:, 0] - y_true) / (atol + rtol * np.abs(y_true)))
    assert err.max() < 5
    # consistent yp0 from IDACalcIC
    assert r["yp"][0, 0] == pytest.approx(-k, rel=1e-6)
    assert st["steps"] > 0 and st["res_evals"] > st["steps"] and st["jac_evals"] > 0
    assert st["reinits"] == 0 and st["n_events"] == 0
    assert np.array_equal(r["modes"], np.full((51, 1), 3))
    # outputs computed in C on the stored rows, each with its own mode
    assert r["outputs"].shape == (51, 2)
    assert np.array_equal(r["outputs"][:, 0], 2.0 * r["y"][:, 0])
    assert np.array_equal(r["outputs"][:, 1], t_out + 3.0)


def test_outputs_only_where_wanted():
    prob = M.problem(1, t_end=1.0, dt=0.5, params=[1.0], n_modes=1, n_outputs=2)
    s = get_model(DECAY).session(prob)
    r = M.run(s, [1.0], mode0=[0])
    out = s.outputs(r["t"], r["y"], r["yp"], np.array([[0], [1], [2]], np.int32), [0, 1])
    assert np.isnan(out[:, 0]).all()
    assert np.array_equal(out[:, 1], r["t"] + np.array([0.0, 1.0, 2.0]))
    s.close()


def test_decay_matches_sksundae_bitwise():
    """Same call sequence as a raw scikit-sundae loop -> same steps, same numbers (residual
    and Jacobian evaluations, rows)."""
    ida_mod = pytest.importorskip("sksundae.ida")
    k, rtol, atol = 0.7, 1e-6, 1e-8
    prob = M.problem(1, t_end=5.0, dt=0.1, rtol=rtol, atol=atol, params=[k])
    r = solve(DECAY, prob, [1.0])

    def resfn(t, y, yp, res):
        res[0] = yp[0] + k * y[0]

    def jacfn(t, y, yp, res, cj, JJ):
        JJ[0, 0] = k + cj

    s = ida_mod.IDA(resfn, rtol=rtol, atol=np.array([atol]), algebraic_idx=None,
                    calc_initcond="yp0", calc_init_dt=0.01, linsolver="dense",
                    jacfn=jacfn, max_num_steps=20000)
    res0 = s.init_step(0.0, np.array([1.0]), np.array([0.0]))
    ys, yps = [res0.y], [res0.yp]
    for tk in r["t"][1:]:
        o = s.step(tk, method="normal", tstop=prob.t_end)
        assert o.status >= 0
        ys.append(o.y)
        yps.append(o.yp)
    assert o.nfev == r["stats"]["res_evals"]
    assert o.njev == r["stats"]["jac_evals"]
    assert np.array_equal(np.array(ys), r["y"])
    assert np.array_equal(np.array(yps), r["yp"])


def test_dae_consistent_initialisation():
    k, rtol, atol = 0.5, 1e-7, 1e-9
    prob = M.problem(2, t_end=3.0, dt=0.1, rtol=rtol, atol=atol, id=[1.0, 0.0], params=[k])
    r = solve(DAE, prob, [1.0, 0.0])
    st = r["stats"]
    assert st["status"] == 1, st["message"]
    # CalcIC (YA_YDP_INIT) fixed the algebraic y1 and the derivative y0', kept y0
    assert r["y"][0, 0] == 1.0
    assert r["y"][0, 1] == pytest.approx(2.0, abs=1e-8)
    assert r["yp"][0, 0] == pytest.approx(-2.0 * k, rel=1e-7)
    y_true = np.exp(-2.0 * k * r["t"])               # closed form of the reduced ODE
    err = np.abs((r["y"][:, 0] - y_true) / (atol + rtol * y_true))
    assert err.max() < 5
    # the algebraic constraint holds to the Newton tolerance
    assert np.allclose(r["y"][:, 1], 2.0 * r["y"][:, 0], rtol=1e-6, atol=1e-8)
    assert r["modes"].shape == (31, 0)


def test_residual_and_jacobian_evaluation():
    # cosim_eval_residual / cosim_eval_jacobian: the values in the (dense) pattern order
    k, cj = 0.5, 7.0
    s = get_model(DAE).session(M.problem(2, id=[1.0, 0.0], params=[k]))
    yv, ypv = np.array([0.3, -1.1]), np.array([2.0, 5.0])
    assert np.array_equal(s.residual(0.2, yv, ypv), [ypv[0] + k * yv[1], yv[1] - 2.0 * yv[0]])
    jv = s.jacobian(0.2, yv, ypv, cj)
    assert np.array_equal(jv.reshape(2, 2, order="F"), [[cj, k], [-2.0, 1.0]])   # jv[j*n + i] = J[i, j]
    s.close()


def relay_expected(t_end):
    """Closed-form event log: x = a t rises 0 -> 1 in 1/a, falls 1 -> 0 in 1/(b - a)."""
    rise, fall = 1.0 / RELAY_A, 1.0 / (RELAY_B - RELAY_A)
    ev, t, u = [], 0.0, 0
    while True:
        t += rise if u == 0 else fall
        if t > t_end:
            break
        ev.append((t, 0 if u == 0 else 1, 1 if u == 0 else -1))
        u = 1 - u
    ev.append((RELAY_LOG, 2, 1))
    ev.sort()
    # spurious: upward crossings of x = 0.5
    n_spur = sum(1 for i in range(100) if i * (rise + fall) + 0.5 * rise <= t_end)
    return ev, n_spur


def test_relay_events_and_log():
    prob = relay_problem()
    s = get_model(RELAY).session(prob)
    r = M.run(s, [0.0], mode0=[0], want=[1, 1])
    st = r["stats"]
    assert st["status"] == 1, st["message"]
    assert st["n_done"] == prob.n_out == len(r["t"])
    ev, n_spur = relay_expected(prob.t_end)
    assert len(r["event_time"]) == len(ev) == st["n_events"]
    assert np.allclose(r["event_time"], [e[0] for e in ev], atol=1e-9, rtol=0)   # rtol = 1e-8
    assert list(r["event_index"]) == [e[1] for e in ev]
    assert list(r["event_direction"]) == [e[2] for e in ev]
    assert st["spurious_roots"] == n_spur
    assert st["reinits"] == len(ev) - 1   # all but the logging event
    # modes and states on the output grid follow the closed form
    period = 1.0 / RELAY_A + 1.0 / (RELAY_B - RELAY_A)
    ph = np.mod(r["t"], period)
    x_true = np.where(ph < 1.0 / RELAY_A, RELAY_A * ph, 1.0 - (RELAY_B - RELAY_A) * (ph - 1.0 / RELAY_A))
    away = np.min(np.abs(ph[:, None] - np.array([0.0, 1.0 / RELAY_A, period])[None, :]), axis=1) > 1e-6
    u_true = (ph >= 1.0 / RELAY_A).astype(int)
    assert np.array_equal(r["modes"][away, 0], u_true[away])
    assert np.allclose(r["y"][:, 0], x_true, atol=1e-9)
    assert np.array_equal(r["outputs"][:, 1], r["modes"][:, 0].astype(float))
    t_last, y_last, _, mode_last = s.state()
    assert t_last == prob.t_end and mode_last[0] == r["modes"][-1, 0] and y_last[0] == r["y"][-1, 0]
    s.close()


def sksundae_mirror(res, jac, events, ev_direction, ev_slot, trans, t_out, y0, rtol, atol, mode0):
    """The driver's loop (no time events) written with sksundae: IDASolve(t_k, tstop = t_end),
    mode transitions at roots, re-initialisation (IDAReInit + IDACalcIC) after a change, a stop
    at the requested output time stored as that row. res/jac/events take the live mode list."""
    ida_mod = pytest.importorskip("sksundae.ida")
    mode = list(mode0)
    n_events = len(ev_direction)

    def eventsfn(t, y, yp, g):
        events(t, y, yp, g, mode)

    eventsfn.direction = list(ev_direction)
    eventsfn.terminal = [False] * n_events
    t_end = t_out[-1]
    s = ida_mod.IDA(lambda t, y, yp, r: res(t, y, yp, r, mode), rtol=rtol, atol=np.asarray(atol, float),
                    algebraic_idx=None, calc_initcond="yp0", calc_init_dt=0.01, linsolver="dense",
                    jacfn=lambda t, y, yp, r, cj, JJ: jac(t, y, yp, cj, JJ, mode), eventsfn=eventsfn,
                    num_events=n_events, max_num_steps=20000)
    o = s.init_step(t_out[0], np.asarray(y0, float), np.zeros(len(y0)))
    rows, modes, log, total_nfev, spur = [o.y], [list(mode)], [], 0, 0
    k, calls = 1, 0
    while k < len(t_out):
        calls += 1
        assert calls < 10 * len(t_out)
        o = s.step(t_out[k], method="normal", tstop=t_end)
        assert o.status >= 0
        if o.status == 2:
            info = o.i_events[-1]
            changed = False
            for i in range(n_events):
                if info[i] == 0:
                    continue
                if ev_slot[i] < 0:
                    log.append((o.t, i, int(info[i])))
                    continue
                hit = [to for fr, to in trans[i] if fr == mode[ev_slot[i]]]
                if not hit:
                    spur += 1
                    continue
                mode[ev_slot[i]] = hit[0]
                log.append((o.t, i, int(info[i])))
                changed = True
            if changed:
                total_nfev += o.nfev
                o = s.init_step(o.t, o.y, o.yp)
            tdist = abs(t_out[k] - o.t)
            if tdist == 0.0 or tdist < 2 * EPS * (abs(o.t) + abs(t_out[k])):
                rows.append(o.y)
                modes.append(list(mode))
                k += 1
            continue
        rows.append(o.y)
        modes.append(list(mode))
        k += 1
    total_nfev += o.nfev
    return dict(y=np.array(rows), modes=np.array(modes), log=log, nfev=total_nfev, spurious=spur)


def assert_mirrors(r, ref):
    assert np.array_equal(r["event_time"], [e[0] for e in ref["log"]])
    assert list(r["event_index"]) == [e[1] for e in ref["log"]]
    assert list(r["event_direction"]) == [e[2] for e in ref["log"]]
    assert r["stats"]["spurious_roots"] == ref["spurious"]
    assert np.array_equal(ref["y"], r["y"])
    assert np.array_equal(ref["modes"], r["modes"])
    assert r["stats"]["res_evals"] == ref["nfev"]


def test_relay_matches_sksundae_reference_loop():
    """Same event times, rows and total residual evaluations (summed over re-initialised
    segments) as the loop written with raw sksundae."""
    a, b = RELAY_A, RELAY_B
    prob = relay_problem()
    r = solve(RELAY, prob, [0.0], mode0=[0])

    def res(t, y, yp, rr, mode):
        rr[0] = yp[0] - (a - float(mode[0]) * b)

    def jac(t, y, yp, cj, JJ, mode):
        JJ[0, 0] = cj

    def events(t, y, yp, g, mode):
        g[0] = y[0] - 1.0 if mode[0] == 0 else -1.0
        g[1] = y[0] if mode[0] == 1 else 1.0
        g[2] = t - RELAY_LOG
        g[3] = y[0] - 0.5

    ref = sksundae_mirror(res, jac, events, [1, -1, 0, 1], [0, 0, -1, 0], [[(0, 1)], [(1, 0)], [], [(7, 0)]],
                          r["t"], [0.0], prob.rtol, prob.atol, [0])
    assert r["t"][8] == RELAY_LOG       # the logging root exactly on an output time
    assert_mirrors(r, ref)


def test_mode_switch_exactly_at_output_time():
    """A root at t == t_out[k]: IDA reports it at tret == tout; the re-initialised state is
    stored as row k (IDASolve would refuse the same tout again)."""
    prob = M.problem(1, t_end=2.0, dt=0.1, rtol=1e-8, atol=1e-10, n_modes=1, events=[Event(1, 0, ((0, 1),))])
    assert prob.output_time(10) == 1.0
    r = solve(CLOCK, prob, [0.0], mode0=[0])
    st = r["stats"]
    assert st["status"] == 1, st["message"]
    assert st["n_done"] == 21 and st["reinits"] == 1
    assert list(r["event_time"]) == [1.0]
    assert r["modes"][10, 0] == 1 and r["modes"][9, 0] == 0
    assert r["yp"][10, 0] == pytest.approx(2.0, rel=1e-8)
    x_true = np.where(r["t"] <= 1.0, r["t"], 1.0 + 2.0 * (r["t"] - 1.0))
    assert np.allclose(r["y"][:, 0], x_true, atol=1e-7)

    def res(t, y, yp, rr, mode):
        rr[0] = yp[0] - (1.0 + float(mode[0]))

    def jac(t, y, yp, cj, JJ, mode):
        JJ[0, 0] = cj

    def events(t, y, yp, g, mode):
        g[0] = t - 1.0

    ref = sksundae_mirror(res, jac, events, [1], [0], [[(0, 1)]], r["t"], [0.0], 1e-8, [1e-10], [0])
    assert_mirrors(r, ref)


def test_event_log_full():
    r = solve(RELAY, relay_problem(max_events=3), [0.0], mode0=[0])
    st = r["stats"]
    assert r["status"] == st["status"] == get_model(RELAY).status["EVENT_LOG_FULL"]
    assert "event log full" in st["message"]
    assert st["n_events"] == 3 and len(r["event_time"]) == 3
    # log: 0.8 (logging root), 1.0 (up), 1.5 (down); the 4th, the rise at 2.5, overflows
    assert st["t_fail"] == pytest.approx(2.5, abs=1e-6)
    assert st["fail_event"] == 0
    assert 0 < st["n_done"] == len(r["t"]) < 98
    assert np.all(r["t"] <= st["t_fail"])


def chatter_expected(c, window, warn, cmax):
    """Switching times of the Zeno relay in closed form: in mode 0, x = x_k + (t - t_k) meets
    w = 1 - c t at t = (1 - x_k + t_k) / (1 + c); in mode 1, x = x_k - (t - t_k) meets -w at
    t = (x_k + t_k + 1) / (1 + c). Then the chatter guard's count (changes within the window)."""
    times, t, x, u = [], 0.0, 0.0, 0
    for _ in range(40):
        if u == 0:
            t_new = (1.0 - x + t) / (1.0 + c)
            x = x + (t_new - t)
        else:
            t_new = (x + t + 1.0) / (1.0 + c)
            x = x - (t_new - t)
        t = t_new
        times.append(t)
        u = 1 - u
    warn_at = stop_at = None
    for j, tj in enumerate(times):
        d = [tj - ti for ti in times[:j + 1]]
        cnt = sum(1 for v in d if v <= window)
        # the test must not sit on a window boundary
        assert min(abs(v - window) for v in d) > 1e-5
        if warn_at is None and cnt > warn:
            warn_at = j
        if cnt > cmax:
            stop_at = j
            break
    return times, warn_at, stop_at


def test_chatter_detection():
    c, window, warn, cmax = 0.5, 0.05, 2, 4
    times, warn_at, stop_at = chatter_expected(c, window, warn, cmax)
    prob = M.problem(1, t_end=1.99999, dt=1.99999 / 40, rtol=1e-10, atol=1e-12, params=[c], n_modes=1,
                     events=[Event(1, 0, ((0, 1),)), Event(-1, 0, ((1, 0),))],
                     chatter_window=window, chatter_warn=warn, chatter_max=cmax)
    r = solve(CHATTER, prob, [0.0], mode0=[0])
    st = r["stats"]
    assert st["status"] == get_model(CHATTER).status["CHATTER"], st["message"]
    assert "chattering" in st["message"]
    assert st["fail_event"] == stop_at % 2
    assert st["t_fail"] == pytest.approx(times[stop_at], abs=1e-7)
    assert st["warn_event"] == warn_at % 2
    assert st["warn_time"] == pytest.approx(times[warn_at], abs=1e-7)
    assert st["n_events"] == stop_at + 1
    assert np.allclose(r["event_time"], times[:stop_at + 1], atol=1e-7)
    assert list(r["event_index"]) == [j % 2 for j in range(stop_at + 1)]
    assert 0 < st["n_done"] == len(r["t"]) < prob.n_out
    assert np.all(r["t"] <= st["t_fail"])


def test_failure_keeps_rows():
    k = 0.7
    prob = M.problem(1, t_end=2.0, dt=0.1, rtol=1e-6, atol=1e-8, params=[k], max_num_steps=2000)
    r = solve(NANMODEL, prob, [1.0])
    st = r["stats"]
    assert r["status"] < 0 and st["status"] == r["status"]
    assert st["message"]                   # SUNDIALS message captured
    assert st["t_fail"] == pytest.approx(1.0, abs=1e-3)
    assert st["fail_var"] == 0
    assert 10 <= st["n_done"] <= 11
    assert r["y"].shape == (st["n_done"], 1)
    assert np.all(np.isfinite(r["y"]))
    assert np.allclose(r["y"][:, 0], np.exp(-k * r["t"]), rtol=1e-4)


def test_calcic_failure_message():
    # residual NaN everywhere: consistent initialisation must fail cleanly
    src = M.model_src(residual="res[0] = yp[0] + NAN*y[0];", jacobian="J[0] = cj;")
    s = get_model(src).session(M.problem(1, t_end=1.0, dt=1.0))
    status = s.start([1.0], [0.0], [])
    st = s.stats()
    assert status < 0 and st["status"] == status
    assert "consistent initialisation failed" in st["message"]
    assert st["t_fail"] == 0.0 and st["n_done"] == 0
    chunk = s.advance(10)                  # a failed start stays failed: no rows
    assert chunk["status"] == status and len(chunk["t"]) == 0 and chunk["y"].shape == (0, 1)
    s.close()


def test_the_drivers_status_codes_are_the_abi_modules():
    """cosim.solver.abi reads cosim_model.h; the compiled driver answers from the same defines."""
    from cosim.solver import abi
    lib = get_model(DECAY)._lib
    assert nb.status_codes(lib) == abi.STATUS
    assert get_model(DECAY).status == abi.STATUS
    assert lib.cosim_driver_abi_version() == abi.ABI_VERSION
    assert lib.cosim_status_code(b"NO_SUCH_STATUS") not in abi.STATUS.values()


def test_status_codes_agree_between_the_backends():
    # the driver's codes are read from C (cosim_model.h); the reference backend's are Python
    from cosim.solver import reference as rb
    codes = get_model(DECAY).status
    for name in ("RUNNING", "FINISHED", "CHATTER", "EVENT_LOG_FULL", "BLOCK_FAILED", "INIT_FAILED"):
        assert codes[name] == getattr(rb, name), name


def init_failure_functions():
    """x' = 1; the residual is NaN in mode 1, which a root at t = 1 switches on: the consistent
    re-initialisation after the switch must fail (and at the start when mode0 = 1)."""
    return M.functions([yp(0) - 1.0 + E.where(E.eq(mode(0), 1.0), E.number(float("nan")), 0.0)],
                       events=[T - 1.0], n_modes=1)


@pytest.mark.parametrize("where", ["start", "after-event"])
def test_calcic_failure_is_init_failed_on_both_backends(where):
    # cosim_model.h: COSIM_INIT_FAILED "consistent initialisation (IDACalcIC) failed"
    fns, colptr, rowidx = init_failure_functions()
    prob = M.problem(1, t_end=2.0, dt=0.1, rtol=1e-8, atol=1e-10, n_modes=1, events=[Event(1, 0, ((0, 1),))],
                     pattern=(colptr, rowidx))
    mode0 = [1] if where == "start" else [0]
    native, ref = both_backends(fns, prob, [0.0], mode0=mode0)
    t_fail = 0.0 if where == "start" else 1.0
    for r in (native, ref):
        st = r["stats"]
        assert "consistent initialisation failed" in st["message"]
        assert st["t_fail"] == t_fail
        assert len(r["t"]) == (0 if where == "start" else 10)      # the rows before the switch
        assert r["event_time"].tolist() == ([] if where == "start" else [1.0])
    init_failed = get_model(DECAY).status["INIT_FAILED"]
    assert (native["status"], ref["status"]) == (init_failed, init_failed)


# ---------------------------------------------------------------------------------------------
# the session
# ---------------------------------------------------------------------------------------------
CHUNK_KEYS = ("t", "y", "yp", "modes", "event_time", "event_index", "event_direction")
COUNTERS = ("steps", "res_evals", "jac_evals", "nonlin_iters", "nonlin_conv_fails", "err_test_fails", "root_evals",
            "reinits", "n_events", "spurious_roots", "time_events", "status")


def test_chunked_advance_is_bitwise_identical():
    # the relay with root events (transitions, logging, spurious) and two time events
    prob = relay_problem(time_events=[(0.35, Event()), (2.05, Event())])
    runs = {chunk: solve(RELAY, prob, [0.0], mode0=[0], chunk=chunk) for chunk in (1, 7, prob.n_out)}
    assert runs[1]["calls"] == prob.n_out and runs[prob.n_out]["calls"] == 1
    whole = runs[prob.n_out]
    assert whole["stats"]["status"] == 1 and whole["stats"]["time_events"] == 2
    for chunk, r in runs.items():
        for key in CHUNK_KEYS:
            assert np.array_equal(r[key], whole[key]), (chunk, key)
        for key, value in whole["stats"].items():
            assert r["stats"][key] == value or (value != value and r["stats"][key] != r["stats"][key]), (chunk, key)


def advance_raw(session, max_rows, max_ev, guard=32):
    """cosim_advance with an event buffer of max_ev entries followed by ``guard`` sentinel entries
    (that the driver must never write). Returns the chunk as NativeSession.advance does, with the
    whole event-time buffer as "buffer"."""
    n = session.n
    t, yv, ypv = np.empty(max_rows), np.empty((max_rows, n)), np.empty((max_rows, n))
    modes = np.zeros((max_rows, max(session.n_modes, 1)), np.int32)
    ev_t = np.full(max_ev + guard, -7.0)
    ev_i, ev_d = np.zeros(max_ev + guard, np.int32), np.zeros(max_ev + guard, np.int32)
    chunk = native_library._Chunk(max_rows=max_rows, t=t.ctypes.data, y=yv.ctypes.data, yp=ypv.ctypes.data,
                                  mode=modes.ctypes.data, max_ev=max_ev, ev_t=ev_t.ctypes.data,
                                  ev_i=ev_i.ctypes.data, ev_d=ev_d.ctypes.data)
    status = session.lib.cosim_advance(session._handle, ctypes.byref(chunk))
    k, e = chunk.n_rows, chunk.n_ev
    return {"status": status, "t": t[:k], "y": yv[:k], "yp": ypv[:k], "modes": modes[:k, :session.n_modes],
            "event_time": ev_t[:e], "event_index": ev_i[:e], "event_direction": ev_d[:e], "buffer": ev_t}


def advance_all_raw(session, max_rows, max_ev, max_calls):
    """Advance to the end through advance_raw; the chunks concatenated (and the call count)."""
    parts = []
    for _ in range(max_calls):
        parts.append(advance_raw(session, max_rows, max_ev))
        if parts[-1]["status"] != 0:
            break
    out = {key: np.concatenate([c[key] for c in parts]) for key in CHUNK_KEYS}
    out.update(status=parts[-1]["status"], calls=len(parts))
    return out


def test_event_limited_chunks_are_bitwise_identical():
    # a small event buffer (one entry above the documented minimum n_events + n_time_events + 1)
    # and room for all rows: every chunk but the last ends on the event limit; together the
    # chunks are the run of one big chunk
    prob = relay_problem(time_events=[(0.35, Event()), (2.05, Event())])
    whole = solve(RELAY, prob, [0.0], mode0=[0])
    s = get_model(RELAY).session(prob)
    s.start([0.0], [0.0], [0])
    n_ev = len(whole["event_time"])
    max_ev = prob.n_root_events + len(prob.te_time) + 2
    small = advance_all_raw(s, prob.n_out, max_ev, prob.n_out + n_ev + 2)
    stats = s.stats()
    s.close()
    assert small["status"] == 1 and small["calls"] >= 3
    for key in CHUNK_KEYS:
        assert np.array_equal(small[key], whole[key]), key
    for key in COUNTERS:
        assert stats[key] == whole["stats"][key], key


def test_event_limited_chunks_make_progress_at_the_documented_minimum_buffer():
    # cosim_advance: "the event buffer (max_ev, at least n_events + n_time_events + 1 entries)".
    # With that many entries every call must still advance; all calls together give the run of
    # one big chunk.
    prob = relay_problem()
    whole = solve(RELAY, prob, [0.0], mode0=[0])
    s = get_model(RELAY).session(prob)
    s.start([0.0], [0.0], [0])
    max_ev = prob.n_root_events + len(prob.te_time) + 1
    r = advance_all_raw(s, prob.n_out, max_ev, prob.n_out + len(whole["event_time"]) + 2)
    s.close()
    assert r["status"] == 1, f"no progress: {len(r['t'])} rows after {r['calls']} calls"
    for key in CHUNK_KEYS:
        assert np.array_equal(r[key], whole[key]), key


def test_advance_never_writes_past_the_event_buffer():
    # one logging root every 0.1 s (0.05, 0.15, 0.25, ...) and four time events at t = 0.3:
    # max_ev = n_events + n_time_events + 1 = 6 (the documented minimum); after the three roots
    # before 0.3 one stop on the time events logs four more entries
    prob = M.problem(1, t_end=1.0, dt=1.0, rtol=1e-8, atol=1e-10, max_step=0.01, events=[Event(0)],
                     time_events=[(0.3, Event())] * 4)
    s = get_model(PULSE).session(prob)
    s.start([0.0], [0.0], [])
    max_ev = prob.n_root_events + len(prob.te_time) + 1
    chunk = advance_raw(s, prob.n_out, max_ev)
    s.close()
    n_ev = len(chunk["event_time"])
    assert n_ev <= max_ev, f"cosim_advance logged {n_ev} events into a buffer of {max_ev}"
    assert np.all(chunk["buffer"][max_ev:] == -7.0), "entries written past max_ev"


def test_pulse_roots_and_simultaneous_time_events_are_all_logged():
    # the same model through the session (event buffer of its own size): every root of
    # sin(10 pi (t - 0.05)), i.e. t = 0.05 + 0.1 k, and the four time events at 0.3 in order
    prob = M.problem(1, t_end=1.0, dt=1.0, rtol=1e-8, atol=1e-10, max_step=0.01, events=[Event(0)],
                     time_events=[(0.3, Event())] * 4)
    r = solve(PULSE, prob, [0.0])
    roots = 0.05 + 0.1 * np.arange(10)
    assert np.allclose(r["event_time"][r["event_index"] == 0], roots, atol=1e-8, rtol=0)
    timed = r["event_index"] >= 1
    assert list(r["event_index"][timed]) == [1, 2, 3, 4] and np.all(r["event_time"][timed] == 0.3)
    assert r["stats"]["time_events"] == 4 and r["stats"]["reinits"] == 1


def test_time_events_hit_exactly_and_rows_at_them_hold_the_post_event_state():
    # x' = u, u: 0 -> 1 at t = 0.3, 1 -> 0 at t = 0.71 (time events: stop times, no root search);
    # closed form x = clip(t - 0.3, 0, 0.41). dt = 0.01 puts output rows on both times
    # (30 * 0.01 == 0.3 and 71 * 0.01 == 0.71 in binary64).
    rtol = 1e-8
    prob = M.problem(1, t_end=1.0, dt=0.01, rtol=rtol, atol=1e-10, n_modes=1, n_outputs=1,
                     time_events=[(0.3, Event(slot=0, transitions=((0, 1),))),
                                  (0.71, Event(slot=0, transitions=((1, 0),)))])
    r = solve(SWITCH, prob, [0.0], mode0=[0], want=[1])
    st = r["stats"]
    assert st["status"] == 1, st["message"]
    assert r["event_time"].tolist() == [0.3, 0.71]            # to the bit
    assert r["event_index"].tolist() == [0, 1] and r["event_direction"].tolist() == [0, 0]
    assert st["time_events"] == 2 and st["reinits"] == 2 and st["spurious_roots"] == 0
    x_true = np.clip(r["t"] - 0.3, 0.0, 0.41)
    assert np.abs(r["y"][:, 0] - x_true).max() <= rtol * 0.41
    k1, k2 = 30, 71
    assert r["t"][k1] == 0.3 and r["t"][k2] == 0.71
    assert r["modes"][k1 - 1, 0] == 0 and r["modes"][k1, 0] == 1 and r["yp"][k1, 0] == 1.0   # post-event
    assert r["modes"][k2 - 1, 0] == 1 and r["modes"][k2, 0] == 0 and r["yp"][k2, 0] == 0.0
    assert np.array_equal(r["outputs"][:, 0], r["modes"][:, 0].astype(float))


@pytest.mark.parametrize("dt", [0.02, 0.05, 0.07, 0.013])
def test_time_event_on_any_output_time_records_the_post_event_state(dt):
    # the time event placed on an output time (t0 + k dt as the driver computes it) of grids
    # that are not decimal-exact; tolerances from loose to tight
    base = M.problem(1, t_end=1.0, dt=dt)
    for k in (3, 10, base.n_out - 3):
        te = base.output_time(k)
        for rtol in (1e-4, 1e-8):
            prob = M.problem(1, t_end=1.0, dt=dt, rtol=rtol, atol=rtol * 1e-2, n_modes=1,
                             time_events=[(te, Event(slot=0, transitions=((0, 1),)))])
            r = solve(SWITCH, prob, [0.0], mode0=[0])
            assert len(r["t"]) == prob.n_out and r["event_time"].tolist() == [te]
            assert r["modes"][k - 1, 0] == 0 and r["modes"][k, 0] == 1, (k, rtol)


def test_state_reset_bouncing_ball():
    # h'' = -g from h0 at rest; at h = 0 (falling) v := -e v. Closed form (constant
    # acceleration between bounces): first impact t_1 = sqrt(2 h0 / g) at speed g t_1; each
    # bounce k scales the speed by e and the next flight lasts 2 e^k t_1, so
    # t_k = t_1 (1 + 2 (e + ... + e^(k-1))) = t_1 (1 + 2 e (1 - e^(k-1)) / (1 - e)),
    # and between bounces k and k+1 the energy h + v^2 / (2 g) is e^(2k) h0.
    g, e, h0, rtol = 9.81, 0.8, 1.0, 1e-8
    prob = M.problem(2, t_end=3.0, dt=0.01, rtol=rtol, atol=1e-10, params=[g, e], events=[Event(-1, reset=0)])
    r = solve(BALL, prob, [h0, 0.0])
    st = r["stats"]
    assert st["status"] == 1, st["message"]
    t1 = math.sqrt(2.0 * h0 / g)
    k = np.arange(1, 7)
    t_k = t1 * (1.0 + 2.0 * e * (1.0 - e ** (k - 1)) / (1.0 - e))
    assert t_k[-1] < prob.t_end < t1 * (1.0 + 2.0 * e * (1.0 - e ** 6) / (1.0 - e))   # 6 bounces
    assert len(r["event_time"]) == 6 == st["reinits"] and set(r["event_direction"]) == {-1}
    assert np.abs(r["event_time"] - t_k).max() <= 3 * rtol * t_k.max()
    bounces = np.searchsorted(r["event_time"], r["t"], side="right")
    energy = r["y"][:, 0] + r["y"][:, 1] ** 2 / (2.0 * g)
    assert np.abs(energy - h0 * e ** (2 * bounces)).max() <= 3 * rtol * h0
    assert r["y"][:, 0].min() > -1e-8                      # never (visibly) below the floor


def test_set_params_and_restart_equal_a_fresh_session():
    # same structure, new values: one handle, set_params + start, against a new handle; the
    # chatter guard's ring and the counters restart too (warnings in both runs)
    kw = dict(time_events=[(0.35, Event()), (2.05, Event())], chatter_window=0.7, chatter_warn=1, chatter_max=50)
    first, second = relay_problem(**kw), relay_problem(**kw)
    second.params = np.array([1.3, 2.9])
    model = get_model(RELAY)
    s = model.session(first)
    a = M.run(s, [0.0], mode0=[0])
    s.set_params(second.params, second.nominal, second.row_nominal)
    b = M.run(s, [0.0], mode0=[0])
    s.set_params(first.params, first.nominal, first.row_nominal)
    a2 = M.run(s, [0.0], mode0=[0])
    s.close()
    fresh = solve(RELAY, second, [0.0], mode0=[0])
    assert a["stats"]["warn_event"] >= 0 and fresh["stats"]["warn_event"] >= 0
    assert not np.array_equal(a["event_time"], fresh["event_time"])     # the values matter
    for x, ref in ((b, fresh), (a2, a)):
        for key in CHUNK_KEYS:
            assert np.array_equal(x[key], ref[key]), key
        for key, value in ref["stats"].items():
            assert x["stats"][key] == value or (value != value and x["stats"][key] != x["stats"][key]), key


# ---------------------------------------------------------------------------------------------
# models as expressions: generated C (native) and Python (reference), one Problem
# ---------------------------------------------------------------------------------------------
def both_backends(fns, prob, y0, mode0=(), want=None):
    model = get_model(codegen.c_source(fns))
    native = M.run(model.session(prob), y0, mode0=mode0, want=want)
    ref = M.run(M.reference_session(fns, prob), y0, mode0=mode0, want=want)
    return native, ref




def assert_same_run(native, ref):
    for key in CHUNK_KEYS:
        assert np.array_equal(native[key], ref[key]), key
    for key in COUNTERS:
        assert native["stats"][key] == ref["stats"][key], key
    assert native["stats"]["steps"] > 0


def relay_functions():
    return M.functions([yp(0) - (p(0) - mode(0) * p(1))],
                       events=[E.where(E.eq(mode(0), 0.0), y(0) - 1.0, -1.0), E.where(E.eq(mode(0), 1.0), y(0), 1.0),
                               T - RELAY_LOG, y(0) - 0.5],
                       outputs=[y(0), mode(0) * 1.0], n_params=2, n_modes=1)


def test_reference_session_mirrors_native_on_relay_with_time_events():
    fns, colptr, rowidx = relay_functions()
    prob = relay_problem(pattern=(colptr, rowidx), time_events=[(0.35, Event()), (2.05, Event())])
    native, ref = both_backends(fns, prob, [0.0], mode0=[0], want=[1, 1])
    assert_same_run(native, ref)
    assert np.array_equal(native["outputs"], ref["outputs"])
    assert native["stats"]["spurious_roots"] > 0 and native["stats"]["time_events"] == 2


def test_reference_session_mirrors_native_on_resets_and_time_switches():
    # the bouncing ball (reset at a root) and x' = u with the time-event switches, as expressions
    ball, cp, ri = M.functions([yp(0) - y(1), yp(1) + p(0)], events=[y(0)], resets=[[(1, -p(1) * y(1))]], n_params=2)
    prob = M.problem(2, t_end=3.0, dt=0.01, rtol=1e-8, atol=1e-10, params=[9.81, 0.8],
                     events=[Event(-1, reset=0)], pattern=(cp, ri))
    native, ref = both_backends(ball, prob, [1.0, 0.0])
    assert_same_run(native, ref)
    assert native["stats"]["reinits"] == 6
    switch, cp, ri = M.functions([yp(0) - mode(0) * 1.0], n_modes=1)
    prob = M.problem(1, t_end=1.0, dt=0.01, rtol=1e-8, atol=1e-10, n_modes=1, pattern=(cp, ri),
                     time_events=[(0.3, Event(slot=0, transitions=((0, 1),))),
                                  (0.71, Event(slot=0, transitions=((1, 0),)))])
    native, ref = both_backends(switch, prob, [0.0], mode0=[0])
    assert_same_run(native, ref)
    assert native["event_time"].tolist() == [0.3, 0.71]


def test_reference_session_chunks_and_restarts_like_native():
    # the reference session's own chunking and set_params + start, against the native session
    fns, colptr, rowidx = relay_functions()
    kw = dict(pattern=(colptr, rowidx), time_events=[(0.35, Event()), (2.05, Event())], chatter_window=0.7,
              chatter_warn=1, chatter_max=50)
    prob, other = relay_problem(**kw), relay_problem(**kw)
    other.params = np.array([1.3, 2.9])
    native = get_model(codegen.c_source(fns)).session(prob)
    ref = M.reference_session(fns, prob)
    whole = M.run(ref, [0.0], mode0=[0])
    assert_same_run(M.run(native, [0.0], mode0=[0]), whole)
    for chunk in (1, 7):
        assert_same_run(M.run(ref, [0.0], mode0=[0], chunk=chunk), whole)
    for session in (native, ref):
        session.set_params(other.params, other.nominal, other.row_nominal)
    again = M.run(native, [0.0], mode0=[0]), M.run(ref, [0.0], mode0=[0])
    fresh = M.run(M.reference_session(fns, other), [0.0], mode0=[0])
    assert_same_run(again[0], fresh)
    assert_same_run(again[1], fresh)
    assert not np.array_equal(fresh["event_time"], whole["event_time"])
    native.close()


def heat_functions(n=30):
    """u_t = u_xx on [0, 1] by lines, nodes x_i = i h, h = 1 / (n - 1): the two boundary values are
    algebraic unknowns (0 = u_0, 0 = u_{n-1}), the interior ones differential,
    u_i' = (u_{i-1} - 2 u_i + u_{i+1}) / h^2 (p0 = 1 / h^2). A tridiagonal DAE."""
    rows = [y(0)] + [yp(i) - p(0) * (y(i - 1) - 2.0 * y(i) + y(i + 1)) for i in range(1, n - 1)] + [y(n - 1)]
    return M.functions(rows, n_params=1)


def test_band_and_sparse_solvers_agree_with_dense_on_both_backends():
    # Closed form of the semi-discrete system (Dirichlet): u_i(t) = exp(lam t) sin(pi x_i) with
    # lam = -(4 / h^2) sin^2(pi h / 2), the lowest eigenpair of the second-difference matrix.
    # The boundary guess u_0 = 0.3 is inconsistent: IDACalcIC sets it to 0.
    n = 30
    fns, colptr, rowidx = heat_functions(n)
    assert M.bandwidths(colptr, rowidx) == (1, 1) and len(rowidx) == 3 * n - 4
    h = 1.0 / (n - 1)
    x = np.arange(n) * h
    u0 = np.sin(np.pi * x)
    u0[0], u0[-1] = 0.3, 0.0
    lam = -(4.0 / h ** 2) * np.sin(np.pi * h / 2.0) ** 2
    idv = np.ones(n)
    idv[0] = idv[-1] = 0.0
    runs = {}
    for solver in ("dense", "band", "sparse"):
        prob = M.problem(n, t_end=0.1, dt=0.01, rtol=1e-8, atol=1e-10, id=idv, params=[1.0 / h ** 2],
                         pattern=(colptr, rowidx), linear_solver=solver)
        assert (prob.mu, prob.ml) == (1, 1)
        runs["native", solver], runs["reference", solver] = both_backends(fns, prob, u0)
    base = runs["native", "dense"]
    exact = np.exp(lam * base["t"])[:, None] * np.sin(np.pi * x)[None, :]
    assert abs(base["y"][0, 0]) < 1e-15
    assert np.abs(base["y"] - exact).max() < 5e-8                  # a few rtol on amplitude 1
    scale = np.abs(base["y"]).max()
    for (backend, solver), r in runs.items():
        assert r["stats"]["status"] == 1
        for key in ("steps", "res_evals", "jac_evals", "nonlin_iters", "err_test_fails"):
            assert r["stats"][key] == base["stats"][key], (backend, solver, key)
        assert np.abs(r["y"] - base["y"]).max() <= 1e-12 * scale, (backend, solver)
    for solver in ("dense", "band", "sparse"):                     # same solver: same bits
        assert_same_run(runs["native", solver], runs["reference", solver])


SCENES = {
    "venting": lambda s: s.venting(initial_pressure=5e5, conductance=2e-10, volume=1e-5, duration=0.3, interval=0.01),
    "rigid-oscillator": lambda s: s.rigid_oscillator(duration=1.0),
    "valve-ramp": lambda s: s.valve_on_ramp(ramp_time=0.2),
}


@pytest.mark.parametrize("name", list(SCENES), ids=list(SCENES))
def test_scene_runs_take_the_same_steps_on_both_backends(name):
    import cosim
    import scenes
    from cosim.io.scene import loads

    sc = loads(SCENES[name](scenes))
    native = cosim.run(sc, backend="native")
    ref = cosim.run(sc, backend="reference")
    assert native.attrs["backend"] == "native" and ref.attrs["backend"] == "reference"
    sn, sr = native.attrs["stats"], ref.attrs["stats"]
    for key in ("steps", "res_evals", "jac_evals", "nonlin_iters", "err_test_fails", "n_events", "reinits"):
        assert sn[key] == sr[key], key
    assert sn["steps"] > 0
    assert np.array_equal(native.time, ref.time)
    for a, b in zip(native.variables, ref.variables):
        assert np.array_equal(a.data, b.data), a.name


# ---------------------------------------------------------------------------------------------
# build
# ---------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_build_cache(private_cache):
    src = DECAY + f"\n/* cache test {uuid.uuid4().hex} */\n"
    m1 = nb.build(src)
    assert not m1.cached and m1.build_seconds > 0 and m1.compile_seconds > 0
    m2 = nb.build(src)                    # in-process
    assert m2.cached and m2.build_seconds < 0.05 and m2.path == m1.path
    nb._loaded.pop((m1.key, str(private_cache)))     # force the on-disk cache path
    m3 = nb.build(src)
    assert m3.cached and m3.path == m1.path and m3.compile_seconds == 0.0
    assert m3.build_seconds < max(0.5, m1.build_seconds / 2)
    assert os.path.isfile(m1.path) and os.path.isfile(m1.path.with_suffix(".c"))
    assert not [q for q in os.listdir(private_cache) if q.startswith(".build-")]
    # the reloaded library works
    r = M.run(m3.session(M.problem(1, t_end=1.0, dt=1.0, params=[1.0], n_modes=1)), [1.0], mode0=[0])
    assert r["status"] == 1
    assert r["y"][-1, 0] == pytest.approx(math.exp(-1.0), rel=1e-4)


@pytest.mark.slow
def test_concurrent_builds(private_cache):
    """Two processes building the same new model at once both succeed."""
    src = DECAY + f"\n/* concurrent {uuid.uuid4().hex} */\n"
    code = textwrap.dedent(f"""
        import sys; sys.path[:0] = [{ROOT!r}, {TESTS!r}]
        from cosim.solver.native import backend as nb
        import native_models as M
        m = nb.build({src!r})
        r = M.run(m.session(M.problem(1, t_end=1.0, dt=1.0, params=[1.0], n_modes=1)), [1.0], mode0=[0])
        assert r["status"] == 1, r["stats"]
        print("ok", m.cached)
    """)
    env = dict(os.environ, COSIM_CACHE_DIR=str(private_cache))
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for proc in procs:
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        assert out.startswith("ok")
    assert not [q for q in os.listdir(private_cache) if q.startswith(".build-")]


def test_compile_error_is_native_unavailable():
    with pytest.raises(nb.NativeUnavailable) as ei:
        nb.build("this is not C;")
    assert "compile error" in ei.value.reason


@pytest.mark.slow
def test_model_without_every_abi_function_is_native_unavailable():
    # the driver links all five functions of cosim_model.h: a model lacking cosim_reset fails
    src = DECAY[:DECAY.index("void cosim_reset")] + f"/* {uuid.uuid4().hex} */\n"
    with pytest.raises(nb.NativeUnavailable) as ei:
        nb.build(src)
    assert "cosim_reset" in ei.value.reason


@pytest.mark.slow
def test_a_damaged_cached_driver_object_is_rebuilt(tmp_path, monkeypatch):
    """The driver's C files are compiled once per cache folder into objects (native_backend.driver_objects);
    a truncated object must not break every later build: the link fails, the objects are dropped and the
    sources compiled with the model instead, and the model runs natively."""
    import cosim
    from cosim.solver.native import backend as native_backend
    from cosim.io.scene import bundled, load
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    scene = load(bundled("oscillator"), {"experiment": {"duration": "1 s"}})
    first = cosim.run(scene)
    assert first.attrs["stats"]["backend"] == "native"
    objects = sorted(tmp_path.rglob("driver_*.o"))
    assert len(objects) == 1 + len(native_backend.DRIVER_EXTRA_C)     # ida_driver.c and its linear solvers
    for obj in objects:
        obj.write_bytes(b"not an object file")
    native_backend._built.clear()
    native_backend._loaded.clear()
    # another model (new C source): a compile that links the cached objects
    again = cosim.run(load(bundled("oscillator_benchmark"), {"experiment": {"duration": "1 s"}}))
    assert again.attrs["stats"]["backend"] == "native" and not again.attrs["stats"]["fallback"]
    assert again.attrs["stats"]["compile_time"] > 0
    assert all(not obj.exists() or obj.read_bytes() != b"not an object file" for obj in objects)

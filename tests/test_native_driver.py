"""Tests for the native C IDA driver (cosim/native/ida_driver.c) and its
ctypes front end (cosim/native_backend.py).  All models are hand-written C
sources implementing the generated-model ABI."""

import math
import os
import subprocess
import sys
import textwrap
import time
import uuid

import numpy as np
import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from cosim import native_backend as nb  # noqa: E402

EPS = np.finfo(float).eps

HEADER = """
#include <math.h>
#define UNUSED(x) (void)(x)
"""


def model_src(residual, jacobian, events="", outputs=""):
    """Assemble a model C file from the bodies of the four ABI functions."""
    sig = "double t, const double *y, const double *yp, const double *p, const int *mode"
    return textwrap.dedent(HEADER) + f"""
void cosim_residual({sig}, double *res) {{
  UNUSED(t); UNUSED(y); UNUSED(yp); UNUSED(p); UNUSED(mode);
  {residual}
}}
void cosim_jacobian({sig}, double cj, double *J) {{
  UNUSED(t); UNUSED(y); UNUSED(yp); UNUSED(p); UNUSED(mode);
  {jacobian}
}}
void cosim_events({sig}, double *g) {{
  UNUSED(t); UNUSED(y); UNUSED(yp); UNUSED(p); UNUSED(mode); UNUSED(g);
  {events}
}}
void cosim_outputs({sig}, double *out) {{
  UNUSED(t); UNUSED(y); UNUSED(yp); UNUSED(p); UNUSED(mode); UNUSED(out);
  {outputs}
}}
"""


DECAY = model_src(
    residual="res[0] = yp[0] + p[0]*y[0];",
    jacobian="J[0] = p[0] + cj;",
    outputs="out[0] = 2.0*y[0]; out[1] = t + (double)mode[0];",
)

# y0' = -k y1 ; 0 = y1 - 2 y0   ->  y0 = y0(0) exp(-2 k t), y1 = 2 y0
DAE = model_src(
    residual="res[0] = yp[0] + p[0]*y[1]; res[1] = y[1] - 2.0*y[0];",
    jacobian=("J[0*2+0] = cj; J[1*2+0] = p[0];"      # d res0 / d y0, d y1
              " J[0*2+1] = -2.0; J[1*2+1] = 1.0;"),   # d res1 / d y0, d y1
)

# relay oscillator: x' = a - u b, u flips 0->1 when x rises through 1 and
# 1->0 when x falls through 0 (arming root functions), plus a time-logging
# event at t = 0.7 and a never-matching ("spurious") event at x = 0.5.
RELAY = model_src(
    residual="res[0] = yp[0] - (p[0] - (double)mode[0]*p[1]);",
    jacobian="J[0] = cj;",
    events=("g[0] = mode[0] == 0 ? y[0] - 1.0 : -1.0;"
            " g[1] = mode[0] == 1 ? y[0] : 1.0;"
            " g[2] = t - 0.7;"
            " g[3] = y[0] - 0.5;"),
    outputs="out[0] = y[0]; out[1] = (double)mode[0];",
)

# Zeno relay: x' = 1 - 2u, thresholds +-w(t), w = 1 - c t shrink to 0 at t=2
CHATTER = model_src(
    residual="res[0] = yp[0] - (1.0 - 2.0*(double)mode[0]);",
    jacobian="J[0] = cj;",
    events=("double w = 1.0 - p[0]*t;"
            " g[0] = mode[0] == 0 ? y[0] - w : -1.0;"
            " g[1] = mode[0] == 1 ? y[0] + w : 1.0;"),
)

NANMODEL = model_src(
    residual="res[0] = yp[0] + p[0]*y[0] + (t > 1.0 ? NAN : 0.0);",
    jacobian="J[0] = p[0] + cj;",
)


@pytest.fixture(scope="module", autouse=True)
def cache_env(tmp_path_factory):
    if nb.compiler() is None:
        pytest.skip("no C compiler")
    try:
        nb.find_sundials()
    except nb.NativeUnavailable as exc:
        pytest.skip(f"SUNDIALS libraries not available: {exc.reason}")
    d = tmp_path_factory.mktemp("cosim_native_cache")
    old = os.environ.get("COSIM_CACHE_DIR")
    os.environ["COSIM_CACHE_DIR"] = str(d)
    yield d
    if old is None:
        os.environ.pop("COSIM_CACHE_DIR", None)
    else:
        os.environ["COSIM_CACHE_DIR"] = old


_models = {}


def get_model(src):
    if src not in _models:
        _models[src] = nb.build(src)
    return _models[src]


def base_kwargs(**kw):
    d = dict(first_step=0.0, min_step=0.0, max_step=0.0, calc_init_dt=0.01,
             max_order=5, max_nonlin_iters=4, max_conv_fails=10,
             max_num_steps=20000, ev_direction=[], ev_mode_index=[],
             transitions=[], chatter_window=0.0, chatter_warn=0,
             chatter_max=0, max_events=1000, n_outputs=0)
    d.update(kw)
    return d


# ---------------------------------------------------------------------------
def test_find_sundials_and_compiler():
    libs = nb.find_sundials()
    for k in ("core", "ida", "nvecserial", "sunmatrixdense", "sunlinsoldense"):
        assert os.path.isfile(libs[k]), k
    assert os.path.isdir(libs["libdir"])
    assert nb.compiler()


def test_decay_accuracy_and_outputs():
    m = get_model(DECAY)
    k, rtol, atol = 0.5, 1e-6, 1e-8
    t_out = np.linspace(0.0, 3.0, 51)
    r = m.solve(n=1, atol=[atol], id=[1.0], t_out=t_out, params=[k], mode0=[3],
                y0=[1.0], yp0=[0.0], rtol=rtol, **base_kwargs(n_outputs=2))
    st = r["stats"]
    assert st["status"] == 0 and st["success"] and st["message"] == ""
    assert st["n_done"] == 51 and r["y"].shape == (51, 1)
    y_true = np.exp(-k * t_out)
    err = np.abs((r["y"][:, 0] - y_true) / (atol + rtol * np.abs(y_true)))
    assert err.max() < 5
    # consistent yp0 from IDACalcIC
    assert r["yp"][0, 0] == pytest.approx(-k, rel=1e-6)
    assert st["steps"] > 0 and st["res_evals"] > st["steps"] and st["jac_evals"] > 0
    assert st["reinits"] == 0 and st["n_events"] == 0
    assert np.array_equal(r["modes"], np.full((51, 1), 3))
    # outputs computed in C on every stored row
    assert r["outputs"].shape == (51, 2)
    assert np.array_equal(r["outputs"][:, 0], 2.0 * r["y"][:, 0])
    assert np.array_equal(r["outputs"][:, 1], t_out + 3.0)
    out2 = m.outputs_batch(r["t"], r["y"], r["yp"], [k], r["modes"], 2)
    assert np.array_equal(out2, r["outputs"])


def test_decay_matches_sksundae_bitwise():
    """Same call sequence as the sksundae reference -> same steps, same
    numbers (IDAGetNumResEvals / IDAGetNumJacEvals and outputs)."""
    ida_mod = pytest.importorskip("sksundae.ida")
    m = get_model(DECAY)
    k, rtol, atol = 0.7, 1e-6, 1e-8
    t_out = np.linspace(0.0, 5.0, 51)
    r = m.solve(n=1, atol=[atol], id=[1.0], t_out=t_out, params=[k], mode0=[0],
                y0=[1.0], yp0=[0.0], rtol=rtol, **base_kwargs())

    def resfn(t, y, yp, res):
        res[0] = yp[0] + k * y[0]

    def jacfn(t, y, yp, res, cj, JJ):
        JJ[0, 0] = k + cj

    s = ida_mod.IDA(resfn, rtol=rtol, atol=np.array([atol]), algebraic_idx=None,
                    calc_initcond="yp0", calc_init_dt=0.01, linsolver="dense",
                    jacfn=jacfn, max_num_steps=20000)
    res0 = s.init_step(0.0, np.array([1.0]), np.array([0.0]))
    ys, yps = [res0.y], [res0.yp]
    for tk in t_out[1:]:
        o = s.step(tk, method="normal", tstop=t_out[-1])
        assert o.status >= 0
        ys.append(o.y)
        yps.append(o.yp)
    assert o.nfev == r["stats"]["res_evals"]
    assert o.njev == r["stats"]["jac_evals"]
    assert np.array_equal(np.array(ys), r["y"])
    assert np.array_equal(np.array(yps), r["yp"])


def test_dae_consistent_initialisation():
    m = get_model(DAE)
    k, rtol, atol = 0.5, 1e-7, 1e-9
    t_out = np.linspace(0.0, 3.0, 31)
    r = m.solve(n=2, atol=[atol, atol], id=[1.0, 0.0], t_out=t_out, params=[k],
                mode0=[], y0=[1.0, 0.0], yp0=[0.0, 0.0], rtol=rtol, **base_kwargs())
    st = r["stats"]
    assert st["status"] == 0, st["message"]
    # CalcIC (YA_YDP_INIT) fixed the algebraic y1 and the derivative y0'
    assert r["y"][0, 0] == 1.0
    assert r["y"][0, 1] == pytest.approx(2.0, abs=1e-8)
    assert r["yp"][0, 0] == pytest.approx(-2.0 * k, rel=1e-7)
    y_true = np.exp(-2.0 * k * t_out)
    err = np.abs((r["y"][:, 0] - y_true) / (atol + rtol * y_true))
    assert err.max() < 5
    # the algebraic constraint holds to the Newton tolerance
    assert np.allclose(r["y"][:, 1], 2.0 * r["y"][:, 0], rtol=1e-6, atol=1e-8)
    assert r["modes"].shape == (31, 0)


RELAY_A, RELAY_B = 1.0, 3.0


def relay_kwargs(**kw):
    return base_kwargs(ev_direction=[1, -1, 0, 1], ev_mode_index=[0, 0, -1, 0],
                       transitions=[[(0, 1)], [(1, 0)], [], [(7, 0)]], **kw)


def relay_expected(t_end):
    """Closed-form event log: rise 0->1 in 1/a, fall 1->0 in 1/(b-a)."""
    rise, fall = 1.0 / RELAY_A, 1.0 / (RELAY_B - RELAY_A)
    ev, t, u = [], 0.0, 0
    while True:
        t += rise if u == 0 else fall
        if t > t_end:
            break
        ev.append((t, 0 if u == 0 else 1, 1 if u == 0 else -1))
        u = 1 - u
    ev.append((0.7, 2, 1))
    ev.sort()
    # spurious: upward crossings of x = 0.5
    n_spur = sum(1 for i in range(100)
                 if i * (rise + fall) + 0.5 * rise <= t_end)
    return ev, n_spur


def test_relay_events_and_log():
    m = get_model(RELAY)
    t_end = 9.7
    t_out = np.linspace(0.0, t_end, 98)
    r = m.solve(n=1, atol=[1e-10], id=[1.0], t_out=t_out,
                params=[RELAY_A, RELAY_B], mode0=[0], y0=[0.0], yp0=[0.0],
                rtol=1e-8, **relay_kwargs(n_outputs=2))
    st = r["stats"]
    assert st["status"] == 0, st["message"]
    assert st["n_done"] == len(t_out)
    ev, n_spur = relay_expected(t_end)
    assert len(r["event_time"]) == len(ev) == st["n_events"]
    assert np.allclose(r["event_time"], [e[0] for e in ev], atol=1e-7, rtol=0)
    assert list(r["event_index"]) == [e[1] for e in ev]
    assert list(r["event_direction"]) == [e[2] for e in ev]
    assert st["spurious_roots"] == n_spur
    assert st["reinits"] == len(ev) - 1   # all but the logging event
    # modes and states on the output grid follow the closed form
    period = 1.0 / RELAY_A + 1.0 / (RELAY_B - RELAY_A)
    ph = np.mod(t_out, period)
    x_true = np.where(ph < 1.0 / RELAY_A, RELAY_A * ph,
                      1.0 - (RELAY_B - RELAY_A) * (ph - 1.0 / RELAY_A))
    away = np.min(np.abs(ph[:, None] - np.array([0.0, 1.0 / RELAY_A, period])[None, :]),
                  axis=1) > 1e-6
    u_true = (ph >= 1.0 / RELAY_A).astype(int)
    assert np.array_equal(r["modes"][away, 0], u_true[away])
    assert np.allclose(r["y"][:, 0], x_true, atol=1e-6)
    assert np.array_equal(r["outputs"][:, 1], r["modes"][:, 0].astype(float))
    assert r["mode_final"][0] == r["modes"][-1, 0]


def sksundae_mirror(res, jac, events, n_events, ev_direction, ev_slot, trans,
                    t_out, y0, yp0, mode0, rtol, atol, max_num_steps=20000):
    """The driver's loop written with sksundae (the reference backend's
    building blocks).  res/jac/events take the live ``mode`` list last."""
    ida_mod = pytest.importorskip("sksundae.ida")
    mode = list(mode0)

    def resfn(t, y, yp, r):
        res(t, y, yp, r, mode)

    def jacfn(t, y, yp, r, cj, JJ):
        JJ[:] = 0.0
        jac(t, y, yp, cj, JJ, mode)

    def eventsfn(t, y, yp, g):
        events(t, y, yp, g, mode)

    eventsfn.direction = list(ev_direction)
    eventsfn.terminal = [False] * n_events
    t_end = t_out[-1]
    s = ida_mod.IDA(resfn, rtol=rtol, atol=np.asarray(atol, float), algebraic_idx=None,
                    calc_initcond="yp0", calc_init_dt=0.01, linsolver="dense",
                    jacfn=jacfn, eventsfn=eventsfn, num_events=n_events,
                    max_num_steps=max_num_steps)
    o = s.init_step(t_out[0], np.asarray(y0, float), np.asarray(yp0, float))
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
            # root at the requested output time: store it, move on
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
    return dict(y=np.array(rows), modes=np.array(modes), log=log,
                nfev=total_nfev, spurious=spur)


def assert_mirrors(r, ref):
    assert np.array_equal(r["event_time"], [e[0] for e in ref["log"]])
    assert list(r["event_index"]) == [e[1] for e in ref["log"]]
    assert list(r["event_direction"]) == [e[2] for e in ref["log"]]
    assert r["stats"]["spurious_roots"] == ref["spurious"]
    assert np.array_equal(ref["y"], r["y"])
    assert np.array_equal(ref["modes"], r["modes"])
    assert r["stats"]["res_evals"] == ref["nfev"]


def test_relay_matches_sksundae_reference_loop():
    """Same event times, outputs and total residual evaluations (summed over
    re-initialised segments) as the loop written with sksundae."""
    m = get_model(RELAY)
    a, b = RELAY_A, RELAY_B
    rtol, atol = 1e-8, 1e-10
    t_out = np.linspace(0.0, 9.7, 98)
    r = m.solve(n=1, atol=[atol], id=[1.0], t_out=t_out, params=[a, b],
                mode0=[0], y0=[0.0], yp0=[0.0], rtol=rtol, **relay_kwargs())

    def res(t, y, yp, rr, mode):
        rr[0] = yp[0] - (a - float(mode[0]) * b)

    def jac(t, y, yp, cj, JJ, mode):
        JJ[0, 0] = cj

    def events(t, y, yp, g, mode):
        g[0] = y[0] - 1.0 if mode[0] == 0 else -1.0
        g[1] = y[0] if mode[0] == 1 else 1.0
        g[2] = t - 0.7
        g[3] = y[0] - 0.5

    ref = sksundae_mirror(res, jac, events, 4, [1, -1, 0, 1], [0, 0, -1, 0],
                          [[(0, 1)], [(1, 0)], [], [(7, 0)]], t_out, [0.0], [0.0],
                          [0], rtol, [atol])
    assert t_out[7] == 0.7   # logging root exactly on an output time
    assert_mirrors(r, ref)


CLOCK = model_src(
    residual="res[0] = yp[0] - (1.0 + (double)mode[0]);",
    jacobian="J[0] = cj;",
    events="g[0] = t - 1.0;",
)


def test_mode_switch_exactly_at_output_time():
    """A time event at t == t_out[k]: IDA reports the root at tret == tout;
    the re-initialised state is stored as row k (IDASolve would refuse the
    same tout again)."""
    m = get_model(CLOCK)
    t_out = np.linspace(0.0, 2.0, 21)
    assert t_out[10] == 1.0
    kw = base_kwargs(ev_direction=[1], ev_mode_index=[0], transitions=[[(0, 1)]])
    r = m.solve(n=1, atol=[1e-10], id=[1.0], t_out=t_out, params=[], mode0=[0],
                y0=[0.0], yp0=[0.0], rtol=1e-8, **kw)
    st = r["stats"]
    assert st["status"] == 0, st["message"]
    assert st["n_done"] == 21 and st["reinits"] == 1
    assert list(r["event_time"]) == [1.0]
    assert r["modes"][10, 0] == 1 and r["modes"][9, 0] == 0
    assert r["yp"][10, 0] == pytest.approx(2.0, rel=1e-8)
    x_true = np.where(t_out <= 1.0, t_out, 1.0 + 2.0 * (t_out - 1.0))
    assert np.allclose(r["y"][:, 0], x_true, atol=1e-7)

    def res(t, y, yp, rr, mode):
        rr[0] = yp[0] - (1.0 + float(mode[0]))

    def jac(t, y, yp, cj, JJ, mode):
        JJ[0, 0] = cj

    def events(t, y, yp, g, mode):
        g[0] = t - 1.0

    ref = sksundae_mirror(res, jac, events, 1, [1], [0], [[(0, 1)]], t_out,
                          [0.0], [0.0], [0], 1e-8, [1e-10])
    assert_mirrors(r, ref)


def test_event_log_full():
    m = get_model(RELAY)
    t_out = np.linspace(0.0, 9.7, 98)
    r = m.solve(n=1, atol=[1e-10], id=[1.0], t_out=t_out,
                params=[RELAY_A, RELAY_B], mode0=[0], y0=[0.0], yp0=[0.0],
                rtol=1e-8, **relay_kwargs(max_events=3))
    st = r["stats"]
    assert st["status"] == nb.STATUS_EVENT_LOG_FULL
    assert "event log full" in st["message"]
    assert st["n_events"] == 3 and len(r["event_time"]) == 3
    # log: 0.7 (time), 1.0 (up), 1.5 (down); the 4th, the rise at 2.5, overflows
    assert st["t_fail"] == pytest.approx(2.5, abs=1e-6)
    assert st["fail_event"] == 0
    assert 0 < st["n_done"] < len(t_out)
    assert np.all(r["t"] <= st["t_fail"])


def chatter_expected(c, window, warn, cmax):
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
    m = get_model(CHATTER)
    c, window, warn, cmax = 0.5, 0.05, 2, 4
    times, warn_at, stop_at = chatter_expected(c, window, warn, cmax)
    t_out = np.linspace(0.0, 1.99999, 41)
    r = m.solve(n=1, atol=[1e-12], id=[1.0], t_out=t_out, params=[c], mode0=[0],
                y0=[0.0], yp0=[0.0], rtol=1e-10,
                **base_kwargs(ev_direction=[1, -1], ev_mode_index=[0, 0],
                              transitions=[[(0, 1)], [(1, 0)]],
                              chatter_window=window, chatter_warn=warn,
                              chatter_max=cmax))
    st = r["stats"]
    assert st["status"] == nb.STATUS_CHATTER, st["message"]
    assert "chattering" in st["message"]
    assert st["fail_event"] == stop_at % 2
    assert st["t_fail"] == pytest.approx(times[stop_at], abs=1e-7)
    assert st["warn_event"] == warn_at % 2
    assert st["warn_time"] == pytest.approx(times[warn_at], abs=1e-7)
    assert st["n_events"] == stop_at + 1
    assert np.allclose(r["event_time"], times[:stop_at + 1], atol=1e-7)
    assert list(r["event_index"]) == [j % 2 for j in range(stop_at + 1)]
    assert 0 < st["n_done"] < len(t_out)
    assert np.all(r["t"] <= st["t_fail"])


def test_failure_keeps_rows():
    m = get_model(NANMODEL)
    k = 0.7
    t_out = np.linspace(0.0, 2.0, 21)
    r = m.solve(n=1, atol=[1e-8], id=[1.0], t_out=t_out, params=[k], mode0=[],
                y0=[1.0], yp0=[0.0], rtol=1e-6, **base_kwargs(max_num_steps=2000))
    st = r["stats"]
    assert st["status"] < 0
    assert st["message"]                   # SUNDIALS message captured
    assert st["t_fail"] == pytest.approx(1.0, abs=1e-3)
    assert st["fail_var"] == 0
    assert 10 <= st["n_done"] <= 11
    assert r["y"].shape == (st["n_done"], 1)
    assert np.all(np.isfinite(r["y"]))
    assert np.allclose(r["y"][:, 0], np.exp(-k * t_out[:st["n_done"]]), rtol=1e-4)


def test_calcic_failure_message():
    # residual NaN everywhere: consistent initialisation must fail cleanly
    src = model_src(residual="res[0] = yp[0] + NAN*y[0];", jacobian="J[0] = cj;")
    m = get_model(src)
    r = m.solve(n=1, atol=[1e-8], id=[1.0], t_out=[0.0, 1.0], params=[],
                mode0=[], y0=[1.0], yp0=[0.0], rtol=1e-6, **base_kwargs())
    st = r["stats"]
    assert st["status"] < 0
    assert "consistent initialisation failed" in st["message"]
    assert st["t_fail"] == 0.0 and st["n_done"] == 0 and r["y"].shape == (0, 1)


def test_build_cache(cache_env):
    src = DECAY + f"\n/* cache test {uuid.uuid4().hex} */\n"
    m1 = nb.build(src)
    assert not m1.cached and m1.build_seconds > 0
    m2 = nb.build(src)                    # in-process
    assert m2.cached and m2.build_seconds < 0.05
    nb._loaded.clear()                    # force the on-disk cache path
    m3 = nb.build(src)
    assert m3.cached and m3.path == m1.path
    assert m3.build_seconds < max(0.5, m1.build_seconds / 2)
    assert os.path.isfile(m1.path)
    assert not [p for p in os.listdir(cache_env) if p.startswith(".build-")]
    # the reloaded library works
    r = m3.solve(n=1, atol=[1e-8], id=[1.0], t_out=[0.0, 1.0], params=[1.0],
                 mode0=[0], y0=[1.0], yp0=[0.0], rtol=1e-6, **base_kwargs())
    assert r["stats"]["status"] == 0
    assert r["y"][-1, 0] == pytest.approx(math.exp(-1.0), rel=1e-4)


def test_concurrent_builds(cache_env):
    """Two processes building the same new model at once both succeed."""
    src = DECAY + f"\n/* concurrent {uuid.uuid4().hex} */\n"
    code = textwrap.dedent(f"""
        import sys; sys.path.insert(0, {ROOT!r})
        from cosim import native_backend as nb
        m = nb.build({src!r})
        r = m.solve(n=1, atol=[1e-8], id=[1.0], t_out=[0.0, 1.0], params=[1.0],
                    mode0=[0], y0=[1.0], yp0=[0.0], rtol=1e-6)
        assert r["stats"]["status"] == 0
        print("ok", m.cached)
    """)
    env = dict(os.environ, COSIM_CACHE_DIR=str(cache_env))
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        assert out.startswith("ok")
    assert not [p for p in os.listdir(cache_env) if p.startswith(".build-")]


def test_compile_error_is_native_unavailable():
    with pytest.raises(nb.NativeUnavailable) as ei:
        nb.build("this is not C;")
    assert "compile error" in ei.value.reason

"""Code generation (cosim/compiler/codegen.py) on the model ABI of cosim/solver/native/cosim_model.h.

Covered: the generated Python equals ``expr.evaluate`` exactly (residual, Jacobian values in the
CSC slot order, events, outputs, resets, element kernels); the Jacobian is the derivative (against
central finite differences); domain errors give NaN instead of exceptions; guarded branches and
and/or short-circuit; common subexpressions are shared but branch temporaries stay local; long
piecewise tables stay flat; parameters, nominals and element tables are runtime data (``_P`` in
Python, the context in C: new values need no new source); outputs honour the ``want`` flags;
and the generated C computes the same bits as the generated Python (the basis of the native and
the reference backend taking identical steps), for a hand-made model and every bundled scene.
"""

import ctypes
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from cosim.compiler import codegen
from cosim.core import expr as E
from cosim.solver.native.backend import DRIVER_PATH

import native_models
from native_models import CJ, T, p, slot_of, y, yp

GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="no gcc to compile the generated C")
# as cosim.solver.native.backend.CFLAGS: no contraction (an FMA would change the bits)
CFLAGS = ("-O2", "-ffp-contract=off", "-fPIC", "-shared", "-std=c99")

MODE = E.symbol("mode", 0)

# runtime parameters: read from _P in Python, from c->p in C
PARAMS = np.array([1.3, 0.7, 3.0, 0.1, 1.0 / 3.0, -2.5e-7])


class Model:
    """ModelFunctions with its CSC pattern and the run data (parameters, nominals, element
    tables as (var, row, param, jac) arrays)."""

    def __init__(self, residuals, events=(), outputs=(), n_modes=1, resets=(), kernels=(), tables=(),
                 extra_entries=(), params=PARAMS, nominal=None, row_nominal=None, fns=None, pattern=None):
        if fns is None:
            fns, colptr, rowidx = native_models.functions(
                residuals, events=events, outputs=outputs, resets=resets, n_params=len(params), n_modes=n_modes,
                kernels=kernels, extra_entries=extra_entries)
        else:
            colptr, rowidx = pattern
        self.fns, self.colptr, self.rowidx = fns, colptr, rowidx
        self.params = np.asarray(params, dtype=float)
        self.nominal = np.ones(fns.n) if nominal is None else np.asarray(nominal, dtype=float)
        self.row_nominal = np.ones(fns.n) if row_nominal is None else np.asarray(row_nominal, dtype=float)
        self.tables = tuple(tables)

    def dense(self, jv):
        """n x n matrix of the slot values."""
        out = np.zeros((self.fns.n, self.fns.n))
        cols = np.repeat(np.arange(self.fns.n), np.diff(self.colptr))
        out[self.rowidx, cols] = jv
        return out


def model_functions(residuals, events=(), outputs=(), n_modes=1, **kw):
    return Model(residuals, events, outputs, n_modes, **kw)


def _store(JJ, values):
    JJ[:] = values


class PyModel:
    """The generated Python, bound to the run data as the reference backend binds it."""

    def __init__(self, model: Model):
        self.model, self.fns = model, model.fns
        self.source = codegen.python_source(model.fns)
        kernels = [list(zip(map(tuple, var.tolist()), map(tuple, row.tolist()), map(tuple, param.tolist()),
                            map(tuple, jac.tolist()))) for var, row, param, jac in model.tables]
        self.ns = codegen.load_python(self.source, params=model.params, nominal=model.nominal,
                                      row_nominal=model.row_nominal, kernels=kernels, store=_store)

    def residual(self, t, yv, ypv, modes):
        res = np.zeros(self.fns.n)
        self.ns["residual"](t, np.asarray(yv, float), np.asarray(ypv, float), res, list(modes))
        return res

    def jacobian_values(self, t, yv, ypv, modes, cj):
        jv = np.zeros(self.fns.nnz)
        self.ns["jacobian"](t, np.asarray(yv, float), np.asarray(ypv, float), np.zeros(self.fns.n), cj, jv,
                            list(modes))
        return jv

    def jacobian(self, t, yv, ypv, modes, cj):
        return self.model.dense(self.jacobian_values(t, yv, ypv, modes, cj))

    def events(self, t, yv, ypv, modes):
        g = np.zeros(len(self.fns.events))
        self.ns["events"](t, np.asarray(yv, float), np.asarray(ypv, float), g, list(modes))
        return g

    def outputs(self, t, yv, ypv, modes, want=None):
        want = [1] * len(self.fns.outputs) if want is None else list(want)
        return np.array(self.ns["outputs"](t, np.asarray(yv, float), np.asarray(ypv, float), list(modes), want),
                        dtype=float)

    def reset(self, k, t, yv, ypv, modes):
        out = np.array(yv, dtype=float)
        self.ns["reset"](k, t, out, np.asarray(ypv, float), list(modes))
        return out


_DP = ctypes.POINTER(ctypes.c_double)
_IP = ctypes.POINTER(ctypes.c_int)


class _Elements(ctypes.Structure):    # cosim_elements of cosim_model.h
    _fields_ = [("count", ctypes.c_int), ("n_var", ctypes.c_int), ("n_row", ctypes.c_int),
                ("n_param", ctypes.c_int), ("n_jac", ctypes.c_int), ("var", _IP), ("row", _IP), ("jac", _IP),
                ("param", _DP)]


class _Ctx(ctypes.Structure):         # cosim_ctx of cosim_model.h
    _fields_ = [("p", _DP), ("mode", _IP), ("nominal", _DP), ("row_nominal", _DP),
                ("elements", ctypes.POINTER(_Elements)), ("n_kinds", ctypes.c_int)]


class CModel:
    """The generated C alone (no driver), compiled like the native backend compiles it, called
    through ctypes with a model context built here."""

    def __init__(self, model: Model, directory):
        fns = model.fns
        c_file, so_file = directory / "model.c", directory / "model.so"
        c_file.write_text(codegen.c_source(fns))
        done = subprocess.run([GCC, *CFLAGS, f"-I{DRIVER_PATH.parent}", "-o", str(so_file), str(c_file), "-lm"],
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        self.lib = ctypes.CDLL(str(so_file))
        head = [ctypes.POINTER(_Ctx), ctypes.c_double, _DP, _DP]
        for name, extra in (("cosim_residual", [_DP]), ("cosim_jacobian", [ctypes.c_double, _DP]),
                            ("cosim_events", [_DP]), ("cosim_outputs", [_IP, _DP])):
            fn = getattr(self.lib, name)
            fn.restype = None
            fn.argtypes = head + extra
        self.lib.cosim_reset.restype = None
        self.lib.cosim_reset.argtypes = [ctypes.POINTER(_Ctx), ctypes.c_int, ctypes.c_double, _DP, _DP]
        self.fns = fns
        self._keep = []
        keep = self._keep.append

        def dbl(a):
            a = np.ascontiguousarray(a, dtype=float)
            a = a if a.size else np.zeros(1)
            keep(a)
            return a.ctypes.data_as(_DP)

        def i32(a):
            a = np.ascontiguousarray(a, dtype=np.intc)
            a = a if a.size else np.zeros(1, np.intc)
            keep(a)
            return a.ctypes.data_as(_IP)

        tabs = (_Elements * max(len(model.tables), 1))()
        for k, (var, row, param, jac) in enumerate(model.tables):
            tabs[k] = _Elements(len(var), var.shape[1], row.shape[1], param.shape[1], jac.shape[1],
                                i32(var), i32(row), i32(jac), dbl(param))
        keep(tabs)
        self.ctx = _Ctx(dbl(model.params), None, dbl(model.nominal), dbl(model.row_nominal), tabs, len(model.tables))

    def _args(self, t, yv, ypv, modes):
        mv = np.ascontiguousarray(list(modes) or [0], dtype=np.intc)
        yv, ypv = np.array(yv, dtype=float), np.ascontiguousarray(ypv, dtype=float)
        self._now = (mv, yv, ypv)
        self.ctx.mode = mv.ctypes.data_as(_IP)
        return [ctypes.byref(self.ctx), float(t), yv.ctypes.data_as(_DP), ypv.ctypes.data_as(_DP)]

    def residual(self, t, yv, ypv, modes):
        out = np.full(self.fns.n, -1.0)
        self.lib.cosim_residual(*self._args(t, yv, ypv, modes), out.ctypes.data_as(_DP))
        return out

    def jacobian_values(self, t, yv, ypv, modes, cj):
        out = np.zeros(max(self.fns.nnz, 1))        # the driver zeroes jv before the call
        self.lib.cosim_jacobian(*self._args(t, yv, ypv, modes), float(cj), out.ctypes.data_as(_DP))
        return out[:self.fns.nnz]

    def events(self, t, yv, ypv, modes):
        out = np.zeros(max(len(self.fns.events), 1))
        self.lib.cosim_events(*self._args(t, yv, ypv, modes), out.ctypes.data_as(_DP))
        return out[:len(self.fns.events)]

    def outputs(self, t, yv, ypv, modes, want=None):
        no = len(self.fns.outputs)
        want = np.ascontiguousarray([1] * no if want is None else list(want) or [0], dtype=np.intc)
        out = np.full(max(no, 1), np.nan)           # as NativeSession.outputs
        self.lib.cosim_outputs(*self._args(t, yv, ypv, modes), want.ctypes.data_as(_IP), out.ctypes.data_as(_DP))
        return out[:no]

    def reset(self, k, t, yv, ypv, modes):
        args = self._args(t, yv, ypv, modes)
        self.lib.cosim_reset(args[0], int(k), args[1], args[2], args[3])
        return self._now[1].copy()


def bits(a):
    return np.ascontiguousarray(a, dtype=float).view(np.uint64)


def leaves(t, yv, ypv, modes, cj=0.0, params=PARAMS):
    out = {("t", None): t, ("cj", None): cj}
    out.update({("y", i): float(v) for i, v in enumerate(yv)})
    out.update({("yp", i): float(v) for i, v in enumerate(ypv)})
    out.update({("p", k): float(v) for k, v in enumerate(params)})
    out.update({("mode", k): int(m) for k, m in enumerate(modes)})
    return out


# and/or as guards: log(y0) only for y0 > 0, sqrt(-y0) only for y0 < 0 (short circuit)
GUARDED_BY_LOGIC = E.where(E.logical_and(y(0) > 0.0, E.log(y(0)) < 0.5), 1.0,
                           E.where(E.logical_or(y(0) >= 0.0, E.sqrt(-y(0)) > 0.5), 2.0, 3.0))


def hand_model() -> Model:
    y0, y1, y2 = y(0), y(1), y(2)
    shared = E.sqrt(y2 + 1.0)                       # used inside a branch and outside it
    chain = E.where(y0 < -1.0, 2.0 * y0,             # else-branches needing statements (sin, cos)
                    E.where(E.sin(y0) < 0.5, y1 * y1,  # and one that continues as elif
                            E.where(E.cos(y0) > 0.0, y1 + 3.0, E.where(y1 < 0.0, -y1, 7.0))))
    residuals = (
        yp(0) - (p(0) * y1 - E.where(y0 > 0.0, E.sqrt(y0), -y0 * y0)),           # sqrt(y0 < 0) guarded
        yp(1) - E.tanh(y1 / p(1)) + E.where(E.eq(MODE, 1.0), y2 * T, E.exp(-y2)) + MODE * y1,
        y2 ** p(2) + E.log(E.where(y0 > -1.0, 1.0 + y0, 1.0)) + E.atan(y1) * E.cos(T)
        + E.fabs(y0 - y1) + E.maximum(y1, p(3) * y0) ** 3 - E.minimum(y2, 1.0) ** 2
        + yp(2) * yp(2) * p(4) + E.sinh(y1) / E.cosh(y0) + p(5) * E.exp(y0)
        + E.where(y1 > 0.2, shared * y1, 0.5) + shared + chain
        + E.where(E.logical_and(y0 > 0.0, y1 < 0.5), y2 ** 2.5, E.where(E.logical_or(y1 > 1.0, y2 < 0.3), 1.0, -1.0))
        + GUARDED_BY_LOGIC,
    )
    events = (y0 - p(0), E.where(E.eq(MODE, 0.0), y1 - 0.5, -1.0), T - 0.7)
    outputs = (2.0 * y0, E.where(y2 > 0.0, E.sqrt(y2), 0.0), E.where(E.eq(MODE, 1.0), 1.0, 0.0), chain)
    # reset 0: a bounce (v := -e v) and a shifted state; reset 1: one state from a branch
    resets = (((1, -p(1) * y1), (0, 0.5 * y0 + T)), ((2, E.where(y2 > 1.0, E.sqrt(y2), y2 * y2)),))
    return Model(residuals, events, outputs, resets=resets)


MODEL = hand_model()
FNS = MODEL.fns

# points chosen to take every branch of the hand model (y0 > 0 / < 0 / < -1, mode 0 / 1, ...)
POINTS = {
    "y0>0-mode0": (0.31, [0.8, 0.3, 1.7], [0.1, -0.2, 0.3], [0], 2.0),
    "y0<0-mode1": (1.20, [-0.6, -0.2, 0.4], [1.0, 0.5, -0.7], [1], 37.5),
    "y0<-1-mode0": (0.05, [-1.5, 0.9, 2.2], [0.0, 0.0, 0.0], [0], 1e-3),
    "y1>1": (2.00, [0.2, 1.4, 0.25], [-0.3, 0.2, 0.9], [1], 5.0),
    "cos<0-branch": (0.70, [2.5, -0.4, 0.9], [0.2, 0.2, 0.2], [0], 10.0),
    "elif-branch": (0.70, [2.0, 0.3, 1.1], [0.2, 0.2, 0.2], [1], 10.0),
}
RNG = np.random.default_rng(20260513)
for _k in range(12):
    POINTS[f"random-{_k}"] = (float(RNG.uniform(0, 2)),
                              [float(RNG.uniform(-2, 2)), float(RNG.uniform(-1.5, 1.5)), float(RNG.uniform(0.05, 3))],
                              list(RNG.normal(size=3)), [int(RNG.integers(0, 2))], float(RNG.uniform(0.1, 1e3)))


@pytest.fixture(scope="module")
def py_model():
    return PyModel(MODEL)


@pytest.mark.parametrize("point", list(POINTS), ids=list(POINTS))
def test_python_equals_evaluate_exactly(py_model, point):
    # Both are IEEE doubles computing the same operations in the same order: equality, not approx.
    t, yv, ypv, modes, cj = POINTS[point]
    env = leaves(t, yv, ypv, modes, cj)
    res = py_model.residual(t, yv, ypv, modes)
    assert list(res) == [E.evaluate(r, env) for r in FNS.residuals]
    assert np.all(np.isfinite(res))
    jv = py_model.jacobian_values(t, yv, ypv, modes, cj)     # values in the CSC slot order
    expected = np.zeros(FNS.nnz)
    for s, e in FNS.jacobian:
        expected[s] = E.evaluate(e, env)
    assert np.array_equal(jv, expected)
    assert list(py_model.events(t, yv, ypv, modes)) == [E.evaluate(e, env) for e in FNS.events]
    assert list(py_model.outputs(t, yv, ypv, modes)) == [E.evaluate(e, env) for e in FNS.outputs]
    for k, pairs in enumerate(FNS.resets):
        after = py_model.reset(k, t, yv, ypv, modes)
        want = np.array(yv, dtype=float)
        for i, e in pairs:                      # every new value from the state before the reset
            want[i] = E.evaluate(e, env)
        assert np.array_equal(after, want)


def test_jacobian_pattern_is_csc_of_the_nonzero_entries():
    # the slots the generated code writes are the pattern's, column by column, rows sorted
    assert FNS.nnz == MODEL.colptr[-1] == len(MODEL.rowidx)
    for j in range(FNS.n):
        rows = MODEL.rowidx[MODEL.colptr[j]:MODEL.colptr[j + 1]]
        assert list(rows) == sorted(rows)
    assert sorted(s for s, _ in FNS.jacobian) == list(range(FNS.nnz))


def test_python_jacobian_matches_finite_differences(py_model):
    # independent of codegen's own arithmetic: dF/dy + cj dF/dyp against central differences
    # (h = 1e-6 relative; truncation ~h^2, round-off ~1e-10 -> rel 1e-5 / abs 1e-6 is ample).
    t, yv, ypv, modes, cj = POINTS["y0>0-mode0"]
    jj = py_model.jacobian(t, yv, ypv, modes, cj)
    for j in range(FNS.n):
        h = 1e-6 * max(1.0, abs(yv[j]))
        up, down = np.array(yv, float), np.array(yv, float)
        up[j] += h
        down[j] -= h
        d_y = (py_model.residual(t, up, ypv, modes) - py_model.residual(t, down, ypv, modes)) / (2 * h)
        up, down = np.array(ypv, float), np.array(ypv, float)
        up[j] += h
        down[j] -= h
        d_yp = (py_model.residual(t, yv, up, modes) - py_model.residual(t, yv, down, modes)) / (2 * h)
        np.testing.assert_allclose(jj[:, j], d_y + cj * d_yp, rtol=1e-5, atol=1e-6)


def test_guarded_sqrt_of_a_negative_number_is_not_evaluated(py_model):
    t, yv, ypv, modes, _ = POINTS["y0<0-mode1"]
    assert yv[0] < 0.0                                   # sqrt(y0) sits in the untaken branch
    assert np.all(np.isfinite(py_model.residual(t, yv, ypv, modes)))


def test_parameters_are_runtime_data_not_literals():
    # the source reads _P (bound by load_python): no parameter value is inlined, and the same
    # source evaluates other parameter values exactly
    src = codegen.python_source(FNS)
    assert "_P[" in src
    for v in ("1.3", "0.3333333333333333", "2.5e-07"):
        assert v not in src
    other = PARAMS * np.array([1.1, 0.9, 1.0, 2.0, 1.0, -3.0])
    t, yv, ypv, modes, cj = POINTS["y0>0-mode0"]
    model = PyModel(Model(None, fns=FNS, pattern=(MODEL.colptr, MODEL.rowidx), params=other))
    assert model.source == src
    env = leaves(t, yv, ypv, modes, cj, params=other)
    assert list(model.residual(t, yv, ypv, modes)) == [E.evaluate(r, env) for r in FNS.residuals]
    # and the bound namespace takes new values in place (ReferenceSession.set_params)
    model.ns["_P"] = [float(x) for x in PARAMS]
    env = leaves(t, yv, ypv, modes, cj)
    assert list(model.residual(t, yv, ypv, modes)) == [E.evaluate(r, env) for r in FNS.residuals]


def test_outputs_are_computed_only_where_wanted(py_model):
    t, yv, ypv, modes, _ = POINTS["y1>1"]
    full = py_model.outputs(t, yv, ypv, modes)
    part = py_model.outputs(t, yv, ypv, modes, want=[0, 1, 0, 1])
    assert np.isnan(part[[0, 2]]).all()
    assert np.array_equal(part[[1, 3]], full[[1, 3]])


def _residual_source(model):
    src = codegen.python_source(model.fns)
    return src[src.index("def residual"):src.index("def jacobian")]


def test_common_subexpressions_are_computed_once():
    s = E.sqrt(y(0) + 1.0)
    model = model_functions([s * s + s, E.tanh(s)], n_modes=0)
    assert _residual_source(model).count("_sqrt(") == 1


@pytest.mark.parametrize("y0", [-0.5, 0.5], ids=["branch-not-taken", "branch-taken"])
def test_a_temporary_of_a_branch_stays_in_the_branch(y0):
    # sqrt(y1 + 1) first appears inside a where-branch, then outside it: the outside use must
    # compute it again (reading the branch's temporary fails when the branch was not taken)
    s = E.sqrt(y(1) + 1.0)
    row = E.where(y(0) > 0.0, s * y(0), 0.5) + s
    model = model_functions([row, y(1)], n_modes=0)
    assert _residual_source(model).count("_sqrt(") == 2
    value = PyModel(model).residual(0.0, [y0, 3.0], [0.0, 0.0], [])[0]
    assert value == E.evaluate(row, {("y", 0): y0, ("y", 1): 3.0})


@pytest.mark.parametrize("y0, expected", [(0.5, 1.0), (3.0, 2.0), (-2.0, 2.0), (-0.1, 3.0)],
                         ids=["and-true", "and-false-or-short", "or-true", "or-false"])
def test_logic_short_circuits_in_generated_python(y0, expected):
    # before: both operands' statements ran first, so log(-2) raised and the row was NaN
    model = model_functions([GUARDED_BY_LOGIC + y(1), y(1)], n_modes=0)
    res = PyModel(model).residual(0.0, [y0, 0.0], [0.0, 0.0], [])
    assert list(res) == [expected, 0.0]
    assert E.evaluate(GUARDED_BY_LOGIC, {("y", 0): y0}) == expected


DOMAIN_ERRORS = {   # expression, y0 where Python raises, y0 where it is finite
    "sqrt-negative": (E.sqrt(y(0)) + y(1), -1.0, 4.0),
    "log-zero": (E.log(y(0)) * y(1), 0.0, 2.0),
    "division-by-zero": (y(1) / y(0), 0.0, 2.0),
    "exp-overflow": (E.exp(y(0) * 1000.0), 1.0, 0.1),
    "pow-negative-base": (y(0) ** p(0), -2.0, 2.0),
}


@pytest.mark.parametrize("case", list(DOMAIN_ERRORS), ids=list(DOMAIN_ERRORS))
def test_domain_error_gives_nan_not_an_exception(case):
    bad, y0, fine = DOMAIN_ERRORS[case]
    model = PyModel(model_functions([bad, y(1) - 1.0], events=[bad], outputs=[bad, y(1)], n_modes=0,
                                    resets=[[(1, bad)]]))
    yv, ypv = [y0, 2.0], [0.0, 0.0]
    assert np.all(np.isnan(model.residual(0.0, yv, ypv, [])))      # the whole row vector
    assert np.all(np.isnan(model.jacobian_values(0.0, yv, ypv, [], 1.0)))
    assert np.all(np.isnan(model.events(0.0, yv, ypv, [])))
    assert np.all(np.isnan(model.outputs(0.0, yv, ypv, [])))
    assert np.all(np.isnan(model.reset(0, 0.0, yv, ypv, [])))
    # away from the singularity the same functions are finite
    assert np.all(np.isfinite(model.residual(0.0, [fine, 2.0], ypv, [])))


def long_table(n_knots: int):
    """A piecewise-linear table in t with n knots, knots and values as constants."""
    xs = [0.1 * k for k in range(n_knots)]
    ys = [math.sin(0.3 * k) for k in range(n_knots)]
    out = E.number(ys[-1])
    for k in range(n_knots - 1, 0, -1):
        seg = ys[k - 1] + (ys[k] - ys[k - 1]) * (T - xs[k - 1]) / (xs[k] - xs[k - 1])
        out = E.where(T < xs[k], seg, out)
    return E.where(T < xs[0], ys[0], out)


def test_long_piecewise_table_generates_flat_python():
    # 400 knots nest 400 where()s; Python allows ~100 indentation levels, so the chain must be
    # emitted as if/elif (before the fix: IndentationError; at ~1000 knots RecursionError).
    table = long_table(400)
    model = PyModel(model_functions([y(0) - table], outputs=[table], n_modes=0))
    depth = max(len(line) - len(line.lstrip(" ")) for line in model.source.splitlines()) // 4
    assert depth <= 4
    for t in (-1.0, 0.0, 0.05, 12.34, 39.85, 39.9, 100.0):
        assert model.outputs(t, [0.0], [0.0], [])[0] == E.evaluate(table, {("t", None): t})


# -- element kernels: one element's equations, looped over a connectivity table -------------

def link_model() -> Model:
    """A chain of 4 nodes: node i has x_i' = -p1 sin(x_i) (scalar rows 0..3) and 3 link elements
    (i, i+1) add a nonlinear, damped flux f = q0 tanh(dx) + p0 (x_{i+1}' - x_i') (dx = x_{i+1} - x_i,
    physical values nominal * scaled) to row i and subtract it from row i+1; rows are divided
    by the row nominals as the assembly does."""
    ey, eyp, enom, ernom, ep = (lambda k, s=s: E.symbol(s, k) for s in ("ey", "eyp", "enom", "ernom", "ep"))
    x = [ey(k) * enom(k) for k in range(2)]
    dx = [eyp(k) * enom(k) for k in range(2)]
    flux = ep(0) * E.tanh(x[1] - x[0]) + p(0) * (dx[1] - dx[0]) + ep(1) * E.sin(T)
    contrib = [-flux / ernom(0), flux / ernom(1)]
    entries, local = [], []
    for r, e in enumerate(contrib):
        for k in range(2):
            d = E.as_expr(E.derivative(e, ey(k)) + CJ * E.derivative(e, eyp(k)))
            local.append((r, k))
            entries.append((len(entries), d))
    kernel = codegen.Kernel("chain.link", 2, 2, 2, len(entries), tuple(enumerate(contrib)), tuple(entries))
    var = np.array([[0, 1], [1, 2], [2, 3]], dtype=np.int32)
    row = var.copy()
    param = np.array([[2.0, 0.1], [0.5, -0.2], [1.5, 0.3]])
    extra = [(int(row[e, r]), int(var[e, k])) for e in range(3) for r, k in local]
    scalar = [yp(i) + p(1) * E.sin(y(i)) for i in range(4)]
    fns, colptr, rowidx = native_models.functions(scalar, n_params=len(PARAMS), kernels=[kernel],
                                                  extra_entries=extra)
    jac = np.array([[slot_of(colptr, rowidx, int(row[e, r]), int(var[e, k])) for r, k in local]
                    for e in range(3)], dtype=np.int32)
    return Model(None, fns=fns, pattern=(colptr, rowidx), tables=[(var, row, param, jac)],
                 nominal=[1.0, 2.0, 0.5, 4.0], row_nominal=[3.0, 1.0, 0.25, 2.0])


def link_residual_by_hand(model, t, yv, ypv):
    """The chain's residual with the kernel evaluated per element, accumulated in the generated
    order (scalar rows, then element by element)."""
    kern = model.fns.kernels[0]
    var, row, param, _ = model.tables[0]
    env = leaves(t, yv, ypv, [])
    res = [E.evaluate(r, env) for r in model.fns.residuals]
    for e in range(len(var)):
        el = dict(env)
        el.update({("ey", k): float(yv[var[e, k]]) for k in range(kern.n_var)})
        el.update({("eyp", k): float(ypv[var[e, k]]) for k in range(kern.n_var)})
        el.update({("enom", k): float(model.nominal[var[e, k]]) for k in range(kern.n_var)})
        el.update({("ernom", r): float(model.row_nominal[row[e, r]]) for r in range(kern.n_row)})
        el.update({("ep", k): float(param[e, k]) for k in range(kern.n_param)})
        for r, c in kern.residual:
            res[row[e, r]] += E.evaluate(c, el)
    return np.array(res)


def test_element_kernel_python_equals_the_element_loop_and_its_derivative():
    model = link_model()
    pm = PyModel(model)
    rng = np.random.default_rng(5)
    for _ in range(20):
        t, yv, ypv, cj = float(rng.uniform(0, 3)), rng.normal(size=4), rng.normal(size=4), float(rng.uniform(1, 100))
        assert np.array_equal(pm.residual(t, yv, ypv, []), link_residual_by_hand(model, t, yv, ypv))
    # the kernel's Jacobian (scattered into the global slots) is the derivative of the residual
    jj = pm.jacobian(t, yv, ypv, [], cj)
    for j in range(4):
        h = 1e-6
        e = np.eye(4)[j] * h
        d_y = (pm.residual(t, yv + e, ypv, []) - pm.residual(t, yv - e, ypv, [])) / (2 * h)
        d_yp = (pm.residual(t, yv, ypv + e, []) - pm.residual(t, yv, ypv - e, [])) / (2 * h)
        np.testing.assert_allclose(jj[:, j], d_y + cj * d_yp, rtol=1e-6, atol=1e-6)
    # coupling only between neighbours: the pattern is tridiagonal
    assert native_models.bandwidths(model.colptr, model.rowidx) == (1, 1)


# -- C: compiles, and computes the same bits ------------------------------------------------

def draws(count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (float(rng.uniform(0, 2)),
               np.array([rng.uniform(-2, 2), rng.uniform(-1.5, 1.5), rng.uniform(0.05, 3)]),
               rng.normal(size=3), [int(rng.integers(0, 2))], float(rng.uniform(0.1, 1e3)))


def assert_same_bits(cm, pm, t, yv, ypv, modes, cj):
    assert np.array_equal(bits(cm.residual(t, yv, ypv, modes)), bits(pm.residual(t, yv, ypv, modes)))
    assert np.array_equal(bits(cm.jacobian_values(t, yv, ypv, modes, cj)),
                          bits(pm.jacobian_values(t, yv, ypv, modes, cj)))
    assert np.array_equal(bits(cm.events(t, yv, ypv, modes)), bits(pm.events(t, yv, ypv, modes)))
    assert np.array_equal(bits(cm.outputs(t, yv, ypv, modes)), bits(pm.outputs(t, yv, ypv, modes)))
    for k in range(len(pm.fns.resets)):
        assert np.array_equal(bits(cm.reset(k, t, yv, ypv, modes)), bits(pm.reset(k, t, yv, ypv, modes)))


@needs_gcc
def test_c_source_compiles_and_matches_python_bitwise(py_model, tmp_path):
    cm = CModel(MODEL, tmp_path)
    for t, yv, ypv, modes, cj in draws(400, seed=1):
        assert_same_bits(cm, py_model, t, yv, ypv, modes, cj)


@needs_gcc
def test_c_reads_parameters_from_the_context(tmp_path):
    # one compiled model, other parameter values in the context: the bits of the Python bound
    # to those values
    other = PARAMS * np.array([0.5, 1.5, 1.0, -1.0, 3.0, 10.0])
    model = Model(None, fns=FNS, pattern=(MODEL.colptr, MODEL.rowidx), params=other)
    cm, pm = CModel(model, tmp_path), PyModel(model)
    for t, yv, ypv, modes, cj in draws(50, seed=2):
        assert_same_bits(cm, pm, t, yv, ypv, modes, cj)


@needs_gcc
def test_c_outputs_honour_want(tmp_path):
    cm = CModel(MODEL, tmp_path)
    t, yv, ypv, modes, _ = POINTS["y1>1"]
    full = cm.outputs(t, yv, ypv, modes)
    part = cm.outputs(t, yv, ypv, modes, want=[1, 0, 0, 1])
    assert np.isnan(part[[1, 2]]).all()           # not written: the caller's NaN stays
    assert np.array_equal(bits(part[[0, 3]]), bits(full[[0, 3]]))


@needs_gcc
def test_c_element_kernels_match_python_bitwise(tmp_path):
    model = link_model()
    cm, pm = CModel(model, tmp_path), PyModel(model)
    rng = np.random.default_rng(9)
    for _ in range(200):
        t, yv, ypv, cj = float(rng.uniform(0, 3)), rng.normal(size=4), rng.normal(size=4), float(rng.uniform(1, 1e3))
        assert_same_bits(cm, pm, t, yv, ypv, [], cj)


@needs_gcc
def test_c_domain_error_is_nan_in_its_entry_only(tmp_path):
    # C has no exceptions: the NaN stays in the row that computed it (Python fills every row).
    cm = CModel(model_functions([E.sqrt(y(0)) + y(1), y(1) - 1.0], n_modes=0), tmp_path)
    res = cm.residual(0.0, [-1.0, 2.0], [0.0, 0.0], [])
    assert math.isnan(res[0]) and res[1] == 1.0


@pytest.mark.slow
@needs_gcc
def test_c_long_table_matches_python_bitwise(tmp_path):
    table = long_table(400)
    model = model_functions([y(0) - table], outputs=[table], n_modes=0)
    cm, pm = CModel(model, tmp_path), PyModel(model)
    for t in np.random.default_rng(3).uniform(-1.0, 45.0, 300):
        assert bits(cm.outputs(t, [0.5], [0.0], [])) == bits(pm.outputs(t, [0.5], [0.0], []))


def _bundled_scenes():
    from cosim.io import scene
    return sorted(p.stem for p in scene.BUNDLED.glob("*.toml"))


@pytest.mark.slow
@needs_gcc
@pytest.mark.parametrize("name", _bundled_scenes(), ids=_bundled_scenes())
def test_bundled_scene_models_agree_bitwise(name, tmp_path):
    from cosim.compiler import assembly
    from cosim.io import scene

    sc = scene.load(scene.bundled(name))
    system = assembly.assemble(sc.components, sc.connections)
    tables = [(t.var, t.row, t.param, t.jac) for t in system.elements]
    model = Model(None, fns=system.functions, pattern=(system.colptr, system.rowidx), params=system.params,
                  nominal=system.nominal, row_nominal=system.row_nominal, tables=tables)
    pm, cm = PyModel(model), CModel(model, tmp_path)
    # the system's own Python model (System.python_model) is the same function
    own = system.python_model()
    rng = np.random.default_rng(11)
    for _ in range(300):
        yv = system.z0 * (1.0 + 0.4 * rng.standard_normal(system.n)) + 0.05 * rng.standard_normal(system.n)
        ypv = rng.standard_normal(system.n)
        modes = [int(m) for m in rng.integers(0, 2, size=len(system.mode0))]
        t, cj = float(rng.uniform(0, 30)), float(rng.uniform(1.0, 1e4))
        assert_same_bits(cm, pm, t, yv, ypv, modes, cj)
    res = np.zeros(system.n)
    own["residual"](t, yv, ypv, res, modes)
    assert np.array_equal(bits(res), bits(pm.residual(t, yv, ypv, modes)))


def test_c_source_shape():
    src = codegen.c_source(FNS)
    assert '#include "cosim_model.h"' in src
    ctx = r"const cosim_ctx \*c, double t, const double \*y, const double \*yp"
    for name, tail in (("cosim_residual", r", double \*res\)"), ("cosim_jacobian", r", double cj, double \*jv\)"),
                       ("cosim_events", r", double \*g\)"), ("cosim_outputs", r", const int \*want, double \*out\)")):
        assert re.search(rf"^(COSIM_BULKY )?void {name}\({ctx}{tail}", src, re.M), name
    assert re.search(r"^void cosim_reset\(const cosim_ctx \*c, int k, double t, double \*y, const double \*yp\)",
                     src, re.M)
    assert src.count("{") == src.count("}")
    # the long straight-line functions at -O1 under gcc (same IEEE results), nothing elsewhere
    assert re.search(r"^COSIM_BULKY void cosim_jacobian\(", src, re.M) and "#define COSIM_BULKY\n" in src
    assert "pow(y[2], p[2])" in src                 # a runtime exponent stays pow()
    assert re.search(r"\(t\d+ \* t\d+\) \* t\d+", src)   # ** 3 with a constant exponent: products
    for s, _ in FNS.jacobian:                       # Jacobian values by slot
        assert f"jv[{s}] +=" in src


def test_unresolved_symbol_is_rejected():
    model = model_functions([E.symbol("var", "chamber.mass") + y(0)], n_modes=0)
    with pytest.raises(ValueError, match="unresolved"):
        codegen.c_source(model.fns)
    with pytest.raises(ValueError, match="unresolved"):
        codegen.python_source(model.fns)


def test_condition_used_as_value_is_rejected():
    fns = codegen.ModelFunctions(n=1, n_params=0, n_modes=0, residuals=(E.Expr("add", (y(0) > 0.0, y(0))),),
                                 jacobian=(), nnz=0, events=(), outputs=())
    with pytest.raises(TypeError, match="where"):
        codegen.c_source(fns)


@pytest.mark.parametrize("n", [1000, 5000])
def test_a_sum_of_thousands_of_terms_is_generated_without_recursion(n):
    # a scene with thousands of lamps sums their irradiance: an expression chain n levels deep, beyond
    # Python's recursion limit (1000); before, code generation raised RecursionError
    row = y(0)
    for k in range(n):
        row = row + float(k + 1) * y(1)
    model = model_functions([row, y(1)], n_modes=0)
    c_text = codegen.c_source(model.fns)
    assert c_text.count("*") >= n                                  # every term emitted once
    value = PyModel(model).residual(0.0, [0.5, 0.25], [0.0, 0.0], [])[0]
    assert value == E.evaluate(row, {("y", 0): 0.5, ("y", 1): 0.25})   # the same operations, in order
    assert value == 0.5 + 0.25 * (n * (n + 1) // 2)                 # exact: every partial sum is a dyadic

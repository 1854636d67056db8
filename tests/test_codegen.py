"""Code generation (cosim/codegen.py): the generated Python equals expr.evaluate exactly, domain
errors give NaN instead of exceptions, and the generated C computes the same bits as the Python
(the basis of the native and the reference backend taking identical steps)."""

import ctypes
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from cosim import codegen
from cosim import expr as E

GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="no gcc to compile the generated C")
CFLAGS = ("-O2", "-ffp-contract=off", "-fPIC", "-shared")


def y(i): return E.symbol("y", i)
def yp(i): return E.symbol("yp", i)
def p(k): return E.symbol("p", k)


MODE = E.symbol("mode", 0)
T = E.symbol("t", None)
CJ = E.symbol("cj", None)

# inlined in the Python as literals, read from p[] in C: exact round trip or the bits differ
PARAMS = np.array([1.3, 0.7, 3.0, 0.1, 1.0 / 3.0, -2.5e-7])


def jacobian_of(rows, n):
    """(row, column, dF/dy + cj dF/dyp) for every entry not identically zero (as the assembly)."""
    out = []
    for i, row in enumerate(rows):
        for j in range(n):
            entry = E.as_expr(E.derivative(row, y(j)) + CJ * E.derivative(row, yp(j)))
            if not (entry.is_number and entry.payload == 0.0):
                out.append((i, j, entry))
    return tuple(out)


def model_functions(residuals, events=(), outputs=(), n_modes=1):
    n = len(residuals)
    return codegen.ModelFunctions(n=n, n_params=len(PARAMS), n_modes=n_modes, residuals=tuple(residuals),
                                  jacobian=jacobian_of(residuals, n), events=tuple(events),
                                  outputs=tuple(outputs))


# and/or as guards: log(y0) only for y0 > 0, sqrt(-y0) only for y0 < 0 (short circuit)
GUARDED_BY_LOGIC = E.where(E.logical_and(y(0) > 0.0, E.log(y(0)) < 0.5), 1.0,
                           E.where(E.logical_or(y(0) >= 0.0, E.sqrt(-y(0)) > 0.5), 2.0, 3.0))


def hand_model() -> codegen.ModelFunctions:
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
    return model_functions(residuals, events, outputs)


FNS = hand_model()


def leaves(t, yv, ypv, modes, cj=0.0):
    out = {("t", None): t, ("cj", None): cj}
    out.update({("y", i): float(v) for i, v in enumerate(yv)})
    out.update({("yp", i): float(v) for i, v in enumerate(ypv)})
    out.update({("p", k): float(v) for k, v in enumerate(PARAMS)})
    out.update({("mode", k): int(m) for k, m in enumerate(modes)})
    return out


class PyModel:
    def __init__(self, fns, params=PARAMS):
        self.source = codegen.python_source(fns, params)
        self.ns = codegen.load_python(self.source)
        self.fns = fns

    def residual(self, t, yv, ypv, modes):
        res = np.zeros(self.fns.n)
        self.ns["residual"](t, np.asarray(yv, float), np.asarray(ypv, float), res, list(modes))
        return res

    def jacobian(self, t, yv, ypv, modes, cj):
        jj = np.zeros((self.fns.n, self.fns.n))
        self.ns["jacobian"](t, np.asarray(yv, float), np.asarray(ypv, float), np.zeros(self.fns.n), cj, jj,
                            list(modes))
        return jj

    def events(self, t, yv, ypv, modes):
        g = np.zeros(len(self.fns.events))
        self.ns["events"](t, np.asarray(yv, float), np.asarray(ypv, float), g, list(modes))
        return g

    def outputs(self, t, yv, ypv, modes):
        return np.array(self.ns["outputs"](t, np.asarray(yv, float), np.asarray(ypv, float), list(modes)),
                        dtype=float)


_DP = ctypes.POINTER(ctypes.c_double)
_IP = ctypes.POINTER(ctypes.c_int)


class CModel:
    """The generated C, compiled as the brief of the native backend (no contraction), via ctypes."""

    def __init__(self, source, n, n_events, n_outputs, n_modes, params, directory):
        c_file, so_file = directory / "model.c", directory / "model.so"
        c_file.write_text(source)
        done = subprocess.run([GCC, *CFLAGS, "-o", str(so_file), str(c_file), "-lm"],
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        self.lib = ctypes.CDLL(str(so_file))
        head = [ctypes.c_double, _DP, _DP, _DP, _IP]
        for name, extra in (("cosim_residual", [_DP]), ("cosim_jacobian", [ctypes.c_double, _DP]),
                            ("cosim_events", [_DP]), ("cosim_outputs", [_DP])):
            fn = getattr(self.lib, name)
            fn.restype = None
            fn.argtypes = head + extra
        self.n, self.n_events, self.n_outputs = n, n_events, n_outputs
        self.params = np.ascontiguousarray(params, dtype=float)
        self.n_modes = n_modes

    def _args(self, t, yv, ypv, modes):
        self._keep = [np.ascontiguousarray(yv, dtype=float), np.ascontiguousarray(ypv, dtype=float),
                      np.ascontiguousarray(list(modes) or [0], dtype=np.intc)]
        yv, ypv, mv = self._keep
        return [float(t), yv.ctypes.data_as(_DP), ypv.ctypes.data_as(_DP),
                self.params.ctypes.data_as(_DP), mv.ctypes.data_as(_IP)]

    def residual(self, t, yv, ypv, modes):
        out = np.zeros(self.n)
        self.lib.cosim_residual(*self._args(t, yv, ypv, modes), out.ctypes.data_as(_DP))
        return out

    def jacobian(self, t, yv, ypv, modes, cj):
        out = np.zeros(self.n * self.n)
        self.lib.cosim_jacobian(*self._args(t, yv, ypv, modes), float(cj), out.ctypes.data_as(_DP))
        return out.reshape((self.n, self.n), order="F")     # J[column * n + row]

    def events(self, t, yv, ypv, modes):
        out = np.zeros(max(self.n_events, 1))
        self.lib.cosim_events(*self._args(t, yv, ypv, modes), out.ctypes.data_as(_DP))
        return out[:self.n_events]

    def outputs(self, t, yv, ypv, modes):
        out = np.zeros(max(self.n_outputs, 1))
        self.lib.cosim_outputs(*self._args(t, yv, ypv, modes), out.ctypes.data_as(_DP))
        return out[:self.n_outputs]


def c_model(fns, params, directory):
    return CModel(codegen.c_source(fns), fns.n, len(fns.events), len(fns.outputs), fns.n_modes, params,
                  directory)


def bits(a):
    return np.ascontiguousarray(a, dtype=float).view(np.uint64)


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
    return PyModel(FNS)


@pytest.mark.parametrize("point", list(POINTS), ids=list(POINTS))
def test_python_equals_evaluate_exactly(py_model, point):
    # Both are IEEE doubles computing the same operations in the same order: equality, not approx.
    t, yv, ypv, modes, cj = POINTS[point]
    env = leaves(t, yv, ypv, modes, cj)
    res = py_model.residual(t, yv, ypv, modes)
    assert list(res) == [E.evaluate(r, env) for r in FNS.residuals]
    assert np.all(np.isfinite(res))
    jj = py_model.jacobian(t, yv, ypv, modes, cj)
    expected = np.zeros_like(jj)
    for i, j, e in FNS.jacobian:
        expected[i, j] = E.evaluate(e, env)
    assert np.array_equal(jj, expected)
    assert list(py_model.events(t, yv, ypv, modes)) == [E.evaluate(e, env) for e in FNS.events]
    assert list(py_model.outputs(t, yv, ypv, modes)) == [E.evaluate(e, env) for e in FNS.outputs]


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


def test_python_source_inlines_parameters_exactly(py_model):
    src = py_model.source
    assert "0.3333333333333333" in src and "(-2.5e-07)" in src and "p[" not in src


def _residual_source(fns):
    src = codegen.python_source(fns, PARAMS)
    return src[src.index("def residual"):src.index("def jacobian")]


def test_common_subexpressions_are_computed_once():
    s = E.sqrt(y(0) + 1.0)
    fns = model_functions([s * s + s, E.tanh(s)], n_modes=0)
    assert _residual_source(fns).count("_sqrt(") == 1


@pytest.mark.parametrize("y0", [-0.5, 0.5], ids=["branch-not-taken", "branch-taken"])
def test_a_temporary_of_a_branch_stays_in_the_branch(y0):
    # sqrt(y1 + 1) first appears inside a where-branch, then outside it: the outside use must
    # compute it again (reading the branch's temporary fails when the branch was not taken)
    s = E.sqrt(y(1) + 1.0)
    row = E.where(y(0) > 0.0, s * y(0), 0.5) + s
    fns = model_functions([row, y(1)], n_modes=0)
    assert _residual_source(fns).count("_sqrt(") == 2
    value = PyModel(fns).residual(0.0, [y0, 3.0], [0.0, 0.0], [])[0]
    assert value == E.evaluate(row, {("y", 0): y0, ("y", 1): 3.0})


@pytest.mark.parametrize("y0, expected", [(0.5, 1.0), (3.0, 2.0), (-2.0, 2.0), (-0.1, 3.0)],
                         ids=["and-true", "and-false-or-short", "or-true", "or-false"])
def test_logic_short_circuits_in_generated_python(y0, expected):
    # before: both operands' statements ran first, so log(-2) raised and the row was NaN
    fns = model_functions([GUARDED_BY_LOGIC + y(1), y(1)], n_modes=0)
    res = PyModel(fns).residual(0.0, [y0, 0.0], [0.0, 0.0], [])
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
    fns = model_functions([bad, y(1) - 1.0], events=[bad], outputs=[bad, y(1)], n_modes=0)
    model = PyModel(fns)
    yv, ypv = [y0, 2.0], [0.0, 0.0]
    assert np.all(np.isnan(model.residual(0.0, yv, ypv, [])))      # the whole row vector
    assert np.all(np.isnan(model.jacobian(0.0, yv, ypv, [], 1.0)))
    assert np.all(np.isnan(model.events(0.0, yv, ypv, [])))
    assert np.all(np.isnan(model.outputs(0.0, yv, ypv, [])))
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
    fns = model_functions([y(0) - table], outputs=[table], n_modes=0)
    model = PyModel(fns)
    depth = max(len(line) - len(line.lstrip(" ")) for line in model.source.splitlines()) // 4
    assert depth <= 4
    for t in (-1.0, 0.0, 0.05, 12.34, 39.85, 39.9, 100.0):
        assert model.outputs(t, [0.0], [0.0], [])[0] == E.evaluate(table, {("t", None): t})


# -- C: compiles, and computes the same bits ------------------------------------------------

def draws(count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (float(rng.uniform(0, 2)),
               np.array([rng.uniform(-2, 2), rng.uniform(-1.5, 1.5), rng.uniform(0.05, 3)]),
               rng.normal(size=3), [int(rng.integers(0, 2))], float(rng.uniform(0.1, 1e3)))


@needs_gcc
def test_c_source_compiles_and_matches_python_bitwise(py_model, tmp_path):
    cm = c_model(FNS, PARAMS, tmp_path)
    for t, yv, ypv, modes, cj in draws(400, seed=1):
        assert np.array_equal(bits(cm.residual(t, yv, ypv, modes)), bits(py_model.residual(t, yv, ypv, modes)))
        assert np.array_equal(bits(cm.jacobian(t, yv, ypv, modes, cj)),
                              bits(py_model.jacobian(t, yv, ypv, modes, cj)))
        assert np.array_equal(bits(cm.events(t, yv, ypv, modes)), bits(py_model.events(t, yv, ypv, modes)))
        assert np.array_equal(bits(cm.outputs(t, yv, ypv, modes)), bits(py_model.outputs(t, yv, ypv, modes)))


@needs_gcc
def test_c_domain_error_is_nan_in_its_entry_only(tmp_path):
    # C has no exceptions: the NaN stays in the row that computed it (Python fills every row).
    fns = model_functions([E.sqrt(y(0)) + y(1), y(1) - 1.0], n_modes=0)
    cm = c_model(fns, PARAMS, tmp_path)
    res = cm.residual(0.0, [-1.0, 2.0], [0.0, 0.0], [])
    assert math.isnan(res[0]) and res[1] == 1.0


@needs_gcc
def test_c_long_table_matches_python_bitwise(tmp_path):
    table = long_table(400)
    fns = model_functions([y(0) - table], outputs=[table], n_modes=0)
    cm, pm = c_model(fns, PARAMS, tmp_path), PyModel(fns)
    for t in np.random.default_rng(3).uniform(-1.0, 45.0, 300):
        assert bits(cm.outputs(t, [0.5], [0.0], [])) == bits(pm.outputs(t, [0.5], [0.0], []))


def _bundled_scenes():
    from cosim import scene
    return sorted(p.stem for p in scene.BUNDLED.glob("*.toml"))


@needs_gcc
@pytest.mark.parametrize("name", _bundled_scenes(), ids=_bundled_scenes())
def test_bundled_scene_models_agree_bitwise(name, tmp_path):
    from cosim import assembly, scene

    sc = scene.load(scene.bundled(name))
    system = assembly.assemble(sc.components, sc.connections)
    fns = system.functions
    pm = PyModel(fns, system.params)
    cm = c_model(fns, system.params, tmp_path)
    rng = np.random.default_rng(11)
    for _ in range(300):
        yv = system.z0 * (1.0 + 0.4 * rng.standard_normal(system.n)) + 0.05 * rng.standard_normal(system.n)
        ypv = rng.standard_normal(system.n)
        modes = [int(m) for m in rng.integers(0, 2, size=len(system.mode0))]
        t, cj = float(rng.uniform(0, 30)), float(rng.uniform(1.0, 1e4))
        assert np.array_equal(bits(cm.residual(t, yv, ypv, modes)), bits(pm.residual(t, yv, ypv, modes)))
        assert np.array_equal(bits(cm.jacobian(t, yv, ypv, modes, cj)), bits(pm.jacobian(t, yv, ypv, modes, cj)))
        assert np.array_equal(bits(cm.events(t, yv, ypv, modes)), bits(pm.events(t, yv, ypv, modes)))
        assert np.array_equal(bits(cm.outputs(t, yv, ypv, modes)), bits(pm.outputs(t, yv, ypv, modes)))


def test_c_source_shape():
    src = codegen.c_source(FNS)
    for name in ("cosim_residual", "cosim_jacobian", "cosim_events", "cosim_outputs"):
        assert re.search(rf"^void {name}\(double t, const double \*y, const double \*yp, "
                         rf"const double \*p, const int \*mode", src, re.M)
    assert src.count("{") == src.count("}")
    assert "pow(y[2], p[2])" in src                 # a runtime exponent stays pow()
    assert re.search(r"\(t\d+ \* t\d+\) \* t\d+", src)   # ** 3 with a constant exponent: products


def test_unresolved_symbol_is_rejected():
    fns = model_functions([E.symbol("var", "chamber.mass") + y(0)], n_modes=0)
    with pytest.raises(ValueError, match="unresolved"):
        codegen.c_source(fns)
    with pytest.raises(ValueError, match="unresolved"):
        codegen.python_source(fns, PARAMS)


def test_condition_used_as_value_is_rejected():
    fns = codegen.ModelFunctions(n=1, n_params=0, n_modes=0, residuals=(E.Expr("add", (y(0) > 0.0, y(0))),),
                                 jacobian=(), events=(), outputs=())
    with pytest.raises(TypeError, match="where"):
        codegen.c_source(fns)

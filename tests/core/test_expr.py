"""The symbolic expression graph (cosim/core/expr.py): building, numbers, derivatives, evaluation."""

import copy
import gc
import math
import os
import pickle
import subprocess
import sys
import weakref

import numpy as np
import pytest

from cosim.core import expr as E
from cosim.core.expr import ONE, ZERO

X = E.symbol("y", 0)
Y = E.symbol("y", 1)
A = E.symbol("p", 0)            # a parameter leaf, held constant when differentiating by X


# -- building: simplification, folding, interning ----------------------------------------------

@pytest.mark.parametrize("build, expected", [
    (lambda: X + 0, lambda: X),
    (lambda: 0 + X, lambda: X),
    (lambda: X + 0.0, lambda: X),
    (lambda: X - 0, lambda: X),
    (lambda: 0 - X, lambda: E.neg(X)),
    (lambda: X - X, lambda: ZERO),
    (lambda: 0 * X, lambda: ZERO),
    (lambda: X * 0.0, lambda: ZERO),
    (lambda: X * 1, lambda: X),
    (lambda: 1.0 * X, lambda: X),
    (lambda: X * -1, lambda: E.neg(X)),
    (lambda: X / 1, lambda: X),
    (lambda: 0 / X, lambda: ZERO),
    (lambda: X ** 1, lambda: X),
    (lambda: X ** 0, lambda: ONE),
    (lambda: -(-X), lambda: X),
    (lambda: +X, lambda: X),
], ids=["x+0", "0+x", "x+0.0", "x-0", "0-x", "x-x", "0*x", "x*0.0", "x*1", "1*x", "x*-1", "x/1",
        "0/x", "x**1", "x**0", "--x", "+x"])
def test_simplification(build, expected):
    assert build() is expected()


@pytest.mark.parametrize("build, value", [
    (lambda: E.number(2) + 3, 5.0),
    (lambda: E.number(2) - 3.5, -1.5),
    (lambda: E.number(2) * 3, 6.0),
    (lambda: E.number(3) / 4, 0.75),
    (lambda: E.number(2) ** 3, 8.0),
    (lambda: E.number(2) ** 0.5, math.sqrt(2.0)),
    (lambda: -E.number(2), -2.0),
    (lambda: E.sqrt(E.number(4.0)), 2.0),
    (lambda: E.exp(E.number(0.0)), 1.0),
    (lambda: E.tanh(E.number(0.5)), math.tanh(0.5)),
], ids=["add", "sub", "mul", "div", "pow3", "pow-half", "neg", "sqrt", "exp", "tanh"])
def test_constant_folding(build, value):
    node = build()
    assert isinstance(node, E.Expr) and node.is_number
    assert node.payload == value


def test_comparison_of_constants_folds_to_a_boolean_node():
    assert (E.number(1) < 2).op == "bool" and (E.number(1) < 2).payload is True
    assert (E.number(3) <= 2).payload is False
    assert E.eq(E.number(2), 2.0).payload is True


@pytest.mark.parametrize("condition, taken", [
    (lambda: E.number(1) < 2, "first"),
    (lambda: E.number(1) > 2, "second"),
    (lambda: True, "first"),
    (lambda: False, "second"),
    (lambda: np.float64(1.0) < 2.0, "first"),     # a NumPy boolean, as from numeric tables
    (lambda: np.float64(3.0) < 2.0, "second"),
], ids=["expr-true", "expr-false", "py-true", "py-false", "numpy-true", "numpy-false"])
def test_where_with_constant_condition_picks_a_branch(condition, taken):
    out = E.where(condition(), X, Y)
    assert out is (X if taken == "first" else Y)


def test_where_with_equal_branches_is_the_branch():
    assert E.where(X > 0, Y + 1, Y + 1) is Y + 1


def test_interning_makes_structurally_equal_expressions_identical():
    a = E.sqrt(X * 2.0 + E.tanh(Y)) / (1.0 + A)
    b = E.sqrt(E.symbol("y", 0) * 2.0 + E.tanh(E.symbol("y", 1))) / (1.0 + E.symbol("p", 0))
    assert a is b
    assert E.number(1.5) is E.number(1.5)
    assert E.where(X > 0, X, Y) is E.where(X > 0, X, Y)
    # structural, not algebraic: different operands or order are different nodes
    assert X + Y is not Y + X
    assert E.symbol("y", 0) is not E.symbol("yp", 0)


@pytest.mark.parametrize("condition", [
    lambda: X, lambda: X + 1.0, lambda: 1.0, lambda: 0, lambda: np.float64(1.0), lambda: "x > 0",
], ids=["symbol", "sum", "float", "int", "numpy-float", "string"])
def test_where_rejects_non_conditions(condition):
    with pytest.raises(TypeError):
        E.where(condition(), 1.0, 2.0)


@pytest.mark.parametrize("node", [lambda: X, lambda: X + 1.0, lambda: X > 0, lambda: E.eq(X, 1.0)],
                         ids=["symbol", "sum", "comparison", "eq"])
def test_truth_value_of_an_expression_raises(node):
    with pytest.raises(TypeError, match="where"):
        bool(node())


def test_equality_operator_keeps_python_meaning():
    assert (X == X) is True
    assert (X == Y) is False
    assert E.eq(X, Y).op == "eq"


def test_as_expr_rejects_other_types():
    with pytest.raises(TypeError):
        E.as_expr("1.0")
    with pytest.raises(TypeError):
        X + [1.0]


def test_logic_folds_constant_operands():
    c = X > 0
    assert E.logical_and(True, c) is c
    assert E.logical_and(c, False).payload is False
    assert E.logical_or(False, c) is c
    assert E.logical_or(c, True).payload is True
    assert E.logical_and(np.bool_(True), np.bool_(False)) is False
    assert E.logical_or(np.bool_(True), c).payload is True


# -- numbers in, numbers out ---------------------------------------------------------------

@pytest.mark.parametrize("fn, reference, args", [
    (E.tanh, math.tanh, (0.37,)),
    (E.sqrt, math.sqrt, (2.0,)),
    (E.sqrt, math.sqrt, (9,)),
    (E.exp, math.exp, (-1.3,)),
    (E.log, math.log, (2.5,)),
    (E.sin, math.sin, (0.7,)),
    (E.cos, math.cos, (0.7,)),
    (E.atan, math.atan, (-3.1,)),
    (E.fabs, math.fabs, (-2.25,)),
    (E.cosh, math.cosh, (1.1,)),
    (E.sinh, math.sinh, (-1.1,)),
    (E.neg, lambda a: -a, (1.5,)),
    (E.power, math.pow, (2.0, 0.5)),
    (E.power, math.pow, (1.7, -1.3)),
    (E.power, math.pow, (3.0, 4.0)),
    (E.maximum, max, (1.0, 2.0)),
    (E.maximum, max, (-1.0, -2.0)),
    (E.minimum, min, (1.0, 2.0)),
    (E.minimum, min, (-1.0, -2.0)),
    (E.where, lambda c, a, b: a if c else b, (True, 1.5, 2.5)),
    (E.where, lambda c, a, b: a if c else b, (False, 1.5, 2.5)),
    (E.where, lambda c, a, b: a if c else b, (1.0 < 2.0, 1.5, 2.5)),
], ids=["tanh", "sqrt", "sqrt-int", "exp", "log", "sin", "cos", "atan", "fabs", "cosh", "sinh",
        "neg", "pow-half", "pow-negative", "pow-4", "max", "max-negative", "min", "min-negative",
        "where-true", "where-false", "where-compare"])
def test_functions_on_plain_numbers_give_the_math_value(fn, reference, args):
    out = fn(*args)
    assert not isinstance(out, E.Expr)
    assert out == reference(*args)


@pytest.mark.parametrize("base", [1.1, 0.3, 7.77, -2.9], ids=["1.1", "0.3", "7.77", "-2.9"])
def test_integer_powers_are_products_as_in_the_generated_code(base):
    # x**2 and x**3 are x*x and (x*x)*x, exactly what codegen emits for a constant exponent, so a
    # physics function gives the same bits on floats and compiled; (math.pow(x, 3) can differ in
    # the last bit from the two-product form: it is correctly rounded once).
    assert E.power(base, 2) == base * base
    assert E.power(base, 3.0) == (base * base) * base
    assert base ** E.number(3) is E.number((base * base) * base)


def test_operators_on_expressions_and_numbers_build_nodes():
    assert (2.0 * X).op == "mul" and (2.0 * X).args == (E.number(2.0), X)
    assert (2.0 - X).op == "sub" and (2.0 / X).op == "div" and (2.0 ** X).op == "pow"


def _libm():
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("m")
    if name is None:
        pytest.skip("no libm to compare with")
    lib = ctypes.CDLL(name)
    for fn, arity in (("sqrt", 1), ("log", 1), ("exp", 1), ("cosh", 1), ("sinh", 1), ("sin", 1),
                      ("pow", 2)):
        getattr(lib, fn).restype = ctypes.c_double
        getattr(lib, fn).argtypes = [ctypes.c_double] * arity
    return lib


IEEE_CASES = [("sqrt", (-1.0,)), ("log", (0.0,)), ("log", (-0.0,)), ("log", (-1.0,)),
              ("exp", (1000.0,)), ("cosh", (-1000.0,)), ("sinh", (-1000.0,)), ("sinh", (1000.0,)),
              ("sin", (math.inf,)), ("pow", (0.0, -1.0)), ("pow", (-0.0, -1.0)), ("pow", (-0.0, -2.0)),
              ("pow", (0.0, -0.5)), ("pow", (-8.0, 1.0 / 3.0)), ("pow", (10.0, 400.0)),
              ("pow", (-10.0, 401.0)), ("pow", (-10.0, 400.0))]
_BY_NAME = {"sqrt": E.sqrt, "log": E.log, "exp": E.exp, "cosh": E.cosh, "sinh": E.sinh,
            "sin": E.sin, "pow": E.power}


def _same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


@pytest.mark.parametrize("name, args", IEEE_CASES, ids=[f"{n}{a}" for n, a in IEEE_CASES])
def test_special_values_on_plain_numbers_and_constants_are_those_of_c(name, args):
    # The reference is the C library itself (ctypes): a domain error, an overflow or a pole gives
    # C's nan/+-inf instead of a Python exception, for plain numbers and for constant folding.
    c_value = getattr(_libm(), name)(*args)
    assert _same(_BY_NAME[name](*args), c_value)
    if not any(a == 0.0 and math.copysign(1.0, a) < 0 for a in args):   # folding: no signed zeros
        folded = _BY_NAME[name](*map(E.number, args))
        assert folded.is_number and _same(folded.payload, c_value)


@pytest.mark.parametrize("a, b, expected", [
    (1.0, 0.0, math.inf), (-1.0, 0.0, -math.inf), (1.0, -0.0, -math.inf), (0.0, 0.0, math.nan),
], ids=["1/0", "-1/0", "1/-0", "0/0"])
def test_division_by_zero_on_plain_numbers_is_ieee(a, b, expected):
    assert _same(E.div(a, b), expected)


def test_constant_folding_in_an_untaken_branch_does_not_raise():
    f = E.where(X > 0.0, E.sqrt(E.number(-1.0)) + X, X)
    assert E.evaluate(f, {("y", 0): -2.0}) == -2.0


# -- derivatives against central finite differences -----------------------------------------

# Central difference with step h = 1e-5 max(1, |x|): truncation error h^2 |f'''| / 6 ~ 1e-10 and
# round-off ~ eps |f| / h ~ 1e-11 for the O(1..10) values below, so rel 1e-6 / abs 1e-7 passes
# a correct derivative with a margin of 1000 and fails any wrong rule (which errs by O(1)).
# Points are at least 0.05 (>> h) away from every switch of a piecewise expression.
DERIVATIVE_CASES = {
    "polynomial": (3.0 * X ** 3 - 2.0 * X ** 2 + X - 5.0, (-1.7, -0.2, 0.4, 2.3)),
    "quotient": ((X * X + 1.0) / (X - 3.0), (-1.0, 0.5, 2.0, 4.5)),
    "product-of-functions": (E.tanh(2.0 * X) * X, (-1.2, 0.1, 0.9)),
    "sqrt": (E.sqrt(X * X + A), (-2.0, 0.0, 1.3)),
    "exp": (E.exp(-X * X / A), (-1.0, 0.3, 1.8)),
    "log": (E.log(X * X + 1.0), (-2.0, 0.25, 3.0)),
    "pow-symbolic-exponent": (X ** A, (0.3, 1.0, 2.7)),
    "pow-both-symbolic": ((X * X + 1.0) ** X, (-0.8, 0.5, 1.6)),
    "pow-constant-exponent": (X ** 2.5 + X ** -1.0, (0.4, 1.0, 3.0)),
    "number-to-symbolic-power": (2.0 ** X, (-1.0, 0.5, 2.0)),
    "trig": (E.sin(X) * E.cos(2.0 * X) + E.atan(X / A), (-2.0, 0.3, 1.4)),
    "hyperbolic": (E.cosh(X) - 0.5 * E.sinh(X), (-1.5, 0.2, 1.1)),
    "where": (E.where(X > 1.0, X * X, 3.0 * X - 2.0), (0.3, 0.95, 1.05, 2.0)),
    "where-nested": (E.where(X < 0.0, -X, E.where(X < 1.0, X * X, E.sqrt(X))), (-1.0, -0.1, 0.1, 0.9, 1.1, 4.0)),
    "abs": (E.fabs(X - 0.5) * X, (-1.0, 0.4, 0.6, 2.0)),
    "max-min": (E.maximum(X, 0.2 * X * X) + E.minimum(X, 1.0), (-1.0, 0.5, 1.5, 6.0)),
    "neg": (-(X * E.exp(X)), (-0.5, 0.7)),
}
POINTS = [(name, x) for name, (_, xs) in DERIVATIVE_CASES.items() for x in xs]


@pytest.mark.parametrize("name, x", POINTS, ids=[f"{n}@{x}" for n, x in POINTS])
def test_derivative_matches_central_difference(name, x):
    f, _ = DERIVATIVE_CASES[name]
    a = 1.7

    def at(v):
        return E.evaluate(f, {("y", 0): v, ("p", 0): a})

    h = 1e-5 * max(1.0, abs(x))
    fd = (at(x + h) - at(x - h)) / (2.0 * h)
    exact = E.evaluate(E.derivative(f, X), {("y", 0): x, ("p", 0): a})
    assert exact == pytest.approx(fd, rel=1e-6, abs=1e-7)


@pytest.mark.parametrize("x", [-1.3, 0.5, 2.0], ids=["-1.3", "0.5", "2.0"])
def test_derivative_closed_forms(x):
    leaves = {("y", 0): x, ("p", 0): 1.7}
    d = lambda f: E.evaluate(E.derivative(f, X), leaves)  # noqa: E731
    assert d(X ** 3) == pytest.approx(3 * x * x, rel=1e-15)
    assert d(E.tanh(X)) == pytest.approx(1.0 - math.tanh(x) ** 2, rel=1e-15)
    assert d(E.sin(X)) == pytest.approx(math.cos(x), rel=1e-15)
    assert d(E.atan(X)) == pytest.approx(1.0 / (1.0 + x * x), rel=1e-15)
    assert d(E.exp(A * X)) == pytest.approx(1.7 * math.exp(1.7 * x), rel=1e-15)


def test_derivative_of_independent_and_identity():
    assert E.derivative(X, X) is ONE
    assert E.derivative(Y * A + 3.0, X) is ZERO
    assert E.derivative(E.sqrt(Y), X) is ZERO
    # a switch on X with branches free of X differentiates to 0 on both sides
    assert E.derivative(E.where(X > 0, Y, 2.0 * Y), X) is ZERO
    # the derivative is with respect to the exact leaf: ('yp', 0) is not ('y', 0)
    assert E.derivative(E.symbol("yp", 0), X) is ZERO


def test_derivative_of_where_keeps_the_condition():
    d = E.derivative(E.where(X > 1.0, X * X, 3.0 * X), X)
    assert d.op == "where" and d.args[0] is (X > 1.0)
    assert E.evaluate(d, {("y", 0): 2.0}) == 4.0
    assert E.evaluate(d, {("y", 0): 0.0}) == 3.0


# -- substitute, symbols_of ---------------------------------------------------------------------

def test_substitute_replaces_leaves_and_simplifies():
    f = X * Y + E.sin(X)
    g, h = E.substitute([f, Y + 1.0], {X: E.number(2.0), Y: E.symbol("p", 3)})
    assert g is 2.0 * E.symbol("p", 3) + E.sin(E.number(2.0))
    assert h is E.symbol("p", 3) + 1.0
    assert E.substitute([X * Y], {X: 0.0})[0] is ZERO          # 0 * y simplifies
    assert E.substitute([X * Y], {Y: 1.0})[0] is X
    # a condition that becomes constant selects its branch
    assert E.substitute([E.where(X > 0.0, E.sqrt(Y), Y)], {X: 1.0})[0] is E.sqrt(Y)
    assert E.substitute([E.where(X > 0.0, E.sqrt(Y), Y)], {X: -1.0})[0] is Y


def test_substitute_leaves_untouched_graphs_identical_and_accepts_numbers():
    f = E.where(X > 0.0, E.tanh(X), -X) + A
    assert E.substitute([f], {Y: 3.0})[0] is f
    assert E.substitute([f], {})[0] is f
    assert E.substitute([3.0], {X: 1.0})[0] is E.number(3.0)


def test_substitute_then_evaluate_equals_evaluate_with_values():
    f = E.sqrt(X * X + Y) / (1.0 + E.exp(-A * X)) + E.where(X < Y, X, Y)
    leaves = {("y", 0): 0.7, ("y", 1): 1.9, ("p", 0): 2.5}
    folded = E.substitute([f], {E.symbol(*k): v for k, v in leaves.items()})[0]
    assert folded.is_number
    assert folded.payload == E.evaluate(f, leaves)


def test_substitute_by_expressions_composes():
    f = X * X + 1.0
    g = E.substitute([f], {X: E.sin(Y)})[0]
    assert g is E.sin(Y) * E.sin(Y) + 1.0


def test_symbols_of():
    f = X * Y + E.sin(X) + A * E.symbol("yp", 0) + E.symbol("t", None)
    found = E.symbols_of([f])
    assert len(found) == len(set(found)) == 5
    assert set(found) == {X, Y, A, E.symbol("yp", 0), E.symbol("t", None)}
    assert set(E.symbols_of([f], ("y",))) == {X, Y}
    assert E.symbols_of([f], ("p", "t")) in ([A, E.symbol("t", None)], [E.symbol("t", None), A])
    assert E.symbols_of([E.number(1.0)]) == []
    # several roots share one walk: each leaf listed once
    assert sorted(s.payload for s in E.symbols_of([X + 1.0, X * Y], ("y",))) == [("y", 0), ("y", 1)]


def test_symbols_of_sees_conditions():
    f = E.where(E.symbol("mode", 0) > 0.5, X, 1.0)
    assert set(E.symbols_of([f])) == {E.symbol("mode", 0), X}


# -- evaluate ------------------------------------------------------------------------------

@pytest.mark.parametrize("f, x, expected", [
    (E.where(X > 0.0, E.sqrt(X), 0.0), -1.0, 0.0),
    (E.where(X > 0.0, E.sqrt(X), 0.0), 4.0, 2.0),
    (E.where(X > 0.0, E.log(X), X / (X - X + 0.0 * Y)), 1.0, 0.0),
    (E.where(X <= 0.0, -X, E.log(X)), 0.0, 0.0),
    (E.where(E.ne(X, 0.0), 1.0 / X, 5.0), 0.0, 5.0),
    (E.where(X > 0.0, E.sqrt(X), E.where(X > -1.0, X, E.log(-X))), -0.5, -0.5),
], ids=["sqrt-guard-negative", "sqrt-guard-positive", "untaken-division", "log-guard",
        "division-guard", "nested-guard"])
def test_evaluate_only_evaluates_the_taken_branch(f, x, expected):
    assert E.evaluate(f, {("y", 0): x, ("y", 1): 0.0}) == expected


def test_evaluate_raises_for_a_domain_error_in_the_taken_branch():
    with pytest.raises(ValueError):
        E.evaluate(E.where(X < 0.0, E.sqrt(X), X), {("y", 0): -1.0})


def test_evaluate_short_circuits_logic():
    guarded = E.where(E.logical_and(X > 0.0, E.sqrt(X) > 1.0), 1.0, 2.0)
    assert E.evaluate(guarded, {("y", 0): -1.0}) == 2.0
    assert E.evaluate(guarded, {("y", 0): 4.0}) == 1.0
    either = E.where(E.logical_or(X < 0.0, E.log(X) > 1.0), 1.0, 2.0)
    assert E.evaluate(either, {("y", 0): -1.0}) == 1.0
    assert E.evaluate(either, {("y", 0): 1.0}) == 2.0


def test_evaluate_numbers_and_mode_leaves():
    assert E.evaluate(2.5, {}) == 2.5
    f = E.where(E.eq(E.symbol("mode", 0), 1.0), X, -X)
    assert E.evaluate(f, {("y", 0): 3.0, ("mode", 0): 1}) == 3.0
    assert E.evaluate(f, {("y", 0): 3.0, ("mode", 0): 0}) == -3.0


def test_evaluate_shared_subexpressions():
    s = E.sqrt(X + 1.0)
    assert E.evaluate(s * s + s, {("y", 0): 3.0}) == 6.0
    assert E.evaluate(E.where(s > 1.0, s, -s), {("y", 0): -0.75}) == -0.5


@pytest.mark.parametrize("exponent", [2.0, 3.0, 0.5, -1.5], ids=["2", "3", "0.5", "-1.5"])
def test_evaluate_power_follows_the_generated_arithmetic(exponent):
    # constant exponent 2 or 3: the products codegen emits; a runtime exponent (parameter leaf):
    # libm pow, as the generated pow(a, p[k]) -- even when the parameter's value is 2 or 3.
    rng = np.random.default_rng(7)
    for base in rng.uniform(0.5, 2.0, 50):
        base = float(base)
        constant = E.evaluate(X ** exponent, {("y", 0): base})
        runtime = E.evaluate(X ** A, {("y", 0): base, ("p", 0): exponent})
        assert constant == E.power(base, exponent)
        assert runtime == math.pow(base, exponent)


def test_evaluate_a_deep_piecewise_chain_without_recursion():
    # a 5000-knot table nests 5000 where()s; evaluation must not recurse once per level
    knots = [float(k) for k in range(5000)]
    f = E.number(-1.0)
    for k in reversed(knots):
        f = E.where(X < k, X * 2.0 + k, f)
    assert E.evaluate(f, {("y", 0): 4321.5}) == 4321.5 * 2.0 + 4322.0
    assert E.evaluate(f, {("y", 0): 1e9}) == -1.0


def test_to_text_is_readable():
    assert E.to_text(E.where(X > 0.0, E.sqrt(X), A * E.symbol("t", None))) == \
        "where((y[0] > 0.0), sqrt(y[0]), (p[0] * t))"
    assert repr(X + 1.0) == "(y[0] + 1.0)"


# -- interning: the table, stale entries, reused ids -------------------------------------------

def _fresh(tag):
    """A leaf no other test uses (its nodes die when the test drops them)."""
    return E.symbol("test-fresh", tag)


def test_dead_nodes_leave_the_intern_table():
    gc.collect()
    before = len(E._INTERNED)
    x = _fresh("table")
    f = x
    for k in range(3000):
        f = E.tanh(f * (1.0 + k)) + x
    assert len(E._INTERNED) > before + 6000
    del f, x
    gc.collect()
    assert len(E._INTERNED) <= before + 2        # only the constants and leaf kept by someone else


@pytest.mark.slow
def test_nodes_built_on_reused_ids_are_right():
    # build, drop, rebuild with other operands: the new operands often get the ids of the dead
    # ones, and the table must never hand out a node for different operands
    for k in range(300):
        a, b = _fresh(("a", k)), _fresh(("b", k))
        node = a + b
        assert node.args[0] is a and node.args[1] is b
        assert a + b is node and b + a is not node
        del a, b, node
        if k % 50 == 0:
            gc.collect()


def test_a_found_node_is_checked_against_the_requested_structure():
    # a stale entry (here planted by hand) under the key of (a, b) that holds a node of other
    # operands is not returned, and is replaced by the right node
    a, b = _fresh("stale-a"), _fresh("stale-b")
    decoy = E.Expr("add", (a, a))
    key = ("add", None, id(a), id(b))
    E._INTERNED[key] = weakref.KeyedRef(decoy, E._forget, key)
    node = E.Expr("add", (a, b))
    assert node is not decoy and node.args[0] is a and node.args[1] is b
    assert E.Expr("add", (a, b)) is node
    assert E.Expr("add", (a, a)) is decoy


def test_nan_constants_keep_their_payload_and_signed_zero_folds_to_zero():
    nan = float("nan")
    assert math.isnan(E.number(nan).payload)
    assert E.Expr("num", (), nan) is E.Expr("num", (), nan)     # the same NaN object: one node
    assert E.number(-0.0) is E.number(0.0)                       # as before: payloads compare with ==


def test_repr_of_a_graph_with_much_sharing_stays_short():
    f = X
    for _ in range(200):           # 2^200 characters if every use were written out
        f = f * f + 1.0
    assert len(repr(f)) < 3 * E._REPR_LIMIT
    assert repr(X + 1.0) == E.to_text(X + 1.0)


def test_derivative_memo_is_shared_by_roots_and_keyed_by_nodes():
    memo = {}
    f = E.tanh(X * Y) + X
    g = f * f
    df = E.derivative(f, X, memo)
    assert memo[f] is df
    assert E.derivative(g, X, memo) is E.derivative(g, X)
    assert all(isinstance(k, E.Expr) for k in memo)


# -- pickling ---------------------------------------------------------------------------------

def _chain(leaf, n):
    f = leaf
    for k in range(n):
        f = f + leaf if k % 2 else f + E.number(float(k)) * leaf
    return f


def _structure(root):
    nodes = E.walk([root])
    index = {n: k for k, n in enumerate(nodes)}
    return [(n.op, n.payload, tuple(index[a] for a in n.args)) for n in nodes]


SAMPLES = {
    "leaf": lambda: X,
    "number": lambda: E.number(2.5),
    "bool": lambda: E.number(1.0) < 2.0,
    "arithmetic": lambda: E.sqrt(X * X + A) / (1.0 + E.exp(-A * X)) - Y ** 3,
    "piecewise": lambda: E.where(E.logical_and(X > 0.0, Y < 1.0), E.log(X), E.fabs(Y)),
    "shared": lambda: (lambda s: s * s + E.tanh(s))(E.sqrt(X + 1.0)),
    "time-and-cj": lambda: E.symbol("t", None) * E.symbol("cj", None) + E.symbol("yp", 0),
}


@pytest.mark.parametrize("name", list(SAMPLES))
@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_pickle_round_trip_gives_the_interned_node(name, protocol):
    f = SAMPLES[name]()
    g = pickle.loads(pickle.dumps(f, protocol=protocol))
    assert g is f


def test_pickle_of_several_roots_keeps_identity_and_sharing():
    s = E.sqrt(X + 1.0)
    roots = [s * s, s + Y, s]
    out = pickle.loads(pickle.dumps(roots))
    assert all(a is b for a, b in zip(out, roots))
    assert out[0].args[0] is out[1].args[0] is out[2]


def test_unpickled_graph_rebuilds_the_structure_after_the_original_died():
    leaf = _fresh("pickle")
    f = E.where(leaf > 0.5, E.sqrt(leaf * leaf + 1.0) * leaf, -leaf) + E.tanh(leaf * 3.0)
    leaves = {("test-fresh", "pickle"): 0.8}
    value, structure, data = E.evaluate(f, leaves), _structure(f), pickle.dumps(f)
    before = len(E._INTERNED)
    del f, leaf
    gc.collect()
    assert len(E._INTERNED) < before              # the nodes are gone
    g = pickle.loads(data)
    assert _structure(g) == structure
    assert E.evaluate(g, leaves) == value
    assert pickle.loads(data) is g                # interned again
    assert g.args[1] is E.tanh(_fresh("pickle") * 3.0)


def test_unpickle_in_a_fresh_process_evaluates_the_same():
    f = SAMPLES["arithmetic"]() + SAMPLES["piecewise"]() * SAMPLES["shared"]()
    leaves = {("y", 0): 0.7, ("y", 1): 0.4, ("p", 0): 2.5}
    code = ("import pickle, sys; from cosim.core import expr as E; g = pickle.loads(sys.stdin.buffer.read()); "
            "print(repr(E.evaluate(g, {('y', 0): 0.7, ('y', 1): 0.4, ('p', 0): 2.5})), "
            "len(E.walk([g])), E.to_text(g) == sys.argv[1])")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(E.__file__))))   # this checkout (cosim/core/expr.py)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", code, E.to_text(f)], input=pickle.dumps(f),
                          capture_output=True, check=True, cwd=root, env=env)
    value, count, same_text = proc.stdout.decode().split()
    assert float(value) == E.evaluate(f, leaves)
    assert int(count) == len(E.walk([f])) and same_text == "True"


@pytest.mark.slow
@pytest.mark.parametrize("depth", [20_000], ids=["20000"])
def test_pickle_of_a_deep_graph_needs_no_recursion(depth):
    leaf = _fresh("deep")
    f = _chain(leaf, depth)
    table = E.where(leaf < 0.0, -leaf, E.number(0.0))
    for k in range(depth // 4):                      # a deep piecewise table as well
        table = E.where(leaf < float(k), leaf * float(k), table)
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(1000)                      # the default: no headroom borrowed
    try:
        data = pickle.dumps([f, table])
        out = pickle.loads(data)
    finally:
        sys.setrecursionlimit(limit)
    assert out[0] is f and out[1] is table
    leaves = {("test-fresh", "deep"): 0.5}
    assert E.evaluate(out[0], leaves) == E.evaluate(f, leaves)


def test_copy_and_deepcopy_are_the_node():
    f = E.sqrt(X + 1.0) * Y
    assert copy.copy(f) is f and copy.deepcopy(f) is f
    assert copy.deepcopy({"row": [f, 2.0]})["row"][0] is f

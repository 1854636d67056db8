"""The symbolic expression graph (cosim/expr.py): building, numbers, derivatives, evaluation."""

import math

import numpy as np
import pytest

from cosim import expr as E
from cosim.expr import ONE, ZERO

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

"""The operations of :mod:`cosim.core.expr`: one table read by every reader of an expression graph.

Each :class:`Operation` gives its arity, its kind, its value on floats (the arithmetic of the
generated code: IEEE doubles, libm for the functions) and its spelling in each dialect that
writes it out: C (:mod:`cosim.compiler.codegen`, the compiled model and FMUs), Python (the same
module's reference model), NumPy (the vectorised statics of :mod:`cosim.robot.statics`) and text
(:func:`cosim.core.expr.to_text`, for messages). A spelling is a :meth:`str.format` template of
the operands' code, ``{0}``, ``{1}``, ...; None marks a structural operation the dialect writes as
statements (``where`` becomes ``if``/``else`` in C and Python so that only the taken branch runs).

Two rules hold for every dialect that spells ``pow``: a constant exponent of 2 or 3 is written
as products (:data:`PRODUCT_POWERS`), any other exponent through libm ``pow``; :func:`pow_number`
is that rule on floats. ``where``, ``and`` and ``or`` are evaluated lazily (the condition, then only
the operand that decides), so they have no value function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable


def pow_number(a: float, b: float) -> float:
    """Power with the same arithmetic as the generated code (x*x for b = 2, libm pow else)."""
    if b == 2.0:
        return a * a
    if b == 3.0:
        return a * a * a
    return math.pow(a, b)


#: spelling of ``x ** b`` for a constant exponent ``b`` in the C and Python dialects
PRODUCT_POWERS = {2.0: "({0} * {0})", 3.0: "(({0} * {0}) * {0})"}


@dataclass(frozen=True)
class Operation:
    """One operation of the expression graph.

    Attributes
    ----------
    name : str
        The node's ``op``.
    arity : int
        Number of operands.
    kind : str
        "unary" or "binary" (a number), "compare" or "logic" (a condition), "select" (``where``).
    value : callable or None
        Its value on floats; None for the lazily evaluated ``where``, ``and`` and ``or``.
    c, python, numpy, text : str or None
        Spelling templates in each dialect (None: written as statements by that dialect).
    """

    name: str
    arity: int
    kind: str
    value: Callable | None
    c: str | None
    python: str | None
    numpy: str
    text: str

    def spelling(self, dialect: str) -> str | None:
        """The template of ``dialect`` ("c", "python", "numpy" or "text")."""
        return getattr(self, dialect)


def _function(name: str, value, c: str, python: str, numpy: str) -> Operation:
    return Operation(name, 1, "unary", value, f"{c}({{0}})", f"{python}({{0}})", f"{numpy}({{0}})", f"{name}({{0}})")


def _infix(name: str, kind: str, value, symbol: str, c_symbol: str | None = None, py_symbol: str | None = None,
           text_symbol: str | None = None, numpy: str | None = None) -> Operation:
    def form(s):
        return f"({{0}} {s} {{1}})"
    return Operation(name, 2, kind, value, form(c_symbol or symbol), form(py_symbol or symbol),
                     numpy or form(symbol), form(text_symbol or symbol))


_TABLE = (
    Operation("neg", 1, "unary", lambda a: -a, "(-{0})", "(-{0})", "np.negative({0})", "neg({0})"),
    _function("tanh", math.tanh, "tanh", "_tanh", "np.tanh"),
    _function("sqrt", math.sqrt, "sqrt", "_sqrt", "np.sqrt"),
    _function("exp", math.exp, "exp", "_exp", "np.exp"),
    _function("log", math.log, "log", "_log", "np.log"),
    _function("sin", math.sin, "sin", "_sin", "np.sin"),
    _function("cos", math.cos, "cos", "_cos", "np.cos"),
    _function("atan", math.atan, "atan", "_atan", "np.arctan"),
    _function("abs", abs, "fabs", "abs", "np.abs"),
    _function("cosh", math.cosh, "cosh", "_cosh", "np.cosh"),
    _function("sinh", math.sinh, "sinh", "_sinh", "np.sinh"),
    _infix("add", "binary", lambda a, b: a + b, "+"),
    _infix("sub", "binary", lambda a, b: a - b, "-"),
    _infix("mul", "binary", lambda a, b: a * b, "*"),
    _infix("div", "binary", lambda a, b: a / b, "/"),
    Operation("pow", 2, "binary", pow_number, "pow({0}, {1})", "_pow({0}, {1})", "np.power({0}, {1})",
              "({0} ** {1})"),
    _infix("lt", "compare", lambda a, b: a < b, "<"),
    _infix("le", "compare", lambda a, b: a <= b, "<="),
    _infix("gt", "compare", lambda a, b: a > b, ">"),
    _infix("ge", "compare", lambda a, b: a >= b, ">="),
    _infix("eq", "compare", lambda a, b: a == b, "=="),
    _infix("ne", "compare", lambda a, b: a != b, "!="),
    _infix("and", "logic", None, "and", c_symbol="&&", numpy="np.logical_and({0}, {1})"),
    _infix("or", "logic", None, "or", c_symbol="||", numpy="np.logical_or({0}, {1})"),
    Operation("not", 1, "logic", lambda a: not a, "(!{0})", "(not {0})", "np.logical_not({0})", "not({0})"),
    Operation("where", 3, "select", None, None, None, "np.where({0}, {1}, {2})", "where({0}, {1}, {2})"),
)

#: every operation by name
OPERATIONS: dict[str, Operation] = {op.name: op for op in _TABLE}


def names_of_kind(kind: str) -> frozenset[str]:
    """The names of the operations of one kind ("unary", "binary", "compare", "logic", "select")."""
    return frozenset(op.name for op in _TABLE if op.kind == kind)


def ieee(fn, *args) -> float:
    """Evaluate like C does (libm, IEEE 754): a domain error, an overflow or a division by zero
    gives the C result (nan, +-inf), not an exception (the physics functions evaluate both
    sides of a ``where`` when given plain numbers, and constants fold the same way)."""
    try:
        return fn(*args)
    except ZeroDivisionError:          # a / +-0
        a, b = args
        if a == 0.0 or math.isnan(a):
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)
    except OverflowError:              # exp, cosh, sinh, pow beyond the largest double
        if fn is math.sinh:
            return math.copysign(math.inf, args[0])
        if fn is pow_number or fn is math.pow:
            a, b = args
            return -math.inf if a < 0.0 and _odd_integer(b) else math.inf
        return math.inf
    except ValueError:                 # outside the domain
        if fn is math.log and args[0] == 0.0:
            return -math.inf           # log(+-0) = -inf
        if (fn is pow_number or fn is math.pow) and args[0] == 0.0 and args[1] < 0.0:
            a, b = args                # pow(+-0, y < 0) = +-inf (odd integer y), +inf otherwise
            return math.copysign(math.inf, a) if _odd_integer(b) else math.inf
        return math.nan


def _odd_integer(b: float) -> bool:
    return math.isfinite(b) and b % 2.0 == 1.0

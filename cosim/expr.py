"""Scalar symbolic expressions: the one source of every equation in cosim.

Components write their residuals, events and outputs with these expressions (or with plain
floats: every function here also works on numbers, so the same physics function serves a
quick numerical check and the DAE). From one expression graph :mod:`cosim.codegen` emits
the compiled C model, the Python reference model and the analytic Jacobian, and later the
FMU sources, so no equation is written twice.

Nodes are immutable and interned (structurally equal nodes are the same object), which
makes common-subexpression elimination an identity lookup. Comparisons (``<``, ``<=``,
``>``, ``>=``) build condition nodes used only inside :func:`where`; ``==`` keeps its
Python meaning, use :func:`eq` for a symbolic equality test.
"""

from __future__ import annotations

import math
import weakref
from typing import Iterable, Union

Number = Union[int, float]

_UNARY = ("neg", "tanh", "sqrt", "exp", "log", "sin", "cos", "atan", "abs", "cosh", "sinh")
_BINARY = ("add", "sub", "mul", "div", "pow")
_COMPARE = ("lt", "le", "gt", "ge", "eq", "ne")
_LOGIC = ("and", "or", "not")

_NUMERIC = {
    "neg": lambda a: -a,
    "tanh": math.tanh,
    "sqrt": math.sqrt,
    "exp": math.exp,
    "log": math.log,
    "sin": math.sin,
    "cos": math.cos,
    "atan": math.atan,
    "abs": abs,
    "cosh": math.cosh,
    "sinh": math.sinh,
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b,
    "pow": lambda a, b: _pow_number(a, b),
    "lt": lambda a, b: a < b,
    "le": lambda a, b: a <= b,
    "gt": lambda a, b: a > b,
    "ge": lambda a, b: a >= b,
    "eq": lambda a, b: a == b,
    "ne": lambda a, b: a != b,
}


def _pow_number(a: float, b: float) -> float:
    """Power with the same arithmetic as the generated code (x*x for b = 2, libm pow else)."""
    if b == 2.0:
        return a * a
    if b == 3.0:
        return a * a * a
    return math.pow(a, b)


class Expr:
    """An immutable node of a scalar expression graph (use the module functions to build)."""

    __slots__ = ("op", "args", "payload", "__weakref__")
    _interned: "weakref.WeakValueDictionary[tuple, Expr]" = weakref.WeakValueDictionary()

    op: str
    args: tuple["Expr", ...]
    payload: object

    def __new__(cls, op: str, args: tuple["Expr", ...] = (), payload: object = None) -> "Expr":
        key = (op, payload, *map(id, args))
        node = cls._interned.get(key)
        if node is None:
            node = object.__new__(cls)
            object.__setattr__(node, "op", op)
            object.__setattr__(node, "args", args)
            object.__setattr__(node, "payload", payload)
            cls._interned[key] = node
        return node

    def __setattr__(self, name, value):  # pragma: no cover - immutability guard
        raise AttributeError("Expr nodes are immutable")

    __hash__ = object.__hash__

    # -- arithmetic -------------------------------------------------------------------
    def __add__(self, other): return add(self, other)
    def __radd__(self, other): return add(other, self)
    def __sub__(self, other): return sub(self, other)
    def __rsub__(self, other): return sub(other, self)
    def __mul__(self, other): return mul(self, other)
    def __rmul__(self, other): return mul(other, self)
    def __truediv__(self, other): return div(self, other)
    def __rtruediv__(self, other): return div(other, self)
    def __pow__(self, other): return power(self, other)
    def __rpow__(self, other): return power(other, self)
    def __neg__(self): return neg(self)
    def __pos__(self): return self
    def __lt__(self, other): return _compare("lt", self, other)
    def __le__(self, other): return _compare("le", self, other)
    def __gt__(self, other): return _compare("gt", self, other)
    def __ge__(self, other): return _compare("ge", self, other)

    def __bool__(self):
        raise TypeError("a symbolic expression has no truth value; use cosim.expr.where()")

    def __repr__(self) -> str:
        return to_text(self)

    @property
    def is_number(self) -> bool:
        return self.op == "num"

    @property
    def is_condition(self) -> bool:
        return self.op in _COMPARE or self.op in _LOGIC or self.op == "bool"


# -- constructors -----------------------------------------------------------------------

def number(value: Number) -> Expr:
    """A numeric constant node."""
    return Expr("num", (), float(value))


def symbol(kind: str, key: object) -> Expr:
    """A leaf: ``kind`` is e.g. 'y', 'yp', 'p', 'mode', 't', 'cj' or an assembly-private kind."""
    return Expr("sym", (), (kind, key))


def as_expr(value) -> Expr:
    if isinstance(value, Expr):
        return value
    if _is_plain_bool(value):
        return Expr("bool", (), bool(value))
    if isinstance(value, (int, float)):
        return number(value)
    raise TypeError(f"cannot use {value!r} ({type(value).__name__}) in an expression")


ZERO = number(0.0)
ONE = number(1.0)


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _ieee(fn, *args) -> float:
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
        if fn is _pow_number:
            a, b = args
            return -math.inf if a < 0.0 and _odd_integer(b) else math.inf
        return math.inf
    except ValueError:                 # outside the domain
        if fn is math.log and args[0] == 0.0:
            return -math.inf           # log(+-0) = -inf
        if fn is _pow_number and args[0] == 0.0 and args[1] < 0.0:
            a, b = args                # pow(+-0, y < 0) = +-inf (odd integer y), +inf otherwise
            return math.copysign(math.inf, a) if _odd_integer(b) else math.inf
        return math.nan


def _odd_integer(b: float) -> bool:
    return math.isfinite(b) and b % 2.0 == 1.0


def _unary(op: str, a):
    if not isinstance(a, Expr):
        if hasattr(a, "dtype") and getattr(a, "shape", ()) != ():
            raise TypeError("cosim.expr works on scalars; use numpy.vectorize for arrays")
        return _ieee(_NUMERIC[op], float(a))
    if a.op == "num":
        return number(_ieee(_NUMERIC[op], a.payload))
    if op == "neg" and a.op == "neg":
        return a.args[0]
    return Expr(op, (a,))


def add(a, b):
    if not isinstance(a, Expr) and not isinstance(b, Expr):
        return a + b
    a, b = as_expr(a), as_expr(b)
    if a.op == "num" and b.op == "num":
        return number(a.payload + b.payload)
    if a.op == "num" and a.payload == 0.0:
        return b
    if b.op == "num" and b.payload == 0.0:
        return a
    return Expr("add", (a, b))


def sub(a, b):
    if not isinstance(a, Expr) and not isinstance(b, Expr):
        return a - b
    a, b = as_expr(a), as_expr(b)
    if a.op == "num" and b.op == "num":
        return number(a.payload - b.payload)
    if b.op == "num" and b.payload == 0.0:
        return a
    if a.op == "num" and a.payload == 0.0:
        return neg(b)
    if a is b:
        return ZERO
    return Expr("sub", (a, b))


def mul(a, b):
    if not isinstance(a, Expr) and not isinstance(b, Expr):
        return a * b
    a, b = as_expr(a), as_expr(b)
    if a.op == "num" and b.op == "num":
        return number(a.payload * b.payload)
    for x, y in ((a, b), (b, a)):
        if x.op == "num":
            if x.payload == 0.0:
                return ZERO
            if x.payload == 1.0:
                return y
            if x.payload == -1.0:
                return neg(y)
    return Expr("mul", (a, b))


def div(a, b):
    if not isinstance(a, Expr) and not isinstance(b, Expr):
        return _ieee(_NUMERIC["div"], a, b)
    a, b = as_expr(a), as_expr(b)
    if a.op == "num" and b.op == "num":
        return number(_ieee(_NUMERIC["div"], a.payload, b.payload))
    if b.op == "num" and b.payload == 1.0:
        return a
    if a.op == "num" and a.payload == 0.0:
        return ZERO
    return Expr("div", (a, b))


def power(a, b):
    if not isinstance(a, Expr) and not isinstance(b, Expr):
        return _ieee(_pow_number, float(a), float(b))
    a, b = as_expr(a), as_expr(b)
    if a.op == "num" and b.op == "num":
        return number(_ieee(_pow_number, a.payload, b.payload))
    if b.op == "num":
        if b.payload == 0.0:
            return ONE
        if b.payload == 1.0:
            return a
    return Expr("pow", (a, b))


def neg(a): return _unary("neg", a)
def tanh(a): return _unary("tanh", a)
def sqrt(a): return _unary("sqrt", a)
def exp(a): return _unary("exp", a)
def log(a): return _unary("log", a)
def sin(a): return _unary("sin", a)
def cos(a): return _unary("cos", a)
def cosh(a): return _unary("cosh", a)
def sinh(a): return _unary("sinh", a)
def atan(a): return _unary("atan", a)
def fabs(a): return _unary("abs", a)


def _compare(op: str, a, b):
    if not isinstance(a, Expr) and not isinstance(b, Expr):
        return _NUMERIC[op](a, b)
    a, b = as_expr(a), as_expr(b)
    if a.op == "num" and b.op == "num":
        return Expr("bool", (), bool(_NUMERIC[op](a.payload, b.payload)))
    return Expr(op, (a, b))


def lt(a, b): return _compare("lt", a, b)
def le(a, b): return _compare("le", a, b)
def gt(a, b): return _compare("gt", a, b)
def ge(a, b): return _compare("ge", a, b)
def eq(a, b): return _compare("eq", a, b)
def ne(a, b): return _compare("ne", a, b)


def _is_plain_bool(x) -> bool:
    """A Python or NumPy boolean (the result of comparing numbers); not a number or an array."""
    if isinstance(x, bool):
        return True
    dtype = getattr(x, "dtype", None)
    return dtype is not None and dtype.kind == "b" and getattr(x, "shape", None) == ()


def logical_and(a, b):
    if _is_plain_bool(a) and _is_plain_bool(b):
        return bool(a) and bool(b)
    a, b = as_expr(a), as_expr(b)
    for x, y in ((a, b), (b, a)):
        if x.op == "bool":
            return y if x.payload else x
    return Expr("and", (a, b))


def logical_or(a, b):
    if _is_plain_bool(a) and _is_plain_bool(b):
        return bool(a) or bool(b)
    a, b = as_expr(a), as_expr(b)
    for x, y in ((a, b), (b, a)):
        if x.op == "bool":
            return x if x.payload else y
    return Expr("or", (a, b))


def where(condition, if_true, if_false):
    """``if_true`` where ``condition`` holds, else ``if_false``; only the taken branch is evaluated."""
    if _is_plain_bool(condition):
        return if_true if condition else if_false
    if not isinstance(condition, Expr):
        raise TypeError(f"where() needs a condition, got {condition!r}")
    if condition.op == "bool":
        return if_true if condition.payload else if_false
    if not condition.is_condition:
        raise TypeError(f"where() needs a comparison as condition, got {to_text(condition)}")
    a, b = as_expr(if_true), as_expr(if_false)
    if a is b:
        return a
    return Expr("where", (condition, a, b))


def maximum(a, b):
    """Larger of a and b (a where a >= b)."""
    return where(ge(a, b), a, b)


def minimum(a, b):
    """Smaller of a and b (a where a <= b)."""
    return where(le(a, b), a, b)


def sign_select(x, positive, negative):
    """``positive`` where x >= 0, else ``negative``."""
    return where(ge(x, 0.0), positive, negative)


# -- analysis ---------------------------------------------------------------------------

def walk(roots: Iterable[Expr]):
    """All distinct nodes reachable from ``roots``, children before parents."""
    seen: set[int] = set()
    order: list[Expr] = []
    stack = [(r, False) for r in roots if isinstance(r, Expr)]
    while stack:
        node, expanded = stack.pop()
        if expanded:
            order.append(node)
            continue
        if id(node) in seen:
            continue
        seen.add(id(node))
        stack.append((node, True))
        for child in node.args:
            if id(child) not in seen:
                stack.append((child, False))
    return order


def symbols_of(roots: Iterable[Expr], kinds: tuple[str, ...] | None = None) -> list[Expr]:
    """The symbol leaves of ``roots`` (optionally only of the given kinds), in first-seen order."""
    out = []
    for node in walk(roots):
        if node.op == "sym" and (kinds is None or node.payload[0] in kinds):
            out.append(node)
    return out


def substitute(roots: list[Expr], mapping: dict[Expr, Expr]) -> list[Expr]:
    """Replace leaves by expressions (keys are symbol nodes), rebuilding with simplification."""
    memo: dict[int, Expr] = {}
    for node in walk(roots):
        if node.op == "sym":
            memo[id(node)] = as_expr(mapping.get(node, node))
        elif not node.args:
            memo[id(node)] = node
        else:
            memo[id(node)] = _rebuild(node, [memo[id(a)] for a in node.args])
    return [memo[id(r)] if isinstance(r, Expr) else as_expr(r) for r in roots]


def _rebuild(node: Expr, args: list[Expr]) -> Expr:
    op = node.op
    if all(a is b for a, b in zip(args, node.args)):
        return node
    if op in _UNARY:
        return as_expr(_unary(op, args[0]))
    if op in _BINARY:
        return as_expr({"add": add, "sub": sub, "mul": mul, "div": div, "pow": power}[op](*args))
    if op in _COMPARE:
        return _compare(op, *args)
    if op == "and":
        return logical_and(*args)
    if op == "or":
        return logical_or(*args)
    if op == "not":
        return Expr("not", (args[0],))
    if op == "where":
        return as_expr(where(*args))
    raise ValueError(f"cannot rebuild node {op}")


def derivative(root: Expr, var: Expr, memo: dict | None = None) -> Expr:
    """d(root)/d(var) for a symbol ``var``; piecewise nodes differentiate branch-wise."""
    memo = {} if memo is None else memo
    for node in walk([root]):
        memo[id(node)] = _derive(node, var, memo)
    return memo[id(root)]


def _derive(node: Expr, var: Expr, memo: dict) -> Expr:
    op, args = node.op, node.args
    if op == "sym":
        return ONE if node is var else ZERO
    if op in ("num", "bool") or node.is_condition:
        return ZERO
    d = [memo[id(a)] for a in args]
    if op == "where":
        return as_expr(where(args[0], d[1], d[2]))
    a = args[0]
    da = d[0]
    if op == "neg":
        return as_expr(neg(da))
    if op == "add":
        return as_expr(add(da, d[1]))
    if op == "sub":
        return as_expr(sub(da, d[1]))
    if op == "mul":
        return as_expr(add(mul(da, args[1]), mul(a, d[1])))
    if op == "div":
        b, db = args[1], d[1]
        return as_expr(sub(div(da, b), div(mul(a, db), mul(b, b))))
    if op == "pow":
        b, db = args[1], d[1]
        if b.op == "num":
            return as_expr(mul(mul(b.payload, power(a, b.payload - 1.0)), da))
        return as_expr(mul(node, add(mul(db, log(a)), div(mul(b, da), a))))
    if da is ZERO:
        return ZERO
    if op == "tanh":
        return as_expr(mul(sub(1.0, mul(node, node)), da))
    if op == "sqrt":
        return as_expr(div(da, mul(2.0, node)))
    if op == "exp":
        return as_expr(mul(node, da))
    if op == "log":
        return as_expr(div(da, a))
    if op == "sin":
        return as_expr(mul(cos(a), da))
    if op == "cos":
        return as_expr(neg(mul(sin(a), da)))
    if op == "cosh":
        return as_expr(mul(sinh(a), da))
    if op == "sinh":
        return as_expr(mul(cosh(a), da))
    if op == "atan":
        return as_expr(div(da, add(1.0, mul(a, a))))
    if op == "abs":
        return as_expr(where(ge(a, 0.0), da, neg(da)))
    raise ValueError(f"no derivative rule for {op}")


def evaluate(root, leaves: dict) -> float:
    """Numerically evaluate ``root``; ``leaves`` maps symbol payloads ``(kind, key)`` to values.

    The arithmetic is that of the generated code (:mod:`cosim.codegen`): the same operations
    in the same order, ``x**2``/``x**3`` with a constant exponent as products and libm ``pow``
    otherwise; a :func:`where` evaluates its condition and then only the taken branch (and
    ``and``/``or`` short-circuit), so a guarded ``sqrt`` of a negative number never runs. The
    walk uses an explicit stack: deep graphs (long piecewise tables) need no recursion.
    """
    if not isinstance(root, Expr):
        return root
    values: dict[int, object] = {}
    stack = [root]
    while stack:
        node = stack[-1]
        key = id(node)
        if key in values:
            stack.pop()
            continue
        op, args = node.op, node.args
        if op in ("num", "bool"):
            out = node.payload
        elif op == "sym":
            out = leaves[node.payload]
        elif op == "where":
            cond = args[0]
            if id(cond) not in values:
                stack.append(cond)
                continue
            taken = args[1] if values[id(cond)] else args[2]
            if id(taken) not in values:
                stack.append(taken)
                continue
            out = values[id(taken)]
        elif op in ("and", "or"):
            first = args[0]
            if id(first) not in values:
                stack.append(first)
                continue
            head = bool(values[id(first)])
            if head is (op == "or"):        # short circuit: False and ..., True or ...
                out = head
            else:
                second = args[1]
                if id(second) not in values:
                    stack.append(second)
                    continue
                out = bool(values[id(second)])
        else:
            missing = [a for a in args if id(a) not in values]
            if missing:
                stack.extend(reversed(missing))
                continue
            operands = [values[id(a)] for a in args]
            if op == "not":
                out = not operands[0]
            elif op == "pow" and args[1].op != "num":
                out = math.pow(*operands)    # a runtime exponent: libm pow, as the generated code
            else:
                out = _NUMERIC[op](*operands)
        values[key] = out
        stack.pop()
    return values[id(root)]


def to_text(root: Expr) -> str:
    """A readable, fully parenthesised form (for messages and debugging)."""
    sym = {"add": "+", "sub": "-", "mul": "*", "div": "/", "pow": "**", "lt": "<", "le": "<=",
           "gt": ">", "ge": ">=", "eq": "==", "ne": "!=", "and": "and", "or": "or"}
    text: dict[int, str] = {}
    for node in walk([root]):   # children first, no recursion
        op = node.op
        if op == "num":
            out = repr(node.payload)
        elif op == "bool":
            out = str(node.payload)
        elif op == "sym":
            kind, key = node.payload
            out = kind if key is None else (key if isinstance(key, str) else f"{kind}[{key}]")
        elif op in sym:
            out = f"({text[id(node.args[0])]} {sym[op]} {text[id(node.args[1])]})"
        else:
            out = f"{op}({', '.join(text[id(a)] for a in node.args)})"
        text[id(node)] = out
    return text[id(root)]

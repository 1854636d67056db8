"""Scalar symbolic expressions: the one source of every equation in cosim.

Components write their residuals, events and outputs with these expressions (or with plain
floats: every function here also works on numbers, so the same physics function serves a
quick numerical check and the DAE). From one expression graph :mod:`cosim.compiler.codegen` emits
the compiled C model, the Python reference model and the analytic Jacobian, and later the
FMU sources, so no equation is written twice.

Nodes are immutable and interned (structurally equal nodes are the same object), which
makes common-subexpression elimination an identity lookup. Comparisons (``<``, ``<=``,
``>``, ``>=``) build condition nodes used only inside :func:`where`; ``==`` keeps its
Python meaning, use :func:`eq` for a symbolic equality test.

Interning is thread-safe: graphs may be built, differentiated and assembled from several
threads at once and structurally equal nodes are still one object (see :meth:`Expr.__new__`).
Nodes pickle (and ``copy``) into the interned node of the receiving process, for graphs of any
depth. The module keeps no other state: every function here works on its arguments only.
"""

from __future__ import annotations

import math
import threading
import weakref
from typing import Iterable, Union

try:
    from _weakref import _remove_dead_weakref   # CPython and PyPy: what WeakValueDictionary uses
except ImportError:  # pragma: no cover - other implementations
    _remove_dead_weakref = None

from cosim.core.operations import OPERATIONS, ieee as _ieee, names_of_kind, pow_number as _pow_number

Number = Union[int, float]

_UNARY = names_of_kind("unary")
_BINARY = names_of_kind("binary")
_COMPARE = names_of_kind("compare")
_CONDITIONS = _COMPARE | names_of_kind("logic") | {"bool"}
_REPR_LIMIT = 2000   # characters of each node's text in repr() and messages (see to_text)
_VALUE = {name: op.value for name, op in OPERATIONS.items() if op.value is not None}
_TEXT = {name: op.text for name, op in OPERATIONS.items()}


# The intern table: structural key -> weak reference to the one live node with that structure.
# A key is (op, payload, id(arg0), id(arg1), ...). Ids are unique only among live objects, but a
# live node holds its args, so the ids in the key of a live entry still name exactly those args.
# An entry whose node has died is removed by the reference's callback (:func:`_forget`); until
# then it is found dead (the reference returns None) and treated as absent, so a new node whose
# args reuse the ids of dead ones can never be given the dead node's entry. A found node is
# also compared with the requested structure (op, payload, args by identity) before it is used.
#
# Threads: a lookup takes no lock (one dict lookup is atomic). A miss makes the new node first
# (allocating may run the garbage collector and so arbitrary finalizers), then, under the lock
# and without allocating, inserts it unless a live node of that structure got there first
# (another thread, or a reentrant call from this one: hence an RLock), replacing a dead entry.
# So two threads can never both install a node for one key.
_INTERNED: "dict[tuple, weakref.KeyedRef]" = {}
_INTERN_LOCK = threading.RLock()


def _forget(ref: "weakref.KeyedRef", _table=_INTERNED, _remove=_remove_dead_weakref) -> None:
    """Weak-reference callback: drop the entry of a node that died, unless it was replaced since.

    Runs in whichever thread released the node, possibly while that thread holds the intern lock
    or inside a garbage collection, so it takes no lock: the removal is one atomic 'delete the key
    if its value is a dead reference' (a newer live node under the same key is kept)."""
    if _remove is not None:
        _remove(_table, ref.key)
    else:  # pragma: no cover - without the atomic helper (not CPython or PyPy)
        current = _table.get(ref.key)
        if current is not None and current() is None:
            _table.pop(ref.key, None)


class Expr:
    """An immutable node of a scalar expression graph (use the module functions to build)."""

    __slots__ = ("op", "args", "payload", "__weakref__")

    op: str
    args: tuple["Expr", ...]
    payload: object

    def __new__(cls, op: str, args: tuple["Expr", ...] = (), payload: object = None) -> "Expr":
        # Interned (see _INTERNED). ``node.args == args`` compares the args by identity (Expr has
        # no __eq__), so a node is returned only for exactly these operands.
        if type(args) is not tuple:
            args = tuple(args)
        key = (op, payload, *map(id, args))
        ref = _INTERNED.get(key)
        if ref is not None:
            node = ref()
            if (node is not None and node.args == args and node.op == op
                    and (node.payload is payload or node.payload == payload)):
                return node
        node = object.__new__(cls)
        _set_op(node, op)
        _set_args(node, args)
        _set_payload(node, payload)
        mine = weakref.KeyedRef(node, _forget, key)
        with _INTERN_LOCK:
            ref = _INTERNED.setdefault(key, mine)
            if ref is not mine:
                found = ref()
                if (found is not None and found.args == args and found.op == op
                        and (found.payload is payload or found.payload == payload)):
                    return found             # made meanwhile by another thread: ours is dropped
                _INTERNED[key] = mine        # a dead entry whose callback has not run yet
        return node

    def __reduce__(self):
        # A flat post-order table, not nested (op, args) tuples: pickle recurses once per level of
        # nesting, which a deep graph (a long chain of sums, a large piecewise table) would exceed.
        nodes = walk([self])
        index = {node: k for k, node in enumerate(nodes)}
        return _unpickle, (tuple((n.op, n.payload, tuple([index[a] for a in n.args])) for n in nodes),)

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self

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
        raise TypeError("a symbolic expression has no truth value; use cosim.core.expr.where()")

    def __repr__(self) -> str:
        return to_text(self, limit=_REPR_LIMIT)   # bounded: a shared DAG's full text can be huge

    @property
    def is_number(self) -> bool:
        return self.op == "num"

    @property
    def is_condition(self) -> bool:
        return self.op in _CONDITIONS


_set_op = Expr.op.__set__            # the slots' own setters: Expr.__setattr__ refuses every write
_set_args = Expr.args.__set__
_set_payload = Expr.payload.__set__


def _unpickle(table: tuple) -> Expr:
    """Rebuild a node from :meth:`Expr.__reduce__`'s table (children first, the node last) through
    the interning constructor: the result is the receiving process's node of that structure."""
    built: list[Expr] = []
    for op, payload, args in table:
        built.append(Expr(op, tuple([built[k] for k in args]), payload))
    return built[-1]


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


def _unary(op: str, a):
    if not isinstance(a, Expr):
        if hasattr(a, "dtype") and getattr(a, "shape", ()) != ():
            raise TypeError("cosim.core.expr works on scalars; use numpy.vectorize for arrays")
        return _ieee(_VALUE[op], float(a))
    if a.op == "num":
        return number(_ieee(_VALUE[op], a.payload))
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
        return _ieee(_VALUE["div"], a, b)
    a, b = as_expr(a), as_expr(b)
    if a.op == "num" and b.op == "num":
        return number(_ieee(_VALUE["div"], a.payload, b.payload))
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
        return _VALUE[op](a, b)
    a, b = as_expr(a), as_expr(b)
    if a.op == "num" and b.op == "num":
        return Expr("bool", (), bool(_VALUE[op](a.payload, b.payload)))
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
        raise TypeError(f"where() needs a comparison as condition, got {condition!r}")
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


# -- analysis ---------------------------------------------------------------------------

def walk(roots: Iterable[Expr], known=None):
    """All distinct nodes reachable from ``roots``, children before parents; nodes in ``known`` (a set
    or dict of nodes, optional) are neither listed nor entered."""
    seen: set[Expr] = set(known) if known else set()   # nodes, not ids: Expr hashes and compares by identity
    order: list[Expr] = []
    stack = [(r, False) for r in roots if isinstance(r, Expr)]
    while stack:
        node, expanded = stack.pop()
        if expanded:
            order.append(node)
            continue
        if node in seen:
            continue
        seen.add(node)
        stack.append((node, True))
        for child in node.args:
            if child not in seen:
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
    memo: dict[Expr, Expr] = {}
    for node in walk(roots):
        if node.op == "sym":
            memo[node] = as_expr(mapping.get(node, node))
        elif not node.args:
            memo[node] = node
        else:
            memo[node] = _rebuild(node, [memo[a] for a in node.args])
    return [memo[r] if isinstance(r, Expr) else as_expr(r) for r in roots]


def replace(roots: list, mapping: dict[Expr, Expr]) -> list:
    """Replace whole subexpressions (keys: any nodes) by others, rebuilding the nodes above them;
    roots that are not expressions (numbers, None) pass through."""
    memo: dict[Expr, Expr] = {}
    for node in walk([r for r in roots if isinstance(r, Expr)]):
        got = mapping.get(node)
        if got is not None:
            memo[node] = got
        elif not node.args:
            memo[node] = node
        else:
            args = [memo[a] for a in node.args]
            memo[node] = node if all(a is b for a, b in zip(args, node.args)) else _rebuild(node, args)
    return [memo[r] if isinstance(r, Expr) else r for r in roots]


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
    """d(root)/d(var) for a symbol ``var``; piecewise nodes differentiate branch-wise.

    ``memo`` (optional) maps nodes to their derivatives by ``var`` and is filled in; pass the same
    dict to differentiate several roots by the same ``var`` without repeating shared work (never
    one dict for different variables). It is keyed by the nodes themselves, which it keeps alive.
    """
    memo = {} if memo is None else memo
    if root in memo:
        return memo[root]
    for node in walk([root], memo):      # what the memo holds is not entered again
        memo[node] = _derive(node, var, memo)
    return memo[root]


def _derive(node: Expr, var: Expr, memo: dict) -> Expr:
    op, args = node.op, node.args
    if op == "sym":
        return ONE if node is var else ZERO
    if op in ("num", "bool") or node.is_condition:
        return ZERO
    d = [memo[a] for a in args]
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


def evaluate(root, leaves: dict, ieee: bool = False) -> float:
    """Numerically evaluate ``root``; ``leaves`` maps symbol payloads ``(kind, key)`` to values.
    A domain error, an overflow or a division by zero raises, or with ``ieee`` gives C's result
    (nan, +-inf) as the generated code would.

    The arithmetic is that of the generated code (:mod:`cosim.compiler.codegen`): the same operations
    in the same order, ``x**2``/``x**3`` with a constant exponent as products and libm ``pow``
    otherwise; a :func:`where` evaluates its condition and then only the taken branch (and
    ``and``/``or`` short-circuit), so a guarded ``sqrt`` of a negative number never runs. The
    walk uses an explicit stack: deep graphs (long piecewise tables) need no recursion.
    """
    if not isinstance(root, Expr):
        return root
    values: dict[Expr, object] = {}
    stack = [root]
    while stack:
        node = stack[-1]
        if node in values:
            stack.pop()
            continue
        op, args = node.op, node.args
        if op in ("num", "bool"):
            out = node.payload
        elif op == "sym":
            out = leaves[node.payload]
        elif op == "where":
            cond = args[0]
            if cond not in values:
                stack.append(cond)
                continue
            taken = args[1] if values[cond] else args[2]
            if taken not in values:
                stack.append(taken)
                continue
            out = values[taken]
        elif op in ("and", "or"):
            first = args[0]
            if first not in values:
                stack.append(first)
                continue
            head = bool(values[first])
            if head is (op == "or"):        # short circuit: False and ..., True or ...
                out = head
            else:
                second = args[1]
                if second not in values:
                    stack.append(second)
                    continue
                out = bool(values[second])
        else:
            missing = [a for a in args if a not in values]
            if missing:
                stack.extend(reversed(missing))
                continue
            operands = [values[a] for a in args]
            if op == "pow" and args[1].op != "num":
                # a runtime exponent: libm pow, as the generated code
                out = _ieee(math.pow, *operands) if ieee else math.pow(*operands)
            else:
                out = _ieee(_VALUE[op], *operands) if ieee else _VALUE[op](*operands)
        values[node] = out
        stack.pop()
    return values[root]


def to_text(root: Expr, limit: int | None = None) -> str:
    """A readable, fully parenthesised form (for messages and debugging).

    A shared subexpression is written out at every use, so the text of a graph with much sharing
    can grow exponentially with its size; with ``limit`` each node's text is cut to that many
    characters (marked by '...'), which keeps the text linear in the number of nodes."""
    text: dict[Expr, str] = {}
    for node in walk([root]):   # children first, no recursion
        op = node.op
        if op == "num":
            out = repr(node.payload)
        elif op == "bool":
            out = str(node.payload)
        elif op == "sym":
            kind, key = node.payload
            out = kind if key is None else (key if isinstance(key, str) else f"{kind}[{key}]")
        else:
            out = _TEXT[op].format(*[text[a] for a in node.args])
        if limit is not None and len(out) > limit:
            out = out[:limit] + "..."
        text[node] = out
    return text[root]

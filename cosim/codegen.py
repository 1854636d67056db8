"""Code generation: one expression graph, two dialects (C for the fast path and FMUs, Python
for the reference backend).

Both dialects emit the same operations in the same order with explicit parentheses, and the
C code is compiled without floating-point contraction, so the two models compute
bitwise-identical residuals (the backends then take identical steps). Piecewise nodes
become ``if``/``else`` blocks, so only the taken branch is evaluated (no ``sqrt`` of a
negative number in a branch that is not used), and ``and``/``or`` short-circuit. Common
subexpressions are shared through the interning of :mod:`cosim.expr`; a temporary computed
inside a branch stays local to it.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

from cosim.expr import Expr

_C_FUNCS = {"tanh": "tanh", "sqrt": "sqrt", "exp": "exp", "log": "log", "sin": "sin",
            "cos": "cos", "atan": "atan", "abs": "fabs", "cosh": "cosh", "sinh": "sinh"}
_PY_FUNCS = {"tanh": "_tanh", "sqrt": "_sqrt", "exp": "_exp", "log": "_log", "sin": "_sin",
             "cos": "_cos", "atan": "_atan", "abs": "abs", "cosh": "_cosh", "sinh": "_sinh"}
_BIN = {"add": "+", "sub": "-", "mul": "*", "div": "/"}
_CMP = {"lt": "<", "le": "<=", "gt": ">", "ge": ">=", "eq": "==", "ne": "!="}


@dataclass(frozen=True)
class ModelFunctions:
    """The expressions of one assembled scene, in solver (scaled) variables.

    Leaves: ('y', i), ('yp', i), ('p', k), ('mode', k), ('t', None), ('cj', None).
    """

    n: int
    n_params: int
    n_modes: int
    residuals: tuple[Expr, ...]
    jacobian: tuple[tuple[int, int, Expr], ...]   # (row, column, dF/dy + cj dF/dyp)
    events: tuple[Expr, ...]
    outputs: tuple[Expr, ...]


class _Dialect:
    name = ""

    def num(self, v: float) -> str:
        raise NotImplementedError


class _C(_Dialect):
    name = "c"

    def num(self, v: float) -> str:
        if math.isnan(v):
            return "NAN"
        if math.isinf(v):
            return "INFINITY" if v > 0 else "(-INFINITY)"
        text = repr(float(v))
        return f"({text})" if v < 0 else text

    def leaf(self, payload) -> str:
        kind, key = payload
        if kind in ("y", "yp", "p", "mode"):
            return f"{kind}[{key}]"
        if kind in ("t", "cj"):
            return kind
        raise ValueError(f"unresolved symbol {payload!r} reached code generation")

    def boolean(self, v: bool) -> str:
        return "1" if v else "0"

    def logic(self, op: str) -> str:
        return {"and": "&&", "or": "||", "not": "!"}[op]

    def func(self, op: str) -> str:
        return _C_FUNCS[op]

    def pow(self, a: str, b: str) -> str:
        return f"pow({a}, {b})"

    def define(self, name: str, code: str) -> str:
        return f"const double {name} = {code};"

    def declare(self, name: str) -> str | None:
        return f"double {name};"

    def flag(self, name: str, cond: str) -> str:
        return f"int {name} = {cond};"

    def assign(self, name: str, code: str) -> str:
        return f"{name} = {code};"

    def if_(self, cond: str) -> str:
        return f"if ({cond}) {{"

    def else_(self) -> str:
        return "} else {"

    def elif_(self, cond: str) -> str:
        return f"}} else if ({cond}) {{"

    def end(self) -> str | None:
        return "}"


class _Py(_Dialect):
    name = "python"

    def num(self, v: float) -> str:
        if math.isnan(v):
            return "_nan"
        if math.isinf(v):
            return "_inf" if v > 0 else "(-_inf)"
        text = repr(float(v))
        return f"({text})" if v < 0 else text

    def __init__(self, params):
        self.params = params

    def leaf(self, payload) -> str:
        kind, key = payload
        if kind == "p":
            return self.num(self.params[key])
        if kind in ("y", "yp", "mode"):
            return f"{kind}_{key}"
        if kind in ("t", "cj"):
            return kind
        raise ValueError(f"unresolved symbol {payload!r} reached code generation")

    def boolean(self, v: bool) -> str:
        return "True" if v else "False"

    def logic(self, op: str) -> str:
        return {"and": "and", "or": "or", "not": "not "}[op]

    def func(self, op: str) -> str:
        return _PY_FUNCS[op]

    def pow(self, a: str, b: str) -> str:
        return f"_pow({a}, {b})"

    def define(self, name: str, code: str) -> str:
        return f"{name} = {code}"

    def declare(self, name: str) -> str | None:
        return None

    def flag(self, name: str, cond: str) -> str:
        return f"{name} = {cond}"

    def assign(self, name: str, code: str) -> str:
        return f"{name} = {code}"

    def if_(self, cond: str) -> str:
        return f"if {cond}:"

    def else_(self) -> str:
        return "else:"

    def elif_(self, cond: str) -> str:
        return f"elif {cond}:"

    def end(self) -> str | None:
        return None


class _Emitter:
    """Emits statements computing expression values with scoped common subexpressions."""

    def __init__(self, dialect: _Dialect, indent: int):
        self.d = dialect
        self.lines: list[str] = []
        self.count = 0
        self.base = indent
        self.used: set = set()

    def _line(self, depth: int, text: str | None) -> None:
        if text is not None:
            self.lines.append("    " * (self.base + depth) + text)

    def _new(self) -> str:
        self.count += 1
        return f"t{self.count}"

    def value(self, node: Expr, scopes: list[dict], depth: int) -> str:
        op = node.op
        if op == "num":
            return self.d.num(node.payload)
        if op == "sym":
            self.used.add(node.payload)
            return self.d.leaf(node.payload)
        got = self._lookup(node, scopes)
        if got is not None:
            return got
        if node.is_condition:
            raise TypeError("a condition was used as a value; wrap it in where()")
        if op == "where":
            name = self._where(node, scopes, depth)
        else:
            args = [self.value(a, scopes, depth) for a in node.args]
            if op in _BIN:
                code = f"({args[0]} {_BIN[op]} {args[1]})"
            elif op == "neg":
                code = f"(-{args[0]})"
            elif op == "pow":
                exponent = node.args[1]
                if exponent.op == "num" and exponent.payload == 2.0:
                    code = f"({args[0]} * {args[0]})"
                elif exponent.op == "num" and exponent.payload == 3.0:
                    code = f"(({args[0]} * {args[0]}) * {args[0]})"
                else:
                    code = self.d.pow(args[0], args[1])
            else:
                code = f"{self.d.func(op)}({args[0]})"
            name = self._new()
            self._line(depth, self.d.define(name, code))
        scopes[-1][id(node)] = name
        return name

    @staticmethod
    def _lookup(node: Expr, scopes: list[dict]) -> str | None:
        for scope in reversed(scopes):
            got = scope.get(id(node))
            if got is not None:
                return got
        return None

    def _where(self, node: Expr, scopes: list[dict], depth: int) -> str:
        """Emit ``node`` (a where) as an if/else chain; return the name holding its value.

        A where in the else branch whose condition needs no statements of its own (the usual
        piecewise table: ``where(x < x1, f1, where(x < x2, f2, ...))``) continues the chain as
        ``elif``/``else if`` instead of nesting one block deeper, so long tables neither hit
        Python's indentation limit (100 levels) nor recurse once per knot. The statements and
        their order are exactly those of the nested form; only the blocks are flattened.
        """
        cond = self.condition(node.args[0], scopes, depth)
        name = self._new()
        self._line(depth, self.d.declare(name))
        self._line(depth, self.d.if_(cond))
        self._line(depth + 1, self.d.assign(name, self.value(node.args[1], scopes + [{}], depth + 1)))
        opened = [depth]          # depth of every if-chain still open (C closes each with '}')
        rest = node.args[2]
        while True:
            inner = scopes + [{}]  # the else branch's scope
            if rest.op != "where" or self._lookup(rest, inner) is not None:
                self._line(depth, self.d.else_())
                self._line(depth + 1, self.d.assign(name, self.value(rest, inner, depth + 1)))
                break
            mark = len(self.lines)
            cond = self.condition(rest.args[0], inner, depth + 1)
            pre = self.lines[mark:]
            if not pre:           # nothing computed for the condition: one more elif
                self._line(depth, self.d.elif_(cond))
            else:                 # else: <statements of the condition> if ...: one level deeper
                del self.lines[mark:]
                self._line(depth, self.d.else_())
                self.lines += pre
                depth += 1
                scopes = inner
                self._line(depth, self.d.if_(cond))
                opened.append(depth)
            self._line(depth + 1, self.d.assign(name, self.value(rest.args[1], scopes + [{}], depth + 1)))
            rest = rest.args[2]
        for level in reversed(opened):
            self._line(level, self.d.end())
        return name

    def condition(self, node: Expr, scopes: list[dict], depth: int) -> str:
        op = node.op
        if op == "bool":
            return self.d.boolean(node.payload)
        if op in _CMP:
            a = self.value(node.args[0], scopes, depth)
            b = self.value(node.args[1], scopes, depth)
            return f"({a} {_CMP[op]} {b})"
        if op in ("and", "or"):
            a = self.condition(node.args[0], scopes, depth)
            mark = len(self.lines)
            b = self.condition(node.args[1], scopes + [{}], depth + 1)
            pre = self.lines[mark:]
            if not pre:   # both operands are ready: one expression
                return f"({a} {self.d.logic(op)} {b})"
            # the second operand needs statements: compute them only when they decide the
            # result (short circuit, as evaluate(); no log(x) of x <= 0 behind an x > 0 guard)
            del self.lines[mark:]
            flag = self._new()
            self._line(depth, self.d.flag(flag, a))
            self._line(depth, self.d.if_(flag if op == "and" else f"({self.d.logic('not')}{flag})"))
            self.lines += pre
            self._line(depth + 1, self.d.assign(flag, b))
            self._line(depth, self.d.end())
            return flag
        if op == "not":
            return f"({self.d.logic(op)}{self.condition(node.args[0], scopes, depth)})"
        raise TypeError(f"not a condition: {op}")

    def values(self, exprs) -> list[str]:
        scopes: list[dict] = [{}]
        return [self.value(e, scopes, 0) for e in exprs]


def _c_function(name: str, signature: str, targets: list[str], exprs) -> str:
    em = _Emitter(_C(), 1)
    vals = em.values(exprs)
    body = em.lines + [f"    {t} = {v};" for t, v in zip(targets, vals)]
    unused = "    (void)t; (void)y; (void)yp; (void)p; (void)mode;"
    return f"void {name}({signature})\n{{\n{unused}\n" + "\n".join(body) + "\n}\n"


def c_source(fns: ModelFunctions) -> str:
    """The model's C translation unit implementing the native ABI (see cosim/native)."""
    head = (
        "/* Generated by cosim.codegen from the scene's equations. Do not edit. */\n"
        "#include <math.h>\n\n"
    )
    sig = "double t, const double *y, const double *yp, const double *p, const int *mode"
    parts = [
        _c_function("cosim_residual", sig + ", double *res",
                    [f"res[{i}]" for i in range(fns.n)], fns.residuals),
        _c_function("cosim_jacobian", sig + ", double cj, double *J",
                    [f"J[{j * fns.n + i}]" for i, j, _ in fns.jacobian], [e for _, _, e in fns.jacobian]),
        _c_function("cosim_events", sig + ", double *g",
                    [f"g[{k}]" for k in range(len(fns.events))], fns.events),
        _c_function("cosim_outputs", sig + ", double *out",
                    [f"out[{k}]" for k in range(len(fns.outputs))], fns.outputs),
    ]
    return head + "\n".join(parts)


_PY_PRELUDE = """\
# Generated by cosim.codegen from the scene's equations. Do not edit.
from math import tanh as _tanh, sqrt as _sqrt, exp as _exp, log as _log, sin as _sin
from math import cos as _cos, atan as _atan, cosh as _cosh, sinh as _sinh, pow as _pow
_nan = float("nan")
_inf = float("inf")
"""


def _py_unpack(em: _Emitter, n: int, n_modes: int) -> list[str]:
    lines = []
    used = em.used
    if any(k == "y" for k, _ in used):
        lines.append("    " + ", ".join(f"y_{i}" for i in range(n)) + ", = y.tolist()")
    if any(k == "yp" for k, _ in used):
        lines.append("    " + ", ".join(f"yp_{i}" for i in range(n)) + ", = yp.tolist()")
    if n_modes and any(k == "mode" for k, _ in used):
        lines.append("    " + ", ".join(f"mode_{i}" for i in range(n_modes)) + ", = ud")
    return lines


def _py_function(header: str, fns: ModelFunctions, params, exprs, store, fill_nan: str) -> str:
    em = _Emitter(_Py(params), 2)
    vals = em.values(exprs)
    body = em.lines + ["        " + s for s in store(vals)]
    unpack = _py_unpack(em, fns.n, fns.n_modes)
    return (f"{header}\n" + "\n".join(unpack) + "\n    try:\n" + "\n".join(body)
            + f"\n    except (ZeroDivisionError, ValueError, OverflowError):\n        {fill_nan}\n")


def python_source(fns: ModelFunctions, params) -> str:
    """Python functions in sksundae's signatures; parameters are inlined as exact literals."""
    n, ne, no = fns.n, len(fns.events), len(fns.outputs)

    def vec(target, count):
        def store(vals):
            if not vals:
                return ["pass"]
            return [f"{target}[:] = ({', '.join(vals)},)"]
        return store

    jac_entries = list(fns.jacobian)

    def jac_store(vals):
        out = [f"JJ[{i}, {j}] = {v}" for (i, j, _), v in zip(jac_entries, vals)]
        return out or ["pass"]

    def out_store(vals):
        return [f"return ({', '.join(vals)}{',' if vals else ''})"]

    parts = [
        _PY_PRELUDE,
        _py_function("def residual(t, y, yp, res, ud):", fns, params, fns.residuals,
                     vec("res", n), "res[:] = _nan"),
        _py_function("def jacobian(t, y, yp, res, cj, JJ, ud):", fns, params,
                     [e for _, _, e in jac_entries], jac_store, "JJ[:, :] = _nan"),
        _py_function("def events(t, y, yp, g, ud):", fns, params, fns.events,
                     vec("g", ne), "g[:] = _nan"),
        _py_function("def outputs(t, y, yp, ud):", fns, params, fns.outputs,
                     out_store, f"return ({', '.join(['_nan'] * no)}{',' if no else ''})"),
    ]
    return "\n\n".join(parts)


def load_python(source: str) -> dict:
    """Compile generated Python source into a namespace of functions."""
    tag = hashlib.sha256(source.encode()).hexdigest()[:12]
    namespace: dict = {}
    exec(compile(source, f"<cosim-model-{tag}>", "exec"), namespace)
    return namespace

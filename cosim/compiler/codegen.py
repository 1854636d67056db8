"""Code generation: one expression graph, two dialects (C for the fast path and FMUs, Python
for the reference backend).

Both dialects emit the same operations in the same order with explicit parentheses, and the
C code is compiled without floating-point contraction, so the two models compute
bitwise-identical residuals (the backends then take identical steps). Piecewise nodes
become ``if``/``else`` blocks, so only the taken branch is evaluated (no ``sqrt`` of a
negative number in a branch that is not used), and ``and``/``or`` short-circuit. Common
subexpressions are shared through the interning of :mod:`cosim.core.expr`; a temporary computed
inside a branch stays local to it. Every operation is spelled as :mod:`cosim.core.operations`
says (the one table of the expression operations); what differs between the dialects here is
the leaves, the numbers and the statements.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from cosim.core import deadline
from cosim.core.expr import Expr
from cosim.core.operations import OPERATIONS, PRODUCT_POWERS, names_of_kind

_COMPARE = names_of_kind("compare")


@dataclass(frozen=True)
class Kernel:
    """The equations of one element kind, written once and looped over its table.

    Leaves: ('ey', k)/('eyp', k) local variable k (scaled) and its derivative, ('enom', k) its
    nominal, ('ernom', r) the nominal of local row r, ('ep', k) per-element parameter k, and
    the global ('p', k), ('t', None), ('cj', None). ``residual``: (local row, contribution);
    ``jacobian``: (local entry m, value) -- the assembly maps m to a Jacobian slot per element.
    """

    name: str
    n_var: int
    n_row: int
    n_param: int
    n_jac: int
    residual: tuple[tuple[int, Expr], ...]
    jacobian: tuple[tuple[int, Expr], ...]


@dataclass(frozen=True)
class ModelFunctions:
    """The expressions of one assembled scene, in solver (scaled) variables.

    Leaves: ('y', i), ('yp', i), ('p', k), ('mode', k), ('t', None), ('cj', None).
    ``residuals[i]`` is None for a row written only by element kernels or external blocks;
    ``jacobian`` holds (slot, value) in the CSC pattern's order of the scalar rows;
    ``resets[k]`` is reset k: (variable index, new scaled value) pairs.
    """

    n: int
    n_params: int
    n_modes: int
    residuals: tuple[Expr | None, ...]
    jacobian: tuple[tuple[int, Expr], ...]
    nnz: int
    events: tuple[Expr, ...]
    outputs: tuple[Expr, ...]
    resets: tuple[tuple[tuple[int, Expr], ...], ...] = ()
    kernels: tuple[Kernel, ...] = ()
    output_groups: tuple[tuple[int, ...], ...] = ()   # outputs computed together (one component's)

    @property
    def zero_rows(self) -> bool:
        return any(r is None for r in self.residuals) or bool(self.kernels)


# element leaves in an element loop (C and Python alike: v, r, q are the element's rows of the
# variable, row and parameter tables; nom, rnom the nominal arrays)
_ELEMENT_LEAVES = {"ey": "y[v[{0}]]", "eyp": "yp[v[{0}]]", "enom": "nom[v[{0}]]",
                   "ernom": "rnom[r[{0}]]", "ep": "q[{0}]"}


class _Dialect:
    """How one language spells numbers and leaves; the statements are each dialect's own."""

    name = ""
    nan, inf = "", ""     # the spelling of NaN and +infinity
    indexed = ""          # a model variable or parameter: kind and key in this pattern

    def num(self, v: float) -> str:
        if math.isnan(v):
            return self.nan
        if math.isinf(v):
            return self.inf if v > 0 else f"(-{self.inf})"
        text = repr(float(v))
        return f"({text})" if v < 0 else text

    def leaf(self, payload) -> str:
        kind, key = payload
        if kind in ("y", "yp", "p", "mode"):
            return self.indexed.format(kind=kind, key=key)
        if kind in ("t", "cj"):
            return kind
        if kind in _ELEMENT_LEAVES:
            return _ELEMENT_LEAVES[kind].format(key)
        raise ValueError(f"unresolved symbol {payload!r} reached code generation")


class _C(_Dialect):
    name = "c"
    nan, inf = "NAN", "INFINITY"
    indexed = "{kind}[{key}]"

    def boolean(self, v: bool) -> str:
        return "1" if v else "0"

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
    nan, inf = "_nan", "_inf"
    indexed = "{kind}_{key}"

    def boolean(self, v: bool) -> str:
        return "True" if v else "False"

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
        """The name (or literal) holding ``node``'s value, emitting what it needs first.

        The plain operations below ``node`` are emitted in post-order (arguments left to right, then
        the node) from an explicit stack, not by recursion: a sum over thousands of terms (a scene
        with 5 000 lamps) is a chain thousands of levels deep. A ``where`` is emitted by
        :meth:`_where` as it is reached, in the same order as a recursive walk would.
        """
        stack = [(node, False)]
        while stack:
            cur, ready = stack.pop()
            if ready:
                args = [self._ready(a, scopes) for a in cur.args]
                name = self._new()
                self._line(depth, self.d.define(name, self._spelling(cur).format(*args)))
                scopes[-1][id(cur)] = name
                continue
            if self._ready(cur, scopes) is not None:
                continue
            if cur.is_condition:
                raise TypeError("a condition was used as a value; wrap it in where()")
            if cur.op == "where":
                scopes[-1][id(cur)] = self._where(cur, scopes, depth)
                continue
            stack.append((cur, True))
            stack.extend((a, False) for a in reversed(cur.args))
        return self._ready(node, scopes)

    def _ready(self, node: Expr, scopes: list[dict]) -> str | None:
        """A leaf's spelling, or the name of a value already emitted in ``scopes``; else None."""
        if node.op == "num":
            return self.d.num(node.payload)
        if node.op == "sym":
            self.used.add(node.payload)
            return self.d.leaf(node.payload)
        return self._lookup(node, scopes)

    def _spelling(self, node: Expr) -> str:
        """The template of a value operation in this dialect (constant small powers as products)."""
        if node.op == "pow" and node.args[1].op == "num" and node.args[1].payload in PRODUCT_POWERS:
            return PRODUCT_POWERS[node.args[1].payload]
        return OPERATIONS[node.op].spelling(self.d.name)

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
        spelling = OPERATIONS[op].spelling(self.d.name) if op in OPERATIONS else None
        if op in _COMPARE:
            a = self.value(node.args[0], scopes, depth)
            b = self.value(node.args[1], scopes, depth)
            return spelling.format(a, b)
        if op in ("and", "or"):
            a = self.condition(node.args[0], scopes, depth)
            mark = len(self.lines)
            b = self.condition(node.args[1], scopes + [{}], depth + 1)
            pre = self.lines[mark:]
            if not pre:   # both operands are ready: one expression
                return spelling.format(a, b)
            # the second operand needs statements: compute them only when they decide the
            # result (short circuit, as evaluate(); no log(x) of x <= 0 behind an x > 0 guard)
            del self.lines[mark:]
            flag = self._new()
            self._line(depth, self.d.flag(flag, a))
            self._line(depth, self.d.if_(flag if op == "and" else self._negated(flag)))
            self.lines += pre
            self._line(depth + 1, self.d.assign(flag, b))
            self._line(depth, self.d.end())
            return flag
        if op == "not":
            return self._negated(self.condition(node.args[0], scopes, depth))
        raise TypeError(f"not a condition: {op}")

    def _negated(self, cond: str) -> str:
        return OPERATIONS["not"].spelling(self.d.name).format(cond)

    def values(self, exprs) -> list[str]:
        scopes: list[dict] = [{}]
        out = []
        for e in exprs:
            deadline.check(f"generating the model's code ({self.d.name})")
            out.append(self.value(e, scopes, 0))
        return out


# ---------------------------------------------------------------------------------------------
# C
# ---------------------------------------------------------------------------------------------
_C_PROLOGUE = "    const double *p = c->p; const int *mode = c->mode;\n    (void)p; (void)mode; (void)t; (void)y; (void)yp;\n"
_C_ELEMENT_PROLOGUE = """\
    const double *p = c->p; const double *nom = c->nominal; const double *rnom = c->row_nominal;
    const cosim_elements *E = &c->elements[{k}];
    int e;
    (void)p; (void)nom; (void)rnom; (void)t; (void)y; (void)yp;
    for (e = 0; e < E->count; e++) {{
        const int *v = E->var + (size_t)e * {nv};
        const int *r = E->row + (size_t)e * {nr};
        const int *jslot = E->jac + (size_t)e * {nj};
        const double *q = E->param + (size_t)e * {nq};
        (void)v; (void)r; (void)jslot; (void)q;
"""


def _c_block(exprs, targets, indent: int, op: str = "=") -> list[str]:
    em = _Emitter(_C(), indent)
    vals = em.values(exprs)
    pad = "    " * indent
    return em.lines + [f"{pad}{tgt} {op} {v};" for tgt, v in zip(targets, vals)]


def _c_kernel(k: int, kern: Kernel, what: str, extra: str) -> str:
    entries = kern.residual if what == "residual" else kern.jacobian
    target = "res[r[{0}]]" if what == "residual" else "jv[jslot[{0}]]"
    body = _c_block([e for _, e in entries], [target.format(i) for i, _ in entries], 2, "+=")
    head = _C_ELEMENT_PROLOGUE.format(k=k, nv=kern.n_var, nr=kern.n_row, nj=kern.n_jac, nq=kern.n_param)
    return (f"static void cosim_kernel{k}_{what}(const cosim_ctx *c, double t, const double *y, "
            f"const double *yp{extra})\n{{\n{head}" + "\n".join(body) + "\n    }\n}\n")


# The scalar Jacobian and the outputs are long straight-line code (a wide-footed gait's symbolic
# derivatives: 450 + 240 kB of C for the lattice crawler); gcc's -O2 on them costs a second of the
# cold compile and buys nothing measurable at run time, so they are compiled at -O1. Without
# -ffast-math both levels give the same IEEE results (the driver compiles with -ffp-contract=off).
_C_BULKY = ("#if defined(__GNUC__) && !defined(__clang__)\n#define COSIM_BULKY __attribute__((optimize(\"O1\")))\n"
            "#else\n#define COSIM_BULKY\n#endif\n")


def c_source(fns: ModelFunctions) -> str:
    """The model's C translation unit implementing the ABI of cosim/solver/native/cosim_model.h."""
    sig = "const cosim_ctx *c, double t, const double *y, const double *yp"
    parts = ["/* Generated by cosim.compiler.codegen from the scene's equations. Do not edit. */\n"
             "#include <math.h>\n#include <string.h>\n#include \"cosim_model.h\"\n" + _C_BULKY]
    for k, kern in enumerate(fns.kernels):
        parts.append(_c_kernel(k, kern, "residual", ", double *res"))
        parts.append(_c_kernel(k, kern, "jacobian", ", double cj, double *jv"))

    rows = [(i, e) for i, e in enumerate(fns.residuals) if e is not None]
    body = ["    memset(res, 0, sizeof(double) * (size_t)c->n);"] if fns.zero_rows else []
    body += _c_block([e for _, e in rows], [f"res[{i}]" for i, _ in rows], 1)
    body += [f"    cosim_kernel{k}_residual(c, t, y, yp, res);" for k in range(len(fns.kernels))]
    parts.append(f"void cosim_residual({sig}, double *res)\n{{\n{_C_PROLOGUE}" + "\n".join(body) + "\n}\n")

    body = ["    (void)cj;"] + _c_block([e for _, e in fns.jacobian], [f"jv[{s}]" for s, _ in fns.jacobian], 1, "+=")
    body += [f"    cosim_kernel{k}_jacobian(c, t, y, yp, cj, jv);" for k in range(len(fns.kernels))]
    parts.append(f"COSIM_BULKY void cosim_jacobian({sig}, double cj, double *jv)\n{{\n{_C_PROLOGUE}"
                 + "\n".join(body) + "\n}\n")

    body = ["    (void)g;"] + _c_block(list(fns.events), [f"g[{k}]" for k in range(len(fns.events))], 1)
    parts.append(f"void cosim_events({sig}, double *g)\n{{\n{_C_PROLOGUE}" + "\n".join(body) + "\n}\n")

    # one block per group (a component's outputs share their terms: the gait's 26 outputs share the
    # contacts' kinematics), computed when any of its outputs is wanted; the values are the same bits
    body = ["    (void)want; (void)out;"]
    for group in fns.output_groups or tuple((k,) for k in range(len(fns.outputs))):
        cond = " || ".join(f"want[{k}]" for k in group)
        body += [f"    if ({cond}) {{"] + _c_block([fns.outputs[k] for k in group], [f"out[{k}]" for k in group], 2)
        body += ["    }"]
    parts.append(f"COSIM_BULKY void cosim_outputs({sig}, const int *want, double *out)\n{{\n{_C_PROLOGUE}"
                 + "\n".join(body) + "\n}\n")

    body = ["    switch (k) {"]
    for k, pairs in enumerate(fns.resets):
        body += [f"    case {k}: {{"]
        body += _c_block([e for _, e in pairs], [f"const double r{j}" for j in range(len(pairs))], 2)
        body += [f"        y[{i}] = r{j};" for j, (i, _) in enumerate(pairs)] + ["        break;", "    }"]
    body += ["    default: break;", "    }"]
    parts.append("void cosim_reset(const cosim_ctx *c, int k, double t, double *y, const double *yp)\n{\n"
                 + _C_PROLOGUE + "\n".join(body) + "\n}\n")
    return "\n".join(parts)


# ---------------------------------------------------------------------------------------------
# Python (the reference backend's model; same operations in the same order)
# ---------------------------------------------------------------------------------------------
_PY_PRELUDE = """\
# Generated by cosim.compiler.codegen from the scene's equations. Do not edit.
from math import tanh as _tanh, sqrt as _sqrt, exp as _exp, log as _log, sin as _sin
from math import cos as _cos, atan as _atan, cosh as _cosh, sinh as _sinh, pow as _pow
_nan = float("nan")
_inf = float("inf")
_ERRORS = (ZeroDivisionError, ValueError, OverflowError)
"""


def _py_block(exprs, targets, indent: int, op: str = "=") -> tuple[list[str], set]:
    em = _Emitter(_Py(), indent)
    vals = em.values(exprs)
    pad = "    " * indent
    return em.lines + [f"{pad}{tgt} {op} {v}" for tgt, v in zip(targets, vals)], em.used


def _py_unpack(used: set, n: int, n_modes: int) -> list[str]:
    lines = []
    if any(k == "y" for k, _ in used):
        lines.append("    " + ", ".join(f"y_{i}" for i in range(n)) + ", = y.tolist()")
    if any(k == "yp" for k, _ in used):
        lines.append("    " + ", ".join(f"yp_{i}" for i in range(n)) + ", = yp.tolist()")
    if n_modes and any(k == "mode" for k, _ in used):
        lines.append("    " + ", ".join(f"mode_{i}" for i in range(n_modes)) + ", = ud")
    for k in sorted(key for kind, key in used if kind == "p"):
        lines.append(f"    p_{k} = _P[{k}]")
    return lines


def _py_kernels(fns: ModelFunctions, what: str) -> tuple[list[str], set]:
    lines, used = [], set()
    for k, kern in enumerate(fns.kernels):
        entries = kern.residual if what == "residual" else kern.jacobian
        target = "_res[r[{0}]]" if what == "residual" else "_jv[jslot[{0}]]"
        body, u = _py_block([e for _, e in entries], [target.format(i) for i, _ in entries], 3, "+=")
        used |= u
        lines += [f"        for v, r, q, jslot in _K{k}:"] + (body or ["            pass"])
    if lines:
        lines = ["        y = y.tolist(); yp = yp.tolist(); nom = _NOM; rnom = _RNOM"] + lines
    return lines, used


def _py_def(header: str, fns: ModelFunctions, body: list[str], used: set, on_error: str) -> str:
    unpack = _py_unpack(used, fns.n, fns.n_modes)
    return (f"{header}\n" + "\n".join(unpack) + "\n    try:\n" + "\n".join(body)
            + f"\n    except _ERRORS:\n        {on_error}\n")


def python_source(fns: ModelFunctions) -> str:
    """Python functions in scikit-sundae's signatures. Parameters are read from the module's
    ``_P`` list (set by :func:`load_python`), so new values need no new source."""
    n, ne, no = fns.n, len(fns.events), len(fns.outputs)
    parts = [_PY_PRELUDE]

    rows = [(i, e) for i, e in enumerate(fns.residuals) if e is not None]
    body, used = _py_block([e for _, e in rows], [f"_res[{i}]" for i, _ in rows], 2)
    kbody, kused = _py_kernels(fns, "residual")
    body = [f"        _res = [0.0] * {n}"] + body + kbody + ["        res[:] = _res",
                                                               "        if _post_residual: _post_residual(t, y, yp, res)"]
    parts.append(_py_def("def residual(t, y, yp, res, ud):", fns, body, used | kused, "res[:] = _nan"))

    body, used = _py_block([e for _, e in fns.jacobian], [f"_jv[{s}]" for s, _ in fns.jacobian], 2, "+=")
    kbody, kused = _py_kernels(fns, "jacobian")
    body = [f"        _jv = [0.0] * {max(fns.nnz, 1)}"] + body + kbody + [
        "        if _post_jacobian: _post_jacobian(t, y, yp, cj, _jv)", "        _store(JJ, _jv)"]
    parts.append(_py_def("def jacobian(t, y, yp, res, cj, JJ, ud):", fns, body, used | kused,
                         "JJ[...] = _nan"))

    body, used = _py_block(list(fns.events), [f"g[{k}]" for k in range(ne)], 2)
    body = body + ["        if _post_events: _post_events(t, y, yp, g)"]
    parts.append(_py_def("def events(t, y, yp, g, ud):", fns, body, used, "g[:] = _nan"))

    body, used = [f"        out = [_nan] * {no}"], set()
    for k, e in enumerate(fns.outputs):
        lines, u = _py_block([e], [f"out[{k}]"], 3)
        body += [f"        if want[{k}]:"] + lines
        used |= u
    body.append("        return out")
    parts.append(_py_def("def outputs(t, y, yp, ud, want):", fns, body, used, f"return [_nan] * {no}"))

    body, used = ["        pass"], set()
    for k, pairs in enumerate(fns.resets):
        lines, u = _py_block([e for _, e in pairs], [f"r{j}" for j in range(len(pairs))], 3)
        body += [f"        if k == {k}:"] + lines + [f"            y[{i}] = r{j}" for j, (i, _) in enumerate(pairs)]
        used |= u
    parts.append(_py_def("def reset(k, t, y, yp, ud):", fns, body, used, "y[:] = _nan"))
    return "\n\n".join(parts)


def load_python(source: str, *, params, nominal, row_nominal, kernels=(), store=None,
                post_residual=None, post_jacobian=None, post_events=None) -> dict:
    """Compile generated Python source into a namespace of functions bound to the run data:
    ``params`` (the ``_P`` list), nominals, element tables ``kernels`` (one per kind: rows of
    (var, row, param, jac) tuples), the Jacobian ``store(JJ, values)`` and optional hooks
    (external blocks) called after the generated residual, Jacobian and events."""
    tag = hashlib.sha256(source.encode()).hexdigest()[:12]
    namespace: dict = {}
    exec(compile(source, f"<cosim-model-{tag}>", "exec"), namespace)
    namespace.update(_P=[float(x) for x in params], _NOM=[float(x) for x in nominal],
                     _RNOM=[float(x) for x in row_nominal], _store=store,
                     _post_residual=post_residual, _post_jacobian=post_jacobian, _post_events=post_events)
    for k, table in enumerate(kernels):
        namespace[f"_K{k}"] = table
    return namespace


def bind_python(source: str, *, params, nominal, row_nominal, colptr, rowidx, element_tables=(),
                linear_solver: str = "dense", **hooks) -> dict:
    """:func:`load_python` for a system's data: the element tables become the kernels' rows and
    the Jacobian values are stored into scikit-sundae's matrix (2-D for dense and band, the nnz
    values in CSC order for sparse)."""
    rowidx = np.asarray(rowidx)
    cols = np.repeat(np.arange(len(colptr) - 1), np.diff(np.asarray(colptr)))
    if linear_solver == "sparse":
        def store(JJ, values):
            JJ[:] = values
    else:
        def store(JJ, values):
            JJ[rowidx, cols] = values
    kernels = [list(zip(map(tuple, t.var.tolist()), map(tuple, t.row.tolist()), map(tuple, t.param.tolist()),
                        map(tuple, t.jac.tolist()))) for t in element_tables]
    return load_python(source, params=params, nominal=nominal, row_nominal=row_nominal, kernels=kernels,
                       store=store, **hooks)

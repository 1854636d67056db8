"""Element kernels: the equations of one element kind written once, differentiated locally, and
looped over the element set's table by the generated code (see :class:`cosim.compiler.codegen.Kernel`)."""

from __future__ import annotations

import numpy as np

from cosim.compiler import codegen
from cosim.compiler.system import ElementTable
from cosim.core.component import Symbols
from cosim.core.errors import SceneError
from cosim.core.expr import as_expr, derivative, symbol


class _ElementSymbols:
    """What an element kernel's equations see (see ElementKernel)."""

    def __init__(self, kernel, s: Symbols):
        nv = len(kernel.variables)
        self.x = tuple(symbol("ey", k) * symbol("enom", k) for k in range(nv))
        self.dx = tuple(symbol("eyp", k) * symbol("enom", k) for k in range(nv))
        self.q = tuple(symbol("ep", k) for k in range(len(kernel.parameters)))
        self.p = s.p
        self.env = s.env
        self.t = s.t


def element_kernels(components, symbols, index):
    """One Kernel per element set: its equations written once, derivatives taken locally."""
    kernels: list[codegen.Kernel] = []
    tables: list[ElementTable] = []
    cj = symbol("cj", None)
    for c in components:
        offsets = np.array([index[f"{c.name}.{v.name}"] for v in (*c.states, *c.algebraics)], dtype=np.int64)
        for es in c.elements():
            kern = es.kernel
            nv = len(kern.variables)
            contributions = [as_expr(e) / symbol("ernom", r)
                             for r, e in enumerate(kern.contributions(_ElementSymbols(kern, symbols[c.name])))]
            if len(contributions) != kern.n_rows:
                raise SceneError([(f"components.{c.name}", f"element kernel {kern.name} returned "
                                   f"{len(contributions)} rows, declared {kern.n_rows}")])
            entries, local = [], []
            for r, e in enumerate(contributions):
                for k in range(nv):
                    d = as_expr(derivative(e, symbol("ey", k)) + cj * derivative(e, symbol("eyp", k)))
                    if d.op == "num" and d.payload == 0.0:
                        continue
                    local.append((r, k))
                    entries.append((len(entries), d))
            residual = tuple((r, e) for r, e in enumerate(contributions)
                             if not (e.op == "num" and e.payload == 0.0))
            kernels.append(codegen.Kernel(f"{c.name}.{kern.name}", nv, kern.n_rows, len(kern.parameters),
                                          len(entries), residual, tuple(entries)))
            local_var, local_row, param = _element_table(c, es, len(offsets))
            var, row = offsets[local_var], offsets[local_row]
            tables.append(ElementTable(c.name, kern.name, var.astype(np.int32), row.astype(np.int32),
                                       np.array(local, dtype=np.int32).reshape(-1, 2), param))
    return kernels, tables


def _element_table(c, es, n_local):
    """An element set's connectivity, checked: shapes, integer indices inside the component, finite
    parameters (a negative or stray index would silently address another variable)."""
    kern, key = es.kernel, f"components.{c.name}"
    try:
        var = np.asarray(es.variables)
        row = np.asarray(es.rows)
        param = np.asarray(es.parameters, dtype=float)
        count = len(var)
        for name, a, width in (("variables", var, len(kern.variables)), ("rows", row, kern.n_rows)):
            if a.ndim != 2 or a.shape != (count, width) or (a.size and a.dtype.kind not in "iu"):
                raise ValueError(f"{name} must be an integer array of shape ({count}, {width}), got "
                                 f"{a.dtype} {a.shape}")
            if a.size and (a.min() < 0 or a.max() >= n_local):
                raise ValueError(f"{name} index outside 0..{n_local - 1} (the component's states and algebraics)")
        param = param.reshape(count, len(kern.parameters))
        if not np.all(np.isfinite(param)):
            raise ValueError("parameters must be finite")
    except (ValueError, TypeError) as exc:
        raise SceneError([(key, f"element kernel {kern.name}: {exc}")]) from None
    return var.astype(np.int64), row.astype(np.int64), param

"""Structural dependencies of the FMU's derivatives and outputs on its continuous states and inputs
(the ``dependencies`` of <ModelStructure>), from the residuals' symbols.

At fixed states and inputs the unknowns w = (z' of the differential variables, z of the algebraic
ones) solve F = 0, so dw/d(known) = -M^-1 B with M = dF/dw and B = dF/d(known). The pattern of
M^-1 B is found by solving once with random values on the patterns of M and B (exact cancellation
then has probability zero); an output depends on what its expression reads, through w.
"""

from __future__ import annotations

import numpy as np

from cosim.core.expr import as_expr, symbols_of
from cosim.fmi.exporter import variables as V


def dependencies(sub, variables) -> dict[int, list[int]] | None:
    """vr of each derivative and output -> sorted vrs of the states and inputs it depends on; None if
    the structure is singular (then every unknown is declared to depend on every known)."""
    system = sub.system
    fns = system.functions
    n = system.n
    diff = system.id != 0
    state_vr = {v.index: v.vr for v in variables if v.kind == V.STATE}
    input_vr = {sub.input_slots[v.index]: v.vr for v in variables if v.kind == V.INPUT}
    knowns = sorted(state_vr.values()) + sorted(input_vr.values())
    col = {vr: k for k, vr in enumerate(knowns)}
    rng = np.random.default_rng(12345)
    M = np.zeros((n, n))
    B = np.zeros((n, len(knowns)))
    for i, row in enumerate(fns.residuals):
        if row is None:
            return None
        for s in symbols_of([row], ("y", "yp", "p")):
            kind, j = s.payload
            value = rng.uniform(1.0, 2.0) * rng.choice((-1.0, 1.0))
            if kind == "yp" and diff[j]:
                M[i, j] = value
            elif kind == "y" and not diff[j]:
                M[i, j] = value
            elif kind == "y" and diff[j]:
                B[i, col[state_vr[j]]] = value
            elif kind == "p" and j in input_vr:
                B[i, col[input_vr[j]]] = value
    if n:
        try:
            X = np.linalg.solve(M, B)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(X)):
            return None
    else:
        X = np.zeros((0, len(knowns)))
    big = np.abs(X).max(initial=0.0)
    on = np.abs(X) > 1e-9 * big if big > 0 else np.zeros_like(X, dtype=bool)

    def through_w(j) -> set[int]:
        return {knowns[k] for k in np.nonzero(on[j])[0]}

    out: dict[int, list[int]] = {}
    for v in variables:
        if v.kind == V.DER:
            out[v.vr] = sorted(through_w(v.index))
        elif v.kind == V.STATE and v.causality == "output":
            out[v.vr] = [v.vr]
        elif v.kind == V.ALG and v.causality == "output":
            out[v.vr] = sorted(through_w(v.index))
        elif v.kind == V.OUTPUT:
            deps: set[int] = set()
            for s in symbols_of([as_expr(fns.outputs[v.index])], ("y", "yp", "p")):
                kind, j = s.payload
                if kind == "y":
                    deps |= {state_vr[j]} if diff[j] else through_w(j)
                elif kind == "yp" and diff[j]:
                    deps |= through_w(j)
                elif kind == "p" and j in input_vr:
                    deps.add(input_vr[j])
            out[v.vr] = sorted(deps)
    return out

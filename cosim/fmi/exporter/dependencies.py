"""Structural dependencies of the FMU's derivatives and outputs on its continuous states and inputs
(the ``dependencies`` of <ModelStructure>), from the residuals' symbols.

At fixed states and inputs the unknowns w = (z' of the differential variables, z of the algebraic
ones) solve F = 0, so dw/d(known) = -M^-1 B with M = dF/dw and B = dF/d(known). The pattern of
M^-1 B is found by solving once with random values on the patterns of M and B (exact cancellation
then has probability zero); an output depends on what its expression reads, through w.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.core.expr import as_expr, symbols_of
from cosim.fmi.exporter import variables as V


@dataclass(frozen=True)
class _Knowns:
    """What the derivatives and outputs may depend on: the FMU's states and inputs, by value reference."""

    state_vr: dict      # index of a differential variable -> vr of its state
    input_vr: dict      # parameter slot of an input -> its vr
    diff: np.ndarray    # per variable: differential (True) or algebraic
    vrs: list           # the knowns' vrs, states then inputs (the columns of B)

    @property
    def col(self) -> dict[int, int]:
        return {vr: k for k, vr in enumerate(self.vrs)}


def dependencies(sub, variables) -> dict[int, list[int]] | None:
    """vr of each derivative and output -> sorted vrs of the states and inputs it depends on; None if
    the structure is singular (then every unknown is declared to depend on every known)."""
    system = sub.system
    fns = system.functions
    state_vr = {v.index: v.vr for v in variables if v.kind == V.STATE}
    input_vr = {sub.input_slots[v.index]: v.vr for v in variables if v.kind == V.INPUT}
    known = _Knowns(state_vr, input_vr, system.id != 0, sorted(state_vr.values()) + sorted(input_vr.values()))
    matrices = _random_structure(fns.residuals, system.n, known)
    if matrices is None:
        return None
    on = _pattern(*matrices, system.n, len(known.vrs))
    if on is None:
        return None

    def through_w(j) -> set[int]:
        return {known.vrs[k] for k in np.nonzero(on[j])[0]}

    out: dict[int, list[int]] = {}
    for v in variables:
        if v.kind == V.DER:
            out[v.vr] = sorted(through_w(v.index))
        elif v.kind == V.STATE and v.causality == "output":
            out[v.vr] = [v.vr]
        elif v.kind == V.ALG and v.causality == "output":
            out[v.vr] = sorted(through_w(v.index))
        elif v.kind == V.OUTPUT:
            out[v.vr] = sorted(_output_dependencies(as_expr(fns.outputs[v.index]), known, through_w))
    return out


def _random_structure(residuals, n: int, known: _Knowns) -> tuple[np.ndarray, np.ndarray] | None:
    """M = dF/dw and B = dF/d(known) with random values of magnitude 1..2 on their patterns (one
    draw per symbol of each residual, in order: the seed fixes them); None if a residual is missing."""
    col = known.col
    rng = np.random.default_rng(12345)
    M = np.zeros((n, n))
    B = np.zeros((n, len(known.vrs)))
    for i, row in enumerate(residuals):
        if row is None:
            return None
        for s in symbols_of([row], ("y", "yp", "p")):
            kind, j = s.payload
            value = rng.uniform(1.0, 2.0) * rng.choice((-1.0, 1.0))
            if kind == "yp" and known.diff[j]:
                M[i, j] = value
            elif kind == "y" and not known.diff[j]:
                M[i, j] = value
            elif kind == "y" and known.diff[j]:
                B[i, col[known.state_vr[j]]] = value
            elif kind == "p" and j in known.input_vr:
                B[i, col[known.input_vr[j]]] = value
    return M, B


def _pattern(M: np.ndarray, B: np.ndarray, n: int, n_known: int) -> np.ndarray | None:
    """The nonzero pattern of M^-1 B (relative to its largest entry); None if M is singular."""
    if n:
        try:
            X = np.linalg.solve(M, B)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(X)):
            return None
    else:
        X = np.zeros((0, n_known))
    big = np.abs(X).max(initial=0.0)
    return np.abs(X) > 1e-9 * big if big > 0 else np.zeros_like(X, dtype=bool)


def _output_dependencies(expr, known: _Knowns, through_w) -> set[int]:
    """The knowns an output expression reads: directly (a state, an input) or through w."""
    deps: set[int] = set()
    for s in symbols_of([expr], ("y", "yp", "p")):
        kind, j = s.payload
        if kind == "y":
            deps |= {known.state_vr[j]} if known.diff[j] else through_w(j)
        elif kind == "yp" and known.diff[j]:
            deps |= through_w(j)
        elif kind == "p" and j in known.input_vr:
            deps.add(known.input_vr[j])
    return deps

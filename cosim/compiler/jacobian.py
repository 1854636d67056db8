"""The symbolic Jacobian dF/dz + cj dF/dz' and its sparse (CSC) pattern.

The scalar rows are differentiated here (:func:`scalar_entries`); the element kernels bring their
local entries (:mod:`cosim.compiler.kernels`) and each external block a dense block over its
dependencies. :func:`sparse_pattern` merges the three into one pattern and gives every entry its slot.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cosim.core import deadline
from cosim.core.expr import Expr, as_expr, derivative, symbol, symbols_of


def scalar_entries(rows: list, n: int) -> list[tuple[int, int, Expr]]:
    """(row, column, dF/dz + cj dF/dz') of the scalar rows, symbolically."""
    cj = symbol("cj", None)
    entries = []
    memo_y: dict[int, dict] = {}      # per variable, shared by the rows: their common terms derived once
    memo_yp: dict[int, dict] = {}
    for i, row in enumerate(rows):
        if row is None:
            continue
        deadline.check("differentiating the model (its Jacobian)")
        columns = sorted({s.payload[1] for s in symbols_of([row], ("y", "yp"))})
        for j in columns:
            entry = as_expr(derivative(row, symbol("y", j), memo_y.setdefault(j, {}))
                            + cj * derivative(row, symbol("yp", j), memo_yp.setdefault(j, {})))
            if entry.op == "num" and entry.payload == 0.0:
                continue
            entries.append((i, j, entry))
    return entries


def sparse_pattern(n, rows, kernels, tables, blocks):
    """The Jacobian's CSC pattern from the scalar rows, the element tables and the blocks;
    returns it with the scalar entries' slots and the element tables' slot arrays."""
    scalar = scalar_entries(rows, n)
    ii = [np.array([i for i, _, _ in scalar], dtype=np.int64)]
    jj = [np.array([j for _, j, _ in scalar], dtype=np.int64)]
    for kern, tab in zip(kernels, tables):
        local = tab.jac   # (n_jac, 2) local (row, var) pairs while assembling
        if len(local):
            ii.append(tab.row[:, local[:, 0]].ravel().astype(np.int64))
            jj.append(tab.var[:, local[:, 1]].ravel().astype(np.int64))
    for b in blocks:
        r, d = np.meshgrid(np.array(b.rows), np.array(b.deps), indexing="ij")
        ii.append(r.ravel())
        jj.append(d.ravel())
    i_all, j_all = np.concatenate(ii), np.concatenate(jj)
    keys = np.unique(j_all * n + i_all)
    rowidx = (keys % n).astype(np.int32)
    colptr = np.zeros(n + 1, dtype=np.int32)
    np.add.at(colptr, (keys // n).astype(np.int64) + 1, 1)
    colptr = np.cumsum(colptr).astype(np.int32)

    def slot(i, j):
        return np.searchsorted(keys, np.asarray(j, np.int64) * n + np.asarray(i, np.int64)).astype(np.int32)

    jac = [(int(slot(i, j)), e) for i, j, e in scalar]
    out_tables = []
    for kern, tab in zip(kernels, tables):
        local = tab.jac
        if len(local):
            slots = slot(tab.row[:, local[:, 0]], tab.var[:, local[:, 1]])
        else:
            slots = np.zeros((len(tab.var), 0), dtype=np.int32)
        out_tables.append(dataclasses.replace(tab, jac=slots.reshape(len(tab.var), -1)))
    for b in blocks:
        r, d = np.meshgrid(np.array(b.rows), np.array(b.deps), indexing="ij")
        b.jac_slots = slot(r, d).T.ravel()   # column-major: k + n_rows * d
    return colptr, rowidx, jac, out_tables

"""The bordered block-triangular linear solver: its plan, computed once from the Jacobian pattern.

A large repeated structure (the kirigami lattice: its equilibrium rows and their tangent rows)
makes the Newton matrix of the whole robot wide: a band LU pays for the width of both, interleaved.
But the lattice's unknowns q and its tangent w form a block lower-triangular system,
``[[H, 0], [T, H]]``, coupled to the rest of the robot (actuator, gait, pneumatics: a few unknowns)
only through a thin border. Ordered so, the Newton matrix reads

    [[K, E], [F, G]]     K = block lower triangular, banded diagonal blocks D_k (the interior)
                         E, F = the couplings, G = the border's own block (dense, small)

and is solved with the Schur complement of K: factor each D_k (band LU), X = K^-1 E for the few
border columns the interior depends on, S = G - F X (dense LU), then per right-hand side
``y = K^-1 b_I``, ``x_B = S^-1 (b_B - F y)``, ``x_I = y - X x_B``. Exact (a direct method, no
iteration): the Newton iterates are those of a band LU up to round-off.

The interior is the union of every component with at least ``max(INTERIOR_MIN, n / 8)`` unknowns
(and as many rows); the border is everything else. Inside the interior a perfect row-variable
matching (scipy's maximum bipartite matching) and the strongly connected components of the matched
graph give the block triangular form (Duff and Reid's BTF, as in KLU). Inside a diagonal block the
rows and columns take whichever order gives the cheapest band: the assembly's own (components list
their rows like their unknowns), rows as matched to the columns, or reverse Cuthill-McKee.

A diagonal block with the pattern of an earlier one is its *twin* candidate: the lattice's tangent
rows have the Jacobian of its equilibrium rows, the same stiffness H in other units (variable and
row nominals). The solver checks that on the values at every setup (to 1e-12 relative) and then
factors H once and solves the twin with the scalings; otherwise it factors both.

:func:`plan` returns ``None`` when there is no such structure (no large component, no perfect
matching, one strongly connected interior); ``auto`` chooses this solver when its estimated
factorisation cost is below half the band LU's (:func:`cost`).
"""

from __future__ import annotations

import heapq
from collections import Counter
from dataclasses import dataclass

import numpy as np

#: a component needs at least this many unknowns to be a candidate for the interior
INTERIOR_MIN = 32


@dataclass(frozen=True)
class BlockPlan:
    """Permutations and entry maps (all int32 arrays; "new" = position in the permuted system).

    ``row_perm[R]`` / ``col_perm[C]``: the original row / variable at new position R / C. The
    interior occupies ``0 .. n_interior - 1`` in diagonal blocks ``block_start[k] ..
    block_start[k + 1] - 1`` (bandwidths ``block_mu``, ``block_ml``), the border the rest.
    Every pattern entry q (index into the CSC values) is in exactly one of: ``diag_q``/``diag_off``
    (its offset in the concatenated band storage of the diagonal blocks), the strictly lower
    interior CSR ``low_ptr``/``low_col``/``low_q`` (by new row), ``e_row``/``e_col``/``e_q``
    (interior row, border column local index), the border-row CSR ``f_ptr``/``f_col``/``f_q``
    (interior columns) or ``g_row``/``g_col``/``g_q`` (border block)."""

    n: int
    n_interior: int
    row_perm: np.ndarray
    col_perm: np.ndarray
    block_start: np.ndarray
    block_mu: np.ndarray
    block_ml: np.ndarray
    block_off: np.ndarray          # start of each block's band storage (doubles)
    band_size: int
    diag_q: np.ndarray
    diag_off: np.ndarray
    low_ptr: np.ndarray
    low_col: np.ndarray
    low_q: np.ndarray
    e_row: np.ndarray
    e_col: np.ndarray
    e_q: np.ndarray
    e_cols: np.ndarray             # the border columns with interior entries (local indices)
    f_ptr: np.ndarray
    f_col: np.ndarray
    f_q: np.ndarray
    g_row: np.ndarray
    g_col: np.ndarray
    g_q: np.ndarray
    block_twin: np.ndarray = None  # per block: an earlier block of the same pattern (-1: none)
    twin_sr: np.ndarray = None     # float, per interior position: D_k = diag(sr) D_twin diag(sc)
    twin_sc: np.ndarray = None     # expected from the nominals; checked on the values at each setup
    twin_ptr: np.ndarray = None    # per block: its entries to check in twin_off/twin_ref/twin_scale
    twin_off: np.ndarray = None    # band storage offset of a twin block's entry
    twin_ref: np.ndarray = None    # the same entry's offset in the block it twins
    twin_scale: np.ndarray = None  # float: sr[row] * sc[col] for that entry

    @property
    def n_border(self) -> int:
        return self.n - self.n_interior

    @property
    def n_blocks(self) -> int:
        return len(self.block_mu)

    def summary(self) -> str:
        sizes = np.diff(self.block_start)
        big = sorted(((int(s), int(u), int(l)) for s, u, l in zip(sizes, self.block_mu, self.block_ml)
                      if s > 1), reverse=True)
        return (f"interior {self.n_interior} in {self.n_blocks} blocks (largest: "
                + ", ".join(f"{s} band ({u}, {l})" for s, u, l in big[:4])
                + f"; {int((self.block_twin >= 0).sum())} twin(s)), border {self.n_border}, "
                + f"{len(self.e_cols)} coupling column(s)")


def band_cost(n: int, mu: int, ml: int) -> float:
    """Multiply-adds of a band LU with partial pivoting (upper width grows to mu + ml)."""
    return float(n) * ml * (mu + ml + 1)


def cost(bp: BlockPlan) -> float:
    """Estimated multiply-adds of one setup of the bordered solver (twins factored once)."""
    sizes = np.diff(bp.block_start)
    lu = sum(band_cost(int(s), int(u), int(l))
             for s, u, l, t in zip(sizes, bp.block_mu, bp.block_ml, bp.block_twin) if t < 0)
    solve = sum(float(s) * (2 * l + u + 1) for s, u, l in zip(sizes, bp.block_mu, bp.block_ml)) + len(bp.low_q)
    m = bp.n_border
    return lu + len(bp.e_cols) * solve + m ** 3 / 3.0 + len(bp.f_q) * len(bp.e_cols)


def _bandwidths(rows: np.ndarray, cols: np.ndarray) -> tuple[int, int]:
    d = rows - cols
    return int(max(0, -d.min(initial=0))), int(max(0, d.max(initial=0)))


def _toposort(n_cc: int, edges: set[tuple[int, int]], key: np.ndarray) -> list[int]:
    """Components in an order where every edge (a, b) "a depends on b" has b first; ties by key
    (the smallest original index in the component) so the assembly order is kept where free."""
    deps = [set() for _ in range(n_cc)]
    users = [[] for _ in range(n_cc)]
    for a, b in edges:
        if a != b and b not in deps[a]:
            deps[a].add(b)
            users[b].append(a)
    left = [len(d) for d in deps]
    heap = [(int(key[c]), c) for c in range(n_cc) if left[c] == 0]
    heapq.heapify(heap)
    out = []
    while heap:
        _, c = heapq.heappop(heap)
        out.append(c)
        for a in users[c]:
            left[a] -= 1
            if left[a] == 0:
                heapq.heappush(heap, (int(key[a]), a))
    return out


def plan(n: int, colptr, rowidx, var_component, row_component, nominal=None,
         row_nominal=None) -> BlockPlan | None:
    """The plan for a pattern (CSC ``colptr``/``rowidx``) whose variables and rows belong to the
    named components; ``None`` when the structure gives nothing to exploit.

    Twins: a diagonal block with the same pattern as an earlier one is expected to be that block
    scaled by the variable and row nominals (the lattice's tangent rows: the same stiffness H in
    other units); the solver checks that on the values and then factors H once."""
    colptr = np.asarray(colptr, dtype=np.int64)
    rowidx = np.asarray(rowidx, dtype=np.int64)
    nnz = int(colptr[-1]) if len(colptr) else 0
    if n < 2 * INTERIOR_MIN or nnz == 0:
        return None
    interior = _interior(n, colptr, rowidx, var_component, row_component)
    if interior is None:
        return None
    big, ivar, irow, cols, K = interior
    btf = _block_triangular(K, ivar, n)
    if btf is None:
        return None
    pos_rows, pos_cols, starts, mus, mls = _block_orders(K, *btf)
    bvar = np.array([i for i in range(n) if var_component[i] not in big], dtype=np.int64)
    brow = np.array([i for i in range(n) if row_component[i] not in big], dtype=np.int64)
    row_perm = np.concatenate([irow[pos_rows], brow])
    col_perm = np.concatenate([ivar[pos_cols], bvar])
    layout = _Layout(n, len(ivar), row_perm, col_perm, np.array(starts, dtype=np.int64),
                     np.array(mus, dtype=np.int64), np.array(mls, dtype=np.int64))
    maps = _entry_maps(layout, rowidx, cols, nnz)
    if maps is None:
        return None
    nom = np.ones(n) if nominal is None else np.asarray(nominal, dtype=float)
    rnom = np.ones(n) if row_nominal is None else np.asarray(row_nominal, dtype=float)
    return _assemble(layout, maps, _twins(layout, maps, nom, rnom))


def _interior(n, colptr, rowidx, var_component, row_component):
    """The interior (every large component's unknowns and rows) and its square pattern K (data: the
    pattern entry q + 1); None if there is none, it is all, or its rows and unknowns differ in number."""
    import scipy.sparse as sp   # deferred: scipy is heavy

    nv, nr = Counter(var_component), Counter(row_component)
    big = {c for c, k in nv.items() if k >= max(INTERIOR_MIN, n // 8) and nr.get(c, 0) == k}
    ivar = np.array([i for i in range(n) if var_component[i] in big], dtype=np.int64)
    irow = np.array([i for i in range(n) if row_component[i] in big], dtype=np.int64)
    if len(ivar) == 0 or len(ivar) != len(irow) or len(ivar) == n:
        return None
    nnz = int(colptr[-1])
    cols = np.repeat(np.arange(n), np.diff(colptr))
    A = sp.csr_matrix((np.arange(nnz) + 1, (rowidx, cols)), shape=(n, n))   # data: q + 1
    return big, ivar, irow, cols, A[irow][:, ivar].tocsr()


def _block_triangular(K, ivar, n):
    """Duff and Reid's block triangular form of K: (match, K matched, block label of each pair, the
    blocks in dependency order); None without a perfect matching or with one dominant block."""
    from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching  # deferred: scipy

    match = maximum_bipartite_matching(K, perm_type="column")       # interior row r <-> column match[r]
    if (match < 0).any():
        return None
    Km = K[:, match]                                                # matched pairs on the diagonal
    n_cc, label = connected_components(Km, directed=True, connection="strong")
    if n_cc < 2 or np.bincount(label).max() > 0.75 * len(ivar):
        return None
    coo = Km.tocoo()
    edges = {(int(label[r]), int(label[c])) for r, c in zip(coo.row, coo.col)}
    key = np.full(n_cc, n, dtype=np.int64)
    np.minimum.at(key, label, ivar[match])
    order = _toposort(n_cc, edges, key)
    if len(order) != n_cc:            # cannot happen: the condensation of a digraph is acyclic
        return None
    return match, Km, label, order


def _block_orders(K, match, Km, label, order):
    """New interior positions, block by block, each block in its cheapest band order: (rows, columns
    (interior-local, in new order), block starts, upper and lower bandwidths)."""
    pos_rows: list[int] = []
    pos_cols: list[int] = []
    starts, mus, mls = [0], [], []
    for c in order:
        rws, cls, u0, l0 = _cheapest_order(K, Km, match, np.where(label == c)[0])
        pos_rows.extend(int(r) for r in rws)
        pos_cols.extend(int(v) for v in cls)
        starts.append(len(pos_rows))
        mus.append(u0)
        mls.append(l0)
    return np.array(pos_rows, dtype=np.int64), np.array(pos_cols, dtype=np.int64), starts, mus, mls


def _cheapest_order(K, Km, match, members):
    """(rows, columns, mu, ml) of one diagonal block (matched pairs: interior row r, column match[r])
    in the order of the cheapest band: rows as matched to the columns in assembly order; rows in
    their own assembly order (components list rows like their unknowns); the RCM order of the pairs."""
    from scipy.sparse.csgraph import reverse_cuthill_mckee   # deferred: scipy is heavy

    pair_cols = np.sort(match[members])
    rows_by_col = members[np.argsort(match[members])]
    best = None
    candidates = [(rows_by_col, pair_cols), (np.sort(members), pair_cols)]
    if len(members) > 2:
        sym = Km[members][:, members]
        rcm = reverse_cuthill_mckee((abs(sym) + abs(sym.T)).tocsr(), symmetric_mode=True)
        candidates.append((members[rcm], match[members[rcm]]))
    for rws, cls in candidates:
        u, l = _bandwidths(*K[rws][:, cls].nonzero())
        if best is None or band_cost(len(rws), u, l) < band_cost(len(rws), *best[2:]):
            best = (rws, cls, u, l)
    return best


@dataclass(frozen=True)
class _Layout:
    """The permuted system: n, interior size, permutations, diagonal blocks and their bandwidths."""

    n: int
    n_int: int
    row_perm: np.ndarray
    col_perm: np.ndarray
    starts: np.ndarray
    mus: np.ndarray
    mls: np.ndarray


@dataclass(frozen=True)
class _Maps:
    """Every pattern entry's place: new row R and column C, the diagonal-block entries (``same``,
    their block k and band offset), the lower interior CSR, the couplings E and F, the border G."""

    R: np.ndarray
    C: np.ndarray
    q: np.ndarray
    same: np.ndarray
    k: np.ndarray
    diag_off: np.ndarray
    off: np.ndarray           # start of each block's band storage, and the total
    low: tuple                # (ptr, col, q)
    e: np.ndarray
    f: tuple                  # (ptr, col, q)
    g: np.ndarray


def _entry_maps(lay: _Layout, rowidx, cols, nnz) -> _Maps | None:
    """Where each pattern entry goes in the permuted system (None if an entry lies above the block
    diagonal, which the dependency order rules out)."""
    n, n_int, starts, mus, mls = lay.n, lay.n_int, lay.starts, lay.mus, lay.mls
    new_row = np.empty(n, dtype=np.int64)
    new_row[lay.row_perm] = np.arange(n)
    new_col = np.empty(n, dtype=np.int64)
    new_col[lay.col_perm] = np.arange(n)
    blk = np.repeat(np.arange(len(mus)), np.diff(starts))             # block of each interior position
    ld = 2 * mls + mus + 1                                            # SUNDIALS band column length
    off = np.concatenate([[0], np.cumsum(np.diff(starts) * ld)])
    R, C = new_row[rowidx], new_col[cols]
    q = np.arange(nnz)
    ri, ci = R < n_int, C < n_int
    both = ri & ci
    same = np.zeros(nnz, dtype=bool)
    same[both] = blk[R[both]] == blk[C[both]]
    cross = both & ~same
    if (blk[C[cross]] > blk[R[cross]]).any():      # cannot happen: the blocks are in dependency order
        return None
    k = blk[R[same]]
    rl, cl = R[same] - starts[k], C[same] - starts[k]
    diag_off = off[k] + cl * ld[k] + (rl - cl + mus[k] + mls[k])
    low = both & ~same
    lo = np.lexsort((C[low], R[low]))
    low_r, low_c, low_q = R[low][lo], C[low][lo], q[low][lo]
    low_ptr = np.searchsorted(low_r, np.arange(n_int + 1))
    f = ~ri & ci
    fo = np.lexsort((C[f], R[f]))
    f_r, f_c, f_q = R[f][fo] - n_int, C[f][fo], q[f][fo]
    f_ptr = np.searchsorted(f_r, np.arange(n - n_int + 1))
    return _Maps(R, C, q, same, k, diag_off, off, (low_ptr, low_c, low_q), ri & ~ci, (f_ptr, f_c, f_q),
                 ~ri & ~ci)


def _twins(lay: _Layout, maps: _Maps, nom, rnom):
    """Twins: blocks of the same size, bandwidths and local pattern as an earlier block, and the
    scalings expected from the nominals. (twin, sr, sc, entry pointers, offsets, reference
    offsets, entry scales)."""
    starts, mus, mls, row_perm, col_perm = lay.starts, lay.mus, lay.mls, lay.row_perm, lay.col_perm
    same, k, diag_off, off, R, C = maps.same, maps.k, maps.diag_off, maps.off, maps.R, maps.C
    twin = np.full(len(mus), -1, dtype=np.int64)
    sr, sc = np.ones(lay.n_int), np.ones(lay.n_int)
    seen: dict = {}
    t_off, t_ref, t_scale, t_ptr = [], [], [], [0]
    for b in range(len(mus)):
        size = int(starts[b + 1] - starts[b])
        if size < 2:
            t_ptr.append(t_ptr[-1])
            continue
        sel = k == b
        key = (size, int(mus[b]), int(mls[b]), tuple(np.sort(diag_off[sel] - off[b])))
        if key in seen:
            t = seen[key]
            twin[b] = t
            pb_, pt = np.arange(starts[b], starts[b + 1]), np.arange(starts[t], starts[t + 1])
            sr[pb_] = rnom[row_perm[pt]] / rnom[row_perm[pb_]]
            sc[pb_] = nom[col_perm[pb_]] / nom[col_perm[pt]]
            t_off.append(diag_off[sel])
            t_ref.append(diag_off[sel] - off[b] + off[t])
            t_scale.append(sr[R[same][sel]] * sc[C[same][sel]])
        else:
            seen[key] = b
        t_ptr.append(t_ptr[-1] + (len(t_off[-1]) if twin[b] >= 0 else 0))
    return twin, sr, sc, t_ptr, t_off, t_ref, t_scale


def _assemble(lay: _Layout, maps: _Maps, twins) -> BlockPlan:
    """The BlockPlan of a layout, its entry maps and its twins (int32 and float64 arrays)."""
    twin, sr, sc, t_ptr, t_off, t_ref, t_scale = twins
    n_int, R, C, q, e, g = lay.n_int, maps.R, maps.C, maps.q, maps.e, maps.g
    i32 = lambda a: np.ascontiguousarray(a, dtype=np.int32)  # noqa: E731
    return BlockPlan(
        n=lay.n, n_interior=n_int, row_perm=i32(lay.row_perm), col_perm=i32(lay.col_perm),
        block_start=i32(lay.starts), block_mu=i32(lay.mus), block_ml=i32(lay.mls), block_off=i32(maps.off[:-1]),
        band_size=int(maps.off[-1]), diag_q=i32(q[maps.same]), diag_off=i32(maps.diag_off),
        low_ptr=i32(maps.low[0]), low_col=i32(maps.low[1]), low_q=i32(maps.low[2]),
        e_row=i32(R[e]), e_col=i32(C[e] - n_int), e_q=i32(q[e]), e_cols=i32(np.unique(C[e] - n_int)),
        f_ptr=i32(maps.f[0]), f_col=i32(maps.f[1]), f_q=i32(maps.f[2]),
        g_row=i32(R[g] - n_int), g_col=i32(C[g] - n_int), g_q=i32(q[g]),
        block_twin=i32(twin), twin_sr=np.ascontiguousarray(sr), twin_sc=np.ascontiguousarray(sc),
        twin_ptr=i32(t_ptr), twin_off=i32(np.concatenate(t_off) if t_off else []),
        twin_ref=i32(np.concatenate(t_ref) if t_ref else []),
        twin_scale=np.ascontiguousarray(np.concatenate(t_scale) if t_scale else np.zeros(0)))


def for_system(system) -> BlockPlan | None:
    """:func:`plan` for an assembled system (variables and rows named by their component)."""
    comp = [v.name.split(".", 1)[0] for v in system.variables]
    return plan(system.n, system.colptr, system.rowidx, comp, list(system.row_component),
                system.nominal, system.row_nominal)

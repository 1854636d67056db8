"""Static equilibrium of element assemblies: Newton-Raphson with the analytic sparse Jacobian,
load stepping and pseudo-arc-length continuation ([SM] Eq. 8, and through limit points).

The equations are not written here: :func:`numpy_function` evaluates :mod:`cosim.core.expr` graphs
(the same hinge expressions that the DAE's element kernels compile) vectorised over all
elements at once, and :class:`LatticeStatics` scatters them into the global residual and the
scipy.sparse stiffness. Three loadings of the kirigami lattice (components/kirigami.py):

* dead force on the last column's middle squares ([SM] Fig. S4, "Tensile deformation");
* a follower force at gamma = lambda alpha to the end face's normal ([SM] Fig. S5);
* a prescribed end displacement with its reaction force as unknown (the body's force-extension
  curve F(eps) and bending alpha(eps) for the DAE's table, and the check of the in-DAE lattice).

Every solve returns a :class:`Path` (load parameter, unknowns, converged flag per point); a
failure to converge raises :class:`StaticsError` with the load reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cosim.components.kirigami import HINGE_EXPRESSIONS, steering_angle
from cosim.core import deadline
from cosim.core.errors import CosimError
from cosim.core.expr import Expr, as_expr, derivative, symbol, walk
from cosim.core.operations import OPERATIONS


class StaticsError(CosimError):
    """The equilibrium iteration did not converge."""


#: the stage a wall-clock limit names when it passes inside these solves (:mod:`cosim.core.deadline`)
STAGE = "solving the kirigami lattice's statics"


def numpy_function(roots, leaves):
    """A function of arrays evaluating the expressions ``roots`` vectorised (numpy broadcasting).

    ``leaves``: the symbol nodes, in the order of the function's arguments; every other symbol
    is an error. Piecewise nodes evaluate both branches (np.where), so use this for smooth graphs.
    Returns ``f(*arrays) -> list`` of one array (or float) per root."""
    roots = [as_expr(r) for r in roots]
    position = {leaf: k for k, leaf in enumerate(leaves)}
    names: dict[Expr, str] = {}
    lines = []
    for node in walk(roots):
        op = node.op
        if op == "sym":
            if node not in position:
                raise ValueError(f"numpy_function: symbol {node.payload!r} is not among the leaves")
            names[node] = f"a[{position[node]}]"
            continue
        if op in ("num", "bool"):
            names[node] = repr(float(node.payload)) if op == "num" else repr(bool(node.payload))
            continue
        code = OPERATIONS[op].numpy.format(*[names[a] for a in node.args])
        name = f"t{len(lines)}"
        lines.append(f"    {name} = {code}")
        names[node] = name
    source = "def f(*a):\n" + "\n".join(lines) + "\n    return [" + ", ".join(names[r] for r in roots) + "]\n"
    namespace = {"np": np}
    exec(compile(source, "<cosim-statics>", "exec"), namespace)
    return namespace["f"]


# -- generic solvers ------------------------------------------------------------------------------

@dataclass
class Path:
    """Equilibria along a load path: ``load`` (n,), ``states`` (n, n_unknowns)."""

    load: np.ndarray
    states: np.ndarray
    iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, int))


def newton(residual, jacobian, y0, *, tol=1e-10, max_iter=30, scale=None):
    """Newton-Raphson with a backtracking line search on |R|: returns (y, iterations).

    ``jacobian(y)`` returns a scipy.sparse matrix; converged when max|R| <= tol (times ``scale``,
    the residual's typical size) and the last step is below tol * (1 + |y|)."""
    y = np.array(y0, dtype=float)
    scale = 1.0 if scale is None else float(scale)
    r = residual(y)
    norm = float(np.max(np.abs(r))) if r.size else 0.0
    for it in range(1, max_iter + 1):
        if not np.isfinite(norm):
            break
        deadline.check(STAGE)   # one sparse solve per iteration: a 40 x 200 lattice takes seconds
        step = _solve(jacobian(y), -r)
        t = 1.0
        while True:
            y_new = y + t * step
            r_new = residual(y_new)
            new_norm = float(np.max(np.abs(r_new))) if r_new.size else 0.0
            if new_norm <= (1.0 - 1e-4 * t) * norm or new_norm <= tol * scale or t < 1e-3:
                break
            t *= 0.5
        y, r, norm = y_new, r_new, new_norm
        size = 1.0 + float(np.max(np.abs(y), initial=0.0))
        moved = float(np.max(np.abs(t * step), initial=0.0))
        if norm <= tol * scale and moved <= 1e-8 * size:
            return y, it
        if norm <= 1e-3 * tol * scale:
            return y, it
        if moved <= 1e-13 * size and norm <= 1e-6 * scale:   # round-off bound (stiff springs): cannot improve
            return y, it
    raise StaticsError(f"Newton-Raphson did not converge (max |R| = {norm:.3g} after {max_iter} iterations)")


def _solve(matrix, rhs):
    out = spla.spsolve(sp.csc_matrix(matrix), rhs)
    if not np.all(np.isfinite(out)):
        raise StaticsError("singular stiffness matrix (an unconstrained mechanism or a limit point)")
    return out


def load_stepping(residual, jacobian, y0, loads, *, tol=1e-10, tangent=None):
    """Equilibria at each load of ``loads`` (increasing or not), each from the previous one;
    ``residual(y, lam)``, ``jacobian(y, lam) -> (J_y sparse, dR/dlam)``. With ``tangent`` the
    predictor is the first-order step y + dy/dlam dlam."""
    y = np.array(y0, dtype=float)
    states, its = [], []
    prev = None
    for lam in loads:
        if prev is not None and tangent is not False:
            jy, jl = jacobian(y, prev)
            y = y + _solve(jy, -jl) * (lam - prev)
        y, it = newton(lambda z: residual(z, lam), lambda z: jacobian(z, lam)[0], y, tol=tol)
        states.append(y.copy())
        its.append(it)
        prev = lam
    return Path(np.asarray(loads, dtype=float), np.array(states), np.array(its))


def arc_length(residual, jacobian, y0, lam0, lam_end, *, step=0.05, min_step=1e-6, max_step=0.5,
               y_scale=1.0, tol=1e-10, max_points=5000, stop=None):
    """Pseudo-arc-length continuation of R(y, lam) = 0 from (y0, lam0) until lam reaches
    ``lam_end`` (landing exactly on it) or ``stop(y, lam)`` is true.

    The arc length is measured in (y / y_scale, lam); the predictor is the unit tangent of the
    bordered system [J_y, R_lam; t^T] t' = [0; 1], the corrector Newton on [R; t^T (x - x_pred)]
    = 0, so that limit points in lam are passed. The step adapts to the corrector's iterations."""
    y = np.array(y0, dtype=float)
    lam = float(lam0)
    direction = 1.0 if lam_end >= lam0 else -1.0
    ys, lams, its = [y.copy()], [lam], [0]
    prev_t = None
    n = len(y)
    ds = step
    while len(lams) < max_points:
        deadline.check(STAGE)
        jy, jl = jacobian(y, lam)
        t = _tangent(jy, jl, prev_t, direction, y_scale)
        while True:
            x_pred = np.r_[y / y_scale, lam] + ds * t
            try:
                x, it = _corrector(residual, jacobian, x_pred, t, y_scale, n, tol)
            except StaticsError:
                ds *= 0.5
                if ds < min_step:
                    raise StaticsError(f"arc-length continuation stalled at load {lam:.6g}") from None
                continue
            break
        y_new, lam_new = x[:n] * y_scale, x[n]
        if (lam_new - lam_end) * direction > 0.0:      # overshot: land on lam_end by Newton in y
            y_land, it = newton(lambda z: residual(z, lam_end), lambda z: jacobian(z, lam_end)[0],
                                y + (y_new - y) * (lam_end - lam) / (lam_new - lam), tol=tol)
            ys.append(y_land)
            lams.append(lam_end)
            its.append(it)
            break
        prev_t = t
        y, lam = y_new, lam_new
        ys.append(y.copy())
        lams.append(lam)
        its.append(it)
        if stop is not None and stop(y, lam):
            break
        ds = min(max_step, ds * (1.5 if it <= 3 else (1.0 if it <= 6 else 0.5)))
    else:
        raise StaticsError(f"arc-length continuation used {max_points} points without reaching load {lam_end:g}")
    return Path(np.array(lams), np.array(ys), np.array(its))


def _tangent(jy, jl, prev_t, direction, y_scale):
    n = jy.shape[0]
    border = np.r_[np.zeros(n), 1.0] if prev_t is None else prev_t
    t = _solve(_bordered(jy, jl, border, y_scale), np.r_[np.zeros(n), 1.0])
    t /= np.linalg.norm(t)
    if prev_t is None:
        t *= math.copysign(1.0, t[-1] * direction)
    elif float(t @ prev_t) < 0.0:
        t = -t
    return t


def _bordered(jy, jl, border, y_scale):
    """[[J_y y_scale, R_lam], [border]] (the arc-length system in scaled unknowns)."""
    n = jy.shape[0]
    return sp.bmat([[sp.csc_matrix(jy) * y_scale, sp.csc_matrix(np.asarray(jl).reshape(-1, 1))],
                    [sp.csc_matrix(border[:n].reshape(1, -1)), sp.csc_matrix([[border[n]]])]], format="csc")


def _corrector(residual, jacobian, x_pred, t, y_scale, n, tol, max_iter=12):
    x = x_pred.copy()
    for it in range(1, max_iter + 1):
        deadline.check(STAGE)
        y, lam = x[:n] * y_scale, x[n]
        r = np.r_[residual(y, lam), t @ (x - x_pred)]
        if not np.all(np.isfinite(r)):
            break
        jy, jl = jacobian(y, lam)
        dx = _solve(_bordered(jy, jl, t, y_scale), -r)
        x = x + dx
        if float(np.max(np.abs(dx))) <= 1e-9 * (1.0 + float(np.max(np.abs(x)))):
            r = residual(x[:n] * y_scale, x[n])
            if float(np.max(np.abs(r), initial=0.0)) <= max(tol, 1e-9):
                return x, it
    raise StaticsError("corrector did not converge")


# -- the kirigami lattice -------------------------------------------------------------------------

class LatticeStatics:
    """The lattice's equilibrium equations, evaluated from the hinge expressions.

    ``stiffness`` (K_l, K_s, K_theta) and the lattice's own geometry (side, theta0); the fixed
    dofs are the supplement's U1 = V1 = U2 = 0 (``lattice.fixed_dofs``), eliminated. Unknowns are
    the free dofs; :meth:`full` puts them back into the 3 N vector (u, v, phi per square)."""

    def __init__(self, lattice, stiffness):
        problems = lattice.problems()
        if problems:
            raise ValueError("the lattice cannot be built: " + "; ".join(f"{k}: {m}" for k, m in problems))
        self.lattice = lattice
        self.stiffness = tuple(float(k) for k in stiffness)
        pairs, data = lattice.hinges
        self.dofs = lattice.hinge_dofs
        self.data = data
        h = HINGE_EXPRESSIONS
        leaves = list(h.x) + list(h.q) + list(h.stiffness) + list(h.arm)
        self._gradient = numpy_function(list(h.gradient), leaves)
        self._hessian = numpy_function(list(h.hessian), leaves)
        self._energy = numpy_function([h.energy], leaves)
        self.n_dof = lattice.n_dof
        fixed = np.zeros(self.n_dof, dtype=bool)
        fixed[list(lattice.fixed_dofs)] = True
        self.free = np.flatnonzero(~fixed)
        self._position = -np.ones(self.n_dof, dtype=np.int64)
        self._position[self.free] = np.arange(len(self.free))
        rows = np.repeat(self.dofs, 6, axis=1)          # (h, 36): row of entry (j, k) = dof j
        cols = np.tile(self.dofs, (1, 6))                # column = dof k
        self._rows, self._cols = rows.ravel(), cols.ravel()
        # steering angle and its gradient (the same expression as the DAE's output)
        dof_symbols = {}

        def dof(k):
            return dof_symbols.setdefault(k, symbol("dof", k))
        alpha = steering_angle(lattice, dof)
        keys = sorted(dof_symbols)
        self._angle_dofs = np.array(keys, dtype=np.int64)
        self._angle = numpy_function([alpha] + [derivative(alpha, dof_symbols[k]) for k in keys],
                                     [dof_symbols[k] for k in keys])
        self.loaded = np.array(lattice.loaded_squares, dtype=np.int64)

    # -- evaluation ------------------------------------------------------------------------
    def _args(self, q):
        x = q[self.dofs]
        return ([x[:, k] for k in range(6)] + [self.data[:, k] for k in range(5)] + list(self.stiffness)
                + list(self.lattice.arm))

    def energy(self, q) -> float:
        return float(np.sum(self._energy(*self._args(q))[0]))

    def internal_force(self, q) -> np.ndarray:
        """dW/dq over the full 3 N dofs (the lattice's internal forces, [SM] -F_int)."""
        g = self._gradient(*self._args(q))
        out = np.zeros(self.n_dof)
        np.add.at(out, self.dofs, np.column_stack([np.broadcast_to(v, (len(self.dofs),)) for v in g]))
        return out

    def stiffness_matrix(self, q) -> sp.csr_matrix:
        """d2W/dq2 (3 N x 3 N, scipy.sparse CSR)."""
        h = self._hessian(*self._args(q))
        vals = np.column_stack([np.broadcast_to(v, (len(self.dofs),)) for v in h]).ravel()
        return sp.csr_matrix((vals, (self._rows, self._cols)), shape=(self.n_dof, self.n_dof))

    def angle(self, q) -> tuple[float, np.ndarray]:
        """(alpha, d alpha/dq) with the gradient over the full dofs."""
        out = self._angle(*[q[k] for k in self._angle_dofs])
        grad = np.zeros(self.n_dof)
        grad[self._angle_dofs] = out[1:]
        return float(out[0]), grad

    def full(self, free_values) -> np.ndarray:
        q = np.zeros(self.n_dof)
        q[self.free] = free_values[:len(self.free)]
        return q

    def extension(self, q) -> float:
        """Mean x-displacement of the loaded squares over the reference length ([SM] Eq. 11)."""
        return float(np.mean(q[3 * self.loaded])) / self.lattice.length

    # -- loadings --------------------------------------------------------------------------
    def force_problem(self, follow: float | None = None):
        """(residual, jacobian) in (free dofs, F) for a total force F shared by the loaded
        squares: horizontal (``follow`` None, [SM] Fig. S4) or at gamma = follow * alpha to the
        end face's normal, i.e. at (1 - follow) alpha to the x axis ([SM] Fig. S5)."""
        free = self.free
        share = 1.0 / len(self.loaded)
        ux, vy = 3 * self.loaded, 3 * self.loaded + 1

        def load_vector(q):
            b = np.zeros(self.n_dof)
            if follow is None:
                b[ux] = share
                return b, None
            alpha, grad = self.angle(q)
            psi = (1.0 - follow) * alpha
            b[ux] = share * math.cos(psi)
            b[vy] = share * math.sin(psi)
            db = np.zeros(self.n_dof)
            db[ux] = -share * math.sin(psi) * (1.0 - follow)
            db[vy] = share * math.cos(psi) * (1.0 - follow)
            return b, (db, grad)

        def residual(y, force):
            q = self.full(y)
            b, _ = load_vector(q)
            return (self.internal_force(q) - force * b)[free]

        def jacobian(y, force):
            q = self.full(y)
            k = self.stiffness_matrix(q)
            b, extra = load_vector(q)
            if extra is not None:
                db, grad = extra
                k = k - force * sp.csr_matrix(np.outer(db, grad))
            return k[free][:, free], -b[free]

        return residual, jacobian

    def displacement_problem(self):
        """(residual, jacobian) in (free dofs + reaction f, end displacement delta): the loaded
        squares' mean x-displacement equals delta, f their total x-force (shared equally)."""
        free, nf = self.free, len(self.free)
        ux = self._position[3 * self.loaded]
        share = 1.0 / len(self.loaded)

        def residual(y, delta):
            q = self.full(y)
            r = self.internal_force(q)[free]
            r[ux] -= share * y[nf]
            return np.r_[r, share * np.sum(y[ux]) - delta]

        def jacobian(y, delta):
            q = self.full(y)
            k = self.stiffness_matrix(q)[free][:, free]
            border = sp.csr_matrix((np.full(len(ux), -share), (ux, np.zeros(len(ux), int))), shape=(nf, 1))
            a = sp.bmat([[k, border], [border.T * -1.0, None]], format="csr")
            dl = np.zeros(nf + 1)
            dl[nf] = -1.0
            return a, dl

        return residual, jacobian

    def stretch_path(self, extensions):
        """Equilibria under prescribed extension eps (end displacement eps L): returns
        (force [K_l-units], alpha [rad], states (n, 3N)) at each of ``extensions`` (from 0)."""
        residual, jacobian = self.displacement_problem()
        deltas = np.asarray(extensions, dtype=float) * self.lattice.length
        path = load_stepping(residual, jacobian, np.zeros(len(self.free) + 1), deltas)
        nf = len(self.free)
        deadline.check(STAGE)
        states = np.array([self.full(y) for y in path.states])
        return path.states[:, nf], np.array([self.angle(q)[0] for q in states]), states

    def tangent(self, q, force):
        """d(q, f)/d eps at an equilibrium of the displacement problem (q full, f the reaction)."""
        residual, jacobian = self.displacement_problem()
        y = np.r_[q[self.free], force]
        a, _ = jacobian(y, 0.0)
        rhs = np.zeros(len(y))
        rhs[-1] = self.lattice.length
        w = _solve(a, rhs)
        return self.full(w), float(w[-1])

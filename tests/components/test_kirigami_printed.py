"""The lattice as the supplement prints it: [SM] Eqs. 1-6 solved independently of components/kirigami.py.

The printed discrete model is written here bond by bond in its own variables (U, V and the alternating
rotation theta of each square, normalised by the spacing a and K_l: Eqs. 4-6), with the corrections of
components/kirigami.py's docstring (the sign of cos(theta_(n+1,m) + theta0) in the longitudinal moment,
no stray L, U, V throughout). An interior square's equations are the sum over its four bonds, which is
checked against the printed interior form; a square on an edge keeps the bonds it has. The equilibrium
is solved by scipy's least squares (no energy, no symbolic derivative, no Lattice.hinges), and its
steering angle and small-load stiffness are compared with cosim/robot/statics.py's default (printed)
lattice; the mirrored pattern is the other chirality and must differ.
"""

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from cosim.components.kirigami import Constraint, Lattice
from cosim.robot.statics import LatticeStatics, arc_length

TH0 = math.pi / 4
C = 2 * math.cos(TH0)               # the hinge arm is a / C
BONDS = ((1, 0), (-1, 0), (0, 1), (0, -1))


def printed_forces(z, n_w, n_l, k1, k2, stiffened=frozenset()):
    """Eqs. 4-6: (f_U, f_V, M_theta) on every square (n_l, n_w, 3) at z = (U, V, theta) (n_l, n_w, 3)."""
    out = np.zeros_like(z)
    for n in range(n_l):
        for m in range(n_w):
            p = 1 if (n + m) % 2 == 0 else -1          # the printed (-1)^(n+m)
            ua, va, ta = z[n, m]
            ca, sa = math.cos(ta + TH0), math.sin(ta + TH0)
            for ex, ey in BONDS:
                nb, mb = n + ex, m + ey
                if not (0 <= nb < n_l and 0 <= mb < n_w):
                    continue
                ub, vb, tb = z[nb, mb]
                cb, sb = math.cos(tb + TH0), math.sin(tb + TH0)
                du, dv = ub - ua, vb - va
                stretch = ex * du + ey * dv - (ca + cb - 2 * math.cos(TH0)) / C
                shear = ex * dv - ey * du - p * (sb - sa) / C
                c = 1000.0 if frozenset(((n, m), (nb, mb))) in stiffened else 1.0
                out[n, m, 0] += stretch * ex - k1 * shear * ey
                out[n, m, 1] += stretch * ey + k1 * shear * ex
                out[n, m, 2] += -stretch * sa / C - p * k1 * shear * ca / C - c * k2 * (ta + tb)
    return out


def printed_interior(z, n, m, k1, k2):
    """Eqs. 4-6 as printed for an interior square (the four-neighbour form, corrected as above)."""
    p = 1 if (n + m) % 2 == 0 else -1
    U, V, T = (lambda i, j, k=k: z[i, j, k] for k in range(3))
    c = lambda i, j: math.cos(T(i, j) + TH0)  # noqa: E731
    s = lambda i, j: math.sin(T(i, j) + TH0)  # noqa: E731
    fu = ((U(n - 1, m) + U(n + 1, m) - 2 * U(n, m)) + k1 * (U(n, m - 1) + U(n, m + 1) - 2 * U(n, m))
          + (c(n - 1, m) - c(n + 1, m)) / C + p * k1 / C * (s(n, m + 1) - s(n, m - 1)))
    fv = (k1 * (V(n - 1, m) + V(n + 1, m) - 2 * V(n, m)) + (V(n, m - 1) + V(n, m + 1) - 2 * V(n, m))
          + (c(n, m - 1) - c(n, m + 1)) / C + p * k1 / C * (-s(n + 1, m) + s(n - 1, m)))
    mt = (-k2 * (T(n - 1, m) + T(n + 1, m) + T(n, m + 1) + T(n, m - 1) + 4 * T(n, m))
          - s(n, m) / C * (U(n + 1, m) + V(n, m + 1) - U(n - 1, m) - V(n, m - 1))
          - s(n, m) / C ** 2 * (-c(n + 1, m) - c(n - 1, m) - c(n, m + 1) - c(n, m - 1) - 4 * c(n, m)
                                + 8 * math.cos(TH0))
          + p * k1 / C * math.cos(T(n, m) + TH0) * (U(n, m + 1) - U(n, m - 1) + V(n - 1, m) - V(n + 1, m))
          + k1 / C ** 2 * math.cos(T(n, m) + TH0) * (s(n + 1, m) + s(n, m + 1) - 4 * s(n, m)
                                                      + s(n - 1, m) + s(n, m - 1)))
    return fu, fv, mt


def test_the_bond_sum_is_the_printed_interior_form():
    z = 0.1 * np.random.default_rng(7).standard_normal((6, 4, 3))
    f = printed_forces(z, 4, 6, 0.2, 0.02)
    for n, m in [(1, 1), (2, 2), (3, 1), (4, 2)]:
        np.testing.assert_allclose(f[n, m], printed_interior(z, n, m, 0.2, 0.02), rtol=0, atol=1e-14)


class PrintedLattice:
    """The supplement's 4 x N_L problem in the printed variables: U1 = V1 = U2 = 0 on the first column's
    middle squares, a force F shared by the last column's middle squares at (1 - lambda) alpha to the x
    axis (lambda None: horizontal), alpha the last column's normal (bottom to top square)."""

    def __init__(self, n_w, n_l, k1, k2, constrained=()):
        self.n_w, self.n_l, self.k1, self.k2 = n_w, n_l, k1, k2
        self.stiffened = frozenset(frozenset((a, b)) for a, b in zip(constrained, constrained[1:]))
        mid = (n_w // 2 - 1, n_w // 2)
        self.fixed = {(0, mid[0], 0), (0, mid[0], 1), (0, mid[1], 0)}
        self.loaded = [(n_l - 1, m) for m in mid]
        self.mask = np.ones((n_l, n_w, 3), dtype=bool)
        for k in self.fixed:
            self.mask[k] = False

    def state(self, x):
        z = np.zeros((self.n_l, self.n_w, 3))
        z[self.mask] = x
        return z

    def alpha(self, z):
        n = self.n_l - 1
        xb, yb = n + z[n, 0, 0], z[n, 0, 1]
        xt, yt = n + z[n, -1, 0], self.n_w - 1 + z[n, -1, 1]
        return math.atan((xb - xt) / (yt - yb))

    def residual(self, x, force, follow):
        z = self.state(x)
        r = printed_forces(z, self.n_w, self.n_l, self.k1, self.k2, self.stiffened)
        psi = 0.0 if follow is None else (1.0 - follow) * self.alpha(z)
        for n, m in self.loaded:
            r[n, m, 0] += 0.5 * force * math.cos(psi)
            r[n, m, 1] += 0.5 * force * math.sin(psi)
        return r[self.mask]

    def solve(self, forces, follow=None):
        x = np.zeros(int(self.mask.sum()))
        for force in forces:
            sol = least_squares(self.residual, x, args=(force, follow), xtol=1e-15, ftol=1e-15, gtol=1e-15)
            assert np.max(np.abs(sol.fun)) < 1e-11
            x = sol.x
        return self.state(x)


def _project(chirality, k1, k2, force, follow=None, constrained=True):
    constraints = (Constraint("right", 6, 2),) if constrained else ()
    lat = Lattice(4, 14, constraints=constraints, chirality=chirality, hinge_law="springs")
    st = LatticeStatics(lat, (1.0, k1, k2))
    residual, jacobian = st.force_problem(follow=follow)
    path = arc_length(residual, jacobian, np.zeros(len(st.free)), 0.0, force, step=0.01, max_step=0.05,
                      y_scale=lat.length)
    q = st.full(path.states[-1])
    return st.angle(q)[0], st.extension(q), q


def test_printed_steering_angle_is_the_independent_solve_of_eqs_1_to_6():
    # the baseline of [SM] Fig. S5: K1 = 0.2, K2 = 0.02, lambda = 0.1, two constrained squares at the
    # centre of the bottom row (columns 6, 7), a small load F = 0.02 K_l a
    k1, k2, lam, force = 0.2, 0.02, 0.1, 0.02
    model = PrintedLattice(4, 14, k1, k2, constrained=((6, 0), (7, 0)))
    z = model.solve(np.linspace(0.005, force, 4), follow=lam)
    alpha_printed = model.alpha(z)
    alpha, _, q = _project("printed", k1, k2, force, follow=lam)
    assert alpha == pytest.approx(alpha_printed, rel=1e-7, abs=1e-12)
    # the same state: u, v as printed and theta = s phi with s = -(-1)^(n+m)
    lat = Lattice(4, 14)
    for n, m in [(3, 0), (7, 1), (13, 3)]:
        k = lat.index(n, m)
        s = -1 if (n + m) % 2 == 0 else 1
        np.testing.assert_allclose([q[3 * k], q[3 * k + 1], s * q[3 * k + 2]], z[n, m], rtol=0, atol=1e-9)
    # the mirrored pattern turns by about half as much (the finite strip is not mirror-symmetric)
    alpha_mirrored = _project("mirrored", k1, k2, force, follow=lam)[0]
    assert alpha_printed < 0.0 and 1.6 < alpha_printed / alpha_mirrored < 2.6


def test_small_load_stiffness_is_the_linearisation_of_the_printed_equations():
    # an independent numerical linearisation: central differences of Eqs. 4-6 at the rest state, solved
    # for a unit horizontal force; against the extension per force of the project's nonlinear solve at
    # a force small enough (1e-5 K_l a) that the quadratic terms are 1e-5 of the linear ones
    k1, k2 = 0.2, 0.02
    model = PrintedLattice(4, 14, k1, k2)
    n = int(model.mask.sum())
    h = 1e-6
    jac = np.column_stack([(model.residual(h * e, 0.0, None) - model.residual(-h * e, 0.0, None)) / (2 * h)
                           for e in np.eye(n)])
    load = model.residual(np.zeros(n), 1.0, None)           # the unit force's column
    z = model.state(np.linalg.solve(jac, -load))
    compliance = np.mean([z[k][0] for k in model.loaded]) / 13.0      # extension per unit force
    force = 1e-5
    _, extension, _ = _project("printed", k1, k2, force, constrained=False)
    assert extension / force == pytest.approx(compliance, rel=1e-4)
    assert compliance > 0


def test_the_two_chiralities_are_one_lattice_reflected_in_a_diagonal():
    # transposing a printed N_w x N_L lattice (n <-> m, u <-> v, phi -> -phi) gives a mirrored N_L x N_w one:
    # the same energy and the transposed forces at any state
    rng = np.random.default_rng(11)
    a, b = Lattice(4, 6), Lattice(6, 4, chirality="mirrored")       # (the ligament law: reflected alike)
    sa, sb = LatticeStatics(a, (1.0, 0.3, 0.05)), LatticeStatics(b, (1.0, 0.3, 0.05))
    q = 0.1 * rng.standard_normal(a.n_dof)
    t = np.zeros(b.n_dof)
    for n in range(a.n_length):
        for m in range(a.n_width):
            i, j = a.index(n, m), b.index(m, n)
            t[3 * j], t[3 * j + 1], t[3 * j + 2] = q[3 * i + 1], q[3 * i], -q[3 * i + 2]
    assert sb.energy(t) == pytest.approx(sa.energy(q), rel=1e-13)
    fa, fb = sa.internal_force(q), sb.internal_force(t)
    for n in range(a.n_length):
        for m in range(a.n_width):
            i, j = a.index(n, m), b.index(m, n)
            np.testing.assert_allclose(fb[3 * j:3 * j + 3], [fa[3 * i + 1], fa[3 * i], -fa[3 * i + 2]], atol=1e-13)
    # and the same transposition of a printed lattice is not the printed one (the patterns differ)
    c = LatticeStatics(Lattice(6, 4), (1.0, 0.3, 0.05))
    assert abs(c.energy(t) - sa.energy(q)) > 1e-4 * sa.energy(q)


@pytest.mark.parametrize("chirality", ["printed", "mirrored"])
def test_a_constraint_on_the_other_edge_steers_the_other_way(chirality):
    # for an even width the reflection about the middle line keeps each pattern: alpha changes sign only.
    # A horizontal dead load: its vertical reaction is zero, so that U1 = V1 = U2 = 0 and its reflection
    # U1 = U2 = V2 = 0 hold the lattice alike (a follower load's vertical reaction would enter at V1 or V2)
    lat_r = Lattice(4, 10, constraints=(Constraint("right", 4, 2),), chirality=chirality, hinge_law="springs")
    lat_l = Lattice(4, 10, constraints=(Constraint("left", 4, 2),), chirality=chirality, hinge_law="springs")
    out = []
    for lat in (lat_r, lat_l):
        st = LatticeStatics(lat, (1.0, 0.2, 0.02))
        residual, jacobian = st.force_problem()
        path = arc_length(residual, jacobian, np.zeros(len(st.free)), 0.0, 0.03, step=0.01, max_step=0.05,
                          y_scale=lat.length)
        out.append(st.angle(st.full(path.states[-1]))[0])
    assert out[0] < -1e-3 and out[1] == pytest.approx(-out[0], rel=1e-9)


def test_a_bad_chirality_is_named():
    problems = Lattice(4, 14, chirality="left").problems()
    assert [k for k, _ in problems] == ["chirality"] and "'left'" in problems[0][1]
    with pytest.raises(ValueError, match="chirality"):
        LatticeStatics(Lattice(4, 14, chirality="left"), (1.0, 0.2, 0.02))

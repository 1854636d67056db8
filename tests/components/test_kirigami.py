"""The rotating-squares lattice (components/kirigami.py), its statics (cosim/robot/statics.py) and the
annular-sector bending (components/bending.py).

The lattice's forces are the gradient of the one hinge energy and its stiffness the gradient of
the forces (finite differences); they equal the supplement's printed Eqs. 4-6 with the
corrections the module docstring lists; the parametric trends of [SM] Figs. S4 and S5 hold; the
continuation passes a limit point; the sector formula is the supplement's when fully constrained.
"""

import math

import numpy as np
import pytest

from cosim.components import bending
from cosim.components.kirigami import Constraint, Lattice
from cosim.robot.statics import LatticeStatics, arc_length, load_stepping, newton, numpy_function


def _statics(n_width=4, n_length=5, theta0=math.pi / 4, k=(1.0, 0.2, 0.02), constraints=(), chirality="printed"):
    # the supplement's discrete model (linear hinge springs), whose equations and trends these tests check
    lattice = Lattice(n_width, n_length, theta0=theta0, constraints=constraints, chirality=chirality,
                      hinge_law="springs")
    return lattice, LatticeStatics(lattice, k)


@pytest.mark.parametrize("theta0", [math.pi / 4, math.radians(42.5)])
def test_forces_are_the_gradient_of_the_hinge_energy(theta0):
    lattice, st = _statics(theta0=theta0, constraints=(Constraint("left", 1, 3),))
    q = 0.08 * np.random.default_rng(1).standard_normal(lattice.n_dof)
    h = 1e-6
    fd = np.array([(st.energy(q + h * e) - st.energy(q - h * e)) / (2 * h) for e in np.eye(lattice.n_dof)])
    np.testing.assert_allclose(st.internal_force(q), fd, rtol=0, atol=1e-8)


def test_stiffness_is_the_derivative_of_the_forces_and_symmetric():
    lattice, st = _statics(constraints=(Constraint("right", 0, 2),))
    q = 0.08 * np.random.default_rng(2).standard_normal(lattice.n_dof)
    h = 1e-6
    k = st.stiffness_matrix(q).toarray()
    fd = np.array([(st.internal_force(q + h * e) - st.internal_force(q - h * e)) / (2 * h)
                   for e in np.eye(lattice.n_dof)]).T
    np.testing.assert_allclose(k, fd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(k, k.T, rtol=0, atol=1e-14)


def test_constraint_stiffens_only_its_inner_hinges():
    lattice = Lattice(4, 6, constraints=(Constraint("right", 2, 3),))
    pairs, data = lattice.hinges
    stiff = {tuple(p) for p, d in zip(pairs, data) if d[3] != 1.0}
    assert stiff == {(lattice.index(2, 0), lattice.index(3, 0)), (lattice.index(3, 0), lattice.index(4, 0))}
    assert set(data[:, 3]) == {1.0, 1000.0}


def _printed(st, lattice, q, n, m, k1, k2):
    """[SM] Eqs. 4-6 as printed, with the module docstring's corrections (alternating theta = s phi,
    -cos(theta_(n+1,m) + theta0) in the longitudinal bracket, no stray L, U, V in every term) and the
    shear sign -s: (-1)^(n+m) as printed for the printed chirality, -(-1)^(n+m) for the mirrored one;
    theta0 = pi/4 so that the spacing a is the side."""
    th0 = lattice.theta0
    first = -1 if lattice.chirality == "printed" else 1
    sgn = lambda i, j: first if (i + j) % 2 == 0 else -first  # noqa: E731
    U = lambda i, j: q[3 * lattice.index(i, j)]  # noqa: E731
    V = lambda i, j: q[3 * lattice.index(i, j) + 1]  # noqa: E731
    T = lambda i, j: sgn(i, j) * q[3 * lattice.index(i, j) + 2]  # noqa: E731
    c = lambda i, j: math.cos(T(i, j) + th0)  # noqa: E731
    s_ = lambda i, j: math.sin(T(i, j) + th0)  # noqa: E731
    C = 2 * math.cos(th0)
    s = -sgn(n, m)
    fu = ((U(n - 1, m) + U(n + 1, m) - 2 * U(n, m)) + k1 * (U(n, m - 1) + U(n, m + 1) - 2 * U(n, m))
          + (c(n - 1, m) - c(n + 1, m)) / C + s * k1 / C * (s_(n, m + 1) - s_(n, m - 1)))
    fv = (k1 * (V(n - 1, m) + V(n + 1, m) - 2 * V(n, m)) + (V(n, m - 1) + V(n, m + 1) - 2 * V(n, m))
          + (c(n, m - 1) - c(n, m + 1)) / C + s * k1 / C * (-s_(n + 1, m) + s_(n - 1, m)))
    mt = (-k2 * (T(n - 1, m) + T(n + 1, m) + T(n, m + 1) + T(n, m - 1) + 4 * T(n, m))
          - s_(n, m) / C * (U(n + 1, m) + V(n, m + 1) - U(n - 1, m) - V(n, m - 1))
          - s_(n, m) / C ** 2 * (-c(n + 1, m) - c(n - 1, m) - c(n, m + 1) - c(n, m - 1) - 4 * c(n, m)
                                 + 8 * math.cos(th0))
          + s * k1 / C * math.cos(T(n, m) + th0) * (U(n, m + 1) - U(n, m - 1) + V(n - 1, m) - V(n + 1, m))
          + k1 / C ** 2 * math.cos(T(n, m) + th0) * (s_(n + 1, m) + s_(n, m + 1) - 4 * s_(n, m)
                                                      + s_(n - 1, m) + s_(n, m - 1)))
    return fu, fv, mt


@pytest.mark.parametrize("chirality", ["printed", "mirrored"])
def test_energy_gradient_equals_the_corrected_printed_equations_term_by_term(chirality):
    k1, k2 = 0.2, 0.02
    lattice, st = _statics(n_width=4, n_length=6, k=(1.0, k1, k2), chirality=chirality)
    q = 0.1 * np.random.default_rng(3).standard_normal(lattice.n_dof)
    force = -st.internal_force(q)          # [SM] F_int = -dW/dq (normalised: K_l = 1, a = 1)
    for n, m in [(1, 1), (2, 1), (3, 2), (4, 2)]:
        k = lattice.index(n, m)
        sign = (-1 if chirality == "printed" else 1) * (1 if (n + m) % 2 == 0 else -1)
        printed = _printed(st, lattice, q, n, m, k1, k2)
        np.testing.assert_allclose(printed, (force[3 * k], force[3 * k + 1], sign * force[3 * k + 2]),
                                   rtol=0, atol=1e-13)


def test_printed_sign_of_the_longitudinal_bracket_is_a_typo():
    # as printed (+cos(theta_(n+1,m) + theta0)) the moment differs from the energy's at a generic state
    lattice, st = _statics(n_width=4, n_length=6, k=(1.0, 0.0, 0.0))
    q = 0.1 * np.random.default_rng(4).standard_normal(lattice.n_dof)
    n, m = 2, 1
    k = lattice.index(n, m)
    sign = -1 if (n + m) % 2 == 0 else 1          # the printed pattern's corner sign
    th0, C = lattice.theta0, 2 * math.cos(lattice.theta0)
    theta_next = (-sign) * q[3 * lattice.index(n + 1, m) + 2]
    theta = sign * q[3 * k + 2]
    fixed = _printed(st, lattice, q, n, m, 0.0, 0.0)[2]
    as_printed = fixed - math.sin(theta + th0) / C ** 2 * 2 * math.cos(theta_next + th0)
    moment = sign * -st.internal_force(q)[3 * k + 2]
    assert abs(fixed - moment) < 1e-13 and abs(as_printed - moment) > 1e-2


def test_numpy_function_matches_scalar_evaluation():
    from cosim.core.expr import cos, evaluate, symbol, where
    x, y = symbol("a", 0), symbol("a", 1)
    e = where(x > 0.5, cos(x) * y, x / (1.0 + y * y))
    f = numpy_function([e], [x, y])
    xs, ys = np.linspace(0, 1, 7), np.linspace(-1, 2, 7)
    expect = [evaluate(e, {("a", 0): a, ("a", 1): b}) for a, b in zip(xs, ys)]
    np.testing.assert_allclose(f(xs, ys)[0], expect, rtol=1e-15)


def _extension_at(k1, k2, force):
    lattice, st = _statics(n_width=4, n_length=14, k=(1.0, k1, k2))
    residual, jacobian = st.force_problem()
    path = arc_length(residual, jacobian, np.zeros(len(st.free)), 0.0, force, step=0.05, max_step=0.2,
                      y_scale=lattice.length)
    return st.extension(st.full(path.states[-1]))


def test_fig_s4_extension_grows_as_k2_falls_and_barely_with_k1():
    # [SM] Fig. S4: 4 x 14, theta0 = pi/4, U1 = V1 = U2 = 0, force on the last column's middle squares
    by_k2 = [_extension_at(0.2, k2, 0.1) for k2 in (0.01, 0.02, 0.03, 0.05)]
    assert all(a > b for a, b in zip(by_k2, by_k2[1:]))
    by_k1 = [_extension_at(k1, 0.02, 0.1) for k1 in (0.1, 0.2, 0.5)]
    spread_k1 = (max(by_k1) - min(by_k1)) / np.mean(by_k1)
    spread_k2 = (max(by_k2) - min(by_k2)) / np.mean(by_k2)
    assert spread_k1 < 0.05 < 0.5 < spread_k2


def _steering_at(k1, k2, follow, force=0.06):
    lattice, st = _statics(n_width=4, n_length=14, k=(1.0, k1, k2), constraints=(Constraint("right", 6, 2),))
    residual, jacobian = st.force_problem(follow=follow)
    path = arc_length(residual, jacobian, np.zeros(len(st.free)), 0.0, force, step=0.05, max_step=0.2,
                      y_scale=lattice.length)
    return st.angle(st.full(path.states[-1]))[0]


@pytest.mark.slow
def test_fig_s5_steering_grows_as_k2_and_gamma_fall():
    # two constrained squares at the centre of the bottom (right) row: the body turns right (alpha < 0)
    by_k2 = [abs(_steering_at(0.2, k2, 0.1)) for k2 in (0.01, 0.02, 0.05)]
    by_gamma = [abs(_steering_at(0.2, 0.02, lam)) for lam in (0.0, 0.1, 0.5, 1.0)]
    assert _steering_at(0.2, 0.02, 0.1) < 0.0
    assert all(a > b for a, b in zip(by_k2, by_k2[1:]))
    assert all(a > b for a, b in zip(by_gamma, by_gamma[1:]))


def test_arc_length_passes_the_limit_point_of_a_follower_force():
    # a pure follower force (lambda = 0) curls the constrained lattice: the force passes a maximum (the
    # mirrored pattern, whose peak comes before 45 deg of steering; the printed one steers past it first)
    lattice, st = _statics(n_width=4, n_length=14, k=(1.0, 0.2, 0.02), constraints=(Constraint("right", 6, 2),),
                           chirality="mirrored")
    residual, jacobian = st.force_problem(follow=0.0)
    path = arc_length(residual, jacobian, np.zeros(len(st.free)), 0.0, 1.0, step=0.05, max_step=0.2,
                      y_scale=lattice.length, stop=lambda y, lam: st.angle(st.full(y))[0] < -math.radians(45))
    peak = int(np.argmax(path.load))
    assert 0 < peak < len(path.load) - 2 and path.load[-1] < 0.95 * path.load[peak]
    for y, lam in zip(path.states, path.load):       # every point is an equilibrium
        assert np.max(np.abs(residual(y, lam))) < 1e-9


def test_load_stepping_and_newton_agree_with_displacement_control():
    lattice, st = _statics(n_width=4, n_length=6, k=(1.0, 0.2, 0.02))
    force, alpha, states = st.stretch_path([0.0, 0.1, 0.2])
    residual, jacobian = st.force_problem()
    path = load_stepping(residual, jacobian, np.zeros(len(st.free)), [0.0, force[1], force[2]])
    for k in (1, 2):
        np.testing.assert_allclose(st.full(path.states[k]), states[k], atol=1e-9)
    assert abs(st.extension(states[2]) - 0.2) < 1e-12
    np.testing.assert_allclose(alpha, 0.0, atol=1e-12)     # symmetric lattice: no steering
    y, _ = newton(lambda z: residual(z, force[2]), lambda z: jacobian(z, force[2])[0], path.states[1])
    np.testing.assert_allclose(st.full(y), states[2], atol=1e-9)


def test_annular_sector_is_the_supplements_formula_when_fully_constrained():
    for n_d, n_w in ((2, 4), (3, 4), (4, 4), (5, 6)):
        for lam in (1.0, 1.05, 1.19, 1.27, 1.356):
            exact = (n_d - 1) / (n_w - 1) * (1 - 1 / lam)
            assert bending.sector_bending(lam, 1.0, n_d, n_w) == pytest.approx(exact, rel=1e-15, abs=1e-16)
    # docs/facts.md Gaps 7: alpha at the critical strain 27 % for N_d = 2..5 on N_w = 4
    got = [math.degrees(bending.sector_bending(1.27, 1.0, n, 4)) for n in (2, 3, 4, 5)]
    np.testing.assert_allclose(got, [4.1, 8.1, 12.2, 16.2], atol=0.06)
    # a partial constraint bends less, none at lambda_loc = lambda
    assert 0 < bending.sector_bending(1.2, 1.1, 4, 4) < bending.sector_bending(1.2, 1.0, 4, 4)
    assert bending.sector_bending(1.2, 1.2, 4, 4) == 0.0


def test_rotating_squares_kinematics():
    # docs/facts.md Gaps 1: p0 = 1.043 a, max strain 35.6 %, 27 % at phi ~ 49 deg, 12.5 % at ~ 22 deg
    assert bending.pitch(math.radians(5), 1.0) == pytest.approx(1.043, abs=5e-4)
    assert bending.max_stretch() == pytest.approx(1.356, abs=5e-4)
    assert math.degrees(bending.opening(1.27)) == pytest.approx(49, abs=1.0)
    assert math.degrees(bending.opening(1.125)) == pytest.approx(22, abs=1.0)
    for phi in np.linspace(0.1, 1.5, 8):
        assert bending.opening(bending.stretch(phi)) == pytest.approx(phi, abs=1e-12)
    # the lattice's moulded spacing is that pitch
    assert Lattice(4, 4, theta0=math.pi / 4 - math.radians(2.5)).spacing == pytest.approx(bending.pitch(math.radians(5), 1.0))


@pytest.mark.parametrize("kwargs, key", [({"n_width": 3}, "n_width"), ({"n_length": 1}, "n_length"),
                                         ({"theta0": 1.0}, "theta0"),
                                         ({"constraints": (Constraint("top", 0, 2),)}, "constraint_side"),
                                         ({"constraints": (Constraint("left", 12, 4),)}, "constraint_first"),
                                         ({"constraints": (Constraint("left", 0, 1),)}, "constraint_count")])
def test_bad_lattices_are_named(kwargs, key):
    args = {"n_width": 4, "n_length": 14, **kwargs}
    problems = Lattice(**args).problems()
    assert [k for k, _ in problems] == [key]

r"""The kirigami body as a lattice of rigid rotating squares ([SM] "Discrete model", Fig. S3).

N_w x N_L rigid squares (rows m = 0..N_w-1 across the body, bottom = right side; columns
n = 0..N_L-1 along it, rear to front), each with a displacement (u, v) of its centre and an
absolute rotation phi (counter-clockwise). Neighbours are joined at a corner by a hinge with a
longitudinal spring K_l (along the bond), a shear spring K_s (across it) and a torsional spring
K_theta ([SM] Eq. 9: K_l = E A/L_h, K_s = 3 E I/L_h^3, K_theta = E I/L_h, A = b h, I = b h^3/12).

Geometry. Square (n, m) has the corner sign s; its hinge for the bond direction beta (0, 90,
180, 270 degrees) sits at the corner at angle beta + s theta0 from its centre, at the half
diagonal d. The chirality (:data:`CHIRALITIES`) fixes s: ``"printed"`` (the default) is the pattern
the supplement's Eqs. 1-6 describe, s = -(-1)^(n+m) (square (0, 0) has its right-bond corner below the
bond); ``"mirrored"`` is its mirror image, s = +(-1)^(n+m). The two are one lattice reflected in a
diagonal (a printed N_w x N_L lattice transposed is a mirrored N_L x N_w one, tested), or shifted by
one square, so in the bulk they are the same material; on a finite strip loaded on its two middle rows
the squares at its edges differ, and so do the steering and the extension (docs/robot.md "The lattice"). The centre spacing is therefore 2 d cos(theta0): theta0 = pi/4 is the closed lattice
of the supplement's parametric study (spacing = side a), theta0 = pi/4 - phi0/2 a lattice moulded
open by phi0 between neighbours (docs/facts.md Gaps 1: phi0 = 5 deg gives theta0 = 42.5 deg, spacing
p(phi0) = a (cos phi0/2 + sin phi0/2) = 1.043 a, fully open sqrt(2) a, strain 35.6 %).

One hinge's energy, written once (:func:`hinge_energy`), with the hinge points' mismatch
Delta = (u_B - u_A) + (R(phi_B) - I) r_B - (R(phi_A) - I) r_A (r the reference arms; the points
coincide in the moulded state, where every spring is slack):

    W = 1/2 K_l (Delta . e)^2 + 1/2 K_s (Delta . e_perp)^2 + 1/2 c K_theta (phi_B - phi_A)^2
        + lock 1/2 (S - 1) c K_theta rho(o - o_lim),

c = 1, or S = 1000 for a hinge inside a rigid constraint ([SM] "Mechanical constraint-driven
steering"). The last term is the ligament law (``hinge_law="ligament"``, the body's default; the
supplement's springs have lock = 0): the hinge's opening o = s_A (phi_B - phi_A) beyond the moulded
state bends the ligament of thickness h and length L_h to an outer-fibre strain h o/(2 L_h); past
o_lim = 2 e* L_h/h = e* sqrt(K_l/K_s) (e* = :data:`LIGAMENT_STRAIN`) the ligament no longer rotates as
a hinge, and its torsion stiffens by S, the factor the supplement gives a hinge that cannot turn.
rho(x) = x^3/(x + w) for x > 0 and 0 below (w = :data:`LOCK_WIDTH`: C2, rho -> x^2 - w x). The
limit is written with K_s/K_l = h^2/(4 L_h^2), so that the DAE's kernels and the normalised tables
need no other parameter. Forces and moments are its symbolic gradient, the stiffness its Hessian, both by
:func:`cosim.core.expr.derivative` (:data:`HINGE_EXPRESSIONS`); :func:`hinge_kernel` makes the DAE's
element kernel from them: the hinge's forces, and its Hessian times a tangent vector (the rows of
d q/d(load), for exact rates in the DAE).

Comparison with the printed equations ([SM] Eqs. 1-6), checked term by term in
tests/components/test_kirigami.py (the printed forms, with the corrections below, equal this gradient to
rounding at random states):

* Convention. The printed theta is the *alternating* rotation, theta = (-1)^(n+m) phi (every
  square's arm then makes the angle theta0 + theta with its bonds; theta = s phi), u, v are displacements and
  a is the centre spacing; the hinge arm is a/(2 cos theta0). With that reading the printed
  longitudinal and torsional terms follow from W exactly; in the absolute phi the torsion would
  be a Laplacian -K_theta(sum phi_nb - 4 phi).
* "+4 theta_(n,m)" in Eqs. 3 and 6 is therefore *correct* (relative rotation across a hinge is
  theta_A + theta_B in the alternating variables); it would be -4 theta only for absolute
  rotations, and it is not a typo in the convention the rest of Eqs. 1-3 uses.
* The stray "L" before cos(theta_(n-1,m) + theta0) in Eq. 6 is a typo (Eq. 3 has none).
* Eq. 6 switches from U, V to lower-case u, v in its shear term (a typo: U, V = u/a, v/a).
* The bracket of the longitudinal moment in Eqs. 3/6 is printed
  [cos_(n+1) - cos_(n-1) - cos_(m+1) - cos_(m-1) - 4 cos + 8 cos theta0]; the energy gives
  [-cos_(n+1) - cos_(n-1) - cos_(m+1) - cos_(m-1) - 4 cos + 8 cos theta0] (all four neighbours
  with the same sign, as in the shear bracket): the sign of the cos_(n+1) term is a typo.
* The (-1)^(n+m) of the shear terms (Eqs. 1, 2 and the shear moment of 3, 4-6) is -s: it fixes the
  chirality (square (0, 0) with its right-bond corner below the bond, ``chirality="printed"``). The
  ``"mirrored"`` pattern carries +s there instead; the tests compare both, and find every other term
  as printed, and the printed steering angle with an independent solve of Eqs. 1-6.
* Normalisation: in Eqs. 4-6 a is the centre spacing (K2 = K_theta/(K_l a^2)); it equals the
  square's side only for the closed lattice theta0 = pi/4 used in the parametric study.
* Eq. 11 names l the original and L the deformed length but writes (l - L)/L: the extension is
  (L_deformed - L_original)/L_original.

Units: SI in the DAE (K_l in N/m, K_theta in N m); the parametric study uses the normalised form
(lengths / a, forces / (K_l a), moments / (K_l a^2)): K_l = 1, K_s = K1, K_theta = K2 ([SM] Eq. 10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cosim.core.component import ElementKernel
from cosim.core.expr import atan, cos, derivative, power, sin, sqrt, substitute, symbol, where

#: local variables of one hinge: square A's (u, v, phi), then square B's
HINGE_VARIABLES = ("u_a", "v_a", "phi_a", "u_b", "v_b", "phi_b")
#: per-hinge data: bond direction (e_x, e_y), sign s of square A, torsion multiplier c, rotation lock (1: the
#: ligament law's finite opening, 0: the supplement's linear springs)
HINGE_PARAMETERS = ("e_x", "e_y", "sign_a", "torsion_factor", "lock")
#: torsional stiffening of a hinge inside a rigid constraint ([SM] "Mechanical constraint-driven steering")
CONSTRAINT_STIFFENING = 1000.0
#: the corner patterns: the printed equations' (s = -(-1)^(n+m)) and its mirror image (s = +(-1)^(n+m))
CHIRALITIES = ("printed", "mirrored")
#: the hinge laws: ``"ligament"`` (the body's: a hinge opens by at most o_lim = 2 LIGAMENT_STRAIN L_h/h, then
#: locks) and ``"springs"`` (the supplement's discrete model, Eqs. 1-6: linear springs at any rotation)
HINGE_LAWS = ("ligament", "springs")
#: the outer-fibre strain e* = h o/(2 L_h) at which a bent ligament stops acting as a hinge (calibrated once:
#: the 27 % critical strain of the 1.0 mm hinges, [SM] Fig. S10A; the 1.7 mm hinges' 12.5 % is then a
#: prediction, docs/robot.md "The lattice")
LIGAMENT_STRAIN = 0.368
#: the opening [rad] over which the lock's stiffness sets in (C2: rho(x) = x^3/(x + w) beyond the limit)
LOCK_WIDTH = 0.1


def hinge_energy(x, q, stiffness, arm):
    """Elastic energy of one hinge (see the module docstring).

    ``x`` = (u_A, v_A, phi_A, u_B, v_B, phi_B); ``q`` = (e_x, e_y, s_A, c, lock) with e the unit bond
    vector from A to B, s_A = +-1, c the torsion multiplier and lock 1 or 0 (the ligament law's
    rotation limit or none); ``stiffness`` = (K_l, K_s,
    K_theta); ``arm`` = (d cos theta0, d sin theta0), the reference hinge arm's components along
    and across the bond. Works on :mod:`cosim.core.expr` expressions and on floats.
    """
    u_a, v_a, p_a, u_b, v_b, p_b = x
    ex, ey, s_a, factor, lock = q
    k_l, k_s, k_t = stiffness
    along, across = arm
    # reference arms in the global frame: A's corner at beta + s_A theta0, B's at beta + pi - s_A theta0
    ra_x, ra_y = ex * along - ey * s_a * across, ey * along + ex * s_a * across
    rb_x, rb_y = -ex * along - ey * s_a * across, -ey * along + ex * s_a * across
    da_x, da_y = _arm_motion(ra_x, ra_y, p_a)
    db_x, db_y = _arm_motion(rb_x, rb_y, p_b)
    gap_x = (u_b - u_a) + (db_x - da_x)
    gap_y = (v_b - v_a) + (db_y - da_y)
    stretch = ex * gap_x + ey * gap_y
    shear = ex * gap_y - ey * gap_x
    twist = p_b - p_a
    # past the opening limit (K_s + 1e-300 K_l: no limit, not a division by zero, for K_s = 0)
    beyond = s_a * twist - LIGAMENT_STRAIN * sqrt(k_l / (k_s + 1e-300 * k_l))
    past = where(beyond > 0.0, beyond, 0.0)
    locked = lock * (CONSTRAINT_STIFFENING - 1.0) * factor * k_t * power(past, 3) / (past + LOCK_WIDTH)
    return 0.5 * (k_l * power(stretch, 2) + k_s * power(shear, 2) + factor * k_t * power(twist, 2) + locked)


def _arm_motion(r_x, r_y, phi):
    """(R(phi) - I) r, with cos(phi) - 1 written as -2 sin^2(phi/2) (no cancellation at small phi)."""
    half = sin(0.5 * phi)
    c1 = -2.0 * half * half
    s1 = sin(phi)
    return c1 * r_x - s1 * r_y, s1 * r_x + c1 * r_y


def end_angle(x_bottom, y_bottom, x_top, y_top):
    """Angle [rad] between the x axis and the normal of the line from the bottom to the top
    square of a column, + counter-clockwise (turning left): atan(-(x_top - x_bottom)/(y_top -
    y_bottom)), the supplement's steering angle alpha ([SM] Fig. S5A)."""
    return atan((x_bottom - x_top) / (y_top - y_bottom))


# -- the energy's derivatives, once, in local symbols ---------------------------------------------
_X = tuple(symbol("hinge_x", k) for k in range(6))
_W = tuple(symbol("hinge_w", k) for k in range(6))
_Q = tuple(symbol("hinge_q", k) for k in range(5))
_K = tuple(symbol("hinge_k", k) for k in range(3))
_R = tuple(symbol("hinge_r", k) for k in range(2))


@dataclass(frozen=True)
class HingeExpressions:
    """The hinge energy and its derivatives in the local symbols ``x`` (6), ``q`` (5),
    ``stiffness`` (3), ``arm`` (2) and the tangent ``w`` (6): the one source that the DAE's
    element kernels and the vectorised statics both evaluate."""

    x: tuple
    w: tuple
    q: tuple
    stiffness: tuple
    arm: tuple
    energy: object
    gradient: tuple          # dW/dx_k
    hessian: tuple           # d2W/dx_j dx_k, row-major 6 x 6
    tangent: tuple           # sum_j d2W/dx_k dx_j w_j


def _build() -> HingeExpressions:
    energy = hinge_energy(_X, _Q, _K, _R)
    gradient = tuple(derivative(energy, x) for x in _X)
    hessian = tuple(derivative(g, x) for g in gradient for x in _X)
    # the Hessian times w as a directional derivative d/ds grad W(x + s w) at s = 0 (forward mode:
    # far fewer operations than the 36 entries times w)
    step = symbol("hinge_s", None)
    moved = substitute(list(gradient), {x: x + step * w for x, w in zip(_X, _W)})
    tangent = substitute([derivative(g, step) for g in moved], {step: 0.0})
    return HingeExpressions(_X, _W, _Q, _K, _R, energy, gradient, hessian, tuple(tangent))


HINGE_EXPRESSIONS = _build()


def hinge_kernel(stiffness_of, arm_of) -> ElementKernel:
    """The hinge's element kernel for a component: ``stiffness_of(p)`` and ``arm_of(p)`` give
    (K_l, K_s, K_theta) and (d cos theta0, d sin theta0) from the component's runtime parameters
    ``p`` (``e.p``, or derived slots), so that binding new values never changes the code.

    Local variables: the two squares' (u, v, phi), then their tangents (w_u, w_v, w_phi). Rows:
    the hinge's forces and moments on A's then B's dofs (6), then its stiffness times the tangent
    (6, rows of J w for the tangent system). One kernel, so that the generated loop shares the
    trigonometry and the force terms between the two sets of rows."""
    def contributions(e):
        mapping = dict(zip(_X, e.x[:6]))
        mapping.update(zip(_W, e.x[6:12]))
        mapping.update(zip(_Q, e.q))
        mapping.update(zip(_K, stiffness_of(e.p)))
        mapping.update(zip(_R, arm_of(e.p)))
        return substitute(list(HINGE_EXPRESSIONS.gradient) + list(HINGE_EXPRESSIONS.tangent), mapping)

    return ElementKernel("hinge", HINGE_VARIABLES + tuple(f"w_{v}" for v in HINGE_VARIABLES), HINGE_PARAMETERS,
                         12, contributions)


# -- the lattice ---------------------------------------------------------------------------------

SIDES = ("left", "right")


@dataclass(frozen=True)
class Constraint:
    """A rigid constraint along one edge: ``count`` (N_d) squares of the ``side`` row ("left":
    the top row m = N_w - 1, "right": the bottom row m = 0) from column ``first`` (0 = rear).
    The N_d - 1 hinges between them are stiffened in torsion by ``stiffening``."""

    side: str
    first: int
    count: int
    stiffening: float = CONSTRAINT_STIFFENING


@dataclass(frozen=True)
class Lattice:
    """An N_w x N_L rotating-squares lattice of square side ``side`` with reference arm angle
    ``theta0`` (pi/4: closed), rigid ``constraints``, corner pattern ``chirality`` (one of
    :data:`CHIRALITIES`) and ``hinge_law`` (one of :data:`HINGE_LAWS`); square (n, m) has index n N_w + m and degrees of freedom 3 k + (0, 1, 2)
    = (u, v, phi)."""

    n_width: int
    n_length: int
    theta0: float = math.pi / 4
    side: float = 1.0
    constraints: tuple[Constraint, ...] = ()
    chirality: str = "printed"
    hinge_law: str = "ligament"

    def problems(self) -> list[tuple[str, str]]:
        """What is wrong with the lattice, as (name, message), before anything is built."""
        out = []
        if int(self.n_width) != self.n_width or self.n_width < 2 or self.n_width % 2:
            out.append(("n_width", f"{self.n_width!r} squares across: expected an even whole number >= 2 "
                        "(the actuator's caps hold the two middle squares of each end column)"))
        if int(self.n_length) != self.n_length or self.n_length < 2:
            out.append(("n_length", f"{self.n_length!r} squares along: expected a whole number >= 2"))
        if self.chirality not in CHIRALITIES:
            out.append(("chirality", f"{self.chirality!r}: expected one of {CHIRALITIES} (the supplement's "
                        "printed corner pattern or its mirror image)"))
        if self.hinge_law not in HINGE_LAWS:
            out.append(("hinge_law", f"{self.hinge_law!r}: expected one of {HINGE_LAWS} (the ligament's finite "
                        "opening or the supplement's linear springs)"))
        if not 0.0 < self.theta0 <= math.pi / 4:
            out.append(("theta0", f"{self.theta0!r} rad: expected 0 < theta0 <= pi/4 (pi/4 is closed)"))
        for c in self.constraints:
            if c.side not in SIDES:
                out.append(("constraint_side", f"{c.side!r}: expected one of {SIDES}"))
            if int(c.count) != c.count or c.count < 2:
                out.append(("constraint_count", f"{c.count!r}: a constraint spans a whole number >= 2 of squares"))
            elif int(c.first) != c.first or c.first < 0 or c.first + c.count > self.n_length:
                out.append(("constraint_first", f"{c.first!r}: squares {c.first}..{c.first + c.count - 1} "
                            f"do not fit in the {self.n_length} columns (0..{self.n_length - 1})"))
            if not c.stiffening >= 1.0:
                out.append(("constraint_stiffening", f"{c.stiffening!r}: expected a factor >= 1"))
        return out

    @property
    def n_squares(self) -> int:
        return self.n_width * self.n_length

    @property
    def n_dof(self) -> int:
        return 3 * self.n_squares

    @property
    def half_diagonal(self) -> float:
        return self.side / math.sqrt(2.0)

    @property
    def arm(self) -> tuple[float, float]:
        """(d cos theta0, d sin theta0): the reference arm along and across its bond."""
        d = self.half_diagonal
        return d * math.cos(self.theta0), d * math.sin(self.theta0)

    @property
    def spacing(self) -> float:
        """Centre spacing of the moulded lattice, 2 d cos theta0."""
        return 2.0 * self.arm[0]

    @property
    def length(self) -> float:
        """Reference distance between the first and last columns' centres."""
        return (self.n_length - 1) * self.spacing

    def index(self, n: int, m: int) -> int:
        return n * self.n_width + m

    @property
    def end_rows(self) -> tuple[int, int]:
        """The two middle rows: the squares the end caps hold (and the supplement's BC squares)."""
        return self.n_width // 2 - 1, self.n_width // 2

    def column(self, n: int) -> list[int]:
        return [self.index(n, m) for m in range(self.n_width)]

    @cached_property
    def positions(self) -> np.ndarray:
        """Reference centres (n_squares, 2)."""
        n, m = np.divmod(np.arange(self.n_squares), self.n_width)
        return np.column_stack([n * self.spacing, m * self.spacing]).astype(float)

    @cached_property
    def hinges(self) -> tuple[np.ndarray, np.ndarray]:
        """(pairs, data): square indices (n_hinges, 2) and per-hinge data (n_hinges, 5) in the
        order of :data:`HINGE_PARAMETERS`; horizontal bonds first, then vertical ones."""
        pairs, data = [], []
        stiff = self._stiffened()
        first = -1.0 if self.chirality == "printed" else 1.0     # corner sign of square (0, 0)
        lock = 1.0 if self.hinge_law == "ligament" else 0.0
        for direction, (dn, dm) in (((1.0, 0.0), (1, 0)), ((0.0, 1.0), (0, 1))):
            for n in range(self.n_length - dn):
                for m in range(self.n_width - dm):
                    a, b = self.index(n, m), self.index(n + dn, m + dm)
                    sign = first if (n + m) % 2 == 0 else -first
                    pairs.append((a, b))
                    data.append((*direction, sign, stiff.get((a, b), 1.0), lock))
        return np.array(pairs, dtype=np.int64), np.array(data, dtype=float)

    def _stiffened(self) -> dict:
        out = {}
        for c in self.constraints:
            m = self.n_width - 1 if c.side == "left" else 0
            for n in range(int(c.first), int(c.first + c.count) - 1):
                out[(self.index(n, m), self.index(n + 1, m))] = float(c.stiffening)
        return out

    @cached_property
    def hinge_dofs(self) -> np.ndarray:
        """Global dof indices (n_hinges, 6) of each hinge's local variables."""
        pairs = self.hinges[0]
        base = 3 * pairs
        return np.column_stack([base[:, 0], base[:, 0] + 1, base[:, 0] + 2, base[:, 1], base[:, 1] + 1, base[:, 1] + 2])

    @property
    def fixed_dofs(self) -> tuple[int, int, int]:
        """The supplement's boundary condition U1 = V1 = U2 = 0 on the first column's middle
        squares ([SM] "Tensile deformation"): u, v of the lower one, u of the upper one."""
        lo, hi = (self.index(0, m) for m in self.end_rows)
        return 3 * lo, 3 * lo + 1, 3 * hi

    @property
    def loaded_squares(self) -> tuple[int, int]:
        """The last column's middle squares (the supplement's loaded squares, the front cap)."""
        return tuple(self.index(self.n_length - 1, m) for m in self.end_rows)

    @property
    def angle_squares(self) -> tuple[int, int]:
        """Bottom and top squares of the last column: their line defines the steering angle."""
        n = self.n_length - 1
        return self.index(n, 0), self.index(n, self.n_width - 1)


def steering_angle(lattice: Lattice, dof_value):
    """The steering angle alpha of a deformed lattice (:func:`end_angle` of the last column);
    ``dof_value(k)`` gives the displacement dof k (a float or an expression)."""
    bottom, top = lattice.angle_squares
    (xb, yb), (xt, yt) = lattice.positions[bottom], lattice.positions[top]
    return end_angle(float(xb) + dof_value(3 * bottom), float(yb) + dof_value(3 * bottom + 1),
                     float(xt) + dof_value(3 * top), float(yt) + dof_value(3 * top + 1))


#: the square side a [m] a printed body may have. Below 1 mm a square and its hinges (a tenth of it, or
#: thinner) fall under the ~0.1 mm features a printed mould resolves; above 0.2 m one square outgrows a
#: printer's build plate (the supplement's squares are 10 mm, docs/facts.md Gaps 2).
SQUARE_SIDE_RANGE = (1e-3, 0.2)
#: the thinnest and shortest hinge [m]: the ~0.1 mm a printed mould resolves (the supplement's are 1 mm)
HINGE_MINIMUM = 1e-4
#: the largest hinge, as a fraction of the square's side: the four hinges of a square sit at its corners,
#: and one thicker or longer than half the side would reach the next corner's (the rigid-square model
#: treats hinges as joints small against their squares)
HINGE_FRACTION = 0.5


def geometry_problems(square_side, hinge_thickness, hinge_length) -> list[tuple[str, str]]:
    """What cannot be made of a square and its hinges, as (parameter, reason): a square outside the
    printable :data:`SQUARE_SIDE_RANGE`, a hinge below :data:`HINGE_MINIMUM` or not fitting within its
    square (:data:`HINGE_FRACTION`)."""
    low, high = SQUARE_SIDE_RANGE
    if not low <= square_side <= high:
        return [("square_side", f"{square_side * 1e3:g} mm squares: expected 1 mm to 200 mm (a printed mould "
                                f"resolves ~0.1 mm, a tenth of a 1 mm square; a larger square outgrows a "
                                f"printer's build plate)")]
    out = []
    most = HINGE_FRACTION * square_side
    for name, size in (("hinge_thickness", hinge_thickness), ("hinge_length", hinge_length)):
        if size < HINGE_MINIMUM:
            out.append((name, f"{size * 1e3:g} mm hinges: expected at least 0.1 mm (the smallest feature a "
                              f"printed mould resolves)"))
        elif size > most:
            out.append((name, f"{size * 1e3:g} mm hinges on {square_side * 1e3:g} mm squares: a hinge must fit "
                              f"within its square (expected at most half the side, {most * 1e3:g} mm: the "
                              f"hinges at a square's corners would meet)"))
    return out


def critical_strain(strain, force) -> float:
    """The rotation-to-stretch transition of a force-strain curve, as the supplement reads it off Fig. S10A:
    the strain where the curve's two straight regimes meet.

    Extracted as the break point of the continuous two-segment (bilinear) least-squares fit to all the
    points, i.e. the intersection of the two fitted tangent lines (the soft rotation-dominated line and
    the steep stretch-dominated one); the break point is searched over the interior points, then refined
    by golden section. ``strain`` increasing, at least 5 finite points; raises ValueError otherwise."""
    x, y = np.asarray(strain, dtype=float), np.asarray(force, dtype=float)
    if x.ndim != 1 or x.shape != y.shape or len(x) < 5 or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError(f"critical_strain: expected two equal 1-d arrays of at least 5 finite values, "
                         f"got shapes {x.shape} and {y.shape}")
    if not np.all(np.diff(x) > 0):
        raise ValueError("critical_strain: the strains must increase")

    def misfit(b):
        basis = np.column_stack([np.ones_like(x), x, np.maximum(x - b, 0.0)])
        coef = np.linalg.lstsq(basis, y, rcond=None)[0]
        return float(np.sum((basis @ coef - y) ** 2))

    grid = np.linspace(x[1], x[-2], 4 * len(x))
    k = int(np.argmin([misfit(b) for b in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        b1, b2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        if misfit(b1) <= misfit(b2):
            hi = b2
        else:
            lo = b1
    return 0.5 * (lo + hi)


def physical_stiffness(c10, layer_thickness, hinge_thickness, hinge_length):
    """(K_l, K_s, K_theta) of a rectangular hinge ([SM] Eq. 9) with E = 6 C10 (incompressible
    neo-Hookean small-strain modulus, docs/facts.md §5: C10 = 20 kPa); expressions or floats."""
    modulus = 6.0 * c10
    area = layer_thickness * hinge_thickness
    inertia = layer_thickness * hinge_thickness * hinge_thickness * hinge_thickness / 12.0
    return (modulus * area / hinge_length,
            3.0 * modulus * inertia / (hinge_length * hinge_length * hinge_length),
            modulus * inertia / hinge_length)


def normalised_stiffness(hinge_thickness, hinge_length, side):
    """(K1, K2) = (h^2/(4 L_h^2), h^2/(12 a^2)) ([SM] Eq. 10)."""
    return (hinge_thickness ** 2 / (4.0 * hinge_length ** 2), hinge_thickness ** 2 / (12.0 * side ** 2))


def arm_of(side, theta0):
    """(d cos theta0, d sin theta0) with d = side/sqrt(2), for floats or expressions."""
    d = side / math.sqrt(2.0)
    return d * cos(theta0), d * sin(theta0)


__all__ = ["CHIRALITIES", "HINGE_EXPRESSIONS", "HINGE_LAWS", "LIGAMENT_STRAIN", "LOCK_WIDTH", "HINGE_FRACTION", "HINGE_MINIMUM", "SQUARE_SIDE_RANGE", "Constraint", "Lattice",
           "hinge_energy", "geometry_problems", "end_angle",
           "steering_angle", "critical_strain", "physical_stiffness", "normalised_stiffness", "arm_of", "hinge_kernel"]

r"""The fibre-reinforced actuator tube: a thin-walled, incompressible HGO membrane in two stretches.

The Kevlar-wrapped Ecoflex tube of [SM] Fig. S43 is a cylinder of inner area A0 = V0/L0, wall
cross-section A_w = 2 pi R_m T (T the wall thickness, R_m the mid-wall radius) and length L0.
Its deformation is homogeneous with an axial stretch lambda_z = 1 + eps and a hoop stretch
lambda_t; the wall is incompressible (radial stretch 1/(lambda_z lambda_t)). The strain energy
per unit reference volume is the Holzapfel-Gasser-Ogden law fitted in [SM] Eq. 12 (Fig. S6A:
C10 = 14 kPa, k1 = 350 kPa, k2 = 0.01) with two fibre families at +-beta from the axis:

.. math::

    W = C_{10}(I_1 - 3) + 2\,\frac{k_1}{2 k_2}\left[e^{k_2 (I_4 - 1)^2} - 1\right]_{I_4 > 1},\quad
    I_1 = \lambda_z^2 + \lambda_\theta^2 + \lambda_z^{-2}\lambda_\theta^{-2},\quad
    I_4 = \lambda_z^2 \cos^2\beta + \lambda_\theta^2 \sin^2\beta

(fibres carry tension only, the usual HGO switch, here made smooth: I4 - 1 enters through
r = (x + sqrt(x^2 + delta^2) - delta)/2, x = I4 - 1, delta = 1e-7 (``FIBRE_SMOOTHING``): r = 0 at rest
(stress-free), r ~ x - delta/2 in tension, r -> -delta/2 (no stress) in compression; within |x| of a
few delta the fibres have half their stiffness. A hard switch at I4 = 1 puts a kink in the hoop
stiffness exactly at the rest state, which round-off crosses and Newton's iteration then trips on.)
The equilibrium is the stationarity of the potential

.. math:: \Pi(\lambda_z, \lambda_\theta) = A_w L_0\, W - p_g\, V(\lambda_z, \lambda_\theta) + \ldots,
          \qquad V = A_0 L_0\, \lambda_\theta^2 \lambda_z

under the gauge pressure p_g and the axial load F (the body, the feet, the wall's damping):

.. math::

    \text{axial:}\quad p_g A_0 \lambda_\theta^2 = A_w \,\partial W/\partial\lambda_z + F, \qquad
    \text{hoop:}\quad 2 p_g A_0 \lambda_\theta \lambda_z = A_w\, \partial W/\partial\lambda_\theta

Written from the energy (principle of virtual work) rather than from thin-shell stresses, the
lumped model conserves energy exactly: p_g dV = d(A_w L0 W) + F dL, which the crawl's energy
balance test checks. The tube's own axial force is F_tube = A_w dW/d lambda_z (a function of both
stretches). For hoop fibres (beta -> 90 deg) and small strain the axial modulus is the plane-strain
8 C10 of docs/facts.md Gaps 3, so eps ~ p_g A0 / (8 C10 A_w): about 6-7 % at 12 kPa for the default
10 mL, 14 cm, 3 mm-wall tube (docs/facts.md: robot elongation < 10 % at 12 kPa).

A measured pressure-extension curve of the free actuator (table law) replaces the wall: then the
hoop stretch is 1 and F_tube(eps) = p_table(eps) A0, the table inverted (monotone PCHIP on
(eps, p) pairs), so the free actuator reproduces the table exactly and a load shortens it.
"""

from __future__ import annotations

import math

from cosim.core.expr import cos, derivative, evaluate, exp, sin, sqrt, symbol

FIBRE_SMOOTHING = 1e-7   # delta of the fibres' smooth tension-only switch in I4 (module docstring)


def hgo_energy(axial, hoop, c10, k1, k2, fibre_angle):
    """HGO strain energy density [Pa] of the incompressible wall at stretches (axial, hoop),
    two fibre families at +-``fibre_angle`` [rad] from the axis ([SM] Eq. 12)."""
    i1 = axial * axial + hoop * hoop + 1.0 / (axial * axial * hoop * hoop)
    c, s = cos(fibre_angle), sin(fibre_angle)
    i4 = axial * axial * c * c + hoop * hoop * s * s
    x = i4 - 1.0
    stretch = 0.5 * (x + sqrt(x * x + FIBRE_SMOOTHING * FIBRE_SMOOTHING) - FIBRE_SMOOTHING)
    fibres = k1 / k2 * (exp(k2 * stretch * stretch) - 1.0)
    return c10 * (i1 - 3.0) + fibres


def wall_area(inner_area, wall_thickness):
    """Reference cross-section of the wall [m^2]: pi ((r_i + T)^2 - r_i^2), r_i = sqrt(A0/pi)."""
    r_i = sqrt(inner_area / math.pi)
    return math.pi * wall_thickness * (2.0 * r_i + wall_thickness)


def hoop_guess(gauge_pressure: float, inner_area: float, wall: float, c10: float, k1: float,
               fibre_angle: float) -> float:
    """A first guess of the hoop stretch for the consistent initialisation: the linearised hoop
    balance 2 p A0 = A_w (8 C10 + 8 k1 sin^4 beta) (lambda_t - 1)."""
    stiffness = wall * (8.0 * c10 + 8.0 * k1 * math.sin(fibre_angle) ** 4)
    return 1.0 + 2.0 * gauge_pressure * inner_area / stiffness


def equilibrium_rows(strain, hoop, gauge_pressure, inner_area, wall, c10, k1, k2, fibre_angle):
    """The two stationarity conditions of the module docstring, without the load [N]:
    (p_g A0 lambda_t^2 - A_w dW/d lambda_z, 2 p_g A0 lambda_t lambda_z - A_w dW/d lambda_t), the
    tube's axial force A_w dW/d lambda_z and the energy density W. ``strain`` (eps = lambda_z - 1)
    and ``hoop`` must be symbols: the derivatives are taken symbolically by them."""
    axial = 1.0 + strain
    energy = hgo_energy(axial, hoop, c10, k1, k2, fibre_angle)
    tube_force = wall * derivative(energy, strain)
    axial_row = gauge_pressure * inner_area * hoop * hoop - tube_force
    hoop_row = 2.0 * gauge_pressure * inner_area * hoop * axial - wall * derivative(energy, hoop)
    return axial_row, hoop_row, tube_force, energy


def free_stretches(gauge_pressure: float, inner_area: float, wall_thickness: float, c10: float, k1: float,
                   k2: float, fibre_angle: float, load: float = 0.0) -> tuple[float, float]:
    """(strain eps = lambda_z - 1, hoop stretch) of the tube at ``gauge_pressure`` [Pa] under an axial ``load`` [N]:
    Newton on the exact (symbolic) Jacobian of :func:`equilibrium_rows`. Used for initial values."""
    a, h = symbol("tube", "axial"), symbol("tube", "hoop")
    wall = float(wall_area(inner_area, wall_thickness))
    ra, rh, _, _ = equilibrium_rows(a, h, gauge_pressure, inner_area, wall, c10, k1, k2, fibre_angle)
    ra = ra - load
    jac = [[derivative(r, v) for v in (a, h)] for r in (ra, rh)]
    x = [0.0, hoop_guess(gauge_pressure, inner_area, wall, c10, k1, fibre_angle)]
    for _ in range(60):
        leaves = {("tube", "axial"): x[0], ("tube", "hoop"): x[1]}
        f = [evaluate(ra, leaves), evaluate(rh, leaves)]
        j = [[evaluate(e, leaves) for e in row] for row in jac]
        det = j[0][0] * j[1][1] - j[0][1] * j[1][0]
        if det == 0.0 or not math.isfinite(det):
            break
        dx = [(f[0] * j[1][1] - f[1] * j[0][1]) / det, (j[0][0] * f[1] - j[1][0] * f[0]) / det]
        step = 1.0
        while step > 1e-6 and min(1.0 + x[0] - step * dx[0], x[1] - step * dx[1]) <= 0.05:
            step *= 0.5     # keep both stretches positive
        x = [x[0] - step * dx[0], x[1] - step * dx[1]]
        if max(abs(dx[0]), abs(dx[1])) < 1e-14:
            break
    return x[0], x[1]

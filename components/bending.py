r"""Bending of a partially constrained kirigami body as an annular sector ([SM] Eqs. 15-21).

Rotating-squares kinematics (docs/facts.md Gaps 1: the supplement's Eq. 21 with theta_lin = 5 deg as
printed gives lambda_max = 1/cos 5 deg = 1.004, which cannot reach the measured 27 % critical
strain; the standard kinematics is used instead). Squares of side a, opening phi between
neighbours (phi0 = 5 deg as moulded):

    p(phi) = a (cos(phi/2) + sin(phi/2))         centre pitch
    lambda(phi) = p(phi) / p(phi0)                 stretch of the free squares

p0 = 1.043 a, p_max = sqrt(2) a at phi = 90 deg, lambda_max = 1.356 (strain 35.6 %). Eq. 21 is this
law if its angle is read as 45 deg - phi/2 (theta_lin,eq = 42.5 deg).

Annular sector: N_d squares along one edge open only to lambda_loc (a constraint; 1 when rigid)
while the rest open to lambda, so that edge is shorter by (N_d - 1) pitches' worth and the body of
width (N_w - 1) pitches bends by

    alpha = (N_d - 1)/(N_w - 1) * (lambda - lambda_loc)/lambda

([SM] Eq. 20 with L2' - L1' = (N_d - 1) p0 (lambda - lambda_loc) and w' = (N_w - 1) p0 lambda),
which for a rigid constraint (lambda_loc = 1) is the supplement's (N_d - 1)/(N_w - 1)(1 - 1/lambda).
alpha is the turning toward the constrained side; the body gives it its sign (+ turns left).
Every function works on floats and on :mod:`cosim.core.expr` expressions.
"""

from __future__ import annotations

import math

from cosim.core.expr import atan, cos, sin, sqrt

OPENING_MOULDED = math.radians(5.0)    # [SM] "Kirigami design considerations": theta_lin = 5 deg


def pitch(opening, side):
    """Centre pitch p(phi) = a (cos(phi/2) + sin(phi/2)) of rotating squares of side ``side``."""
    return side * (cos(0.5 * opening) + sin(0.5 * opening))


def stretch(opening, opening0=OPENING_MOULDED):
    """lambda(phi) = p(phi)/p(phi0): the stretch of squares opened from phi0 to phi."""
    return pitch(opening, 1.0) / pitch(opening0, 1.0)


def opening(stretch_ratio, opening0=OPENING_MOULDED):
    """The opening phi at which the squares have the stretch ``stretch_ratio`` (inverse of
    :func:`stretch`): cos(phi/2) + sin(phi/2) = sqrt(2) sin(phi/2 + pi/4) = lambda p(phi0)/a."""
    s = stretch_ratio * pitch(opening0, 1.0) / math.sqrt(2.0)
    return 2.0 * (atan(s / sqrt(1.0 - s * s)) - math.pi / 4)


def max_stretch(opening0=OPENING_MOULDED) -> float:
    """lambda at full opening (phi = 90 deg): sqrt(2)/(cos(phi0/2) + sin(phi0/2)) (1.356 for 5 deg)."""
    return math.sqrt(2.0) / pitch(opening0, 1.0)


def sector_bending(stretch_ratio, local_stretch, n_constrained, n_width):
    """alpha = (N_d - 1)/(N_w - 1) (lambda - lambda_loc)/lambda [rad]: the turning of the body's arc
    when N_d edge squares open only to ``local_stretch`` while the body opens to ``stretch_ratio``."""
    return (n_constrained - 1.0) / (n_width - 1.0) * (stretch_ratio - local_stretch) / stretch_ratio


def module_bending(shortening, stretch_ratio, n_width):
    """alpha = Delta/((N_w - 1) lambda) [rad] for an edge shorter than the free squares by ``shortening``
    Delta = (N_d - 1)(lambda - lambda_loc) rest pitches (summed over the edge's constraints; left minus
    right for the signed turning): :func:`sector_bending` written for partial constraints."""
    return shortening / ((n_width - 1.0) * stretch_ratio)

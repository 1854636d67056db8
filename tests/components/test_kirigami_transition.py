"""The rotation-to-stretch transition ([SM] Fig. S10A): its extraction from a force-strain curve and the
ligament hinge law that puts it where the hinge geometry says (components/kirigami.py).

The critical strain is the break point of a bilinear fit (checked on synthetic bilinear curves, exact to
the refinement); the ligament law locks a hinge at the opening o_lim = 2 e* L_h/h (checked on one hinge
against the closed form), and on the body's 4 x 14 lattice the transition sits where the rotating squares'
kinematics puts a uniform opening phi0 + o_lim (closed form), so it falls as the hinge thickens.
"""

import math

import numpy as np
import pytest

from cosim.components import bending
from cosim.components.kirigami import (CONSTRAINT_STIFFENING, LIGAMENT_STRAIN, LOCK_WIDTH, Lattice, critical_strain,
                                       hinge_energy)
from cosim.robot.body_table import predicted_critical_strain

OPENING = math.radians(5.0)          # [SM] "Kirigami design considerations": moulded at 5 deg
SIDE, LENGTH = 10e-3, 1e-3           # docs/facts.md Gaps 2 (a ~ 10 mm), the body's L_h = 1 mm


@pytest.mark.parametrize("knee, soft, stiff", [(0.27, 0.05, 3.0), (0.125, 0.2, 1.0), (0.31, 0.0, 10.0)])
def test_critical_strain_is_the_knee_of_a_bilinear_curve(knee, soft, stiff):
    x = np.linspace(0.0, 0.45, 46)
    y = soft * x + stiff * np.maximum(x - knee, 0.0)
    assert critical_strain(x, y) == pytest.approx(knee, abs=1e-6)
    # on an uneven grid, with a constant offset, and with noise a thousandth of the force
    x2 = np.sort(np.r_[0.0, np.random.default_rng(1).uniform(0, 0.45, 60), 0.45])
    y2 = 0.3 + soft * x2 + stiff * np.maximum(x2 - knee, 0.0)
    assert critical_strain(x2, y2) == pytest.approx(knee, abs=1e-6)
    noisy = y + 1e-3 * np.max(y) * np.random.default_rng(2).standard_normal(len(y))
    assert critical_strain(x, noisy) == pytest.approx(knee, abs=5e-3)


@pytest.mark.parametrize("strain, force, word", [([0, 1, 2, 3], [0, 1, 2, 3], "5 finite"),
                                                 ([0, 1, 2, 3, np.nan], [0, 1, 2, 3, 4], "5 finite"),
                                                 ([0, 1, 1, 3, 4], [0, 1, 2, 3, 4], "increase")])
def test_critical_strain_refuses_bad_curves(strain, force, word):
    with pytest.raises(ValueError, match=word):
        critical_strain(strain, force)


def _twist_energy(twist, sign, k, lock):
    # one horizontal hinge, B turned by twist against A (no translation); stiffness k = (K_l, K_s, K_theta)
    return hinge_energy((0.0, 0.0, 0.0, 0.0, 0.0, twist), (1.0, 0.0, sign, 1.0, lock), k, (0.0, 0.0))


def test_ligament_hinge_locks_at_its_opening_limit():
    h = 1.7e-3
    k = (1.0, h ** 2 / (4 * LENGTH ** 2), 0.01)           # K_s/K_l = h^2/(4 L_h^2) ([SM] Eq. 9)
    limit = 2 * LIGAMENT_STRAIN * LENGTH / h                # o_lim = 2 e* L_h/h
    for sign in (1.0, -1.0):
        # below the limit, and whenever the hinge closes, the law is the supplement's spring
        for o in (0.0, 0.3 * limit, 0.999 * limit, -2.0 * limit):
            assert _twist_energy(sign * o, sign, k, 1.0) == pytest.approx(0.5 * k[2] * o * o, rel=1e-14, abs=1e-300)
        # beyond it, the energy is the closed form 1/2 K_theta o^2 + 1/2 (S - 1) K_theta x^3/(x + w)
        for x in (0.01, 0.1, 0.4):
            o = limit + x
            expect = 0.5 * k[2] * o * o + 0.5 * (CONSTRAINT_STIFFENING - 1) * k[2] * x ** 3 / (x + LOCK_WIDTH)
            assert _twist_energy(sign * o, sign, k, 1.0) == pytest.approx(expect, rel=1e-13)
    # the torsional stiffness (second difference) past the limit: K_theta (1 + (S - 1) rho''/2) with
    # rho'' = 2 x (x^2 + 3 w x + 3 w^2)/(x + w)^3 -> 2, i.e. S K_theta well past it; K_theta with the lock off
    x, d, w = 0.5, 1e-4, LOCK_WIDTH
    o = limit + x
    stiffness = [(_twist_energy(o + d, 1.0, k, lock) - 2 * _twist_energy(o, 1.0, k, lock)
                  + _twist_energy(o - d, 1.0, k, lock)) / d ** 2 for lock in (1.0, 0.0)]
    rho2 = 2 * x * (x * x + 3 * w * x + 3 * w * w) / (x + w) ** 3
    assert stiffness[0] == pytest.approx(k[2] * (1 + 0.5 * (CONSTRAINT_STIFFENING - 1) * rho2), rel=1e-5)
    assert 0.99 * CONSTRAINT_STIFFENING * k[2] < stiffness[0] < CONSTRAINT_STIFFENING * k[2]
    assert stiffness[1] == pytest.approx(k[2], rel=1e-6)
    # a hinge with no shear stiffness (an infinitely slender ligament) never locks, and nothing divides by 0
    assert _twist_energy(3.0, 1.0, (1.0, 0.0, 0.01), 1.0) == pytest.approx(0.5 * 0.01 * 9.0, rel=1e-14)


def _kinematic_lock_strain(h):
    # every hinge opened by o_lim beyond the moulded phi0: the rotating squares' strain (docs/facts.md Gaps 1)
    return bending.stretch(OPENING + 2 * LIGAMENT_STRAIN * LENGTH / h) - 1.0


@pytest.mark.slow
def test_critical_strain_follows_the_hinge_thickness():
    got = {h: predicted_critical_strain(h, LENGTH, SIDE, OPENING) for h in (1.0e-3, 1.3e-3, 1.7e-3)}
    # the transition is where the hinges lock: the kinematic strain of a uniform opening phi0 + o_lim
    for h, eps in got.items():
        assert eps == pytest.approx(_kinematic_lock_strain(h), abs=0.012)
    # calibration: e* was chosen for the 27 % of the 1.0 mm hinges ([SM] Fig. S10A)
    assert got[1.0e-3] == pytest.approx(0.27, abs=0.003)
    # prediction: thicker hinges turn to stretching earlier; the 1.7 mm hinges' measured 12.5 % is
    # approached from above (18 %: docs/robot.md "The lattice" reports the gap)
    assert got[1.0e-3] > got[1.3e-3] > got[1.7e-3] > 0.125
    # the supplement's linear springs have no such trend: the kinematic limit (35.6 %) sets it, 33-36 %
    springs = [predicted_critical_strain(h, LENGTH, SIDE, OPENING, hinge_law="springs") for h in (1.0e-3, 1.7e-3)]
    assert all(0.32 < e < 0.36 for e in springs)


def test_a_bad_hinge_law_is_named():
    problems = Lattice(4, 14, hinge_law="rubber").problems()
    assert [k for k, _ in problems] == ["hinge_law"] and "'rubber'" in problems[0][1]

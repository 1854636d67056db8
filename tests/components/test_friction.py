"""The friction-law registries (components/friction.py): every axis law inverted by its own creep
velocity, the sigmoids by their inverses, the same numbers from floats and from expressions, and the
contact law a gait's options select."""

import math

import numpy as np
import pytest

from cosim.core import expr as E
from cosim.components.friction import (AXIS_LAWS, CONTACT_LAWS, SIGMOIDS, CoupledContact, RegularisedContact,
                                       SwitchedContact, contact_law_name, regularised_law)
from cosim.components.gait import PlanarGait, PlanarGaitParams

N, MU_POS, MU_NEG, WIDTH = 0.98, 0.3, 1.0, 1e-4


def test_the_registries_are_keyed_by_each_law_s_own_name():
    assert set(AXIS_LAWS) == {"product", "regularised", "regularised_tanh"}
    assert all(law.name == key for key, law in AXIS_LAWS.items())
    assert set(CONTACT_LAWS) == {"regularised", "coupled", "switched"}
    assert all(law.name == key for key, law in CONTACT_LAWS.items())
    assert regularised_law("algebraic") is AXIS_LAWS["regularised"]
    assert regularised_law("tanh") is AXIS_LAWS["regularised_tanh"]


@pytest.mark.parametrize("kind", sorted(SIGMOIDS))
def test_each_sigmoid_is_inverted_by_its_inverse(kind):
    s = SIGMOIDS[kind]
    for x in (-3.0, -0.2, 0.0, 0.7, 2.5):
        assert s.inverse(s(x)) == pytest.approx(x, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("name", sorted(AXIS_LAWS))
def test_each_axis_law_is_inverted_by_its_creep_velocity(name):
    law = AXIS_LAWS[name]
    # the force's sign convention is the law's (resisting the sliding, or on the body): the limits follow
    low, high = (-MU_NEG * N, MU_POS * N) if law.resists else (-MU_POS * N, MU_NEG * N)
    for fraction in (0.05, 0.3, 0.6):
        for force in (fraction * low, fraction * high):
            v = law.creep_velocity(force, N, MU_POS, MU_NEG, WIDTH)
            assert law.force(v, N, MU_POS, MU_NEG, WIDTH) == pytest.approx(force, rel=1e-9, abs=1e-15)
    with pytest.raises(ValueError, match="Coulomb limit"):
        law.creep_velocity(1.01 * (high if law.resists else low), N, MU_POS, MU_NEG, WIDTH)


@pytest.mark.parametrize("name", sorted(AXIS_LAWS))
def test_an_axis_law_gives_the_same_number_from_an_expression(name):
    law = AXIS_LAWS[name]
    v = E.symbol("var", "v")
    f = law.force(v, N, MU_POS, MU_NEG, WIDTH)
    for value in (-2e-4, -1e-5, 3e-5, 1e-3):
        assert E.evaluate(f, {("var", "v"): value}) == pytest.approx(law.force(value, N, MU_POS, MU_NEG, WIDTH),
                                                                     rel=1e-14, abs=1e-18)


def test_the_axis_laws_saturate_at_the_coulomb_limits():
    for name, law in AXIS_LAWS.items():
        sign = 1.0 if law.resists else -1.0
        assert sign * law.force(1.0, N, MU_POS, MU_NEG, WIDTH) == pytest.approx(MU_POS * N, rel=1e-3), name
        assert sign * law.force(-1.0, N, MU_POS, MU_NEG, WIDTH) == pytest.approx(-MU_NEG * N, rel=1e-3), name


@pytest.mark.parametrize("friction, coupling, expected", [
    ("regularised", "axes", RegularisedContact), ("regularised", "velocity", CoupledContact),
    ("switched", "axes", SwitchedContact), ("switched", "velocity", SwitchedContact)])
def test_a_gait_s_options_select_its_contact_law(friction, coupling, expected):
    assert CONTACT_LAWS[contact_law_name(friction, coupling)] is expected
    gait = PlanarGait("gait", PlanarGaitParams(friction=friction, coupling=coupling))
    assert type(gait.law) is expected
    assert gait.switched == (friction == "switched")
    assert len(gait.events) == (16 * gait.count if friction == "switched" else 0)


def test_the_switched_law_refuses_the_velocity_coupling_and_the_coupled_law_the_tanh_sigmoid():
    for params in (PlanarGaitParams(friction="switched", coupling="velocity"),
                   PlanarGaitParams(coupling="velocity", sigmoid="tanh")):
        assert [key for key, _ in PlanarGait("gait", params).check()] == ["coupling"]


def test_the_regularised_law_refuses_a_non_monotone_anisotropy_and_the_coupled_law_first_its_ratchet():
    # (the coupled law's isotropic part vanishes at mu_b / mu_f ~ 40.02, just below the monotone limit ~ 40.03)
    for coupling, key in (("axes", "forward_friction"), ("velocity", "backward_friction")):
        gait = PlanarGait("gait", PlanarGaitParams(coupling=coupling, forward_friction=0.01, backward_friction=1.0,
                                                   lateral_friction=1.0))
        assert [k for k, _ in gait.check()] == [key]
    # the switched law has no such limit
    assert PlanarGait("gait", PlanarGaitParams(friction="switched", forward_friction=0.01)).check() == []


def test_the_product_law_is_isotropic_atanh_for_equal_coefficients():
    law = AXIS_LAWS["product"]
    assert law.creep_velocity(0.2, 1.0, 0.4, 0.4, WIDTH) == pytest.approx(WIDTH * math.atanh(0.5), rel=1e-14)
    v = np.linspace(-5e-4, 5e-4, 11)
    f = np.array([law.force(float(x), 1.0, 0.4, 0.4, WIDTH) for x in v])
    assert np.allclose(f, -f[::-1], rtol=0, atol=1e-15)

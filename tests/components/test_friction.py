"""The friction-law registries (components/friction.py): every axis law inverted by its own creep
velocity, the sigmoids by their inverses, the same numbers from floats and from expressions, and the
contact law a gait's options select."""

import math

import numpy as np
import pytest

from cosim.core import expr as E
from cosim.components.friction import (AXIS_LAWS, CONTACT_LAWS, SIGMOIDS, SMOOTH_ABS, CoupledContact, RegularisedContact,
                                       SwitchedContact, contact_law_name, coupled_coulomb, coupled_parts,
                                       regularised_law)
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


def test_the_coupled_law_s_ratchet_has_a_continuous_slope_of_closed_form():
    # d/dv of the axial force at v_l = 0: -N [mu_0 v_s^2 / (v_s^2 + v^2)^1.5 + Delta_b g'(T) T'(v)], with
    # g'(T) = (1 - T / sqrt(T^2 + d^2)) / 2 and T' = v_s^2 / (v_s^2 + v^2)^1.5 / v_s: smooth through the ratchet
    # (g' goes from 1 to 0 over |T| ~ d); central differences match it on both sides and at v = 0
    normal, mu_f, mu_b, mu_l, vs = 0.49, 0.1, 0.8, 0.0821, 1e-4
    iso, ratchet, _ = coupled_parts(mu_f, mu_b, mu_l)
    d = SMOOTH_ABS
    for v in (-3e-4, -5e-6, -1e-7, 0.0, 1e-7, 5e-6, 3e-4):
        t = v / math.sqrt(vs * vs + v * v)
        dt_dv = vs * vs / (vs * vs + v * v) ** 1.5
        slope = -normal * (iso * dt_dv + ratchet * 0.5 * (1.0 - t / math.sqrt(t * t + d * d)) * dt_dv)
        e = 1e-10
        fd = (coupled_coulomb(v + e, 0.0, normal, mu_f, mu_b, mu_l, vs)[0]
              - coupled_coulomb(v - e, 0.0, normal, mu_f, mu_b, mu_l, vs)[0]) / (2 * e)
        assert fd == pytest.approx(slope, rel=1e-5)
    # at v = 0 the slope is -N (mu_0 + Delta_b / 2) / v_s, the same from either side
    assert slope_at_zero(normal, iso, ratchet, vs) == pytest.approx(-normal * (iso + 0.5 * ratchet) / vs)


def slope_at_zero(normal, iso, ratchet, vs):
    e = 1e-12
    f = [coupled_coulomb(x, 0.0, normal, 0.1, 0.8, 0.0821, vs)[0] for x in (-e, 0.0, e)]
    left, right = (f[1] - f[0]) / e, (f[2] - f[1]) / e
    assert left == pytest.approx(right, rel=1e-6)
    return 0.5 * (left + right)


def test_the_coupled_law_anchors_a_foot_below_breakaway():
    # a foot pushed backward by a share r of mu_b N creeps at T = S(v / v_s) solving
    # mu_0 T + Delta_b g(T) = -r mu_b, g(T) = (T - sqrt(T^2 + d^2) + d) / 2; squared, with A = mu_0 + Delta_b / 2
    # and k = Delta_b d / 2 + r mu_b: (A^2 - Delta_b^2 / 4) T^2 + 2 A k T + k^2 - Delta_b^2 d^2 / 4 = 0 (the
    # root with A T + k >= 0), then v = v_s T / sqrt(1 - T^2). Bisection on the law finds that creep, a
    # few v_s below breakaway (the static friction holds the foot), and the saturated limits are mu_b N, mu_f N
    normal, mu_f, mu_b, mu_l, vs = 0.49, 0.1, 0.8, 0.0821, 1e-4
    iso, ratchet, _ = coupled_parts(mu_f, mu_b, mu_l)
    d = SMOOTH_ABS
    assert coupled_coulomb(-1e3, 0.0, normal, mu_f, mu_b, mu_l, vs)[0] == pytest.approx(mu_b * normal, rel=1e-6)
    assert coupled_coulomb(1e3, 0.0, normal, mu_f, mu_b, mu_l, vs)[0] == pytest.approx(-mu_f * normal, rel=1e-6)
    for share, most in ((0.5, 1.0), (0.9, 3.0)):
        a, k = iso + 0.5 * ratchet, 0.5 * ratchet * d + share * mu_b
        qa, qb, qc = a * a - 0.25 * ratchet ** 2, 2.0 * a * k, k * k - 0.25 * (ratchet * d) ** 2
        roots = [(-qb + sign * math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa) for sign in (1.0, -1.0)]
        t = next(r for r in roots if -1.0 < r < 0.0 and a * r + k >= 0.0)
        creep = vs * t / math.sqrt(1.0 - t * t)
        lo, hi = -1.0, 0.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            pushed = coupled_coulomb(mid, 0.0, normal, mu_f, mu_b, mu_l, vs)[0] > share * mu_b * normal
            lo, hi = (mid, hi) if pushed else (lo, mid)
        assert lo == pytest.approx(creep, rel=1e-9)
        assert -most * vs < creep < 0.0

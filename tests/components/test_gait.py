"""The planar gait (components/gait.py), driven by a stroke prescribed in closed form
(tests/gait_models.py), so that nothing here depends on the actuator or body models.

Closed forms (two point contacts at the ends, equal loads, backward friction >> forward):
* straight crawl, switched friction: each cycle the rear anchors while the body extends and the
  front anchors while it contracts, so every point advances by exactly the stroke L_max - L_min
  per cycle, up to the stick band's creep (<= v_st mu / mubar);
* the regularised law loses the creep of the anchoring contact, v_s atanh-like in the
  transmitted force (components.friction: the regularised law's creep_velocity), at most |creep(mu_f N)| x T per cycle;
* with a pinned rear and a front that slides only along its own tangent (lateral stick), the
  chord heading theta = psi + alpha/2 turns at theta' = (c'/c) tan(alpha/2) (c = L sinc(alpha/2) the
  chord) while extending, and at -(c'/c) tan(alpha/2) while contracting with the front pinned: per
  cycle of an in-phase stroke Delta psi = 2 int tan(alpha/2) d ln c. For a constant bending angle
  that is 2 tan(alpha/2) ln(L_max/L_min) and the path is a circle; for a constant curvature
  (alpha proportional to L) it is exactly alpha_max - alpha_min (docs/facts.md Gaps 7).
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

import cosim
from cosim.compiler.assembly import Connection
from cosim.core.errors import SceneError
from cosim.io.scene import Experiment, Scene, SolverSettings, loads
from cosim.components.feet import STANDARD_GRAVITY
from cosim.components.friction import AXIS_LAWS, coupled_coulomb, coupled_parts
from cosim.components.gait import PlanarGait, PlanarGaitParams, arc_point, sinc
from gait_models import PrescribedStroke, PrescribedStrokeParams, stroke_values

SHAPE = ("length", "length_rate", "bending", "bending_rate")
ANCHORED = dict(forward_friction=0.1, backward_friction=1.0, lateral_friction=1.0)   # mu_b >> mu_f
N_EACH = 0.5 * 0.2 * STANDARD_GRAVITY          # half the 0.2 kg robot's weight on each contact
regularised_coulomb, creep_velocity = AXIS_LAWS["regularised"].force, AXIS_LAWS["regularised"].creep_velocity


def creep_per_cycle(period=1.0, **friction):
    """Bound on how far a stuck contact of the switched law moves in one cycle: its stick velocity is
    at most the band edge v_st mu / mubar (the larger coefficient), for at most the whole cycle."""
    p = PlanarGaitParams(**{**ANCHORED, **friction})
    mus = (p.forward_friction, p.backward_friction, p.lateral_friction)
    mean = min(0.5 * (p.forward_friction + p.backward_friction), p.lateral_friction)
    return p.stick_velocity * max(mus) / mean * period


def gait_run(friction="switched", cycles=2, rtol=1e-8, stroke=None, gait=None, backend="native",
             interval=0.05, solver=None):
    st = PrescribedStroke("stroke", PrescribedStrokeParams(**(stroke or {})))
    g = PlanarGait("gait", PlanarGaitParams(friction=friction, **(gait or {})))
    scene = Scene("gait", "", [st, g], [Connection(f"stroke.{n}", f"gait.{n}") for n in SHAPE],
                  SolverSettings(rtol=rtol, **(solver or {})),
                  Experiment(duration=cycles * st.params.period, output_interval=interval))
    return cosim.run(scene, backend=backend)


def at_cycles(r, name, period=1.0):
    """Values of ``name`` at the ends of whole cycles (output times k * period)."""
    t = np.asarray(r.time)
    idx = [int(np.argmin(abs(t - k * period))) for k in range(int(round(t[-1] / period)) + 1)]
    assert np.allclose(t[idx], period * np.arange(len(idx)), atol=1e-12)
    return np.asarray(r[name])[idx]


# -- straight crawling ------------------------------------------------------------------------------

@pytest.mark.parametrize("backend", ["native", "reference"])
def test_switched_anchoring_moves_exactly_the_stroke_per_cycle(backend):
    r = gait_run("switched", cycles=3, gait=ANCHORED, backend=backend)
    stroke = 0.154 - 0.14
    p = PlanarGaitParams(**ANCHORED)
    # creep bound: a stuck contact moves at most at its band edge v_st mu / mubar (backward for the
    # anchor: mu_b), for at most the whole cycle
    mean = 0.5 * (p.forward_friction + p.backward_friction)
    creep = p.stick_velocity * p.backward_friction / mean * 1.0
    for name in ("gait.x", "gait.front_x", "gait.centre_x"):
        advance = np.diff(at_cycles(r, name))
        assert np.all(np.abs(advance - stroke) <= creep + 1e-9), (name, advance - stroke, creep)
    assert np.abs(r["gait.y"]).max() < 1e-12 and np.abs(r["gait.heading"]).max() < 1e-12
    # the anchors swap once per half cycle: front slips (extension), then the rear (contraction)
    names = list(r.event_name)
    assert names[:4] == ["axial_1_slip_positive", "axial_1_stick_positive", "axial_0_slip_positive",
                         "axial_0_stick_positive"]
    assert len(names) == 4 * 3
    assert r.attrs["stats"]["reinits"] >= len(names)


def test_regularised_crawl_loses_the_measured_creep_and_agrees_with_switched():
    cycles = 3
    reg = gait_run("regularised", cycles=cycles, gait=ANCHORED)
    sw = gait_run("switched", cycles=cycles, gait=ANCHORED)
    stroke = 0.154 - 0.14
    p = PlanarGaitParams(**ANCHORED)
    # the anchor transmits at most the slider's Coulomb force mu_f N (the law is monotone), so it
    # creeps backward at most at |creep_velocity(mu_f N)|; it anchors for the whole cycle (rear while
    # extending, front while contracting): the loss per cycle is at most that speed x T
    bound = abs(creep_velocity(p.forward_friction * N_EACH, N_EACH, p.forward_friction, p.backward_friction,
                               p.slip_velocity)) * 1.0
    # ~ v_s atanh(F / (mu_b N)), 16 % more: the smoothed |tanh| lowers the law at small T
    assert bound == pytest.approx(p.slip_velocity * math.atanh(0.1), rel=0.2)
    loss = stroke - np.diff(at_cycles(reg, "gait.x"))
    # measured: the slider runs at v >> v_s except near the turnarounds, so the loss is 0.9992 of
    # the bound (1.1653e-5 of 1.1662e-5 m per cycle), never above it
    assert np.all(loss <= bound) and np.all(loss >= 0.99 * bound), (loss, bound)
    # regularised and switched agree within the regularised model's creep (plus the switched stick band)
    sw_creep = p.stick_velocity * p.backward_friction / (0.5 * (p.forward_friction + p.backward_friction))
    gap = np.abs(np.asarray(reg["gait.x"]) - np.asarray(sw["gait.x"]))
    t = np.asarray(reg.time)
    assert np.all(gap <= (bound + sw_creep) * (t + 1.0))   # the bound accumulated up to the current cycle
    loss_sw = stroke - np.diff(at_cycles(sw, "gait.x"))
    assert gap[-1] == pytest.approx(cycles * (loss.mean() - loss_sw.mean()), rel=1e-3)


def test_isotropic_friction_extends_about_the_middle():
    # mu_f = mu_b: neither end anchors; the body stretches symmetrically, both axial contacts slide
    # (fewer stuck components than pose freedoms: the slip viscosity decides) and the middle stays put
    r = gait_run("switched", cycles=2, gait=dict(forward_friction=0.5, backward_friction=0.5))
    centre = np.asarray(r["gait.x"]) + 0.5 * np.asarray(r["stroke.length"])
    p = PlanarGaitParams()
    assert np.abs(centre - 0.07).max() < 10 * 1e-8 * p.rate_scale * 2.0    # the rates' tolerance x duration
    assert len(r.event_name) <= 4 * 2 * 2 + 2      # no chatter: a handful of switches per cycle


# -- turning ------------------------------------------------------------------------------------------

def chord(length, bending):
    return length * sinc(0.5 * bending)


def predicted_turn(l0, l1, a0, a1):
    """Delta psi per cycle, 2 int tan(alpha/2) d ln c along the in-phase path (module docstring)."""
    def integrand(s):
        # d ln c / ds = L'/L + (alpha'/2) (cot u - 1/u), u = alpha/2: the log-derivative of sinc
        length, bending = l0 + (l1 - l0) * s, a0 + (a1 - a0) * s
        u = 0.5 * bending
        dlog_sinc = -u / 3.0 - u ** 3 / 45.0 if abs(u) < 1e-3 else 1.0 / math.tan(u) - 1.0 / u
        return math.tan(u) * ((l1 - l0) / length + 0.5 * (a1 - a0) * dlog_sinc)
    return 2.0 * quad(integrand, 0.0, 1.0, epsabs=1e-14, epsrel=1e-12)[0]


def test_constant_bending_gives_a_circle_of_the_predicted_radius():
    alpha, l0, l1 = 0.2, 0.14, 0.154
    cycles = 4
    r = gait_run("switched", cycles=cycles, gait=ANCHORED,
                 stroke=dict(min_bending=alpha, max_bending=alpha))
    turn = 2.0 * math.tan(alpha / 2) * math.log(l1 / l0)
    assert predicted_turn(l0, l1, alpha, alpha) == pytest.approx(turn, rel=1e-9)
    psi = at_cycles(r, "gait.heading")
    cmax, cmin = chord(l1, alpha), chord(l0, alpha)
    creep = creep_per_cycle()
    # tolerances: the stick band's creep (2 stuck lateral ends: an angle of at most 2 creep / chord)
    np.testing.assert_allclose(np.diff(psi), turn, rtol=0, atol=2 * creep / cmin)
    # per cycle the rear moves by c_max e(tau) - c_min e(2 tau) (tau = turn / 2) in the frame of the
    # cycle's start: a rigid rotation by `turn` about a fixed centre at radius R
    step = math.sqrt(cmax ** 2 + cmin ** 2 - 2 * cmax * cmin * math.cos(turn / 2))
    radius = step / (2 * math.sin(turn / 2))
    xs, ys = at_cycles(r, "gait.x"), at_cycles(r, "gait.y")
    np.testing.assert_allclose(np.hypot(np.diff(xs), np.diff(ys)), step, rtol=0, atol=2 * creep)
    # the centre: from the first three rear positions (circumcentre); every cycle end on the circle
    (ax, ay), (bx, by), (cx, cy) = (xs[0], ys[0]), (xs[1], ys[1]), (xs[2], ys[2])
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax ** 2 + ay ** 2) * (by - cy) + (bx ** 2 + by ** 2) * (cy - ay) + (cx ** 2 + cy ** 2) * (ay - by)) / d
    uy = ((ax ** 2 + ay ** 2) * (cx - bx) + (bx ** 2 + by ** 2) * (ax - cx) + (cx ** 2 + cy ** 2) * (bx - ax)) / d
    # the creep per cycle moves the centre of a 1.4 m circle by ~ radius x angle error
    np.testing.assert_allclose(np.hypot(xs - ux, ys - uy), radius, rtol=0, atol=radius * 4 * creep / cmin)
    # small angles: R ~ stroke / turn = 0.014 m / (2 tan(0.1) ln 1.1) = 0.73 m
    assert radius == pytest.approx((l1 - l0) / turn, rel=0.02) and radius == pytest.approx(0.73, abs=0.01)
    assert uy > 0                                   # + alpha turns left


def test_constant_curvature_turns_by_the_bending_swing_per_cycle():
    # docs/facts.md Gaps 7: Delta psi = alpha_max - alpha_min per cycle; exact for an arc that grows
    # along its own circle (alpha / L constant): the rear's heading holds while it anchors
    kappa, l0, l1 = 0.8, 0.14, 0.154          # 1/m: alpha from 0.112 to 0.1232 rad
    r = gait_run("switched", cycles=3, gait=ANCHORED,
                 stroke=dict(min_bending=kappa * l0, max_bending=kappa * l1))
    swing = kappa * (l1 - l0)
    assert predicted_turn(l0, l1, kappa * l0, kappa * l1) == pytest.approx(swing, rel=1e-9)
    bound = 2 * creep_per_cycle() / chord(l0, kappa * l0)     # two stuck lateral ends (see the circle)
    for name in ("gait.heading", "gait.mean_heading", "gait.front_heading"):
        np.testing.assert_allclose(np.diff(at_cycles(r, name)), swing, rtol=0, atol=bound)
    assert bound < 3e-2 * swing
    # while the rear anchors (first half cycle) its heading does not move
    t = np.asarray(r.time)
    assert np.abs(np.asarray(r["gait.heading"])[t <= 0.5]).max() < bound


def test_in_phase_bending_turns_by_the_chord_integral_not_the_swing():
    # a bending swing not proportional to the length: Delta psi = 2 int tan(alpha/2) d ln c, which
    # for a sector-like law (bending grows faster than the length) is well below alpha_max - alpha_min
    l0, l1, a0, a1 = 0.14, 0.154, 0.08, 0.16
    r = gait_run("switched", cycles=2, gait=ANCHORED,
                 stroke=dict(min_bending=a0, max_bending=a1))
    turn = predicted_turn(l0, l1, a0, a1)
    np.testing.assert_allclose(np.diff(at_cycles(r, "gait.heading")), turn, rtol=0,
                               atol=2 * creep_per_cycle() / chord(l0, a0))
    assert turn < 0.2 * (a1 - a0)



# -- wide feet and the coupled law ---------------------------------------------------------------------

def wide_feet(half_width, **friction):
    """Two feet per end at +-half_width (a foot the body's width across), equal loads, coupled law."""
    return dict(coupling="velocity", contact_positions=(0.0, 0.0, 1.0, 1.0),
                contact_offsets=(half_width, -half_width, half_width, -half_width),
                contact_loads=(1.0, 1.0, 1.0, 1.0), **friction)


def test_the_coupled_law_is_the_axial_law_along_an_axis_monotone_and_symmetric():
    n, mf, mb, ml, vs = 0.49, 0.1, 0.8, 0.3, 1e-4
    iso, ratchet, extra = coupled_parts(mf, mb, ml)
    rng = np.random.default_rng(7)
    for v in rng.normal(0.0, 5e-4, 50):
        fa, fl = coupled_coulomb(float(v), 0.0, n, mf, mb, ml, vs)
        assert fa == pytest.approx(regularised_coulomb(float(v), n, mf, mb, vs), rel=1e-12, abs=1e-15)
        fa, fl = coupled_coulomb(0.0, float(v), n, mf, mb, ml, vs)
        assert fl == pytest.approx(regularised_coulomb(float(v), n, ml, ml, vs), rel=1e-12, abs=1e-15)
    h = 1e-9
    for va, vl in rng.normal(0.0, 5e-4, (200, 2)):
        fa, fl = coupled_coulomb(float(va), float(vl), n, mf, mb, ml, vs)
        assert fa * va + fl * vl <= 0.0                               # friction never feeds the body
        assert -mb * n * (1 + 1e-12) <= fa <= mb * n * (1 + 1e-12) and abs(fl) <= ml * n * (1 + 1e-12)
        # the Jacobian dF/dv (central differences) is symmetric and negative definite: the law is the
        # gradient of a concave potential, so the quasi-static balance is well posed
        jac = np.empty((2, 2))
        for k, dv in enumerate(((h, 0.0), (0.0, h))):
            plus = coupled_coulomb(float(va) + dv[0], float(vl) + dv[1], n, mf, mb, ml, vs)
            minus = coupled_coulomb(float(va) - dv[0], float(vl) - dv[1], n, mf, mb, ml, vs)
            jac[:, k] = (np.subtract(plus, minus)) / (2 * h)
        assert jac[0, 1] == pytest.approx(jac[1, 0], rel=1e-5, abs=1e-6 * np.abs(jac).max())
        assert np.linalg.eigvalsh(0.5 * (jac + jac.T)).max() < 0.0
    # a contact sliding fast forward drags sideways only by the isotropic part's share of its drift
    # (plus the extra lateral friction, zero when mu_l = mu_0), where the independent axes drag with
    # nearly mu_l N as soon as the drift exceeds v_s
    fa, fl = coupled_coulomb(1e-2, 1e-3, n, mf, mb, iso, vs)
    assert fl == pytest.approx(-iso * n * 1e-3 / math.hypot(1e-2, 1e-3, vs), rel=1e-12)
    assert abs(regularised_coulomb(1e-3, n, iso, iso, vs)) > 8 * abs(fl)
    # saturated: mu_f forward, mu_b backward (ratchet g(1) = (1 + d - sqrt(1 + d^2)) / 2, g(-1) = g(1) - 1)
    d = 0.05
    high = 0.5 * (1 + d - math.sqrt(1 + d * d))
    assert (iso, ratchet, extra) == pytest.approx((mf - high * ratchet, (mb - mf) / (1 - 2 * high), ml - iso),
                                                  rel=1e-14)

@pytest.mark.slow
@pytest.mark.parametrize("stroke", [dict(min_bending=0.08, max_bending=0.16), dict(min_bending=0.0, max_bending=0.1)],
                         ids=["sector-like", "from-straight"])
def test_a_wide_anchored_foot_turns_by_the_bending_swing(stroke):
    # docs/facts.md Gaps 7: an anchored end that keeps its orientation turns the robot by alpha_max -
    # alpha_min per cycle, whatever alpha(L) (here alpha grows much faster than L, where point
    # contacts pivot and give the far smaller chord integral). Two feet 10 cm apart per end, coupled
    # law: turning the anchored pair takes (mu_b + mu_f) N w of friction moment, more than the
    # sliding end's sideways drag can put on it, so the anchored end only creeps: its pair turns at
    # (v_left - v_right) / 2w with each creep below v_s (forces below 1/sqrt(2) of the limit), which
    # bounds the error per cycle by v_s T / w, and the error falls with v_s
    # (sideways the feet are the isotropic rubber mu_0 alone: a sliding foot's drag is then in
    # proportion to its drift; an extra saturated lateral friction drags with Delta_l N at once and
    # turns the anchored pair: mu_l = 1 keeps under a third of the swing)
    swing = stroke["max_bending"] - stroke["min_bending"]
    errors = {}
    iso = coupled_parts(0.1, 1.0, 1.0)[0]
    for vs in (1e-4, 1e-5):
        r = gait_run("regularised", cycles=2, rtol=1e-8, stroke=stroke,
                     gait=wide_feet(0.05, forward_friction=0.1, backward_friction=1.0, lateral_friction=iso,
                                    slip_velocity=vs))
        turn = np.diff(at_cycles(r, "gait.heading"))
        errors[vs] = np.abs(turn - swing).max()
        assert errors[vs] <= vs * 1.0 / 0.05
    assert errors[1e-5] < errors[1e-4] / 5
    # the same law on point feet pivots: far below the swing
    r = gait_run("regularised", cycles=1, rtol=1e-8, stroke=stroke,
                 gait=dict(coupling="velocity", forward_friction=0.1, backward_friction=1.0, lateral_friction=1.0))
    assert abs(at_cycles(r, "gait.heading")[-1]) < 0.3 * swing


@pytest.mark.slow
def test_a_narrower_foot_or_more_lateral_drag_keeps_less_of_the_swing():
    # between the pivot and the rigid anchor: the share of the swing kept grows with the foot's width
    # and falls as the sliding end's lateral friction grows (its drag turns the anchored pair)
    stroke = dict(min_bending=0.08, max_bending=0.16)
    kept = {}
    for half, ml in ((0.0, 0.3), (0.01, 0.3), (0.02, 0.3), (0.02, 1.0), (0.05, 0.3)):
        gait = wide_feet(half, forward_friction=0.3, backward_friction=1.0, lateral_friction=ml)
        if half == 0.0:
            gait.update(contact_positions=(0.0, 1.0), contact_offsets=(0.0, 0.0), contact_loads=(1.0, 1.0))
        r = gait_run("regularised", cycles=1, rtol=1e-7, stroke=stroke, gait=gait)
        kept[half, ml] = at_cycles(r, "gait.heading")[-1] / 0.08
    assert kept[0.0, 0.3] < kept[0.01, 0.3] < kept[0.02, 0.3] < kept[0.05, 0.3] < 1.0
    assert kept[0.02, 1.0] < kept[0.02, 0.3]


@pytest.mark.slow
def test_compliant_bending_balances_the_ground_moment_and_tends_to_the_imposed_bending():
    # body_bending = "compliant": the arc bends by alpha + beta with K_b beta + c_b beta' = the ground's
    # generalised force on the bending (= -bending_moment). Virtual power with the arc's own bending rate; the
    # deflection is linear in 1/K_b once small, so the heading's departure from the imposed run falls
    # ~10x for a 10x stiffer body (measured 11.0x from 0.5 to 5 N m/rad, 12.6x from 5 to 50)
    stroke = dict(min_bending=0.08, max_bending=0.16)
    feet = wide_feet(0.02, forward_friction=0.3, backward_friction=1.0, lateral_friction=0.3)
    imposed = gait_run("regularised", cycles=1, rtol=1e-8, stroke=stroke, gait=feet, interval=0.01)
    departure = {}
    for kb in (0.5, 5.0):
        r = gait_run("regularised", cycles=1, rtol=1e-8, stroke=stroke, interval=0.01,
                     gait=dict(feet, body_bending="compliant", bending_stiffness=kb))
        beta = np.asarray(r["gait.bending_deflection"])
        cb = PlanarGaitParams().bending_damping
        np.testing.assert_allclose(kb * beta + cb * np.asarray(r["gait.deflection_rate"]),
                                   -np.asarray(r["gait.bending_moment"]), rtol=0, atol=1e-6 * kb)
        np.testing.assert_allclose(r["gait.arc_bending"], np.asarray(r["stroke.bending"]) + beta, rtol=0, atol=1e-15)
        work = np.asarray(r["gait.axial_force"]) * r["stroke.length_rate"] + np.asarray(r["gait.bending_moment"]) * (
            np.asarray(r["stroke.bending_rate"]) + r["gait.deflection_rate"])
        power = np.asarray(r["gait.dissipation"])
        np.testing.assert_allclose(power, work, rtol=0, atol=2e-3 * power.max())
        departure[kb] = np.abs(np.asarray(r["gait.heading"]) - imposed["gait.heading"]).max()
        assert np.abs(beta).max() > 0.0
    assert departure[5.0] == pytest.approx(departure[0.5] / 10, rel=0.2)

# -- energy -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("friction", ["regularised", "switched"])
def test_dissipation_is_the_shape_work_against_the_ground(friction):
    # virtual power: with the pose's generalised forces balanced, the friction power equals
    # axial_force L' + bending_moment alpha' (the body's work against the ground), at every output
    r = gait_run(friction, cycles=2, gait=ANCHORED, stroke=dict(min_bending=0.05, max_bending=0.15),
                 interval=0.01)
    work = np.asarray(r["gait.axial_force"]) * r["stroke.length_rate"] + \
        np.asarray(r["gait.bending_moment"]) * r["stroke.bending_rate"]
    power = np.asarray(r["gait.dissipation"])
    assert power.min() >= -1e-12
    # at the output times the rates are interpolated between steps (error ~ their tolerance
    # rtol x rate_scale), so the balance holds there only to the stiffest slope (stick: N mubar /
    # v_st; tanh: N mu / v_s) times that error, times the sliding speed (x 10: interpolation constant)
    p = PlanarGaitParams(friction=friction, **ANCHORED)
    width = p.stick_velocity if friction == "switched" else p.slip_velocity
    slope = N_EACH * max(p.backward_friction, p.lateral_friction) / width
    defect = 10 * slope * 1e-8 * p.rate_scale * np.abs(r["stroke.length_rate"]).max()
    np.testing.assert_allclose(power, work, rtol=0, atol=defect)
    assert defect < 1e-2 * power.max()
    # the dissipated energy is the integral of the power (trapezoid on a 10 ms grid: 1e-3)
    t = np.asarray(r.time)
    np.testing.assert_allclose(r["gait.dissipated"][-1], np.trapezoid(power, t), rtol=2e-3)


def test_switched_crawl_dissipates_the_coulomb_work():
    # per cycle: mu_f N over the stroke at the front (extending) and at the rear (contracting), plus
    # the slip viscosity's eta int L'^2 dt; the stuck anchor adds < mu_f N x its creep
    r = gait_run("switched", cycles=2, gait=ANCHORED)
    p = PlanarGaitParams(**ANCHORED)
    stroke = 0.154 - 0.14
    eta = N_EACH * 0.5 * (p.forward_friction + p.backward_friction) / p.viscous_velocity
    sp = PrescribedStrokeParams()
    viscous = quad(lambda t: stroke_values(sp, t)["length_rate"] ** 2, 0.0, 1.0)[0]
    expected = 2 * p.forward_friction * N_EACH * stroke + eta * viscous
    per_cycle = np.diff(at_cycles(r, "gait.dissipated"))
    np.testing.assert_allclose(per_cycle, expected, rtol=1e-4)
    assert eta * viscous < 0.02 * expected      # the viscosity is a small correction (1.9 % here)
    # axial_force while extending is the sliding front's Coulomb force (+ its viscosity)
    k = int(np.argmin(abs(np.asarray(r.time) - 0.25)))
    v = r["gait.axial_velocity_1"][k]
    assert r["gait.axial_force"][k] == pytest.approx(p.forward_friction * N_EACH + eta * v, rel=1e-4)


# -- kinematics and input checks ------------------------------------------------------------------------

def test_body_point_is_the_arc_in_the_rear_frame_and_the_contact_geometry_is_structural():
    """body_point: the closed-form arc (radius L / alpha) in the rear end's frame, offsets along the
    local normal; and the contacts' geometry is structural (numbers in the equations): bind refuses it,
    naming the key, while a parameter of the law still binds."""
    from cosim.components.gait import body_point
    from cosim.compiler.assembly import assemble
    from cosim.io.scene import bundled, load
    length, alpha, sigma, w = 0.14, 0.3, 0.7, 0.02
    radius, turn = length / alpha, sigma * alpha
    px, py, tc, ts = body_point(length, alpha, sigma, w)
    assert px == pytest.approx(radius * math.sin(turn) - w * math.sin(turn), rel=1e-13)
    assert py == pytest.approx(radius * (1.0 - math.cos(turn)) + w * math.cos(turn), rel=1e-13)
    assert (tc, ts) == pytest.approx((math.cos(turn), math.sin(turn)), rel=1e-14)
    assert body_point(length, 0.0, sigma, w) == pytest.approx((sigma * length, w, 1.0, 0.0), abs=1e-16)
    scene = load(bundled("crawler"))
    system = assemble(scene.components, scene.connections)
    with pytest.raises(SceneError) as info:
        system.bind({"gait.contact_offsets": (0.03, -0.03, 0.03, -0.03)})
    assert "components.gait.params.contact_offsets" in str(info.value) and "structural" in str(info.value)
    assert system.bind({"gait.backward_friction": 0.9}).params is not None


def test_arc_points_and_outputs_follow_the_arc():
    x, y, h, length, alpha = 0.1, -0.2, 0.3, 0.15, 0.4
    fx, fy, fh = arc_point(x, y, h, length, alpha, 1.0)
    radius = length / alpha
    # closed form of a circular arc: centre to the left of the rear at distance R
    ox, oy = x - radius * math.sin(h), y + radius * math.cos(h)
    assert math.hypot(fx - ox, fy - oy) == pytest.approx(radius, rel=1e-14)
    assert fh == pytest.approx(h + alpha)
    # small angles: the series branch agrees with sin(u)/u
    assert sinc(0.0099999) == pytest.approx(math.sin(0.0099999) / 0.0099999, rel=1e-15)
    assert sinc(0.01) == pytest.approx(math.sin(0.01) / 0.01, rel=1e-15)
    r = gait_run("regularised", cycles=1, stroke=dict(min_bending=0.1, max_bending=0.3), interval=0.1)
    for k in range(len(r.time)):
        ex, ey, eh = arc_point(r["gait.x"][k], r["gait.y"][k], r["gait.heading"][k], r["stroke.length"][k],
                               r["stroke.bending"][k], 1.0)
        assert (r["gait.front_x"][k], r["gait.front_y"][k], r["gait.front_heading"][k]) == \
            pytest.approx((ex, ey, eh), rel=1e-12, abs=1e-15)


SCENE = """
[meta]
name = "gait"
[experiment]
duration = "1 s"
output_interval = "10 ms"
[components.gait]
type = "planar_gait"
params = {{ {params} }}
"""


@pytest.mark.parametrize("params, key, fragment", [
    ("contact_positions = [0.0]", "contact_positions", "at least two contacts"),
    ("contact_positions = [0.0, 0.5, 1.0]", "contact_offsets", "one offset and one load per contact"),
    ("contact_positions = [0.0, 1.5]", "contact_positions[1]", "must be at most 1"),
    ("contact_loads = [0.0, 1.0]", "contact_loads", "at least two distinct contact points"),
    ("contact_loads = [-1.0, 1.0]", "contact_loads", "non-negative"),
    ('friction = "regularised", forward_friction = 0.01, backward_friction = 1.0', "forward_friction", "below 39"),
    ('friction = "sticky"', "friction", "sticky"),
    ("mass = -0.2", "mass", "positive"),
    ('friction = "switched", coupling = "velocity"', "coupling", "friction = 'regularised'"),
    ('sigmoid = "tanh", coupling = "velocity"', "coupling", "sigmoid = 'algebraic'"),
    ('body_bending = "compliant", bending_stiffness = 0', "bending_stiffness", "positive"),
    ('coupling = "velocity", forward_friction = 0.1, backward_friction = 0.8, lateral_friction = 0.05',
     "lateral_friction", "isotropic part"),
    ('coupling = "velocity", forward_friction = 0.5, backward_friction = 0.3', "backward_friction", "ratchet"),
])
def test_bad_gait_parameters_are_refused_naming_the_key(params, key, fragment):
    with pytest.raises(SceneError) as info:
        loads(SCENE.format(params=params))
    text = str(info.value)
    assert key in text and fragment in text, text


# -- robustness of the switched law -------------------------------------------------------------------

def test_a_heavy_front_anchors_both_ways_and_nothing_advances():
    # loads 1 : 8 (rear : front), mu_f 0.3, mu_b 1: extending, the rear's backward limit (1 x 1)
    # is below the front's forward one (0.3 x 8), so the rear slides back; contracting, the front
    # holds again (1 x 8 > 0.3 x 1): the front never moves, the rear only oscillates
    gait = dict(forward_friction=0.3, backward_friction=1.0, contact_loads=(1.0, 8.0))
    rear_n, front_n = 2 * N_EACH / 9, 2 * N_EACH * 8 / 9
    # regularised: the front creeps forward while it holds the rear's backward slip force mu_b N_r,
    # backward while it holds the rear's forward one mu_f N_r
    creeps = [creep_velocity(-1.0 * rear_n, front_n, 0.3, 1.0, 1e-4), creep_velocity(0.3 * rear_n, front_n, 0.3, 1.0, 1e-4)]
    for friction in ("switched", "regularised"):
        r = gait_run(friction, cycles=2, gait=gait)
        front = np.asarray(r["gait.front_x"])
        drift = creep_per_cycle(**gait) * 2 if friction == "switched" else max(abs(c) for c in creeps) * 2
        assert np.abs(front - 0.14).max() <= drift
        np.testing.assert_allclose(at_cycles(r, "gait.x"), 0.0, atol=drift)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["three-contacts", "four-feet", "low-lateral", "anti-phase", "offset-loads"])
def test_switched_gait_stays_consistent_on_awkward_layouts(case):
    # statically indeterminate anchoring (more stuck contacts than freedoms), lateral slip, bending
    # against the extension: every run completes, its modes match the motion (diagnose() would warn,
    # and warnings fail this suite), switches stay few (no chatter), and the switched and regularised
    # laws agree on the advance to within their creep
    gait, stroke = dict(ANCHORED), dict(min_bending=0.05, max_bending=0.25)
    if case == "three-contacts":
        gait.update(contact_positions=(0.0, 0.5, 1.0), contact_offsets=(0.0, 0.0, 0.0), contact_loads=(1.0, 1.0, 1.0))
    elif case == "four-feet":
        gait.update(contact_positions=(0.0, 0.0, 1.0, 1.0), contact_offsets=(0.02, -0.02, 0.02, -0.02),
                    contact_loads=(1.0, 1.0, 1.0, 1.0))
    elif case == "low-lateral":
        gait.update(lateral_friction=0.05)
    elif case == "anti-phase":
        stroke = dict(min_bending=0.25, max_bending=0.05)
    else:
        gait.update(contact_loads=(1.0, 2.0))
    sw = gait_run("switched", cycles=2, gait=gait, stroke=stroke)
    reg = gait_run("regularised", cycles=2, gait=gait, stroke=stroke)
    n = len(gait.get("contact_positions", (0, 1)))
    assert len(sw.event_name) <= 2 * 8 * n          # a handful of switches per contact and cycle
    assert sw.attrs["stats"]["steps"] < 5000
    advance_sw = np.hypot(*(np.diff(at_cycles(sw, f"gait.{c}")) for c in "xy"))
    advance_reg = np.hypot(*(np.diff(at_cycles(reg, f"gait.{c}")) for c in "xy"))
    assert np.all(advance_sw > 0.5 * 0.014)         # it crawls
    # regularised creep: at most |creep(mu N)| per anchored contact for the cycle, v_s atanh(...)
    # regularised creep: anchored contacts hold at most the weight times the sliding coefficient;
    # a generous per-cycle bound is the creep of a contact at half its limit, for two anchored ends
    bound = 2 * abs(creep_velocity(0.5 * N_EACH, N_EACH, 1.0, 1.0, 1e-4))
    np.testing.assert_allclose(advance_reg, advance_sw, rtol=0, atol=bound)


def test_diagnose_reports_a_missed_switch():
    g = PlanarGait("gait", PlanarGaitParams(friction="switched"))
    t = np.linspace(0.0, 1.0, 5)
    values = {}
    for k in range(2):
        for axis in ("axial", "lateral"):
            values[f"{axis}_{k}"] = np.zeros(5, dtype=np.int32)
            values[f"{axis}_velocity_{k}"] = np.zeros(5)
            values[f"{axis}_friction_{k}"] = np.zeros(5)
    assert g.diagnose(t, values) == []
    values["axial_1"][3] = 2                     # sliding backward ...
    values["axial_velocity_1"][3] = 0.01          # ... while moving forward
    (finding,) = g.diagnose(t, values)
    assert "contact 1 (axial)" in finding and "t = 0.75" in finding and "slip_negative" in finding
    values["axial_1"][3] = 0
    values["axial_velocity_1"][3] = 0.0
    values["lateral_friction_0"][1] = 2.0        # stuck beyond its Coulomb limit (0.98 N)
    (finding,) = g.diagnose(t, values)
    assert "contact 0 (lateral)" in finding and "stick" in finding


def test_a_stick_band_below_the_rates_tolerance_ends_cleanly():
    # hostile: a stick band (1e-12 m/s) far below what the rates are resolved to (rtol 1e-4 x 0.01
    # m/s): the run must end, with a clear message naming the gait or a diagnosis, never hang
    # (what happens: a switch is taken on noise; either the run stops with a solver error, or it
    # completes and diagnose() names the contact, the time and the remedy)
    import warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            r = gait_run("switched", cycles=2, rtol=1e-4, gait=dict(ANCHORED, stick_velocity=1e-12))
        except cosim.core.errors.SolverError as exc:
            # (since the rescue checks: a consistent re-initialisation fails after a noise switch;
            # the core's message for that names the time, not yet the component)
            assert "gait" in str(exc) or "consistent initialisation failed" in str(exc)
        else:
            assert r.attrs["stats"]["steps"] < 100000
            messages = [str(w.message) for w in caught]
            assert any("component 'gait': switched friction lost track of contact" in m and "stick_velocity" in m
                       for m in messages), messages


# -- driven by a force (as the actuator drives it) ----------------------------------------------------

def force_run(friction, gait=None, cycles=3, rtol=1e-6):
    from gait_models import ForceDrive
    drive, g = ForceDrive("drive"), PlanarGait("gait", PlanarGaitParams(friction=friction, **(gait or {})))
    scene = Scene("force", "", [drive, g], [Connection("drive.length", "gait.length"),
                                            Connection("drive.length_rate", "gait.length_rate"),
                                            Connection("gait.axial_force", "drive.load")],
                  SolverSettings(rtol=rtol), Experiment(duration=float(cycles), output_interval=0.01))
    return cosim.run(scene)


@pytest.mark.parametrize("rtol", [1e-6, 1e-8])
def test_a_force_driven_gait_breaks_away_both_ways_and_the_laws_agree(rtol):
    # A force F sin(2 pi t) of 1 N against the ground and a damper (20 N s/m): each half cycle one
    # contact anchors and the other breaks away when |F| exceeds its Coulomb limit (mu_f N = 0.29 N),
    # the case that defeats a quasi-static contact law numerically. Both laws complete (no warning:
    # the switched modes stay consistent), advance by the same amount up to the regularised creep,
    # and the drive's power goes into the damper and the friction: F L' = c L'^2 + dissipation.
    reg, sw = force_run("regularised", ANCHORED, rtol=rtol), force_run("switched", ANCHORED, rtol=rtol)
    for r in (reg, sw):
        rate = np.asarray(r["drive.length_rate"])
        power = np.asarray(r["drive.force"]) * rate - 20.0 * rate ** 2
        np.testing.assert_allclose(power, r["gait.dissipation"], rtol=0, atol=2e-3 * np.abs(power).max())
        assert np.all(np.diff(at_cycles(r, "gait.x")) > 0.005)          # it crawls forward
    # measured: 8.4e-5 m apart after 3 cycles of 13.5 mm (0.2 %): besides the anchor's creep, the
    # regularised front pre-slides while the force ramps towards its limit (r = F / mu_f N -> 1, creep
    # v_s r / sqrt(1 - r^2)); the switched front holds until the limit
    assert abs(reg["gait.x"][-1] - sw["gait.x"][-1]) < 5e-3 * sw["gait.x"][-1]
    assert len(sw.event_name) <= 4 * 3 + 2 + 4      # four switches a cycle (+ a rescued one or two)


def test_switched_anchor_creeps_by_its_stick_band_only():
    # From rest at rtol 1e-10 (IDA's first step given: see gait.py on restarts of the algebraic rates).
    # The anchor holds the slider's force mu_f N (+ eta v) through its stick slope K = N mubar / v_st,
    # so it creeps at v_st mu_f / mubar while anchoring, all cycle long (rear, then front): the loss
    # per cycle is v_st (mu_f / mubar) T (+ v_st / v_eta x 2 stroke): 1.84618e-6 m predicted,
    # 1.84615e-6 measured
    r = gait_run("switched", cycles=2, gait=ANCHORED, rtol=1e-10, solver={"first_step": 1e-12})
    p = PlanarGaitParams(**ANCHORED)
    mean = 0.5 * (p.forward_friction + p.backward_friction)
    predicted = p.stick_velocity * p.forward_friction / mean * 1.0 + p.stick_velocity / p.viscous_velocity * 2 * 0.014
    loss = 0.014 - np.diff(at_cycles(r, "gait.x"))
    np.testing.assert_allclose(loss, predicted, rtol=1e-3)


class _WrongStart(PlanarGait):
    """A gait started with one contact's axial mode mislabelled as sliding forward (a missed switch)."""

    wrong = "axial_0"

    def initial_mode(self):
        modes = super().initial_mode()
        modes[self.wrong] = 1      # FrictionMode.SLIP_POSITIVE
        return modes


@pytest.mark.parametrize("contact, stroke", [("axial_0", {}), ("axial_1", dict(min_length=0.154, max_length=0.14))],
                         ids=["rear-extending", "front-contracting"])
def test_a_missed_switch_is_taken_by_the_rescue_check(contact, stroke):
    # The anchoring contact starts labelled as sliding forward: its slip law pushes the wrong way and
    # the primary root of that slip (v - v_plus, already negative) never crosses. The rescue check,
    # check_delay after the start (and after every switch), finds the mode inconsistent with the
    # motion and switches it; from then on every cycle advances by the stroke less the stick band's
    # creep, as if started right, and no mode is ever found inconsistent (diagnose() stays silent)
    st = PrescribedStroke("stroke", PrescribedStrokeParams(**stroke))
    g = _WrongStart("gait", PlanarGaitParams(friction="switched", **ANCHORED))
    g.wrong = contact
    scene = Scene("gait", "", [st, g], [Connection(f"stroke.{n}", f"gait.{n}") for n in SHAPE],
                  SolverSettings(rtol=1e-8), Experiment(duration=2.0, output_interval=0.05))
    r = cosim.run(scene)
    names = list(r.event_name)
    assert names[0] == f"{contact}_rescue_stick_positive" and sum("rescue" in n for n in names) == 1, names
    assert r.event_time[0] < 1e-4
    np.testing.assert_allclose(np.diff(at_cycles(r, "gait.x")), 0.014, rtol=0, atol=creep_per_cycle())

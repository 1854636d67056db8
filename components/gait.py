"""The planar gait: a quasi-static body on anisotropic frictional contacts (docs/design.md §3, "Feet and
planar gait"; docs/facts.md Gaps 6-7).

Kinematics. The body is a circular arc of length L and total turning (bending) alpha from its rear
end to its front end; L, alpha and their exact rates are inputs (actuator and body). The pose states
are the rear end's position (x, y) and its tangent heading psi. The point at arc fraction sigma (0
rear, 1 front) is

    p(sigma) = (x, y) + sigma L sinc(sigma alpha / 2) e(psi + sigma alpha / 2),
    heading psi + sigma alpha,

e(a) = (cos a, sin a), sinc(u) = sin(u)/u (a series below |u| = 0.01). Contact k sits at arc
fraction sigma_k with a lateral offset w_k (+ to the left, a foot beside the spine). Its velocity
v_k = sum_q (d c_k / d q) q' over q = (x, y, psi, L, alpha) follows from the pose rates and the
shape rates, resolved in the contact's own frame: axial (forward along the local tangent) and
lateral (to the left).

Friction. Each contact carries the normal load N_k = m g f_k / sum(f) (load shares f) and, per axis,
a Coulomb law with direction-dependent coefficients: forward mu_f / backward mu_b axially, mu_l
laterally ([SM] Fig. S2: the feet slide forward easily and anchor backward). Either

* ``friction = "regularised"``: F = -N (mubar T + dmu A(T)), T = S(v / v_s) a sigmoid of width
  v_s, mubar and dmu the mean and half difference of the two coefficients, A(T) = (sqrt(T^2 + d^2)
  - d)/(sqrt(1 + d^2) - d) a smoothed |T| (d = 0.05): smooth, reaching mu_f N and mu_b N for |v|
  >> v_s, and monotone while mu_b / mu_f < 39 (checked). (mu(sign v) S has a kink at v = 0 that
  stalls Newton's iteration where contacts start; docs/performance.md's (mubar + dmu T) T is not
  monotone beyond mu_b = 3 mu_f.) ``sigmoid``: "algebraic" S(x) = x / sqrt(1 + x^2) (default) or
  "tanh". Under a force drive (the actuator pushing), a contact breaking away must be found by
  Newton's iteration on the inverse of S near saturation; tanh's exponentially flat tail takes
  more than IDA's 4 iterations there (measured: a damped force drive stops at the breakaway with
  "corrector convergence failed" unless [solver] max_nonlin_iters >= 10), the algebraic tail does
  not. A contact that Coulomb friction would hold still creeps while transmitting F, at v with
  F(v) = F: about v_s r / sqrt(1 - r^2) (algebraic) or v_s atanh(r) (tanh), r = F / (mu N)
  (``creep_velocity`` of the regularised laws in components/friction.py);
* ``friction = "switched"``: stick/slip as a discrete mode per contact and axis (mode slots
  ``axial_k``, ``lateral_k``: stick, slip_positive, slip_negative), switched by root events: stick
  F = -K v with K = N mubar / v_st (a stick band |v| <= v_st mu / mubar, so the stick velocity,
  the only creep, is bounded by 2 v_st: 1e-5 m/s by default, 10 % of the regularised width); slip
  F = -/+ N mu - eta (v -/+ edge) with a small slip viscosity eta = N mubar / v_eta (v_eta = 10
  m/s: +0.1 % of N mubar per cm/s). A stick contact slips when its force reaches the limit (v
  leaves the band), a slipping one sticks when its velocity re-enters the band. Rescue roots
  (``rescue_*``) a quarter band width beyond each switch take a switch whose root IDA did not
  report (a root at zero on a restart that grazes back, or a re-initialisation that jumped a
  velocity across it); they hold a consistent sign until check_delay (1 us) after every switch and
  the start (the state ``since_switch``, reset by every friction event), so a mode that a
  re-initialisation left inconsistent is switched then, rather than left to run a slip law the
  wrong way. (Measured: the bundled crawler at rtol 1e-8 needs 10 rescues in 30 s and then matches
  its rtol 1e-6 run to 1e-6.) The law is continuous in v, so a switch taken at its root is
  consistent: the re-initialisation after it changes no velocity. The stick slope resolves the
  redundancy of more stuck contacts than the pose has freedoms (statically indeterminate
  anchoring: the load sharing of a stiff contact penalty), the slip viscosity the case of fewer
  (the Coulomb forces alone then cannot balance: the motion accelerates until a sliding contact
  sticks).

Coupling of the axes (``coupling``, regularised law only). ``"axes"`` (default): each axis has its
own sigmoid, so a contact sliding forward resists a sideways drift with nearly the full mu_l N as
soon as the drift exceeds v_s. ``"velocity"``: a rubber foot's isotropic Coulomb friction, whose
force follows the contact's velocity, plus the directional features along the foot's axis
(``friction.coupled_coulomb``): F = -N [mu_0 v / sqrt(v_s^2 + |v|^2) + Delta_b g(S(v_a / v_s)) e_a +
Delta_l S(v_l / v_s) e_l], g(T) = (T - sqrt(T^2 + d^2) + d) / 2 a smoothed min(T, 0) (a ratchet
that resists backward sliding only), S the algebraic sigmoid. mu_0, Delta_b and Delta_l are set so
that the saturated law gives mu_f forward, mu_b backward and mu_l sideways (``friction.coupled_parts``: mu_0 =
mu_f - 0.025 Delta_b, Delta_b = (mu_b - mu_f) / 0.951, Delta_l = mu_l - mu_0 >= 0, checked). Each
part is the gradient of a convex potential, so the law is monotone with a symmetric Jacobian: the
quasi-static balance has one solution and a well-conditioned iteration matrix. (The direction-split
law of Hu et al., PNAS 106, 10081 (2009), F_i = -N mu_i v_i / |v| with per-axis coefficients, is not
a gradient: its Jacobian is not symmetric, and with it the lattice crawler failed at the valve's
events.) A foot sliding forward then drags sideways only ~ N mu_0 v_l / v_a + N Delta_l S(v_l / v_s):
with mu_l = mu_0 (Delta_l = 0), in proportion to its drift.

Wide feet and the heading per cycle. A point contact that anchors pivots freely, and the heading
changes by Delta psi = 2 int tan(alpha/2) d ln c per cycle (c the chord), far below docs/facts.md Gaps
7's alpha_max - alpha_min, which assumes the anchored end keeps its orientation. A foot as wide as
the body (two contacts at +-w per end, ``contact_offsets``) resists turning with the friction
moment of its pair, ~ (mu_b + mu_f) N w / 2, against the sliding end's sideways drag times the body
length. With the independent axes that drag is ~ mu_l N L (the pair pivots unless w is a large
fraction of L: measured, w = 2 cm keeps 10 % more than point feet); with the coupled law and mu_l =
mu_0 it is ~ mu_0 N L v_l / v_a, and the pair holds: w = 5 cm keeps the swing to within v_s T / w
per cycle (the anchored pair's creep; tested; mu_l = 1, a saturated sideways drag, keeps under a
third), w = 2 cm keeps ~80 % of it in the crawler (experiments/crawl_straight.py).

Bending against the ground (``body_bending``). ``"imposed"`` (default): the arc bends exactly as the
input alpha, and the ground's generalised force on the bending (``bending_moment``) acts on nothing.
With wide anchored feet it is no longer small, and an actuator that takes only ``axial_force`` as its
load then meets a balance that is not symmetric: the algebraic rows of the pose rates and the
actuator's extension rate became singular in the pneumatic phototaxis robot (measured: the smallest
singular value of the iteration matrix fell from 1.2 to 0.06 before the corrector failed; rtol,
friction law and sigmoid did not matter). ``"compliant"``: the arc bends by alpha + beta, beta (state
``bending_deflection``, its rate the algebraic ``deflection_rate``) from the body's elastic moment
K_b beta + c_b beta' = Q_alpha, the ground's generalised force on the bending (c_b, ``bending_damping``,
a small viscosity of the body: it keeps the bending rate determined while every foot slides, where
the friction's grip on it is weak; without it the lattice crawler failed a consistent
re-initialisation at a valve event; and with K_b = 1 N m/rad the pneumatic phototaxis robot failed
one at some output intervals, with K_b = 3 and 10 at none of 20 ms to 2 s). The bending rate is then solved
with the pose rates, the iteration matrix is the symmetric friction matrix again, and the ground's
moment is balanced in the body rather than dropped. K_b (``bending_stiffness``) defaults to 10 N m/rad,
stiff: beta stays below 0.012 deg in the crawl and the phototaxis scene and the heading departs from the imposed bending by
O(1/K_b) (tested). A physical K_b is not known: the actuator tube alone (EI/L with E 84 kPa, radii
5 / 8 mm) gives ~2e-3 N m/rad, which would let the ground straighten the body; the kirigami layers,
module beams and rods stiffen it by an unknown amount.

Quasi-static balance (the body's inertia is negligible): the friction forces have no resultant,
written as the generalised forces of the pose, Q_q = sum_k F_k . d c_k / d q = 0 (force balance and
moment balance about the rear end). The balance is rotation invariant, so it is written in the rear
end's frame: contact k at p_k(L, alpha) (``body_point``: the arc in that frame), its velocity
(u - omega p_ky, w + omega p_kx) + dp_k/dL L' + dp_k/d alpha alpha' from the rear end's forward and
leftward velocity (u, w) and the turn rate omega, and the rows sum F_k, p_k x F_k and F_k . dp_k/dq
for the shape. The heading then enters only x' = u cos psi - w sin psi and y' = u sin psi + w cos psi
(one sine and cosine of psi, and of each contact's half turn, per evaluation). The contacts' geometry
(``contact_positions``, ``contact_offsets``) is structural, numbers in the equations: a contact on an
end of the arc or on the spine folds to a few terms. These rows contain the pose rates only through
the friction forces. The pose rates are algebraic variables (velocity_forward, velocity_left,
turn_rate; outputs velocity_x, velocity_y): IDA solves them at every step from the balance,
and they carry their own tolerance atol x rate_scale (turn rate: x 10 / m). As y' of the pose only,
they would be known to ~(the pose's tolerance)/h only, far coarser than the switched law's stick
band, against which its events test them. rate_scale trades two things: recorded stick forces
(outputs, interpolated between steps) are uncertain by the stick slope times that tolerance, N mubar
rtol rate_scale / v_st (2e-2 relative at rtol 1e-6 with the defaults, the regularised law: / v_s);
and after every kink of the rates (the start from rest, each switch) IDA restarts with a zero slope
for them, which needs a first step below ~tolerance / (rate change per second): from rest at rtol
1e-10 IDA's own first step is too long ([solver] first_step = 1e-12 fixes it; tested), at rtol >=
1e-8 it is not, for strokes of ~0.3 m/s^2 (the crawler with the lattice body needs first_step = 1e-9
at rtol 1e-6). The default 0.1 m/s is what the actuator-driven crawler needs (measured: 0.01 m/s
stops it at a valve event with a failed consistent initialisation).

Driving it. The shape rates are inputs, and every contact velocity is a sum of a pose rate and a
shape rate (the front: x' + L'), which nearly cancel at an anchored contact. So the shape rates must
be solved values, to their own tolerance: a component that drives the body by a force (the
actuator's force balance) must make its rate an algebraic variable (rows eps' = r and the balance in
r), not pass on the y' of its state. A y' is known only to ~(its state's tolerance)/h: measured with
a damped force drive (tests/gait_models.py), the y' version stops the regularised law with
"corrector convergence failed" at the first breakaway (the Newton floor of a y' at small h is
eps_machine |y| / h) and lets the switched law take a spurious slip and run away; with the rate
algebraic both laws run and agree
(test_a_force_driven_gait_breaks_away_both_ways_and_the_laws_agree). A rate that a state's own ODE
gives (a module strip's heating) must come from that ODE's right-hand side, not from its y': a y' puts
IDA's cj into the balance rows of the iteration matrix, whose condition then grows as 1/h (measured:
the phototaxis robot's Newton iteration stalled at 0.05 of its tolerance, 20 x what the convergence
test allows, at every step size down to 1e-15 s; ``components.materials``' tension_rate).

Outputs. ``axial_force`` = -Q_L and ``bending_moment`` = -Q_alpha, the generalised forces of the
ground on the body conjugate to the shape (positive: resisting extension / bending), so that the
friction power (``dissipation`` = -sum F . v >= 0) equals axial_force L' + bending_moment alpha'
(virtual power: the pose terms vanish by the balance). ``axial_force`` is the load the ground puts
on the actuator's force balance. The state ``dissipated`` integrates the dissipation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar, NamedTuple

import numpy as np

from cosim.core.component import Component, Equations, Input, Row, Var, param
from cosim.core.expr import cos, derivative, fabs, sin, where
from cosim.components.feet import STANDARD_GRAVITY
from cosim.components.friction import CONTACT_LAWS, FrictionMode, contact_law_name

SINC_SERIES_BELOW = 0.01   # |u| below which sinc uses 1 - u^2/6 + u^4/120 (error < u^6/5040 < 2e-16)


def sinc(u, sin_u=None):
    """sin(u)/u, with its Taylor series near 0 (floats or expressions); ``sin_u``: sin(u) if the caller
    has it (an expression then shares it)."""
    if isinstance(u, float):
        return 1.0 - u * u / 6.0 + u ** 4 / 120.0 if abs(u) < SINC_SERIES_BELOW else math.sin(u) / u
    return where(fabs(u) < SINC_SERIES_BELOW, 1.0 - u * u / 6.0 + u * u * u * u / 120.0,
                 (sin(u) if sin_u is None else sin_u) / u)


def body_point(length, bending, sigma, offset=0.0):
    """The point at arc fraction ``sigma`` of the body arc, shifted by ``offset`` to the left of it, in
    the rear end's frame (x along the rear tangent, y to its left): (px, py, cos(sigma alpha),
    sin(sigma alpha)), the last two the turn of the arc's tangent there (floats or expressions). One
    sine and cosine of the half turn give them all: p = sigma L sinc(h) e(h) + offset (-sin 2h, cos 2h),
    h = sigma alpha / 2."""
    half = 0.5 * sigma * bending
    if isinstance(half, float):
        sh, ch = math.sin(half), math.cos(half)
    else:
        sh, ch = sin(half), cos(half)
    chord = sigma * length * sinc(half, sh)
    turn_sin, turn_cos = 2.0 * sh * ch, 1.0 - 2.0 * sh * sh
    if isinstance(offset, float) and offset == 0.0:
        return chord * ch, chord * sh, turn_cos, turn_sin
    return chord * ch - offset * turn_sin, chord * sh + offset * turn_cos, turn_cos, turn_sin


def body_to_world(x, y, heading, xb, yb):
    """World position of the body-frame point (xb, yb) of a robot at (x, y) heading psi:
    (x + xb cos psi - yb sin psi, y + xb sin psi + yb cos psi). Body frame x forward, y left (floats
    or expressions)."""
    c, s = cos(heading), sin(heading)
    return x + xb * c - yb * s, y + xb * s + yb * c


def arc_point(x, y, heading, length, bending, sigma, offset=0.0):
    """Position (px, py) and tangent heading of the point at arc fraction ``sigma`` of the body arc
    (rear end at (x, y) with tangent ``heading``), shifted by ``offset`` to the left of the arc
    (floats or expressions): :func:`body_point` turned by the heading."""
    bx, by, _, _ = body_point(length, bending, sigma, offset)
    px, py = body_to_world(x, y, heading, bx, by)
    return px, py, heading + sigma * bending


class BodyBending:
    """How the arc bends (``body_bending``): the arc's bending alpha and its rate from the body's
    inputs, and the states, algebraics and rows that add."""

    name: ClassVar[str]
    states: ClassVar[tuple[Var, ...]] = ()
    algebraics: ClassVar[tuple[Var, ...]] = ()
    initial: ClassVar[dict[str, float]] = {}

    def arc(self, s):
        """(alpha, alpha') of the arc. Derivatives are taken with respect to the input symbol
        (d/d alpha of the arc: the chain factor of a deflection is 1)."""
        raise NotImplementedError  # pragma: no cover - interface

    def rows(self, s, generalised_bending, moment_nominal) -> list[Row]:
        """Rows balancing ``generalised_bending``, the ground's generalised force on the bending."""
        return []


class ImposedBending(BodyBending):
    """The arc bends exactly as the body's bending input."""

    name = "imposed"

    def arc(self, s):
        return s.u.bending, s.u.bending_rate


class CompliantBending(BodyBending):
    """The ground's bending moment deflects the arc by beta beyond the body's input (state
    ``bending_deflection``, algebraic ``deflection_rate``)."""

    name = "compliant"
    states = (Var("bending_deflection", "rad", "arc bending beyond the body's input (ground moment / K_b)", 0.01),)
    algebraics = (Var("deflection_rate", "rad/s", "rate of bending_deflection", 0.1),)
    initial = {"bending_deflection": 0.0, "deflection_rate": 0.0}

    def arc(self, s):
        return s.u.bending + s.x.bending_deflection, s.u.bending_rate + s.z.deflection_rate

    def rows(self, s, generalised_bending, moment_nominal):
        # the body's elastic moment K_b beta balances the ground's generalised force on the bending
        p, x, z = s.p, s.x, s.z
        return [Row(s.dx.bending_deflection - z.deflection_rate, 0.1),
                Row(p.bending_stiffness * x.bending_deflection + p.bending_damping * z.deflection_rate
                    - generalised_bending, moment_nominal)]


BODY_BENDINGS: dict[str, BodyBending] = {b.name: b for b in (ImposedBending(), CompliantBending())}


class _ContactMotion(NamedTuple):
    """A contact's place in the rear end's frame, its derivatives by the shape (L, alpha) and its
    sliding velocities along its axis and to its left."""
    px: object
    py: object
    turn_cos: object
    turn_sin: object
    px_length: object
    py_length: object
    px_bending: object
    py_bending: object
    axial: object
    lateral: object


@dataclass(frozen=True, kw_only=True)
class PlanarGaitParams:
    friction: str = param("regularised", unit="", choices=("regularised", "switched"),
                          doc="'regularised' (tanh, width slip_velocity) or 'switched' (stick/slip modes and events)",
                          source="docs/design.md §3")
    coupling: str = param("axes", unit="", choices=("axes", "velocity"),
                          doc="regularised law: 'axes' (each axis its own sigmoid) or 'velocity' (isotropic Coulomb friction "
                              "following the velocity, plus a backward ratchet and extra lateral friction)",
                          source="module docstring (a monotone law: gradients of convex potentials)")
    sigmoid: str = param("algebraic", unit="", choices=("algebraic", "tanh"),
                         doc="the regularised law's sigmoid: x/sqrt(1+x^2) (robust under a force drive) or tanh",
                         source="module docstring (measured: tanh stalls IDA's Newton at a force-driven breakaway)")
    mass: float = param(0.2, unit="kg", positive=True, doc="robot mass m (the contacts share its weight)",
                        source="docs/facts.md Gaps 2 (Est. 0.15-0.24 kg)")
    gravity: float = param(STANDARD_GRAVITY, unit="m/s^2", positive=True, doc="gravitational acceleration g",
                           source="standard gravity (CGPM)")
    forward_friction: float = param(0.3, unit="1", positive=True, doc="Coulomb coefficient mu_f against forward sliding",
                                    source="docs/facts.md Gaps 6 (Est.: silicone feet, 0.3)")
    backward_friction: float = param(1.0, unit="1", positive=True,
                                     doc="Coulomb coefficient mu_b against backward sliding",
                                     source="docs/facts.md Gaps 6 (Est.: 1.0)")
    lateral_friction: float = param(1.0, unit="1", positive=True, doc="Coulomb coefficient mu_l against sideways sliding",
                                    source="Est.: silicone on a lab surface, as backward (docs/facts.md Gaps 6)")
    slip_velocity: float = param(1e-4, unit="m/s", minimum=1e-9, maximum=1.0,
                                 doc="width v_s of the regularised law; creep ~ v_s F/(mu N) for F << mu N",
                                 source="docs/performance.md §1 vs")
    stick_velocity: float = param(1e-5, unit="m/s", minimum=1e-10, maximum=1.0,
                                  doc="stick band v_st of the switched law (stick velocity <= 2 v_st)",
                                  source="numerical: 10 % of the regularised width, 100 x the rates' tolerance at rtol 1e-6")
    viscous_velocity: float = param(10.0, unit="m/s", positive=True,
                                    doc="v_eta of the switched law's slip viscosity N mubar / v_eta",
                                    source="numerical: adds 0.1 % of N mubar per cm/s of sliding")
    check_delay: float = param(1e-6, unit="s", positive=True,
                               doc="switched: delay after a switch at which every mode is checked against its motion",
                               source="numerical: a re-initialisation that left a mode inconsistent runs that long")
    rate_scale: float = param(0.1, unit="m/s", positive=True,
                              doc="scale of the pose rates: their absolute tolerance is atol x rate_scale",
                              source="numerical (module docstring): robust under the actuator's force drive")
    body_bending: str = param("imposed", unit="", choices=("imposed", "compliant"),
                              doc="'imposed': the arc bends exactly as the body's bending input; 'compliant': "
                                  "the ground's bending moment deflects it by beta = bending_moment / K_b",
                              source="module docstring ('Bending against the ground')")
    bending_stiffness: float = param(10.0, unit="N*m/rad", positive=True,
                                     doc="compliant: the body's in-plane bending stiffness K_b against the ground",
                                     source="numerical (module docstring): stiff, the ground bends the arc by "
                                            "0.012 deg in the crawl; a physical value is not known")
    bending_damping: float = param(0.01, unit="N*m*s/rad", minimum=0.0, maximum=1e3,
                                   doc="compliant: the body's bending viscosity c_b (moment c_b x deflection_rate)",
                                   source="numerical (module docstring): c_b / K_b = 1 ms, well below a stroke")
    contact_positions: tuple = param((0.0, 1.0), unit="1", minimum=0.0, maximum=1.0, structural=True,
                                     doc="arc fraction of each contact (0 rear end, 1 front end)",
                                     source="docs/facts.md §1: rear and front feet ([SM] Fig. S2)")
    contact_offsets: tuple = param((0.0, 0.0), unit="m", minimum=-1.0, maximum=1.0, structural=True, doc="lateral offset of each contact (+ left of the arc)",
                                   source="point feet on the spine")
    contact_loads: tuple = param((1.0, 1.0), unit="1", doc="share of the weight on each contact (normalised)",
                                 source="Est.: equal shares")
    initial_x: float = param(0.0, unit="m", minimum=-100.0, maximum=100.0, doc="rear end x at t = 0",
                             source="origin")
    initial_y: float = param(0.0, unit="m", minimum=-100.0, maximum=100.0, doc="rear end y at t = 0",
                             source="origin")
    initial_heading: float = param(0.0, unit="rad", minimum=-100.0, maximum=100.0,
                                   doc="rear tangent heading at t = 0 (0 = +x, counter-clockwise)", source="+x")


#: the parameters of the gait's simplest form, two point feet on the spine's ends with independent axes
#: and imposed bending (see "Wide feet"); :func:`point_feet` gives their defaults
POINT_FEET_FIELDS = ("coupling", "body_bending", "contact_positions", "contact_offsets", "contact_loads",
                     "lateral_friction")


def point_feet() -> dict:
    """Scene overrides that put a gait back on its default point feet (a scene's body-wide feet replaced):
    the defaults of :data:`POINT_FEET_FIELDS`, as the scene loader takes them."""
    defaults = PlanarGaitParams()
    return {name: list(v) if isinstance(v, tuple) else v
            for name, v in ((name, getattr(defaults, name)) for name in POINT_FEET_FIELDS)}


class PlanarGait(Component):
    """A quasi-static arc-shaped body on frictional contacts: pose rates from the friction balance."""

    type_name = "planar_gait"
    Params = PlanarGaitParams
    inputs = (Input("length", "m", "body length L between the rear and front ends", default=0.14),
              Input("length_rate", "m/s", "dL/dt", default=0.0),
              Input("bending", "rad", "total turning alpha of the body arc (+ left)", default=0.0),
              Input("bending_rate", "rad/s", "d alpha/dt", default=0.0))

    @property
    def law(self):
        """The contacts' friction law (:data:`cosim.components.friction.CONTACT_LAWS`)."""
        return CONTACT_LAWS[contact_law_name(self.params.friction, self.params.coupling)](self.params)

    @property
    def bending_model(self) -> BodyBending:
        return BODY_BENDINGS[self.params.body_bending]

    @property
    def states(self):
        base = (Var("x", "m", "rear end x", 0.05), Var("y", "m", "rear end y", 0.05),
                Var("heading", "rad", "rear tangent heading psi", 1.0),
                Var("dissipated", "J", "friction energy dissipated since t = 0", 0.01))
        base += self.bending_model.states
        return base + ((Var("since_switch", "s", "time since the last friction switch", 1.0),) if self.switched else ())

    @property
    def count(self) -> int:
        return len(self.params.contact_positions)

    @property
    def switched(self) -> bool:
        return self.law.switched

    @property
    def algebraics(self):
        base = (Var("velocity_forward", "m/s", "rear end velocity along its tangent (the rear end's frame)", 0.01),
                Var("velocity_left", "m/s", "rear end velocity to the left of its tangent (the rear end's frame)", 0.01),
                Var("turn_rate", "rad/s", "rear tangent heading rate psi'", 0.1))
        return base + self.bending_model.algebraics

    def nominal(self, var):
        scale = self.params.rate_scale
        return ({"velocity_forward": scale, "velocity_left": scale, "turn_rate": 10.0 * scale, "deflection_rate": 10.0 * scale}
                .get(var) or super().nominal(var))

    @cached_property
    def outputs(self):
        out = [Var("velocity_x", "m/s", "rear end velocity x'", 0.01), Var("velocity_y", "m/s", "rear end velocity y'", 0.01),
               Var("front_x", "m", "front end x", 0.05), Var("front_y", "m", "front end y", 0.05),
               Var("front_heading", "rad", "front tangent heading psi + alpha", 1.0),
               Var("centre_x", "m", "arc midpoint x", 0.05), Var("centre_y", "m", "arc midpoint y", 0.05),
               Var("mean_heading", "rad", "heading of the arc midpoint psi + alpha/2", 1.0),
               Var("axial_force", "N", "ground force resisting the body's extension (-Q_L)", 0.5),
               Var("bending_moment", "N*m", "ground moment resisting the body's bending (-Q_alpha)", 0.05),
               Var("dissipation", "W", "friction power -sum F.v over the contacts (>= 0)", 1e-3),
               Var("arc_bending", "rad", "the arc's bending alpha (+ bending_deflection when compliant)", 0.1)]
        for k in range(self.count):
            out += [Var(f"axial_velocity_{k}", "m/s", f"forward sliding velocity of contact {k}", 0.01),
                    Var(f"lateral_velocity_{k}", "m/s", f"leftward sliding velocity of contact {k}", 0.01),
                    Var(f"axial_friction_{k}", "N", f"forward friction force on the body at contact {k}", 0.5),
                    Var(f"lateral_friction_{k}", "N", f"leftward friction force on the body at contact {k}", 0.5)]
        return tuple(out)

    @property
    def extra_mode_slots(self):
        if not self.switched:
            return ()
        return tuple((f"{axis}_{k}", FrictionMode) for k in range(self.count) for axis in ("axial", "lateral"))

    def initial_mode(self):
        return {name: int(FrictionMode.STICK) for name, _ in self.extra_mode_slots}

    @cached_property
    def events(self):
        law = self.law
        return tuple(e for name, _ in self.extra_mode_slots for e in law.slot_events(name))

    def check(self):
        p = self.params
        found = self._check_contacts() or self.law.check()
        if found:
            return found
        loaded = {(s, w) for s, w, f in zip(p.contact_positions, p.contact_offsets, p.contact_loads) if f > 0.0}
        if len(loaded) < 2:
            return [("contact_loads", f"{list(p.contact_loads)} on contacts "
                     f"{list(zip(p.contact_positions, p.contact_offsets))}: at least two distinct "
                     f"contact points must carry load, or the body can spin on one point freely")]
        return []

    def _check_contacts(self) -> list[tuple[str, str]]:
        """The contacts' positions, offsets and loads, one per contact and in range."""
        p = self.params
        pos, off, load = p.contact_positions, p.contact_offsets, p.contact_loads
        if len(pos) < 2:
            return [("contact_positions", f"{list(pos)}: expected at least two contacts (rear and front)")]
        if len(off) != len(pos) or len(load) != len(pos):
            return [("contact_offsets", f"{len(pos)} contact positions, {len(off)} offsets and {len(load)} loads: "
                     f"expected one offset and one load per contact")]
        if any(not 0.0 <= s <= 1.0 for s in pos):
            return [("contact_positions", f"{list(pos)}: expected arc fractions between 0 (rear) and 1 (front)")]
        if any(abs(w) > 1.0 for w in off):
            return [("contact_offsets", f"{list(off)}: expected lateral offsets within 1 m of the body")]
        if any(f < 0.0 for f in load) or sum(load) <= 0.0:
            return [("contact_loads", f"{list(load)}: expected non-negative shares with a positive sum")]
        return []

    def normal_loads(self) -> list[float]:
        """Normal load N_k [N] on each contact (floats)."""
        p = self.params
        total = sum(p.contact_loads)
        return [p.mass * p.gravity * f / total for f in p.contact_loads]

    def diagnose(self, time, values):
        """Switched friction: every recorded mode must match its contact's motion. A stuck contact
        sliding at more than 100 x its stick band, or a sliding one moving against its mode's
        direction by as much, means a switch was missed (tolerances too loose for the stick band:
        tighten rtol, or widen stick_velocity); a stuck contact's force beyond 1.1 x its limit
        means the same. Interpolation between steps (outputs) stays far inside these margins."""
        if not self.switched:
            return []
        p = self.params
        found = []
        for k, normal in enumerate(self.normal_loads()):
            for axis, mu_pos, mu_neg in (("axial", p.forward_friction, p.backward_friction),
                                         ("lateral", p.lateral_friction, p.lateral_friction)):
                mode = np.asarray(values[f"{axis}_{k}"])
                v = np.asarray(values[f"{axis}_velocity_{k}"])
                force = np.asarray(values[f"{axis}_friction_{k}"])
                margin = 100.0 * p.stick_velocity
                stick = mode == FrictionMode.STICK
                bad = ((stick & (np.abs(v) > margin))
                       | (stick & ((force < -1.1 * mu_pos * normal) | (force > 1.1 * mu_neg * normal)))
                       | ((mode == FrictionMode.SLIP_POSITIVE) & (v < -margin))
                       | ((mode == FrictionMode.SLIP_NEGATIVE) & (v > margin)))
                if bad.any():
                    i = int(np.argmax(bad))
                    found.append(f"switched friction lost track of contact {k} ({axis}) at t = {time[i]:.6g} s: mode "
                                 f"{FrictionMode(int(mode[i])).name.lower()} with velocity {v[i]:.3g} m/s and force "
                                 f"{force[i]:.3g} N (a missed switch: tighten rtol or widen stick_velocity)")
        return found

    def summary(self, result):
        """The distance the arc's midpoint travelled (net and along its path), the heading change and
        the friction energy, for the command line."""
        try:
            t = np.asarray(result.time)
            cx, cy = (np.asarray(result[f"{self.name}.centre_{c}"]) for c in "xy")
            heading = np.asarray(result[f"{self.name}.mean_heading"])
            energy = np.asarray(result[f"{self.name}.dissipated"])
        except KeyError:
            return []
        if len(t) < 2:
            return []
        net = math.hypot(cx[-1] - cx[0], cy[-1] - cy[0])
        path = float(np.sum(np.hypot(np.diff(cx), np.diff(cy))))
        return [f"centre moved {1e3 * net:.2f} mm net ({1e3 * path:.2f} mm along its path) in {t[-1] - t[0]:.4g} s, "
                f"heading {math.degrees(heading[-1] - heading[0]):+.3f} deg, friction dissipated {energy[-1]:.4g} J"]

    def initial(self):
        p = self.params
        return {"x": p.initial_x, "y": p.initial_y, "heading": p.initial_heading, "dissipated": 0.0,
                "velocity_forward": 0.0, "velocity_left": 0.0, "turn_rate": 0.0,
                **self.bending_model.initial,
                **({"since_switch": 0.0} if self.switched else {})}

    def equations(self, s):
        p = s.p
        bending, bending_rate = self.bending_model.arc(s)
        weight = p.mass * p.gravity
        q_gen, power, outputs, events = self._contact_forces(s, bending, bending_rate, self._weight_share(s, weight))
        moment_nominal = weight * 0.1
        rows, velocity_x, velocity_y = self._pose_rows(s, q_gen, power, weight, moment_nominal)
        rows += self.bending_model.rows(s, q_gen[4], moment_nominal)
        outputs.update(self._pose_outputs(s, bending, velocity_x, velocity_y))
        outputs.update({"axial_force": -q_gen[3], "bending_moment": -q_gen[4], "dissipation": -power,
                        "arc_bending": bending})
        resets = {e.name: {"since_switch": 0.0} for e in self.events}
        return Equations(rows=rows, outputs=outputs, events=events, resets=resets)

    @staticmethod
    def _weight_share(s, weight):
        """The normal load per unit share of ``contact_loads``, m g / sum(f), a derived slot."""
        total = s.p.contact_loads[0]
        for f in s.p.contact_loads[1:]:
            total = total + f
        return s.derived(weight / total, "weight_per_share")

    def _contact_forces(self, s, bending, bending_rate, share):
        """Every contact's friction: the generalised forces on (forward, left, heading, L, alpha), the
        friction power sum F . v (<= 0), the contacts' outputs and the law's event functions."""
        law = self.law
        q_gen = [0.0] * 5
        power = 0.0
        outputs, events = {}, {}
        for k in range(self.count):
            c = self._contact_motion(s, k, bending, bending_rate)
            normal = share * s.p.contact_loads[k]
            f_ax, f_lat = law.forces(s, k, c.axial, c.lateral, normal, events)
            fx = f_ax * c.turn_cos - f_lat * c.turn_sin
            fy = f_ax * c.turn_sin + f_lat * c.turn_cos
            for j, g in enumerate((fx, fy, c.px * fy - c.py * fx, fx * c.px_length + fy * c.py_length,
                                   fx * c.px_bending + fy * c.py_bending)):
                q_gen[j] = q_gen[j] + g
            power = power + f_ax * c.axial + f_lat * c.lateral
            outputs.update({f"axial_velocity_{k}": c.axial, f"lateral_velocity_{k}": c.lateral,
                            f"axial_friction_{k}": f_ax, f"lateral_friction_{k}": f_lat})
        return q_gen, power, outputs, events

    def _contact_motion(self, s, k, bending, bending_rate) -> _ContactMotion:
        """Contact ``k``'s place and sliding velocity. Rotation invariance: the balance is written in the
        rear end's frame (the pose rates as the rear end's forward and leftward velocity and the turn
        rate), so the heading enters only x' and y'."""
        u, z = s.u, s.z
        forward, left, turn = z.velocity_forward, z.velocity_left, z.turn_rate
        # the contacts' geometry is structural: numbers in the equations, so a contact on an end of the
        # arc (sigma = 0 or 1) or on the spine (offset 0) folds to its few terms
        px, py, tc, ts = body_point(u.length, bending, float(self.params.contact_positions[k]),
                                    float(self.params.contact_offsets[k]))
        # d/d alpha with respect to the input symbol: the chain factor of the deflection is 1
        px_l, py_l = derivative(px, u.length), derivative(py, u.length)
        px_a, py_a = derivative(px, u.bending), derivative(py, u.bending)
        vx = forward - turn * py + px_l * u.length_rate + px_a * bending_rate
        vy = left + turn * px + py_l * u.length_rate + py_a * bending_rate
        return _ContactMotion(px, py, tc, ts, px_l, py_l, px_a, py_a, vx * tc + vy * ts, -vx * ts + vy * tc)

    def _pose_rows(self, s, q_gen, power, weight, moment_nominal):
        """The pose's kinematics (x', y' from the rear end's frame, psi'), the dissipated energy, the
        switched law's clock and the balance of the generalised forces; and (x', y')."""
        x, dx, z = s.x, s.dx, s.z
        forward, left, turn = z.velocity_forward, z.velocity_left, z.turn_rate
        ch, sh = cos(x.heading), sin(x.heading)
        velocity_x, velocity_y = forward * ch - left * sh, forward * sh + left * ch
        rows = [Row(dx.x - velocity_x, 0.01), Row(dx.y - velocity_y, 0.01), Row(dx.heading - turn, 0.1),
                Row(dx.dissipated + power, 1e-3),
                *([Row(dx.since_switch - 1.0, 1.0)] if self.switched else []),
                Row(q_gen[0], weight), Row(q_gen[1], weight), Row(q_gen[2], moment_nominal)]
        return rows, velocity_x, velocity_y

    @staticmethod
    def _pose_outputs(s, bending, velocity_x, velocity_y) -> dict:
        """The world velocity, the front end's and the arc midpoint's pose and the mean heading."""
        x, length = s.x, s.u.length
        fx_, fy_, fh = arc_point(x.x, x.y, x.heading, length, bending, 1.0)
        mx, my, _ = arc_point(x.x, x.y, x.heading, length, bending, 0.5)
        return {"velocity_x": velocity_x, "velocity_y": velocity_y, "front_x": fx_, "front_y": fy_,
                "front_heading": fh, "centre_x": mx, "centre_y": my, "mean_heading": x.heading + 0.5 * bending}

"""Friction laws of sliding contacts, one class each, chosen by name from a registry.

Two registries, for the two ways a component uses friction:

* :data:`AXIS_LAWS`: a law along one axis, the force at a sliding velocity v for a normal load N,
  coefficients mu_positive (against positive v) and mu_negative (against negative v) and a
  regularisation width; :meth:`AxisLaw.creep_velocity` inverts it (the creep of a contact that an
  ideal Coulomb law would hold still). ``"product"`` is docs/performance.md §1's law of the lumped
  feet (feet.py); ``"regularised"`` and ``"regularised_tanh"`` the planar gait's per-axis law with
  the algebraic or the tanh sigmoid (gait.py's module docstring, "Friction").
* :data:`CONTACT_LAWS`: the planar gait's law of a contact with an axial and a lateral axis
  (``"regularised"``: an axis law on each axis; ``"coupled"``: the velocity-coupled law;
  ``"switched"``: stick/slip modes switched by root events), each with its own parameter checks;
  :func:`contact_law_name` names the one a gait's ``friction`` and ``coupling`` select.

Every law takes floats or :mod:`cosim.core.expr` expressions alike, so the laws can be checked
numerically without a solver.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import ClassVar

from cosim.core.component import Event
from cosim.core.expr import eq, sqrt, tanh, where

SMOOTH_ABS = 0.05          # d of the regularised law's smoothed |T| (gait.py's module docstring)
RATCHET_HIGH = 0.5 * (1.0 + SMOOTH_ABS - math.sqrt(1.0 + SMOOTH_ABS ** 2))    # g(1) of the ratchet (~0.024)
RATCHET_LOW = 0.5 * (-1.0 + SMOOTH_ABS - math.sqrt(1.0 + SMOOTH_ABS ** 2))   # g(-1) (~ -0.976)


class FrictionMode(IntEnum):
    STICK = 0
    SLIP_POSITIVE = 1   # sliding forward (axial) or to the left (lateral)
    SLIP_NEGATIVE = 2


# -- sigmoids of the regularised law ------------------------------------------------------------------------

class Sigmoid:
    """A sigmoid S of the regularised law (floats or expressions) and its inverse (floats)."""

    name: ClassVar[str]

    def __call__(self, x):  # pragma: no cover - interface
        raise NotImplementedError

    def inverse(self, t: float) -> float:  # pragma: no cover - interface
        raise NotImplementedError


class AlgebraicSigmoid(Sigmoid):
    """S(x) = x / sqrt(1 + x^2): its algebraic tail keeps Newton's iteration short at a breakaway."""

    name = "algebraic"

    def __call__(self, x):
        return x / (math.sqrt(1.0 + x * x) if isinstance(x, float) else sqrt(1.0 + x * x))

    def inverse(self, t: float) -> float:
        return t / math.sqrt(1.0 - t * t)


class TanhSigmoid(Sigmoid):
    """S(x) = tanh(x)."""

    name = "tanh"

    def __call__(self, x):
        return math.tanh(x) if isinstance(x, float) else tanh(x)

    def inverse(self, t: float) -> float:
        return math.atanh(t)


SIGMOIDS: dict[str, Sigmoid] = {s.name: s for s in (AlgebraicSigmoid(), TanhSigmoid())}


# -- laws along one axis ------------------------------------------------------------------------------------

class AxisLaw:
    """A friction law along one axis: :meth:`force` and its inverse :meth:`creep_velocity`.

    ``resists`` says what :meth:`force` returns: the force resisting the sliding (positive for v > 0;
    the body feels its negative) when True, the force on the body when False."""

    name: ClassVar[str]
    resists: ClassVar[bool]

    def force(self, v, normal, mu_positive, mu_negative, width):  # pragma: no cover - interface
        raise NotImplementedError

    def creep_velocity(self, force: float, normal: float, mu_positive: float, mu_negative: float,
                       width: float) -> float:  # pragma: no cover - interface
        """The velocity [m/s] at which :meth:`force` equals ``force`` [N] (floats)."""
        raise NotImplementedError


class ProductLaw(AxisLaw):
    r"""Regularised anisotropic Coulomb friction Fmu(v) [N], the force resisting the sliding
    (docs/performance.md §1):

    .. math:: F_\mu(v) = N\,(\bar\mu + \Delta\mu\,\tanh(v/v_s))\,\tanh(v/v_s),\quad
              \bar\mu = (\mu_f + \mu_b)/2,\ \Delta\mu = (\mu_f - \mu_b)/2

    The force on the body is -Fmu(v): it opposes the sliding velocity v, reaching mu_f N
    forward (v >> v_s) and mu_b N backward (v << -v_s). Its slope is
    N sech^2(v/v_s) (mubar + 2 dmu T)/v_s, T = tanh(v/v_s): monotone only while mu_b <= 3 mu_f.
    With a stronger anisotropy (the feet's defaults: 0.8 > 3 x 0.1) the forward branch peaks at
    N mubar^2 / (4 |dmu|) (0.145 N per N for those) where T = mubar / (2 |dmu|) and falls
    back to mu_f N, a static peak as on a Stribeck curve. The feet carry mass, so the negative
    slope is harmless there; the quasi-static gait uses the monotone :class:`RegularisedLaw`.
    """

    name = "product"
    resists = True

    def force(self, v, normal, mu_positive, mu_negative, width):
        t = tanh(v / width)
        mean = 0.5 * (mu_positive + mu_negative)
        half = 0.5 * (mu_positive - mu_negative)
        return normal * (mean + half * t) * t

    def creep_velocity(self, force, normal, mu_positive, mu_negative, width):
        """Inverts Fmu (|force| below the Coulomb limit in that direction): with T = tanh(v/vs),
        dmu T^2 + mubar T - F/N = 0, the root on the branch through v = 0, and v = vs atanh(T);
        isotropic (mu_f = mu_b = mu): v = vs atanh(F/(mu N)). Refused at or beyond -mu_b N and mu_f N."""
        mean, half = 0.5 * (mu_positive + mu_negative), 0.5 * (mu_positive - mu_negative)
        ratio = force / normal
        if not -mu_negative < ratio < mu_positive:
            raise ValueError(f"force {force:g} N is at or beyond the Coulomb limit (mu_f {mu_positive:g}, "
                             f"mu_b {mu_negative:g}, N {normal:g} N): no creep velocity")
        t = ratio / mean if half == 0.0 else (-mean + math.sqrt(mean * mean + 4.0 * half * ratio)) / (2.0 * half)
        return width * math.atanh(t)


def _smoothed_law(t, normal, mu_positive, mu_negative):
    """-N (mubar T + dmu A(T)) for a normalised velocity T in [-1, 1] (gait.py's module docstring)."""
    mean, half = 0.5 * (mu_positive + mu_negative), 0.5 * (mu_positive - mu_negative)
    d = SMOOTH_ABS
    smooth_abs = (sqrt(t * t + d * d) - d) / (math.sqrt(1.0 + d * d) - d)
    return -normal * (mean * t + half * smooth_abs)


class RegularisedLaw(AxisLaw):
    """The planar gait's monotone law, the force on the body [N]: -N (mubar T + dmu A(T)),
    T = S(v / width), A a smoothed |T| (gait.py's module docstring)."""

    resists = False

    def __init__(self, sigmoid: str):
        self.sigmoid = SIGMOIDS[sigmoid]
        self.name = "regularised" if sigmoid == "algebraic" else f"regularised_{sigmoid}"

    def force(self, v, normal, mu_positive, mu_negative, width):
        return _smoothed_law(self.sigmoid(v / width), normal, mu_positive, mu_negative)

    def creep_velocity(self, force, normal, mu_positive, mu_negative, width):
        """The force strictly between -mu_positive N and mu_negative N; bisection on the monotone law
        in T = S(v / width), to round-off."""
        lo, hi = -1.0, 1.0
        target = -force / normal
        mean, half = 0.5 * (mu_positive + mu_negative), 0.5 * (mu_positive - mu_negative)
        if not -mu_negative < target < mu_positive:
            raise ValueError(f"force {force:g} N is at or beyond the Coulomb limits (-{mu_positive:g} N, "
                             f"{mu_negative:g} N per N of load {normal:g} N): no creep velocity")
        d = SMOOTH_ABS
        for _ in range(200):
            t = 0.5 * (lo + hi)
            value = mean * t + half * (math.sqrt(t * t + d * d) - d) / (math.sqrt(1.0 + d * d) - d)
            lo, hi = (t, hi) if value < target else (lo, t)
        return width * self.sigmoid.inverse(0.5 * (lo + hi))


AXIS_LAWS: dict[str, AxisLaw] = {law.name: law for law in (ProductLaw(), RegularisedLaw("algebraic"),
                                                             RegularisedLaw("tanh"))}


def regularised_law(sigmoid: str) -> AxisLaw:
    """The registered regularised axis law with the sigmoid named ``sigmoid`` ("algebraic", "tanh")."""
    return AXIS_LAWS["regularised" if sigmoid == "algebraic" else f"regularised_{sigmoid}"]


# -- the coupled and the switched law (floats or expressions) ---------------------------------------------

def coupled_parts(mu_forward, mu_backward, mu_lateral):
    """The coupled law's coefficients (floats): isotropic mu_0, backward ratchet Delta_b and extra
    lateral Delta_l, so that the saturated law gives mu_forward, mu_backward and mu_lateral along the
    axes (gait.py's module docstring)."""
    ratchet = (mu_backward - mu_forward) / (-RATCHET_LOW - RATCHET_HIGH)
    iso = mu_forward - ratchet * RATCHET_HIGH
    return iso, ratchet, mu_lateral - iso


def coupled_coulomb(v_axial, v_lateral, normal, mu_forward, mu_backward, mu_lateral, width):
    """Axial and lateral friction forces on the body [N] of the coupled regularised law (``coupling =
    "velocity"``, gait.py's module docstring; floats or expressions): isotropic Coulomb friction whose
    force follows the velocity's direction, -N mu_0 v / sqrt(v_s^2 + |v|^2), plus a backward ratchet
    -N Delta_b g(S(v_a / v_s)) along the foot's axis (g(T) = (T - sqrt(T^2 + d^2) + d) / 2, a smoothed
    min(T, 0)) and an extra lateral -N Delta_l S(v_l / v_s); the three are gradients of convex
    potentials, so the law is monotone and its Jacobian symmetric."""
    floats = isinstance(v_axial, float) and isinstance(v_lateral, float)
    sq = math.sqrt if floats else sqrt
    iso, ratchet, lateral = coupled_parts(mu_forward, mu_backward, mu_lateral)
    speed = sq(width * width + v_axial * v_axial + v_lateral * v_lateral)
    algebraic = SIGMOIDS["algebraic"]
    t = algebraic(v_axial / width)
    d = SMOOTH_ABS
    g = 0.5 * (t - sq(t * t + d * d) + d)
    return (-normal * (iso * v_axial / speed + ratchet * g),
            -normal * (iso * v_lateral / speed + lateral * algebraic(v_lateral / width)))


def switched_coulomb(v, mode, normal, mu_positive, mu_negative, stick_velocity, viscous_velocity):
    """Friction force on the body [N] of the switched law in ``mode`` (FrictionMode), and the band
    edges (v_plus, v_minus) where stick and slip meet (gait.py's module docstring)."""
    mean = 0.5 * (mu_positive + mu_negative)
    stiff = normal * mean / stick_velocity
    eta = normal * mean / viscous_velocity
    v_plus = stick_velocity * mu_positive / mean
    v_minus = -stick_velocity * mu_negative / mean
    force = where(eq(mode, float(FrictionMode.STICK)), -stiff * v,
                  where(eq(mode, float(FrictionMode.SLIP_POSITIVE)), -normal * mu_positive - eta * (v - v_plus),
                        normal * mu_negative - eta * (v - v_minus)))
    return force, v_plus, v_minus


# -- laws of a contact with an axial and a lateral axis (the planar gait) ----------------------------------

class ContactLaw:
    """The friction law of a planar contact: the forces on the body along the contact's axis and to
    its left, from the sliding velocities there.

    Built from the gait's numeric parameters (``friction``, ``coupling``, ``sigmoid``, the
    coefficients ``forward_friction``, ``backward_friction``, ``lateral_friction`` and the widths
    ``slip_velocity``, ``stick_velocity``, ``viscous_velocity``, ``check_delay``); :meth:`forces`
    reads the runtime symbols ``s.p`` of the same names. A switched law adds mode slots (two per
    contact, ``axial_k`` and ``lateral_k``), their events and the ``since_switch`` state."""

    name: ClassVar[str]
    switched: ClassVar[bool] = False

    def __init__(self, params):
        self.params = params

    def check(self) -> list[tuple[str, str]]:
        """Problems of the law's parameters, as (parameter name, message)."""
        return []

    def slot_events(self, slot: str) -> list[Event]:
        """The events of mode slot ``slot`` (a switched law only)."""
        return []

    def forces(self, s, k, v_axial, v_lateral, normal, events):
        """(axial, lateral) friction forces on the body [N] at contact ``k`` (``s``: the gait's
        symbols), adding the law's event functions to ``events`` (name -> expression)."""
        raise NotImplementedError  # pragma: no cover - interface


def _velocity_coupling_refused(p) -> list[tuple[str, str]]:
    return [("coupling", f"'velocity' with friction = {p.friction!r} and sigmoid = {p.sigmoid!r}: the coupled "
             f"law is the regularised law with the algebraic sigmoid; expected friction = 'regularised', "
             f"sigmoid = 'algebraic' (or coupling = 'axes')")]


def _monotone_check(p) -> list[tuple[str, str]]:
    """The regularised laws are monotone only below an axial anisotropy of about 39."""
    d = SMOOTH_ABS
    for mu_key in ("forward_friction", "backward_friction"):
        other = p.backward_friction if mu_key == "forward_friction" else p.forward_friction
        mine = getattr(p, mu_key)
        if abs(mine - other) / (mine + other) >= math.sqrt(1.0 + d * d) - d:
            return [(mu_key, f"{mine:g} against {other:g}: the regularised law is monotone only while the "
                     f"ratio of the axial coefficients stays below 39; expected a smaller anisotropy "
                     f"(or friction = 'switched')")]
    return []


class RegularisedContact(ContactLaw):
    """Each axis its own regularised law (``coupling = "axes"``)."""

    name = "regularised"

    def check(self):
        return _monotone_check(self.params)

    def forces(self, s, k, v_axial, v_lateral, normal, events):
        p, law = s.p, regularised_law(self.params.sigmoid)
        f_ax = law.force(v_axial, normal, p.forward_friction, p.backward_friction, p.slip_velocity)
        f_lat = law.force(v_lateral, normal, p.lateral_friction, p.lateral_friction, p.slip_velocity)
        return f_ax, f_lat


class CoupledContact(ContactLaw):
    """The velocity-coupled regularised law (``coupling = "velocity"``, :func:`coupled_coulomb`)."""

    name = "coupled"

    def check(self):
        p = self.params
        if p.friction != "regularised" or p.sigmoid != "algebraic":
            return _velocity_coupling_refused(p)
        iso, ratchet, lateral = coupled_parts(p.forward_friction, p.backward_friction, p.lateral_friction)
        if ratchet < 0.0 or iso <= 0.0:
            return [("backward_friction", f"{p.backward_friction:g} against forward_friction {p.forward_friction:g}: "
                     f"the coupled law's ratchet needs backward >= forward friction, and forward > "
                     f"{RATCHET_HIGH / -RATCHET_LOW:.3g} x backward (an isotropic part left)")]
        if lateral < 0.0:
            return [("lateral_friction", f"{p.lateral_friction:g}: the coupled law's lateral friction must be at "
                     f"least its isotropic part mu_0 = {iso:.4g} (forward {p.forward_friction:g}, backward "
                     f"{p.backward_friction:g}); expected a larger lateral friction")]
        return _monotone_check(p)

    def forces(self, s, k, v_axial, v_lateral, normal, events):
        p = s.p
        return coupled_coulomb(v_axial, v_lateral, normal, p.forward_friction, p.backward_friction,
                               p.lateral_friction, p.slip_velocity)


class SwitchedContact(ContactLaw):
    """Stick/slip modes per contact and axis, switched by root events, with rescue roots (gait.py's
    module docstring)."""

    name = "switched"
    switched = True

    def check(self):
        return _velocity_coupling_refused(self.params) if self.params.coupling == "velocity" else []

    def slot_events(self, slot):
        S, P, N = FrictionMode.STICK, FrictionMode.SLIP_POSITIVE, FrictionMode.SLIP_NEGATIVE
        return [Event(f"{slot}_slip_positive", +1, ((S, P),), slot=slot),
                Event(f"{slot}_stick_positive", -1, ((P, S),), slot=slot),
                Event(f"{slot}_slip_negative", -1, ((S, N),), slot=slot),
                Event(f"{slot}_stick_negative", +1, ((N, S),), slot=slot),
                # rescues, a band width further on: a switch whose root IDA did not report (one
                # that started at zero on a restart and grazed back) is taken there instead of
                # leaving a slip law to run away
                Event(f"{slot}_rescue_slip_positive", +1, ((S, P),), slot=slot),
                Event(f"{slot}_rescue_stick_positive", -1, ((P, S),), slot=slot),
                Event(f"{slot}_rescue_slip_negative", -1, ((S, N),), slot=slot),
                Event(f"{slot}_rescue_stick_negative", +1, ((N, S),), slot=slot)]

    def forces(self, s, k, v_axial, v_lateral, normal, events):
        p = s.p
        f_ax, ax_plus, ax_minus = switched_coulomb(
            v_axial, s.modes[f"axial_{k}"], normal, p.forward_friction, p.backward_friction,
            p.stick_velocity, p.viscous_velocity)
        f_lat, lat_plus, lat_minus = switched_coulomb(
            v_lateral, s.modes[f"lateral_{k}"], normal, p.lateral_friction, p.lateral_friction,
            p.stick_velocity, p.viscous_velocity)
        for axis, v, plus, minus in (("axial", v_axial, ax_plus, ax_minus), ("lateral", v_lateral, lat_plus, lat_minus)):
            self._switch_events(s, f"{axis}_{k}", v, plus, minus, events)
        return f_ax, f_lat

    @staticmethod
    def _switch_events(s, slot, v, plus, minus, events):
        """The four switches of mode slot ``slot`` at the band edges (``plus``, ``minus``) and their rescues."""
        p, x = s.p, s.x
        mode = s.modes[slot]
        stick = eq(mode, float(FrictionMode.STICK))
        # armed in the mode it leaves, a constant of the inactive sign otherwise
        events[f"{slot}_slip_positive"] = where(stick, v - plus, -p.stick_velocity)
        events[f"{slot}_stick_positive"] = where(
            eq(mode, float(FrictionMode.SLIP_POSITIVE)), v - plus, p.stick_velocity)
        events[f"{slot}_slip_negative"] = where(stick, v - minus, p.stick_velocity)
        events[f"{slot}_stick_negative"] = where(
            eq(mode, float(FrictionMode.SLIP_NEGATIVE)), v - minus, -p.stick_velocity)
        # rescues: a quarter band width beyond each switch, and checked once check_delay after every
        # switch (before it they hold the sign of a consistent mode, so a mode that the
        # re-initialisation left inconsistent changes sign there and is switched)
        width = 0.25 * (plus - minus)
        settled = x.since_switch >= p.check_delay
        up, down = where(settled, 1.0, 0.0), where(settled, 0.0, 1.0)
        events[f"{slot}_rescue_slip_positive"] = where(
            stick, up * (v - plus - width) - down * p.stick_velocity, -p.stick_velocity)
        events[f"{slot}_rescue_stick_positive"] = where(
            eq(mode, float(FrictionMode.SLIP_POSITIVE)), up * (v - plus + width) + down * p.stick_velocity,
            p.stick_velocity)
        events[f"{slot}_rescue_slip_negative"] = where(
            stick, up * (v - minus + width) + down * p.stick_velocity, p.stick_velocity)
        events[f"{slot}_rescue_stick_negative"] = where(
            eq(mode, float(FrictionMode.SLIP_NEGATIVE)), up * (v - minus - width) - down * p.stick_velocity,
            -p.stick_velocity)


CONTACT_LAWS: dict[str, type[ContactLaw]] = {law.name: law for law in (RegularisedContact, CoupledContact,
                                                                       SwitchedContact)}


def contact_law_name(friction: str, coupling: str) -> str:
    """The :data:`CONTACT_LAWS` entry a gait's ``friction`` and ``coupling`` select (the switched law
    takes precedence; its check refuses ``coupling = "velocity"``)."""
    if friction == "switched":
        return "switched"
    return "coupled" if coupling == "velocity" else friction

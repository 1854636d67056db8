"""The fibre-reinforced actuator as a chamber whose volume grows with its extension.

Two mechanics (parameter ``mechanics``):

* ``"law"`` (default): the extension follows a quasi-static pressure-extension law eps(p_gauge),
  a smooth saturating parametric law or a measured, monotone table (piecewise-cubic Hermite,
  PCHIP), whatever loads the actuator. Volume V = V_dead + V0 (1 + eps); the extension is an
  algebraic variable (docs/design.md §3). With ``thermal = "energy"`` (chamber.py) the p dV work needs
  the volume rate, V' = V0 (d eps/d p) p', d eps/d p the symbolic derivative of the law.
* ``"force_balance"``: the force balance on the end caps, p_g A = F_tube + F_load + F_damp
  (docs/design.md §3, issue "body mechanics"), with F_load the summed ``load`` input (the kirigami
  body's force and the feet's axial force) and F_tube from the HGO wall of :mod:`components.tube`
  (``tube_law = "hgo"``: axial and hoop stretch, both from the wall's energy) or from a measured
  free-actuator table inverted (``tube_law = "table"``). F_damp = 4 eta A_w eps' is the wall's
  Kelvin-Voigt viscosity (the small-strain, plane-strain analogue of the 8 C10 elastic modulus);
  it makes the extension a differential state whose rate is well defined even with no load, and
  it is what the body and the gait read (outputs ``extension_rate``, ``length_rate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import math

from cosim.core.component import Equations, Input, Row, Var, param
from cosim.core.expr import Expr, derivative, div, eq, fabs, logical_and, logical_or, ne, tanh, where
from cosim.components.chamber import ChamberBase, GasParams
from cosim.components import tube


def tanh_extension(gauge_pressure, max_extension, half_pressure, width):
    r"""Smooth, monotone, saturating extension law eps(p_g) [-] (docs/performance.md §1).

    .. math:: \varepsilon = \varepsilon_{max}\,\frac{\tanh((p_g - P_{50})/W) + \tanh(P_{50}/W)}{1 + \tanh(P_{50}/W)}

    eps(0) = 0; with the defaults 0.098 at 12 kPa (the robot elongates < 10 % at the valve's
    12 kPa minimum, [SM] "Operational principle"), 0.32 at 25 kPa, saturating at 0.34.
    """
    offset = tanh(half_pressure / width)
    return max_extension * (tanh((gauge_pressure - half_pressure) / width) + offset) / (1.0 + offset)


def _sign(x):
    return where(x > 0.0, 1.0, where(x < 0.0, -1.0, 0.0))


def _pchip_edge_slope(h0, h1, m0, m1):
    """One-sided three-point end slope, shape-preserving (Moler, *Numerical Computing with
    MATLAB*, ch. 3.6, pchiptx.m; as scipy's PchipInterpolator)."""
    d = div((2.0 * h0 + h1) * m0 - h0 * m1, h0 + h1)
    overshoot = logical_and(ne(_sign(m0), _sign(m1)), fabs(d) > 3.0 * fabs(m0))
    return where(ne(_sign(d), _sign(m0)), 0.0, where(overshoot, 3.0 * m0, d))


def pchip_slopes(xs, ys) -> list:
    """Knot slopes of the monotone piecewise-cubic Hermite interpolant (Fritsch & Carlson, SIAM
    J. Numer. Anal. 17, 238 (1980); Fritsch & Butland's weighted harmonic mean, as scipy's
    PchipInterpolator), written with :mod:`cosim.core.expr` so that the knots and values may be
    runtime parameter symbols (or floats). Two knots: the straight line."""
    n = len(xs)
    h = [xs[i + 1] - xs[i] for i in range(n - 1)]
    m = [div(ys[i + 1] - ys[i], h[i]) for i in range(n - 1)]
    if n == 2:
        return [m[0], m[0]]
    d = [0.0] * n
    for k in range(1, n - 1):
        flat = logical_or(logical_or(ne(_sign(m[k]), _sign(m[k - 1])), eq(m[k], 0.0)), eq(m[k - 1], 0.0))
        w1, w2 = 2.0 * h[k] + h[k - 1], h[k] + 2.0 * h[k - 1]
        harmonic = div(div(w1, m[k - 1]) + div(w2, m[k]), w1 + w2)
        d[k] = where(flat, 0.0, div(1.0, harmonic))
    d[0] = _pchip_edge_slope(h[0], h[1], m[0], m[1])
    d[-1] = _pchip_edge_slope(h[-1], h[-2], m[-1], m[-2])
    return d


def hermite_coefficients(xs, ys, slopes) -> list[list]:
    """Coefficients [c0, c1, c2, c3] of each interval's cubic y = sum_k c_k (x - x_i)^(3-k) through
    (x_i, y_i) and (x_{i+1}, y_{i+1}) with the given knot slopes (as scipy's CubicHermiteSpline)."""
    out = []
    for i in range(len(xs) - 1):
        h = xs[i + 1] - xs[i]
        secant = div(ys[i + 1] - ys[i], h)
        t = div(slopes[i] + slopes[i + 1] - 2.0 * secant, h)
        out.append([div(t, h), div(secant - slopes[i], h) - t, slopes[i], ys[i]])
    return out


def pchip_coefficients(xs, ys) -> np.ndarray:
    """Coefficients c[k, i] of the PCHIP cubics for float tables (scipy's ``PchipInterpolator.c``
    layout): y = sum_k c[k, i] (x - x_i)^(3-k) on interval i."""
    xs, ys = [float(v) for v in xs], [float(v) for v in ys]
    return np.array(hermite_coefficients(xs, ys, pchip_slopes(xs, ys)), dtype=float).T


def piecewise_cubic(x, knots, coefficients, slope_left, slope_right):
    """Evaluate a piecewise cubic (knots, non-decreasing, and coefficient symbols or numbers) with
    linear extrapolation outside [knots[0], knots[-1]]. The segment is found by bisection (a balanced
    tree of comparisons, log2 of the knots deep): the segment a chain of ``x < knots[i + 1]`` tests
    would take, in a handful of comparisons rather than one per knot."""
    m = len(knots) - 1
    y_end = coefficients[m - 1][3] + (knots[m] - knots[m - 1]) * (
        coefficients[m - 1][2] + (knots[m] - knots[m - 1]) * (
            coefficients[m - 1][1] + (knots[m] - knots[m - 1]) * coefficients[m - 1][0]))

    def region(i):      # segment i on [knots[i], knots[i + 1]); region m: beyond the last knot
        if i == m:
            return y_end + slope_right * (x - knots[m])
        c0, c1, c2, c3 = coefficients[i]
        d = x - knots[i]
        return c3 + d * (c2 + d * (c1 + d * c0))

    def tree(lo, hi):   # regions lo .. hi - 1
        if hi - lo == 1:
            return region(lo)
        mid = (lo + hi) // 2
        return where(x < knots[mid], tree(lo, mid), tree(mid, hi))

    return where(x < knots[0], coefficients[0][3] + slope_left * (x - knots[0]), tree(0, m + 1))


@dataclass(frozen=True, kw_only=True)
class ActuatorChamberParams(GasParams):
    rest_volume: float = param(10e-6, unit="m^3", positive=True,
                               doc="internal volume of the actuator at rest (V0)",
                               source="docs/facts.md Gaps 3 (Est. 9-14 mL); docs/performance.md §1 V0 = 10 mL")
    dead_volume: float = param(0.0, unit="m^3", nonnegative=True,
                               doc="rigid volume in series (tubing, valve chamber)", source="none by default")
    rest_length: float = param(0.14, unit="m", positive=True, doc="actuator length at rest",
                               source="docs/facts.md Gaps 2-3 (Est. 12-15 cm)")
    extension_law: str = param("tanh", unit="", choices=("tanh", "table"),
                               doc="pressure-extension law: 'tanh' (parametric) or 'table' (PCHIP)",
                               source="docs/design.md §3")
    max_extension: float = param(0.34, unit="1", positive=True, doc="saturation extension of the tanh law",
                                 source="docs/performance.md §1 eps_max")
    half_pressure: float = param(15e3, unit="Pa", positive=True, doc="gauge pressure of the tanh law's midpoint",
                                 source="docs/performance.md §1 P50")
    pressure_width: float = param(7e3, unit="Pa", positive=True, doc="width of the tanh law",
                                  source="docs/performance.md §1 W")
    table_pressure: tuple = param((), unit="Pa", doc="gauge pressures of the extension table (increasing)",
                                  source="measured curve, e.g. [SM] Fig. S6A")
    table_extension: tuple = param((), unit="1", doc="extension at each table pressure (non-decreasing)",
                                   source="measured curve, e.g. [SM] Fig. S6A")
    mechanics: str = param("law", unit="", choices=("law", "force_balance"),
                           doc="'law': extension from eps(p) whatever the load; 'force_balance': the end caps' "
                               "force balance with the load input (body, feet) and the tube's wall",
                           source="docs/design.md §3 Actuator")
    tube_law: str = param("hgo", unit="", choices=("hgo", "table"),
                          doc="force_balance: the wall as an HGO membrane ('hgo') or the free-actuator table "
                              "(table_pressure, table_extension) inverted ('table')",
                          source="[SM] Eq. 12, Fig. S6A")
    wall_thickness: float = param(3e-3, unit="m", positive=True, maximum=0.05,
                                  doc="wall thickness of the tube (hgo)",
                                  source="docs/facts.md Gaps 3 (Est. ID 10 mm, OD 16 mm)")
    matrix_c10: float = param(14e3, unit="Pa", positive=True, doc="HGO matrix constant C10 (Ecoflex 30)",
                              source="[SM] Fig. S6A fit (docs/facts.md §2, H)")
    fibre_k1: float = param(350e3, unit="Pa", nonnegative=True, doc="HGO fibre stiffness k1 (Kevlar winding)",
                            source="[SM] Fig. S6A fit (docs/facts.md §2, H)")
    fibre_k2: float = param(0.01, unit="1", positive=True, doc="HGO fibre nonlinearity k2",
                            source="[SM] Eq. 12 (little influence, docs/facts.md §2, H)")
    fibre_angle: float = param(math.radians(85.0), unit="rad", minimum=0.0, maximum=math.pi / 2,
                               doc="angle of the two fibre families from the tube axis (90 deg = hoop)",
                               source="Est.: a near-hoop helical Kevlar winding ([SM] Fig. S43); with it the "
                                      "free actuator extends 6.9 % at 12 kPa and 16 % at 25 kPa")
    wall_viscosity: float = param(150.0, unit="Pa*s", nonnegative=True,
                                  doc="Kelvin-Voigt viscosity of the wall (force_balance); 0 needs a load with "
                                      "a rate (feet) to keep the extension's rate defined",
                                  source="Est.: eta = E tan(delta)/omega, E 84 kPa, tan(delta) 0.05 at 5 Hz "
                                         "(platinum silicones, Lit.); relaxation time eta/(2 C10) about 5 ms")
    buckling_pressure: float = param(25e3, unit="Pa", positive=True,
                                     doc="gauge pressure above which the actuator buckles (a warning after a run)",
                                     source="[SM] Figs. S10C, S45B (docs/facts.md §2: keep p <= 25 kPa)")


EXTENSION = Var("extension", "1", "axial extension (strain) of the actuator", 0.3)
HOOP = Var("hoop_stretch", "1", "hoop stretch of the tube wall (force_balance, hgo)", 1.0)
LOAD = Input("load", "N", "axial forces resisting the extension (the body's force, the feet's axial force)",
             summed=True, default=0.0)
STRAIN_LOAD = Input("strain_load", "J", "generalised forces conjugate to the extension that are not axial forces "
                    "(a body whose bending follows its extension: the ground's bending moment times d alpha/d eps, "
                    "kirigami_body.strain_load); enters the balance as strain_load / rest_length",
                    summed=True, default=0.0)
RATE = Var("extension_rate", "1/s", "rate of the axial extension (force_balance: an algebraic variable with "
           "its own tolerance, atol x 1 /s)", 1.0)
FORCE_OUTPUTS = (
    Var("length_rate", "m/s", "rate of the actuator's length", 0.1),
    Var("tube_force", "N", "axial force of the tube's wall at its stretches", 1.0),
    Var("damping_force", "N", "viscous axial force of the wall", 1.0),
    Var("cap_force", "N", "pressure force on the end caps, p_g times the deformed inner area", 1.0),
)
WALL_ENERGY = Var("wall_energy", "J", "elastic energy stored in the tube's wall (hgo)", 0.01)


class ActuatorChamber(ChamberBase):
    """A chamber of volume V_dead + V0 (1 + eps) (law) or V_dead + V0 lambda_t^2 (1 + eps)
    (force_balance): see the module docstring."""

    type_name = "actuator_chamber"
    Params = ActuatorChamberParams

    @property
    def force_balance(self) -> bool:
        return self.params.mechanics == "force_balance"

    @property
    def hgo(self) -> bool:
        return self.force_balance and self.params.tube_law == "hgo"

    @property
    def extra_states(self):
        return (EXTENSION,) if self.force_balance else ()

    @property
    def extra_algebraics(self):
        if not self.force_balance:
            return (EXTENSION,)
        return ((HOOP,) if self.hgo else ()) + (RATE,)

    @property
    def extra_inputs(self):
        return (LOAD, STRAIN_LOAD) if self.force_balance else ()

    @property
    def extra_outputs(self):
        return (Var("length", "m", "actuator length", 0.1),) + (FORCE_OUTPUTS if self.force_balance else ()) \
            + ((WALL_ENERGY,) if self.hgo else ())

    def check(self):
        p = self.params
        if self.force_balance and p.tube_law == "table":
            problems = self._table_problems()
            if problems:
                return problems
            if any(b <= a for a, b in zip(p.table_extension, p.table_extension[1:])):
                return [("table_extension", f"{list(p.table_extension)} must be strictly increasing for "
                         f"tube_law = 'table' (the table is inverted: force from extension)")]
            if p.table_extension[0] > 0.0 or p.table_pressure[0] > 0.0:
                return [("table_pressure", "the table must start at or below zero gauge pressure and extension "
                         f"(got {p.table_pressure[0]:g} Pa, {p.table_extension[0]:g}): the free actuator rests at 0")]
            return []
        if p.extension_law != "table" or self.force_balance:
            return []
        return self._table_problems()

    def _table_problems(self):
        p = self.params
        xs, ys = p.table_pressure, p.table_extension
        if len(xs) < 2 or len(xs) != len(ys):
            return [("table_extension", f"needs at least two (pressure, extension) pairs of equal length, "
                     f"got {len(xs)} pressures and {len(ys)} extensions")]
        if any(b <= a for a, b in zip(xs, xs[1:])):
            return [("table_pressure", f"{list(xs)} must be strictly increasing")]
        span = xs[-1] - xs[0]
        if any(b - a < 1e-9 * span for a, b in zip(xs, xs[1:])):
            # the interpolant divides by the spacing: steps a billion times below the span are
            # round-off, not data (and 1e-320 Pa steps underflow to a division by zero)
            return [("table_pressure", f"{list(xs)}: consecutive pressures closer than 1e-9 of the table's "
                     f"span ({span:g} Pa); expected distinct measured points")]
        if any(b < a for a, b in zip(ys, ys[1:])):
            return [("table_extension", f"{list(ys)} must be non-decreasing (a monotone law)")]
        if any(e <= -1.0 for e in ys):
            return [("table_extension", "extensions must stay above -1 (positive volume)")]
        return []

    def reference_volume(self, s=None):
        if s is None:
            return self.params.rest_volume + self.params.dead_volume
        return s.p.rest_volume + s.p.dead_volume

    def _table_law(self, gauge, s=None, inverse=False):
        """The PCHIP table law eps(p_g) (or, ``inverse``, p_g(eps) with ``gauge`` an extension). With
        the symbols ``s`` the knots are the runtime tuple parameters and the slopes and coefficients
        derived slots computed from them (so a new table of the same length needs no re-assembly);
        without, floats (initial values)."""
        p = self.params
        if s is None:
            xs, ys = list(p.table_pressure), list(p.table_extension)
            number = lambda value, label: value  # noqa: E731
        else:
            xs, ys = list(s.p.table_pressure), list(s.p.table_extension)
        if inverse:
            xs, ys = ys, xs
        if s is not None:

            def number(value, label):
                leaf = isinstance(value, Expr) and value.op == "sym"
                return value if leaf or not isinstance(value, Expr) else s.derived(value, label)
        slopes = [number(v, f"pchip_slope[{i}]") for i, v in enumerate(pchip_slopes(xs, ys))]
        cs = [[number(c, f"pchip[{i},{k}]") for k, c in enumerate(row)]
              for i, row in enumerate(hermite_coefficients(xs, ys, slopes))]
        # the Hermite end slopes continue linearly outside the table
        return piecewise_cubic(gauge, xs, cs, slopes[0], slopes[-1])

    def extension(self, s, gauge):
        if self.params.extension_law == "tanh":
            return tanh_extension(gauge, s.p.max_extension, s.p.half_pressure, s.p.pressure_width)
        return self._table_law(gauge, s)

    def inner_area(self, s=None):
        """Inner cross-section at rest A0 = V0 / L0 [m^2] (runtime expression with ``s``)."""
        p = self.params if s is None else s.p
        return p.rest_volume / p.rest_length

    def initial_stretches(self) -> tuple[float, float]:
        """(extension, hoop stretch) of the free actuator at the initial pressure (force_balance)."""
        p = self.params
        g = p.initial_pressure - p.ambient_pressure
        if not self.hgo:
            return float(self._inverse_table_extension(g)), 1.0
        return tube.free_stretches(g, self.inner_area(), p.wall_thickness, p.matrix_c10, p.fibre_k1,
                                   p.fibre_k2, p.fibre_angle)

    def _inverse_table_extension(self, gauge: float) -> float:
        """The extension where the inverted table's force balances ``gauge`` (bisection: monotone)."""
        lo, hi = -0.9, 10.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if float(self._table_law(mid, inverse=True)) < gauge:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def initial_extension(self) -> float:
        p = self.params
        if self.force_balance:
            return self.initial_stretches()[0]
        g = p.initial_pressure - p.ambient_pressure
        if p.extension_law == "tanh":
            return float(tanh_extension(g, p.max_extension, p.half_pressure, p.pressure_width))
        return float(self._table_law(g))

    def initial(self):
        p = self.params
        if self.force_balance:
            eps, hoop = self.initial_stretches()
            volume = p.dead_volume + p.rest_volume * hoop * hoop * (1.0 + eps)
            return {**self.initial_gas(volume), "extension": eps, "extension_rate": 0.0,
                    **({"hoop_stretch": hoop} if self.hgo else {})}
        eps = self.initial_extension()
        volume = p.dead_volume + p.rest_volume * (1.0 + eps)
        return {**self.initial_gas(volume), "extension": eps}

    def diagnose(self, time, values):
        """Pressures past the buckling limit: the straight-tube model (force_balance) no longer holds
        there (the law mode's eps(p) is the user's own curve, buckled or not)."""
        if not self.force_balance:
            return []
        gauge = values.get("gauge_pressure")
        limit = self.params.buckling_pressure
        if gauge is None or len(gauge) == 0 or not np.nanmax(gauge) > limit:
            return []
        first = float(np.asarray(time)[np.argmax(gauge > limit)])
        return [f"gauge pressure reached {np.nanmax(gauge) / 1e3:.1f} kPa (from t = {first:.3g} s), above the "
                f"buckling pressure {limit / 1e3:g} kPa: the real actuator buckles there ([SM] Fig. S10C) and the "
                f"straight-tube model does not describe it"]

    def _force_balance(self, s):
        """Rows and outputs of the end caps' force balance (module docstring)."""
        p = s.p
        pressure = self.pressure(s)
        gauge = pressure - p.ambient_pressure
        # the rate is an algebraic variable tied to the state's derivative by its own row: as y' alone it
        # is known to ~(the extension's tolerance)/h only, too coarse for the feet, whose contact
        # velocities nearly cancel at an anchored foot (the gait's pose rates are algebraic likewise)
        eps, rate = s.x.extension, s.z.extension_rate
        area0 = self.inner_area(s)
        wall = tube.wall_area(area0, p.wall_thickness)
        damping = 4.0 * p.wall_viscosity * wall * rate
        outputs = {}
        if self.hgo:
            hoop = s.z.hoop_stretch
            axial_row, hoop_row, tube_force, energy = tube.equilibrium_rows(
                eps, hoop, gauge, area0, wall, p.matrix_c10, p.fibre_k1, p.fibre_k2, p.fibre_angle)
            volume = p.dead_volume + p.rest_volume * hoop * hoop * (1.0 + eps)
            outputs["wall_energy"] = wall * p.rest_length * energy
        else:
            hoop = 1.0
            tube_force = area0 * self._table_law(eps, s, inverse=True)
            axial_row = gauge * area0 - tube_force
            hoop_row = None
            volume = p.dead_volume + p.rest_volume * (1.0 + eps)
        rows_axial = Row(axial_row - damping - s.u.load - s.u.strain_load / p.rest_length, 1.0)
        volume_rate = 0.0
        if self.energy:
            # V' = V0 (2 lambda_t lambda_z lambda_t' + lambda_t^2 eps'), lambda_t' from the hoop row
            # differentiated implicitly: h_t lambda_t' + h_z eps' + h_p p' = 0
            hoop_rate = 0.0
            if hoop_row is not None:
                hoop_rate = -(derivative(hoop_row, eps) * rate + derivative(hoop_row, pressure) * s.dx.pressure) \
                    / derivative(hoop_row, hoop)
            volume_rate = p.rest_volume * (2.0 * hoop * (1.0 + eps) * hoop_rate + hoop * hoop * rate)
        rows, gas_outputs = self.gas_rows(s, volume, volume_rate)
        # rows in the order of the variables: states (mass, [pressure], extension), then algebraics
        rows.insert(2 if self.energy else 1, Row(s.dx.extension - rate, 1.0))
        if hoop_row is not None:
            rows.append(Row(hoop_row, 1.0))
        rows.append(rows_axial)
        outputs.update(gas_outputs)
        outputs.update(length=p.rest_length * (1.0 + eps), length_rate=p.rest_length * rate,
                       tube_force=tube_force, damping_force=damping, cap_force=gauge * area0 * hoop * hoop)
        return Equations(rows=rows, outputs=outputs)

    def equations(self, s):
        if self.force_balance:
            return self._force_balance(s)
        pressure = self.pressure(s)
        law = self.extension(s, pressure - s.p.ambient_pressure)
        eps = s.z.extension
        volume = s.p.dead_volume + s.p.rest_volume * (1.0 + eps)
        # V' = V0 d eps/dt, with d eps/dt = (d eps/d p) p' on the law (energy model only)
        rate = s.p.rest_volume * derivative(law, pressure) * s.dx.pressure if self.energy else 0.0
        rows, outputs = self.gas_rows(s, volume, rate)
        rows.append(Row(eps - law, 0.3))
        outputs["length"] = s.p.rest_length * (1.0 + eps)
        return Equations(rows=rows, outputs=outputs)

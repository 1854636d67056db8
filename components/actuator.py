"""The fibre-reinforced actuator as a chamber whose volume grows with its extension.

Until the body-mechanics model supplies the force balance, the extension follows a
quasi-static pressure-extension law eps(p_gauge): a smooth saturating parametric law or a
measured, monotone table (piecewise-cubic Hermite, PCHIP). Volume V = V_dead + V0 (1 + eps);
the extension is an algebraic variable of the DAE (DESIGN.md §3). With ``thermal = "energy"``
(chamber.py) the p dV work needs the volume rate, V' = V0 (d eps/d p) p', with d eps/d p
the symbolic derivative of the law (pressure is then a state).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.component import Equations, Row, Var, param
from cosim.expr import Expr, derivative, div, eq, fabs, logical_and, logical_or, ne, tanh, where
from components.chamber import ChamberBase, GasParams


def tanh_extension(gauge_pressure, max_extension, half_pressure, width):
    r"""Smooth, monotone, saturating extension law eps(p_g) [-] (PERFORMANCE.md §1).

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
    PchipInterpolator), written with :mod:`cosim.expr` so that the knots and values may be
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
    """Evaluate a piecewise cubic (knots and coefficient symbols or numbers) with linear
    extrapolation outside [knots[0], knots[-1]]."""
    m = len(knots) - 1
    y_end = coefficients[m - 1][3] + (knots[m] - knots[m - 1]) * (
        coefficients[m - 1][2] + (knots[m] - knots[m - 1]) * (
            coefficients[m - 1][1] + (knots[m] - knots[m - 1]) * coefficients[m - 1][0]))
    out = y_end + slope_right * (x - knots[m])
    for i in range(m - 1, -1, -1):
        c0, c1, c2, c3 = coefficients[i]
        d = x - knots[i]
        out = where(x < knots[i + 1], c3 + d * (c2 + d * (c1 + d * c0)), out)
    return where(x < knots[0], coefficients[0][3] + slope_left * (x - knots[0]), out)


@dataclass(frozen=True, kw_only=True)
class ActuatorChamberParams(GasParams):
    rest_volume: float = param(10e-6, unit="m^3", positive=True,
                               doc="internal volume of the actuator at rest (V0)",
                               source="FACTS.md Gaps 3 (Est. 9-14 mL); PERFORMANCE.md §1 V0 = 10 mL")
    dead_volume: float = param(0.0, unit="m^3", nonnegative=True,
                               doc="rigid volume in series (tubing, valve chamber)", source="none by default")
    rest_length: float = param(0.14, unit="m", positive=True, doc="actuator length at rest",
                               source="FACTS.md Gaps 2-3 (Est. 12-15 cm)")
    extension_law: str = param("tanh", unit="", choices=("tanh", "table"),
                               doc="pressure-extension law: 'tanh' (parametric) or 'table' (PCHIP)",
                               source="DESIGN.md §3")
    max_extension: float = param(0.34, unit="1", positive=True, doc="saturation extension of the tanh law",
                                 source="PERFORMANCE.md §1 eps_max")
    half_pressure: float = param(15e3, unit="Pa", positive=True, doc="gauge pressure of the tanh law's midpoint",
                                 source="PERFORMANCE.md §1 P50")
    pressure_width: float = param(7e3, unit="Pa", positive=True, doc="width of the tanh law",
                                  source="PERFORMANCE.md §1 W")
    table_pressure: tuple = param((), unit="Pa", doc="gauge pressures of the extension table (increasing)",
                                  source="measured curve, e.g. [SM] Fig. S6A")
    table_extension: tuple = param((), unit="1", doc="extension at each table pressure (non-decreasing)",
                                   source="measured curve, e.g. [SM] Fig. S6A")


class ActuatorChamber(ChamberBase):
    """A chamber of volume V_dead + V0 (1 + eps(p_g)), eps from a pressure-extension law."""

    type_name = "actuator_chamber"
    Params = ActuatorChamberParams
    extra_algebraics = (Var("extension", "1", "axial extension (strain) of the actuator", 0.3),)
    extra_outputs = (Var("length", "m", "actuator length", 0.1),)

    def check(self):
        p = self.params
        if p.extension_law != "table":
            return []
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

    def _table_law(self, gauge, s=None):
        """The PCHIP table law. With the symbols ``s`` the knots are the runtime tuple parameters
        and the slopes and coefficients derived slots computed from them (so a new table of the
        same length needs no re-assembly); without, floats (initial values)."""
        p = self.params
        if s is None:
            xs, ys = list(p.table_pressure), list(p.table_extension)
            number = lambda value, label: value  # noqa: E731
        else:
            xs, ys = list(s.p.table_pressure), list(s.p.table_extension)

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

    def initial_extension(self) -> float:
        p = self.params
        g = p.initial_pressure - p.ambient_pressure
        if p.extension_law == "tanh":
            return float(tanh_extension(g, p.max_extension, p.half_pressure, p.pressure_width))
        return float(self._table_law(g))

    def initial(self):
        p = self.params
        eps = self.initial_extension()
        volume = p.dead_volume + p.rest_volume * (1.0 + eps)
        return {**self.initial_gas(volume), "extension": eps}

    def equations(self, s):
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

"""The fibre-reinforced actuator as a chamber whose volume grows with its extension.

Until the body-mechanics model supplies the force balance, the extension follows a
quasi-static pressure-extension law eps(p_gauge): a smooth saturating parametric law or a
measured, monotone table (piecewise-cubic Hermite, PCHIP). Volume V = V_dead + V0 (1 + eps);
the extension is an algebraic variable of the DAE (DESIGN.md §3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.component import Equations, Row, Var, param
from cosim.expr import tanh, where
from components.chamber import ChamberBase, GasParams


def tanh_extension(gauge_pressure, max_extension, half_pressure, width):
    r"""Smooth, monotone, saturating extension law eps(p_g) [-] (PERFORMANCE.md §1).

    .. math:: \varepsilon = \varepsilon_{max}\,\frac{\tanh((p_g - P_{50})/W) + \tanh(P_{50}/W)}{1 + \tanh(P_{50}/W)}

    eps(0) = 0; with the defaults 0.098 at 12 kPa (the robot elongates < 10 % at the valve's
    12 kPa minimum, [SM] "Operational principle"), 0.32 at 25 kPa, saturating at 0.34.
    """
    offset = tanh(half_pressure / width)
    return max_extension * (tanh((gauge_pressure - half_pressure) / width) + offset) / (1.0 + offset)


def pchip_coefficients(xs, ys) -> np.ndarray:
    """Coefficients c[k, i] of the monotone cubic Hermite (Fritsch-Carlson, as scipy's
    PchipInterpolator) on each interval: y = sum_k c[k] (x - x_i)^(3-k)."""
    from scipy.interpolate import PchipInterpolator

    return PchipInterpolator(np.asarray(xs, float), np.asarray(ys, float)).c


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
    algebraics = ChamberBase.algebraics + (Var("extension", "1", "axial extension (strain) of the actuator", 0.3),)
    outputs = ChamberBase.common_outputs + (Var("length", "m", "actuator length", 0.1),)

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
        if any(b < a for a, b in zip(ys, ys[1:])):
            return [("table_extension", f"{list(ys)} must be non-decreasing (a monotone law)")]
        if any(e <= -1.0 for e in ys):
            return [("table_extension", "extensions must stay above -1 (positive volume)")]
        return []

    def reference_volume(self):
        return self.params.rest_volume + self.params.dead_volume

    def _table_law(self, gauge, number):
        """The PCHIP table law; ``number(value, label)`` turns each coefficient into a
        runtime parameter (equations) or leaves it a float (initial values)."""
        p = self.params
        coeffs = pchip_coefficients(p.table_pressure, p.table_extension)
        knots = [number(v, f"table_pressure[{i}]") for i, v in enumerate(p.table_pressure)]
        cs = [[number(coeffs[k, i], f"pchip[{i},{k}]") for k in range(4)] for i in range(coeffs.shape[1])]
        # end slopes of the Hermite cubic continue linearly outside the table
        h = p.table_pressure[-1] - p.table_pressure[-2]
        right = 3 * coeffs[0, -1] * h * h + 2 * coeffs[1, -1] * h + coeffs[2, -1]
        return piecewise_cubic(gauge, knots, cs, number(coeffs[2, 0], "slope_left"), number(right, "slope_right"))

    def extension(self, s, gauge):
        p = self.params
        if p.extension_law == "tanh":
            return tanh_extension(gauge, s.p.max_extension, s.p.half_pressure, s.p.pressure_width)
        return self._table_law(gauge, s.constant)

    def initial_extension(self) -> float:
        p = self.params
        g = p.initial_pressure - p.ambient_pressure
        if p.extension_law == "tanh":
            return float(tanh_extension(g, p.max_extension, p.half_pressure, p.pressure_width))
        return float(self._table_law(g, lambda value, label: float(value)))

    def initial(self):
        p = self.params
        eps = self.initial_extension()
        volume = p.dead_volume + p.rest_volume * (1.0 + eps)
        return {"mass": volume * self.density(p.initial_pressure), "pressure": p.initial_pressure,
                "extension": eps}

    def equations(self, s):
        gauge = s.z.pressure - s.p.ambient_pressure
        eps = s.z.extension
        volume = s.p.dead_volume + s.p.rest_volume * (1.0 + eps)
        rows, outputs = self.gas_rows(s, volume)
        rows.append(Row(eps - self.extension(s, gauge), 0.3))
        outputs["length"] = s.p.rest_length * (1.0 + eps)
        return Equations(rows=rows, outputs=outputs)

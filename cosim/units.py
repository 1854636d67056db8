"""Units at the boundary: the only module that imports pint.

Scene values are SI numbers or quoted quantities ("25 kPa", "10 mL", "2 mL/s", "20 degC");
inside the package everything is an SI float in the unit its parameter declares.
"""

from __future__ import annotations

import functools
import math

import pint


@functools.lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry:
    ureg = pint.UnitRegistry(autoconvert_offset_to_baseunit=True)
    return ureg


class UnitProblem(ValueError):
    """A value whose unit does not fit; the message says what was expected."""


def _unit(text: str):
    ureg = registry()
    return ureg.Unit("dimensionless" if text in ("", "1", "-") else text)


def check_unit(text: str) -> None:
    """Raise UnitProblem if ``text`` is not a unit pint understands."""
    try:
        _unit(text)
    except Exception as exc:  # pint raises several types
        raise UnitProblem(f"unknown unit {text!r} ({exc})") from None


def same_dimension(a: str, b: str) -> bool:
    return _unit(a).dimensionality == _unit(b).dimensionality


def to_si(value, unit: str) -> float:
    """``value`` (a number already in ``unit``, or a string with a unit) as a float in ``unit``."""
    if isinstance(value, bool):
        raise UnitProblem(f"expected a number in {unit or 'dimensionless'}, got a boolean")
    if isinstance(value, (int, float)):
        return float(value)
    if not isinstance(value, str):
        raise UnitProblem(f"expected a number or a quantity string in {unit}, got {type(value).__name__}")
    ureg = registry()
    try:
        q = ureg.Quantity(value.strip())
    except Exception as exc:
        raise UnitProblem(f"cannot read {value!r} as a quantity ({exc})") from None
    target = _unit(unit)
    if q.dimensionality != target.dimensionality:
        expected = f"{target:~P}" if unit not in ("", "1", "-") else "dimensionless"
        raise UnitProblem(f"{value!r} has dimension {q.dimensionality}, expected a quantity in {expected}")
    out = float(q.to(target).magnitude)
    out = float(f"{out:.15g}")  # drop conversion round-off: "10 mL" is exactly 1e-05 m^3
    if math.isnan(out):
        raise UnitProblem(f"{value!r} is not a number")
    return out


def describe(unit: str) -> str:
    """A short human form of a unit for messages ('Pa', 'm^3', 'dimensionless')."""
    return unit if unit not in ("", "1", "-") else "dimensionless"

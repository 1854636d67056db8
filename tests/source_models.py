"""Small source components shared by test modules of different layers (external blocks, FMU import)."""

from __future__ import annotations

from dataclasses import dataclass

from cosim.core.component import Component, Equations, Row, Var, param

U = 1.0   # the constant's default value


@dataclass(frozen=True, kw_only=True)
class ConstantParams:
    value: float = param(U, unit="1", doc="value")


class Constant(Component):
    """An algebraic constant u = value: the input of a block or an FMU under test."""

    type_name = "constant"
    Params = ConstantParams
    algebraics = (Var("u", "1", "the constant", 1.0),)

    def equations(self, s):
        return Equations(rows=[Row(s.z.u - s.p.value, 1.0)])

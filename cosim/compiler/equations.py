"""The components' own equations, built against the parameter slots and checked against their
declarations (one residual row per state and algebraic, every output and event given)."""

from __future__ import annotations

from cosim.compiler.parameters import ParameterSlots
from cosim.core import deadline
from cosim.core.component import Component, Equations, Row, Symbols
from cosim.core.expr import Expr


def build_equations(components, params: ParameterSlots, problems: list):
    """Each component's Equations and Symbols by name (an external block has no rows of its own);
    the problems of the declarations are appended to ``problems``."""
    built: dict[str, Equations] = {}
    symbols: dict[str, Symbols] = {}
    for c in components:
        deadline.check(f"building the equations of components.{c.name}")
        s = Symbols(c, params.allocate)
        symbols[c.name] = s
        if c.external:
            built[c.name] = Equations(rows=[])
            continue
        eqs = c.equations(s)
        problems += check_equations(c, eqs)
        built[c.name] = eqs
    return built, symbols


def check_equations(c: Component, eqs: Equations) -> list[tuple[str, str]]:
    """What does not match between ``c``'s declaration and the equations it returned."""
    key = f"components.{c.name}"
    out = []
    expected = len(c.states) + len(c.algebraics)
    if len(eqs.rows) != expected:
        out.append((key, f"{type(c).__name__} returned {len(eqs.rows)} residual rows for "
                    f"{expected} states and algebraics"))
    for r in eqs.rows:
        if not isinstance(r, Row) or not (isinstance(r.nominal, Expr) or r.nominal > 0):
            out.append((key, f"residual rows must be Row(expr, nominal > 0), got {r!r}"))
    missing = [v.name for v in c.outputs if v.name not in eqs.outputs]
    extra = [k for k in eqs.outputs if k not in {v.name for v in c.outputs}]
    if missing or extra:
        out.append((key, f"outputs do not match the declaration (missing {missing}, undeclared {extra})"))
    missing_ev = [e.name for e in c.events if e.name not in eqs.events]
    if missing_ev:
        out.append((key, f"no expression for events {missing_ev}"))
    return out

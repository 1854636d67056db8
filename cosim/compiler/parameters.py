"""The parameter vector of an assembly: runtime slots allocated while the components' equations
are built, and the one evaluator of expressions of those slots.

Every user value is a slot (so binding new values never recompiles); a derived slot holds an
expression of earlier slots, evaluated here and again by :meth:`cosim.compiler.system.System.bind`.
"""

from __future__ import annotations

from cosim.core.expr import Expr, as_expr, evaluate, symbol, symbols_of


class ParameterSlots:
    """Runtime parameter slots allocated while equations are built.

    A slot holds a user value, or a derived value: an expression of earlier slots, evaluated
    here and again by :meth:`System.bind`. Shared slots (the scene's environment) are one per label for every component.
    """

    def __init__(self):
        self.labels: list[str] = []
        self.values: list[float] = []
        self.derived: list[tuple[int, Expr]] = []
        self._shared: dict[str, Expr] = {}

    def allocate(self, label: str, value, shared: bool = False) -> Expr:
        """The slot of ``label``: a new one, or, for a ``shared`` value (the scene's [environment]),
        the one every component shares."""
        if shared and label in self._shared:
            return self._shared[label]
        slot = len(self.values)
        self.labels.append(label)
        if isinstance(value, Expr) and value.op != "num":
            self.derived.append((slot, value))
            value = evaluate_params(value, self.values)
        self.values.append(float(value))
        sym = symbol("p", slot)
        if shared:
            self._shared[label] = sym
        return sym


def evaluate_params(expr, values) -> float:
    """Value of an expression of parameter slots ('p', k) for the parameter vector ``values``."""
    expr = as_expr(expr)
    leaves = {}
    for s in symbols_of([expr]):
        if s.payload[0] != "p":
            raise ValueError(f"a derived parameter may depend only on parameters, not on {s.payload}")
        leaves[s.payload] = values[s.payload[1]]
    return float(evaluate(expr, leaves, ieee=True))   # the generated code's value: inf/nan, not an exception

"""Parameter folding: every parameter-only subexpression of the model becomes a parameter slot of
its own, computed once per parameter set instead of at every residual and Jacobian call."""

from __future__ import annotations

from cosim.compiler.parameters import ParameterSlots, evaluate_params
from cosim.core.expr import Expr, replace, symbol, walk


def fold_parameters(params: ParameterSlots, runtime: set[int], rows, jac, event_exprs, out_exprs, resets):
    """Fold every parameter-only subexpression of the model (cos(fibre angle), a quotient of two
    parameters, a nominal times a coefficient; none of the slots in ``runtime``, which change during
    a run) into a slot of its own, computed once per parameter set instead of at every residual and
    Jacobian call: its value is the generated code's to the bit (cosim.core.expr.evaluate does the same
    operations in the same order, libm for the functions), and System.bind and an FMU's set-up
    recompute it. Returns the (slot, expression) pairs and the rewritten expressions."""
    pairs = [(slot, e) for slot, e in jac]
    groups = [list(rows), [e for _, e in pairs], list(event_exprs), list(out_exprs),
              [e for reset in resets for _, e in reset]]
    roots = [e for g in groups for e in g if isinstance(e, Expr)]
    targets = _largest_constants(roots, runtime)
    if not targets:
        return (), (rows, jac, event_exprs, out_exprs, resets)
    mapping, hoisted = _allocate(params, targets)
    new = [replace(g, mapping) for g in groups]
    it = iter(new[4])
    new_resets = [tuple((i, next(it)) for i, _ in reset) for reset in resets]
    return tuple(hoisted), (new[0], [(slot, e) for (slot, _), e in zip(pairs, new[1])], new[2], new[3],
                            new_resets)


def _largest_constants(roots, runtime: set[int]) -> list[Expr]:
    """The largest constant subexpressions of ``roots`` in first-found order: operations (not
    leaves, not conditions) of numbers and non-runtime parameters under a varying parent, and
    constant roots."""
    constant: dict[Expr, bool] = {}
    targets: list[Expr] = []
    chosen: set[Expr] = set()

    def take(node):
        if node.args and not node.is_condition and node not in chosen:
            chosen.add(node)
            targets.append(node)

    for node in walk(roots):     # children before parents
        if node.op == "sym":
            kind, key = node.payload
            constant[node] = kind == "p" and key not in runtime
        elif node.op in ("num", "bool"):
            constant[node] = True
        else:
            constant[node] = all(constant[a] for a in node.args)
            if not constant[node]:
                for a in node.args:
                    if constant[a]:
                        take(a)
    for r in roots:
        if constant[r]:
            take(r)
    return targets


def _allocate(params: ParameterSlots, targets: list[Expr]):
    """A slot ``hoisted[k]`` for each target, valued from the slots before it; returns the mapping
    target -> slot symbol and the (slot, expression) pairs."""
    mapping, hoisted = {}, []
    for node in targets:
        slot = len(params.values)
        params.labels.append(f"hoisted[{len(hoisted)}]")
        params.values.append(evaluate_params(node, params.values))
        mapping[node] = symbol("p", slot)
        hoisted.append((slot, node))
    return mapping, hoisted

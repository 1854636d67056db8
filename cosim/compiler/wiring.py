"""Wiring: checks of the scene's names and connections, and inputs resolved to what feeds them.

:func:`check_wiring` judges the connections against the declared variables and inputs (names,
unit dimensions, single-connection inputs, unconnected required inputs, inputs that go in pairs
or are returned by an output) and collects every problem; :class:`Resolver` replaces each input
of the equations by the expression it is wired to.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

from cosim.core import units
from cosim.core.component import Component
from cosim.core.errors import SceneError
from cosim.core.expr import Expr, as_expr, substitute, symbol, symbols_of


@dataclass(frozen=True)
class Connection:
    """One wire of the scene: a variable feeding an input."""

    source: str   # "component.variable" (a state, algebraic or output)
    target: str   # "component.input"
    key: str = "connections"   # where in the scene it came from, for messages


def duplicate_names(components) -> list[tuple[str, str]]:
    seen, problems = set(), []
    for c in components:
        if c.name in seen:
            problems.append((f"components.{c.name}", "duplicate component name"))
        seen.add(c.name)
    return problems


def check_wiring(components: list[Component], connections: list[Connection], skip=frozenset(),
                 exposed=frozenset()):
    """Check connections against the declared variables and inputs (names, unit dimensions,
    single-connection inputs, unconnected required inputs) without building any equation.

    Connections touching a component named in ``skip`` (one that failed to load) are not
    judged; variables in ``exposed`` are read from outside (an FMU's outputs). Returns (problems,
    wired, declared variables, declared inputs).
    """
    problems: list[tuple[str, str]] = []
    declared_vars: dict[str, tuple[Component, str, object]] = {}
    for c in components:
        for kind, group in (("state", c.states), ("algebraic", c.algebraics), ("output", c.outputs)):
            for v in group:
                declared_vars[f"{c.name}.{v.name}"] = (c, kind, v)
    declared_inputs = {f"{c.name}.{i.name}": (c, i) for c in components for i in c.inputs}

    wired: dict[str, list[str]] = {}
    unjudged: set[str] = set()
    for con in connections:
        if con.source.split(".")[0] in skip or con.target.split(".")[0] in skip:
            unjudged.add(con.target)
            continue
        ok = True
        if con.source not in declared_vars:
            problems.append((con.key, f"'from = {con.source!r}' is not a variable of the scene "
                             f"(expected 'component.variable', one of: {_short(declared_vars)})"))
            ok = False
        if con.target not in declared_inputs:
            problems.append((con.key, f"'to = {con.target!r}' is not an input of the scene "
                             f"(expected 'component.input', one of: {_short(declared_inputs)})"))
            ok = False
        if not ok:
            continue
        src_unit = declared_vars[con.source][2].unit
        comp, inp = declared_inputs[con.target]
        if not units.same_dimension(src_unit, inp.unit):
            problems.append((con.key, f"cannot connect {con.source} [{src_unit}] to {con.target} "
                             f"[{inp.unit}]: the units have different dimensions"))
            continue
        if wired.get(con.target) and not inp.summed:
            problems.append((con.key, f"input {con.target} takes one connection, got a second one "
                             f"(from {con.source}; the first is from {wired[con.target][0]})"))
            continue
        wired.setdefault(con.target, []).append(con.source)

    for target, (comp, inp) in declared_inputs.items():
        if not wired.get(target) and inp.default is None and target not in unjudged:
            problems.append(("connections", f"input {target} ({inp.description}) is not connected; "
                             f"add a [[connections]] entry with to = \"{target}\""))
    problems += _pair_problems(declared_inputs, declared_vars, wired, unjudged)
    problems += _return_problems(declared_inputs, declared_vars, wired, unjudged, exposed)
    return problems, wired, declared_vars, declared_inputs


def _bad_declaration(comp, inp, relation: str, name: str, what: str) -> tuple[str, str]:
    return (f"components.{comp.name}", f"{type(comp).__name__} declares input {inp.name} {relation} {name!r}, "
                                       f"which is not one of its {what}")


def _return_problems(declared_inputs, declared_vars, wired, unjudged, exposed=frozenset()) -> list[tuple[str, str]]:
    """Inputs declared ``returned_by`` an output, wired while that output feeds nothing: name the
    output and the inputs of its name and unit it could go to."""
    problems = []
    sources = {src for srcs in wired.values() for src in srcs} | set(exposed)
    for target, (comp, inp) in declared_inputs.items():
        if not inp.returned_by or not wired.get(target) or target in unjudged:
            continue
        out = f"{comp.name}.{inp.returned_by}"
        if out not in declared_vars:
            problems.append(_bad_declaration(comp, inp, "returned by", inp.returned_by, "variables"))
            continue
        if out in sources:
            continue
        unit = declared_vars[out][2].unit
        fits = [t for t, (c, i) in declared_inputs.items()
                if c is not comp and i.name == inp.returned_by and units.same_dimension(i.unit, unit)]
        hint = (f"([[connections]] from = \"{out}\", to = \"{fits[0]}\")" if len(fits) == 1 else
                f"to one of {', '.join(fits)}" if fits else f"to the input [{unit}] that takes it")
        problems.append(("connections", f"input {target} is connected (from {', '.join(wired[target])}) but "
                         f"{out} ({declared_vars[out][2].description}) feeds nothing: what the first brings in "
                         f"would be lost; connect {out} {hint}"))
    return problems


def _pair_problems(declared_inputs, declared_vars, wired, unjudged) -> list[tuple[str, str]]:
    """Inputs declared ``wired_with`` each other (a rate and its value) wired one without the other,
    or with different numbers of connections: name the missing input and what to connect to it."""
    problems = []
    for target, (comp, inp) in declared_inputs.items():
        if not inp.wired_with:
            continue
        partner = f"{comp.name}.{inp.wired_with}"
        if partner not in declared_inputs:
            problems.append(_bad_declaration(comp, inp, "wired with", inp.wired_with, "inputs"))
            continue
        if target in unjudged or partner in unjudged:
            continue
        for a, b in ((target, partner), (partner, target)):
            have, missing = wired.get(a, []), wired.get(b, [])
            if len(have) <= len(missing):
                continue
            fed = {m.split(".")[0] for m in missing}
            hints = [h for h in (_partner_source(src, declared_inputs[a][1].name, declared_inputs[b][1].name,
                                                 declared_inputs[b][1].unit, declared_vars)
                                 for src in have if src.split(".")[0] not in fed) if h]
            what = (f"connect {' and '.join(hints)} to it" if hints else
                    f"connect the variable [{declared_inputs[b][1].unit}] that goes with {', '.join(have)} to it")
            state = (f"has {len(missing)} connection{'s' if len(missing) != 1 else ''} but {a} has {len(have)}"
                     if missing else f"is not connected but {a} is")
            entry = (f"from = \"{hints[0]}\", to = \"{b}\"" if len(hints) == 1 else f"to = \"{b}\"")
            problems.append(("connections", f"input {b} {state} (from {', '.join(have)}); the two go together "
                             f"(a missing one reads its default, e.g. a zero rate): {what} "
                             f"([[connections]] {entry})"))
    return problems


def _partner_source(source: str, name: str, partner: str, unit: str, declared_vars) -> str | None:
    """The variable of ``source``'s component that most likely goes to input ``partner``, given that
    ``source`` goes to input ``name`` (``actuator.extension`` -> ``actuator.extension_rate``)."""
    comp, var = source.split(".", 1)
    guess = var.replace(name, partner) if name in var else partner
    fits = [v.split(".", 1)[1] for v, (c, _, decl) in declared_vars.items()
            if c.name == comp and units.same_dimension(decl.unit, unit)]
    best = difflib.get_close_matches(guess, fits, n=1, cutoff=0.5)
    return f"{comp}.{best[0]}" if best else None


def _short(names, limit: int = 12) -> str:
    names = list(names)
    text = ", ".join(names[:limit])
    return text + (", ..." if len(names) > limit else "")


class Resolver:
    """Replaces each input by what it is wired to (summing several for summed inputs; an
    unconnected input takes its default or the scene's environment value)."""

    def __init__(self, components, built, symbols, wired, declared_vars, declared_inputs):
        self.wired, self.declared_vars, self.declared_inputs = wired, declared_vars, declared_inputs
        self.symbols = symbols
        self.output_expr = {f"{c.name}.{k}": as_expr(v) for c in components for k, v in built[c.name].outputs.items()}
        self.inputs: dict[str, Expr] = {}
        self.stack: list[str] = []

    def input(self, target: str) -> Expr:
        if target in self.inputs:
            return self.inputs[target]
        comp, inp = self.declared_inputs[target]
        if self.wired.get(target):
            total: Expr | float = 0.0
            for src in self.wired[target]:
                total = total + self.source(src)
        elif inp.env_default:
            total = getattr(self.symbols[comp.name].env, inp.env_default)
        else:
            total = float(inp.default)
        self.inputs[target] = as_expr(total)
        return self.inputs[target]

    def source(self, src: str) -> Expr:
        if self.declared_vars[src][1] != "output":
            return symbol("var", src)
        if src in self.stack:
            raise SceneError([("connections", "algebraic loop through outputs: " + " -> ".join(self.stack + [src]))])
        self.stack.append(src)
        expr = self.resolve(self.output_expr[src])
        self.stack.pop()
        return expr

    def resolve(self, e: Expr) -> Expr:
        ins = symbols_of([e], ("in",))
        if not ins:
            return e
        return substitute([e], {s: self.input(s.payload[1]) for s in ins})[0]

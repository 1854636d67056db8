"""External blocks as the compiler sees them (the blocks themselves are :mod:`cosim.solver.blocks`).

A component with ``external = True`` has no equations: its rows are computed by native code. The
compiler gives such a block its rows and the variables they depend on (its own unknowns, then its
inputs, which must be wired to states or algebraics), instantiating it through the component's
``block_spec(rows, deps, number)``, which raises :class:`BlockError` when the block cannot be
built; an input wired to an output (an expression, which a block cannot read) is fed through an
algebraic copy (:func:`copy_inputs`).
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.compiler.parameters import evaluate_params
from cosim.compiler.wiring import Connection
from cosim.core import units
from cosim.core.component import Component, Equations, Input, Row, Var
from cosim.core.expr import symbols_of


class BlockError(Exception):
    """A block that cannot be built, or failed while the reference backend evaluated it
    (``block``: its index in the system, -1 when not known)."""

    def __init__(self, message: str = "", block: int = -1):
        super().__init__(message)
        self.block = block


@dataclass(frozen=True, kw_only=True)
class _NoParams:
    pass


class InputCopies(Component):
    """Algebraic copies ``z = u`` of an external block's inputs that are wired to other components'
    outputs (expressions, which a block cannot read): the block reads the copies instead."""

    type_name = "block_inputs"
    Params = _NoParams

    def __init__(self, name: str, block: str, inputs: list, nominals: dict):
        super().__init__(name)
        self.block = block
        self.inputs = tuple(Input(i.name, i.unit, i.description, summed=i.summed, default=i.default) for i in inputs)
        self.algebraics = tuple(Var(i.name, i.unit, f"input {i.name} of {block} (fed by outputs)", nominals[i.name])
                                for i in inputs)
        self._guess = {i.name: float(i.default or 0.0) for i in inputs}

    def initial(self):
        return dict(self._guess)

    def equations(self, s):
        return Equations(rows=[Row(getattr(s.z, v.name) - getattr(s.u, v.name), v.nominal) for v in self.algebraics])


def copy_inputs(components, connections):
    """(components, connections) with an :class:`InputCopies` component (``NAME__inputs``) for every
    external block whose inputs are wired to outputs of other components; the connections into those
    inputs go to the copies, and the copies feed the block. Connections the wiring check would refuse
    (unknown names, unit dimensions) are left as they are, so its messages name what the scene says."""
    outputs = {f"{c.name}.{v.name}": v for c in components for v in c.outputs}
    blocks = {c.name: c for c in components if c.external}
    moved: dict[str, dict[str, list]] = {}
    for con in connections:
        comp, _, inp = con.target.partition(".")
        block = blocks.get(comp)
        declared = {i.name: i for i in block.inputs} if block is not None else {}
        if inp in declared and con.source in outputs and units.same_dimension(outputs[con.source].unit,
                                                                              declared[inp].unit):
            moved.setdefault(comp, {}).setdefault(inp, [])
    if not moved:
        return components, connections
    extra, out = [], []
    for comp, inputs in moved.items():
        block = blocks[comp]
        copy = f"{comp}__inputs"
        declared = [i for i in block.inputs if i.name in inputs]
        nominals = {}
        for i in declared:
            srcs = [outputs[c.source].nominal for c in connections if c.target == f"{comp}.{i.name}" and c.source in outputs]
            nominals[i.name] = max(srcs, default=1.0)
        extra.append(InputCopies(copy, comp, declared, nominals))
        out += [Connection(f"{copy}.{i.name}", f"{comp}.{i.name}", key=f"input {comp}.{i.name}") for i in declared]
    for con in connections:
        comp, _, inp = con.target.partition(".")
        if comp in moved and inp in moved[comp]:
            con = Connection(con.source, f"{comp}__inputs.{inp}", key=con.key)
        out.append(con)
    return list(components) + extra, out


def block_specs(components, index, resolver, problems, values):
    """External blocks: their rows, dependencies and events (see cosim.solver.blocks)."""
    out = []
    for c in components:
        if not c.external:
            continue
        deps = []
        for v in (*c.states, *c.algebraics):
            deps.append(index[f"{c.name}.{v.name}"])
        for inp in c.inputs:
            e = resolver.input(f"{c.name}.{inp.name}")
            if hasattr(c, "constant_input") and all(sym.payload[0] == "p" for sym in symbols_of([e])):
                # unwired, or wired to an output of parameters only (an atmosphere): the block holds it
                c.constant_input(inp.name, evaluate_params(e, values))
                continue
            if not (e.op == "sym" and e.payload[0] == "var"):
                problems.append((f"components.{c.name}", f"input {inp.name} of an external block must be wired "
                                 f"to a state or algebraic variable (got {e!r})"))
                continue
            deps.append(index[e.payload[1]])
        rows = [index[f"{c.name}.{v.name}"] for v in (*c.states, *c.algebraics)]
        try:
            out.append(c.block_spec(rows, deps, len(out)))
        except BlockError as exc:
            problems.append((f"components.{c.name}", str(exc)))
    return out

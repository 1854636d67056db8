"""Layout of the solver vector and the model's expressions in it.

The solver vector y holds the states then the algebraics of each component in scene order, each
scaled by its nominal value (physical x = nominal * y, the nominal a runtime parameter slot); each
residual row is divided by its own nominal. :func:`scaled_leaves` maps the components' symbols to those
scaled leaves, and :func:`scaled_rows`, :func:`model_events` and :func:`model_outputs` collect the expressions of the
model in them (``finish``: an expression with its inputs resolved and its leaves mapped).
"""

from __future__ import annotations

import numpy as np

from cosim.compiler.system import EventInfo, VarInfo
from cosim.core.expr import Expr, symbol


def solver_variables(components, problems):
    """The solver vector's variables (VarInfo) and their scaled initial values and guesses; a state
    without an initial value is a problem."""
    variables: list[VarInfo] = []
    z0: list[float] = []
    for c in components:
        init = c.initial()
        for kind, group in (("state", c.states), ("algebraic", c.algebraics)):
            for v in group:
                nom = float(c.nominal(v.name))
                variables.append(VarInfo(f"{c.name}.{v.name}", c.name, v.unit, v.description, kind, nom))
                if kind == "state" and v.name not in init:
                    problems.append((f"components.{c.name}", f"no initial value for state {v.name}"))
                z0.append(float(init.get(v.name, nom)) / nom)
    return variables, z0


def mode_slots(components):
    """(component, slot name, mode enum) of every mode slot, in scene order."""
    return [(c, name, enum) for c in components for name, enum in c.mode_slots]


def initial_modes(slots) -> np.ndarray:
    """The initial mode of every slot."""
    out = []
    for c, name, _ in slots:
        m = c.initial_mode()
        out.append(int(m[name]) if isinstance(m, dict) else int(m))
    return np.array(out, dtype=np.int32)


def scaled_leaves(variables, params, slots):
    """Scaled solver leaves for the components' symbols; nominals are runtime parameters."""
    leaf_map: dict[Expr, Expr] = {}
    nominal_slots = []
    for i, v in enumerate(variables):
        scale = params.allocate(f"{v.name}:nominal", v.nominal)
        nominal_slots.append(scale.payload[1])
        leaf_map[symbol("var", v.name)] = symbol("y", i) * scale
        leaf_map[symbol("der", v.name)] = symbol("yp", i) * scale
    for k, (c, name, _) in enumerate(slots):
        leaf_map[symbol("modevar", (c.name, name))] = symbol("mode", k)
    return np.array(nominal_slots, dtype=int), leaf_map


def scaled_rows(components, built, params, finish):
    """The residual rows divided by their nominals (None: a row written only by element kernels or
    an external block), each row's component, the slots of the row nominals and their expressions
    (None where the nominal is a number)."""
    rows: list[Expr | None] = []
    row_component: list[str] = []
    slots, exprs = [], []
    for c in components:
        if c.external:
            for v in (*c.states, *c.algebraics):
                sym = params.allocate(f"{c.name}.{v.name}:row_nominal", float(c.nominal(v.name)))
                slots.append(sym.payload[1])
                exprs.append(None)
                rows.append(None)
                row_component.append(c.name)
            continue
        eq_rows = built[c.name].rows
        scaled = finish([r.expr for r in eq_rows])
        for k, (e, r) in enumerate(zip(scaled, eq_rows)):
            sym = params.allocate(f"{c.name}:row{k}:nominal", r.nominal)
            slots.append(sym.payload[1])
            exprs.append(r.nominal if isinstance(r.nominal, Expr) else None)
            rows.append(None if e.op == "num" and e.payload == 0.0 else e / sym)
        row_component += [c.name] * len(eq_rows)
    return rows, row_component, np.array(slots, dtype=int), exprs


def model_events(components, built, slots, index, finish, leaf_map):
    """The root events and the scheduled (time) events with their actions, the root events'
    expressions and the resets (per reset: (variable index, new scaled value) pairs)."""
    slot_of = {(c.name, name): k for k, (c, name, _) in enumerate(slots)}
    events: list[EventInfo] = []
    timed: list[EventInfo] = []
    event_exprs: list[Expr] = []
    resets: list[tuple[tuple[int, Expr], ...]] = []

    def reset_of(c, name) -> int:
        values = built[c.name].resets.get(name)
        if not values:
            return -1
        pairs = []
        for state, value in values.items():
            i = index[f"{c.name}.{state}"]
            scaled = finish([value])[0] / leaf_map[symbol("var", f"{c.name}.{state}")].args[1]
            pairs.append((i, scaled))
        resets.append(tuple(pairs))
        return len(resets) - 1

    def slot_index(c, ev) -> int:
        if not ev.transitions:
            return -1
        name = ev.slot or (c.mode_slots[0][0] if c.mode_slots else "")
        return slot_of.get((c.name, name), -1)

    for c in components:
        exprs = built[c.name].events
        for ev, e in zip(c.events, finish([exprs[ev.name] for ev in c.events])):
            events.append(EventInfo(c.name, ev.name, ev.direction, slot_index(c, ev), tuple(ev.transitions),
                                    reset_of(c, ev.name)))
            event_exprs.append(e)
    # time events: their actions are structural (declared once per name), times are data
    for c in components:
        for te in c.time_events():
            timed.append(EventInfo(c.name, te.name, 0, slot_index(c, te), tuple(te.transitions),
                                   reset_of(c, te.name), -1, float(te.time)))
    return events, sorted(timed, key=lambda ev: ev.time), event_exprs, resets


def model_outputs(components, built, finish):
    """The outputs (VarInfo) and their expressions."""
    outputs: list[VarInfo] = []
    out_exprs: list[Expr] = []
    for c in components:
        for v, e in zip(c.outputs, finish([built[c.name].outputs[v.name] for v in c.outputs])):
            outputs.append(VarInfo(f"{c.name}.{v.name}", c.name, v.unit, v.description, "output",
                                   v.nominal, v.integer))
            out_exprs.append(e)
    return outputs, out_exprs

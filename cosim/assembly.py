"""The assembly: from components and connections to one scaled DAE F(t, z, z') = 0.

This is the one place that knows the global layout. It

* checks names, connections and units, collecting every problem before it raises;
* resolves each input to the expression it is wired to (summing several for summed inputs);
* lays out the solver vector: states then algebraics of each component in scene order,
  each scaled by its nominal value (y = nominal * z), with the differential/algebraic id;
* divides each residual row by its nominal, derives the analytic sparse Jacobian
  dF/dz + cj dF/dz' symbolically, and collects events, modes and outputs;
* hands the expressions to :mod:`cosim.codegen` for the compiled and the Python model.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from cosim import codegen, units
from cosim.component import Component, Equations, Row, Symbols
from cosim.errors import SceneError
from cosim.expr import Expr, as_expr, derivative, evaluate, substitute, symbol, symbols_of


@dataclass(frozen=True)
class Connection:
    source: str   # "component.variable" (a state, algebraic or output)
    target: str   # "component.input"
    key: str = "connections"   # where in the scene it came from, for messages


@dataclass(frozen=True)
class VarInfo:
    name: str          # "component.variable"
    component: str
    unit: str
    description: str
    kind: str          # "state" | "algebraic" | "output"
    nominal: float = 1.0
    integer: bool = False


@dataclass(frozen=True)
class EventInfo:
    component: str
    name: str
    direction: int
    mode_slot: int                          # -1: logging only
    transitions: tuple[tuple[int, int], ...]


@dataclass
class System:
    """An assembled scene: layout, scaling, parameters, events and the model expressions."""

    components: tuple[Component, ...]
    variables: tuple[VarInfo, ...]          # solver vector order
    outputs: tuple[VarInfo, ...]
    nominal: np.ndarray
    id: np.ndarray                          # 1 differential, 0 algebraic
    z0: np.ndarray                          # initial (scaled) values and guesses
    param_labels: tuple[str, ...]
    params: np.ndarray
    mode_components: tuple[str, ...]        # one mode slot per moded component
    mode_names: tuple[tuple[str, ...], ...]
    mode0: np.ndarray
    events: tuple[EventInfo, ...]
    functions: codegen.ModelFunctions
    row_component: tuple[str, ...]
    connections: tuple[Connection, ...] = field(default=())

    @property
    def n(self) -> int:
        return len(self.variables)

    @property
    def algebraic_idx(self) -> list[int]:
        return [i for i, v in enumerate(self.variables) if v.kind == "algebraic"]

    def index(self, name: str) -> int:
        for i, v in enumerate(self.variables):
            if v.name == name:
                return i
        raise KeyError(name)

    @cached_property
    def c_source(self) -> str:
        return codegen.c_source(self.functions)

    def python_source(self) -> str:
        return codegen.python_source(self.functions, self.params)

    @cached_property
    def structure_hash(self) -> str:
        return hashlib.sha256(self.c_source.encode()).hexdigest()[:16]

    def sparsity(self) -> np.ndarray:
        """Boolean n x n Jacobian pattern (row, column)."""
        pattern = np.zeros((self.n, self.n), dtype=bool)
        for i, j, _ in self.functions.jacobian:
            pattern[i, j] = True
        return pattern


class _Params:
    """Runtime parameter slots allocated while equations are built.

    A slot holds a user value, or a derived value: an expression of earlier slots, evaluated
    here and again by :meth:`System.bind`. Environment slots are shared by every component.
    """

    def __init__(self):
        self.labels: list[str] = []
        self.values: list[float] = []
        self.derived: list[tuple[int, Expr]] = []
        self._shared: dict[str, Expr] = {}

    def allocate(self, label: str, value) -> Expr:
        if label in self._shared:
            return self._shared[label]
        slot = len(self.values)
        self.labels.append(label)
        if isinstance(value, Expr) and value.op != "num":
            self.derived.append((slot, value))
            value = evaluate_params(value, self.values)
        self.values.append(float(value))
        sym = symbol("p", slot)
        if label.startswith("environment."):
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
    return float(evaluate(expr, leaves))


def assemble(components: list[Component], connections: list[Connection]) -> System:
    """Wire ``components`` by ``connections`` into one System; raise SceneError with every problem."""
    problems: list[tuple[str, str]] = []
    by_name: dict[str, Component] = {}
    for c in components:
        if c.name in by_name:
            problems.append((f"components.{c.name}", "duplicate component name"))
        by_name[c.name] = c

    params = _Params()
    built: dict[str, Equations] = {}
    for c in components:
        eqs = c.equations(Symbols(c, params.allocate))
        problems += _check_equations(c, eqs)
        built[c.name] = eqs

    wiring, wired, declared_vars, declared_inputs = check_wiring(components, connections)
    problems += wiring
    if problems:
        raise SceneError(problems)

    resolved_inputs: dict[str, Expr] = {}
    output_expr = {f"{c.name}.{k}": as_expr(v) for c in components for k, v in built[c.name].outputs.items()}
    resolving: list[str] = []

    def resolve_input(target: str) -> Expr:
        if target in resolved_inputs:
            return resolved_inputs[target]
        comp, inp = declared_inputs[target]
        total: Expr | float = 0.0 if wired.get(target) else float(inp.default)
        for src in wired.get(target, []):
            total = total + resolve_source(src)
        resolved_inputs[target] = as_expr(total)
        return resolved_inputs[target]

    def resolve_source(src: str) -> Expr:
        kind = declared_vars[src][1]
        if kind != "output":
            return symbol("var", src)
        if src in resolving:
            raise SceneError([("connections", "algebraic loop through outputs: "
                               + " -> ".join(resolving + [src]))])
        resolving.append(src)
        expr = resolve_expr(output_expr[src])
        resolving.pop()
        return expr

    def resolve_expr(e: Expr) -> Expr:
        ins = symbols_of([e], ("in",))
        if not ins:
            return e
        mapping = {s: resolve_input(s.payload[1]) for s in ins}
        return substitute([e], mapping)[0]

    # -- layout ----------------------------------------------------------------------------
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
    if problems:
        raise SceneError(problems)
    index = {v.name: i for i, v in enumerate(variables)}
    nominal = np.array([v.nominal for v in variables])

    mode_components = tuple(c.name for c in components if c.modes is not None)
    mode_slot = {name: k for k, name in enumerate(mode_components)}
    leaf_map: dict[Expr, Expr] = {}
    for v in variables:  # nominals are runtime parameters too: changing them recompiles nothing
        i = index[v.name]
        scale = params.allocate(f"{v.name}:nominal", v.nominal)
        leaf_map[symbol("var", v.name)] = symbol("y", i) * scale
        leaf_map[symbol("der", v.name)] = symbol("yp", i) * scale
    for name, k in mode_slot.items():
        leaf_map[symbol("modevar", name)] = symbol("mode", k)

    def finish(exprs: list) -> list[Expr]:
        return substitute([resolve_expr(as_expr(e)) for e in exprs], leaf_map)

    rows: list[Expr] = []
    row_component: list[str] = []
    for c in components:
        eq_rows = built[c.name].rows
        scaled = finish([r.expr for r in eq_rows])
        rows += [e / params.allocate(f"{c.name}:row{k}:nominal", r.nominal)
                 for k, (e, r) in enumerate(zip(scaled, eq_rows))]
        row_component += [c.name] * len(eq_rows)

    events: list[EventInfo] = []
    event_exprs: list[Expr] = []
    for c in components:
        exprs = built[c.name].events
        for ev, e in zip(c.events, finish([exprs[ev.name] for ev in c.events])):
            slot = mode_slot.get(c.name, -1) if ev.transitions else -1
            events.append(EventInfo(c.name, ev.name, ev.direction, slot, tuple(ev.transitions)))
            event_exprs.append(e)

    outputs: list[VarInfo] = []
    out_exprs: list[Expr] = []
    for c in components:
        for v, e in zip(c.outputs, finish([built[c.name].outputs[v.name] for v in c.outputs])):
            outputs.append(VarInfo(f"{c.name}.{v.name}", c.name, v.unit, v.description, "output",
                                   v.nominal, v.integer))
            out_exprs.append(e)

    jac = _jacobian(rows, len(variables))
    fns = codegen.ModelFunctions(
        n=len(variables), n_params=len(params.values), n_modes=len(mode_components),
        residuals=tuple(rows), jacobian=tuple(jac), events=tuple(event_exprs), outputs=tuple(out_exprs))
    comps_by_slot = [by_name[name] for name in mode_components]
    return System(
        components=tuple(components),
        variables=tuple(variables),
        outputs=tuple(outputs),
        nominal=nominal,
        id=np.array([1.0 if v.kind == "state" else 0.0 for v in variables]),
        z0=np.array(z0),
        param_labels=tuple(params.labels),
        params=np.array(params.values, dtype=float),
        mode_components=mode_components,
        mode_names=tuple(tuple(m.name.lower() for m in c.modes) for c in comps_by_slot),
        mode0=np.array([int(c.initial_mode()) for c in comps_by_slot], dtype=np.int32),
        events=tuple(events),
        functions=fns,
        row_component=tuple(row_component),
        connections=tuple(connections),
    )


def check_wiring(components: list[Component], connections: list[Connection], skip=frozenset()):
    """Check connections against the declared variables and inputs (names, unit dimensions,
    single-connection inputs, unconnected required inputs) without building any equation.

    Connections touching a component named in ``skip`` (one that failed to load) are not
    judged. Returns (problems, wired, declared variables, declared inputs).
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
    return problems, wired, declared_vars, declared_inputs


def _jacobian(rows: list[Expr], n: int) -> list[tuple[int, int, Expr]]:
    cj = symbol("cj", None)
    entries = []
    for i, row in enumerate(rows):
        leaves = symbols_of([row], ("y", "yp"))
        columns = sorted({s.payload[1] for s in leaves})
        for j in columns:
            dy = derivative(row, symbol("y", j))
            dyp = derivative(row, symbol("yp", j))
            entry = as_expr(dy + cj * dyp)
            if entry.op == "num" and entry.payload == 0.0:
                continue
            entries.append((i, j, entry))
    return entries


def _check_equations(c: Component, eqs: Equations) -> list[tuple[str, str]]:
    key = f"components.{c.name}"
    out = []
    expected = len(c.states) + len(c.algebraics)
    if len(eqs.rows) != expected:
        out.append((key, f"{type(c).__name__} returned {len(eqs.rows)} residual rows for "
                    f"{expected} states and algebraics"))
    for r in eqs.rows:
        if not isinstance(r, Row) or not r.nominal > 0:
            out.append((key, f"residual rows must be Row(expr, nominal > 0), got {r!r}"))
    missing = [v.name for v in c.outputs if v.name not in eqs.outputs]
    extra = [k for k in eqs.outputs if k not in {v.name for v in c.outputs}]
    if missing or extra:
        out.append((key, f"outputs do not match the declaration (missing {missing}, undeclared {extra})"))
    missing_ev = [e.name for e in c.events if e.name not in eqs.events]
    if missing_ev:
        out.append((key, f"no expression for events {missing_ev}"))
    return out


def _short(names, limit: int = 12) -> str:
    names = list(names)
    text = ", ".join(names[:limit])
    return text + (", ..." if len(names) > limit else "")

"""The assembly: from components and connections to one scaled DAE F(t, z, z') = 0.

This is the one place that knows the global layout. It

* checks names, connections and units, collecting every problem before it raises;
* resolves each input to the expression it is wired to (summing several for summed inputs);
* lays out the solver vector: states then algebraics of each component in scene order,
  each scaled by its nominal value (y = nominal * z), with the differential/algebraic id;
* divides each residual row by its nominal, derives the analytic sparse Jacobian
  dF/dz + cj dF/dz' symbolically, and collects events, modes and outputs;
* hands the expressions to :mod:`cosim.compiler.codegen` for the compiled and the Python model.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from cosim.compiler import binding
from cosim.compiler import codegen
from cosim.core import units
from cosim.core.component import Component, Equations, Row, Symbols
from cosim.core.errors import SceneError
from cosim.core.registry import prepare
from cosim.core.expr import Expr, as_expr, derivative, evaluate, replace, substitute, symbol, symbols_of, walk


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
    """One event of the system (root events first, then time events), with its action."""

    component: str
    name: str
    direction: int
    mode_slot: int                          # -1: no mode transition
    transitions: tuple[tuple[int, int], ...]
    reset: int = -1                         # index of its reset, -1: none
    block: int = -1                         # external block whose update it calls, -1: none
    time: float | None = None               # a time event's scheduled time


@dataclass(frozen=True)
class ElementTable:
    """Connectivity of one element kind (runtime data of the compiled model)."""

    component: str
    kernel: str
    var: np.ndarray      # (count, n_var) global variable indices
    row: np.ndarray      # (count, n_row) global row indices
    jac: np.ndarray      # (count, n_jac) Jacobian slots
    param: np.ndarray    # (count, n_param)


@dataclass
class System:
    """An assembled scene: layout, scaling, parameters, events, pattern and the model expressions.

    Structure (the expressions, hence the compiled code) is fixed; values (parameters, nominals,
    initial values, time-event times) are data: :meth:`bind` gives a runnable system for new
    parameter values with neither re-assembly nor recompilation.
    """

    components: tuple[Component, ...]
    variables: tuple[VarInfo, ...]          # solver vector order
    outputs: tuple[VarInfo, ...]
    nominal: np.ndarray
    id: np.ndarray                          # 1 differential, 0 algebraic
    z0: np.ndarray                          # initial (scaled) values and guesses
    param_labels: tuple[str, ...]
    params: np.ndarray
    mode_components: tuple[str, ...]        # component of each mode slot
    mode_names: tuple[tuple[str, ...], ...]
    mode0: np.ndarray
    events: tuple[EventInfo, ...]           # root events (n_root_events), then time events
    n_root_events: int
    functions: codegen.ModelFunctions
    row_component: tuple[str, ...]
    row_nominal: np.ndarray
    colptr: np.ndarray                      # CSC pattern of the Jacobian
    rowidx: np.ndarray
    elements: tuple[ElementTable, ...] = ()
    blocks: tuple = ()                      # cosim.solver.blocks.BlockSpec per external component
    mode_slot_names: tuple[str, ...] = ()
    derived: tuple[tuple[int, Expr], ...] = ()
    hoisted: tuple[tuple[int, Expr], ...] = ()   # parameter-only subexpressions of the model (_hoist)
    nominal_slots: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    row_nominal_slots: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    row_nominal_exprs: tuple = ()
    connections: tuple[Connection, ...] = field(default=())

    @property
    def n(self) -> int:
        return len(self.variables)

    @property
    def nnz(self) -> int:
        return int(self.colptr[-1])

    @property
    def algebraic_idx(self) -> list[int]:
        return [i for i, v in enumerate(self.variables) if v.kind == "algebraic"]

    @property
    def time_events(self) -> tuple[EventInfo, ...]:
        return self.events[self.n_root_events:]

    def index(self, name: str) -> int:
        for i, v in enumerate(self.variables):
            if v.name == name:
                return i
        raise KeyError(name)

    @cached_property
    def c_source(self) -> str:
        return codegen.c_source(self.functions)

    def python_source(self) -> str:
        if "_python_source" not in self.__dict__:
            self.__dict__["_python_source"] = codegen.python_source(self.functions)
        return self.__dict__["_python_source"]

    def python_model(self, linear_solver: str = "dense", **hooks) -> dict:
        """The generated Python model bound to this system's values (the reference backend's model,
        and for checks and tests): ``residual(t, z, z', res, modes)``, ``jacobian(t, z, z', res, cj,
        JJ, modes)`` (JJ an n x n array, or the nnz values for "sparse"), ``events``,
        ``outputs(t, z, z', modes, want)`` and ``reset(k, t, z, z', modes)``. ``hooks``: see
        :func:`cosim.compiler.codegen.load_python` (external blocks)."""
        return codegen.bind_python(self.python_source(), params=self.params, nominal=self.nominal,
                                   row_nominal=self.row_nominal, colptr=self.colptr, rowidx=self.rowidx,
                                   element_tables=self.elements, linear_solver=linear_solver, **hooks)

    @cached_property
    def structure_hash(self) -> str:
        return hashlib.sha256(self.c_source.encode()).hexdigest()[:16]

    def sparsity(self) -> np.ndarray:
        """Boolean n x n Jacobian pattern (row, column)."""
        pattern = np.zeros((self.n, self.n), dtype=bool)
        for j in range(self.n):
            pattern[self.rowidx[self.colptr[j]:self.colptr[j + 1]], j] = True
        return pattern

    def bandwidths(self) -> tuple[int, int]:
        """(upper, lower) bandwidth of the pattern."""
        cols = np.repeat(np.arange(self.n), np.diff(self.colptr))
        d = self.rowidx - cols
        return int(max(0, -d.min(initial=0))), int(max(0, d.max(initial=0)))

    def bind(self, values: dict) -> "System":
        """This system with new parameter values {"component.field": SI value} (a numeric
        tuple field takes a sequence of the same length): same structure, same compiled code.

        Components are rebuilt from the new parameters (their checks run; a failure raises
        SceneError naming the key), derived slots, nominals, initial values, initial modes and
        time events are recomputed. Structural parameters (strings, booleans, table lengths)
        cannot be bound: re-assemble for those.
        """
        return binding.bind(self, values)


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

    def allocate(self, label: str, value, shared: bool = False) -> Expr:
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


def assemble(components: list[Component], connections: list[Connection], exposed=frozenset()) -> System:
    """Wire ``components`` by ``connections`` into one System; raise SceneError with every problem.
    ``exposed``: variables read from outside (an exported FMU's outputs), which feed something."""
    components = [prepare(c) for c in components]   # what an application computes for a component (registry)
    problems = _duplicate_names(components)
    if any(c.external for c in components):   # blocks read variables: outputs feeding them get copies
        from cosim.solver.blocks import copy_inputs
        components, connections = copy_inputs(components, connections)
    params = _Params()
    built, symbols = _build_equations(components, params, problems)
    wiring, wired, declared_vars, declared_inputs = check_wiring(components, connections, exposed=exposed)
    problems += wiring
    if problems:
        raise SceneError(problems)
    variables, z0 = _layout(components, problems)
    if problems:
        raise SceneError(problems)
    index = {v.name: i for i, v in enumerate(variables)}
    resolver = _Resolver(components, built, symbols, wired, declared_vars, declared_inputs)
    slots = _mode_slots(components)
    nominal_slots, leaf_map = _leaf_map(variables, params, slots)

    def finish(exprs: list) -> list[Expr]:
        return substitute([resolver.resolve(as_expr(e)) for e in exprs], leaf_map)

    rows, row_component, row_nominal_slots, row_nominal_exprs = _rows(components, built, params, finish)
    root_events, time_events, event_exprs, resets = _events(components, built, slots, index, finish, leaf_map)
    outputs, out_exprs = _outputs(components, built, finish)
    kernels, element_tables = _kernels(components, symbols, index)
    blocks = _blocks(components, index, resolver, problems, params.values)
    if problems:
        raise SceneError(problems)
    n = len(variables)
    colptr, rowidx, jac, element_tables = _pattern(n, rows, kernels, element_tables, blocks)
    runtime = {c.name for c in components if c.runtime_params}
    hoisted, (rows, jac, event_exprs, out_exprs, resets) = _hoist(
        params, {k for k, label in enumerate(params.labels) if label.split(".", 1)[0] in runtime},
        rows, jac, event_exprs, out_exprs, resets)
    fns = codegen.ModelFunctions(
        n=n, n_params=len(params.values), n_modes=len(slots), residuals=tuple(rows), jacobian=tuple(jac),
        nnz=int(colptr[-1]), events=tuple(event_exprs), outputs=tuple(out_exprs), resets=tuple(resets),
        output_groups=_groups([v.component for v in outputs]),
        kernels=tuple(kernels))
    values = np.array(params.values, dtype=float)
    block_events = [ev for b in blocks for ev in b.events]
    events = root_events + block_events + time_events
    system = System(
        components=tuple(components), variables=tuple(variables), outputs=tuple(outputs),
        nominal=values[nominal_slots], id=np.array([1.0 if v.kind == "state" else 0.0 for v in variables]),
        z0=np.array(z0), param_labels=tuple(params.labels), params=values,
        mode_components=tuple(c.name for c, _, _ in slots),
        mode_names=tuple(tuple(m.name.lower() for m in enum) for _, _, enum in slots),
        mode0=_initial_modes(slots), events=tuple(events),
        n_root_events=len(root_events) + len(block_events), functions=fns, row_component=tuple(row_component),
        row_nominal=values[row_nominal_slots], colptr=colptr, rowidx=rowidx,
        elements=tuple(element_tables), blocks=tuple(blocks),
        mode_slot_names=tuple(name for _, name, _ in slots), derived=tuple(params.derived), hoisted=hoisted,
        nominal_slots=nominal_slots, row_nominal_slots=row_nominal_slots,
        row_nominal_exprs=tuple(row_nominal_exprs), connections=tuple(connections))
    return system


# -- the steps of assemble ----------------------------------------------------------------------

def _hoist(params: "_Params", runtime: set[int], rows, jac, event_exprs, out_exprs, resets):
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
    # the largest constant subexpressions: operations (not leaves, not conditions) under a varying parent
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
    if not targets:
        return (), (rows, jac, event_exprs, out_exprs, resets)
    mapping, hoisted = {}, []
    for node in targets:
        slot = len(params.values)
        params.labels.append(f"hoisted[{len(hoisted)}]")
        params.values.append(evaluate_params(node, params.values))
        mapping[node] = symbol("p", slot)
        hoisted.append((slot, node))
    new = [replace(g, mapping) for g in groups]
    it = iter(new[4])
    new_resets = [tuple((i, next(it)) for i, _ in reset) for reset in resets]
    return tuple(hoisted), (new[0], [(slot, e) for (slot, _), e in zip(pairs, new[1])], new[2], new[3],
                            new_resets)


def _duplicate_names(components) -> list[tuple[str, str]]:
    seen, problems = set(), []
    for c in components:
        if c.name in seen:
            problems.append((f"components.{c.name}", "duplicate component name"))
        seen.add(c.name)
    return problems


def _build_equations(components, params, problems):
    built: dict[str, Equations] = {}
    symbols: dict[str, Symbols] = {}
    for c in components:
        s = Symbols(c, params.allocate)
        symbols[c.name] = s
        if c.external:
            built[c.name] = Equations(rows=[])
            continue
        eqs = c.equations(s)
        problems += _check_equations(c, eqs)
        built[c.name] = eqs
    return built, symbols


class _Resolver:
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


def _layout(components, problems):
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


def _mode_slots(components):
    return [(c, name, enum) for c in components for name, enum in c.mode_slots]


def _initial_modes(slots) -> np.ndarray:
    out = []
    for c, name, _ in slots:
        m = c.initial_mode()
        out.append(int(m[name]) if isinstance(m, dict) else int(m))
    return np.array(out, dtype=np.int32)


def _leaf_map(variables, params, slots):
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


def _rows(components, built, params, finish):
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


def _events(components, built, slots, index, finish, leaf_map):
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


def _groups(keys) -> tuple[tuple[int, ...], ...]:
    """Runs of equal keys as index tuples (the outputs of one component, in order)."""
    out: list[list[int]] = []
    for k, key in enumerate(keys):
        if out and keys[out[-1][-1]] == key:
            out[-1].append(k)
        else:
            out.append([k])
    return tuple(tuple(g) for g in out)


def _outputs(components, built, finish):
    outputs: list[VarInfo] = []
    out_exprs: list[Expr] = []
    for c in components:
        for v, e in zip(c.outputs, finish([built[c.name].outputs[v.name] for v in c.outputs])):
            outputs.append(VarInfo(f"{c.name}.{v.name}", c.name, v.unit, v.description, "output",
                                   v.nominal, v.integer))
            out_exprs.append(e)
    return outputs, out_exprs


class _ElementSymbols:
    """What an element kernel's equations see (see ElementKernel)."""

    def __init__(self, kernel, s: Symbols):
        nv = len(kernel.variables)
        self.x = tuple(symbol("ey", k) * symbol("enom", k) for k in range(nv))
        self.dx = tuple(symbol("eyp", k) * symbol("enom", k) for k in range(nv))
        self.q = tuple(symbol("ep", k) for k in range(len(kernel.parameters)))
        self.p = s.p
        self.env = s.env
        self.t = s.t


def _kernels(components, symbols, index):
    """One Kernel per element set: its equations written once, derivatives taken locally."""
    kernels: list[codegen.Kernel] = []
    tables: list[ElementTable] = []
    cj = symbol("cj", None)
    for c in components:
        offsets = np.array([index[f"{c.name}.{v.name}"] for v in (*c.states, *c.algebraics)], dtype=np.int64)
        for es in c.elements():
            kern = es.kernel
            nv = len(kern.variables)
            contributions = [as_expr(e) / symbol("ernom", r)
                             for r, e in enumerate(kern.contributions(_ElementSymbols(kern, symbols[c.name])))]
            if len(contributions) != kern.n_rows:
                raise SceneError([(f"components.{c.name}", f"element kernel {kern.name} returned "
                                   f"{len(contributions)} rows, declared {kern.n_rows}")])
            entries, local = [], []
            for r, e in enumerate(contributions):
                for k in range(nv):
                    d = as_expr(derivative(e, symbol("ey", k)) + cj * derivative(e, symbol("eyp", k)))
                    if d.op == "num" and d.payload == 0.0:
                        continue
                    local.append((r, k))
                    entries.append((len(entries), d))
            residual = tuple((r, e) for r, e in enumerate(contributions)
                             if not (e.op == "num" and e.payload == 0.0))
            kernels.append(codegen.Kernel(f"{c.name}.{kern.name}", nv, kern.n_rows, len(kern.parameters),
                                          len(entries), residual, tuple(entries)))
            local_var, local_row, param = _element_table(c, es, len(offsets))
            var, row = offsets[local_var], offsets[local_row]
            tables.append(ElementTable(c.name, kern.name, var.astype(np.int32), row.astype(np.int32),
                                       np.array(local, dtype=np.int32).reshape(-1, 2), param))
    return kernels, tables


def _element_table(c, es, n_local):
    """An element set's connectivity, checked: shapes, integer indices inside the component, finite
    parameters (a negative or stray index would silently address another variable)."""
    kern, key = es.kernel, f"components.{c.name}"
    try:
        var = np.asarray(es.variables)
        row = np.asarray(es.rows)
        param = np.asarray(es.parameters, dtype=float)
        count = len(var)
        for name, a, width in (("variables", var, len(kern.variables)), ("rows", row, kern.n_rows)):
            if a.ndim != 2 or a.shape != (count, width) or (a.size and a.dtype.kind not in "iu"):
                raise ValueError(f"{name} must be an integer array of shape ({count}, {width}), got "
                                 f"{a.dtype} {a.shape}")
            if a.size and (a.min() < 0 or a.max() >= n_local):
                raise ValueError(f"{name} index outside 0..{n_local - 1} (the component's states and algebraics)")
        param = param.reshape(count, len(kern.parameters))
        if not np.all(np.isfinite(param)):
            raise ValueError("parameters must be finite")
    except (ValueError, TypeError) as exc:
        raise SceneError([(key, f"element kernel {kern.name}: {exc}")]) from None
    return var.astype(np.int64), row.astype(np.int64), param


def _blocks(components, index, resolver, problems, values):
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
        from cosim.solver.blocks import BlockError
        try:
            out.append(c.block_spec(rows, deps, len(out)))
        except BlockError as exc:
            problems.append((f"components.{c.name}", str(exc)))
    return out


def _pattern(n, rows, kernels, tables, blocks):
    """The Jacobian's CSC pattern from the scalar rows, the element tables and the blocks;
    returns it with the scalar entries' slots and the element tables' slot arrays."""
    scalar = _jacobian(rows, n)
    ii = [np.array([i for i, _, _ in scalar], dtype=np.int64)]
    jj = [np.array([j for _, j, _ in scalar], dtype=np.int64)]
    for kern, tab in zip(kernels, tables):
        local = tab.jac   # (n_jac, 2) local (row, var) pairs while assembling
        if len(local):
            ii.append(tab.row[:, local[:, 0]].ravel().astype(np.int64))
            jj.append(tab.var[:, local[:, 1]].ravel().astype(np.int64))
    for b in blocks:
        r, d = np.meshgrid(np.array(b.rows), np.array(b.deps), indexing="ij")
        ii.append(r.ravel())
        jj.append(d.ravel())
    i_all, j_all = np.concatenate(ii), np.concatenate(jj)
    keys = np.unique(j_all * n + i_all)
    rowidx = (keys % n).astype(np.int32)
    colptr = np.zeros(n + 1, dtype=np.int32)
    np.add.at(colptr, (keys // n).astype(np.int64) + 1, 1)
    colptr = np.cumsum(colptr).astype(np.int32)

    def slot(i, j):
        return np.searchsorted(keys, np.asarray(j, np.int64) * n + np.asarray(i, np.int64)).astype(np.int32)

    jac = [(int(slot(i, j)), e) for i, j, e in scalar]
    out_tables = []
    for kern, tab in zip(kernels, tables):
        local = tab.jac
        if len(local):
            slots = slot(tab.row[:, local[:, 0]], tab.var[:, local[:, 1]])
        else:
            slots = np.zeros((len(tab.var), 0), dtype=np.int32)
        out_tables.append(dataclasses.replace(tab, jac=slots.reshape(len(tab.var), -1)))
    for b in blocks:
        r, d = np.meshgrid(np.array(b.rows), np.array(b.deps), indexing="ij")
        b.jac_slots = slot(r, d).T.ravel()   # column-major: k + n_rows * d
    return colptr, rowidx, jac, out_tables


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


def _jacobian(rows: list, n: int) -> list[tuple[int, int, Expr]]:
    """(row, column, dF/dz + cj dF/dz') of the scalar rows, symbolically."""
    cj = symbol("cj", None)
    entries = []
    memo_y: dict[int, dict] = {}      # per variable, shared by the rows: their common terms derived once
    memo_yp: dict[int, dict] = {}
    for i, row in enumerate(rows):
        if row is None:
            continue
        columns = sorted({s.payload[1] for s in symbols_of([row], ("y", "yp"))})
        for j in columns:
            entry = as_expr(derivative(row, symbol("y", j), memo_y.setdefault(j, {}))
                            + cj * derivative(row, symbol("yp", j), memo_yp.setdefault(j, {})))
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


def _short(names, limit: int = 12) -> str:
    names = list(names)
    text = ", ".join(names[:limit])
    return text + (", ..." if len(names) > limit else "")

"""The assembly: from components and connections to one scaled DAE F(t, z, z') = 0.

This is the one place that knows the global layout. :func:`assemble` runs the stages in order,
each its own module of :mod:`cosim.compiler`:

* :mod:`~cosim.compiler.needs`: the components nothing records or reads are skipped;
* :mod:`~cosim.compiler.wiring`: names, connections and units are checked, every problem collected
  before it raises; each input resolves to the expression it is wired to (summed inputs summed);
* :mod:`~cosim.compiler.equations`: the components' equations, built against parameter slots
  (:mod:`~cosim.compiler.parameters`) and checked against their declarations;
* :mod:`~cosim.compiler.layout`: the solver vector (states then algebraics of each component in
  scene order, each scaled by its nominal value, y = nominal * z, with the differential/algebraic
  id), rows divided by their nominals, events, modes and outputs in solver variables;
* :mod:`~cosim.compiler.kernels` and :mod:`~cosim.compiler.external`: element kernels and external
  blocks;
* :mod:`~cosim.compiler.jacobian`: the analytic sparse Jacobian dF/dz + cj dF/dz', symbolically;
* :mod:`~cosim.compiler.folding`: parameter-only subexpressions folded into slots;
* :mod:`~cosim.compiler.system`: the :class:`System`, whose expressions
  :mod:`cosim.compiler.codegen` turns into the compiled and the Python model.

The names other layers use (:class:`Connection`, :class:`System`, :class:`EventInfo`,
:func:`check_wiring`, :func:`evaluate_params` and the rest) are importable from here.
"""

from __future__ import annotations

from cosim.compiler import external, jacobian, layout, needs, wiring
from cosim.compiler.equations import build_equations
from cosim.compiler.external import BlockError
from cosim.compiler.folding import fold_parameters
from cosim.compiler.kernels import element_kernels
from cosim.compiler.parameters import ParameterSlots, evaluate_params
from cosim.compiler.system import ElementTable, EventInfo, Parts, System, VarInfo, build_system
from cosim.compiler.wiring import Connection, check_wiring
from cosim.core.component import Component
from cosim.core import deadline
from cosim.core.errors import SceneError
from cosim.core.registry import prepare
from cosim.core.expr import Expr, as_expr, substitute

__all__ = ["BlockError", "Connection", "ElementTable", "EventInfo", "System", "VarInfo", "assemble",
           "check_wiring", "evaluate_params"]


def assemble(components: list[Component], connections: list[Connection], exposed=frozenset(),
             record=("*",)) -> System:
    """Wire ``components`` by ``connections`` into one System; raise SceneError with every problem.
    ``exposed``: variables read from outside (an exported FMU's outputs), which feed something.
    ``record``: names or globs of the variables the caller reads; components nothing needs are
    skipped (:mod:`cosim.compiler.needs`) and listed in :attr:`System.skipped`."""
    components = [_prepared(c) for c in components]   # what an application computes for a component (registry)
    problems = wiring.duplicate_names(components)
    skipped: tuple = ()
    if "*" not in record and not problems and not check_wiring(components, connections, exposed=exposed)[0]:
        # a broken scene is judged whole; a sound one loses what nothing needs
        chosen = needs.select(components, connections, record, exposed)
        components, connections, skipped = chosen.components, chosen.connections, chosen.skipped
        exposed = frozenset(exposed) | chosen.read_by_skipped
    if any(c.external for c in components):   # blocks read variables: outputs feeding them get copies
        components, connections = external.copy_inputs(components, connections)
    params = ParameterSlots()
    built, symbols = build_equations(components, params, problems)
    found, wired, declared_vars, declared_inputs = check_wiring(components, connections, exposed=exposed)
    _raise_any(problems + found)
    variables, z0 = layout.solver_variables(components, problems)
    _raise_any(problems)
    resolver = wiring.Resolver(components, built, symbols, wired, declared_vars, declared_inputs)
    parts = _model(components, built, symbols, params, resolver, (variables, z0))
    return build_system(components, connections, params, parts, skipped)


def _prepared(component: Component) -> Component:
    deadline.check(f"preparing components.{component.name}")
    return prepare(component)


def _model(components, built, symbols, params: ParameterSlots, resolver: wiring.Resolver, layout_of_y) -> Parts:
    """The stages after the wiring, in the order they allocate parameter slots: scaled leaves, rows,
    events, outputs, element kernels, blocks, the Jacobian's pattern and the folding."""
    variables, z0 = layout_of_y
    index = {v.name: i for i, v in enumerate(variables)}
    slots = layout.mode_slots(components)
    nominal_slots, leaves = layout.scaled_leaves(variables, params, slots)

    def finish(exprs: list) -> list[Expr]:
        return substitute([resolver.resolve(as_expr(e)) for e in exprs], leaves)

    rows, row_component, row_nominal_slots, row_nominal_exprs = layout.scaled_rows(components, built, params, finish)
    root_events, time_events, event_exprs, resets = layout.model_events(components, built, slots, index, finish,
                                                                        leaves)
    outputs, out_exprs = layout.model_outputs(components, built, finish)
    deadline.check("laying out the model's rows, events and outputs")
    kernels, tables = element_kernels(components, symbols, index)
    problems: list[tuple[str, str]] = []
    blocks = external.block_specs(components, index, resolver, problems, params.values)
    _raise_any(problems)
    colptr, rowidx, jac, tables = jacobian.sparse_pattern(len(variables), rows, kernels, tables, blocks)
    deadline.check("building the model's Jacobian pattern")
    runtime = {c.name for c in components if c.runtime_params}
    hoisted, (rows, jac, event_exprs, out_exprs, resets) = fold_parameters(
        params, {k for k, label in enumerate(params.labels) if label.split(".", 1)[0] in runtime},
        rows, jac, event_exprs, out_exprs, resets)
    return Parts(variables=variables, z0=z0, slots=slots, mode0=layout.initial_modes(slots),
                 nominal_slots=nominal_slots, rows=rows, row_component=row_component,
                 row_nominal_slots=row_nominal_slots, row_nominal_exprs=row_nominal_exprs,
                 root_events=root_events, time_events=time_events, event_exprs=event_exprs, resets=resets,
                 outputs=outputs, out_exprs=out_exprs, kernels=kernels, element_tables=tables, blocks=blocks,
                 colptr=colptr, rowidx=rowidx, jac=jac, hoisted=hoisted)


def _raise_any(problems: list[tuple[str, str]]) -> None:
    if problems:
        raise SceneError(problems)

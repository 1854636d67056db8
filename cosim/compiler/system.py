"""The assembled system: its data types and the last stage of the assembly, which puts the
stages' parts together into one :class:`System`.

:class:`VarInfo` (one variable of the solver vector or one
output), :class:`EventInfo` (one event and its action), :class:`ElementTable` (the connectivity of
one element kind) and :class:`System` (layout, scaling, parameters, events, pattern and the model
expressions: everything a backend or an FMU exporter needs).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from cosim.compiler import binding
from cosim.compiler import codegen
from cosim.compiler.parameters import ParameterSlots
from cosim.compiler.wiring import Connection
from cosim.core.component import Component
from cosim.core.expr import Expr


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
    hoisted: tuple[tuple[int, Expr], ...] = ()   # parameter-only subexpressions of the model (folding)
    nominal_slots: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    row_nominal_slots: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    row_nominal_exprs: tuple = ()
    connections: tuple[Connection, ...] = field(default=())
    skipped: tuple[tuple[str, str], ...] = ()   # (component, why) not assembled: nothing needs it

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


@dataclass(frozen=True)
class Parts:
    """What the stages of the assembly produce (see :func:`cosim.compiler.assembly.assemble`): the
    layout, the model's expressions in solver variables, the element tables, the external blocks,
    the Jacobian's pattern and the folded parameter subexpressions."""

    variables: list                 # VarInfo of the solver vector
    z0: list
    slots: list                     # (component, slot name, mode enum) per mode slot
    mode0: np.ndarray
    nominal_slots: np.ndarray
    rows: list                      # scaled residual rows (None: kernels or a block write them)
    row_component: list
    row_nominal_slots: np.ndarray
    row_nominal_exprs: list
    root_events: list
    time_events: list
    event_exprs: list
    resets: list
    outputs: list                   # VarInfo of the outputs
    out_exprs: list
    kernels: list
    element_tables: list
    blocks: list
    colptr: np.ndarray
    rowidx: np.ndarray
    jac: list                       # (slot, value) of the scalar rows' entries
    hoisted: tuple


def build_system(components, connections, params: ParameterSlots, parts: Parts, skipped=()) -> System:
    """The System of the assembled ``parts`` and the final parameter vector ``params``."""
    n = len(parts.variables)
    fns = codegen.ModelFunctions(
        n=n, n_params=len(params.values), n_modes=len(parts.slots), residuals=tuple(parts.rows),
        jacobian=tuple(parts.jac), nnz=int(parts.colptr[-1]), events=tuple(parts.event_exprs),
        outputs=tuple(parts.out_exprs), resets=tuple(parts.resets),
        output_groups=groups([v.component for v in parts.outputs]), kernels=tuple(parts.kernels))
    values = np.array(params.values, dtype=float)
    block_events = [ev for b in parts.blocks for ev in b.events]
    slots = parts.slots
    return System(
        components=tuple(components), variables=tuple(parts.variables), outputs=tuple(parts.outputs),
        nominal=values[parts.nominal_slots],
        id=np.array([1.0 if v.kind == "state" else 0.0 for v in parts.variables]),
        z0=np.array(parts.z0), param_labels=tuple(params.labels), params=values,
        mode_components=tuple(c.name for c, _, _ in slots),
        mode_names=tuple(tuple(m.name.lower() for m in enum) for _, _, enum in slots),
        mode0=parts.mode0, events=tuple(parts.root_events + block_events + parts.time_events),
        n_root_events=len(parts.root_events) + len(block_events), functions=fns,
        row_component=tuple(parts.row_component), row_nominal=values[parts.row_nominal_slots],
        colptr=parts.colptr, rowidx=parts.rowidx, elements=tuple(parts.element_tables), blocks=tuple(parts.blocks),
        mode_slot_names=tuple(name for _, name, _ in slots), derived=tuple(params.derived), hoisted=parts.hoisted,
        nominal_slots=parts.nominal_slots, row_nominal_slots=parts.row_nominal_slots,
        row_nominal_exprs=tuple(parts.row_nominal_exprs), connections=tuple(connections),
        skipped=tuple(skipped))


def groups(keys) -> tuple[tuple[int, ...], ...]:
    """Runs of equal keys as index tuples (the outputs of one component, in order)."""
    out: list[list[int]] = []
    for k, key in enumerate(keys):
        if out and keys[out[-1][-1]] == key:
            out[-1].append(k)
        else:
            out.append([k])
    return tuple(tuple(g) for g in out)

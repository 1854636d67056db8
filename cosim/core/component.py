"""The component protocol: what a physical component declares so that the assembly can wire
it into one DAE.

A component declares, once and in SI units:

* ``Params`` -- a frozen dataclass; every field made with :func:`param` (unit, meaning,
  source of the default, bounds);
* ``states`` (have a time derivative) and ``algebraics`` (no derivative), as :class:`Var`;
* ``inputs`` (:class:`Input`), wired by the scene to another component's variable;
* ``outputs`` (:class:`Var`), expressions of the component's own variables and inputs,
  which other components may read as inputs and which the results record;
* ``events`` (:class:`Event`) and the discrete ``modes`` (an ``IntEnum``) they switch.

:meth:`Component.equations` returns one residual row per state and algebraic (in that
order) together with the output and event expressions, all written with
:mod:`cosim.core.expr` on the symbols it is handed. It is called once, at assembly; nothing
runs per time step in Python. Declarations may depend on parameters (an instance can
override ``states`` etc. as properties), which makes them structural.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, ClassVar, Mapping

from cosim.core.expr import Expr, symbol

_MISSING = dataclasses.MISSING


def param(default: Any = _MISSING, *, unit: str, doc: str, source: str = "",
          positive: bool = False, nonnegative: bool = False, choices: tuple | None = None,
          minimum: float | None = None, maximum: float | None = None, structural: bool = False):
    """A parameter field: SI ``unit`` ('1' for dimensionless, '' for text), meaning and source.

    ``positive``/``nonnegative``/``minimum``/``maximum``/``choices`` are checked by the scene
    loader before any solving, with a message naming the key, the value and what is expected.
    A parameter without default is required in every scene. ``structural``: a number that shapes
    the equations (a count, or a value baked into a precomputed table): it gets no runtime slot
    (not in ``s.p``; use the component's own value) and :meth:`System.bind` refuses it like a choice.
    """
    meta = {"unit": unit, "doc": doc, "source": source, "positive": positive,
            "nonnegative": nonnegative, "choices": choices, "minimum": minimum,
            "maximum": maximum, "structural": structural}
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


#: Physical plausibility by SI unit, for every parameter without bounds of its own: values outside
#: are typing errors (a forgotten prefix, a wrong unit), not robots. Documented in docs/guide.md.
PLAUSIBLE = {"Pa": (-10e6, 10e6, "±10 MPa"), "K": (100.0, 1000.0, "100-1000 K"),
             "m^3": (0.0, 1.0, "up to 1 m^3"), "m": (0.0, 100.0, "up to 100 m"),
             "rad/s": (0.0, 1e8, "up to 1e8 rad/s"), "s": (-1e9, 1e9, "±1e9 s")}


def range_problem(x: float, shown: str, unit: str, *, positive=False, nonnegative=False, minimum=None,
                  maximum=None, allow_inf=False, si_unit: str | None = None) -> str | None:
    """What is wrong with the SI value ``x`` against a parameter's bounds (None if nothing);
    ``shown`` is the value as the user wrote it, ``unit`` its unit in words; with ``si_unit`` and
    no bounds of its own, the unit's plausible range (:data:`PLAUSIBLE`) applies. The scene loader
    and :meth:`System.bind` both judge values with it."""
    if math.isnan(x):
        return f"{shown} is not a number (expected a value in {unit})"
    if math.isinf(x) and not (allow_inf and x > 0):
        return f"{shown} is not finite (expected a finite value in {unit})"
    if positive and not x > 0:
        return f"{shown} must be positive ({unit})"
    if nonnegative and x < 0:
        return f"{shown} must not be negative ({unit})"
    if minimum is not None and x < minimum:
        return f"{shown} must be at least {minimum:g} ({unit})"
    if maximum is not None and x > maximum:
        return f"{shown} must be at most {maximum:g} ({unit})"
    if si_unit in PLAUSIBLE and minimum is None and maximum is None and math.isfinite(x):
        low, high, text = PLAUSIBLE[si_unit]
        if not low <= x <= high:
            return f"{shown} = {x:g} {si_unit} is outside the plausible range {text} (a wrong unit or prefix?)"
    return None


def param_fields(params_type) -> tuple[dataclasses.Field, ...]:
    return dataclasses.fields(params_type)


@dataclass(frozen=True)
class Var:
    """A state, algebraic variable or output. ``nominal`` is its typical magnitude (SI):
    the assembly scales the variable by it and derives its absolute tolerance from it."""

    name: str
    unit: str
    description: str
    nominal: float = 1.0
    integer: bool = False   # outputs only: recorded as an integer (e.g. a mode indicator)


@dataclass(frozen=True)
class Input:
    """A value read from another component. ``summed`` inputs accept any number of
    connections and add them up; an unconnected input takes ``default`` (None: required).

    ``env_default`` names a field of :class:`Environment` ("pressure", "temperature"): an
    unconnected input then takes ``s.env.<env_default>``, the scene's runtime environment value,
    instead of ``default`` (which must still be given, as the Environment's default value, so that
    the input counts as optional).

    ``wired_with`` names another input of the same component that must be wired exactly when this
    one is, with as many connections (a rate and its value: ``extension_rate`` with ``extension``).
    Both may stay unconnected (their defaults describe a consistent rest state); one without the
    other is a scene error before solving, because the default of the missing one (a zero rate)
    would silently contradict the connected one.

    ``returned_by`` names an output of the same component that must feed some input whenever this
    input is wired: the output hands on what the input brings in (the body's ``strain_load``, the
    work of the ground's ``bending_moment`` through the extension, to the actuator). Wired without
    it, that work would come from nowhere: a scene error before solving."""

    name: str
    unit: str
    description: str
    summed: bool = False
    default: float | None = None
    env_default: str | None = None
    wired_with: str = ""
    returned_by: str = ""


@dataclass(frozen=True)
class Event:
    """A root function declared by name. ``transitions`` are (from_mode, to_mode) pairs applied
    when the root fires in ``direction``; without transitions the event is only logged."""

    name: str
    direction: int = 0
    transitions: tuple[tuple[int, int], ...] = ()
    slot: str = ""          # the mode slot it switches ("" = the component's first slot)


@dataclass(frozen=True)
class TimeEvent:
    """A scheduled event (a lamp switched, a table's breakpoint): the solver stops exactly at
    ``time``, applies the transitions (and any resets given under the same name in
    ``Equations.resets``) and re-initialises consistently. Declared by
    :meth:`Component.time_events` from the component's parameters."""

    name: str
    time: float
    transitions: tuple[tuple[int, int], ...] = ()
    slot: str = ""


@dataclass(frozen=True)
class ElementKernel:
    """The equations of one element of a component made of many identical ones (a hinge, a
    contact, a strip), written once: :meth:`contributions` returns, for each of the ``n_rows``
    local rows, the element's additive contribution to that row of the component, in terms
    of ``e.x[k]``/``e.dx[k]`` (local variables and derivatives, SI), ``e.q[k]`` (per-element
    parameters), ``e.p`` (the component's runtime parameters) and ``e.t``."""

    name: str
    variables: tuple[str, ...]      # local variable names (documentation, messages)
    parameters: tuple[str, ...]
    n_rows: int
    contributions: Any              # callable(e) -> list of n_rows expressions


@dataclass(frozen=True)
class ElementSet:
    """A kernel and its connectivity (runtime data): for each element, the component-local
    indices of its variables (into states then algebraics), of the rows it adds to, and its
    parameter values."""

    kernel: ElementKernel
    variables: Any      # int array (count, len(kernel.variables))
    rows: Any           # int array (count, kernel.n_rows)
    parameters: Any     # float array (count, len(kernel.parameters))


@dataclass(frozen=True)
class Row:
    """One residual row and its nominal magnitude (the assembly divides the row by it); the
    nominal may be an expression of parameter symbols (evaluated like ``Symbols.derived``)."""

    expr: Expr | float
    nominal: "float | Expr"


@dataclass
class Equations:
    rows: list[Row]
    outputs: dict[str, Expr | float] = field(default_factory=dict)
    events: dict[str, Expr | float] = field(default_factory=dict)
    resets: dict[str, dict[str, Expr | float]] = field(default_factory=dict)  # event -> state -> value


class _Namespace:
    """Attribute access to a component's symbols with a clear error for a wrong name."""

    def __init__(self, owner: str, what: str, items: Mapping[str, Expr]):
        object.__setattr__(self, "_owner", owner)
        object.__setattr__(self, "_what", what)
        object.__setattr__(self, "_items", dict(items))

    def __getattr__(self, name: str) -> Expr:
        items = object.__getattribute__(self, "_items")
        if name in items:
            return items[name]
        raise AttributeError(
            f"{object.__getattribute__(self, '_owner')} has no {object.__getattribute__(self, '_what')} "
            f"{name!r} (has: {', '.join(items) or 'none'})")

    def __getitem__(self, name: str) -> Expr:
        return getattr(self, name)


@dataclass(frozen=True)
class Environment:
    """One ambient state per scene (the ``[environment]`` table): every component uses it unless
    its own parameter says otherwise. Reached in equations as ``s.env.pressure`` etc. (runtime
    parameters, like every user value)."""

    pressure: float = 101_325.0      # Pa, absolute (standard atmosphere)
    temperature: float = 293.15      # K (ISO 8778 / docs/facts.md: 20 degC)


class Symbols:
    """The symbols handed to :meth:`Component.equations`.

    ``x``/``dx``: states and their time derivatives; ``z``: algebraics; ``u``: inputs;
    ``p``: parameters (numeric fields, and each entry of a numeric tuple, are runtime
    parameters, so changing a value never recompiles); ``env``: the scene's environment
    (``pressure``, ``temperature``); ``t``: time; ``mode``: the component's discrete mode
    (if it has modes). ``derived(expr)`` allocates a runtime slot for a number computed from
    parameters: ``expr`` is written with ``s.p``/``s.env`` symbols, and the assembly evaluates
    it from the parameter vector at assembly and again at every :meth:`System.bind`.

    ``allocate(label, value, shared=False)`` is the assembly's slot allocator: it returns the runtime
    slot of ``value`` (a number, or an expression of earlier slots: a derived slot) labelled ``label``;
    ``shared=True`` declares a slot common to every component asking for that label (the environment's
    values, ``s.env``), allocated once.
    """

    def __init__(self, component: "Component", allocate, environment: "Environment | None" = None):
        name = component.name
        self._allocate = allocate
        self.t = symbol("t", None)
        self.x = _Namespace(name, "state", {v.name: symbol("var", f"{name}.{v.name}") for v in component.states})
        self.dx = _Namespace(name, "state", {v.name: symbol("der", f"{name}.{v.name}") for v in component.states})
        self.z = _Namespace(name, "algebraic", {v.name: symbol("var", f"{name}.{v.name}") for v in component.algebraics})
        self.u = _Namespace(name, "input", {v.name: symbol("in", f"{name}.{v.name}") for v in component.inputs})
        numeric = {}
        for f in param_fields(type(component.params)):
            if f.metadata.get("structural"):
                continue      # baked into the equations: no runtime slot (System.bind refuses it)
            value = getattr(component.params, f.name)
            if _is_number(value):
                numeric[f.name] = allocate(f"{name}.{f.name}", float(value))
            elif isinstance(value, tuple) and value and all(_is_number(v) for v in value):
                numeric[f.name] = tuple(allocate(f"{name}.{f.name}[{k}]", float(v)) for k, v in enumerate(value))
        self.p = _Namespace(name, "numeric parameter", numeric)
        env = environment or getattr(component, "environment", None) or Environment()
        self.env = _Namespace(name, "environment value", {
            f.name: allocate(f"environment.{f.name}", float(getattr(env, f.name)), shared=True)
            for f in dataclasses.fields(env)})
        slots = component.mode_slots
        self.modes = _Namespace(name, "mode slot", {k: symbol("modevar", (name, k)) for k, _ in slots})
        self.mode = symbol("modevar", (name, slots[0][0])) if slots else None
        self._name = name

    def derived(self, value, label: str = "derived") -> Expr:
        """A runtime slot holding ``value`` (an expression of ``s.p``/``s.env`` symbols)."""
        return self._allocate(f"{self._name}.{label}", value)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class Component:
    """Base class of every component (see the module docstring for the contract)."""

    type_name: ClassVar[str] = ""
    Params: ClassVar[type]
    states: tuple[Var, ...] = ()
    algebraics: tuple[Var, ...] = ()
    inputs: tuple[Input, ...] = ()
    outputs: tuple[Var, ...] = ()
    events: tuple[Event, ...] = ()
    modes: type[IntEnum] | None = None
    extra_mode_slots: tuple[tuple[str, type[IntEnum]], ...] = ()   # more discrete modes
    external: bool = False   # rows filled by an external block (cosim.solver.blocks), not by equations()
    runtime_params: bool = False   # its parameter slots change during a run (an FMU's inputs): never folded

    @property
    def mode_slots(self) -> tuple[tuple[str, type[IntEnum]], ...]:
        """(slot name, enum) of every discrete mode: ``modes`` is the slot named "mode"."""
        first = (("mode", self.modes),) if self.modes is not None else ()
        return first + tuple(self.extra_mode_slots)

    def __init__(self, name: str, params=None, environment: Environment | None = None):
        self.name = name
        self.params = params if params is not None else self.Params()
        self.environment = environment or Environment()

    # -- hooks --------------------------------------------------------------------------
    def nominal(self, var: str) -> float:
        """Typical magnitude of a state or algebraic [its unit]; override when it depends on params."""
        table = self.__dict__.get("_declared_nominals")
        if table is None:   # built once per instance: params are frozen, so are the declarations
            table = self.__dict__["_declared_nominals"] = {v.name: v.nominal for v in (*self.states, *self.algebraics)}
        return table[var]

    def initial(self) -> dict[str, float]:
        """Initial values of the states and first guesses of the algebraics [SI]."""
        return {}

    def initial_mode(self) -> "int | dict[str, int]":
        """The initial mode (an int for the single slot, or slot name -> int)."""
        return 0

    def time_events(self) -> list[TimeEvent]:
        """Scheduled events, computed from the parameters (re-run on every bind)."""
        return []

    def elements(self) -> list[ElementSet]:
        """Element sets whose contributions are added to this component's rows."""
        return []

    def check(self) -> list[tuple[str, str]]:
        """Cross-parameter problems as (parameter name, message); single-value bounds are
        checked from the field metadata by the scene loader."""
        return []

    def diagnose(self, time, values: Mapping[str, Any]) -> list[str]:
        """Plain-language findings about a finished run (e.g. a valve stuck open), given the
        component's own variables and outputs by name as arrays over ``time``; the run reports
        each as a warning naming the component."""
        return []

    def scene_checks(self, components: "list[Component]") -> list[tuple[str, str]]:
        """Problems that need the rest of the scene (``components``: every component that loaded,
        this one included), found by the loader before anything is assembled, as (parameter name,
        message) like :meth:`check` (an empty name reports against the component itself)."""
        return []

    def max_gauge_pressure(self) -> float | None:
        """The highest gauge pressure [Pa] this component can impose on the circuit (a supply's
        regulated, scheduled or stall pressure; inf for an ideal flow source), None if it supplies
        none. Other components read it in :meth:`scene_checks` (can a valve ever snap?)."""
        return None

    def summary(self, result) -> list[str]:
        """Lines about a finished run for the command line (e.g. a valve's period), from the run's
        results (:class:`cosim.io.results.RunResult`); ``cosim run`` prints each after the component's
        name. Return [] when there is nothing to say (a valve that never cycled)."""
        return []

    def equations(self, s: Symbols) -> Equations:  # pragma: no cover - interface
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"

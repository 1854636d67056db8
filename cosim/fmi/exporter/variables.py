"""The FMU's variables: one table, read by the model description writers and the generated C.

Value references: 0 is time; then the continuous states (the system's differential variables, in
solver order), their derivatives, the algebraic variables, the outputs, the inputs, the parameters,
the calculated parameters and the event indicators. Every Float64 in SI units: the physical values
``nominal * z`` of the solver's scaled variables. Modes and counters are not Float64: an integer
output whose expression only takes the values 0 and 1 (a mode flag such as ``valve.is_open``) is a
Boolean, any other integer output and ``cosim.event_count`` an integer (FMI 3 Int64, FMI 2
Integer), all of discrete variability.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from cosim.core.component import param_fields
from cosim.core.expr import as_expr

# kinds (must match fmu_model.h)
TIME, STATE, DER, ALG, OUTPUT, PARAM, INPUT, INDICATOR, CALC_PARAM, EVENT_COUNT, LAST_EVENT = range(11)
# value types (must match fmu_model.h's VT_*): the generated fmu_vr_type table
FLOAT, BOOLEAN, INTEGER = "Float64", "Boolean", "Integer"
TYPE_CODE = {FLOAT: 0, BOOLEAN: 1, INTEGER: 2}


@dataclass
class FmuVar:
    name: str
    vr: int
    kind: int
    index: int                 # z index (STATE/DER/ALG), output/input/event number, or parameter slot
    causality: str
    variability: str
    initial: str | None
    start: float | None
    unit: str
    description: str
    nominal: float | None = None
    state_vr: int | None = None   # DER: the state's value reference
    type: str = FLOAT             # FLOAT, BOOLEAN or INTEGER (FMI 3 Int64, FMI 2 Integer)


def is_flag(expr) -> bool:
    """True when ``expr`` can only be 0 or 1: the constant 0 or 1, or a ``where`` whose branches are."""
    e = as_expr(expr)
    if e.op == "num":
        return e.payload in (0.0, 1.0)
    return e.op == "where" and is_flag(e.args[1]) and is_flag(e.args[2])


def _unit(u: str) -> str:
    return "" if u in ("", "1", "-") else u


def per_second(u: str) -> str:
    u = _unit(u)
    if not u:
        return "1/s"
    return f"{u}/s" if all(ch not in u for ch in "/*^ ") else f"({u})/s"


def user_parameters(sub) -> list[tuple[int, str, str, str]]:
    """(slot, label, unit, doc) of the numeric parameters a user may set: the selected components'
    declared fields and the environment."""
    system = sub.system
    slot = {label: k for k, label in enumerate(system.param_labels)}
    derived = {k for k, _ in system.derived}
    out = []
    for c in system.components:
        if c.name not in sub.selected:
            continue
        for f in param_fields(type(c.params)):
            meta = f.metadata
            for label in (f"{c.name}.{f.name}", *(f"{c.name}.{f.name}[{k}]" for k in range(64))):
                if label in slot and slot[label] not in derived:
                    out.append((slot[label], label, meta.get("unit", ""), meta.get("doc", "")))
    env_units = {"pressure": ("Pa", "ambient absolute pressure of the scene"),
                 "temperature": ("K", "ambient temperature of the scene")}
    for label, k in slot.items():
        if label.startswith("environment."):
            name = label.split(".", 1)[1]
            unit, doc = env_units.get(name, ("", f"environment {name}"))
            out.append((k, label, unit, doc))
    return sorted(out)


_ROW_NOMINAL = re.compile(r"^(?P<c>[^:]+):row(?P<k>\d+):nominal$")
_SCALE = re.compile(r"^(?P<v>[^:]+):(?P<what>nominal|row_nominal)$")


def readable(label: str) -> tuple[str, str]:
    """An FMI name and description for a calculated parameter's slot label (the compiler's
    ``comp:row4:nominal`` -> ``comp.row_nominal[4]``, ``comp.var:nominal`` -> ``comp.var.nominal``)."""
    m = _ROW_NOMINAL.match(label)
    if m:
        return (f"{m['c']}.row_nominal[{m['k']}]",
                f"scale of {m['c']}'s residual row {m['k']} (its tolerance's unit), computed from the parameters")
    m = _SCALE.match(label)
    if m:
        what = "typical magnitude (nominal)" if m["what"] == "nominal" else "scale of the residual row"
        return f"{m['v']}.{m['what']}", f"{what} of {m['v']}, computed from the parameters"
    return label.replace(":", "."), "computed from the parameters"


def build_variables(sub) -> list[FmuVar]:
    system = sub.system
    taken: set[str] = set()
    out: list[FmuVar] = []

    def add(name, **kw):
        if name in taken:
            raise ValueError(f"duplicate FMU variable name {name!r}")
        taken.add(name)
        out.append(FmuVar(name=name, vr=len(out), **kw))
        return out[-1]

    add("time", kind=TIME, index=0, causality="independent", variability="continuous", initial=None, start=None,
        unit="s", description="simulation time")
    states = [i for i, v in enumerate(system.variables) if v.kind == "state"]
    state_vr = {}
    for i in states:
        v = system.variables[i]
        cz = "output" if v.name in sub.exposed else "local"
        var = add(v.name, kind=STATE, index=i, causality=cz, variability="continuous", initial="exact",
                  start=float(system.z0[i] * system.nominal[i]), unit=_unit(v.unit), description=v.description,
                  nominal=float(system.nominal[i]))
        state_vr[i] = var.vr
    for i in states:
        v = system.variables[i]
        add(f"der({v.name})", kind=DER, index=i, causality="local", variability="continuous", initial="calculated",
            start=None, unit=per_second(v.unit), description=f"time derivative of {v.name}",
            nominal=float(system.nominal[i]), state_vr=state_vr[i])   # z' is scaled as z (per second)
    for i, v in enumerate(system.variables):
        if v.kind != "algebraic":
            continue
        cz = "output" if v.name in sub.exposed else "local"
        add(v.name, kind=ALG, index=i, causality=cz, variability="continuous", initial="calculated", start=None,
            unit=_unit(v.unit), description=v.description, nominal=float(system.nominal[i]))
    port_names = {p.name for p in sub.ports}
    for k, v in enumerate(system.outputs):
        if v.component in port_names:
            continue
        if v.integer:   # a mode or a count: changes only at events, and has no scale
            typ = BOOLEAN if is_flag(system.functions.outputs[k]) else INTEGER
            add(v.name, kind=OUTPUT, index=k, causality="output", variability="discrete", initial="calculated",
                start=None, unit="" if typ == BOOLEAN else _unit(v.unit), description=v.description, type=typ)
            continue
        add(v.name, kind=OUTPUT, index=k, causality="output", variability="continuous", initial="calculated",
            start=None, unit=_unit(v.unit), description=v.description, nominal=float(v.nominal))
    for q, (port, slot) in enumerate(zip(sub.ports, sub.input_slots)):
        add(port.target, kind=INPUT, index=q, causality="input", variability="continuous", initial=None,
            start=float(system.params[slot]), unit=_unit(port.outputs[0].unit), description=port.outputs[0].description,
            nominal=float(port.outputs[0].nominal))
    for slot, label, unit, doc in user_parameters(sub):
        name = label if label not in taken else label.replace(".", ".params.", 1)
        value = float(system.params[slot])
        add(name, kind=PARAM, index=slot, causality="parameter", variability="fixed", initial="exact",
            start=value, unit=_unit(unit), description=doc, nominal=abs(value))   # its own magnitude
    for slot, _expr in system.derived:
        name, doc = readable(system.param_labels[slot])
        add(name if name not in taken else name + "(calculated)", kind=CALC_PARAM, index=slot,
            causality="calculatedParameter", variability="fixed", initial="calculated", start=None, unit="",
            description=doc)
    for e, ev in enumerate(system.events[:system.n_root_events]):
        add(f"{ev.component}.{ev.name}.indicator", kind=INDICATOR, index=e, causality="local",
            variability="continuous", initial="calculated", start=None, unit="",
            description=f"event indicator of {ev.component}.{ev.name} (direction {ev.direction:+d})")
    add("cosim.event_count", kind=EVENT_COUNT, index=0, causality="output", variability="discrete",
        initial="calculated", start=None, unit="", type=INTEGER, description="number of events so far (mode switches, resets and "
        "logged crossings, as in the simulator's event log)")
    add("cosim.last_event_time", kind=LAST_EVENT, index=0, causality="output", variability="discrete",
        initial="calculated", start=None, unit="s", description="time of the latest event (the start time before the first; cosim.event_count tells them apart)")
    return out

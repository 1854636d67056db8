"""A subset of a scene as a self-contained system: the part that becomes an FMU.

Every input of a selected component that the scene wires to a component left outside becomes an
FMU input: a port component (:class:`InputPort`) whose output is a runtime parameter slot takes the
place of the outside sources (summed inputs get one port for the sum of their outside sources).
Connections inside the selection stay as they are; variables of the selection that outside
components read become FMU outputs. The selection is then assembled by :func:`cosim.compiler.assembly.assemble`
exactly as a scene is, so its equations, Jacobian and events are the simulator's own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.compiler.assembly import Connection, System, assemble
from cosim.core.component import Component, Equations, Var, param
from cosim.core.errors import SceneError
from cosim.solver.native import backend as native_backend
from cosim.solver.problem import make_problem


@dataclass(frozen=True, kw_only=True)
class PortParams:
    value: float = param(0.0, unit="", doc="value received from outside the FMU (an FMU input)",
                         source="set by the importer through the FMU input")


class InputPort(Component):
    """The value of an FMU input, seen by the selected components as a variable (a runtime slot)."""

    type_name = "fmu_input"
    Params = PortParams
    runtime_params = True    # the importer sets the slot between steps: no derived value may hold it

    def __init__(self, name: str, target: str, unit: str, description: str, value: float, nominal: float):
        super().__init__(name, PortParams(value=float(value)))
        self.target = target
        self.outputs = (Var("value", unit, description, nominal),)

    def equations(self, s):
        return Equations(rows=[], outputs={"value": s.p.value})


@dataclass
class Subsystem:
    system: System
    selected: tuple[str, ...]
    ports: tuple[InputPort, ...]
    input_slots: tuple[int, ...]               # parameter slot of each port
    exposed: frozenset = field(default_factory=frozenset)   # selected variables read from outside


def select(scene, components=None) -> Subsystem:
    """The subsystem of ``scene`` made of ``components`` (names; None: the whole scene)."""
    names = [c.name for c in scene.components]
    chosen = list(names) if not components else list(dict.fromkeys(components))
    unknown = [c for c in chosen if c not in names]
    if unknown:
        raise SceneError([("components", f"no component named {c!r} in the scene (expected one of: "
                           f"{', '.join(names)})") for c in unknown])
    sel = set(chosen)
    inner: list[Connection] = []
    outside: dict[str, list[str]] = {}
    exposed: set[str] = set()
    for con in scene.connections:
        src, tgt = con.source.split(".")[0], con.target.split(".")[0]
        if src in sel and tgt in sel:
            inner.append(con)
        elif tgt in sel:
            outside.setdefault(con.target, []).append(con.source)
        elif src in sel:
            exposed.add(con.source)
    selected = [c for c in scene.components if c.name in sel]
    ports: list[InputPort] = []
    if outside:
        values = _initial_values(scene)
        for target, sources in outside.items():
            comp = next(c for c in selected if c.name == target.split(".")[0])
            inp = next(i for i in comp.inputs if i.name == target.split(".", 1)[1])
            value = float(sum(values.get(s, 0.0) for s in sources))
            nominal = max((values.get(f"{s}:nominal", 1.0) for s in sources), default=1.0)
            port = InputPort(f"in__{target.replace('.', '__')}", target, inp.unit,
                             f"{inp.description} (from {', '.join(sources)})", value, nominal)
            ports.append(port)
            inner.append(Connection(f"{port.name}.value", target, key=f"FMU input {target}"))
    system = assemble(selected + ports, inner, exposed=frozenset(exposed))
    slots = tuple(system.param_labels.index(f"{p.name}.value") for p in ports)
    return Subsystem(system, tuple(c.name for c in selected), tuple(ports), slots, frozenset(exposed))


def _initial_values(scene) -> dict[str, float]:
    """Every variable and output of the whole scene at its consistent initial point (the start values
    of the FMU inputs), with ``name:nominal`` entries."""
    full = assemble(scene.components, scene.connections)
    problem = make_problem(full, scene.solver, 1.0, 1.0)
    model = native_backend.build(full.c_source)
    session = model.session(problem)
    try:
        status = session.start(full.z0, np.zeros(full.n), full.mode0)
        t, y, yp, modes = session.state()
        if status < 0:
            y, yp = full.z0, np.zeros(full.n)
        out = session.outputs(np.array([t]), y[None, :], yp[None, :], modes[None, :],
                              np.ones(len(full.outputs), np.int32))[0]
    finally:
        session.close()
    values: dict[str, float] = {}
    for i, v in enumerate(full.variables):
        values[v.name] = float(y[i] * full.nominal[i])
        values[f"{v.name}:nominal"] = float(full.nominal[i])
    for k, v in enumerate(full.outputs):
        values[v.name] = float(out[k])
        values[f"{v.name}:nominal"] = float(v.nominal)
    return values

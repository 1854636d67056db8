"""New parameter values for an assembled system, without re-assembly or recompilation.

Every user parameter is a runtime slot of the parameter vector (cosim.compiler.parameters); numbers
derived from parameters are expressions of those slots. Binding new values therefore
rebuilds the changed components from their new parameters (to run their checks and to
recompute what Python computes from parameters: nominals, initial values, initial modes,
scheduled times), writes the new values into a copy of the vector and re-evaluates the
derived slots. The expressions, and so the generated and compiled code, are untouched.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cosim.compiler.parameters import evaluate_params
from cosim.core.component import param_fields, range_problem
from cosim.core.errors import SceneError
from cosim.core.registry import prepare
from cosim.core.expr import Expr

_CACHED = ("c_source", "_python_source", "structure_hash")


def bind(system, values: dict):
    """``system`` with ``values`` ({"component.field": SI value}); see System.bind."""
    problems: list[tuple[str, str]] = []
    by_name = {c.name: c for c in system.components}
    changes = _changes_by_component(values, by_name, problems, system.skipped)
    p = system.params.copy()
    new_components = _rebuilt(system, changes, p, problems)
    if problems:
        raise SceneError(problems)
    for k, expr in system.derived:
        p[k] = evaluate_params(expr, p)
    changed = {c.name for c in new_components if c is not by_name[c.name]}
    nominal, z0 = _scaling(system, new_components, changed)
    p[system.nominal_slots] = nominal
    for r, expr in enumerate(system.row_nominal_exprs):
        if isinstance(expr, Expr):
            p[system.row_nominal_slots[r]] = evaluate_params(expr, p)
    for k, expr in system.hoisted:     # the model's parameter-only subexpressions, of all the above
        p[k] = evaluate_params(expr, p)
    events = _time_events(system, new_components, changed)
    out = dataclasses.replace(
        system, components=tuple(new_components), params=p, nominal=nominal, z0=z0,
        row_nominal=p[system.row_nominal_slots], mode0=_modes(system, new_components), events=events)
    for name in _CACHED:   # same structure: keep the generated sources
        if name in system.__dict__:
            out.__dict__[name] = system.__dict__[name]
    return out


def _changes_by_component(values: dict, by_name: dict, problems: list, skipped=()) -> dict[str, dict]:
    """{component: {field: new value}} of ``values``; a key naming no component is a problem."""
    changes: dict[str, dict] = {}
    skipped = dict(skipped)
    for key, value in values.items():
        comp, _, field_name = str(key).partition(".")
        if comp in skipped:
            problems.append((str(key), f"component {comp} was not assembled: {skipped[comp]}"))
            continue
        if comp not in by_name or not field_name:
            problems.append((str(key), f"not a parameter of the system (expected 'component.field'; "
                             f"components: {', '.join(by_name)})"))
            continue
        changes.setdefault(comp, {})[field_name] = value
    return changes


def _rebuilt(system, changes: dict[str, dict], p: np.ndarray, problems: list) -> list:
    """The system's components with each changed one rebuilt from its new parameters (its checks
    run), the new values written into their slots of ``p``."""
    by_name = {c.name: c for c in system.components}
    slot = {label: k for k, label in enumerate(system.param_labels)}
    new_components = list(system.components)
    for comp, fields in changes.items():
        c = by_name[comp]
        accepted = _accepted(c, fields, problems)
        if not accepted:
            continue
        params = dataclasses.replace(c.params, **accepted)
        fresh = prepare(type(c)(c.name, params, c.environment))
        problems += [(f"components.{c.name}.params.{k}", msg) for k, msg in fresh.check()]
        for name, value in accepted.items():
            if isinstance(value, tuple):
                for k, v in enumerate(value):
                    p[slot[f"{c.name}.{name}[{k}]"]] = v
            else:
                p[slot[f"{c.name}.{name}"]] = value
        new_components[system.components.index(c)] = fresh
    return new_components


def _accepted(c, fields: dict, problems: list) -> dict:
    """The new values of ``c``'s declared, bindable parameters that pass their checks."""
    declared = {f.name: f for f in param_fields(type(c.params))}
    accepted = {}
    for name, value in fields.items():
        key = f"components.{c.name}.params.{name}"
        if name not in declared:
            problems.append((key, f"unknown parameter (has: {', '.join(declared)})"))
            continue
        checked = _checked(key, getattr(c.params, name), value, declared[name].metadata, problems)
        if checked is not None:
            accepted[name] = checked
    return accepted


def _scaling(system, components, changed: set[str]) -> tuple[np.ndarray, np.ndarray]:
    """Nominals and scaled initial values, recomputed for the changed components."""
    nominal = system.nominal.copy()
    z0 = system.z0.copy()
    for c in components:
        if c.name not in changed:
            continue
        init = c.initial()
        for v in (*c.states, *c.algebraics):
            i = system.index(f"{c.name}.{v.name}")
            nominal[i] = float(c.nominal(v.name))
            z0[i] = float(init.get(v.name, nominal[i])) / nominal[i]
    return nominal, z0


def _checked(key, old, value, meta, problems):
    """A new value of the old one's kind, within the declared bounds; None (and a problem) if not."""
    def number(x, where):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)):
            problems.append((where, f"{x!r}: expected a number in SI units ({meta['unit']})"))
            return None
        x = float(x)
        previous = old[0] if isinstance(old, tuple) and old else old
        problem = range_problem(x, f"{x:g}", meta["unit"], positive=meta["positive"],
                                nonnegative=meta["nonnegative"], minimum=meta["minimum"], maximum=meta["maximum"],
                                allow_inf=isinstance(previous, float) and math.isinf(previous),
                                si_unit=meta["unit"])
        if problem:
            problems.append((where, problem))
            return None
        return x

    if isinstance(old, bool) or isinstance(old, str) or meta.get("choices") or meta.get("structural"):
        problems.append((key, "is structural (a choice or switch): it changes the equations, so assemble "
                         "the scene again instead of binding"))
        return None
    if isinstance(old, tuple):
        if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != len(old):
            problems.append((key, f"expected {len(old)} values (a table's length is structural)"))
            return None
        items = [number(v, f"{key}[{k}]") for k, v in enumerate(value)]
        return None if any(v is None for v in items) else tuple(items)
    return number(value, key)


def _modes(system, components) -> np.ndarray:
    by_name = {c.name: c for c in components}
    out = []
    for comp, slot in zip(system.mode_components, system.mode_slot_names):
        m = by_name[comp].initial_mode()
        out.append(int(m[slot]) if isinstance(m, dict) else int(m))
    return np.array(out, dtype=np.int32)


def _time_events(system, components, changed):
    """Scheduled times recomputed for changed components (same events, new times)."""
    if not changed or not system.time_events:
        return system.events
    root = list(system.events[:system.n_root_events])
    timed = [ev for ev in system.time_events if ev.component not in changed]
    for c in components:
        if c.name not in changed:
            continue
        old = [ev for ev in system.time_events if ev.component == c.name]
        new = c.time_events()
        if sorted(e.name for e in new) != sorted(e.name for e in old):
            raise SceneError([(f"components.{c.name}", "the new parameters change the component's scheduled "
                               "events; assemble the scene again")])
        template = {e.name: e for e in old}
        timed += [dataclasses.replace(template[te.name], time=float(te.time)) for te in new]
    return tuple(root + sorted(timed, key=lambda ev: ev.time))

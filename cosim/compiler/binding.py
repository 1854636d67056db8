"""New parameter values for an assembled system, without re-assembly or recompilation.

Every user parameter is a runtime slot of the parameter vector (cosim.compiler.assembly); numbers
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

from cosim.core.component import param_fields, range_problem
from cosim.core.errors import SceneError
from cosim.core.registry import prepare
from cosim.core.expr import Expr

_CACHED = ("c_source", "_python_source", "structure_hash")


def bind(system, values: dict):
    """``system`` with ``values`` ({"component.field": SI value}); see System.bind."""
    from cosim.compiler.assembly import evaluate_params   # the one evaluator of parameter expressions

    problems: list[tuple[str, str]] = []
    by_name = {c.name: c for c in system.components}
    changes: dict[str, dict] = {}
    for key, value in values.items():
        comp, _, field_name = str(key).partition(".")
        if comp not in by_name or not field_name:
            problems.append((str(key), f"not a parameter of the system (expected 'component.field'; "
                             f"components: {', '.join(by_name)})"))
            continue
        changes.setdefault(comp, {})[field_name] = value
    slot = {label: k for k, label in enumerate(system.param_labels)}
    p = system.params.copy()
    new_components = list(system.components)
    for comp, fields in changes.items():
        c = by_name[comp]
        declared = {f.name: f for f in param_fields(type(c.params))}
        accepted = {}
        for name, value in fields.items():
            key = f"components.{comp}.params.{name}"
            if name not in declared:
                problems.append((key, f"unknown parameter (has: {', '.join(declared)})"))
                continue
            old = getattr(c.params, name)
            checked = _checked(key, old, value, declared[name].metadata, problems)
            if checked is not None:
                accepted[name] = checked
        if not accepted:
            continue
        params = dataclasses.replace(c.params, **accepted)
        fresh = prepare(type(c)(c.name, params, c.environment))
        problems += [(f"components.{comp}.params.{k}", msg) for k, msg in fresh.check()]
        for name, value in accepted.items():
            if isinstance(value, tuple):
                for k, v in enumerate(value):
                    p[slot[f"{comp}.{name}[{k}]"]] = v
            else:
                p[slot[f"{comp}.{name}"]] = value
        new_components[system.components.index(c)] = fresh
    if problems:
        raise SceneError(problems)

    for k, expr in system.derived:
        p[k] = evaluate_params(expr, p)
    nominal = system.nominal.copy()
    z0 = system.z0.copy()
    changed = {c.name for c in new_components if c is not by_name[c.name]}
    for c in new_components:
        if c.name not in changed:
            continue
        init = c.initial()
        for v in (*c.states, *c.algebraics):
            i = system.index(f"{c.name}.{v.name}")
            nominal[i] = float(c.nominal(v.name))
            z0[i] = float(init.get(v.name, nominal[i])) / nominal[i]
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

"""The statics the kirigami body and the control modules are built from, solved for them.

The components only build expressions (components/body.py, components/modules.py); what needs a
Newton solve is done here and handed to them as plain tuples through their ``provide`` method:

* the tabulated force-extension curve and bending (:class:`cosim.components.body.BodyCurve`, cached on
  disk by :mod:`cosim.robot.body_table`) of a table or sector body, and of a module's free squares;
* the lattice body's equilibrium at its initial extension (:class:`cosim.components.body.LatticeEquilibrium`),
  the first guess of its algebraics, solved with the body's physical stiffness.

Registered in :data:`cosim.core.registry.PREPARERS` (``kirigami_body``, ``control_module``): the assembly
prepares every component before building its equations. A failed solve is a scene error naming the
component.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.components.body import BodyCurve, KirigamiBody, LatticeEquilibrium
from cosim.components.kirigami import physical_stiffness
from cosim.components.modules import ControlModule
from cosim.core.errors import SceneError, WallTimeExceeded
from cosim.robot.body_table import body_table
from cosim.robot.statics import LatticeStatics, StaticsError

EQUILIBRIUM_STEP = 0.02     # largest extension step of the load path to the initial extension


def prepare_body(body: KirigamiBody) -> KirigamiBody:
    """Give ``body`` the statics its fidelity needs (module docstring)."""
    fidelity = body.fidelity
    curve = _solved(body, lambda: curve_of(body.lattice_key())) if fidelity.needs_curve else None
    equilibrium = _solved(body, lambda: lattice_equilibrium(body)) if fidelity.needs_equilibrium else None
    body.provide(curve=curve, equilibrium=equilibrium)
    return body


def prepare_module(module: ControlModule) -> ControlModule:
    """Give a control module its squares' force curve (a lock has no strip and needs none)."""
    if not module.locked:
        module.provide(_solved(module, lambda: curve_of(module.curve_key())))
    return module


def curve_of(key: dict) -> BodyCurve:
    """The cached table of ``key`` (:meth:`cosim.components.body.BodyGeometry.curve_key`) as tuples."""
    table = body_table(key)
    return BodyCurve(tuple(float(v) for v in table.extension), tuple(float(v) for v in table.force),
                     tuple(float(v) for v in table.bending))


def lattice_equilibrium(body: KirigamiBody) -> LatticeEquilibrium:
    """The lattice's equilibrium and its tangent at the body's initial extension, reached from the
    rest state in steps of at most :data:`EQUILIBRIUM_STEP`."""
    p, lat = body.params, body.lattice
    statics = LatticeStatics(lat, physical_stiffness(p.c10, p.layer_thickness, p.hinge_thickness, p.hinge_length))
    steps = 1 + int(math.ceil(abs(p.initial_extension) / EQUILIBRIUM_STEP))
    force, _, states = statics.stretch_path(np.linspace(0.0, p.initial_extension, steps))
    q, f = states[-1], float(force[-1])
    w, w_f = statics.tangent(q, f)
    kw = statics.stiffness_matrix(q) @ w
    g = statics.internal_force(q)
    fixed = lat.fixed_dofs
    return LatticeEquilibrium(q=tuple(float(v) for v in q), w=tuple(float(v) for v in w), force=f, force_tangent=w_f,
                              reactions=tuple(float(g[d]) for d in fixed),
                              reaction_tangents=tuple(float(kw[d]) for d in fixed))


def _solved(component, solve):
    """Run a statics solve; a failure is a scene error naming the component, a wall-clock limit passed
    names it too."""
    try:
        return solve()
    except WallTimeExceeded as exc:
        raise WallTimeExceeded(f"{exc.stage} for components.{component.name}", exc.elapsed, exc.limit) from None
    except StaticsError as exc:
        raise SceneError([(f"components.{component.name}", f"the lattice's statics failed ({exc}); check the "
                           "hinge, constraint and table parameters")]) from None

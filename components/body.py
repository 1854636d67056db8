r"""The kirigami body: the axial force it resists the actuator's extension with, and its bending.

Interface (issue 7): inputs ``extension`` (eps, the actuator's axial strain = the body's, caps
rigidly on the body's ends) and ``extension_rate``; outputs ``force`` [N] (into the actuator's
summed ``load``), ``bending`` alpha [rad] (+ turns left) and ``bending_rate`` [rad/s].

Three fidelities (``fidelity``):

* ``"lattice"``: the rigid-squares lattice of components/kirigami.py in the DAE. The squares'
  equilibrium are algebraic rows written by the hinge element kernel over the lattice's hinges
  (generated code independent of the lattice size); the supplement's boundary condition
  U1 = V1 = U2 = 0 on the rear column's middle squares (Lagrange multipliers r); the front
  column's middle squares' mean x-displacement equals eps L0, with the reaction f (their total
  x-force) an algebraic unknown: ``force`` = f. Tangent rows J w = -dR/d eps (the hinge's Hessian
  times w, rows of the same kernel) give w = dq/d eps exactly, so ``bending_rate`` = grad alpha(q) . w
  eps' -- never the derivative of an algebraic variable. alpha is the supplement's steering angle:
  the turning of the front column's normal from the x axis ([SM] Fig. S5A), the rear column's
  middle squares being held along the y axis by the boundary condition. Layout: the reaction,
  then the columns front to rear (each square's q then w), then the rear multipliers, so the
  pattern is banded (half-widths 26/29 for 4 x 14, 354 unknowns) when the actuator comes just
  before the body in the scene and a reader of ``bending``/``bending_rate`` (the gait) comes before
  the body too: both depend on the front column, at the start of the body's block.
* ``"table"``: F(eps) and alpha(eps) from the same lattice's statics (cosim/robot/statics.py),
  tabulated over eps by cosim/robot/body_table.py (cached on disk by a hash of the lattice), as
  monotone cubics (PCHIP); bending_rate = d alpha/d eps (symbolic) * eps'.
* ``"sector"``: alpha from the annular-sector formula (components/bending.py) with the rigid
  constraint's squares closed (lambda_loc = 1), lambda = 1 + eps; force from the same table.

Control modules (components/modules.py): the summed inputs ``shortening_left``/``_right`` (and their
rates) carry each edge's partial constraints, Delta = sum (N_d - 1)(lambda - lambda_loc) rest pitches;
every fidelity adds the annular sector's alpha_m = (Delta_left - Delta_right)/((N_w - 1) lambda)
(components/bending.py, [SM] Eq. 20 for partial constraints) to its own alpha, with the exact rate
(quotient rule). In the lattice fidelity this is the same sector law, not a strip element between the
edge squares (not built: the lattice's alpha falls below the sector's above ~20 % strain,
docs/design.md §3.1). Unconnected, they are 0: no module.

Binding (System.bind): c10, layer_thickness and initial_extension are runtime values in every
fidelity (the table is normalised by K_l a); the counts, the geometry and the constraint shape the
equations, the element data or the precomputed table and are structural (re-assemble for them).

Physical scaling (docs/facts.md §5, Gaps 2): E = 6 C10 with Dragon Skin 10's C10 = 20 kPa; square side
a = 10 mm, moulded opening phi0 = 5 deg, hinge thickness h = 1.0 mm; hinges K_l = E b h/L_h,
K_s = 3 E I/L_h^3, K_theta = E I/L_h ([SM] Eq. 9). Here K2 = h^2/(12 a^2) = 8.3e-4, far below the
supplement's parametric range, so opening is almost free until the squares align; hinge length and
layer thickness were chosen (estimate, documented in docs/design.md §3.1):

* L_h = 1.0 mm gives K1 = h^2/(4 L_h^2) = 0.25, inside the realistic 0.1-0.5 of [SM] Fig. S4.
* In this rigid-square model the rotation-to-stretch transition strain is set by the kinematic limit,
  not by L_h or b: the bilinear (tangent-intersection) estimate is 34-36 % for K1 = 0.02-0.5
  (35.6 % kinematic limit for phi0 = 5 deg), against the measured 27 % ([SM] Fig. S10A). L_h and b
  only scale the force (F = K_l a F_bar). No L_h in the model moves the transition to 27 %: the
  measured value needs contact and finite-ligament effects the rigid squares lack (a known gap).
* b = 8 mm (two 4 mm layers, Gaps 2 guesses 3-5 mm each): K_l a = 9.6 N, so the body resists with
  about 0.1 N at 20 % strain and about 1.4 N at 40 %, against the actuator's ~2 N cap force at
  25 kPa (Gaps 3): soft below the transition, stiff above it, as [SM] Fig. S10 describes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cosim.core.component import Component, ElementSet, Equations, Input, Row, Var, param
from cosim.core.expr import derivative
from cosim.components.bending import module_bending, sector_bending
from cosim.components.kirigami import (Constraint, Lattice, arm_of, end_angle, hinge_kernel, normalised_stiffness,
                                 physical_stiffness)

FIDELITIES = ("lattice", "table", "sector")
CONSTRAINT_SIDES = ("none", "left", "right")


@dataclass(frozen=True, kw_only=True)
class KirigamiBodyParams:
    fidelity: str = param("table", unit="", choices=FIDELITIES,
                          doc="'lattice' (squares' equilibrium in the DAE), 'table' (F and alpha tabulated from "
                              "the lattice's statics), 'sector' (alpha from the annular-sector formula)",
                          source="docs/design.md §3, issue 7")
    n_width: float = param(4, structural=True, unit="1", minimum=2, maximum=40, doc="squares across the body (even)",
                           source="[SM] Fig. S12: 4 x 14 bends most")
    n_length: float = param(14, structural=True, unit="1", minimum=2, maximum=200, doc="squares along the body",
                            source="[SM] Fig. S12")
    square_side: float = param(10e-3, structural=True, unit="m", positive=True, doc="side a of a square",
                               source="docs/facts.md Gaps 2 (Est. 9-12 mm)")
    opening_angle: float = param(math.radians(5.0), structural=True, unit="rad", minimum=0.0, maximum=math.pi / 2 - 1e-3,
                                 doc="opening phi0 between neighbouring squares as moulded",
                                 source="[SM] 'Kirigami design considerations' (5 deg); docs/facts.md Gaps 1")
    hinge_thickness: float = param(1.0e-3, structural=True, unit="m", minimum=1e-5, maximum=0.1, doc="in-plane thickness h of a hinge",
                                   source="[SM] Fig. S10 (1.0 mm used)")
    hinge_length: float = param(1.0e-3, structural=True, unit="m", minimum=1e-5, maximum=0.1, doc="length L_h of a hinge",
                                source="Est.: K1 = 0.25, within [SM] Fig. S4's realistic 0.1-0.5 (module docstring)")
    layer_thickness: float = param(8e-3, unit="m", positive=True,
                                   doc="out-of-plane thickness b of the hinges (both layers together)",
                                   source="Est.: two layers of 4 mm (docs/facts.md Gaps 2 guesses 3-5 mm)")
    c10: float = param(20e3, unit="Pa", positive=True, doc="neo-Hookean C10 of the body's silicone (E = 6 C10)",
                       source="[SM] Fig. S6C (Dragon Skin 10, docs/facts.md §5)")
    constraint_side: str = param("none", unit="", choices=CONSTRAINT_SIDES,
                                 doc="edge carrying a rigid constraint ('left' turns the body left)",
                                 source="[SM] Figs. S7-S8, S12-S13")
    constraint_first: float = param(5, structural=True, unit="1", minimum=0, doc="first constrained square (0 = rearmost column)",
                                    source="[SM] Fig. S13 (position along the body)")
    constraint_count: float = param(4, structural=True, unit="1", minimum=2, doc="constrained squares N_d",
                                    source="[SM] Fig. S12 (1 x 4 constraint); docs/facts.md Gaps 7")
    constraint_stiffening: float = param(1000.0, structural=True, unit="1", minimum=1.0,
                                         doc="torsional stiffening of the hinges inside the constraint",
                                         source="[SM] 'Mechanical constraint-driven steering' (1000x)")
    table_max_extension: float = param(0.45, structural=True, unit="1", positive=True, maximum=0.8,
                                       doc="largest extension of the table (linear beyond)",
                                       source="past the kinematic limit 35.6 % (docs/facts.md Gaps 1)")
    table_points: float = param(46, structural=True, unit="1", minimum=4, maximum=400, doc="extensions in the table",
                                source="0.01 steps up to 45 %")
    initial_extension: float = param(0.0, unit="1", minimum=-0.2, maximum=0.8,
                                     doc="extension at t = 0 for the lattice's first guess (the actuator's)",
                                     source="actuator at rest")


def _lattice_of(p, lattice_geometry: bool = True) -> Lattice:
    constraints = ()
    if p.constraint_side != "none":
        constraints = (Constraint(p.constraint_side, int(p.constraint_first), int(p.constraint_count),
                                  float(p.constraint_stiffening)),)
    return Lattice(int(p.n_width), int(p.n_length), theta0=math.pi / 4 - 0.5 * p.opening_angle,
                   side=p.square_side if lattice_geometry else 1.0, constraints=constraints)


class KirigamiBody(Component):
    """The kirigami body (module docstring): force and bending from its extension."""

    type_name = "kirigami_body"
    Params = KirigamiBodyParams
    # unconnected: a body at rest; each rate is wired exactly when its value is (wired_with: checked
    # before solving, a missing rate would read 0 and make bending_rate wrong)
    inputs = (Input("extension", "1", "axial strain of the body (= the actuator's)", default=0.0),
              Input("extension_rate", "1/s", "rate of the axial strain (the actuator's extension_rate)", default=0.0,
                    wired_with="extension"),
              Input("shortening_left", "1", "partial constraints on the left edge: sum of (N_d - 1)(lambda - "
                    "lambda_loc) over its control modules (control_module.shortening)", summed=True, default=0.0),
              Input("shortening_right", "1", "the same for the right edge", summed=True, default=0.0),
              Input("shortening_rate_left", "1/s", "rate of shortening_left (control_module.shortening_rate)",
                    summed=True, default=0.0, wired_with="shortening_left"),
              Input("shortening_rate_right", "1/s", "rate of shortening_right", summed=True, default=0.0,
                    wired_with="shortening_right"),
              Input("shortening_gain_left", "1", "d shortening_left/d eps (control_module.shortening_gain)",
                    summed=True, default=0.0, wired_with="shortening_left"),
              Input("shortening_gain_right", "1", "d shortening_right/d eps", summed=True, default=0.0,
                    wired_with="shortening_right"),
              Input("bending_moment", "N*m", "the ground's moment resisting the bending (planar_gait.bending_moment)",
                    default=0.0, returned_by="strain_load"))
    outputs = (Var("force", "N", "axial force the body resists its extension with", 1.0),
               Var("bending", "rad", "turning of the body's arc (+ left)", 0.1),
               Var("bending_rate", "rad/s", "rate of the bending", 0.1),
               Var("bending_gain", "rad", "d bending/d eps at the present state (the modules' strips held)", 1.0),
               Var("strain_load", "J", "the ground's moment times d bending/d eps: its generalised force on "
                   "the extension (-> actuator.strain_load)", 0.01))

    # -- structure -------------------------------------------------------------------------
    @cached_property
    def lattice(self) -> Lattice:
        return _lattice_of(self.params)

    @property
    def lattice_mode(self) -> bool:
        return self.params.fidelity == "lattice"

    @cached_property
    def _layout(self):
        """Algebraic variables (name, nominal) and the local index of every square dof: the
        front column first, each square's (u, v, phi) followed by its tangent (w_u, w_v, w_phi),
        the reaction and its tangent first, the rear multipliers last (a narrow band)."""
        if not self.lattice_mode:
            return (), {}, {}
        lat, a = self.lattice, self.params.square_side
        names = [("f", 1.0, "N", "reaction of the front column (= force)"),
                 ("w_f", 10.0, "N", "d f/d eps")]
        dof, tangent = {}, {}
        for n in range(lat.n_length - 1, -1, -1):
            for m in range(lat.n_width):
                k = lat.index(n, m)
                for j, (label, nom, unit) in enumerate((("u", 0.1 * a, "m"), ("v", 0.1 * a, "m"), ("phi", 0.1, "rad"))):
                    dof[3 * k + j] = len(names)
                    names.append((f"{label}[{k}]", nom, unit, f"{label} of square {k} (column {n}, row {m})"))
                for j, (label, nom, unit) in enumerate((("w_u", 10 * a, "m"), ("w_v", 10 * a, "m"), ("w_phi", 1.0, "rad"))):
                    tangent[3 * k + j] = len(names)
                    names.append((f"{label}[{k}]", nom, unit, f"d {label[2:]}/d eps of square {k}"))
        for j in range(3):
            names.append((f"r[{j}]", 1.0, "N", f"reaction of the rear boundary condition {j} (U1, V1, U2)"))
        for j in range(3):
            names.append((f"w_r[{j}]", 10.0, "N", f"d r[{j}]/d eps"))
        return tuple(names), dof, tangent

    @property
    def algebraics(self):
        return tuple(Var(name, unit, doc, nom) for name, nom, unit, doc in self._layout[0])

    def check(self):
        p = self.params
        out = []
        for name in ("n_width", "n_length", "constraint_first", "constraint_count", "table_points"):
            value = getattr(p, name)
            if value != int(value):
                out.append((name, f"{value!r}: expected a whole number"))
        if out:
            return out
        out += _lattice_of(p).problems()
        if p.opening_angle >= math.pi / 2:
            out.append(("opening_angle", "must be below 90 deg (fully open squares)"))
        return out

    # -- equations -------------------------------------------------------------------------
    def _stiffness(self, p):
        """(K_l, K_s, K_theta): runtime in c10 and layer thickness (``p``: runtime parameters), the
        hinge's geometry structural (this component's values)."""
        q = self.params
        return physical_stiffness(p.c10, p.layer_thickness, q.hinge_thickness, q.hinge_length)

    def _arm(self, p):
        q = self.params
        return arm_of(q.square_side, math.pi / 4 - 0.5 * q.opening_angle)

    def equations(self, s):
        if self.lattice_mode:
            return self._lattice_equations(s)
        return self._table_equations(s)

    def _table_equations(self, s):
        from cosim.robot.body_table import body_table, table_expression
        p = self.params
        table = self._solved(lambda: body_table(self.lattice_key()))
        eps = s.u.extension
        force = self.force_of(s.p, eps)
        if p.fidelity == "table":
            alpha = table_expression(table.extension, table.bending, eps)
        elif p.constraint_side == "none":
            alpha = 0.0 * eps
        else:
            sign = 1.0 if p.constraint_side == "left" else -1.0
            alpha = sign * sector_bending(1.0 + eps, 1.0, p.constraint_count, p.n_width)
        gain = derivative(alpha, eps) if not isinstance(alpha, float) else 0.0
        alpha, rate, gain = self._with_modules(s, alpha, gain * s.u.extension_rate, gain)
        return Equations(rows=[], outputs={"force": force, "bending": alpha, "bending_rate": rate,
                                           **self._work_outputs(s, gain)})

    def _work_outputs(self, s, gain):
        """``bending_gain`` d alpha/d eps and ``strain_load`` = M d alpha/d eps: the ground's bending
        moment M does work M alpha' on a body whose bending follows its extension; its part through
        the extension, M (d alpha/d eps) eps', is a load on the actuator's extension (the rest, the
        modules' strips changing, is the strips' own work)."""
        return {"bending_gain": gain + 0.0 * s.u.extension, "strain_load": s.u.bending_moment * gain}

    def _with_modules(self, s, alpha, rate, gain):
        """Add the control modules' partial constraints (components/modules.py): each edge shorter by
        its summed shortening Delta = sum (N_d - 1)(lambda - lambda_loc) rest pitches, the annular
        sector of components/bending.py gives alpha_m = (Delta_left - Delta_right)/((N_w - 1) lambda)
        (+ left), in every fidelity; its rate is exact from the shortenings' rates, its gain d alpha_m/
        d eps from their gains."""
        n_w = float(self.params.n_width)
        lam = 1.0 + s.u.extension
        net = s.u.shortening_left - s.u.shortening_right
        net_rate = s.u.shortening_rate_left - s.u.shortening_rate_right
        net_gain = s.u.shortening_gain_left - s.u.shortening_gain_right
        extra = module_bending(net, lam, n_w)
        extra_rate = module_bending(net_rate, lam, n_w) - extra * s.u.extension_rate / lam   # quotient rule
        extra_gain = module_bending(net_gain, lam, n_w) - extra / lam
        return alpha + extra, rate + extra_rate, gain + extra_gain

    def force_of(self, p, eps):
        """F_body(eps) = K_l a F_bar(eps) [N] from the cached statics table (``p``: runtime parameters
        with ``c10`` and ``layer_thickness``; ``eps`` a float or an expression): the body's force, and a
        control module's squares' resistance (components/modules.py)."""
        from cosim.robot.body_table import body_table, table_expression
        table = self._solved(lambda: body_table(self.lattice_key()))
        return self._stiffness(p)[0] * self.params.square_side * table_expression(table.extension, table.force, eps)

    def _lattice_equations(self, s):
        lat = self.lattice
        names, dof, tangent = self._layout
        # stiffness and arm as derived runtime slots: computed once per bind, not per hinge and call
        self.__dict__["_hinge_slots"] = tuple(s.derived(v, label) for v, label in zip(
            (*self._stiffness(s.p), *self._arm(s.p)), ("k_l", "k_s", "k_theta", "arm_along", "arm_across")))
        z = [s.z[name] for name, *_ in names]
        index = {name: i for i, (name, *_) in enumerate(names)}
        spacing = 2.0 * self._hinge_slots[3]
        length = (lat.n_length - 1) * spacing
        force_nom = 0.1
        rows: list = [None] * len(names)
        for k in range(lat.n_squares):
            for j in range(3):
                nom = force_nom * (self.params.square_side if j == 2 else 1.0)
                rows[dof[3 * k + j]] = Row(0.0, nom)
                rows[tangent[3 * k + j]] = Row(0.0, 10.0 * nom)
        f, w_f = z[index["f"]], z[index["w_f"]]
        loaded = lat.loaded_squares
        share = 1.0 / len(loaded)
        for k in loaded:
            rows[dof[3 * k]] = Row(-share * f, force_nom)
            rows[tangent[3 * k]] = Row(-share * w_f, 10.0 * force_nom)
        mean_u = sum(z[dof[3 * k]] for k in loaded) * share
        mean_w = sum(z[tangent[3 * k]] for k in loaded) * share
        rows[index["f"]] = Row(mean_u - s.u.extension * length, 1e-3)
        rows[index["w_f"]] = Row(mean_w - length, 1e-2)
        for j, d in enumerate(lat.fixed_dofs):
            r, w_r = z[index[f"r[{j}]"]], z[index[f"w_r[{j}]"]]
            rows[dof[d]] = Row(-r, force_nom)
            rows[tangent[d]] = Row(-w_r, 10.0 * force_nom)
            rows[index[f"r[{j}]"]] = Row(z[dof[d]], 1e-3)
            rows[index[f"w_r[{j}]"]] = Row(z[tangent[d]], 1e-2)
        alpha = self._angle(lambda d: z[dof[d]], spacing)
        grad_dot_w = 0.0
        for d in sorted({d for d in dof if self._angle_depends(d)}):
            grad_dot_w = grad_dot_w + derivative(alpha, z[dof[d]]) * z[tangent[d]]
        alpha, rate, gain = self._with_modules(s, alpha, grad_dot_w * s.u.extension_rate, grad_dot_w)
        return Equations(rows=rows, outputs={"force": f, "bending": alpha, "bending_rate": rate,
                                             **self._work_outputs(s, gain)})

    def _angle(self, dof_value, spacing):
        lat = self.lattice
        bottom, top = lat.angle_squares
        n = lat.n_length - 1
        return end_angle(n * spacing + dof_value(3 * bottom), dof_value(3 * bottom + 1),
                         n * spacing + dof_value(3 * top), (lat.n_width - 1) * spacing + dof_value(3 * top + 1))

    def _angle_depends(self, d: int) -> bool:
        bottom, top = self.lattice.angle_squares
        return d in (3 * bottom, 3 * bottom + 1, 3 * top, 3 * top + 1)

    def elements(self):
        if not self.lattice_mode:
            return []
        lat = self.lattice
        _, dof, tangent = self._layout
        slots = self.__dict__.get("_hinge_slots")     # set by equations(), which the assembly calls first
        if slots is None:
            hinge = hinge_kernel(self._stiffness, self._arm)
        else:
            hinge = hinge_kernel(lambda p: slots[:3], lambda p: slots[3:])
        dofs = lat.hinge_dofs
        var = np.vectorize(dof.__getitem__)(dofs).astype(np.int64)
        wvar = np.vectorize(tangent.__getitem__)(dofs).astype(np.int64)
        data = lat.hinges[1]
        both = np.hstack([var, wvar])
        return [ElementSet(hinge, both, both, data)]

    def initial(self):
        if not self.lattice_mode:
            return {}
        from cosim.robot.statics import LatticeStatics
        p, lat = self.params, self.lattice
        names, dof, tangent = self._layout
        statics = LatticeStatics(lat, physical_stiffness(p.c10, p.layer_thickness, p.hinge_thickness, p.hinge_length))
        steps = 1 + int(math.ceil(abs(p.initial_extension) / 0.02))
        force, _, states = self._solved(lambda: statics.stretch_path(np.linspace(0.0, p.initial_extension, steps)))
        q, f = states[-1], float(force[-1])
        w, w_f = statics.tangent(q, f)
        k = statics.stiffness_matrix(q)
        g = statics.internal_force(q)
        kw = k @ w
        out = {"f": f, "w_f": w_f}
        for d, i in dof.items():
            out[names[i][0]] = float(q[d])
        for d, i in tangent.items():
            out[names[i][0]] = float(w[d])
        for j, d in enumerate(lat.fixed_dofs):
            out[f"r[{j}]"] = float(g[d])
            out[f"w_r[{j}]"] = float(kw[d])
        return out

    def _solved(self, solve):
        """Run a statics solve; a failure is a scene error naming this component."""
        from cosim.core.errors import SceneError
        from cosim.robot.statics import StaticsError
        try:
            return solve()
        except StaticsError as exc:
            raise SceneError([(f"components.{self.name}", f"the lattice's statics failed ({exc}); check the "
                               "hinge, constraint and table parameters")]) from None

    # -- the table's identity --------------------------------------------------------------
    def lattice_key(self) -> dict:
        """What the normalised statics depend on (the table's cache key)."""
        p = self.params
        k1, k2 = normalised_stiffness(p.hinge_thickness, p.hinge_length, p.square_side)
        lat = _lattice_of(p, lattice_geometry=False)
        return {"n_width": lat.n_width, "n_length": lat.n_length, "theta0": lat.theta0, "k1": k1, "k2": k2,
                "constraints": [(c.side, c.first, c.count, c.stiffening) for c in lat.constraints],
                "max_extension": float(p.table_max_extension), "points": int(p.table_points)}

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

Each fidelity is a strategy class (:data:`FIDELITIES`, chosen by name). The statics they need -- the
tabulated curve (:class:`BodyCurve`) and, for the lattice, its equilibrium at the initial extension
(:class:`LatticeEquilibrium`) -- are solved by the robot application (cosim/robot/prepare.py, the
``kirigami_body`` preparer of cosim/core/registry.py, applied when a system is assembled) and handed
to the body as plain tuples with :meth:`KirigamiBody.provide`: the body only builds expressions.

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
from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from cosim.core.component import Component, ElementSet, Equations, Input, Row, Var, param
from cosim.core.expr import derivative
from cosim.components.actuator import pchip_coefficients, piecewise_cubic
from cosim.components.bending import module_bending, sector_bending
from cosim.components.kirigami import (Constraint, Lattice, arm_of, end_angle, geometry_problems, hinge_kernel,
                                       normalised_stiffness, physical_stiffness)

#: the robot body's corner pattern and hinge law. The lattice's own defaults are the supplement's printed
#: pattern with the ligament hinge law (components/kirigami.py); the robot keeps the mirrored pattern with
#: plain hinge springs until its scenes start consistently on the printed pattern (with the ligament law the
#: trajectories experiment's consistent initialisation fails at t = 0, which is still open)
ROBOT_LATTICE = {"chirality": "mirrored", "hinge_law": "springs"}

CONSTRAINT_SIDES = ("none", "left", "right")


# -- what the statics hand the body (cosim/robot/prepare.py) ---------------------------------------

@dataclass(frozen=True)
class BodyCurve:
    """The lattice's statics tabulated over the extension: ``force`` F / (K_l a) and ``bending``
    alpha [rad] (+ left) at each ``extension`` eps (from 0)."""

    extension: tuple[float, ...]
    force: tuple[float, ...]
    bending: tuple[float, ...]


@dataclass(frozen=True)
class LatticeEquilibrium:
    """The lattice's equilibrium at the initial extension (the first guess of its algebraics): the
    square dofs ``q`` (3 per square) and their tangent ``w`` = dq/d eps, the reaction ``force`` and
    its tangent, and the rear boundary condition's reactions and their tangents."""

    q: tuple[float, ...]
    w: tuple[float, ...]
    force: float
    force_tangent: float
    reactions: tuple[float, ...]
    reaction_tangents: tuple[float, ...]


def curve_expression(xs, ys, x):
    """The monotone cubic (PCHIP) through (xs, ys) at ``x`` (an expression or a float), linear outside."""
    xs = [float(v) for v in xs]
    ys = [float(v) for v in ys]
    c = pchip_coefficients(xs, ys)
    coefficients = [[float(c[k, i]) for k in range(4)] for i in range(len(xs) - 1)]
    d_left = coefficients[0][2]
    h = xs[-1] - xs[-2]
    c0, c1, c2, _ = coefficients[-1]
    d_right = 3.0 * c0 * h * h + 2.0 * c1 * h + c2
    if not (math.isfinite(d_left) and math.isfinite(d_right)):
        raise ValueError("table slopes are not finite")
    return piecewise_cubic(x, xs, coefficients, d_left, d_right)


# -- the body's geometry, shared with the control modules --------------------------------------------

@dataclass(frozen=True)
class BodyGeometry:
    """The squares, hinges and silicone of a body: what a body and the control modules on it share
    (a module's squares are the body's; cosim/robot/builder.py copies :data:`GEOMETRY` into them)."""

    n_width: int
    n_length: int
    square_side: float
    opening_angle: float
    hinge_thickness: float
    hinge_length: float
    layer_thickness: float
    c10: float

    @classmethod
    def of(cls, params) -> "BodyGeometry":
        """The geometry of a body's or a module's parameters."""
        return cls(**{name: getattr(params, name) for name in GEOMETRY})

    @property
    def theta0(self) -> float:
        return math.pi / 4 - 0.5 * self.opening_angle

    def lattice(self, constraints=(), lattice_geometry: bool = True) -> Lattice:
        """The rotating-squares lattice (of unit side unless ``lattice_geometry``), in the robot's
        corner pattern and hinge law (:data:`ROBOT_LATTICE`)."""
        return Lattice(int(self.n_width), int(self.n_length), theta0=self.theta0,
                       side=self.square_side if lattice_geometry else 1.0, constraints=tuple(constraints),
                       **ROBOT_LATTICE)

    def stiffness(self, p):
        """(K_l, K_s, K_theta): runtime in c10 and layer thickness (``p``: runtime parameters), the
        hinge's geometry structural (these values)."""
        return physical_stiffness(p.c10, p.layer_thickness, self.hinge_thickness, self.hinge_length)

    def arm(self):
        return arm_of(self.square_side, self.theta0)

    def curve_key(self, constraints=(), max_extension: float = 0.45, points: int = 46) -> dict:
        """What the normalised statics depend on (the curve's cache key, cosim/robot/body_table.py)."""
        k1, k2 = normalised_stiffness(self.hinge_thickness, self.hinge_length, self.square_side)
        lat = self.lattice(constraints, lattice_geometry=False)
        return {"n_width": lat.n_width, "n_length": lat.n_length, "theta0": lat.theta0, "k1": k1, "k2": k2,
                "constraints": [(c.side, c.first, c.count, c.stiffening) for c in lat.constraints],
                "max_extension": float(max_extension), "points": int(points)}

    def force(self, p, curve: BodyCurve, eps):
        """F_body(eps) = K_l a F_bar(eps) [N] (``p``: runtime parameters with ``c10`` and
        ``layer_thickness``; ``eps`` a float or an expression): a body's force, and a control module's
        squares' resistance (components/modules.py)."""
        return self.stiffness(p)[0] * self.square_side * curve_expression(curve.extension, curve.force, eps)


#: the body's parameters that are its geometry (:class:`BodyGeometry`), in declaration order
GEOMETRY = tuple(f.name for f in fields(BodyGeometry))


def whole_counts(params, names) -> None:
    """Store the counts ``names`` of a frozen parameter set as ints when whole (a scene's numbers arrive
    as floats); others are left for the component's check to report."""
    for name in names:
        value = getattr(params, name)
        if isinstance(value, float) and value.is_integer():
            object.__setattr__(params, name, int(value))


# -- the fidelities: one strategy each, chosen by name ------------------------------------------------

class Fidelity:
    """How a body turns its extension into force and bending (one subclass per ``fidelity``).

    ``needs_curve`` / ``needs_equilibrium``: which statics the body must be given (:meth:`KirigamiBody.provide`)."""

    needs_curve = True
    needs_equilibrium = False

    def layout(self, body) -> "_Layout":
        """The algebraic variables and where the square dofs sit among them (none by default)."""
        return _NO_LAYOUT

    def equations(self, body: "KirigamiBody", s) -> Equations:
        raise NotImplementedError

    def elements(self, body: "KirigamiBody") -> list:
        return []

    def initial(self, body: "KirigamiBody") -> dict:
        return {}


@dataclass(frozen=True)
class _Layout:
    """Algebraic variables (name, nominal, unit, doc) and the local index of every square dof and tangent."""

    names: tuple = ()
    dof: dict | None = None
    tangent: dict | None = None


_NO_LAYOUT = _Layout((), {}, {})


class TableFidelity(Fidelity):
    """F(eps) and alpha(eps) from the tabulated statics (PCHIP)."""

    def bending(self, body: "KirigamiBody", eps):
        curve = body.require("curve")
        return curve_expression(curve.extension, curve.bending, eps)

    def equations(self, body, s):
        eps = s.u.extension
        force = body.force_of(s.p, eps)
        alpha = self.bending(body, eps)
        gain = derivative(alpha, eps) if not isinstance(alpha, float) else 0.0
        alpha, rate, gain = body.with_modules(s, alpha, gain * s.u.extension_rate, gain)
        return Equations(rows=[], outputs={"force": force, "bending": alpha, "bending_rate": rate,
                                           **body.work_outputs(s, gain)})


class SectorFidelity(TableFidelity):
    """alpha from the annular sector with the rigid constraint's squares closed; force from the table."""

    def bending(self, body, eps):
        p = body.params
        if p.constraint_side == "none":
            return 0.0 * eps
        sign = 1.0 if p.constraint_side == "left" else -1.0
        return sign * sector_bending(1.0 + eps, 1.0, p.constraint_count, p.n_width)


class LatticeFidelity(Fidelity):
    """The squares' equilibrium as algebraic rows, written by the hinge element kernel (module docstring)."""

    needs_curve = False
    needs_equilibrium = True

    def layout(self, body):
        """The front column first, each square's (u, v, phi) followed by its tangent (w_u, w_v, w_phi),
        the reaction and its tangent first, the rear multipliers last (a narrow band)."""
        lat, a = body.lattice, body.params.square_side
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
        return _Layout(tuple(names), dof, tangent)

    def equations(self, body, s):
        lat, layout = body.lattice, body.layout
        dof, tangent = layout.dof, layout.tangent
        # stiffness and arm as derived runtime slots: computed once per bind, not per hinge and call
        body.hinge_slots = tuple(s.derived(v, label) for v, label in zip(
            (*body.geometry.stiffness(s.p), *body.geometry.arm()), ("k_l", "k_s", "k_theta", "arm_along", "arm_across")))
        z = [s.z[name] for name, *_ in layout.names]
        index = {name: i for i, (name, *_) in enumerate(layout.names)}
        spacing = 2.0 * body.hinge_slots[3]
        length = (lat.n_length - 1) * spacing
        force_nom = 0.1
        rows: list = [None] * len(layout.names)
        for k in range(lat.n_squares):
            for j in range(3):
                nom = force_nom * (body.params.square_side if j == 2 else 1.0)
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
        alpha, grad_dot_w = self._bending(body, lambda d: z[dof[d]], lambda d: z[tangent[d]], spacing)
        alpha, rate, gain = body.with_modules(s, alpha, grad_dot_w * s.u.extension_rate, grad_dot_w)
        return Equations(rows=rows, outputs={"force": f, "bending": alpha, "bending_rate": rate,
                                             **body.work_outputs(s, gain)})

    @staticmethod
    def _bending(body, dof_value, tangent_value, spacing):
        """alpha of the front column from the angle squares' dofs, and grad alpha . w (its rate per eps')."""
        lat = body.lattice
        bottom, top = lat.angle_squares
        n = lat.n_length - 1
        alpha = end_angle(n * spacing + dof_value(3 * bottom), dof_value(3 * bottom + 1),
                          n * spacing + dof_value(3 * top), (lat.n_width - 1) * spacing + dof_value(3 * top + 1))
        angle_dofs = (3 * bottom, 3 * bottom + 1, 3 * top, 3 * top + 1)
        grad_dot_w = 0.0
        for d in sorted({d for d in body.layout.dof if d in angle_dofs}):
            grad_dot_w = grad_dot_w + derivative(alpha, dof_value(d)) * tangent_value(d)
        return alpha, grad_dot_w

    def elements(self, body):
        lat, layout = body.lattice, body.layout
        slots = body.hinge_slots     # set by equations(), which the assembly calls first
        geometry = body.geometry
        if slots is None:
            hinge = hinge_kernel(geometry.stiffness, lambda p: geometry.arm())
        else:
            hinge = hinge_kernel(lambda p: slots[:3], lambda p: slots[3:])
        dofs = lat.hinge_dofs
        var = np.vectorize(layout.dof.__getitem__)(dofs).astype(np.int64)
        wvar = np.vectorize(layout.tangent.__getitem__)(dofs).astype(np.int64)
        both = np.hstack([var, wvar])
        return [ElementSet(hinge, both, both, lat.hinges[1])]

    def initial(self, body):
        eq = body.require("equilibrium")
        layout, lat = body.layout, body.lattice
        out = {"f": eq.force, "w_f": eq.force_tangent}
        for d, i in layout.dof.items():
            out[layout.names[i][0]] = eq.q[d]
        for d, i in layout.tangent.items():
            out[layout.names[i][0]] = eq.w[d]
        for j in range(len(lat.fixed_dofs)):
            out[f"r[{j}]"] = eq.reactions[j]
            out[f"w_r[{j}]"] = eq.reaction_tangents[j]
        return out


#: ``fidelity`` name -> its strategy (the choices of the parameter, in this order)
FIDELITIES: dict[str, Fidelity] = {"lattice": LatticeFidelity(), "table": TableFidelity(), "sector": SectorFidelity()}


@dataclass(frozen=True, kw_only=True)
class KirigamiBodyParams:
    fidelity: str = param("table", unit="", choices=tuple(FIDELITIES),
                          doc="'lattice' (squares' equilibrium in the DAE), 'table' (F and alpha tabulated from "
                              "the lattice's statics), 'sector' (alpha from the annular-sector formula)",
                          source="docs/design.md §3, issue 7")
    n_width: int = param(4, structural=True, unit="1", minimum=2, maximum=40, doc="squares across the body (even)",
                           source="[SM] Fig. S12: 4 x 14 bends most")
    n_length: int = param(14, structural=True, unit="1", minimum=2, maximum=200, doc="squares along the body",
                            source="[SM] Fig. S12")
    square_side: float = param(10e-3, structural=True, unit="m", positive=True,
                               doc="side a of a square (printable: 1 mm to 0.2 m, components/kirigami.py "
                                   "SQUARE_SIDE_RANGE says why; a hinge at most half of it)",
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
    constraint_first: int = param(5, structural=True, unit="1", minimum=0, doc="first constrained square (0 = rearmost column)",
                                    source="[SM] Fig. S13 (position along the body)")
    constraint_count: int = param(4, structural=True, unit="1", minimum=2, doc="constrained squares N_d",
                                    source="[SM] Fig. S12 (1 x 4 constraint); docs/facts.md Gaps 7")
    constraint_stiffening: float = param(1000.0, structural=True, unit="1", minimum=1.0,
                                         doc="torsional stiffening of the hinges inside the constraint",
                                         source="[SM] 'Mechanical constraint-driven steering' (1000x)")
    table_max_extension: float = param(0.45, structural=True, unit="1", positive=True, maximum=0.8,
                                       doc="largest extension of the table (linear beyond)",
                                       source="past the kinematic limit 35.6 % (docs/facts.md Gaps 1)")
    table_points: int = param(46, structural=True, unit="1", minimum=4, maximum=400, doc="extensions in the table",
                                source="0.01 steps up to 45 %")
    initial_extension: float = param(0.0, unit="1", minimum=-0.2, maximum=0.8,
                                     doc="extension at t = 0 for the lattice's first guess (the actuator's)",
                                     source="actuator at rest")

    def __post_init__(self):
        whole_counts(self, COUNTS)

    @property
    def geometry(self) -> BodyGeometry:
        return BodyGeometry.of(self)


COUNTS = ("n_width", "n_length", "constraint_first", "constraint_count", "table_points")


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

    def __init__(self, name, params=None, environment=None):
        super().__init__(name, params, environment)
        self.curve: BodyCurve | None = None               # given by provide() (the robot's preparer)
        self.equilibrium: LatticeEquilibrium | None = None
        self.hinge_slots: tuple | None = None             # the lattice's runtime stiffness and arm slots

    # -- the statics it is given ---------------------------------------------------------------
    @property
    def fidelity(self) -> Fidelity:
        return FIDELITIES[self.params.fidelity]

    @property
    def prepared(self) -> bool:
        """Whether the statics its fidelity needs have been given (:meth:`provide`)."""
        f = self.fidelity
        return (self.curve is not None or not f.needs_curve) and (self.equilibrium is not None or not f.needs_equilibrium)

    def provide(self, curve: BodyCurve | None = None, equilibrium: LatticeEquilibrium | None = None) -> None:
        """Hand the body its statics: the tabulated ``curve`` (table and sector fidelities) and the
        lattice's ``equilibrium`` at the initial extension (lattice fidelity). The robot application
        solves them (cosim/robot/prepare.py); the assembly applies it through cosim.core.registry.prepare."""
        if curve is not None:
            self.curve = curve
        if equilibrium is not None:
            self.equilibrium = equilibrium

    def require(self, what: str):
        value = getattr(self, what)
        if value is None:
            raise RuntimeError(f"kirigami body {self.name!r}: its statics ({what}) were not given; assemble it "
                               f"(the registry's kirigami_body preparer) or call cosim.robot.prepare.prepare_body")
        return value

    # -- structure -------------------------------------------------------------------------
    @property
    def geometry(self) -> BodyGeometry:
        return self.params.geometry

    @property
    def constraints(self) -> tuple[Constraint, ...]:
        p = self.params
        if p.constraint_side == "none":
            return ()
        return (Constraint(p.constraint_side, int(p.constraint_first), int(p.constraint_count),
                           float(p.constraint_stiffening)),)

    @cached_property
    def lattice(self) -> Lattice:
        return self.geometry.lattice(self.constraints)

    @cached_property
    def layout(self) -> _Layout:
        return self.fidelity.layout(self)

    @property
    def algebraics(self):
        return tuple(Var(name, unit, doc, nom) for name, nom, unit, doc in self.layout.names)

    def check(self):
        p = self.params
        out = [(name, f"{getattr(p, name)!r}: expected a whole number") for name in COUNTS
               if getattr(p, name) != int(getattr(p, name))]
        if out:
            return out
        out += self.lattice.problems() + geometry_problems(p.square_side, p.hinge_thickness, p.hinge_length)
        if p.opening_angle >= math.pi / 2:
            out.append(("opening_angle", "must be below 90 deg (fully open squares)"))
        return out

    # -- equations -------------------------------------------------------------------------
    def equations(self, s):
        return self.fidelity.equations(self, s)

    def elements(self):
        return self.fidelity.elements(self)

    def initial(self):
        return self.fidelity.initial(self)

    def work_outputs(self, s, gain):
        """``bending_gain`` d alpha/d eps and ``strain_load`` = M d alpha/d eps: the ground's bending
        moment M does work M alpha' on a body whose bending follows its extension; its part through
        the extension, M (d alpha/d eps) eps', is a load on the actuator's extension (the rest, the
        modules' strips changing, is the strips' own work)."""
        return {"bending_gain": gain + 0.0 * s.u.extension, "strain_load": s.u.bending_moment * gain}

    def with_modules(self, s, alpha, rate, gain):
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
        """F_body(eps) = K_l a F_bar(eps) [N] from the tabulated statics (``p``: runtime parameters with
        ``c10`` and ``layer_thickness``; ``eps`` a float or an expression)."""
        return self.geometry.force(p, self.require("curve"), eps)

    def lattice_key(self) -> dict:
        """What the normalised statics depend on (the curve's cache key)."""
        p = self.params
        return self.geometry.curve_key(self.constraints, p.table_max_extension, p.table_points)

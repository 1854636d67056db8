r"""Control modules: strips pinned across N_d squares of one edge that limit those squares' opening.

He et al. 2023 ([SM] Figs. S46-S52, docs/facts.md §7): a module is a short kirigami layer pinned over N_d
squares of one side of the robot (8 pins, Fig. S52) carrying rods between which a responsive strip is
stretched. When the strip's rest length falls below the span between its rods (an LCE strip heated by
light or heat contracts) it pulls those squares shut, that edge stays short and the body bends toward
it (docs/design.md §3). One ``control_module`` component is one strip's constraint on one edge.

The partial constraint (docs/design.md §3: lambda_loc where the strip force balances the opening drive,
smooth, not a hard min). The constrained squares open to lambda_loc = 1 + e (e the algebraic
``local_extension``) while the body opens to lambda = 1 + eps. The squares of an edge carry half the
body's axial force (two edges); the constrained ones take it with their own hinges and the strip:

    R(e) = F_r(e) + T(S(e)) - F_r(eps) = 0,
    F_r(e) = F_body(e)/2 - K_c c(-e),               S(e) = (N_d - 1) p0 (1 + e) + s_0,

with F_body the body's own force-extension curve (the same cached statics table as the body's
``table`` fidelity, components/body.py), K_c the stiff resistance of squares pulled shut past their
moulded opening (contact, a C1 ramp zero for e >= 0; Est.), T the strip's tension across the span S (components/materials.py,
``lce_strip.tension``, smooth ramp when taut), p0 the rest pitch a (cos phi0/2 + sin phi0/2) of
components/bending.py and s_0 the rods' offset beyond the end squares' centres. R is increasing in e
(F_r increasing, T increasing in S): one root, e = eps exactly when the strip is slack (T = 0).
The edge is shorter than the free squares by Delta = (N_d - 1)(eps - e) rest pitches (output
``shortening`` -> the body's summed ``shortening_left``/``_right``), and the body's annular sector
gives alpha = (Delta_left - Delta_right)/((N_w - 1) lambda) (components/bending.py), exactly the
supplement's Eq. 20 for a rigid constraint (e = 0).

Rates (the gait needs bending_rate, and IDA's consistent initialisation forbids differentiating an
algebraic variable): from dR/dt = 0 with the strip's exact partial derivatives (``tension_slope``
dT/dS and ``tension_rate`` dT/dt at a fixed span, both lce_strip outputs),

    e' = (F_r'(eps) eps' - T_t) / (F_r'(e) + T_S (N_d - 1) p0),   Delta' = (N_d - 1)(eps' - e').

Its part through the extension, ``shortening_gain`` d Delta/d eps = (N_d - 1)(1 - F_r'(eps)/(F_r'(e) +
T_S (N_d - 1) p0)), lets the body pass the work of the ground's bending moment through its
extension on to the actuator (components/body.py, ``strain_load``); the rest of Delta' (T_t) is the
strip's own work.

Kinds ([SM] Figs. S46-S51; the scene shorthand of cosim/robot/builder.py builds them with their strips,
masks and sensing sites):

* 1 -- one CNT-LCE strip on ``side``: light or heat on that side -> bends toward it (OR).
* 2 -- one pristine-LCE strip (heat, toluene) -> steers *away* from the stimulus. Fig. S47 gives
  the make-up (4 printed beams, 2 rods) and the function, not the mechanism; modelled by its effect
  (Est.): the strip senses on ``side`` and the beams carry its constraint to the opposite edge
  (:func:`constrained_edge`).
* 3 -- two CNT-LCE strips, one per edge at the same squares, their faces turned forward-outward
  (site normals +-45 deg, Est.: 16 beams hold them): the lit side is held short, the robot turns
  until both see the lamp alike -- phototaxis. Two components (one per strip), kind 3 each.
* 6 -- the "mechanical lock": a rigid printed constraint, e = 0 always (no strip, no algebraic).
* 7 -- the polydomain-LCE mask fitted over module 1 (its strip's transmittance from an lce_mask).
* 4, 5 -- a woven strip carrying hydrogel (4, water) or PDMS (5, toluene) ([SM] Figs. S26-S30, S49):
  the filler swells (swelling_strip), the weave shortens (woven_strip, components/materials.py; its
  contraction per unit swelling and stiffness are estimates) and holds the squares: bends toward it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from cosim.core import expr as E
from cosim.core.component import Component, Equations, Input, Row, Var, param
from cosim.core.expr import derivative
from cosim.components.bending import pitch
from cosim.components.body import BodyCurve, BodyGeometry, KirigamiBodyParams, whole_counts
from cosim.components.kirigami import geometry_problems

KINDS = (1, 2, 3, 4, 5, 6, 7)
STRIP_KINDS = (1, 2, 3, 4, 5, 7)
SWELLING_KINDS = {4: ("hydrogel", "water"), 5: ("pdms", "solvent")}
SIDES = ("left", "right")
_CONTACT_WIDTH = 2e-3      # strain over which the squares' contact stiffens (smooth start)
_BODY = {f.name: f for f in fields(KirigamiBodyParams)}
COUNTS = ("first", "squares", "n_width", "n_length")


def contact(x, width=_CONTACT_WIDTH):
    """C1 ramp: 0 for x <= 0, x^2/(2 w) up to w, x - w/2 beyond (the squares closing past their
    moulded opening press on each other)."""
    return E.where(E.le(x, 0.0), 0.0, E.where(E.lt(x, width), 0.5 * x * x / width, x - 0.5 * width))


def constrained_edge(kind: int, side: str) -> str:
    """The edge a module of ``kind`` mounted (and sensing) on ``side`` holds short: its own, except
    module 2, which steers away from its stimulus (module docstring)."""
    if int(kind) == 2:
        return "right" if side == "left" else "left"
    return side


def _body_param(name):
    """A body geometry parameter (:data:`cosim.components.body.GEOMETRY`) with the body's own default,
    unit, bounds and source (the module's squares are the body's: cosim/robot/builder.py copies the
    body's values)."""
    f = _BODY[name]
    m = dict(f.metadata)
    return param(f.default, unit=m["unit"], doc=f"{m['doc']} (the body's; copied by the module shorthand)",
                 source=m["source"], positive=m["positive"], nonnegative=m["nonnegative"],
                 minimum=m["minimum"], maximum=m["maximum"], structural=m["structural"])


@dataclass(frozen=True, kw_only=True)
class ControlModuleParams:
    kind: int = param(1, structural=True, unit="1", choices=KINDS,
                        doc="module kind of [SM] Figs. S46-S51 (1 CNT-LCE, 2 pristine LCE steering away, 3 one of "
                            "the two phototaxis strips, 4 hydrogel, 5 PDMS, 6 rigid lock, 7 masked CNT-LCE)",
                        source="[SM] Figs. S46-S51, docs/facts.md §7")
    side: str = param("left", unit="", choices=SIDES, doc="edge the module is mounted on",
                      source="[SM] Figs. S32-S39")
    first: int = param(5, structural=True, unit="1", minimum=0, doc="first square under the module "
                         "(0 = rearmost column)", source="Est. (centred on the 14 columns)")
    squares: int = param(4, structural=True, unit="1", minimum=2, doc="squares N_d the strip spans",
                           source="docs/facts.md Gaps 2 (rods about 3 pitches apart), Gaps 7")
    anchor_offset: float = param(0.0, unit="m", minimum=-0.02, maximum=0.02,
                                 doc="rods' distance beyond the end squares' centres (span = (N_d - 1) p0 lambda_loc "
                                     "+ offset)", source="Est.: rods through the end squares' centres")
    closing_stiffness: float = param(100.0, unit="N", positive=True,
                                     doc="resistance K_c of squares pulled shut past their moulded opening "
                                         "(per unit strain)",
                                     source="Est.: contact of the squares (1 % closing costs 1 N, against the "
                                            "strip's ~1 N)")
    n_width: int = _body_param("n_width")
    n_length: int = _body_param("n_length")
    square_side: float = _body_param("square_side")
    opening_angle: float = _body_param("opening_angle")
    hinge_thickness: float = _body_param("hinge_thickness")
    hinge_length: float = _body_param("hinge_length")
    layer_thickness: float = _body_param("layer_thickness")
    c10: float = _body_param("c10")

    def __post_init__(self):
        whole_counts(self, COUNTS)

    @property
    def geometry(self) -> BodyGeometry:
        return BodyGeometry.of(self)


class ControlModule(Component):
    """One strip's partial constraint on one edge (module docstring)."""

    type_name = "control_module"
    Params = ControlModuleParams

    def __init__(self, name, params=None, environment=None):
        super().__init__(name, params, environment)
        self.curve: BodyCurve | None = None    # the free squares' force curve, given by provide()

    @property
    def prepared(self) -> bool:
        return self.curve is not None or self.locked

    def provide(self, curve: BodyCurve) -> None:
        """Hand the module its squares' force curve: the free body's of the same geometry (the robot
        application solves it, cosim/robot/prepare.py; the assembly applies it through the registry)."""
        self.curve = curve

    def curve_key(self) -> dict:
        """What its squares' curve depends on: a free body of the module's geometry (the default table)."""
        return self.params.geometry.curve_key(max_extension=_BODY["table_max_extension"].default,
                                              points=_BODY["table_points"].default)

    @property
    def locked(self) -> bool:
        return int(self.params.kind) == 6

    @property
    def algebraics(self):
        if self.locked:
            return ()
        return (Var("local_extension", "1", "extension lambda_loc - 1 of the constrained squares", 0.1),)

    @property
    def inputs(self):
        out = (Input("extension", "1", "the body's extension eps (actuator.extension)", default=0.0),
               Input("extension_rate", "1/s", "its rate (actuator.extension_rate)", default=0.0))
        if not self.locked:
            out += (Input("tension", "N", "the strip's tension across the span (lce_strip/woven_strip.tension)",
                          default=0.0),
                    Input("tension_slope", "N/m", "d tension/d span (the strip's tension_slope)", default=0.0),
                    Input("tension_rate", "N/s", "d tension/dt at a fixed span (the strip's tension_rate)",
                          default=0.0))
        return out

    @property
    def outputs(self):
        out = (Var("shortening", "1", "edge shortening (N_d - 1)(lambda - lambda_loc) in rest pitches "
                   "(-> body.shortening_<edge>)", 0.1),
               Var("shortening_rate", "1/s", "its rate (-> body.shortening_rate_<edge>)", 0.1),
               Var("shortening_gain", "1", "d shortening/d eps at the strip's present state (-> "
                   "body.shortening_gain_<edge>: the work of the ground's bending moment through the extension)",
                   1.0))
        if not self.locked:
            out += (Var("span", "m", "distance between the strip's rods (-> lce_strip.span)", 0.04),
                    Var("constraint", "1", "(eps - e)/eps: 0 free, 1 as a rigid lock", 1.0))
        return out

    def check(self):
        p = self.params
        out = []
        for name in COUNTS:
            v = getattr(p, name)
            if v != int(v):
                out.append((name, f"{v!r}: expected a whole number"))
        out += geometry_problems(p.square_side, p.hinge_thickness, p.hinge_length)
        if not out and p.first + p.squares > p.n_length:
            out.append(("squares", f"{int(p.squares)} squares from square {int(p.first)} run past the body's "
                        f"{int(p.n_length)} columns (expected first + squares <= n_length)"))
        return out

    def held_squares(self) -> tuple[str, int, int]:
        """(edge, first, last) of the squares its strip is pinned across (:func:`constrained_edge`)."""
        p = self.params
        return constrained_edge(p.kind, p.side), int(p.first), int(p.first + p.squares - 1)

    def scene_checks(self, components):
        """Two modules' strips on the same squares of one edge are refused: each module solves its own
        local extension of those squares and the body sums their shortenings, so the squares would be
        held short twice (stacked strips share one extension; that is not modelled)."""
        edge, first, last = self.held_squares()
        for other in components:
            if other is self:
                return []      # each pair is reported once, by the later of the two
            if not isinstance(other, ControlModule) or other.check():
                continue
            o_edge, o_first, o_last = other.held_squares()
            if o_edge == edge and o_first <= last and first <= o_last:
                return [("first", f"squares {first}-{last} of the {edge} edge are already held by "
                                  f"{other.name!r} (squares {o_first}-{o_last}): expected modules on distinct "
                                  f"squares (stacked strips would hold the same squares short twice)")]
        return []

    def rest_pitch(self) -> float:
        q = self.params
        return pitch(q.opening_angle, q.square_side)

    def resistance(self, p, e):
        """F_r(e) = F_body(e)/2 - K_c c(-e): what one edge's squares resist opening to 1 + e with; c the
        C1 contact ramp (0 for e >= 0, so that the free squares' Newton solve never sees it)."""
        if self.curve is None:
            raise RuntimeError(f"control module {self.name!r}: its squares' force curve was not given; assemble "
                               f"it (the registry's control_module preparer) or call cosim.robot.prepare.prepare_module")
        return 0.5 * self.params.geometry.force(p, self.curve, e) - p.closing_stiffness * contact(-e)

    def span_of(self, p, e):
        return (self.params.squares - 1.0) * self.rest_pitch() * (1.0 + e) + p.anchor_offset

    def initial(self):
        return {} if self.locked else {"local_extension": 0.0}

    def equations(self, s):
        p, n = s.p, self.params.squares - 1.0
        eps, eps_rate = s.u.extension, s.u.extension_rate
        if self.locked:
            return Equations(rows=[], outputs={"shortening": n * eps, "shortening_rate": n * eps_rate,
                                               "shortening_gain": n + 0.0 * eps})
        e = s.z.local_extension
        drive = self.resistance(p, eps)
        own = self.resistance(p, e)
        row = Row(own + s.u.tension - drive, 0.01)
        dspan = n * self.rest_pitch()
        stiffness = derivative(own, e) + s.u.tension_slope * dspan
        e_rate = (derivative(drive, eps) * eps_rate - s.u.tension_rate) / stiffness
        gap = eps - e
        return Equations(rows=[row], outputs={
            "shortening": n * gap, "shortening_rate": n * (eps_rate - e_rate),
            "shortening_gain": n * (1.0 - derivative(drive, eps) / stiffness), "span": self.span_of(p, e),
            "constraint": gap / E.where(E.gt(eps, 1e-6), eps, 1e-6)})

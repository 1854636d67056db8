"""Responsive materials of the control modules: LCE and CNT-LCE strips, the polydomain-LCE mask,
and the swelling strips (hydrogel in water, PDMS in toluene).

Sources: [SM] = the supplement of He et al. 2023 (Figs. S14-S30), docs/facts.md §§8-9 and Gaps 8-10;
the calibrated numbers and their sources are tabulated in docs/robot.md "Responsive materials and the
environment". Every equation below is written once, with :mod:`cosim.core.expr` (the functions work on
floats too), and used by the components at the end of the file.

* Lumped film temperature (one temperature per strip: a 1 mm film has a Biot number h t / k of
  about 40 * 0.001 / 0.2 = 0.2, a uniform temperature within a few per cent), per unit of the
  irradiated face area A:
      rho c t dT/dt = eta tau_m E + (h + g) (T_amb - T) [- eps sigma (T^4 - T_amb^4) n_faces]
  i.e. m c dT/dt = eta A I_eff + h A (T_amb - T) (docs/design.md §3) with m = rho A t and I_eff = tau_m E
  (E the irradiance on the module's side, tau_m a mask's transmittance). What bounds the temperature
  (docs/facts.md Gaps 12): radiation from both faces (explicit, the default); natural convection from
  both faces, h = 2 C (dT/H)^(1/4) with C = 1.42 W/(m^(7/4) K^(5/4)) the laminar vertical-plate law for
  air (Holman, Heat Transfer, table of simplified free-convection relations; valid for
  1e4 < Gr Pr < 1e9: about 1.7e4 for a 15 mm film 100 K above the room) and H the film's height,
  dT softened to sqrt(dT^2 + 1 K^2) (h = 25.7 W/(m^2 K) at 100 K, the value Fig. S18 was first fitted
  with); or a fixed h (``heat_transfer``: convection, with linearised radiation if radiation = false);
  and conduction to the body through the strip's two clamped ends, g = 2 k t m tanh(m L/2)/L per
  irradiated area, m = sqrt(h_0/(k t)) (two fins from the mid-point; h_0 = 25 W/(m^2 K), k the film's
  conductivity: g = 3.1 W/(m^2 K) for the 45 x 15 x 1 mm strip; the mask is not clamped, g = 0), the
  body at the local ambient temperature ([SM] Fig. S16: under the lamp the body stays cooler than the
  strips).
  Closed form for constant E, radiation = false and a fixed h: T = T_amb + dT_ss (1 - exp(-t/tau)),
  tau = rho c t / (h + g), dT_ss = eta tau_m E / (h + g).
* Rated temperatures (docs/facts.md Gaps 12, estimates): ``rated_temperature`` 150 degC, the top of the
  range where the films were characterised ([SM] Figs. S19-S22, 145-150 degC), above the
  nematic-isotropic range (Gaps 8: saturated by about 120 degC): beyond it the material law is
  extrapolated; ``degradation_temperature`` 250 degC, below the thermal-decomposition onset of
  thiol-acrylate LCE networks: beyond it a real strip is damaged. Crossing either upward is an event of
  the run's log (``over_rated``, ``degrading``; logged, no mode change) and the finished run warns
  (:meth:`_LumpedFilm.diagnose`): a flag, never an exception.
* Nematic-isotropic transition fraction f(T) = (s(T) - s(T_ref))/(1 - s(T_ref)),
  s(T) = 1/(1 + exp(-(T - T_NI)/w)): 0 at the reference temperature (where the strip's length L is
  measured, [SM] Fig. S15: epsilon = (L - l)/L), 1 far above T_NI, smooth and saturating
  (docs/facts.md Gaps 8: centred at about 80 degC, 30-40 % above about 120 degC).
* Actuation strain epsilon = epsilon_max f_tot, rest length L (1 - epsilon); pristine LCE also
  contracts in toluene ([SM] Fig. S23D: the solvent induces the transition): f_tot = 1 - (1 - f(T))(1 - phi)
  with phi the solvent uptake (first order, below).
* Stiffness falling with temperature: k(T)/k(T_ref) = 1 - (1 - F_hot/F_ref) f(T)/f(T_hot), which is
  F_hot/F_ref at T_hot exactly: the maximum force of a 45x15x1 mm film falls 50 N -> 10 N from 24 to
  145 degC (CNT-LCE, [SM] Fig. S19A) and 60 N -> 10 N from 24 to 150 degC (LCE, Fig. S20A), taken as
  the scale of the modulus (Est.: strength and modulus fall together through the transition).
* Strip tension across a span S (the distance between its rods): F = E(T) A_x ramp(S - L_r)/L_r, the
  strip pulls only when taut, with ramp(x) = (x + sqrt(x^2 + delta^2))/2 (delta = 0.1 mm, smooth);
  E(T) = E_ref k(T)/k(T_ref). Unconnected (S = 0), S = L: a strip clamped at its reference length
  (the blocked force, E A epsilon/(1 - epsilon)).
* First-order uptake (swelling, solvent): d phi/dt = (w - phi)/tau, w the immersion 0..1,
  tau_up while taking up (w > phi) and tau_release while drying out; closed form for a step into a
  region: phi = w (1 - exp(-t/tau_up)). Hydrogel: linear swelling ratio lambda_s, strain
  (lambda_s - 1) phi (docs/facts.md Gaps 10).
* Mask transmittance tau_m(T) = tau_cold + (tau_hot - tau_cold) f(T): opaque (scattering) polydomain
  LCE at room temperature, transparent when isotropic ([SM] Fig. S36; ref. 61 Wang et al. 2017).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from cosim.core import expr as E
from cosim.core.component import Component, Equations, Event, Input, Row, Var, param
from cosim.core.expr import derivative
from cosim.components.ambient import UsesEnvironment

STEFAN_BOLTZMANN = 5.670374419e-8   # W/(m^2 K^4), CODATA 2018 (exact in the 2019 SI)
_TAUT_WIDTH = 1e-4                  # m, the smooth ramp's width (0.1 mm against a 45 mm strip)
_T_NOMINAL = 300.0
_FLUX_NOMINAL = 2e3                 # W/m^2: rho c t dT/dt of a film heating by ~1 K/s
#: W/(m^(7/4) K^(5/4)): h = C (dT/H)^(1/4) a face, laminar free convection of a vertical plate in air
#: (Holman, Heat Transfer, simplified relations for air; docs/facts.md Gaps 12)
NATURAL_CONVECTION = 1.42
_FIN_SURFACE = 25.0                 # W/(m^2 K): both faces' convection at ~100 K, the fins' surface loss


# -- the physics -------------------------------------------------------------------------------

def natural_convection(excess, height, coefficient=NATURAL_CONVECTION, faces: int = 2):
    """Natural-convection coefficient of a vertical film of height H per irradiated area [W/(m^2 K)]:
    n_faces C (sqrt(dT^2 + 1 K^2)/H)^(1/4) (module docstring; smooth through dT = 0)."""
    return faces * coefficient * E.power(E.sqrt(excess * excess + 1.0) / height, 0.25)


def end_conduction(conductivity, thickness, length, surface=_FIN_SURFACE):
    """Conduction to the body through the two clamped ends per irradiated area [W/(m^2 K)]:
    g = 2 k t m tanh(m L/2)/L, m = sqrt(h_0/(k t)) (two fins from the strip's mid-point)."""
    m = E.sqrt(surface / (conductivity * thickness))
    return 2.0 * conductivity * thickness * m * E.tanh(0.5 * m * length) / length


def film_heat_rate(absorptance, irradiance, transmittance, h, ambient, temperature,
                   emissivity=0.0, faces: int = 2):
    """Net heat flux into a lumped film per unit irradiated area [W/m^2] (= rho c t dT/dt):
    eta tau_m E + h (T_amb - T) - eps sigma n_faces (T^4 - T_amb^4) (h: every linear loss, the
    convection and the conduction to the body)."""
    out = absorptance * transmittance * irradiance + h * (ambient - temperature)
    if not (isinstance(emissivity, (int, float)) and emissivity == 0.0):
        out = out - emissivity * STEFAN_BOLTZMANN * faces * (temperature ** 4 - ambient ** 4)
    return out


def _logistic(x):
    return 0.5 * (1.0 + E.tanh(0.5 * x))   # = 1/(1 + exp(-x)), overflow-free


def transition_fraction(temperature, centre, width, reference):
    """Nematic-isotropic fraction f(T) = (s(T) - s(T_ref))/(1 - s(T_ref)), s the logistic of
    (T - T_NI)/w: f(T_ref) = 0, f -> 1 far above T_NI (smooth, monotone)."""
    s0 = _logistic((reference - centre) / width)
    return (_logistic((temperature - centre) / width) - s0) / (1.0 - s0)


def actuation_strain(temperature, max_strain, centre, width, reference, solvent_uptake=0.0):
    """epsilon = epsilon_max (1 - (1 - f(T))(1 - phi)): heat and solvent both drive the transition."""
    f = transition_fraction(temperature, centre, width, reference)
    return max_strain * (1.0 - (1.0 - f) * (1.0 - solvent_uptake))


def stiffness_scale(temperature, hot_ratio, hot_temperature, centre, width, reference):
    """k(T)/k(T_ref) = 1 - (1 - r) f(T)/f(T_hot), r = F_hot/F_ref: 1 at T_ref, r at T_hot."""
    f = transition_fraction(temperature, centre, width, reference)
    f_hot = transition_fraction(hot_temperature, centre, width, reference)
    return 1.0 - (1.0 - hot_ratio) * f / f_hot


def taut(x, width=_TAUT_WIDTH):
    """Smooth ramp (x + sqrt(x^2 + w^2))/2: ~x when taut (x >> w), ~0 when slack."""
    return 0.5 * (x + E.sqrt(x * x + width * width))


def uptake_rate(exposure, uptake, tau_up, tau_release):
    """d phi/dt = (w - phi)/tau, tau_up while w > phi, tau_release while drying."""
    return E.where(E.gt(exposure, uptake), (exposure - uptake) / tau_up, (exposure - uptake) / tau_release)


def mask_transmittance(temperature, cold, hot, centre, width, reference):
    """tau_m = tau_cold + (tau_hot - tau_cold) f(T)."""
    return cold + (hot - cold) * transition_fraction(temperature, centre, width, reference)


# -- calibrated material data (docs/robot.md table) ---------------------------------------------------

@dataclass(frozen=True)
class _Material:
    absorptance: float
    cold_force: float        # N, maximum force of the 45x15x1 mm film at 24 degC
    hot_force: float         # N, ... at hot_temperature
    hot_temperature: float   # K
    solvent: bool            # contracts in toluene


LCE_MATERIALS = {
    # CNT-LCE: strongly absorbing (the strips run hotter than the body under light, [SM] Fig. S16)
    "cnt_lce": _Material(0.9, 50.0, 10.0, 418.15, False),
    # pristine LCE: pale, weakly absorbing; contracts in toluene ([SM] Fig. S23D)
    "lce": _Material(0.15, 60.0, 10.0, 423.15, True),
}
SWELLING_MATERIALS = {   # material -> (liquid, tau_up [s], linear swelling ratio)
    "hydrogel": ("water", 40 * 60.0, 1.2),
    "pdms": ("solvent", 4 * 60.0, 1.3),
}


@dataclass(frozen=True, kw_only=True)
class FilmParams:
    """The lumped film's thermal and transition parameters (shared by strips and the mask)."""

    thickness: float = param(1e-3, unit="m", positive=True, doc="film thickness t",
                             source="[SM] Figs. S19-S20 (45 x 15 x 1 mm test films)")
    density: float = param(1100.0, unit="kg/m^3", positive=True, doc="film density rho",
                           source="docs/facts.md Gaps 8 (Est., LCE elastomers 1000-1200)")
    heat_capacity: float = param(1500.0, unit="J/(kg*K)", positive=True, doc="specific heat c",
                                 source="docs/facts.md Gaps 8 (Est.)")
    heat_transfer: float | None = param(None, unit="W/(m^2*K)", positive=True,
                                        doc="fixed heat-transfer coefficient h of both faces per irradiated area: "
                                            "convection (with radiation = true), or convection and linearised "
                                            "radiation; default: natural convection from the film's height",
                                        source="docs/facts.md Gaps 12 (natural convection 2 x 1.42 (dT/H)^(1/4) = "
                                               "25.7 W/(m^2 K) at 100 K; the linear law fits Fig. S18 with 40)")
    height: float = param(0.015, unit="m", positive=True, doc="vertical extent H of the film (natural convection)",
                          source="Est.: the 15 mm test films ([SM] Figs. S19-S20) standing on edge, faces horizontal")
    rated_temperature: float = param(423.15, unit="K", positive=True,
                                     doc="highest temperature of the material law (an event and a warning above)",
                                     source="Est. docs/facts.md Gaps 12: [SM] Figs. S19-S22 characterise the films "
                                            "to 145-150 degC, above the nematic-isotropic range")
    degradation_temperature: float = param(523.15, unit="K", positive=True,
                                           doc="temperature above which the film degrades (an event and a warning)",
                                           source="Est. (L) docs/facts.md Gaps 12: thiol-acrylate LCE networks "
                                                  "decompose from about 300 degC; 250 degC with a margin")
    absorptance: float | None = param(None, unit="1", minimum=0.0, maximum=1.0,
                                      doc="absorptance eta of the irradiated face (default: the material's)",
                                      source="CNT-LCE 0.9, pristine/polydomain LCE 0.15 (Est.; docs/robot.md)")
    radiation: bool = param(True, unit="", doc="explicit radiation eps sigma n (T^4 - T_amb^4) from both faces "
                            "(structural); off, the linear law: give h as convection plus linearised radiation "
                            "(40 W/(m^2 K) fits Fig. S18 as well)",
                            source="docs/design.md §3 (radiation optional); on by default: it bounds a film under a "
                                   "near lamp (200 mm) where the linear law runs 60 K hotter")
    emissivity: float = param(0.9, unit="1", minimum=0.0, maximum=1.0, doc="emissivity (used with radiation = true)",
                              source="Lit. (L): polymers and CNT composites 0.85-0.95")
    initial_temperature: float | None = param(None, unit="K", positive=True,
                                              doc="film temperature at t = 0 (default: the environment's)",
                                              source="in equilibrium with the room")
    transition_temperature: float = param(353.15, unit="K", positive=True, doc="nematic-isotropic centre T_NI",
                                          source="docs/facts.md Gaps 8 (Lit./Est. ~80 degC, RM257/thiol LCE)")
    transition_width: float = param(16.0, unit="K", minimum=0.5, maximum=200.0, doc="width w of the transition",
                                    source="calibrated to [SM] Fig. S18 (steady strain ~100 s after light on); "
                                           "f(120 degC) = 0.92 (Gaps 8: saturating above ~120 degC)")
    reference_temperature: float | None = param(None, unit="K", positive=True,
                                                doc="temperature at which the rest length is measured (strain 0; "
                                                    "default: the environment's)",
                                                source="[SM] Fig. S15 definition of the strain")


class _LumpedFilm(UsesEnvironment, Component):
    """A film with one temperature: the state ``temperature`` and its heat balance."""

    environment_defaults = {"initial_temperature": "temperature", "reference_temperature": "temperature"}

    def _thermal_inputs(self):
        return (Input("irradiance", "W/m^2", "irradiance on the film's face (stimuli.irradiance_k; summed)",
                      summed=True, default=0.0),
                Input("ambient_temperature", "K", "local ambient temperature (stimuli.temperature_k)",
                      default=293.15, env_default="temperature"))

    events = (Event("over_rated", +1), Event("degrading", +1))

    def _conduction(self, p):
        """Conduction to the body per irradiated area (a clamped strip's ends; none for a film that is not)."""
        return 0.0

    def _heat_flux(self, s, transmittance):
        p = s.p
        emissivity = p.emissivity if self.params.radiation else 0.0   # structural: the radiation term or not
        excess = s.x.temperature - s.u.ambient_temperature
        # structural too: a fixed coefficient, or natural convection from the film's height
        h = natural_convection(excess, p.height) if self.params.heat_transfer is None else p.heat_transfer
        return film_heat_rate(p.absorptance, s.u.irradiance, transmittance, h + self._conduction(p),
                              s.u.ambient_temperature, s.x.temperature, emissivity)

    def rating_events(self, s) -> dict:
        """The roots of the rated and degradation temperatures (logged events, no mode change)."""
        return {"over_rated": s.x.temperature - s.p.rated_temperature,
                "degrading": s.x.temperature - s.p.degradation_temperature}

    def diagnose(self, time, values):
        """A film that passed its rated or its degradation temperature (module docstring): when it first
        did, how hot it got and for how long it stayed above."""
        p, temperature = self.params, np.asarray(values["temperature"], dtype=float)
        out = []
        for limit, what in ((p.rated_temperature, "its rated temperature (the top of the tested range: "
                             "the material law is extrapolated beyond)"),
                            (p.degradation_temperature, "its estimated degradation temperature (a real film "
                             "would be damaged)")):
            above = temperature > limit
            if above.any():
                dt = np.diff(time, append=time[-1])
                out.append(f"temperature {temperature.max() - 273.15:.0f} degC at t = "
                           f"{time[int(np.argmax(temperature))]:.1f} s passed {what}, {limit - 273.15:g} degC, "
                           f"first at t = {time[int(np.argmax(above))]:.1f} s, for {float(dt[above].sum()):.1f} s in all")
        return out

    def heat_row(self, s, transmittance=1.0) -> Row:
        p = s.p
        return Row(p.density * p.heat_capacity * p.thickness * s.dx.temperature - self._heat_flux(s, transmittance),
                   _FLUX_NOMINAL)

    def temperature_rate(self, s, transmittance=1.0):
        """dT/dt from the heat balance's right-hand side (not the state's y'), for rates that other
        components' algebraic rows read: a y' would put IDA's cj into their rows of the iteration matrix
        (measured: it made the phototaxis robot's matrix so ill-conditioned at small steps that its
        Newton iteration stalled at 0.05 of the tolerance, x 20 the convergence test allows)."""
        p = s.p
        return self._heat_flux(s, transmittance) / (p.density * p.heat_capacity * p.thickness)

    def transition(self, s):
        p = s.p
        return transition_fraction(s.x.temperature, p.transition_temperature, p.transition_width,
                                   p.reference_temperature)

    def initial(self):
        return {"temperature": self.params.initial_temperature}

    def check(self):
        p, out = self.params, []
        if p.reference_temperature is not None and p.transition_temperature <= p.reference_temperature:
            out.append(("transition_temperature", f"{p.transition_temperature:g} K must lie above the reference "
                        f"temperature {p.reference_temperature:g} K (the strip is nematic at room temperature)"))
        if p.degradation_temperature < p.rated_temperature:
            out.append(("degradation_temperature", f"{p.degradation_temperature:g} K lies below the rated "
                        f"temperature {p.rated_temperature:g} K (expected the material to be rated below where "
                        f"it degrades)"))
        return out


@dataclass(frozen=True, kw_only=True)
class LceStripParams(FilmParams):
    """Parameters of an LCE or CNT-LCE strip."""

    material: str = param("cnt_lce", unit="", choices=tuple(LCE_MATERIALS),
                          doc="cnt_lce (light and heat, modules 1 and 3) or lce (pristine: heat and toluene, "
                              "module 2)", source="[SM] Figs. S14, S46-S48")
    length: float = param(0.045, unit="m", positive=True, doc="strip length L at the reference temperature",
                          source="[SM] Figs. S21, S23 (45 mm chosen)")
    width: float = param(0.015, unit="m", positive=True, doc="strip width", source="[SM] Figs. S19-S20 (test films)")
    max_strain: float = param(0.35, unit="1", positive=True, maximum=0.9, doc="saturated actuation strain epsilon_max",
                              source="docs/facts.md Gaps 8 (30-40 %); below 1 - 35/55 = 0.36 so that a 55 mm strip "
                                     "can stay slack where 35 mm is taut ([SM] Fig. S21)")
    modulus: float = param(3e6, unit="Pa", positive=True, doc="Young's modulus at the reference temperature",
                           source="Est. (L): 50 N / 15 mm^2 = 3.3 MPa strength at ~100 % stretch, [SM] Fig. S19")
    hot_force_ratio: float | None = param(None, unit="1", positive=True, maximum=1.0,
                                          doc="stiffness at hot_temperature relative to the reference "
                                              "(default: the material's)",
                                          source="[SM] Fig. S19A 10/50 (CNT-LCE), Fig. S20A 10/60 (LCE)")
    hot_temperature: float | None = param(None, unit="K", positive=True,
                                          doc="temperature of the hot stiffness point (default: the material's)",
                                          source="[SM] Figs. S19A (145 degC), S20A (150 degC)")
    conductivity: float = param(0.2, unit="W/(m*K)", positive=True,
                                doc="thermal conductivity k of the film (conduction to the body through its ends)",
                                source="Lit. (L): elastomers 0.15-0.25 W/(m K); a few per cent of CNT adds little")
    solvent_time_constant: float = param(120.0, unit="s", positive=True,
                                         doc="first-order toluene uptake of pristine LCE (tau_up = tau_release)",
                                         source="Est. (L): a 1 mm film, diffusion time t^2/D with D ~ 1e-8 m^2/s")


class LceStrip(_LumpedFilm):
    """An LCE or CNT-LCE strip (module docstring: heat balance, transition, strain, stiffness, tension).

    States: ``temperature`` (and ``solvent_uptake`` for pristine LCE). Outputs: ``actuation_strain``,
    ``rest_length`` L (1 - epsilon), ``stiffness_scale`` k(T)/k(T_ref), ``max_force`` (the film's
    maximum-force scale, N), ``stiffness`` E(T) A_x / L_r [N/m] and ``tension`` across the ``span`` input."""

    type_name = "lce_strip"
    Params = LceStripParams

    def __init__(self, name, params=None, environment=None):
        super().__init__(name, params, environment)
        self.material = LCE_MATERIALS.get(self.params.material)
        if self.material is not None:
            m, p = self.material, self.params
            self.params = dataclasses.replace(p, **{k: v for k, v in (
                ("absorptance", m.absorptance), ("hot_force_ratio", m.hot_force / m.cold_force),
                ("hot_temperature", m.hot_temperature)) if getattr(p, k) is None})

    @property
    def states(self):
        out = (Var("temperature", "K", "strip temperature", _T_NOMINAL),)
        if self.material is not None and self.material.solvent:
            out += (Var("solvent_uptake", "1", "toluene uptake phi (0..1)", 1.0),)
        return out

    @property
    def inputs(self):
        out = self._thermal_inputs() + (
            Input("transmittance", "1", "transmittance of a mask over the strip (lce_mask.transmittance)",
                  default=1.0),
            Input("span", "m", "distance between the strip's anchors (0 or unconnected: clamped at its "
                               "reference length, the tension is then the blocked force)", default=0.0))
        if self.material is not None and self.material.solvent:
            out += (Input("solvent", "1", "immersion in toluene (stimuli.solvent_k)", default=0.0),)
        return out

    outputs = (Var("actuation_strain", "1", "actuation strain epsilon = (L - l)/L", 0.1),
               Var("rest_length", "m", "rest length L (1 - epsilon)", 0.04),
               Var("stiffness_scale", "1", "stiffness relative to the reference temperature", 1.0),
               Var("max_force", "N", "maximum-force scale of the 45x15x1 mm film at this temperature", 10.0),
               Var("stiffness", "N/m", "axial stiffness E(T) A / L_r", 1e3),
               Var("tension", "N", "tension across the span (0 when slack)", 1.0),
               Var("tension_slope", "N/m", "d tension/d span at the present temperature (a module's balance)", 1e3),
               Var("tension_rate", "N/s", "d tension/dt at a fixed span (temperature and uptake changing)", 0.1))

    def _conduction(self, p):
        return end_conduction(p.conductivity, p.thickness, p.length)

    def check(self):
        if self.material is None:
            return [("material", f"{self.params.material!r}: expected one of {', '.join(map(repr, LCE_MATERIALS))}")]
        out = super().check()
        p = self.params
        if p.hot_temperature is not None and p.reference_temperature is not None \
                and p.hot_temperature <= p.reference_temperature:
            out.append(("hot_temperature", f"{p.hot_temperature:g} K must lie above the reference temperature "
                        f"{p.reference_temperature:g} K"))
        return out

    def initial(self):
        out = super().initial()
        if self.material.solvent:
            out["solvent_uptake"] = 0.0
        return out

    def equations(self, s):
        p = s.p
        rows = [self.heat_row(s, s.u.transmittance)]
        uptake = uptake_now = 0.0
        if self.material.solvent:
            uptake = s.x.solvent_uptake
            uptake_now = uptake_rate(s.u.solvent, uptake, p.solvent_time_constant, p.solvent_time_constant)
            rows.append(Row(s.dx.solvent_uptake - uptake_now, 1e-2))
        strain = actuation_strain(s.x.temperature, p.max_strain, p.transition_temperature, p.transition_width,
                                  p.reference_temperature, uptake)
        scale = stiffness_scale(s.x.temperature, p.hot_force_ratio, p.hot_temperature, p.transition_temperature,
                                p.transition_width, p.reference_temperature)
        rest = p.length * (1.0 - strain)
        stiffness = p.modulus * scale * p.width * p.thickness / rest
        span = E.where(E.gt(s.u.span, 0.0), s.u.span, p.length)
        tension = stiffness * taut(span - rest)
        # exact partial derivatives (a control module's algebraic balance needs its rate without
        # differentiating an algebraic variable): d/d span, and d/dt at a fixed span
        slope = E.where(E.gt(s.u.span, 0.0), derivative(tension, s.u.span), 0.0)
        # the states' rates from their right-hand sides (temperature_rate)
        rate = derivative(tension, s.x.temperature) * self.temperature_rate(s, s.u.transmittance)
        if self.material.solvent:
            rate = rate + derivative(tension, uptake) * uptake_now
        return Equations(rows=rows, events=self.rating_events(s), outputs={
            "actuation_strain": strain, "rest_length": rest, "stiffness_scale": scale,
            "max_force": self.material.cold_force * scale, "stiffness": stiffness,
            "tension": tension, "tension_slope": slope, "tension_rate": rate})


@dataclass(frozen=True, kw_only=True)
class MaskParams(FilmParams):
    """Parameters of the polydomain-LCE mask (module 7)."""

    absorptance: float = param(0.05, unit="1", minimum=0.0, maximum=1.0, doc="absorptance of the mask",
                               source="Est.: a scattering (white) polydomain film absorbs little; low enough that "
                                      "light alone leaves it opaque at 200 mm ([SM] Fig. S35: light only -> straight)")
    transmittance_cold: float = param(0.05, unit="1", minimum=0.0, maximum=1.0,
                                      doc="transmittance when opaque (nematic)",
                                      source="Est. ([SM] Fig. S36: opaque at room temperature)")
    transmittance_hot: float = param(0.9, unit="1", minimum=0.0, maximum=1.0,
                                     doc="transmittance when clear (isotropic)",
                                     source="Est. ([SM] Fig. S36: transparent when hot)")


class LceMask(_LumpedFilm):
    """The polydomain-LCE mask (module 7): a lumped film whose transmittance rises through the
    transition; its ``transmittance`` output feeds the ``transmittance`` input of the strip beneath."""

    type_name = "lce_mask"
    Params = MaskParams
    states = (Var("temperature", "K", "mask temperature", _T_NOMINAL),)
    outputs = (Var("transmittance", "1", "fraction of the light passed to the strip beneath", 1.0),)

    @property
    def inputs(self):
        return self._thermal_inputs()

    def check(self):
        out = super().check()
        if self.params.transmittance_hot < self.params.transmittance_cold:
            out.append(("transmittance_hot", f"{self.params.transmittance_hot:g} is below transmittance_cold = "
                        f"{self.params.transmittance_cold:g} (the mask clears when hot)"))
        return out

    def equations(self, s):
        p = s.p
        return Equations(rows=[self.heat_row(s)], events=self.rating_events(s), outputs={"transmittance": mask_transmittance(
            s.x.temperature, p.transmittance_cold, p.transmittance_hot, p.transition_temperature,
            p.transition_width, p.reference_temperature)})


@dataclass(frozen=True, kw_only=True)
class SwellingParams:
    """Parameters of a swelling strip (hydrogel or PDMS)."""

    material: str = param("hydrogel", unit="", choices=tuple(SWELLING_MATERIALS),
                          doc="hydrogel (swells in water, module 4) or pdms (in toluene, module 5)",
                          source="[SM] Figs. S26-S28, S49")
    length: float = param(0.045, unit="m", positive=True, doc="dry strip length", source="as the LCE strips (Est.)")
    time_constant: float | None = param(None, unit="s", positive=True, doc="first-order uptake time constant tau_up",
                                        source="docs/facts.md Gaps 10: hydrogel 30-60 min (40), PDMS in toluene 3-5 min (4)")
    release_time_constant: float | None = param(None, unit="s", positive=True,
                                                doc="drying time constant (default: tau_up)", source="Est.")
    swelling_ratio: float | None = param(None, unit="1", minimum=1.0, maximum=5.0,
                                         doc="linear swelling ratio at saturation",
                                         source="docs/facts.md Gaps 10: PDMS in toluene ~1.3 (Lit.); hydrogel 1.2 (Est., L)")
    initial_uptake: float = param(0.0, unit="1", minimum=0.0, maximum=1.0,
                                  doc="uptake phi at t = 0 (1: soaked before the run, as [SM] Fig. S27's 2 h in water)",
                                  source="[SM] Figs. S27-S28 (soaked, then attached)")


class SwellingStrip(Component):
    """A strip that swells in a liquid: first-order uptake phi of its liquid (water for hydrogel,
    toluene for PDMS), linear swelling strain (lambda_s - 1) phi. Connect ``exposure`` to
    stimuli.water_k (hydrogel) or stimuli.solvent_k (PDMS)."""

    type_name = "swelling_strip"
    Params = SwellingParams
    states = (Var("uptake", "1", "liquid uptake phi (0 dry .. 1 saturated)", 1.0),)
    outputs = (Var("swelling_strain", "1", "linear swelling strain (lambda_s - 1) phi", 0.1),
               Var("swollen_length", "m", "strip length L (1 + strain)", 0.05),
               Var("swelling_strain_rate", "1/s", "d swelling_strain/dt", 1e-3))

    def __init__(self, name, params=None, environment=None):
        super().__init__(name, params, environment)
        spec = SWELLING_MATERIALS.get(self.params.material)
        if spec is not None:
            liquid, tau, ratio = spec
            p = self.params
            self.liquid = liquid
            self.params = dataclasses.replace(p, time_constant=p.time_constant or tau,
                                              release_time_constant=p.release_time_constant or p.time_constant or tau,
                                              swelling_ratio=p.swelling_ratio or ratio)

    @property
    def inputs(self):
        return (Input("exposure", "1", f"immersion in {getattr(self, 'liquid', 'the liquid')} "
                      f"(stimuli.{getattr(self, 'liquid', 'water')}_k)", default=0.0),)

    def initial(self):
        return {"uptake": float(self.params.initial_uptake)}

    def equations(self, s):
        p = s.p
        phi = s.x.uptake
        strain = (p.swelling_ratio - 1.0) * phi
        rate = uptake_rate(s.u.exposure, phi, p.time_constant, p.release_time_constant)
        # the strain's rate from the right-hand side, not y' (_LumpedFilm.temperature_rate)
        return Equations(rows=[Row(s.dx.uptake - rate, 1e-3)],
                         outputs={"swelling_strain": strain, "swollen_length": p.length * (1.0 + strain),
                                  "swelling_strain_rate": (p.swelling_ratio - 1.0) * rate})


@dataclass(frozen=True, kw_only=True)
class WovenStripParams:
    """Parameters of a woven strip carrying a swelling material (modules 4 and 5)."""

    length: float = param(0.045, unit="m", positive=True, doc="strip length L between its rods, dry",
                          source="as the LCE strips (Est.; [SM] Fig. S49 gives no length)")
    contraction: float = param(1.0, unit="1", minimum=0.0, maximum=3.0,
                               doc="axial contraction of the weave per unit linear swelling strain of its filler",
                               source="Est.: a braid shortens as its filler swells ([SM] Figs. S26-S30: swelling "
                                      "tensions the strip)")
    stiffness: float = param(1000.0, unit="N/m", positive=True, doc="axial stiffness of the taut strip",
                             source="Est.: as the CNT-LCE strip at room temperature (E A/L = 3 MPa 15 mm^2/45 mm)")


class WovenStrip(Component):
    """A woven strip tensioned by the swelling of the material it carries (modules 4 and 5, [SM] Figs.
    S26-S30, S49): rest length L_r = L (1 - kappa s) with s the filler's linear swelling strain
    (``swelling_strip.swelling_strain``), tension F = k ramp(S - L_r) across the span S (the same smooth
    ramp as the LCE strip), and its exact partial derivatives for a module's balance (``tension_slope``
    dF/dS, ``tension_rate`` dF/dt at a fixed span)."""

    type_name = "woven_strip"
    Params = WovenStripParams
    inputs = (Input("swelling_strain", "1", "linear swelling strain of the filler (swelling_strip.swelling_strain)",
                    default=0.0),
              Input("swelling_strain_rate", "1/s", "its rate (swelling_strip.swelling_strain_rate)", default=0.0),
              Input("span", "m", "distance between the strip's rods (control_module.span; 0: clamped at L)",
                    default=0.0))
    outputs = (Var("rest_length", "m", "rest length L (1 - kappa s)", 0.04),
               Var("tension", "N", "tension across the span (0 when slack)", 1.0),
               Var("tension_slope", "N/m", "d tension/d span", 1e3),
               Var("tension_rate", "N/s", "d tension/dt at a fixed span", 0.1))

    def equations(self, s):
        p = s.p
        rest = p.length * (1.0 - p.contraction * s.u.swelling_strain)
        span = E.where(E.gt(s.u.span, 0.0), s.u.span, p.length)
        tension = p.stiffness * taut(span - rest)
        slope = E.where(E.gt(s.u.span, 0.0), derivative(tension, s.u.span), 0.0)
        rate = derivative(tension, s.u.swelling_strain) * s.u.swelling_strain_rate
        return Equations(rows=[], outputs={"rest_length": rest, "tension": tension, "tension_slope": slope,
                                           "tension_rate": rate})

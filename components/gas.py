"""Air as an ideal gas and the ISO 6358 flow law: constants and pure functions.

Every function accepts floats or :mod:`cosim.core.expr` expressions (parameters may be runtime
symbols: nothing here branches in Python on a parameter's value).
"""

from __future__ import annotations

from cosim.core.expr import eq, sqrt, where

GAS_CONSTANT_AIR = 287.05      # J/(kg K), dry air (docs/design.md §3)
HEAT_CAPACITY_RATIO_AIR = 1.4  # -, dry air near room temperature (calorically perfect gas)
CV_AIR = GAS_CONSTANT_AIR / (HEAT_CAPACITY_RATIO_AIR - 1.0)   # J/(kg K), c_v = R/(gamma - 1) = 717.625
CP_AIR = HEAT_CAPACITY_RATIO_AIR * CV_AIR                     # J/(kg K), c_p = gamma c_v = 1004.675
T_REFERENCE = 293.15           # K, ISO 8778 standard reference atmosphere (20 degC)
RHO_REFERENCE = 1.185          # kg/m^3, air density at ISO 8778 reference (20 degC, 100 kPa, 65 % RH)
P_ATMOSPHERE = 101325.0        # Pa, standard atmosphere


def iso6358_flow_function(ratio, critical_ratio, laminar_ratio):
    r"""ISO 6358-1 flow function phi(r) of the downstream/upstream pressure ratio r in [0, 1].

    .. math:: \phi = 1 \; (r \le b), \quad \phi = \sqrt{1 - ((r - b)/(1 - b))^2} \; (b < r \le r_l),
              \quad \phi = \phi(r_l)\,(1 - r)/(1 - r_l) \; (r > r_l)

    The linear ("laminar") branch above ``laminar_ratio`` (about 0.999) makes the flow
    Lipschitz at zero pressure drop (the elliptic law has an infinite slope at r = 1) and
    continuous in value and slope through flow reversal. ISO 6358-1:1989; docs/performance.md §1.
    """
    b, rl = critical_ratio, laminar_ratio
    phi_l = sqrt(1.0 - ((rl - b) / (1.0 - b)) ** 2)
    subsonic = sqrt(1.0 - ((ratio - b) / (1.0 - b)) ** 2)
    laminar = phi_l * (1.0 - ratio) / (1.0 - rl)
    return where(ratio <= b, 1.0, where(ratio <= rl, subsonic, laminar))


def iso6358_mass_flow(p_up, p_down, conductance, critical_ratio, laminar_ratio=0.999,
                      temperature_up=T_REFERENCE):
    r"""Forward mass flow [kg/s] through a restriction of sonic conductance C [m^3/(s Pa)].

    .. math:: \dot m = C \rho_0 p_{up} \sqrt{T_0 / T_{up}}\; \phi(p_{down}/p_{up})

    with rho_0 = 1.185 kg/m^3 at T_0 = 293.15 K (ISO 6358-1; ISO 8778 reference atmosphere) and
    T_up the temperature of the gas upstream. Requires p_up >= p_down > 0 [Pa, absolute];
    :func:`orifice_mass_flow` handles either direction.
    """
    phi = iso6358_flow_function(p_down / p_up, critical_ratio, laminar_ratio)
    return conductance * RHO_REFERENCE * p_up * sqrt(T_REFERENCE / temperature_up) * phi


def orifice_mass_flow(p_a, p_b, conductance, critical_ratio, laminar_ratio=0.999,
                      temperature_a=T_REFERENCE, temperature_b=None):
    """Signed mass flow from a to b [kg/s] (ISO 6358, flow reversal by symmetry).

    The upstream side is chosen by the flow direction: for p_a >= p_b the law takes the
    temperature of side a, otherwise that of side b (``temperature_b`` defaults to
    ``temperature_a``)."""
    temperature_b = temperature_a if temperature_b is None else temperature_b
    forward = iso6358_mass_flow(p_a, p_b, conductance, critical_ratio, laminar_ratio, temperature_a)
    backward = iso6358_mass_flow(p_b, p_a, conductance, critical_ratio, laminar_ratio, temperature_b)
    return where(p_a >= p_b, forward, -backward)


def enthalpy_flow(mass_flow, p_a, p_b, temperature_a, temperature_b):
    r"""Enthalpy flow [W] carried from a to b by ``mass_flow`` (signed, a to b).

    .. math:: \dot H = c_p\, T_{up}\, \dot m, \qquad T_{up} = T_a \;(p_a \ge p_b), \; T_b \text{ otherwise}

    Air carries the specific enthalpy of its upstream node (an adiabatic restriction conserves
    total enthalpy: Moran & Shapiro, *Fundamentals of Engineering Thermodynamics*, throttling
    process; the upstream choice is the one of the mass flow above)."""
    return CP_AIR * where(p_a >= p_b, temperature_a, temperature_b) * mass_flow


def polytropic_density(pressure, polytropic_index, reference_pressure=P_ATMOSPHERE,
                       temperature=T_REFERENCE):
    r"""Gas density [kg/m^3] on the polytropic p/rho^n = const through (p_ref, T_ref).

    .. math:: \rho = \frac{p_{ref}}{R T_{ref}} \left(\frac{p}{p_{ref}}\right)^{1/n}

    n = 1 is isothermal (rho = p/(R T_ref), taken as that exact expression by a runtime
    ``where``, so the default keeps the ideal-gas arithmetic and needs no pow); n = gamma = 1.4
    is isentropic. Mass conservation then gives V dp/dt + n p dV/dt = n R T m_dot_net
    (docs/design.md §3) without an energy state. ``polytropic_index`` may be a runtime symbol.
    """
    isothermal = pressure / (GAS_CONSTANT_AIR * temperature)
    rho_ref = reference_pressure / (GAS_CONSTANT_AIR * temperature)
    general = rho_ref * (pressure / reference_pressure) ** (1.0 / polytropic_index)
    return where(eq(polytropic_index, 1.0), isothermal, general)


def polytropic_temperature(pressure, polytropic_index, reference_pressure=P_ATMOSPHERE,
                           temperature=T_REFERENCE):
    """Gas temperature [K] on the same polytropic: T = T_ref (p/p_ref)^((n-1)/n) (T_ref at n = 1)."""
    general = temperature * (pressure / reference_pressure) ** ((polytropic_index - 1.0) / polytropic_index)
    return where(eq(polytropic_index, 1.0), temperature, general)

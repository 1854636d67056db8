"""Small scenes for the verification tests, as TOML text (values in SI)."""

from __future__ import annotations


def _component(name: str, type_name: str, **params) -> str:
    def fmt(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return repr(float(v))
    body = ", ".join(f"{k} = {fmt(v)}" for k, v in params.items())
    return f'[components.{name}]\ntype = "{type_name}"\nparams = {{ {body} }}\n'


def _connections(pairs) -> str:
    return "".join(f'[[connections]]\nfrom = "{a}"\nto = "{b}"\n\n' for a, b in pairs)


def _head(name: str, duration: float, interval: float, rtol: float, backend: str, extra_solver: str = "") -> str:
    return (f'[meta]\nname = "{name}"\n\n[solver]\nrtol = {rtol!r}\nbackend = "{backend}"\n{extra_solver}\n'
            f'[experiment]\nduration = {duration!r}\noutput_interval = {interval!r}\n\n')


def filling(*, supply_gauge, conductance, volume, critical_ratio=0.4, duration=1.0, interval=0.01,
            rtol=1e-8, backend="native", initial_pressure=101325.0) -> str:
    """Regulated source -> ISO 6358 orifice -> rigid chamber."""
    return (_head("filling", duration, interval, rtol, backend)
            + _component("supply", "pressure_source", gauge_pressure=supply_gauge)
            + _component("inlet", "orifice", conductance=conductance, critical_ratio=critical_ratio)
            + _component("tank", "chamber", volume=volume, initial_pressure=initial_pressure)
            + _connections([("supply.pressure", "inlet.p_a"), ("tank.pressure", "inlet.p_b"),
                            ("inlet.mass_flow", "tank.mass_flow_in"), ("inlet.mass_flow", "supply.mass_flow_out")]))


def venting(*, initial_pressure, conductance, volume, critical_ratio=0.4, duration=1.0, interval=0.01,
            rtol=1e-8, backend="native") -> str:
    """Rigid chamber -> ISO 6358 orifice -> atmosphere."""
    return (_head("venting", duration, interval, rtol, backend)
            + _component("tank", "chamber", volume=volume, initial_pressure=initial_pressure)
            + _component("vent", "orifice", conductance=conductance, critical_ratio=critical_ratio)
            + _component("atmosphere", "atmosphere")
            + _connections([("tank.pressure", "vent.p_a"), ("atmosphere.pressure", "vent.p_b"),
                            ("vent.mass_flow", "tank.mass_flow_out"), ("vent.mass_flow", "atmosphere.mass_flow_in")]))


def rigid_oscillator(*, supply_gauge=40e3, inlet=4.5e-11, vent=2e-10, volume=10e-6, snap=25e3, reset=12e3,
                     fidelity="switch", duration=10.0, interval=0.05, rtol=1e-8, backend="native",
                     extra_solver="", valve_extra=None) -> str:
    """Source -> orifice -> rigid chamber, vented by the bistable valve to atmosphere."""
    return (_head("rigid_oscillator", duration, interval, rtol, backend, extra_solver)
            + _component("supply", "pressure_source", gauge_pressure=supply_gauge)
            + _component("inlet", "orifice", conductance=inlet)
            + _component("tank", "chamber", volume=volume)
            + _component("valve", "bistable_valve", snap_pressure=snap, reset_pressure=reset,
                         open_conductance=vent, fidelity=fidelity, **(valve_extra or {}))
            + _component("atmosphere", "atmosphere")
            + _connections([("supply.pressure", "inlet.p_a"), ("tank.pressure", "inlet.p_b"),
                            ("inlet.mass_flow", "tank.mass_flow_in"), ("inlet.mass_flow", "supply.mass_flow_out"),
                            ("tank.pressure", "valve.p_in"), ("atmosphere.pressure", "valve.p_out"),
                            ("valve.mass_flow", "tank.mass_flow_out"), ("valve.mass_flow", "atmosphere.mass_flow_in")]))


def valve_on_ramp(*, ramp_time, peak=30e3, snap=25e3, reset=12e3, fidelity="switch", rtol=1e-8,
                  backend="native", interval=None) -> str:
    """The valve sensing a prescribed pressure that ramps 0 -> peak -> 0 (no chamber)."""
    times = [0.0, ramp_time, 2 * ramp_time]
    return (_head("valve_ramp", 2 * ramp_time, interval or ramp_time / 200, rtol, backend)
            + _component("source", "prescribed_pressure", times=times, gauge_pressures=[0.0, peak, 0.0])
            + _component("valve", "bistable_valve", snap_pressure=snap, reset_pressure=reset, fidelity=fidelity)
            + _component("atmosphere", "atmosphere")
            + _connections([("source.pressure", "valve.p_in"), ("atmosphere.pressure", "valve.p_out"),
                            ("valve.mass_flow", "source.mass_flow_out"), ("valve.mass_flow", "atmosphere.mass_flow_in")]))

"""The actuator's pressure-extension curve: the HGO tube of [SM] Fig. S6A alone, and with the body.

A prescribed pressure ramps slowly (0 -> 25 kPa in 20 s, quasi-static) into the force-balance
actuator (components/actuator.py, components/tube.py: C10 = 14 kPa, k1 = 350 kPa, k2 = 0.01,
fibres at 85 deg, 10 mL, 14 cm, 3 mm wall). With ``--body`` the kirigami body's force loads the
caps (components/body.py, table fidelity). Writes ``actuator_extension.nc`` and
``actuator_extension.png`` and prints the extension at 5, 12, 20 and 25 kPa next to FACTS.md's
estimate eps ~ p / 130 kPa and its < 10 % at 12 kPa.

    python experiments/actuator_extension.py [--out DIR] [--no-body]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import cosim
from cosim.plot import plot_traces
from cosim.scene import loads
from cosim.simulate import save

RAMP = 20.0       # s
PEAK = 25e3       # Pa


def scene(with_body: bool) -> str:
    text = f"""
[meta]
name = "actuator_extension"
[solver]
rtol = 1e-8
[experiment]
duration = {RAMP}
output_interval = "20 ms"
[components.source]
type = "prescribed_pressure"
params = {{ times = [0, {RAMP}], gauge_pressures = [0, {PEAK}] }}
[components.inlet]
type = "orifice"
params = {{ conductance = "1e-9 m^3/(s*Pa)" }}
[components.actuator]
type = "actuator_chamber"
params = {{ rest_volume = "10 mL", rest_length = "14 cm", mechanics = "force_balance" }}
[[connections]]
from = "source.pressure"
to = "inlet.p_a"
[[connections]]
from = "actuator.pressure"
to = "inlet.p_b"
[[connections]]
from = "inlet.mass_flow"
to = "actuator.mass_flow_in"
"""
    if with_body:
        text += """
[components.body]
type = "kirigami_body"
params = { fidelity = "table" }
[[connections]]
from = "actuator.extension"
to = "body.extension"
[[connections]]
from = "actuator.extension_rate"
to = "body.extension_rate"
[[connections]]
from = "body.force"
to = "actuator.load"
"""
    return text


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--no-body", action="store_true", help="the free actuator only")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = {"free actuator": False} if args.no_body else {"free actuator": False, "actuator + body": True}
    curves, table = {}, {}
    for label, body in cases.items():
        res = cosim.run(loads(scene(body)))
        nc, _ = save(res, out / f"actuator_extension{'_body' if body else ''}.nc")
        g, eps = res["actuator.gauge_pressure"], res["actuator.extension"]
        curves[label] = (g / 1e3, 100.0 * eps)
        table[label] = {p: float(np.interp(p * 1e3, g, eps)) for p in (5, 12, 20, 25)}
        print(f"{label}: {res.attrs['stats']['steps']} steps -> {nc}")
    print("gauge pressure [kPa]   " + "   ".join(f"{p:>6}" for p in (5, 12, 20, 25)))
    for label, row in table.items():
        print(f"{label:<22} " + "   ".join(f"{100 * v:5.1f}%" for v in row.values()))
    print("FACTS.md Gaps 3 (p/130 kPa) " + "   ".join(f"{100 * p / 130:5.1f}%" for p in (5, 12, 20, 25)))
    print("FACTS.md §2: robot elongation at 12 kPa < 10 %")
    png = plot_traces({k: v for k, v in curves.items()}, out / "actuator_extension.png",
                      xlabel="gauge pressure [kPa]", ylabel="extension [%]",
                      title="Actuator: HGO tube (C10 14 kPa, k1 350 kPa, fibres 85 deg), quasi-static ramp")
    print(f"wrote {png}")
    return table


if __name__ == "__main__":
    main()

"""The actuator's pressure-extension curve: the HGO tube of [SM] Fig. S6A alone, and with the body.

A prescribed pressure ramps slowly (0 -> 25 kPa in 20 s, quasi-static) into the force-balance
actuator (components/actuator.py, components/tube.py: C10 = 14 kPa, k1 = 350 kPa, k2 = 0.01,
fibres at 85 deg, 10 mL, 14 cm, 3 mm wall). With ``--body`` the kirigami body's force loads the
caps (components/body.py, table fidelity). Writes ``actuator_extension.nc`` and
``actuator_extension.png`` and prints the extension at 5, 12, 20 and 25 kPa next to docs/facts.md's
estimate eps ~ p / 130 kPa and its < 10 % at 12 kPa.

    python experiments/actuator_extension.py [--out DIR] [--no-body]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import cosim
from cosim.io.plot import plot_traces
from cosim.io.scene import loads
from cosim.solver.simulate import save
from ramp_scenes import ramp_scene
from docs_block import printed, write_printed   # beside this script (on sys.path when run as one)

def scene(with_body: bool) -> str:
    return ramp_scene("actuator_extension", rtol=1e-8, interval="20 ms",
                      body='fidelity = "table"' if with_body else None)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--no-body", action="store_true", help="the free actuator only")
    ap.add_argument("--write-docs", action="store_true",
                    help="write what it prints into docs/results.md (its block actuator_extension)")
    args = ap.parse_args(argv)
    with printed() as lines:
        result = _run(args)
    if args.write_docs:
        write_printed("actuator_extension", lines, fenced=True)
    return result


def _run(args):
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
    print("docs/facts.md Gaps 3 (p/130 kPa) " + "   ".join(f"{100 * p / 130:5.1f}%" for p in (5, 12, 20, 25)))
    print("docs/facts.md §2: robot elongation at 12 kPa < 10 %")
    png = plot_traces({k: v for k, v in curves.items()}, out / "actuator_extension.png",
                      xlabel="gauge pressure [kPa]", ylabel="extension [%]",
                      title="Actuator: HGO tube (C10 14 kPa, k1 350 kPa, fibres 85 deg), quasi-static ramp")
    print(f"wrote {png}")
    return table


if __name__ == "__main__":
    main()

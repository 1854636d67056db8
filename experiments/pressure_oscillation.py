"""The robot's pneumatic oscillator (He et al. 2023, main-text Fig. 7 as described in [SM]).

A constant air supply (pump, ~1.5 mL/s) inflates the actuator until the bistable valve snaps
open at P_c = 22 kPa and vents it down to P_r = 12 kPa: a sawtooth with a slow rise and a fast
fall. Runs the bundled oscillator scene with both valve fidelities, writes
``pressure_oscillation_<fidelity>.nc`` and ``pressure_oscillation.png`` (in the current folder,
or --out DIR) and prints period, trough, peak, rise and fall times.

    python experiments/pressure_oscillation.py [--out DIR] [--duration 30]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cosim
from cosim.analysis.oscillation import cycle_metrics
from cosim.io.plot import plot_traces
from cosim.io.scene import bundled, load
from cosim.solver.simulate import save
from docs_block import printed, write_printed   # beside this script (on sys.path when run as one)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated time [s]")
    ap.add_argument("--write-docs", action="store_true",
                    help="write what it prints into docs/results.md (its block fig7_oscillator)")
    args = ap.parse_args(argv)
    with printed() as lines:
        result = _run(args)
    if args.write_docs:
        write_printed("fig7_oscillator", lines, fenced=True)
    return result


def _run(args):
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, metrics = {}, {}
    for fidelity in ("switch", "membrane"):
        scene = load(bundled("oscillator"), {
            "experiment": {"duration": args.duration, "output_interval": "1 ms"},
            "components": {"valve": {"params": {"fidelity": fidelity}}}})
        res = cosim.run(scene)
        nc, _ = save(res, out / f"pressure_oscillation_{fidelity}.nc")
        results[fidelity], metrics[fidelity] = res, cycle_metrics(res, "valve", "actuator.gauge_pressure")
        print(f"{fidelity} valve ({res.attrs['backend']} backend, {res.attrs['stats']['steps']} steps, "
              f"{res.attrs['stats']['solve_time']:.3f} s) -> {nc}")
        print(metrics[fidelity].table())
    sw, mb = metrics["switch"], metrics["membrane"]
    print(f"membrane / switch period: {mb.period / sw.period:.4f} "
          f"(peak overshoot {(mb.peak - sw.peak) / 1e3:+.3f} kPa, trough {(mb.trough - sw.trough) / 1e3:+.3f} kPa)")
    png = plot_traces({f"{k} valve": (r.time, r["actuator.gauge_pressure"]) for k, r in results.items()}, out / "pressure_oscillation.png",
                      ylabel="actuator gauge pressure [kPa]", scale=1e-3,
                      title="Pneumatic oscillator: pump -> actuator, bistable valve (P_c 22 kPa, P_r 12 kPa)",
                      hlines={"P_c": 22.0, "P_r": 12.0}, zoom=(results["switch"].time[-1] - 8.0, results["switch"].time[-1]))
    print(f"wrote {png}")
    return metrics


if __name__ == "__main__":
    main()

"""The five logic gates of [SM] Figs. S31-S39 (docs/facts.md §10): OR, NOR, AND, NAND, XOR from control modules.

The robot of the bundled ``phototaxis`` scene (stroke_drive, 4 x 14 table body, planar gait) with each
gate's modules (cosim/robot/builder.py shorthand, squares 5-8):

* OR:   module 1 (CNT-LCE) on the left;
* NOR:  module 6 (lock) on the right + module 1 on the left;
* AND:  module 7 (polydomain-LCE mask over CNT-LCE) on the left;
* NAND: module 6 on the right + module 7 on the left;
* XOR:  module 1 on both sides.

Stimuli, with the energy source at 200 mm ([SM] Fig. S31) held beside the robot for the whole run:
A = heat from the left (a heat source of 150 degC whose field, radius 1 m, is centred 200 mm left of
the path: 135-140 degC along it), B = light from the left (a row of four 600 W lamps 200 mm left of the
path, 200 mm apart, each aimed across it: the robot crawls about 0.7 m in the run), C = light from the
right (the mirror row; XOR only). The supplement does not say which of A and B is
heat (docs/facts.md §10); here A is heat. Every combination is run (cosim/robot/truth_table.py: inactive stimuli
switch on after the run's end) for 150 s and classified from the heading change of the body's midpoint
between 50 s (SETTLE: the strips' warm-up, docs/facts.md §8) and the end: left / right beyond +-5 deg,
straight within (THRESHOLD: a module held shut turns the robot by about 17
deg in those 100 s, a robot without a stimulus drifts by < 0.1 deg). Writes
``truth_tables.nc`` (one group per gate) and ``truth_tables_<gate>.png``, prints every table against the
expected one of docs/facts.md §10 and exits with status 1 if a row differs.

    python experiments/truth_tables.py [--out DIR] [--gates OR,XOR]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from cosim.robot import truth_table
from cosim.io.scene import bundled

THRESHOLD = math.radians(5.0)
DURATION = 150.0
SETTLE = 50.0      # s: heading change counted from here (the strips warm up first, docs/facts.md §8)
LEFT = '[modules.left]\nkind = {kind}\nside = "left"\nfirst = 5\nsquares = 4\n'
RIGHT = '[modules.right]\nkind = {kind}\nside = "right"\nfirst = 5\nsquares = 4\n'

GATES = {   # modules, stimuli, expected (inputs in the stimuli's order -> class), docs/facts.md §10
    "OR": (LEFT.format(kind=1), ("A", "B"),
           {(0, 0): "straight", (1, 0): "left", (0, 1): "left", (1, 1): "left"}),
    "NOR": (RIGHT.format(kind=6) + LEFT.format(kind=1), ("A", "B"),
            {(0, 0): "right", (1, 0): "straight", (0, 1): "straight", (1, 1): "straight"}),
    "AND": (LEFT.format(kind=7), ("A", "B"),
            {(0, 0): "straight", (1, 0): "straight", (0, 1): "straight", (1, 1): "left"}),
    "NAND": (RIGHT.format(kind=6) + LEFT.format(kind=7), ("A", "B"),
             {(0, 0): "right", (1, 0): "right", (0, 1): "right", (1, 1): "straight"}),
    "XOR": (LEFT.format(kind=1) + RIGHT.format(kind=1), ("B", "C"),
            {(0, 0): "straight", (1, 0): "left", (0, 1): "right", (1, 1): "straight"}),
}
ROW_X = (0.1, 0.3, 0.5, 0.7)     # m: the lamps beside the path (the robot covers about 0.7 m in 150 s)
STIMULI = {"A": [("heat", 0)], "B": [("lamp", k) for k in range(4)], "C": [("lamp", 4 + k) for k in range(4)]}


def _world(offset: float = 0.2) -> str:
    """The stimuli: lamps and heat ``offset`` [m] beside the path (200 mm: [SM] Fig. S31)."""
    def listed(values):
        return "[" + ", ".join(values) + "]"
    xs = [f'"{x:g} m"' for x in ROW_X] * 2
    ys = [f'"{offset:g} m"'] * 4 + [f'"{-offset:g} m"'] * 4
    power = ['"600 W"'] * 8
    return ('[components.world]\ntype = "stimuli"\nparams = { '
            f"lamp_power = {listed(power)}, lamp_x = {listed(xs)}, lamp_y = {listed(ys)}, "
            f"lamp_target_x = {listed(xs)}, lamp_target_y = {listed(['0.0'] * 8)}, "
            f'heat_temperature = ["150 degC"], heat_x = ["0.35 m"], heat_y = ["{offset:g} m"], heat_radius = ["1 m"] }}\n')


def scene_text(gate: str, duration: float = DURATION) -> str:
    """The phototaxis robot with the gate's modules and the truth-table world."""
    text = bundled("phototaxis_stroke").read_text()
    head, world = text.split("[components.world]", 1)
    tail = world[world.index("[[connections]]"):]
    head = head.replace('duration = "300 s"', f'duration = "{duration:g} s"')
    return head + _world() + "\n" + GATES[gate][0] + "\n" + tail


def run_gate(gate: str, duration: float = DURATION) -> list[truth_table.Row]:
    _, names, expected = GATES[gate]
    return truth_table.run(scene_text(gate, duration), {n: STIMULI[n] for n in names}, expected=expected,
                           threshold=THRESHOLD, settle=SETTLE,
                           off={n: e for n, e in STIMULI.items() if n not in names})


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder")
    ap.add_argument("--gates", default=",".join(GATES), help="comma-separated gates")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, ok = {}, True
    nc = out / "truth_tables.nc"
    first = True
    for gate in [g.strip().upper() for g in args.gates.split(",") if g.strip()]:
        if gate not in GATES:
            ap.error(f"--gates: {gate!r} is not one of {', '.join(GATES)}")
        rows = run_gate(gate)
        results[gate] = rows
        print(truth_table.format_table(f"{gate} ({', '.join(GATES[gate][1])}; threshold "
                                       f"{math.degrees(THRESHOLD):g} deg)", rows))
        print()
        ok &= all(r.matches for r in rows)
        ds = truth_table.to_dataset(gate, rows, THRESHOLD)
        truth_table.save_group(nc, ds, gate, append=not first)
        first = False
        truth_table.figure(f"{gate}: trajectories per row", rows, out / f"truth_tables_{gate}.png")
    total = sum(len(r) for r in results.values())
    matched = sum(bool(x.matches) for r in results.values() for x in r)
    print(f"{matched} of {total} rows match docs/facts.md §10; wrote {nc} and truth_tables_<gate>.png")
    if not ok:
        raise SystemExit(1)
    return results


if __name__ == "__main__":
    main()

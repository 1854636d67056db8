"""The logic of the control modules ([SM] Figs. S31-S39, FACTS.md §10): every truth-table row of
experiments/truth_tables.py as a test case, the runner's classification, and the closed loop of the
phototaxis scene (a robot with module 3 ends closer to the lamp than the same robot without it)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))

import cosim
from cosim import truth_table
from cosim.scene import bundled, loads

import truth_tables as gates

_ROWS: dict = {}


def _rows(gate):
    if gate not in _ROWS:
        _ROWS[gate] = {tuple(r.inputs.values()): r for r in gates.run_gate(gate)}
    return _ROWS[gate]


CASES = [(gate, inputs, want) for gate, (_, _, table) in gates.GATES.items() for inputs, want in table.items()]


@pytest.mark.parametrize("gate, inputs, want", CASES, ids=[f"{g}-{''.join(map(str, i))}" for g, i, _ in CASES])
def test_truth_table_row(gate, inputs, want):
    row = _rows(gate)[inputs]
    assert row.outcome == want, (f"{gate} {row.label}: heading change {math.degrees(row.heading_change):+.1f} deg "
                                 f"-> {row.outcome}, expected {want}")
    if want == "straight":   # well inside the band, not at its edge
        assert abs(row.heading_change) < 0.5 * gates.THRESHOLD


def test_classification_thresholds():
    th = math.radians(10.0)
    assert truth_table.classify(math.radians(10.1), th) == "left"
    assert truth_table.classify(math.radians(-10.1), th) == "right"
    assert truth_table.classify(math.radians(9.9), th) == "straight"
    with pytest.raises(ValueError):
        truth_table.classify(0.1, 0.0)
    assert truth_table.combinations(["A", "B"]) == [{"A": 0, "B": 0}, {"A": 0, "B": 1}, {"A": 1, "B": 0},
                                                   {"A": 1, "B": 1}]


def _lamp_distance(text, lamp):
    res = cosim.run(loads(text, {"experiment": {"duration": "150 s", "output_interval": "1 s"}}))
    x, y = float(res["gait.centre_x"][-1]), float(res["gait.centre_y"][-1])
    return math.hypot(x - lamp[0], y - lamp[1]), float(res["gait.mean_heading"][-1])


@pytest.mark.parametrize("name, lamp, closer", [("phototaxis", (0.45, 0.3), 0.002),
                                                ("phototaxis_stroke", (0.6, 0.4), 0.005)])
def test_closed_loop_module_3_ends_closer_to_the_lamp(name, lamp, closer):
    """The whole pneumatic robot (bundled default phototaxis) and the prescribed-stroke one: with the
    left lamp on for 150 s, the robot with module 3 turns toward it and ends closer than without."""
    text = bundled(name).read_text()
    with_module, turned = _lamp_distance(text, lamp)
    head, rest = text.split("\n[modules.eyes]\n", 1)
    without, straight = _lamp_distance(head + "\n" + rest[rest.index("[[connections]]"):], lamp)
    assert turned > math.radians(2.0) and abs(straight) < math.radians(0.1)
    assert with_module < without - closer

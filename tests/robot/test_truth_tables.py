"""The logic of the control modules ([SM] Figs. S31-S39, docs/facts.md §10): every truth-table row of
experiments/truth_tables.py as a test case, the runner's classification, and the closed loop of the
phototaxis scene (a robot with module 3 ends closer to the lamp than the same robot without it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import cosim
from cosim.robot import truth_table
from cosim.io.scene import bundled, loads

import truth_tables as gates

# the truth-table lamps at 200 mm and the phototaxis spots heat strips (and masks) past their rated temperature: each
# such run warns (components/materials.py), as it should; these tests judge the logic, not the rating
RATING = "ignore:component '[a-z_0-9]*'.*passed its:RuntimeWarning"
pytestmark = pytest.mark.filterwarnings(RATING)

_ROWS: dict = {}


def _rows(gate):
    if gate not in _ROWS:
        _ROWS[gate] = {tuple(r.inputs.values()): r for r in gates.run_gate(gate)}
    return _ROWS[gate]


CASES = [(gate, inputs, want) for gate, (_, _, table) in gates.GATES.items() for inputs, want in table.items()]


@pytest.mark.slow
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


def _without_module(text):
    head, rest = text.split("\n[modules.eyes]\n", 1)
    return head + "\n" + rest[rest.index("[[connections]]"):]


def _track(text):
    res = cosim.run(loads(text, {"experiment": {"output_interval": "1 s"}}))
    return (np.asarray(res.time), np.asarray(res["gait.centre_x"]), np.asarray(res["gait.centre_y"]),
            np.asarray(res["gait.mean_heading"]))


@pytest.mark.slow
def test_phototaxis_finds_the_left_lamp_then_turns_right_to_the_other():
    """The bundled default scene (make run), Fig. S25: the left lamp (0.5, 0.25) m on until 90 s, then
    the right one (0.75, 0.5) m. With module 3 the robot turns left and reaches the first lamp, then
    turns right toward the second and ends near it; the same robot without the module crawls
    straight past both."""
    text = bundled("phototaxis").read_text()
    (t, x, y, h), (t0, x0, y0, h0) = _track(text), _track(_without_module(text))
    first, second, switch = (0.5, 0.25), (0.75, 0.5), 90.0
    on = t <= switch
    near_first = np.hypot(x - first[0], y - first[1])[on].min()
    near_first_without = np.hypot(x0 - first[0], y0 - first[1])[on].min()
    at_switch = h[np.argmin(abs(t - switch))]
    end_second, end_second_without = math.hypot(x[-1] - second[0], y[-1] - second[1]), \
        math.hypot(x0[-1] - second[0], y0[-1] - second[1])
    assert near_first < 0.12 and near_first < near_first_without - 0.1      # it reaches the left lamp
    assert at_switch > math.radians(45.0)                                    # having turned left
    assert h[-1] < h[t > switch].max() - math.radians(30.0)                   # then it turns right
    assert np.hypot(x - second[0], y - second[1])[~on].min() < 0.12          # and reaches the other lamp
    assert end_second < end_second_without - 0.3
    assert np.abs(h0).max() < math.radians(0.1)                             # without it: straight


@pytest.mark.slow
def test_phototaxis_with_the_lattice_body_runs_without_restarts_and_agrees_with_the_table():
    """The same robot with the full 4 x 14 lattice in the DAE (fidelity = "lattice", the block solver),
    at the scene's own settings (rtol 2e-7, 50 ms output): no recovery restart (a stalled step at a
    front-foot breakaway would need one, docs/robot.md), and the heading track of the table body's run within
    0.1 deg (the two fidelities' bodies agree to 0.03 deg in bending; tests/robot/test_robot.py)."""
    import warnings
    text = bundled("phototaxis").read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # a recovery restart warns
        warnings.filterwarnings("ignore", message=r"component '[a-z_0-9]*'.*passed its", category=RuntimeWarning)
        table = cosim.run(loads(text))
        lattice = cosim.run(loads(text, {"components": {"body": {"params": {"fidelity": "lattice"}}}}))
    assert lattice.attrs["stats"]["recoveries"] == 0 and lattice.attrs["stats"]["linear_solver"] == "block"
    assert np.array_equal(table.time, lattice.time)
    gap = np.abs(np.asarray(table["gait.mean_heading"]) - np.asarray(lattice["gait.mean_heading"])).max()
    assert math.degrees(gap) < 0.1


@pytest.mark.slow
@pytest.mark.parametrize("name, lamp, closer", [("phototaxis_stroke", (0.6, 0.4), 0.005)])
def test_closed_loop_module_3_ends_closer_to_the_lamp(name, lamp, closer):
    """The prescribed-stroke robot: with the left lamp on for 150 s, the robot with module 3 turns
    toward it and ends closer than without."""
    text = bundled(name).read_text()
    with_module, turned = _lamp_distance(text, lamp)
    without, straight = _lamp_distance(_without_module(text), lamp)
    # 1 deg: ten times the drift without the module (the lamp's aperture near field, docs/facts.md Gaps 12,
    # dims these 10 deg spots at 0.7 m: 1.7 deg in 150 s, 5 deg under the bare inverse-square law)
    assert turned > math.radians(1.0) and abs(straight) < math.radians(0.1)
    assert with_module < without - closer

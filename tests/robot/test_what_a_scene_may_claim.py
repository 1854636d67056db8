"""What a scene may claim about the robot's geometry and composition (issue 21): a hinge within its
square, squares of a printable size, modules on distinct squares, no override of what the module
shorthand sets. Each is refused before solving, with the key and the reason; the physical defaults
(10 mm squares with 1 mm hinges, [SM] Fig. S10) and the bundled gates and scenes stay valid."""

import pytest

from cosim.components.kirigami import HINGE_FRACTION, HINGE_MINIMUM, SQUARE_SIDE_RANGE, geometry_problems
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, load, overrides_from

STROKE = bundled("phototaxis_stroke")   # the table body with module 3 (two strips on squares 5-8)


def _refused(*sets):
    with pytest.raises(SceneError) as info:
        load(STROKE, overrides_from(list(sets)))
    return info.value.problems


@pytest.mark.parametrize("body, key, words", [
    ('hinge_length = "5 cm", square_side = "1 cm"', "hinge_length", "must fit within its square"),
    ('hinge_thickness = "6 mm"', "hinge_thickness", "at most half the side, 5 mm"),
    ('hinge_length = "1 mm", hinge_thickness = "1 mm", square_side = "1 nm"', "square_side", "printed mould"),
    ('square_side = "0.5 m"', "square_side", "build plate"),
    ('hinge_thickness = "0.01 mm"', "hinge_thickness", "at least 0.1 mm"),
])
def test_an_impossible_square_or_hinge_is_refused_with_its_reason(body, key, words):
    problems = dict(_refused(f"components.body.params={{fidelity = \"table\", {body}}}"))
    assert words in problems[f"components.body.params.{key}"]
    # the modules' squares are the body's (the shorthand copies them): refused there too, by their own key
    assert f"components.eyes_left.params.{key}" in problems


def test_the_bounds_hold_at_their_edges():
    low, high = SQUARE_SIDE_RANGE
    assert geometry_problems(low, HINGE_MINIMUM, HINGE_FRACTION * low) == []
    assert geometry_problems(high, HINGE_FRACTION * high, HINGE_MINIMUM) == []
    assert [k for k, _ in geometry_problems(low * 0.999, HINGE_MINIMUM, HINGE_MINIMUM)] == ["square_side"]
    assert [k for k, _ in geometry_problems(10e-3, 5.001e-3, 0.999e-4)] == ["hinge_thickness", "hinge_length"]
    assert geometry_problems(10e-3, 1e-3, 1e-3) == []                  # the supplement's robot


def test_modules_on_the_same_squares_of_one_edge_are_refused():
    problems = dict(_refused('modules.lock={kind = 6, side = "left", first = 7}'))
    assert "already held by 'eyes_left' (squares 5-8)" in problems["components.lock.params.first"]
    # kind 2 senses on its side and holds the other edge: a lock there is on the same squares
    problems = dict(_refused('modules.eyes={kind = 2, side = "right"}', 'modules.lock={kind = 6, side = "left"}'))
    assert "squares 5-8 of the left edge are already held by 'eyes'" in problems["components.lock.params.first"]


@pytest.mark.parametrize("sets, count", [
    (['modules.lock={kind = 6, side = "left", first = 9}'], 3),              # module 3's two, the next squares
    (['modules.eyes={kind = 1, side = "left"}', 'modules.lock={kind = 6, side = "right"}'], 2),   # the NOR gate
])
def test_modules_on_distinct_squares_or_edges_are_accepted(sets, count):
    sc = load(STROKE, overrides_from(sets))
    assert sum(c.type_name == "control_module" for c in sc.components) == count


@pytest.mark.parametrize("table, key, words", [
    ("{kind = 1}", "kind", "give it as modules.eyes.kind"),
    ('{side = "right"}', "side", "set by the shorthand"),
    ("{first = 0}", "first", "set by the shorthand"),
    ("{n_width = 6}", "n_width", "the module's squares are the body's"),
    ('{square_side = "2 cm"}', "square_side", "the module's squares are the body's"),
])
def test_a_module_table_cannot_override_what_the_shorthand_sets(table, key, words):
    problems = dict(_refused(f"modules.eyes.module={table}"))
    assert words in problems[f"modules.eyes.module.{key}"]


def test_a_module_table_may_set_the_modules_own_parameters():
    sc = load(STROKE, overrides_from(["modules.eyes.module={closing_stiffness = 50}"]))
    modules = [c for c in sc.components if c.type_name == "control_module"]
    assert [c.params.kind for c in modules] == [3, 3] and all(c.params.closing_stiffness == 50 for c in modules)


@pytest.mark.parametrize("name", ["phototaxis", "phototaxis_stroke", "crawler"])
def test_the_bundled_robots_are_valid(name):
    load(bundled(name))

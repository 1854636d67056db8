"""Integers, exponents and overlong values are checked before they are converted (issue 21): an
integer past Python's 4300-digit limit, a unit raised to 1e400 and a string of a megabyte are
refused with the key, the value shortened, and what was expected; never a traceback."""

import pytest

from cosim.core import units
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, load, loads, overrides_from

STROKE = bundled("phototaxis_stroke")
HUGE = "9" * 5000


def _problems(text=None, sets=()):
    with pytest.raises(SceneError) as info:
        if text is None:
            load(STROKE, overrides_from(list(sets)))
        else:
            loads(text)
    return dict(info.value.problems)


def test_an_integer_of_5000_digits_in_a_file_is_refused_naming_its_key_and_line():
    text = STROKE.read_text().replace("rtol = 1e-6", f"rtol = 1e-6\nmax_num_steps = {HUGE}")
    problems = _problems(text)
    line = text.splitlines().index(f"max_num_steps = {HUGE}") + 1
    assert problems == {"solver.max_num_steps": f"line {line}: an integer of 5000 digits; expected a number a "
                                                 f"scene can use (at most 4300 digits)"}


def test_an_integer_of_5000_digits_in_a_set_is_refused_naming_its_key():
    with pytest.raises(SceneError) as info:
        overrides_from([f"solver.max_num_steps={HUGE}"])
    assert "'solver.max_num_steps': an integer of more than 4300 digits" in str(info.value)


def test_an_integer_below_the_digit_limit_is_refused_by_its_range_shortened():
    problems = _problems(sets=[f"solver.max_num_steps={'9' * 4000}"])
    text = problems["solver.max_num_steps"]
    assert "(4000 characters): expected at most" in text and len(text) < 200


@pytest.mark.parametrize("value, words", [
    ("22 kPa^1e400", "kilopascal is raised to the power inf; expected a unit exponent between -12 and 12"),
    ("3 s**99999999999999999999999", "second is raised to the power 1e+23"),
    ("3 s^13", "second is raised to the power 13"),
    ("3 s^-1e400", "raised to the power -inf"),
])
def test_a_unit_exponent_out_of_range_is_refused(value, words):
    problems = _problems(sets=[f'components.drive.params.period="{value}"'])
    assert words in problems["components.drive.params.period"]


def test_a_usual_unit_power_still_converts():
    assert units.to_si("2 mL/s", "m^3/s") == 2e-6
    assert units.to_si("1 m^3/(s*Pa)", "m^3/(s*Pa)") == 1.0
    assert units.to_si("100 cm^2", "m^2") == 0.01


def test_an_overlong_string_is_shown_by_its_start_and_length():
    value = "x" * 1_000_000
    problems = _problems(sets=[f'components.drive.params.period="{value}"'])
    text = problems["components.drive.params.period"]
    assert "(1000002 characters)" in text and len(text) < 300


def test_shorten_keeps_short_values_and_cuts_long_ones():
    assert units.shorten("25 kPa") == "'25 kPa'"
    cut = units.shorten(list(range(10_000)))
    assert len(cut) < 100 and cut.startswith("[0, 1, 2") and cut.endswith("characters)")

"""A design file nested past Python's recursion limit is refused with its key, as a sweep file is."""

import pytest

from cosim.design.spec import DesignError, loads


def test_a_design_nested_too_deeply_is_refused_naming_it():
    with pytest.raises(DesignError) as info:
        loads("x = " + "[" * 100_000 + "]" * 100_000, source="deep.toml")
    assert info.value.problems == [("design", "deep.toml nests arrays or tables too deeply")]

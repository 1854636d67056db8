"""pint's answers are stored in the cache folder: a later process gives the same floats, bit for bit,
without importing pint; errors are never stored (pint words them again)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

QUESTIONS = ("from cosim.core import units\n"
             "print(repr(units.to_si('25 kPa', 'Pa')), repr(units.to_si('10 mL', 'm^3')),"
             " repr(units.to_si(' 20 degC', 'K')), units.same_dimension('Pa', 'kPa'),"
             " units.same_dimension('Pa', 'm'))\n"
             "import sys\nprint('pint' in sys.modules)\n"
             "try:\n    units.to_si('3 m', 'Pa')\nexcept units.UnitProblem as exc:\n    print(exc)\n")


def _ask(cache) -> list[str]:
    out = subprocess.run([sys.executable, "-c", QUESTIONS], capture_output=True, text=True, check=True,
                         env={"COSIM_CACHE_DIR": str(cache), "PATH": ""})
    return out.stdout.splitlines()


def test_a_second_process_answers_without_pint(tmp_path):
    first, second = _ask(tmp_path), _ask(tmp_path)
    assert first[1] == "True" and second[1] == "False"   # pint imported by the first process only
    assert first[0] == second[0] == "25000.0 1e-05 293.15 True False"
    assert first[2] == second[2] and "has dimension [length], expected a quantity in Pa" in second[2]
    (table,) = tmp_path.glob("units-*.json")
    stored = json.loads(table.read_text())["answers"]
    assert stored["quantity"]["Pa\n25 kPa"] == "25000.0"
    assert not any("3 m" in key for key in stored["quantity"])


def test_a_damaged_table_is_asked_again(tmp_path):
    _ask(tmp_path)
    (table,) = tmp_path.glob("units-*.json")
    table.write_text("{not json")
    lines = _ask(tmp_path)
    assert lines[0] == "25000.0 1e-05 293.15 True False" and lines[1] == "True"
    assert json.loads(table.read_text())["answers"]["dimension"]["Pa\nkPa"] is True


@pytest.mark.parametrize("forged", ["25001.0", "not a number", 7])
def test_an_edited_table_is_not_trusted(tmp_path, forged):
    """A table whose content no longer matches its checksum (a flipped digit, a hand edit) is dropped:
    pint is asked again, the run never sees a wrong number or a traceback."""
    _ask(tmp_path)
    (table,) = tmp_path.glob("units-*.json")
    stored = json.loads(table.read_text())
    stored["answers"]["quantity"]["Pa\n25 kPa"] = forged
    table.write_text(json.dumps(stored))
    lines = _ask(tmp_path)
    assert lines[0] == "25000.0 1e-05 293.15 True False" and lines[1] == "True"   # pint asked again
    assert json.loads(table.read_text())["answers"]["quantity"]["Pa\n25 kPa"] == "25000.0"   # and rewritten


def test_a_checksummed_entry_of_the_wrong_type_is_asked_again(tmp_path):
    """Even a consistent table (its checksum recomputed) cannot hand a non-number to a run."""
    from cosim.core.units import _Answers
    _ask(tmp_path)
    (table,) = tmp_path.glob("units-*.json")
    answers = json.loads(table.read_text())["answers"]
    answers["quantity"]["Pa\n25 kPa"] = "garbage"
    answers["dimension"]["Pa\nkPa"] = "yes"
    table.write_text(json.dumps({"sha256": _Answers._digest(answers), "answers": answers}))
    lines = _ask(tmp_path)
    assert lines[0] == "25000.0 1e-05 293.15 True False"


@pytest.mark.parametrize("value", [3, 2.5])
def test_plain_numbers_need_no_registry(value):
    code = (f"from cosim.core import units\nimport sys\nassert units.to_si({value!r}, 'Pa') == {float(value)!r}\n"
            "print('pint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"

"""Units at the boundary: the only module that imports pint.

Scene values are SI numbers or quoted quantities ("25 kPa", "10 mL", "2 mL/s", "20 degC");
inside the package everything is an SI float in the unit its parameter declares.

Importing pint and building its registry takes ~0.5 s, longer than a short run's solve. So pint is
imported only when a question has no stored answer: every answer pint gives here (a quantity string
in SI, two units of one dimension, a known unit) is kept in ``units-<hash>.json`` in the cache folder
(``$COSIM_CACHE_DIR``, as the native builds), keyed by the installed pint, and read back by the next
process. Errors are never stored (pint is asked again and words its own message), and the registry,
when it is built, uses pint's own definition cache in the same folder.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import importlib.util
import json
import math
import os
import re
import tempfile
from pathlib import Path


@functools.lru_cache(maxsize=1)
def registry():
    """pint's unit registry (offset units converted to base units), built once per process."""
    import pint   # deferred: pint and its registry cost ~0.5 s; most runs find every answer stored
    cache = _answers().folder / "pint"
    try:
        cache.mkdir(parents=True, exist_ok=True)
        return pint.UnitRegistry(autoconvert_offset_to_baseunit=True, cache_folder=cache)
    except OSError:   # a read-only cache folder: build the registry without pint's cache
        return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


class _Answers:
    """pint's answers of earlier processes (``{kind: {key: answer}}``), and the new ones to store."""

    def __init__(self, folder: Path, stamp: str):
        self.folder = folder
        self.path = folder / f"units-{hashlib.sha256(stamp.encode()).hexdigest()[:16]}.json"
        self.table = self._read()
        self.dirty = False

    @staticmethod
    def _digest(table: dict) -> str:
        return hashlib.sha256(json.dumps(table, sort_keys=True).encode()).hexdigest()

    def _read(self) -> dict:
        """The stored table if it is whole and its checksum holds; else an empty one (pint is asked again:
        a damaged or edited file can cost time, never a wrong number)."""
        try:
            stored = json.loads(self.path.read_text())
        except (OSError, ValueError, RecursionError):
            return {}
        table = stored.get("answers") if isinstance(stored, dict) else None
        if not isinstance(table, dict) or stored.get("sha256") != self._digest(table):
            return {}
        return {kind: entries for kind, entries in table.items() if isinstance(entries, dict)}

    def get(self, kind: str, key: str):
        answer = self.table.get(kind, {}).get(key)
        wanted = str if kind == "quantity" else bool   # a quantity is stored as repr(float)
        return answer if isinstance(answer, wanted) else None

    def put(self, kind: str, key: str, answer) -> None:
        self.table.setdefault(kind, {})[key] = answer
        if not self.dirty:
            self.dirty = True
            atexit.register(self.save)

    def save(self) -> None:
        """Write the table (with what another process stored meanwhile) under a temporary name and
        rename it: readers see the old file or the new one, never half of one."""
        merged = self._read()
        for kind, entries in self.table.items():
            merged.setdefault(kind, {}).update(entries)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".units.", suffix=".tmp")
            with os.fdopen(fd, "w") as f:
                json.dump({"sha256": self._digest(merged), "answers": merged}, f)
            os.chmod(tmp, 0o644)   # shared like the native builds, not private as mkstemp makes it
            os.replace(tmp, self.path)
        except OSError:   # a read-only cache: the next process asks pint again
            pass


@functools.lru_cache(maxsize=1)
def _answers() -> _Answers:
    """The stored answers for the installed pint (its location and modification time: an upgrade
    starts a new table)."""
    root = os.environ.get("COSIM_CACHE_DIR")
    folder = Path(root) if root else Path.home() / ".cache" / "cosim" / "native"   # the native builds' folder
    spec = importlib.util.find_spec("pint")
    origin = spec.origin if spec is not None and spec.origin else ""
    try:
        stamp = f"{origin} {os.stat(origin).st_mtime_ns}"
    except OSError:
        stamp = origin
    return _Answers(folder, stamp)


class UnitProblem(ValueError):
    """A value whose unit does not fit; the message says what was expected."""


def _unit(text: str):
    ureg = registry()
    return ureg.Unit("dimensionless" if text in ("", "1", "-") else text)


def check_unit(text: str) -> None:
    """Raise UnitProblem if ``text`` is not a unit pint understands."""
    answers = _answers()
    if answers.get("unit", text):
        return
    try:
        _unit(text)
    except Exception as exc:  # pint raises several types
        raise UnitProblem(f"unknown unit {text!r} ({_said(exc)})") from None
    answers.put("unit", text, True)


@functools.lru_cache(maxsize=1024)   # pure; the scene loader's wiring check calls it per connection
def same_dimension(a: str, b: str) -> bool:
    answers = _answers()
    key = f"{a}\n{b}"
    known = answers.get("dimension", key)
    if known is not None:
        return known
    same = _unit(a).dimensionality == _unit(b).dimensionality
    answers.put("dimension", key, same)
    return same


def to_si(value, unit: str) -> float:
    """``value`` (a number already in ``unit``, or a string with a unit) as a float in ``unit``.

    Raises UnitProblem with a message that repeats the value and says what was expected.
    """
    try:
        return _to_si(value, unit)
    except (ArithmeticError, RecursionError, MemoryError) as exc:   # "2 kPa**99999" and the like
        raise UnitProblem(f"cannot read {shorten(value)} as a quantity in {describe(unit)}: "
                          f"{type(exc).__name__} ({_said(exc)})") from None


def _to_si(value, unit: str) -> float:
    expected = describe(unit)
    if isinstance(value, bool):
        raise UnitProblem(f"{str(value).lower()}: expected a number in {expected} or a quantity string "
                          f"such as \"{_example(unit)}\", got a boolean")
    if isinstance(value, (int, float)):
        try:
            return float(value)
        except OverflowError:
            raise UnitProblem(f"{shorten(value)} is too large for a floating-point number ({expected})") from None
    if not isinstance(value, str):
        raise UnitProblem(f"{shorten(value)}: expected a number in {expected} or a quantity string such as "
                          f"\"{_example(unit)}\", got a {type(value).__name__}")
    text = value.strip()
    if not _NUMBER_FIRST.match(text):
        raise UnitProblem(f"cannot read {shorten(value)} as a quantity: expected a number followed by a unit, "
                          f"e.g. \"{_example(unit)}\"")
    answers = _answers()
    key = f"{unit}\n{value}"
    known = answers.get("quantity", key)
    if known is not None:
        try:
            return float(known)   # stored as repr(): the same float, bit for bit
        except ValueError:
            pass                  # not a number (a table written by hand): ask pint
    out = _quantity_to_si(value, text, unit, expected)
    answers.put("quantity", key, repr(out))
    return out


def _quantity_to_si(value: str, text: str, unit: str, expected: str) -> float:
    """pint's reading of the quantity string ``text`` in ``unit`` (UnitProblem if it does not fit)."""
    ureg = registry()
    try:
        q = ureg.Quantity(text)
    except Exception as exc:  # pint raises several types (undefined unit, syntax, dimensionality)
        raise UnitProblem(f"cannot read {shorten(value)} as a quantity ({_said(exc)}); expected a number followed by "
                          f"a unit, e.g. \"{_example(unit)}\"") from None
    try:
        powers = list(q.unit_items())
    except Exception as exc:  # pint raises several types
        raise UnitProblem(f"cannot read {shorten(value)} as a quantity ({_said(exc)})") from None
    for name, power in powers:
        if not (math.isfinite(power) and abs(power) <= MAX_EXPONENT):
            raise UnitProblem(f"{shorten(value)}: {name} is raised to the power {power:g}; expected a unit "
                              f"exponent between -{MAX_EXPONENT} and {MAX_EXPONENT}")
    target = _unit(unit)
    if unit == "K" and any(name.startswith("delta_") for name, _ in q.unit_items()):
        raise UnitProblem(f"{shorten(value)} is a temperature difference; expected an absolute temperature such as "
                          f"\"20 degC\" or \"293.15 K\"")
    if q.dimensionality != target.dimensionality:
        if q.dimensionless:
            raise UnitProblem(f"{shorten(value)} has no unit: expected a quantity in {expected} "
                              f"(or an unquoted number, taken as {expected})")
        raise UnitProblem(f"{shorten(value)} has dimension {q.dimensionality}, expected a quantity in {expected}")
    if any("hertz" in name for name, _ in q.unit_items()) and \
            any(name == "radian" for name, _ in ureg.Quantity(1.0, target).unit_items()):
        raise UnitProblem(f"{shorten(value)} is ambiguous for an angular frequency in {expected} (1 Hz is "
                          f"2 pi rad/s, but a unit conversion would take it as 1 rad/s); give it in rad/s "
                          f"or turn/s")
    try:
        out = float(q.to(target).magnitude)
    except Exception as exc:
        raise UnitProblem(f"cannot convert {shorten(value)} to {expected} ({_said(exc)})") from None
    if math.isnan(out):
        raise UnitProblem(f"{shorten(value)} is not a number")
    if math.isfinite(out):
        out = float(f"{out:.15g}")  # drop conversion round-off: "10 mL" is exactly 1e-05 m^3
    return out


#: the largest unit exponent a quantity may carry: physical units need a few (m^3/(s*Pa)); a power of
#: 1e400 is a typo or an attack, and pint's dimension arithmetic would turn it into inf and NaN
MAX_EXPONENT = 12
#: the longest value a message repeats in full (a 10 MB string is shown by its start and its length)
SHOWN_CHARACTERS = 60


def shorten(value) -> str:
    """``repr(value)`` for a message, cut to :data:`SHOWN_CHARACTERS` with the full length said."""
    try:
        text = repr(value)
    except (ValueError, RecursionError):   # an int beyond Python's digit limit, a nested list too deep
        text = f"<{type(value).__name__}>"
    if len(text) <= SHOWN_CHARACTERS:
        return text
    return f"{text[:SHOWN_CHARACTERS - 20]}...{text[-12:]} ({len(text)} characters)"


def _said(exc: BaseException) -> str:
    """pint's own words, cut as :func:`shorten` cuts a value (pint repeats the whole input)."""
    text = str(exc)
    return text if len(text) <= 3 * SHOWN_CHARACTERS else f"{text[:3 * SHOWN_CHARACTERS]}..."


_NUMBER_FIRST = re.compile(r"[-+]?\s*(\d|\.\d|inf|nan)", re.IGNORECASE)
_EXAMPLES = {"Pa": "25 kPa", "m^3": "10 mL", "m^3/s": "2 mL/s", "s": "5 ms", "K": "20 degC", "m": "14 cm",
             "m^3/(s*Pa)": "2e-10 m^3/(s*Pa)", "rad/s": "628 rad/s", "kg/s": "1e-5 kg/s"}


def _example(unit: str) -> str:
    return _EXAMPLES.get(unit, f"1 {unit}" if unit not in ("", "1", "-") else "0.5")


def describe(unit: str) -> str:
    """A short human form of a unit for messages ('Pa', 'm^3', 'dimensionless')."""
    return unit if unit not in ("", "1", "-") else "dimensionless"

"""What a run produces, as plain arrays (no xarray): one record per variable, the event log
and the run's attributes. :mod:`cosim.io.results` turns it into an xarray Dataset / netCDF."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class VariableRecord:
    name: str  # "actuator.pressure" (component.variable)
    component: str  # "actuator"
    unit: str  # SI, pint-parsable: "Pa", "kg", "kg/s", "1" for dimensionless
    long_name: str  # "absolute pressure in the chamber"
    kind: str  # "state" | "algebraic" | "output" | "mode"
    data: np.ndarray  # shape (nt,) or (nt, n) for an array variable; float64 (int for kind == "mode")
    flag_meanings: tuple[str, ...] = ()  # modes: names of the values 0..k-1


@dataclass(frozen=True)
class VariableSpec:
    """What a results file holds for one variable, without its data (for streamed writing).

    ``size`` is None for a scalar over time (dims ``(time,)``), or ``n`` for an array variable
    stored with dims ``(time, <name>_index)`` of length ``n`` (e.g. all unknowns of a lattice).
    """
    name: str  # "actuator.pressure" (component.variable)
    component: str  # "actuator"
    unit: str  # SI, UDUNITS-parsable: "Pa", "kg", "kg/s", "m^3", "K", "1" for dimensionless
    long_name: str  # "absolute pressure in the chamber"
    kind: str  # "state" | "algebraic" | "output" | "mode"
    dtype: str = "f8"  # "f8" or "i4" (modes are "i4")
    flag_meanings: tuple[str, ...] = ()  # modes: names of the values 0..k-1
    size: int | None = None  # None: scalar over time; n: array variable of n values per time


@dataclass(frozen=True)
class RunResult:
    time: np.ndarray  # (nt,) s
    variables: tuple[VariableRecord, ...]
    event_time: np.ndarray  # (ne,) s
    event_component: tuple[str, ...]  # (ne,)
    event_name: tuple[str, ...]  # (ne,)
    attrs: dict = field(default_factory=dict)

    @property
    def variable_names(self) -> tuple[str, ...]:
        """The recorded variables' names, in order (as :class:`cosim.io.results.StoredResult` has them)."""
        return tuple(v.name for v in self.variables)

    def __getitem__(self, name: str) -> np.ndarray:
        """The data of variable ``name`` ("component.variable")."""
        for v in self.variables:
            if v.name == name:
                return v.data
        raise KeyError(f"no variable {name!r} (has: {', '.join(v.name for v in self.variables)})")


class ComponentColumns(Mapping):
    """One component's recorded variables by their own names (``"pressure"`` for
    ``"actuator.pressure"``), each taken from ``result`` (a RunResult, or a StoredResult that reads
    it from the file) only when asked: what :meth:`Component.diagnose` is given."""

    def __init__(self, result, component: str):
        prefix = f"{component}."
        self._result = result
        self._names = {n[len(prefix):]: n for n in result.variable_names if n.startswith(prefix)}

    def __getitem__(self, key: str) -> np.ndarray:
        return self._result[self._names[key]]

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

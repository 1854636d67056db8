"""Run results: in-memory records, conversion to xarray, atomic netCDF I/O.

This is the only module of :mod:`cosim` that imports xarray / netCDF4.
"""

from __future__ import annotations

import numbers
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import netCDF4  # noqa: F401  (makes sure the "netcdf4" engine is available)
import numpy as np
import xarray as xr

__all__ = [
    "VariableRecord",
    "RunResult",
    "to_dataset",
    "write_netcdf",
    "read_dataset",
    "flatten_attrs",
]

KINDS = ("state", "algebraic", "output", "mode")
_RESERVED_NAMES = ("time", "event", "event_time", "event_component", "event_name")
_INT64_MIN, _INT64_MAX = np.iinfo(np.int64).min, np.iinfo(np.int64).max


from cosim.files import atomic_write
from cosim.records import RunResult, VariableRecord  # noqa: E402  (re-exported)


# --------------------------------------------------------------------------
# attribute flattening
# --------------------------------------------------------------------------
def _is_real_number(x: Any) -> bool:
    return isinstance(x, (numbers.Real, np.bool_)) and not isinstance(x, (str, bytes))


def _attr_value(value: Any) -> Any:
    """Convert one (non-dict) attribute value to a netCDF-safe type."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, str):
        return value
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    if isinstance(value, numbers.Integral):
        v = int(value)
        return v if _INT64_MIN <= v <= _INT64_MAX else str(v)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        items = list(np.asarray(value).ravel()) if isinstance(value, np.ndarray) else list(value)
        if items and all(_is_real_number(x) for x in items):
            if all(isinstance(x, (numbers.Integral, np.bool_)) for x in items):
                ints = [int(x) for x in items]
                if all(_INT64_MIN <= v <= _INT64_MAX for v in ints):
                    return np.asarray(ints, dtype=np.int64)
            return np.asarray([float(x) for x in items], dtype=np.float64)
        return ",".join("" if x is None else str(_attr_value(x)) for x in items)
    return str(value)


def flatten_attrs(attrs: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten a nested mapping to netCDF-safe global attributes.

    ``{"stats": {"steps": 5}}`` -> ``{"stats_steps": 5}``; bools -> 0/1;
    None -> ""; numeric lists -> numeric arrays; other lists -> comma-joined
    strings; anything else -> ``str(value)``.  On a name collision the later
    entry wins.
    """
    out: dict[str, Any] = {}
    for key, value in attrs.items():
        name = f"{prefix}_{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(flatten_attrs(value, name))
        else:
            out[name] = _attr_value(value)
    return out


# --------------------------------------------------------------------------
# RunResult -> Dataset
# --------------------------------------------------------------------------
def _str_array(values) -> np.ndarray:
    # fixed-width unicode; xarray writes it as a netCDF4 vlen string and
    # reads it back as the same dtype (also when empty).
    return np.array([str(v) for v in values], dtype=str).reshape(-1)


def _mode_data(rec: VariableRecord) -> tuple[np.ndarray, dict[str, Any]]:
    raw = np.asarray(rec.data)
    if raw.dtype.kind == "f":
        if not np.all(np.isfinite(raw)) or not np.all(raw == np.round(raw)):
            raise ValueError(f"mode variable {rec.name!r} has non-integer values")
    elif raw.dtype.kind not in "iub":
        raise ValueError(f"mode variable {rec.name!r} has non-numeric dtype {raw.dtype}")
    data = raw.astype(np.int32)
    attrs: dict[str, Any] = {}
    if rec.flag_meanings:
        # CF: flag_meanings is a blank-separated list of words
        words = [re.sub(r"\s+", "_", str(m).strip()) or f"value_{i}"
                 for i, m in enumerate(rec.flag_meanings)]
        attrs["flag_values"] = np.arange(len(words), dtype=np.int32)
        attrs["flag_meanings"] = " ".join(words)
    return data, attrs


def to_dataset(run: RunResult) -> xr.Dataset:
    """Convert a :class:`RunResult` to a CF-style :class:`xarray.Dataset`."""
    time = np.asarray(run.time, dtype=np.float64).reshape(-1)
    nt = time.size

    data_vars: dict[str, xr.Variable] = {}
    for rec in run.variables:
        if rec.name in data_vars:
            raise ValueError(f"duplicate variable name {rec.name!r}")
        if rec.name in _RESERVED_NAMES:
            raise ValueError(f"variable name {rec.name!r} is reserved")
        if rec.kind not in KINDS:
            raise ValueError(f"variable {rec.name!r}: unknown kind {rec.kind!r}")
        if np.shape(rec.data) != (nt,):
            raise ValueError(
                f"variable {rec.name!r}: data shape {np.shape(rec.data)} != ({nt},)"
            )
        attrs: dict[str, Any] = {
            "units": rec.unit,
            "long_name": rec.long_name,
            "component": rec.component,
            "kind": rec.kind,
        }
        if rec.kind == "mode":
            data, flag_attrs = _mode_data(rec)
            attrs.update(flag_attrs)
        else:
            data = np.asarray(rec.data, dtype=np.float64)
        data_vars[rec.name] = xr.Variable(("time",), data, attrs)

    ev_time = np.asarray(run.event_time, dtype=np.float64).reshape(-1)
    ne = ev_time.size
    ev_comp = _str_array(run.event_component)
    ev_name = _str_array(run.event_name)
    if ev_comp.size != ne or ev_name.size != ne:
        raise ValueError(
            f"event log lengths differ: time {ne}, component {ev_comp.size}, "
            f"name {ev_name.size}"
        )
    data_vars["event_time"] = xr.Variable(
        ("event",), ev_time, {"units": "s", "long_name": "event time"}
    )
    data_vars["event_component"] = xr.Variable(
        ("event",), ev_comp, {"long_name": "component that raised the event"}
    )
    data_vars["event_name"] = xr.Variable(("event",), ev_name, {"long_name": "event name"})

    coords = {"time": xr.Variable(("time",), time, {"units": "s", "long_name": "time"})}
    return xr.Dataset(data_vars, coords=coords, attrs=flatten_attrs(run.attrs or {}))


# --------------------------------------------------------------------------
# netCDF I/O
# --------------------------------------------------------------------------
def _encoding_for(ds: xr.Dataset) -> dict[str, dict[str, Any]]:
    enc: dict[str, dict[str, Any]] = {}
    for name, var in ds.variables.items():
        if var.dtype.kind in "US" or var.dtype == object:
            # variable-length netCDF4 strings (no char dimension, no fill)
            enc[name] = {"dtype": str}
        elif name in ds.coords and var.dtype.kind == "f":
            enc[name] = {"_FillValue": None}  # CF: no fill value on coordinates
    return enc


def write_netcdf(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` to ``path`` atomically (temporary file beside it, then rename); on any
    failure an existing target is left untouched."""
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, mode="w", format="NETCDF4", engine="netcdf4",
                                                       encoding=_encoding_for(ds)))


def read_dataset(path: str | os.PathLike) -> xr.Dataset:
    """Read a results file fully into memory and close it."""
    with xr.open_dataset(Path(path), engine="netcdf4") as ds:
        return ds.load()

"""The results of a sweep as one labelled xarray Dataset (netCDF): the grid dimensions and samples
as coordinates, each metric and each case's status, message, hash, steps and times as variables."""

from __future__ import annotations

import collections
import datetime
import json
import os
from pathlib import Path

import numpy as np

from cosim.core.version import __version__
from cosim.core.errors import CosimError
from cosim.sweep.cases import Axis
from cosim.sweep.store import STATUS, series_dir

__all__ = ["to_dataset", "open_series"]


def to_dataset(sw, records: dict, run=None):
    """The labelled Dataset: the grid dimensions (then ``sample``), every metric, each case's
    status, message, hash, steps and times; units and attrs (sweep file, base scene, version)."""
    import xarray as xr   # heavy: loaded when a Dataset is made
    shape, dims = sw.shape, sw.dim_names
    coords = {}
    for d in sw.dims:
        if len(d.axes) == 1:
            coords[d.name] = ((d.name,), _coord(d.axes[0].values), _axis_attrs(d.axes[0]))
        else:
            coords[d.name] = ((d.name,), np.arange(d.size), {"long_name": f"index along the zipped keys of {d.name}"})
            for a in d.axes:
                coords[a.name] = ((d.name,), _coord(a.values), _axis_attrs(a))
    if sw.draws:
        coords["sample"] = (("sample",), np.arange(sw.samples), {"long_name": "Monte Carlo sample"})
        for dr in sw.draws:
            attrs = {**_axis_attrs(dr.axis), "distribution": dr.distribution,
                     **{f"distribution_{k}": v for k, v in dr.parameters.items()}, "seed": sw.seed}
            coords[dr.axis.name] = (("sample",), np.asarray(dr.axis.values), attrs)
    columns = sw.columns
    values = {c: np.full(shape, np.nan) for c in columns}
    status = np.full(shape, STATUS.index("lost"), dtype=np.int8)
    error = np.full(shape, "", dtype=object)
    hashes = np.full(shape, "", dtype=object)
    steps = np.full(shape, -1, dtype=np.int64)
    solve, wall = np.full(shape, np.nan), np.full(shape, np.nan)
    files = np.full(shape, "", dtype=object)
    col_units: dict[str, str] = {}
    for case in sw.cases:
        rec = records.get(case.hash)
        i = case.index
        hashes[i] = case.hash
        if rec is None:
            error[i] = "not run"
            continue
        status[i] = STATUS.index(rec["status"]) if rec["status"] in STATUS else STATUS.index("failed")
        notes = [f"{k}: {v}" for k, v in rec.get("notes", {}).items()] + \
            [f"warning: {w}" for w in rec.get("warnings", [])]
        error[i] = rec.get("error") or "; ".join(notes)
        steps[i] = rec.get("steps", -1)
        solve[i], wall[i] = rec.get("solve_time", np.nan), rec.get("wall_time", np.nan)
        files[i] = rec.get("series", "")
        for c in columns:
            if c in rec.get("metrics", {}):
                v = rec["metrics"][c]
                values[c][i] = np.nan if v is None else v
                col_units.setdefault(c, rec.get("units", {}).get(c, ""))
    docs = {column: metric.doc for metric, _, column in sw.metrics}
    data = {c: (dims, values[c], {"units": col_units.get(c, ""), "long_name": docs[c]}) for c in columns}
    data["status"] = (dims, status, {"long_name": "case status", "flag_values": np.arange(len(STATUS), dtype=np.int8),
                                     "flag_meanings": " ".join(STATUS)})
    data["error"] = (dims, error, {"long_name": "why a case failed or was refused; else why a metric is NaN, "
                                                "and the run's warnings"})
    data["case_hash"] = (dims, hashes, {"long_name": "key of the case's results (merged scene and version)"})
    data["steps"] = (dims, steps, {"long_name": "IDA steps", "units": "1"})
    data["solve_time"] = (dims, solve, {"long_name": "wall time inside the solver loop", "units": "s"})
    data["wall_time"] = (dims, wall, {"long_name": "wall time of the case on its worker", "units": "s"})
    if sw.series is not None:
        data["series_file"] = (dims, files, {"long_name": "time series of the case (in OUT.series/)"})
    counts = collections.Counter(STATUS[s] for s in status.reshape(-1))
    attrs = {"title": f"cosim sweep {sw.name}", "Conventions": "CF-1.10", "cosim_version": __version__,
             "sweep_name": sw.name, "sweep_description": sw.description, "sweep_path": sw.path,
             "sweep_file": sw.text,
             "base_scene_path": sw.scene_path, "base_scene": sw.scene_text,
             "base_scene_merged": json.dumps(sw.base, sort_keys=True, default=str),
             "metrics": " ".join(columns), "n_cases": len(sw.cases),
             **{f"n_{k}": counts.get(k, 0) for k in STATUS},
             "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    if run is not None:
        attrs.update(cases_computed=run.computed, cases_reused=run.reused, cluster=run.cluster,
                     sweep_wall_time=run.wall_time, sweep_compute_time=run.timings.get("compute", 0.0))
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _coord(values):
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float)
    return np.asarray([json.dumps(v) if isinstance(v, list) else str(v) for v in values], dtype=object)


def _axis_attrs(a: Axis) -> dict:
    out = {"scene_key": a.key}
    if a.unit and a.kind in ("number", "list"):
        out["units"] = a.unit
    return out


def open_series(path: str | os.PathLike, **kwargs):
    """All cases' time series as one Dataset (``xarray.open_mfdataset`` over the files of the
    index, concatenated along ``case`` with each case's sweep coordinates). ``path``: the sweep's
    results file or its ``OUT.series/index.json``."""
    import xarray as xr   # heavy: loaded when a Dataset is made
    path = Path(path)
    index = path if path.name == "index.json" else series_dir(path) / "index.json"
    try:
        spec = json.loads(index.read_text())
    except (OSError, ValueError) as exc:
        raise CosimError(f"cannot read the series index {index}: {exc}") from None
    files = [index.parent / f for f in spec["files"]]
    if not files:
        raise CosimError(f"{index} lists no time series (no case finished)")
    kwargs.setdefault("combine", "nested")
    kwargs.setdefault("concat_dim", spec.get("concat_dim", "case"))
    kwargs.setdefault("engine", "netcdf4")
    return xr.open_mfdataset(files, **kwargs)

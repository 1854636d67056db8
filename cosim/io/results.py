"""Run results: in-memory records, conversion to xarray, netCDF I/O (streamed and atomic).

This is the only module of :mod:`cosim` that imports xarray / netCDF4. Writing a file and reading
one back a variable at a time (:class:`StoredResult`) need netCDF4 only; xarray (~0.3 s to import)
is imported by the functions that make or open a Dataset.

Every results file is written by one writer, :class:`StreamWriter`, with the netCDF4 library
directly: a long run appends its rows as they come (memory does not grow with the duration),
a short one (:func:`write_netcdf` of a :class:`RunResult` or of a Dataset) goes through the same
writer, so both produce the same layout:

- dimensions ``time`` (unlimited), ``event`` (unlimited), ``strlen`` (characters of the event
  strings) and, for each array variable ``X`` of n values per time, ``X_index`` (n);
- coordinate ``time`` (float64, ``units = "s"``, no fill value);
- one variable per state, algebraic and output (float64, ``_FillValue`` NaN; int32 for integer
  outputs) and per mode (int32, CF ``flag_values``/``flag_meanings``), each with ``units``, ``long_name``,
  ``component`` and ``kind``; chunked along time, optionally zlib-compressed;
- the event log: ``event_time`` (s), ``event_component`` and ``event_name`` as UTF-8 char arrays
  ``(event, strlen)`` (CF 2.2; read back as strings);
- global attributes: ``Conventions = "CF-1.10"`` and the run's attributes, flattened.

The file is written under a temporary name beside the target (``.<name>.<random>.cosim-tmp``)
and renamed onto it when complete; an interrupted writer keeps what it has as
``<stem>.partial.nc``.
"""

from __future__ import annotations

import numbers
import os
import re
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

import netCDF4
import numpy as np

from cosim.io.files import check_target, discard, publish, temporary_path
from cosim.io.records import RunResult, VariableRecord, VariableSpec  # noqa: F401  (re-exported)

if TYPE_CHECKING:
    import xarray as xr

__all__ = [
    "VariableRecord",
    "VariableSpec",
    "RunResult",
    "StreamWriter",
    "to_dataset",
    "write_netcdf",
    "read_dataset",
    "open_results",
    "StoredResult",
    "partial_path",
    "flatten_attrs",
    "CONVENTIONS",
    "TIME_ATTRS",
    "DEFAULT_CHUNK",
    "EVENT_STRLEN",
]

CONVENTIONS = "CF-1.10"
KINDS = ("state", "algebraic", "output", "mode")
DTYPES = ("f8", "i4")
DEFAULT_CHUNK = 4096  # rows per chunk along time
EVENT_STRLEN = 64  # bytes (UTF-8) per event string; longer names are rejected, never cut
STRLEN_DIM = "strlen"
# The time coordinate: simulated seconds since the start of the run. CF 4.4 requires a
# reference time ("s since <date>") for a coordinate marked standard_name "time" or axis "T";
# a simulation has no calendar epoch (a made-up one would make every CF reader, xarray
# included, turn the times into dates), so the coordinate carries units "s" without either mark.
TIME_ATTRS = {
    "units": "s",
    "long_name": "time",
    "comment": "simulated time since the start of the run (no calendar epoch)",
}
EVENT_TIME_ATTRS = {"units": "s", "long_name": "event time"}
EVENT_COMPONENT_ATTRS = {"long_name": "component that raised the event"}
EVENT_NAME_ATTRS = {"long_name": "event name"}
_EVENT_VARS = ("event_time", "event_component", "event_name")
_RESERVED_NAMES = ("time", "event", STRLEN_DIM) + _EVENT_VARS
_INT64_MIN, _INT64_MAX = np.iinfo(np.int64).min, np.iinfo(np.int64).max
_INT32_MIN, _INT32_MAX = np.iinfo(np.int32).min, np.iinfo(np.int32).max
_EVENT_CHUNK = 256  # events per chunk (a chunk of a string variable: 256 x event_strlen bytes)
_MAX_CHUNK_BYTES = 1 << 20  # array variables: at most ~1 MiB per chunk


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


def _global_attrs(attrs: Mapping[str, Any] | None) -> dict[str, Any]:
    """``Conventions`` first (always ours), then the flattened run attributes."""
    flat = flatten_attrs(attrs or {})
    flat.pop("Conventions", None)
    return {"Conventions": CONVENTIONS, **flat}


# --------------------------------------------------------------------------
# variables: specs, attributes, data checks
# --------------------------------------------------------------------------
def _flag_attrs(flag_meanings: Sequence[str]) -> dict[str, Any]:
    if not flag_meanings:
        return {}
    # CF: flag_meanings is a blank-separated list of words
    words = [re.sub(r"\s+", "_", str(m).strip()) or f"value_{i}" for i, m in enumerate(flag_meanings)]
    return {"flag_values": np.arange(len(words), dtype=np.int32), "flag_meanings": " ".join(words)}


def _var_attrs(spec: VariableSpec) -> dict[str, Any]:
    attrs: dict[str, Any] = {"units": spec.unit, "long_name": spec.long_name,
                             "component": spec.component, "kind": spec.kind}
    if spec.kind == "mode":
        attrs.update(_flag_attrs(spec.flag_meanings))
    return attrs


def _index_dim(name: str) -> str:
    return f"{name}_index"


def _check_specs(specs: Sequence[VariableSpec]) -> None:
    names = [s.name for s in specs]
    problems: list[str] = []
    seen: set[str] = set()
    for s in specs:
        if not isinstance(s, VariableSpec):
            raise TypeError(f"expected VariableSpec, got {type(s).__name__}")
        if not s.name or not isinstance(s.name, str):
            problems.append(f"variable name {s.name!r} is empty or not a string")
        if s.name in seen:
            problems.append(f"duplicate variable name {s.name!r}")
        seen.add(s.name)
        if s.name in _RESERVED_NAMES:
            problems.append(f"variable name {s.name!r} is reserved")
        if s.kind not in KINDS:
            problems.append(f"variable {s.name!r}: unknown kind {s.kind!r} (expected one of {', '.join(KINDS)})")
        if s.dtype not in DTYPES:
            problems.append(f"variable {s.name!r}: dtype {s.dtype!r} is not 'f8' or 'i4'")
        if s.kind == "mode" and s.dtype != "i4":
            problems.append(f"mode variable {s.name!r} must have dtype 'i4', not {s.dtype!r}")
        if s.size is not None and (isinstance(s.size, bool) or not isinstance(s.size, numbers.Integral)
                                   or s.size < 1):
            problems.append(f"variable {s.name!r}: size {s.size!r} is not None or a positive int")
        if s.size is not None and _index_dim(s.name) in names:
            problems.append(f"variable {_index_dim(s.name)!r} clashes with the index dimension of "
                            f"array variable {s.name!r}")
    if problems:
        raise ValueError("; ".join(problems))


def _as_int32(name: str, raw: Any) -> np.ndarray:
    raw = np.asarray(raw)
    if raw.dtype.kind == "f":
        if not np.all(np.isfinite(raw)) or not np.all(raw == np.round(raw)):
            raise ValueError(f"integer variable {name!r} has non-integer values")
    elif raw.dtype.kind not in "iub":
        raise ValueError(f"integer variable {name!r} has non-numeric dtype {raw.dtype}")
    if raw.size and raw.dtype.kind != "b" and (raw.min() < _INT32_MIN or raw.max() > _INT32_MAX):
        raise ValueError(f"integer variable {name!r} has values outside int32")
    return raw.astype(np.int32)


def _column(spec: VariableSpec, raw: Any, k: int) -> np.ndarray:
    shape = (k,) if spec.size is None else (k, int(spec.size))
    if np.shape(raw) != shape:
        raise ValueError(f"variable {spec.name!r}: data shape {np.shape(raw)} != {shape}")
    if spec.dtype == "i4":
        return _as_int32(spec.name, raw)
    try:
        return np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"variable {spec.name!r}: data is not numeric ({exc})") from None


def _check_strings(values: Iterable[Any], strlen: int, what: str) -> np.ndarray:
    """``values`` as a unicode array for a char variable of ``strlen`` bytes (netCDF4 encodes
    it with the variable's ``_Encoding``, UTF-8); a longer string is an error, not cut."""
    texts = [str(v) for v in values]
    too_long = [x for x in texts if len(x.encode("utf-8")) > strlen]
    if too_long:
        raise ValueError(f"{what} {too_long[0]!r} is longer than {strlen} bytes (UTF-8); "
                         f"give the writer a larger event_strlen")
    return np.array(texts, dtype=f"U{strlen}").reshape(-1)


def partial_path(path: str | os.PathLike) -> Path:
    """Where an interrupted write of ``path`` keeps its rows: ``OUT.nc`` -> ``OUT.partial.nc``."""
    path = Path(path)
    return path.with_name(path.stem + ".partial.nc")


# --------------------------------------------------------------------------
# the streamed writer
# --------------------------------------------------------------------------
class _State:
    """What the finaliser of a StreamWriter needs (not the writer itself)."""
    __slots__ = ("ds", "tmp", "partial", "rows", "done", "result")

    def __init__(self, tmp: Path, partial: Path):
        self.ds: netCDF4.Dataset | None = None
        self.tmp, self.partial = tmp, partial
        self.rows = 0
        self.done = False
        self.result: Path | None = None


def _close_quietly(state: _State) -> None:
    ds, state.ds = state.ds, None
    if ds is not None:
        try:
            ds.close()
        except Exception:  # noqa: BLE001  (the file is being given up or kept as it is)
            pass


def _finalize(state: _State) -> None:
    """A writer collected (or the interpreter leaving) without close(): keep its rows as the
    partial file, or remove it, like close(final=False)."""
    if state.done:
        return
    state.done = True
    _close_quietly(state)
    try:
        if state.rows > 0:
            publish(state.tmp, state.partial)
        else:
            discard(state.tmp)
    except OSError:
        discard(state.tmp)


def _small_cache(var, chunks) -> None:
    """A chunk cache of a few chunks per variable: rows are appended once and never re-read, and
    netCDF-C's default cache (16 MiB per variable) would make memory grow with the run's length
    until every variable's cache is full (measured: +300 MB over 10^4 cycles)."""
    size = 8 * int(np.prod(chunks))
    var.set_var_chunk_cache(size=4 * size, nelems=7, preemption=1.0)


class StreamWriter:
    """Write a run's results to netCDF chunk by chunk, as they are computed.

    ``variables`` is a sequence of :class:`~cosim.io.records.VariableSpec`; ``attrs`` the (nested)
    global attributes, flattened with :func:`flatten_attrs`. The file is created at once under a
    temporary name beside ``path`` (``.<name>.<random>.cosim-tmp``); :meth:`append` writes each
    block of rows immediately (nothing of the run is buffered) and syncs the file every ``chunk``
    rows, so even the temporary file of a killed process holds the rows up to the last sync.

    ``close()`` (or leaving a ``with`` block normally) renames the file onto ``path``;
    ``close(final=False)`` (or an exception in the ``with`` block, which is re-raised) keeps the
    rows written so far as ``<stem>.partial.nc``, or removes the file if it holds no row;
    :meth:`abort` removes it. A writer dropped without being closed is treated like
    ``close(final=False)``. No temporary file stays behind.

    ``compression=True``: zlib level 4 with shuffle. ``chunk``: rows per chunk along time
    (array variables: fewer, at most ~1 MiB a chunk). ``event_strlen``: bytes per event string
    (component and event names); a longer name is rejected with ValueError, never truncated.
    """

    def __init__(self, path: str | os.PathLike, variables: Sequence[VariableSpec],
                 attrs: Mapping[str, Any] | None = None, *, compression: bool = False,
                 chunk: int = DEFAULT_CHUNK, event_strlen: int = EVENT_STRLEN,
                 _var_attrs: Mapping[str, Mapping[str, Any]] | None = None,
                 _event_chunk: int = _EVENT_CHUNK):
        specs = tuple(variables)
        _check_specs(specs)
        if isinstance(chunk, bool) or not isinstance(chunk, numbers.Integral) or chunk < 1:
            raise ValueError(f"chunk must be a positive int, not {chunk!r}")
        if isinstance(event_strlen, bool) or not isinstance(event_strlen, numbers.Integral) or event_strlen < 1:
            raise ValueError(f"event_strlen must be a positive int, not {event_strlen!r}")
        self.path = Path(path)
        self.partial_path = partial_path(self.path)
        self.variables = specs
        self.chunk = int(chunk)
        self.event_strlen = int(event_strlen)
        self.compression = bool(compression)
        self._event_chunk = max(1, int(_event_chunk))
        self._specs = {s.name: s for s in specs}
        self._last_time = -np.inf
        self._synced = 0
        self._n_events = 0
        check_target(self.path)
        check_target(self.partial_path, "partial results")
        self._state = _State(temporary_path(self.path), self.partial_path)
        self._finalizer = weakref.finalize(self, _finalize, self._state)
        try:
            self._create(attrs, _var_attrs or {})
        except BaseException:
            self.abort()
            raise

    # -- creation ------------------------------------------------------------
    def _filters(self) -> dict[str, Any]:  # noqa: D401
        if self.compression:
            return {"compression": "zlib", "complevel": 4, "shuffle": True}
        return {"compression": None}

    def _create(self, attrs, var_attrs) -> None:
        st = self._state
        st.ds = ds = netCDF4.Dataset(st.tmp, "w", format="NETCDF4", clobber=True)
        ds.set_auto_mask(False)
        for name, value in _global_attrs(attrs).items():
            ds.setncattr(name, value)
        ds.createDimension("time", None)
        ds.createDimension("event", None)
        ds.createDimension(STRLEN_DIM, self.event_strlen)
        f = self._filters()
        t = ds.createVariable("time", "f8", ("time",), fill_value=False, chunksizes=(self.chunk,), **f)
        _small_cache(t, (self.chunk,))
        t.setncatts(TIME_ATTRS)
        self._vars = {}
        for spec in self.variables:
            if spec.size is None:
                dims, chunks = ("time",), (self.chunk,)
            else:
                n = int(spec.size)
                ds.createDimension(_index_dim(spec.name), n)
                rows = max(1, min(self.chunk, _MAX_CHUNK_BYTES // (8 * n)))
                dims, chunks = ("time", _index_dim(spec.name)), (rows, n)
            fill = np.nan if spec.dtype == "f8" else None
            v = ds.createVariable(spec.name, spec.dtype, dims, fill_value=fill, chunksizes=chunks, **f)
            _small_cache(v, chunks)
            extra = var_attrs.get(spec.name)
            v.setncatts(dict(_var_attrs(spec) if extra is None else extra))
            self._vars[spec.name] = v
        et = ds.createVariable("event_time", "f8", ("event",), fill_value=np.nan,
                               chunksizes=(self._event_chunk,), **f)
        et.setncatts(EVENT_TIME_ATTRS)
        self._event_vars = [et]
        for name, a in (("event_component", EVENT_COMPONENT_ATTRS), ("event_name", EVENT_NAME_ATTRS)):
            v = ds.createVariable(name, "S1", ("event", STRLEN_DIM),
                                  chunksizes=(self._event_chunk, self.event_strlen), **f)
            v.setncatts({**a, "_Encoding": "utf-8"})
            self._event_vars.append(v)
        self._time = t
        ds.sync()

    # -- state ---------------------------------------------------------------
    @property
    def temporary_path(self) -> Path:
        """The file being written (gone once the writer is closed)."""
        return self._state.tmp

    @property
    def rows(self) -> int:
        """Time rows written so far."""
        return self._state.rows

    @property
    def n_events(self) -> int:
        return self._n_events

    @property
    def closed(self) -> bool:
        return self._state.done

    def _open_ds(self) -> netCDF4.Dataset:
        if self._state.done or self._state.ds is None:
            raise ValueError(f"the writer of {self.path} is closed")
        return self._state.ds

    # -- writing -------------------------------------------------------------
    def append(self, t, columns: Mapping[str, Any]) -> None:
        """Append ``k`` time rows: ``t`` (k,) in s, non-decreasing and after the rows already
        written; ``columns`` maps every variable name to an array of shape (k,) or (k, size).
        Everything is checked before anything is written."""
        ds = self._open_ds()
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 1:
            raise ValueError(f"time must be 1-D, got shape {t.shape}")
        k = t.size
        missing = [n for n in self._specs if n not in columns]
        unknown = [n for n in columns if n not in self._specs]
        if missing or unknown:
            raise ValueError("columns do not match the variables:"
                             + (f" missing {', '.join(missing)}" if missing else "")
                             + (f" unknown {', '.join(map(str, unknown))}" if unknown else ""))
        if k == 0:
            return
        if not np.all(np.isfinite(t)):
            raise ValueError("time values must be finite")
        if t[0] < self._last_time or np.any(np.diff(t) < 0):
            raise ValueError(f"time must not decrease (last written {self._last_time:g} s, "
                             f"new block starts at {t[0]:g} s)")
        data = {n: _column(s, columns[n], k) for n, s in self._specs.items()}
        i0 = self._state.rows
        for name, values in data.items():
            self._vars[name][i0:i0 + k] = values
        self._time[i0:i0 + k] = t  # last: a block cut short by an I/O error has no time values
        self._state.rows = i0 + k
        self._last_time = float(t[-1])
        if self._synced == 0 or self._state.rows - self._synced >= self.chunk:
            self.flush()

    def flush(self) -> None:
        """Sync the file to disk now (append() does it every ``chunk`` rows)."""
        self._open_ds().sync()
        self._synced = self._state.rows

    def append_events(self, times, components: Sequence[str], names: Sequence[str]) -> None:
        """Append events to the log (their times in s, the components and event names)."""
        self._open_ds()
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        comps, evs = list(components), list(names)
        if not (len(comps) == len(evs) == times.size):
            raise ValueError(f"event log lengths differ: time {times.size}, component {len(comps)}, "
                             f"name {len(evs)}")
        if times.size == 0:
            return
        c = _check_strings(comps, self.event_strlen, "event component")
        e = _check_strings(evs, self.event_strlen, "event name")
        i0 = self._n_events
        et, ec, en = self._event_vars
        ec[i0:i0 + times.size] = c
        en[i0:i0 + times.size] = e
        et[i0:i0 + times.size] = times
        self._n_events = i0 + times.size

    def set_events(self, times, components: Sequence[str], names: Sequence[str]) -> None:
        """Write the whole event log (replacing what was appended; it cannot get shorter:
        ``event`` is an unlimited dimension)."""
        self._open_ds()
        m = np.asarray(times).reshape(-1).size
        if m < self._n_events:
            raise ValueError(f"the event log already holds {self._n_events} events; "
                             f"set_events() cannot shorten it to {m}")
        n_before = self._n_events
        self._n_events = 0
        try:
            self.append_events(times, components, names)
        except BaseException:
            self._n_events = n_before
            raise

    def update_attrs(self, attrs: Mapping[str, Any]) -> None:
        """Set (nested, flattened) global attributes, e.g. final statistics and status.
        ``Conventions`` stays ours."""
        ds = self._open_ds()
        for name, value in flatten_attrs(attrs).items():
            if name != "Conventions":
                ds.setncattr(name, value)

    # -- ending --------------------------------------------------------------
    def close(self, final: bool = True) -> Path | None:
        """Close the file. ``final``: rename it onto ``path`` and return ``path``. Otherwise
        (a failure, an interrupt) rename it to ``<stem>.partial.nc`` and return that if it holds
        at least one time row, else remove it and return None. A second call does nothing."""
        st = self._state
        if st.done:
            return st.result
        self._finalizer.detach()
        st.done = True
        try:
            ds, st.ds = st.ds, None
            ds.close()
            if final:
                st.result = publish(st.tmp, self.path)
            elif st.rows > 0:
                st.result = publish(st.tmp, self.partial_path)
            else:
                discard(st.tmp)
        except BaseException:
            discard(st.tmp)
            raise
        return st.result

    def abort(self) -> None:
        """Give up: close and remove the temporary file (a finished file is left alone)."""
        st = self._state
        if st.done:
            return
        self._finalizer.detach()
        st.done = True
        _close_quietly(st)
        discard(st.tmp)

    def __enter__(self) -> StreamWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.close(final=exc_type is None)
        return False

    def __repr__(self) -> str:
        state = "closed" if self.closed else f"{self.rows} rows, {self.n_events} events"
        return f"<StreamWriter {self.path} ({len(self.variables)} variables, {state})>"


# --------------------------------------------------------------------------
# RunResult -> Dataset (in memory)
# --------------------------------------------------------------------------
def _str_array(values) -> np.ndarray:
    return np.array([str(v) for v in values], dtype=str).reshape(-1)


def _check_run(run: RunResult) -> np.ndarray:
    time = np.asarray(run.time, dtype=np.float64).reshape(-1)
    nt = time.size
    for rec in run.variables:
        shape = np.shape(rec.data)
        if not (shape == (nt,) or (len(shape) == 2 and shape[0] == nt and shape[1] >= 1)):
            raise ValueError(f"variable {rec.name!r}: data shape {shape} != ({nt},) or ({nt}, n)")
    _check_specs([_spec_of(r) for r in run.variables])  # names, kinds (as the writer checks them)
    ne = np.asarray(run.event_time).reshape(-1).size
    if len(run.event_component) != ne or len(run.event_name) != ne:
        raise ValueError(f"event log lengths differ: time {ne}, component {len(run.event_component)}, "
                         f"name {len(run.event_name)}")
    return time


def _spec_of(rec: VariableRecord) -> VariableSpec:
    """The spec of a record: modes and integer data (e.g. an integer output) are int32, as the
    simulator streams them; everything else float64."""
    shape = np.shape(rec.data)
    integer = rec.kind == "mode" or np.asarray(rec.data).dtype.kind in "iub"
    return VariableSpec(rec.name, rec.component, rec.unit, rec.long_name, rec.kind,
                        dtype="i4" if integer else "f8",
                        flag_meanings=tuple(rec.flag_meanings),
                        size=None if len(shape) == 1 else int(shape[1]))


def to_dataset(run: RunResult) -> xr.Dataset:
    """Convert a :class:`RunResult` to a CF-style :class:`xarray.Dataset` (the layout of the
    files: see the module documentation)."""
    import xarray as xr   # deferred: heavy, and a streamed run needs no Dataset
    time = _check_run(run)
    data_vars: dict[str, xr.Variable] = {}
    for rec in run.variables:
        spec = _spec_of(rec)
        dims = ("time",) if spec.size is None else ("time", _index_dim(spec.name))
        data_vars[rec.name] = xr.Variable(dims, _column(spec, rec.data, time.size), _var_attrs(spec))
    data_vars["event_time"] = xr.Variable(("event",), np.asarray(run.event_time, dtype=np.float64).reshape(-1),
                                          dict(EVENT_TIME_ATTRS))
    data_vars["event_component"] = xr.Variable(("event",), _str_array(run.event_component),
                                               dict(EVENT_COMPONENT_ATTRS))
    data_vars["event_name"] = xr.Variable(("event",), _str_array(run.event_name), dict(EVENT_NAME_ATTRS))
    coords = {"time": xr.Variable(("time",), time, dict(TIME_ATTRS))}
    return xr.Dataset(data_vars, coords=coords, attrs=_global_attrs(run.attrs))


# --------------------------------------------------------------------------
# netCDF I/O
# --------------------------------------------------------------------------
def _plan_run(run: RunResult):
    time = _check_run(run)
    specs = [_spec_of(r) for r in run.variables]
    data = {r.name: r.data for r in run.variables}
    events = (np.asarray(run.event_time, dtype=np.float64).reshape(-1),
              [str(c) for c in run.event_component], [str(n) for n in run.event_name])
    return time, specs, (lambda name, i0, i1: data[name][i0:i1]), events, run.attrs or {}, None


def _plan_dataset(ds: xr.Dataset):
    if "time" not in ds.variables or ds["time"].dims != ("time",):
        raise ValueError("not a cosim results dataset: no 1-D 'time' coordinate")
    time = np.asarray(ds["time"].values)
    if time.dtype.kind not in "fiu":
        raise ValueError(f"not a cosim results dataset: time has dtype {time.dtype}")
    time = time.astype(np.float64)
    problems, specs, var_attrs = [], [], {}
    for name in ds.variables:
        var = ds.variables[name]
        if name == "time" or name in _EVENT_VARS:
            if name in _EVENT_VARS and var.dims != ("event",):
                problems.append(f"{name} has dims {var.dims}, expected ('event',)")
            continue
        name = str(name)
        size = None
        if var.dims == ("time", _index_dim(name)):
            size = int(var.shape[1])
        elif var.dims != ("time",):
            problems.append(f"variable {name!r} has dims {var.dims}, expected ('time',) or "
                            f"('time', '{_index_dim(name)}')")
            continue
        if var.dtype.kind in "iub":
            dtype = "i4"
        elif var.dtype.kind == "f":
            dtype = "f8"
        else:
            problems.append(f"variable {name!r} has dtype {var.dtype}, expected a number")
            continue
        a = var.attrs
        kind = str(a.get("kind", "output"))
        meanings = tuple(str(a.get("flag_meanings", "")).split())
        specs.append(VariableSpec(name, str(a.get("component", "")), str(a.get("units", "")),
                                  str(a.get("long_name", "")), kind, dtype, meanings, size))
        var_attrs[name] = {k: v for k, v in a.items() if not str(k).startswith("_")}
    if problems:
        raise ValueError("not a cosim results dataset: " + "; ".join(problems))

    def strings(name):
        return [str(v) for v in np.asarray(ds[name].values).reshape(-1)] if name in ds.variables else []
    ev_time = (np.asarray(ds["event_time"].values, dtype=np.float64).reshape(-1)
               if "event_time" in ds.variables else np.empty(0))
    events = (ev_time, strings("event_component"), strings("event_name"))
    return (time, specs, (lambda name, i0, i1: ds.variables[name][i0:i1].values), events,
            dict(ds.attrs), var_attrs)


def write_netcdf(data: xr.Dataset | RunResult, path: str | os.PathLike, *,
                 compression: bool = False, chunk: int = DEFAULT_CHUNK) -> Path:
    """Write a :class:`RunResult` or a results Dataset (:func:`to_dataset`, :func:`read_dataset`,
    :func:`open_results`) to ``path`` atomically, through :class:`StreamWriter` (so the file is
    the same as a streamed one), ``chunk`` rows at a time (a lazily opened Dataset is never
    loaded whole; a run shorter than ``chunk`` is stored in one chunk of its length). On any failure nothing is left: no temporary file, no partial file, and an
    existing ``path`` is untouched."""
    import xarray as xr   # deferred: heavy, and a streamed run needs no Dataset
    if isinstance(data, RunResult):
        time, specs, block, events, attrs, var_attrs = _plan_run(data)
    elif isinstance(data, xr.Dataset):
        time, specs, block, events, attrs, var_attrs = _plan_dataset(data)
    else:
        raise TypeError(f"write_netcdf takes a RunResult or an xarray.Dataset, not {type(data).__name__}")
    ev_time, ev_comp, ev_name = events
    longest = max((len(s.encode("utf-8")) for s in (*ev_comp, *ev_name)), default=0)
    if isinstance(chunk, numbers.Integral) and not isinstance(chunk, bool) and 0 < time.size < chunk:
        chunk = int(time.size)  # the length is known: no chunk larger than the data (file size)
    writer = StreamWriter(path, specs, attrs, compression=compression, chunk=chunk,
                          event_strlen=max(EVENT_STRLEN, longest), _var_attrs=var_attrs,
                          _event_chunk=min(_EVENT_CHUNK, max(1, ev_time.size)))
    try:
        for i0 in range(0, time.size, writer.chunk):
            i1 = min(i0 + writer.chunk, time.size)
            writer.append(time[i0:i1], {s.name: block(s.name, i0, i1) for s in specs})
        writer.set_events(ev_time, ev_comp, ev_name)
        return writer.close()
    except BaseException:
        writer.abort()
        raise


def open_results(path: str | os.PathLike, chunks=None) -> xr.Dataset:
    """Open a results file lazily (nothing is read until used; close it when done).
    ``chunks`` gives dask arrays (needs dask): ``{}`` the chunks stored in the file,
    ``{"time": n}`` with n a multiple of the stored ``chunk`` rows (xarray warns otherwise).
    The event strings come back as object arrays of str."""
    import xarray as xr   # deferred: heavy, and a streamed run needs no Dataset
    return xr.open_dataset(Path(path), engine="netcdf4", chunks=chunks)


def read_dataset(path: str | os.PathLike) -> xr.Dataset:
    """Read a results file fully into memory and close it (the event strings as unicode arrays)."""
    import xarray as xr   # deferred: heavy, and a streamed run needs no Dataset
    with xr.open_dataset(Path(path), engine="netcdf4") as ds:
        ds = ds.load()
    strings = {name: ds[name].astype(str) for name in ds.data_vars if ds[name].dtype == object}
    return ds.assign(strings) if strings else ds


def from_dataset(ds: xr.Dataset) -> RunResult:
    """A results file read back as a RunResult (the inverse of :func:`to_dataset`)."""
    records = []
    for name, var in ds.data_vars.items():
        if name in _RESERVED_NAMES or "time" not in var.dims:
            continue
        meanings = tuple(str(var.attrs.get("flag_meanings", "")).split()) if var.attrs.get("kind") == "mode" else ()
        records.append(VariableRecord(name, str(var.attrs.get("component", "")), str(var.attrs.get("units", "")),
                                      str(var.attrs.get("long_name", "")), str(var.attrs.get("kind", "output")),
                                      np.asarray(var.values), meanings))
    ev_t = np.asarray(ds["event_time"].values, dtype=float) if "event_time" in ds else np.zeros(0)
    comps = tuple(str(x) for x in np.asarray(ds["event_component"].values)) if "event_component" in ds else ()
    names = tuple(str(x) for x in np.asarray(ds["event_name"].values)) if "event_name" in ds else ()
    return RunResult(time=np.asarray(ds["time"].values, dtype=float), variables=tuple(records), event_time=ev_t,
                     event_component=comps, event_name=names, attrs=dict(ds.attrs))


class StoredResult:
    """A results file read the way a :class:`RunResult` is used, one variable at a time: ``time``,
    the event log and ``attrs`` are read when it is opened, ``result[name]`` reads that variable's
    column when asked (each read opens and closes the file). The summaries and findings of
    ``cosim run`` come from it, so memory holds a few columns of a long run, never all of them.

    Values are as :func:`read_dataset` then :func:`from_dataset` give them (float64 and int32
    columns, NaN where nothing was written, the event strings as str).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        with self._open() as ds:
            self.time = np.asarray(ds.variables["time"][:], dtype=float)
            self.variable_names = tuple(name for name, var in ds.variables.items()
                                        if name not in _RESERVED_NAMES and "time" in var.dimensions)
            self.event_time, self.event_component, self.event_name = _stored_events(ds)
            self.attrs = {name: ds.getncattr(name) for name in ds.ncattrs()}

    def _open(self) -> netCDF4.Dataset:
        ds = netCDF4.Dataset(self.path, "r")
        ds.set_auto_mask(False)   # the NaN fill stays NaN, as xarray decodes it
        return ds

    def __getitem__(self, name: str) -> np.ndarray:
        """The data of variable ``name`` ("component.variable"), read from the file."""
        if name not in self.variable_names:
            raise KeyError(f"no variable {name!r} (has: {', '.join(self.variable_names)})")
        with self._open() as ds:
            return np.asarray(ds.variables[name][:])

    def __repr__(self) -> str:
        return f"<StoredResult {self.path} ({len(self.variable_names)} variables, {self.time.size} rows)>"


def _stored_events(ds: netCDF4.Dataset) -> tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]:
    """The event log of an open results file (times in s, components, names)."""
    def strings(name):
        if name not in ds.variables:
            return ()
        return tuple(str(x) for x in np.asarray(ds.variables[name][:]).reshape(-1))
    times = (np.asarray(ds.variables["event_time"][:], dtype=float) if "event_time" in ds.variables
             else np.zeros(0))
    return times, strings("event_component"), strings("event_name")

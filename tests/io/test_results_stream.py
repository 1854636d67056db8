"""Streamed results (StreamWriter), the file layout shared with the in-memory path, partial
files, memory use, and CF conventions (with the CF checker when it is installed)."""

from __future__ import annotations

import gc
import importlib.util
import os
import signal
import subprocess
import sys
import textwrap
import tracemalloc
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

from cosim.io import results
from cosim.io.records import RunResult, VariableRecord, VariableSpec
from cosim.io.results import StreamWriter, open_results, read_dataset, to_dataset, write_netcdf

from test_results import SCENE, make_run

ROOT = Path(__file__).resolve().parents[2]
HAVE_DASK = importlib.util.find_spec("dask") is not None


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------
def specs_of(run: RunResult) -> list[VariableSpec]:
    return [results._spec_of(r) for r in run.variables]


def stream(run: RunResult, path, blocks, *, events_at_end=False, **kw) -> Path:
    """Write ``run`` through a StreamWriter in appends of the given block sizes (cycled),
    events appended as their time is passed (or set at the end), attrs updated at the end."""
    attrs = dict(run.attrs)
    final = {k: attrs.pop(k) for k in ("stats", "status") if k in attrs}
    nt = len(run.time)
    with StreamWriter(path, specs_of(run), attrs, **kw) as w:
        i0, b, ev_done = 0, 0, 0
        while i0 < nt:
            i1 = min(nt, i0 + blocks[b % len(blocks)])
            w.append(run.time[i0:i1], {r.name: r.data[i0:i1] for r in run.variables})
            if not events_at_end:
                k = int(np.searchsorted(run.event_time, run.time[i1 - 1], side="right"))
                if k > ev_done:
                    w.append_events(run.event_time[ev_done:k], run.event_component[ev_done:k],
                                    run.event_name[ev_done:k])
                    ev_done = k
            i0, b = i1, b + 1
        if events_at_end:
            w.set_events(run.event_time, run.event_component, run.event_name)
        else:
            w.append_events(run.event_time[ev_done:], run.event_component[ev_done:],
                            run.event_name[ev_done:])
        w.update_attrs(final)
    return Path(path)


def layout(path, chunking=True) -> dict:
    """Everything about a file but its name: dimensions, variables (dtype, dims, attributes,
    chunking unless told not to, filters) and global attributes, in order."""
    def attrs(obj):
        out = {}
        for name in obj.ncattrs():
            v = obj.getncattr(name)
            out[name] = (type(v).__name__, repr(np.asarray(v).tolist()), np.asarray(v).dtype.str)  # NaN == NaN
        return out
    with netCDF4.Dataset(path) as f:
        return {
            "dims": [(d.name, len(d), d.isunlimited()) for d in f.dimensions.values()],
            "vars": [(v.name, v.dtype.str, v.dimensions, attrs(v), v.chunking() if chunking else None,
                      v.filters()) for v in f.variables.values()],
            "attrs": attrs(f),
            "format": f.data_model,
        }


def leftovers(folder) -> list[str]:
    return sorted(p.name for p in Path(folder).iterdir() if p.name.endswith(".cosim-tmp"))


def long_run(nt=10_007, n=168) -> RunResult:
    """The test run over more rows, plus an array variable of n values per time."""
    base = make_run(nt)
    t = base.time
    lattice = np.sin(np.outer(t, np.arange(1, n + 1)))
    recs = base.variables + (VariableRecord("lattice.u", "lattice", "m", "node displacements",
                                            "state", lattice),)
    ev_t = np.array([0.1, 0.3, 0.30001, 0.7, 0.99])
    ev = (ev_t, ("valve", "valve", "finger", "finger", "valve"),
          ("snap_open", "snap_close", "contact", "release", "snap_open"))
    return RunResult(t, recs, *ev, base.attrs)


# --------------------------------------------------------------------------
# the streamed file is the in-memory file
# --------------------------------------------------------------------------
@pytest.mark.parametrize("events_at_end", [False, True])
def test_many_appends_equal_the_in_memory_path(tmp_path, events_at_end):
    run = long_run()
    streamed = stream(run, tmp_path / "streamed.nc", [1, 7, 64, 1000, 3], events_at_end=events_at_end)
    whole = write_netcdf(to_dataset(run), tmp_path / "whole.nc")
    # the same layout, attribute types included; only the event log's chunks differ (the
    # in-memory path knows its length)
    assert layout(streamed, chunking=False) == layout(whole, chunking=False)
    with netCDF4.Dataset(streamed) as s, netCDF4.Dataset(whole) as w:
        for name in s.variables:
            if name not in ("event_time", "event_component", "event_name"):
                assert s[name].chunking() == w[name].chunking(), name
        assert s["time"].chunking() == [results.DEFAULT_CHUNK]
        assert w["event_name"].chunking() == [len(run.event_time), results.EVENT_STRLEN]

    back = read_dataset(streamed)
    xr.testing.assert_identical(back, read_dataset(whole))
    xr.testing.assert_identical(back, to_dataset(run))
    for rec in run.variables:
        np.testing.assert_array_equal(back[rec.name].values, rec.data)
    assert back["valve.state"].dtype == np.int32
    assert back["actuator.pressure"].dtype == np.float64
    assert back["valve.state"].attrs["flag_meanings"] == "closed open"
    np.testing.assert_array_equal(back["valve.state"].attrs["flag_values"], [0, 1])
    assert back["valve.state"].attrs["flag_values"].dtype == np.int32
    np.testing.assert_array_equal(back["event_time"].values, run.event_time)
    assert list(back["event_component"].values) == list(run.event_component)
    assert list(back["event_name"].values) == list(run.event_name)
    assert back.attrs["stats_steps"] == 5 and back.attrs["stats_jac_evals"] == 3
    assert back.attrs["status"] == "ok" and back.attrs["scene"] == SCENE
    assert back.attrs["Conventions"] == "CF-1.10"
    assert sorted(os.listdir(tmp_path)) == ["streamed.nc", "whole.nc"]


def test_run_dataset_and_reread_dataset_write_the_same_file(tmp_path):
    run = long_run(nt=501, n=5)
    a = write_netcdf(run, tmp_path / "a.nc")
    b = write_netcdf(to_dataset(run), tmp_path / "b.nc")
    c = write_netcdf(read_dataset(b), tmp_path / "c.nc")
    with open_results(c) as lazy:                  # a lazily opened file is streamed block by block
        d = write_netcdf(lazy, tmp_path / "d.nc", chunk=100)
    assert layout(a) == layout(b) == layout(c)
    assert layout(a, chunking=False) == layout(d, chunking=False)   # d: another chunk size
    with netCDF4.Dataset(a) as fa, netCDF4.Dataset(d) as fd:
        assert fa["actuator.pressure"].chunking() == [501] and fd["actuator.pressure"].chunking() == [100]
    xr.testing.assert_identical(read_dataset(a), read_dataset(d))


def test_array_variables_round_trip(tmp_path):
    n = 168
    spec = VariableSpec("lattice.u", "lattice", "m", "all unknowns of the lattice", "state", size=n)
    count = VariableSpec("lattice.contacts", "lattice", "1", "contacts per node", "output", "i4", size=3)
    rng = np.random.default_rng(1)
    u = rng.normal(size=(2500, n))
    contacts = rng.integers(0, 5, size=(2500, 3))
    t = np.linspace(0.0, 2.5, 2500)
    path = tmp_path / "lattice.nc"
    with StreamWriter(path, [spec, count], {"title": "lattice"}, chunk=300) as w:
        for i0 in range(0, 2500, 333):
            w.append(t[i0:i0 + 333], {"lattice.u": u[i0:i0 + 333], "lattice.contacts": contacts[i0:i0 + 333]})
    back = read_dataset(path)
    assert back["lattice.u"].dims == ("time", "lattice.u_index")
    assert back.sizes["lattice.u_index"] == n and back.sizes["lattice.contacts_index"] == 3
    np.testing.assert_array_equal(back["lattice.u"].values, u)
    np.testing.assert_array_equal(back["lattice.contacts"].values, contacts)
    assert back["lattice.contacts"].dtype == np.int32
    with netCDF4.Dataset(path) as f:
        rows, cols = f["lattice.u"].chunking()
        assert cols == n and 1 <= rows <= 300 and rows * n * 8 <= (1 << 20)
    # the in-memory path takes the same 2-D records
    run = RunResult(t, (VariableRecord("lattice.u", "lattice", "m", "all unknowns of the lattice",
                                       "state", u),), np.empty(0), (), (), {})
    xr.testing.assert_identical(to_dataset(run)["lattice.u"], back["lattice.u"])


def test_integer_outputs_stay_int32_on_both_paths(tmp_path):
    t = np.arange(5.0)
    count = np.array([0, 1, 1, 2, 3], dtype=np.int32)
    spec = VariableSpec("foot.contacts", "foot", "1", "contacts so far", "output", "i4")
    with StreamWriter(tmp_path / "s.nc", [spec], {}) as w:
        w.append(t, {"foot.contacts": count})
    run = RunResult(t, (VariableRecord("foot.contacts", "foot", "1", "contacts so far", "output", count),),
                    np.empty(0), (), (), {})
    assert results._spec_of(run.variables[0]) == spec
    memory = write_netcdf(run, tmp_path / "m.nc")
    assert layout(tmp_path / "s.nc", chunking=False) == layout(memory, chunking=False)
    back = read_dataset(memory)
    assert back["foot.contacts"].dtype == np.int32 and to_dataset(run)["foot.contacts"].dtype == np.int32
    xr.testing.assert_identical(back, read_dataset(tmp_path / "s.nc"))


def test_compression_and_chunking(tmp_path):
    run = make_run(nt=3000)
    plain = stream(run, tmp_path / "plain.nc", [500], chunk=256)
    packed = stream(run, tmp_path / "packed.nc", [500], chunk=256, compression=True)
    xr.testing.assert_identical(read_dataset(plain), read_dataset(packed))
    with netCDF4.Dataset(packed) as f:
        assert f.dimensions["time"].isunlimited()
        for name in ("time", "actuator.pressure", "valve.state"):
            filt = f[name].filters()
            assert filt["zlib"] and filt["complevel"] == 4 and filt["shuffle"]
            assert f[name].chunking() == [256]
    with netCDF4.Dataset(plain) as f:
        assert not f["actuator.pressure"].filters()["zlib"]
        assert f["actuator.pressure"].chunking() == [256]


# --------------------------------------------------------------------------
# failures, interrupts, partial files
# --------------------------------------------------------------------------
@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_interrupted_writer_keeps_every_row_in_a_partial_file(tmp_path, error):
    run = long_run(nt=4000, n=4)
    target = tmp_path / "run.nc"
    target.write_bytes(b"an older result")
    rows = 0
    with pytest.raises(error):
        with StreamWriter(target, specs_of(run), run.attrs, chunk=512) as w:
            assert w.temporary_path.parent == tmp_path
            assert w.temporary_path.name.startswith(".run.nc.") and w.temporary_path.name.endswith(".cosim-tmp")
            for i0 in range(0, 2999, 250):
                i1 = min(i0 + 250, 2999)
                w.append(run.time[i0:i1], {r.name: r.data[i0:i1] for r in run.variables})
                rows = i1
            w.append_events(run.event_time[:2], run.event_component[:2], run.event_name[:2])
            raise error()
    assert target.read_bytes() == b"an older result"
    partial = tmp_path / "run.partial.nc"
    assert w.closed and w.close() == partial
    assert sorted(os.listdir(tmp_path)) == ["run.nc", "run.partial.nc"]
    with xr.open_dataset(partial, engine="netcdf4") as ds:
        assert ds.sizes["time"] == rows == 2999
        for rec in run.variables:
            np.testing.assert_array_equal(ds[rec.name].values, rec.data[:rows])
        np.testing.assert_array_equal(ds["time"].values, run.time[:rows])
        assert list(ds["event_name"].values) == list(run.event_name[:2])
        assert ds.attrs["Conventions"] == "CF-1.10" and ds.attrs["scene"] == SCENE


def test_failure_before_any_row_leaves_nothing(tmp_path):
    run = make_run()
    with pytest.raises(RuntimeError, match="solver died"):
        with StreamWriter(tmp_path / "run.nc", specs_of(run), run.attrs) as w:
            assert leftovers(tmp_path) == [w.temporary_path.name]
            raise RuntimeError("solver died")
    assert os.listdir(tmp_path) == []
    # a first append that is rejected writes nothing either
    with pytest.raises(ValueError, match="missing"):
        with StreamWriter(tmp_path / "run.nc", specs_of(run), run.attrs) as w:
            w.append(run.time[:3], {"actuator.pressure": np.zeros(3)})
    assert os.listdir(tmp_path) == []


def test_close_abort_and_dropped_writers(tmp_path):
    spec = [VariableSpec("c.x", "c", "1", "x", "state")]
    w = StreamWriter(tmp_path / "a.nc", spec, {})
    w.append([0.0, 1.0], {"c.x": [1.0, 2.0]})
    assert w.close(final=False) == tmp_path / "a.partial.nc"
    assert w.close() == tmp_path / "a.partial.nc"          # a second close does nothing
    with pytest.raises(ValueError, match="closed"):
        w.append([2.0], {"c.x": [3.0]})

    w = StreamWriter(tmp_path / "b.nc", spec, {})
    assert w.close(final=False) is None                     # no row: nothing kept

    w = StreamWriter(tmp_path / "c.nc", spec, {})
    w.append([0.0], {"c.x": [1.0]})
    w.abort()
    w.abort()

    w = StreamWriter(tmp_path / "d.nc", spec, {})            # an empty final file is a file
    assert w.close() == tmp_path / "d.nc"
    assert read_dataset(tmp_path / "d.nc").sizes["time"] == 0

    w = StreamWriter(tmp_path / "e.nc", spec, {})            # dropped without close: kept as partial
    w.append([0.0, 0.5], {"c.x": [4.0, 5.0]})
    del w
    gc.collect()
    assert sorted(os.listdir(tmp_path)) == ["a.partial.nc", "d.nc", "e.partial.nc"]
    np.testing.assert_array_equal(read_dataset(tmp_path / "e.partial.nc")["c.x"].values, [4.0, 5.0])
    assert (os.stat(tmp_path / "d.nc").st_mode & 0o777) == 0o666 & ~_umask()


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_a_killed_process_leaves_a_readable_temporary_file_up_to_the_last_sync(tmp_path):
    """SIGKILL runs no cleanup: the recognisable temporary file stays, readable up to the last
    sync (append() syncs every ``chunk`` rows)."""
    script = textwrap.dedent(f"""
        import os, signal
        import numpy as np
        from cosim.io.results import StreamWriter, VariableSpec
        specs = [VariableSpec(f"c.v{{i}}", "c", "1", f"v{{i}}", "state") for i in range(3)]
        w = StreamWriter({str(tmp_path / "out.nc")!r}, specs, {{"title": "k"}}, chunk=100)
        for b in range(10):
            t = np.arange(b * 100, (b + 1) * 100, dtype=float)
            w.append(t, {{s.name: t * (j + 1) for j, s in enumerate(specs)}})
        w.append_events([1.5], ["c"], ["boom"])
        w.flush()
        t = np.arange(1000, 1050, dtype=float)
        w.append(t, {{s.name: t for s in specs}})   # not synced yet
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    (tmp,) = leftovers(tmp_path)
    assert tmp.startswith(".out.nc.")
    with xr.open_dataset(tmp_path / tmp, engine="netcdf4") as ds:
        assert ds.sizes["time"] >= 1000
        np.testing.assert_array_equal(ds["c.v1"].values[:1000], 2.0 * np.arange(1000))
        assert list(ds["event_name"].values) == ["boom"]


def test_write_netcdf_of_a_run_is_atomic(tmp_path, monkeypatch):
    run = make_run()
    target = write_netcdf(run, tmp_path / "out.nc")
    before = target.read_bytes()
    real = StreamWriter.append_events

    def failing(self, *a):
        real(self, *a)
        raise OSError("disk full")
    monkeypatch.setattr(StreamWriter, "append_events", failing)
    with pytest.raises(OSError, match="disk full"):
        write_netcdf(run, target)
    assert target.read_bytes() == before and os.listdir(tmp_path) == ["out.nc"]


# --------------------------------------------------------------------------
# checks before writing
# --------------------------------------------------------------------------
def test_bad_specs_are_rejected_and_leave_nothing(tmp_path):
    x = VariableSpec("c.x", "c", "1", "x", "state")
    cases = [
        ([x, x], "duplicate"),
        ([VariableSpec("time", "c", "s", "t", "state")], "reserved"),
        ([VariableSpec("c.y", "c", "1", "y", "velocity")], "unknown kind"),
        ([VariableSpec("c.y", "c", "1", "y", "state", "f4")], "dtype"),
        ([VariableSpec("c.m", "c", "1", "m", "mode", "f8")], "mode variable"),
        ([VariableSpec("c.y", "c", "1", "y", "state", size=0)], "size"),
        ([VariableSpec("c.y", "c", "1", "y", "state", size=2), VariableSpec("c.y_index", "c", "1", "", "state")],
         "clashes"),
    ]
    for specs, message in cases:
        with pytest.raises(ValueError, match=message):
            StreamWriter(tmp_path / "x.nc", specs, {})
    with pytest.raises(ValueError, match="chunk"):
        StreamWriter(tmp_path / "x.nc", [x], {}, chunk=0)
    assert os.listdir(tmp_path) == []


def test_bad_appends_write_nothing(tmp_path):
    specs = [VariableSpec("c.x", "c", "1", "x", "state"),
             VariableSpec("c.mode", "c", "1", "mode", "mode", "i4", ("off", "on"))]
    with StreamWriter(tmp_path / "x.nc", specs, {}) as w:
        w.append([0.0, 1.0], {"c.x": [0.0, 1.0], "c.mode": [0, 1]})
        bad = [
            (([2.0], {"c.x": [1.0]}), "missing c.mode"),
            (([2.0], {"c.x": [1.0], "c.mode": [0], "c.z": [1.0]}), "unknown c.z"),
            (([2.0, 3.0], {"c.x": [1.0], "c.mode": [0, 1]}), "shape"),
            (([0.5], {"c.x": [1.0], "c.mode": [0]}), "must not decrease"),
            (([3.0, 2.0], {"c.x": [1.0, 1.0], "c.mode": [0, 0]}), "must not decrease"),
            (([np.nan], {"c.x": [1.0], "c.mode": [0]}), "finite"),
            (([2.0], {"c.x": [1.0], "c.mode": [0.5]}), "non-integer"),
            (([[2.0]], {"c.x": [1.0], "c.mode": [0]}), "1-D"),
        ]
        for (t, cols), message in bad:
            with pytest.raises(ValueError, match=message):
                w.append(t, cols)
        assert w.rows == 2
        with pytest.raises(ValueError, match="longer than 64 bytes"):
            w.append_events([1.0], ["c"], ["x" * 65])
        with pytest.raises(ValueError, match="lengths differ"):
            w.append_events([1.0, 2.0], ["c"], ["e"])
        w.append_events([0.5, 0.7], ["c", "c"], ["on", "°off"])   # UTF-8, 5 bytes
        with pytest.raises(ValueError, match="cannot shorten"):
            w.set_events([0.5], ["c"], ["on"])
        assert w.n_events == 2
    back = read_dataset(tmp_path / "x.nc")
    assert back.sizes["time"] == 2 and list(back["event_name"].values) == ["on", "°off"]
    # write_netcdf sizes the string dimension to the longest name, so nothing is ever refused
    long = "component_with_a_very_long_name_" * 3
    run = RunResult(np.zeros(1), (), np.array([0.0]), (long,), ("e",), {})
    assert list(read_dataset(write_netcdf(run, tmp_path / "long.nc"))["event_component"].values) == [long]


# --------------------------------------------------------------------------
# memory and lazy reading
# --------------------------------------------------------------------------
@pytest.mark.slow
def test_memory_does_not_grow_with_the_number_of_rows(tmp_path):
    n_rows, n_vars, block = 2_000_000, 10, 20_000
    data_bytes = n_rows * (n_vars + 1) * 8                      # 176 MB
    specs = [VariableSpec(f"c.v{j}", "c", "1", f"variable {j}", "state") for j in range(n_vars)]
    path = tmp_path / "big.nc"
    base = np.arange(block, dtype=np.float64)
    tracemalloc.start()
    try:
        with StreamWriter(path, specs, {"title": "memory"}, chunk=8192) as w:
            for b in range(n_rows // block):
                t = (base + b * block) * 1e-3
                w.append(t, {s.name: t + j for j, s in enumerate(specs)})
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    block_bytes = block * (n_vars + 1) * 8                      # 1.76 MB per append
    assert peak < 4 * block_bytes < data_bytes / 20, (peak, block_bytes, data_bytes)
    assert path.stat().st_size >= data_bytes
    with open_results(path) as ds:                              # lazily: read only the ends
        assert ds.sizes["time"] == n_rows
        assert float(ds["c.v9"][-1]) == (n_rows - 1) * 1e-3 + 9
        assert float(ds["time"][0]) == 0.0
    path.unlink()


def test_open_results_is_lazy(tmp_path):
    path = write_netcdf(long_run(nt=2000, n=3), tmp_path / "run.nc")
    with open_results(path) as ds:
        assert not ds["lattice.u"].variable._in_memory
        np.testing.assert_array_equal(ds["lattice.u"][10:20].values, read_dataset(path)["lattice.u"][10:20].values)


@pytest.mark.skipif(not HAVE_DASK, reason="dask is not installed (lazy chunked reading needs it)")
def test_open_results_with_dask_chunks(tmp_path):
    run = long_run(nt=5000, n=3)
    path = stream(run, tmp_path / "run.nc", [700], chunk=1000)
    expected = float(np.mean(run["actuator.pressure"]))
    with open_results(path, chunks={}) as ds:                  # the stored chunks
        assert ds["actuator.pressure"].chunks == ((1000,) * 5,)
        assert float(ds["actuator.pressure"].mean().compute()) == pytest.approx(expected)
    with open_results(path, chunks={"time": 2000}) as ds:      # a multiple of them
        assert ds["actuator.pressure"].chunks == ((2000, 2000, 1000),)
        assert ds["lattice.u"].chunks[0] == (2000, 2000, 1000)
        np.testing.assert_array_equal(ds["lattice.u"][-5:].values, run["lattice.u"][-5:])


# --------------------------------------------------------------------------
# CF conventions
# --------------------------------------------------------------------------
def check_cf_attributes(path) -> None:
    with netCDF4.Dataset(path) as f:
        assert f.getncattr("Conventions") == "CF-1.10"
        assert f.dimensions["time"].isunlimited()
        t = f["time"]
        assert t.dimensions == ("time",) and t.dtype == np.float64
        assert t.units == "s" and t.long_name == "time"
        assert "_FillValue" not in t.ncattrs()
        # CF 4.4: standard_name "time" or axis "T" would demand a reference time ("s since ...")
        assert "standard_name" not in t.ncattrs() and "axis" not in t.ncattrs()
        for name, v in f.variables.items():
            if name == "time":
                continue
            assert "long_name" in v.ncattrs(), name
            if "time" in v.dimensions:                 # UDUNITS strings, time first
                assert v.dimensions[0] == "time" and v.dtype in (np.float64, np.int32)
                assert v.units in ("Pa", "kg", "kg/s", "m^3", "K", "1", "m"), (name, v.units)
            if "flag_meanings" in v.ncattrs():
                assert v.dtype == np.int32 and v.flag_values.dtype == np.int32
                assert len(v.flag_meanings.split()) == len(v.flag_values)
                np.testing.assert_array_equal(v.flag_values, np.arange(len(v.flag_values)))
        for name in ("event_component", "event_name"):
            v = f[name]
            # char arrays (CF 2.2), not netCDF-4 vlen strings
            assert v.dtype == np.dtype("S1") and v.dimensions == ("event", "strlen")
            assert v.getncattr("_Encoding") == "utf-8"
        assert f["event_time"].units == "s"


def test_cf_attributes_on_both_paths(tmp_path):
    run = long_run(nt=300, n=4)
    check_cf_attributes(write_netcdf(run, tmp_path / "run.nc"))
    check_cf_attributes(write_netcdf(to_dataset(run), tmp_path / "ds.nc"))
    check_cf_attributes(stream(run, tmp_path / "streamed.nc", [17]))
    ds = to_dataset(run)
    assert ds.attrs["Conventions"] == "CF-1.10" and ds["time"].attrs["units"] == "s"


_MINIMAL_TABLES = {
    "CF_STANDARD_NAMES": ("cf-standard-name-table.xml",
                          '<?xml version="1.0"?>\n<standard_name_table><version_number>0</version_number>'
                          '<last_modified>offline</last_modified><entry id="time"><canonical_units>s'
                          '</canonical_units></entry></standard_name_table>\n'),
    "CF_AREA_TYPES": ("area-type-table.xml",
                      '<?xml version="1.0"?>\n<area_type_table><version_number>0</version_number>'
                      '<date>offline</date><entry id="land"/></area_type_table>\n'),
    "CF_REGION_NAMES": ("standardized-region-list.xml",
                        '<?xml version="1.0"?>\n<standard_region_list><version_number>0</version_number>'
                        '<date>offline</date><entry id="global"/></standard_region_list>\n'),
}


def _cfchecks():
    """The CF checker module, or None and why not."""
    if importlib.util.find_spec("cfchecker") is None:
        return None, ("cfchecker is not installed (pip install cfchecker; it needs the udunits2 system "
                      "library); the CF attributes are still checked by test_cf_attributes_on_both_paths")
    try:
        from cfchecker import cfchecks
    except Exception as exc:  # noqa: BLE001  (e.g. udunits2 missing)
        return None, f"cfchecker cannot be imported ({exc}); it needs the udunits2 system library"
    return cfchecks, ""


CFCHECKS, NO_CFCHECKS = _cfchecks()


@pytest.mark.skipif(CFCHECKS is None, reason=NO_CFCHECKS)
def test_cf_checker_finds_no_errors(tmp_path, monkeypatch):
    """The CF checker (cfchecker 4.1) on files from both paths, a streamed one and one with an
    array variable. Its tables are taken from $CF_STANDARD_NAMES, $CF_AREA_TYPES and
    $CF_REGION_NAMES if set (it would otherwise download them), else from minimal stand-ins:
    the files use no standard_name, area_type or region. cfchecker 4.1 knows CF versions up to
    1.8 only; CF-1.10 is registered with it so that it checks the file's own version (with its
    newest rules) instead of reporting the version string as an error."""
    cfchecks = CFCHECKS
    tables = {}
    for key, (fname, text) in _MINIMAL_TABLES.items():
        if os.environ.get(key):
            tables[key] = os.environ[key]
        else:
            (tmp_path / fname).write_text(text)
            tables[key] = str(tmp_path / fname)
    v110 = cfchecks.CFVersion((1, 10))
    monkeypatch.setattr(cfchecks, "cfVersions", [*cfchecks.cfVersions, v110])

    run = long_run(nt=200, n=6)
    files = [write_netcdf(run, tmp_path / "run.nc"), write_netcdf(to_dataset(run), tmp_path / "ds.nc"),
             stream(run, tmp_path / "streamed.nc", [33], compression=True)]
    checker = cfchecks.CFChecker(cfStandardNamesXML=tables["CF_STANDARD_NAMES"],
                                 cfAreaTypesXML=tables["CF_AREA_TYPES"],
                                 cfRegionNamesXML=tables["CF_REGION_NAMES"],
                                 version=v110, silent=True)
    for f in files:
        checker.checker(str(f))
    totals = checker.get_total_counts()
    problems = [m for m in checker.all_messages if m.startswith(("FATAL:", "ERROR:"))]
    assert totals["FATAL"] == totals["ERROR"] == 0, problems
    warnings = [m for m in checker.all_messages if m.startswith("WARN:")]
    # what stays: names with dots ("actuator.pressure", the dimension "lattice.u_index"), CF 2.3
    # recommends letters, digits and underscores; the dot is the component.variable convention
    assert warnings and all(m.startswith("WARN: (2.3)") for m in warnings), warnings
    dotted = {r.name for r in run.variables}
    assert totals["WARN"] == len(files) * (len(dotted) + 1)  # + the dimension lattice.u_index

import os

import numpy as np
import pytest
import xarray as xr

from cosim.io import results
from cosim.io.plot import main_plot, plot_dataset
from cosim.io.results import (
    RunResult,
    VariableRecord,
    read_dataset,
    to_dataset,
    write_netcdf,
)

SCENE = """# demo scene
name = "gripper"

[actuator]
volume = 1.5e-5   # m^3
label = "finger °1"
"""


def make_run(nt=51, events=True) -> RunResult:
    t = np.linspace(0.0, 1.0, nt)
    p_abs = 101325.0 + 40e3 * np.sin(np.pi * t) ** 2
    valve = (t > 0.3).astype(np.int64)
    recs = (
        VariableRecord("actuator.pressure", "actuator", "Pa",
                       "absolute pressure in the chamber", "state", p_abs),
        VariableRecord("actuator.gauge_pressure", "actuator", "Pa",
                       "gauge pressure in the chamber", "output", p_abs - 101325.0),
        VariableRecord("actuator.mass", "actuator", "kg", "gas mass", "state",
                       1e-5 * (1 + t)),
        VariableRecord("valve.mdot", "valve", "kg/s", "mass flow through valve",
                       "algebraic", np.cos(t)),
        VariableRecord("finger.angle", "finger", "1", "bending angle", "output", t**2),
        VariableRecord("valve.state", "valve", "1", "valve mode", "mode", valve,
                       ("closed", "open")),
    )
    if events:
        ev = (np.array([0.3, 0.7]), ("valve", "finger"), ("snap_open", "contact"))
    else:
        ev = (np.array([]), (), ())
    attrs = {
        "version": "0.1.0",
        "backend": "scipy",
        "scene_name": "gripper",
        "status": "ok",
        "message": None,
        "converged": True,
        "solver": {"rtol": 1e-6, "atol": 1e-9, "method": "BDF"},
        "stats": {"steps": 5, "jac": {"evals": 3}},
        "tolerances": [1e-6, 1e-9],
        "components": ["actuator", "valve", "finger"],
        "scene": SCENE,
    }
    return RunResult(t, recs, *ev, attrs)


@pytest.fixture
def ds():
    return to_dataset(make_run())


def test_dataset_structure(ds):
    assert dict(ds.sizes) == {"time": 51, "event": 2}
    assert ds["time"].attrs == results.TIME_ATTRS
    assert ds["time"].attrs["units"] == "s" and ds.attrs["Conventions"] == "CF-1.10"
    expected = {"actuator.pressure", "actuator.gauge_pressure", "actuator.mass",
                "valve.mdot", "finger.angle", "valve.state",
                "event_time", "event_component", "event_name"}
    assert set(ds.data_vars) == expected

    p = ds["actuator.pressure"]
    assert p.dims == ("time",)
    assert p.dtype == np.float64
    assert p.attrs["units"] == "Pa"
    assert p.attrs["long_name"] == "absolute pressure in the chamber"
    assert p.attrs["component"] == "actuator"
    assert p.attrs["kind"] == "state"

    m = ds["valve.state"]
    assert m.dtype == np.int32
    np.testing.assert_array_equal(m.attrs["flag_values"], [0, 1])
    assert m.attrs["flag_values"].dtype == np.int32
    assert m.attrs["flag_meanings"] == "closed open"
    assert m.attrs["kind"] == "mode"

    assert ds["event_time"].dims == ("event",)
    assert ds["event_time"].attrs["units"] == "s"
    assert list(ds["event_component"].values) == ["valve", "finger"]
    assert list(ds["event_name"].values) == ["snap_open", "contact"]


def test_attrs_flattened(ds):
    a = ds.attrs
    assert a["stats_steps"] == 5
    assert a["stats_jac_evals"] == 3
    assert a["solver_method"] == "BDF"
    assert a["solver_rtol"] == 1e-6
    assert a["converged"] == 1 and not isinstance(a["converged"], bool)
    assert a["message"] == ""
    np.testing.assert_array_equal(a["tolerances"], [1e-6, 1e-9])
    assert a["components"] == "actuator,valve,finger"
    assert a["scene"] == SCENE
    assert not any(isinstance(v, (dict, bool, list, type(None))) for v in a.values())


def test_invalid_records_rejected():
    run = make_run()
    bad = VariableRecord("x.y", "x", "1", "", "state", np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        to_dataset(RunResult(run.time, (bad,), run.event_time, run.event_component,
                             run.event_name, {}))
    with pytest.raises(ValueError, match="duplicate"):
        to_dataset(RunResult(run.time, run.variables + run.variables[:1],
                             run.event_time, run.event_component, run.event_name, {}))


@pytest.mark.parametrize("events", [True, False])
def test_netcdf_roundtrip(tmp_path, events):
    ds = to_dataset(make_run(events=events))
    path = write_netcdf(ds, tmp_path / "out.nc")
    assert path == tmp_path / "out.nc" and path.is_file()
    back = read_dataset(path)
    xr.testing.assert_identical(back, ds)
    assert back["valve.state"].dtype == np.int32
    assert back["event_name"].dtype.kind == "U"
    assert back.attrs["scene"] == SCENE
    assert back.attrs["stats_steps"] == 5
    # the file is closed after reading: it can be replaced again
    write_netcdf(back, path)
    xr.testing.assert_identical(read_dataset(path), ds)
    assert os.listdir(tmp_path) == ["out.nc"]


def test_atomic_write_keeps_old_file(tmp_path, ds, monkeypatch):
    target = tmp_path / "out.nc"
    write_netcdf(ds, target)
    before = target.read_bytes()

    real_append = results.StreamWriter.append

    def broken_append(self, t, columns):
        real_append(self, t, columns)  # the temporary file is half-written
        raise RuntimeError("disk full")

    monkeypatch.setattr(results.StreamWriter, "append", broken_append)
    modified = ds.assign_attrs(status="failed")
    with pytest.raises(RuntimeError, match="disk full"):
        results.write_netcdf(modified, target)

    assert target.read_bytes() == before
    assert os.listdir(tmp_path) == ["out.nc"]
    monkeypatch.undo()
    assert read_dataset(target).attrs["status"] == "ok"


def test_atomic_write_no_target_left_on_failure(tmp_path, ds, monkeypatch):
    monkeypatch.setattr(results.StreamWriter, "set_events",
                        lambda self, *a, **k: (_ for _ in ()).throw(OSError("boom")))
    with pytest.raises(OSError):
        write_netcdf(ds, tmp_path / "new.nc")
    assert os.listdir(tmp_path) == []


def _is_png(path):
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_png(tmp_path, ds):
    out = plot_dataset(ds, tmp_path / "plot.png")
    assert out == tmp_path / "plot.png"
    assert _is_png(out)
    assert os.listdir(tmp_path) == ["plot.png"]


def test_plot_without_gauge_or_events(tmp_path):
    run = make_run(events=False)
    run = RunResult(run.time, tuple(r for r in run.variables if "gauge" not in r.name),
                    run.event_time, run.event_component, run.event_name, {})
    out = plot_dataset(to_dataset(run), tmp_path / "abs.png", title="absolute")
    assert _is_png(out)


def test_plot_variables_subset(tmp_path, ds):
    out = plot_dataset(ds, tmp_path / "sub.png", variables=["valve.mdot", "valve.state"])
    assert _is_png(out)
    with pytest.raises(KeyError):
        plot_dataset(ds, tmp_path / "bad.png", variables=["nope"])


def test_main_plot_default_path(tmp_path, ds):
    nc = write_netcdf(ds, tmp_path / "run.nc")
    out = main_plot(nc)
    assert out == tmp_path / "run.png"
    assert _is_png(out)

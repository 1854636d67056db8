"""cosim.io.plot on synthetic datasets: the format follows the suffix (or is refused before drawing),
variable globs and time windows, the panels of a robot, modes per component, events as one rug,
sweeps as curves or maps."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import xarray as xr
from matplotlib.collections import LineCollection, QuadMesh

from cosim.io import plot
from cosim.io.plot import PlotError, SelectionError, build_figure, figure_format, plot_dataset, plot_traces
from cosim.io.results import RunResult, VariableRecord, to_dataset

MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "svg": b"<?xml", "pdf": b"%PDF"}


def _run(nt=201, n_events=2, robot=False) -> xr.Dataset:
    t = np.linspace(0.0, 10.0, nt)
    valve = ((t % 1.0) > 0.7).astype(np.int64)          # ten cycles
    lamp = (t > 5.0).astype(np.int64)
    recs = [
        VariableRecord("actuator.pressure", "actuator", "Pa", "absolute pressure", "state", 101325.0 + 2e4 * valve),
        VariableRecord("actuator.gauge_pressure", "actuator", "Pa", "gauge pressure", "output", 2e4 * valve + t),
        VariableRecord("actuator.extension", "actuator", "1", "extension", "state", 0.1 * np.sin(t)),
        VariableRecord("actuator.mass", "actuator", "kg", "gas mass", "state", 1e-5 * (1 + t)),
        VariableRecord("valve.mdot", "valve", "kg/s", "mass flow", "algebraic", np.cos(t)),
        VariableRecord("valve.mode", "valve", "1", "valve mode", "mode", valve, ("closed", "open")),
        VariableRecord("world.lamp_0", "world", "1", "lamp 0", "mode", lamp, ("off", "on")),
        VariableRecord("world.lamp_1", "world", "1", "lamp 1", "mode", 1 - lamp, ("off", "on")),
    ]
    attrs = {"scene_name": "synthetic"}
    if robot:
        recs += [
            VariableRecord("gait.centre_x", "gait", "m", "centre x", "output", 1e-3 * t),
            VariableRecord("gait.centre_y", "gait", "m", "centre y", "output", 1e-4 * t ** 2),
            VariableRecord("gait.mean_heading", "gait", "rad", "heading", "output", 0.01 * t),
            VariableRecord("strip.temperature", "strip", "K", "strip temperature", "state", 293.15 + t),
            VariableRecord("world.irradiance_0", "world", "W/m^2", "irradiance", "output", 100.0 * lamp),
        ]
        attrs["scene_merged"] = json.dumps({"components": {"gait": {"type": "planar_gait"},
                                                           "valve": {"type": "bistable_valve"}}})
    times = np.sort(np.random.default_rng(1).uniform(0.0, 10.0, n_events))
    events = (times, ("valve",) * n_events, ("snap",) * n_events)
    return to_dataset(RunResult(t, tuple(recs), *events, attrs))


@pytest.fixture(scope="module")
def ds():
    return _run()


def _ylabels(fig):
    return [ax.get_ylabel() for ax in fig.axes]


@pytest.mark.parametrize("suffix", ["png", "svg", "pdf", "SVG"])
def test_the_suffix_names_the_format(ds, tmp_path, suffix):
    out = plot_dataset(ds, tmp_path / f"plot.{suffix}")
    assert out.read_bytes().startswith(MAGIC[suffix.lower()])
    assert os.listdir(tmp_path) == [f"plot.{suffix}"]
    traces = plot_traces({"a": ([0, 1], [1, 2])}, tmp_path / f"traces.{suffix}", ylabel="y")
    assert traces.read_bytes().startswith(MAGIC[suffix.lower()])


@pytest.mark.parametrize("name", ["plot.jpg", "plot", "plot.nc.tiff"])
def test_another_suffix_is_refused_before_anything_is_drawn(ds, tmp_path, monkeypatch, name):
    monkeypatch.setattr(plot, "build_figure", lambda *a, **k: pytest.fail("drew a figure"))
    with pytest.raises(PlotError, match=r"\.png, \.svg, \.pdf") as err:
        plot_dataset(ds, tmp_path / name)
    assert ("suffix '." in str(err.value)) == ("." in name)
    with pytest.raises(PlotError):
        plot_traces({"a": ([0, 1], [1, 2])}, tmp_path / name, ylabel="y")
    assert os.listdir(tmp_path) == []
    assert figure_format("a.gif", ("gif",)) == "gif"
    with pytest.raises(PlotError, match=r"'\.png'.*\(use \.gif\)"):
        figure_format("a.png", ("gif",), "animation")


def test_variable_globs_choose_the_panels(ds):
    fig = build_figure(ds, variables=["valve.*"])
    assert _ylabels(fig) == ["valve.mdot [kg/s]", "valve mode"]
    fig = build_figure(ds, variables=["*.mass", "actuator.gauge_pressure"])
    assert _ylabels(fig) == ["gauge pressure [kPa]", "actuator.mass [kg]"]
    with pytest.raises(SelectionError, match="'nope.*'") as err:
        build_figure(ds, variables=["valve.*", "nope.*"])
    assert isinstance(err.value, KeyError) and str(err.value).startswith("no variable matches")


def test_the_window_keeps_only_its_times(ds):
    fig = build_figure(ds, variables=["valve.mdot"], window=(2.0, 4.5))
    (line,) = fig.axes[0].lines
    x = line.get_xdata()
    assert x.min() >= 2.0 and x.max() <= 4.5 and len(x) == 51
    for window in [(20.0, 30.0), (4.0, 3.0), (-5.0, -1.0), (1.0, float("nan"))]:
        with pytest.raises(PlotError, match="window"):
            build_figure(ds, window=window)


def test_the_default_panels_leave_out_masses_and_split_modes_by_component(ds):
    fig = build_figure(ds)
    labels = _ylabels(fig)
    assert labels[0] == "gauge pressure [kPa]"
    assert not any("[kg]" in label for label in labels)
    assert labels[-2:] == ["valve mode", "world mode"]
    world = fig.axes[-1]
    assert [t.get_text() for t in world.get_yticklabels()] == ["lamp_0 off", "lamp_0 on", "lamp_1 off", "lamp_1 on"]
    assert [t.get_text() for t in fig.axes[-2].get_yticklabels()] == ["closed", "open"]


def test_events_are_one_rug_however_many(tmp_path):
    few, many = build_figure(_run(n_events=2)), build_figure(_run(n_events=15_000))
    assert len(few.axes) == len(many.axes)
    for a, b in zip(few.axes, many.axes):
        assert len(a.lines) == len(b.lines) and len(a.collections) == len(b.collections)
    rugs = [c for c in many.axes[0].collections if isinstance(c, LineCollection)]
    assert len(rugs) == 1 and len(rugs[0].get_segments()) == 15_000
    assert plot_dataset(_run(n_events=15_000), tmp_path / "many.png").is_file()


def test_a_robot_gets_its_panels_and_path():
    fig = build_figure(_run(robot=True))
    labels = _ylabels(fig)
    for wanted in ("gauge pressure [kPa]", "extension [-]", "heading [deg]", "temperature [degC]",
                   "irradiance [W/m^2]", "valve mode", "world mode", "y [cm]"):
        assert wanted in labels
    assert labels.count("gauge pressure [kPa]") == 2                    # the run and its last cycles
    zoom = fig.axes[1]
    assert "last 3 cycles" in zoom.get_title(loc="left")
    x = zoom.lines[0].get_xdata()
    assert 6.0 < x.min() and x.max() <= 10.0
    assert not any("[kg]" in label for label in labels)
    assert fig.axes[-1].get_title() == "centre's path"
    temperature = fig.axes[labels.index("temperature [degC]")].lines[0].get_ydata()
    assert temperature[0] == pytest.approx(20.0)
    masses = build_figure(_run(robot=True), variables=["*.mass"])
    assert _ylabels(masses) == ["actuator.mass [kg]"]


def _sweep(dims: dict, metrics=("speed", "period")) -> xr.Dataset:
    shape = tuple(len(v) for v in dims.values())
    rng = np.random.default_rng(0)
    data = {m: (tuple(dims), rng.uniform(size=shape), {"units": "m/s"}) for m in metrics}
    data["status"] = (tuple(dims), np.zeros(shape, dtype=np.int8), {"flag_meanings": "ok failed"})
    data["error"] = (tuple(dims), np.full(shape, "", dtype=object))
    coords = {d: ((d,), np.asarray(v, dtype=float), {"units": "Pa"}) for d, v in dims.items()}
    return xr.Dataset(data, coords=coords, attrs={"sweep_name": "s", "metrics": " ".join(metrics), "title": "s"})


def test_a_one_axis_sweep_plots_curves(tmp_path):
    ds = _sweep({"pressure": [1e3, 2e3, 3e3, 4e3]})
    fig = build_figure(ds)
    assert [ax.get_title() for ax in fig.axes] == ["speed", "period"]
    assert all(len(ax.lines) == 1 and len(ax.lines[0].get_xdata()) == 4 for ax in fig.axes)
    assert fig.axes[0].get_xlabel() == "pressure [Pa]"
    assert [ax.get_title() for ax in build_figure(ds, variables=["status"]).axes] == ["status"]
    assert plot_dataset(ds, tmp_path / "sweep.svg").read_bytes().startswith(MAGIC["svg"])
    with pytest.raises(PlotError, match="no time"):
        build_figure(ds, window=(0.0, 1.0))
    zipped = _sweep({"pair": [0, 1, 2]}).assign_coords(rate=(("pair",), [3.0, 1.0, 2.0], {"units": "1/s"}))
    (line,) = build_figure(zipped).axes[0].lines
    assert build_figure(zipped).axes[0].get_xlabel() == "rate [1/s]" and list(line.get_xdata()) == [1.0, 2.0, 3.0]


def test_a_two_axis_sweep_plots_maps_and_more_axes_are_refused():
    ds = _sweep({"a": [1.0, 2.0, 3.0], "b": [1.0, 2.0]})
    ds["speed"][0, 1] = np.nan                                          # a failed case: an empty cell
    fig = build_figure(ds)
    maps = [ax for ax in fig.axes if ax.get_title()]                    # the others are their colour bars
    assert [ax.get_title() for ax in maps] == ["speed", "period"] and len(fig.axes) == 4
    assert all(any(isinstance(c, QuadMesh) for c in ax.collections) for ax in maps)
    assert maps[0].collections[0].get_array().mask.sum() == 1
    assert maps[0].get_xlabel() == "b [Pa]" and maps[0].get_ylabel() == "a [Pa]"
    with pytest.raises(PlotError, match="3 dimensions"):
        build_figure(_sweep({"a": [1.0, 2.0], "b": [1.0, 2.0], "c": [1.0, 2.0]}))
    with pytest.raises(PlotError, match="no metric"):
        build_figure(_sweep({"a": [1.0, 2.0]}, metrics=()))
    with pytest.raises(PlotError, match="neither"):
        build_figure(xr.Dataset({"x": (("n",), np.arange(3.0))}))

"""Exported modes and counters are Boolean and integer variables (FMI 3 Boolean / Int64, FMI 2 Boolean /
Integer, discrete), read with their own getters by FMPy and by cosim's importer, and equal to the
native run: the event count to the event, the valve's state at every output point."""

from __future__ import annotations

import re
import shutil
import zipfile

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="fmpy (the 'fmu' extra) is not installed: FMU export cannot be checked")
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import cosim  # noqa: E402
from cosim.fmi.exporter import export_fmus  # noqa: E402
from cosim.io.scene import bundled, load, loads  # noqa: E402
from cosim.solver.native import backend as native_backend  # noqa: E402

if native_backend.compiler() is None:
    pytest.skip("no C compiler: FMUs cannot be built", allow_module_level=True)

STOP, DT = 12.0, 0.01     # the oscillator's first valve cycles (6 events by 10 s)
TYPES = {3: {"valve.is_open": "Boolean", "cosim.event_count": "Int64"},
         2: {"valve.is_open": "Boolean", "cosim.event_count": "Integer"}}


def _scene():
    return load(bundled("oscillator"), {"experiment": {"duration": f"{STOP} s", "output_interval": f"{DT} s"}})


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("typed")
    return export_fmus(_scene(), {3: d / "osc3.fmu", 2: d / "osc2.fmu"})


@pytest.fixture(scope="module")
def native():
    return cosim.run(_scene())


def _count_at(native, t):
    """The native run's number of events at or before each time of ``t``."""
    return np.searchsorted(np.asarray(native.event_time), t, side="right")


@pytest.mark.parametrize("version", [3, 2])
def test_the_description_declares_them_discrete_boolean_and_integer(fmus, version):
    md = read_model_description(str(fmus[version]))
    by_name = {v.name: v for v in md.modelVariables}
    for name, typ in TYPES[version].items():
        v = by_name[name]
        assert (v.type, v.causality, v.variability) == (typ, "output", "discrete"), name
        assert getattr(v, "nominal", None) is None and v.unit is None
    floats = [v for v in md.modelVariables if v.type in ("Float64", "Real")]
    assert not any(v.variability == "discrete" and v.name != "cosim.last_event_time" for v in floats)
    assert validate_fmu(str(fmus[version])) == []


def test_fmpy_validation_would_see_a_broken_description(fmus, tmp_path):
    """The validation above can fail: a nominal on the Boolean (not an attribute FMI 3 allows) is reported."""
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(fmus[3]) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'(<Boolean name="valve.is_open")', rb'\1 nominal="1.0"', data)
            dst.writestr(item, data)
    assert validate_fmu(str(bad)) != []


@pytest.mark.parametrize("version", [3, 2])
def test_cosimulation_counts_every_event_and_holds_the_valve_state(fmus, native, version):
    """FMPy's Co-Simulation (one step per output point): the integer count equals the native run's
    number of events up to each output time, and the Boolean equals the native valve.is_open at every
    output point (IDA with the same settings; events are located inside the steps)."""
    r = simulate_fmu(str(fmus[version]), fmi_type="CoSimulation", stop_time=STOP, output_interval=DT,
                     output=list(TYPES[version]))
    assert r["cosim.event_count"].dtype.kind == "i" and r["valve.is_open"].dtype == np.bool_
    assert np.array_equal(r["time"], native.time)
    n_native = len(native.event_time)
    assert n_native >= 4                                   # two valve cycles: the test sees switches
    assert r["cosim.event_count"][-1] == n_native
    assert np.array_equal(r["cosim.event_count"], _count_at(native, r["time"]))
    assert np.array_equal(r["valve.is_open"], np.asarray(native["valve.is_open"]) != 0)


def test_model_exchange_in_fmpy_reads_the_same(fmus, native):
    """FMPy's CVode Model Exchange (its own event location, rtol 1e-8): the same count at the end and
    the same valve state on the grid, except within 1 ms of a native event (located to ~rtol)."""
    r = simulate_fmu(str(fmus[3]), fmi_type="ModelExchange", stop_time=STOP, output_interval=DT,
                     relative_tolerance=1e-8, output=list(TYPES[3]))
    t = np.asarray(r["time"])
    on = np.flatnonzero((np.abs(t / DT - np.round(t / DT)) < 1e-9) & np.r_[t[1:] != t[:-1], True])
    assert np.array_equal(t[on], native.time)
    assert r["cosim.event_count"][-1] == len(native.event_time)
    far = np.min(np.abs(t[on][:, None] - np.asarray(native.event_time)[None, :]), axis=1) > 1e-3
    assert far.sum() > 0.9 * len(on)
    assert np.array_equal(r["cosim.event_count"][on][far], _count_at(native, t[on])[far])
    assert np.array_equal(r["valve.is_open"][on][far], (np.asarray(native["valve.is_open"]) != 0)[far])


@pytest.mark.parametrize("version", [3, 2])
def test_cosim_imports_them_typed(fmus, native, version):
    """cosim's own importer reads the Boolean and the integer with their getters (Co-Simulation, one
    step per output point): the same values as the native run."""
    text = (f'[meta]\nname = "typed"\n[experiment]\nduration = "{STOP} s"\noutput_interval = "{DT} s"\n'
            f'[components.x]\ntype = "fmu"\nparams = {{ path = "{fmus[version]}", interface = "CoSimulation", '
            f'outputs = ["valve.is_open", "cosim.event_count"], communication_step = "{DT} s" }}\n')
    res = cosim.run(loads(text))
    assert np.array_equal(res.time, native.time)
    assert np.array_equal(np.asarray(res["x.cosim.event_count"]), _count_at(native, res.time))
    assert np.array_equal(np.asarray(res["x.valve.is_open"]) != 0, np.asarray(native["valve.is_open"]) != 0)


def test_a_getter_of_the_wrong_type_is_refused_naming_the_type(fmus, tmp_path):
    """FMI 3 asks a getter of the variable's own type: fmi3GetFloat64 on the Boolean is an error with a
    message, fmi3GetBoolean on a Float64 too; the right getters work."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave
    md = read_model_description(str(fmus[3]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(fmus[3]), unzipdir=str(tmp_path / "x"))
    messages = []
    f = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="t")
    f.instantiate(loggingOn=True, logMessage=lambda *a: messages.append(a[-1].decode()))
    try:
        f.enterInitializationMode(startTime=0.0, stopTime=STOP)
        f.exitInitializationMode()
        assert f.getBoolean([vr["valve.is_open"]]) == [False] and f.getInt64([vr["cosim.event_count"]]) == [0]
        with pytest.raises(FMICallException):
            f.getFloat64([vr["valve.is_open"]])
        with pytest.raises(FMICallException):
            f.getBoolean([vr["actuator.pressure"]])
        with pytest.raises(FMICallException):
            f.getInt32([vr["cosim.event_count"]])
    finally:
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    assert any("is a Boolean variable, not a Float64 one" in m for m in messages), messages
    assert any("is a Float64 variable, not a Boolean one" in m for m in messages), messages

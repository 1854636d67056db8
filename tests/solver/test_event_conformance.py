"""One event semantics across every runtime: the native driver, the reference backend (scikit-sundae
composing cosim.solver.events), and the exported FMU as Model Exchange (fmpy's CVode) and as
Co-Simulation (the driver inside the FMU), each through the same event scenarios.

The relay on a ramp: a bistable valve (snap at 25 kPa, reset at 12 kPa: hysteresis) sensing a
pressure table ramped 0 -> 30 kPa -> 0 over 1 s. It opens on the way up (a state event: a mode switch),
the table's breakpoint at 0.5 s is a time event between two output times, it closes on the way down
at a lower pressure than it opened (the hysteresis), and the run stops at t_end = 1 s, between two
output points of a 13 ms grid. A relay oscillator (the same valve venting a filled chamber) switches
on its own state; a 1 Pa hysteresis gap makes it chatter, which the guard stops.

Expected: native and reference take the same steps and events (event times to 1e-12, the time events'
to the bit; states far below the tolerance), Co-Simulation is the native run to the bit, Model Exchange
finds the same events in the same order within the integrators' tolerances; every runtime goes
through the same mode sequence and ends in the same state.
"""

from __future__ import annotations


import numpy as np
import pytest

import cosim
from cosim.core.errors import SolverError
from cosim.io.scene import loads
from cosim.solver.native import build as native_build

import scenes

RAMP = 0.5          # s: up for RAMP, down for RAMP; the table's middle breakpoint is a time event
INTERVAL = 0.013    # s: 1 s is no multiple of it, so t_end falls between two output points
RTOL = 1e-8


def relay_on_ramp():
    return loads(scenes.valve_on_ramp(ramp_time=RAMP, rtol=RTOL, interval=INTERVAL))


def relay_oscillator():
    return loads(scenes.rigid_oscillator(duration=1.5, interval=0.01, rtol=RTOL))


#: scenario -> (scene, a state that integrates over every switch)
SCENARIOS = {"relay_on_ramp": (relay_on_ramp, "atmosphere.mass_received"),
             "relay_oscillator": (relay_oscillator, "tank.pressure")}


def _switches(values) -> list:
    """The sequence of distinct consecutive values (a mode's history, without its durations)."""
    values = np.asarray(values, dtype=float)
    return values[np.r_[True, np.diff(values) != 0]].tolist()


@pytest.fixture(scope="module", params=list(SCENARIOS))
def runs(request):
    """(scene, the state compared, native run, reference run) of one scenario."""
    make, state = SCENARIOS[request.param]
    scene = make()
    native = cosim.run(scene, backend="native")
    assert native.attrs["backend"] == "native", native.attrs["backend_fallback"]
    return scene, state, native, cosim.run(scene, backend="reference")


@pytest.fixture(scope="module")
def fmu_runs(runs, tmp_path_factory):
    """The scenario exported as one FMI 3 FMU, simulated by fmpy as Model Exchange and Co-Simulation."""
    pytest.importorskip("fmpy", reason="fmpy (the 'fmu' extra) is not installed")
    from fmpy import simulate_fmu   # deferred: fmpy is an optional dependency
    from cosim.fmi.exporter import export_fmu
    if native_build.compiler() is None:
        pytest.skip("no C compiler: FMUs cannot be built")
    scene, state = runs[0], runs[1]
    path = export_fmu(scene, tmp_path_factory.mktemp("conformance") / f"{scene.name}.fmu", fmi_version=3)
    out = ["valve.is_open", state, "cosim.event_count", "cosim.last_event_time"]
    e = scene.experiment
    return {kind: simulate_fmu(str(path), fmi_type=kind, output_interval=e.output_interval, stop_time=e.duration,
                               output=out, relative_tolerance=RTOL)
            for kind in ("ModelExchange", "CoSimulation")}


def _fmu_events(r) -> np.ndarray:
    """The distinct event times seen at the output rows (cosim.last_event_time once an event happened)."""
    le, n = r["cosim.last_event_time"], r["cosim.event_count"]
    return np.unique(le[n > 0])


def test_the_ramp_has_every_kind_of_event():
    native = cosim.run(relay_on_ramp())
    assert list(native.event_name) == ["snap_open", "breakpoint_1", "snap_close"]
    assert native.event_time[1] == RAMP                                      # the time event, to the bit
    assert not np.any(np.isclose(native.event_time[1], native.time, rtol=0, atol=1e-9))   # between outputs
    assert native.time[-1] == 1.0 and native.time[-1] - native.time[-2] < INTERVAL        # t_end between
    assert _switches(native["valve.mode"]) == [0, 1, 0]


def test_the_oscillator_switches_on_its_own_state():
    native = cosim.run(relay_oscillator())
    assert len(native.event_time) >= 4 and set(native.event_name) == {"snap_open", "snap_close"}
    assert _switches(native["valve.mode"])[:4] == [0, 1, 0, 1]


def test_native_and_reference_agree(runs):
    scene, state, native, ref = runs
    sn, sr = native.attrs["stats"], ref.attrs["stats"]
    for key in ("steps", "res_evals", "nonlin_iters", "err_test_fails", "n_events", "time_events", "reinits",
                "spurious_roots"):
        assert sn[key] == sr[key], key
    np.testing.assert_array_equal(native.time, ref.time)
    assert list(native.event_name) == list(ref.event_name)
    np.testing.assert_allclose(native.event_time, ref.event_time, rtol=1e-12, atol=0)
    timed = [i for i, name in enumerate(native.event_name) if name.startswith("breakpoint")]
    np.testing.assert_array_equal(ref.event_time[timed], native.event_time[timed])   # time events: to the bit
    np.testing.assert_array_equal(ref["valve.mode"], native["valve.mode"])
    scale = np.abs(native[state]).max()
    assert np.abs(ref[state] - native[state]).max() <= 1e-3 * RTOL * scale


def test_cosimulation_is_the_native_run(runs, fmu_runs):
    _, state, native, _ = runs
    cs = fmu_runs["CoSimulation"]
    assert np.array_equal(cs["time"], native.time)
    assert np.array_equal(_fmu_events(cs), np.unique(native.event_time))
    assert cs["cosim.event_count"][-1] == len(native.event_time)
    assert np.array_equal(cs["valve.is_open"], native["valve.is_open"])
    assert np.array_equal(cs[state], native[state])


def test_model_exchange_finds_the_same_events(runs, fmu_runs):
    scene, state, native, _ = runs
    me = fmu_runs["ModelExchange"]
    events, ref_events = _fmu_events(me), np.unique(native.event_time)
    assert me["cosim.event_count"][-1] == len(native.event_time)
    assert len(events) == len(ref_events)
    # two integrators' global errors (IDA, CVode, each to RTOL), accumulated over the oscillator's periods
    assert np.all(np.abs(events - ref_events) <= 100 * RTOL * ref_events)
    assert _switches(me["valve.is_open"]) == _switches(native["valve.is_open"])
    assert me["time"][-1] == scene.experiment.duration
    # the final state integrates over every switch, each located by CVode to its own tolerance on
    # another formulation (explicit derivatives): it agrees to a few 1e-6
    assert me[state][-1] == pytest.approx(native[state][-1], rel=1e-5)


def _chattering(backend) -> SolverError:
    # a 1 Pa hysteresis gap on a tiny chamber with a wide vent: the valve flips every few microseconds
    scene = loads(scenes.rigid_oscillator(snap=20e3, reset=20e3 - 1.0, volume=1e-7, vent=1e-8, inlet=1e-9,
                                          duration=1.0, interval=0.01, rtol=1e-6,
                                          extra_solver="chatter_window = 1e-3\nchatter_warn = 10\nchatter_max = 40\n"))
    with pytest.warns(RuntimeWarning, match="chatter: component 'valve'"):
        with pytest.raises(SolverError) as info:
            cosim.run(scene, backend=backend)
    return info.value


def test_chatter_stops_both_backends_at_the_same_event():
    a, b = _chattering("native"), _chattering("reference")
    assert a.component == b.component == "valve"
    assert a.time == pytest.approx(b.time, rel=1e-12)
    assert len(a.partial.event_time) == len(b.partial.event_time) > 40
    assert list(a.partial.event_name) == list(b.partial.event_name)

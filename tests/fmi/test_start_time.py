"""``[experiment] start``: a run from a start time other than 0, on both backends, and FMUs set up with
it; a scene that only wraps one FMU runs the FMU's DefaultExperiment.

* ``duration`` stays the length of the run (end = start + duration): an autonomous scene started at
  5 s is the run from 0 shifted by 5 s (to round-off of the time arithmetic);
* the lamps' schedules keep absolute times: a switch before the start acts on the initial state, one
  after it happens at its time -- checked against the run from 0 with the schedule shifted;
* an imported FMU is set up with the start time (an exported cosim FMU's cosim.last_event_time, which
  holds the start time until the first event, reads it back) and runs to the stop time;
* the DefaultExperiment rule, on a test FMU whose DefaultExperiment has startTime = 1 s, stopTime = 3 s,
  stepSize = 0.05 s (tests/fmus/default_experiment.py): the run's grid, against the closed form;
* bad start times are refused naming the key before any solving.
"""

from __future__ import annotations

import numpy as np
import pytest

import cosim
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, load, loads
from cosim.solver.native import backend as native_backend

BACKENDS = ("native", "reference")


def _osc(backend, **experiment):
    over = {"experiment": {"duration": "4 s", **experiment}, "solver": {"backend": backend}}
    return load(bundled("oscillator"), over)


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_autonomous_run_from_5_s_is_the_run_from_0_shifted(backend):
    a = cosim.run(_osc(backend))
    b = cosim.run(_osc(backend, start="5 s"))
    assert b.time[0] == 5.0 and b.time[-1] == 9.0 and len(b.time) == len(a.time)
    assert np.allclose(b.time - 5.0, a.time, rtol=0, atol=1e-12)
    for name in ("actuator.gauge_pressure", "valve.mass_flow"):
        x, y = np.asarray(a[name]), np.asarray(b[name])
        # round-off of t = 5 + k h against t = k h, amplified by the stiff valve: far below rtol (1e-6)
        assert np.max(np.abs(y - x)) <= 1e-8 * np.max(np.abs(x)), name
    assert len(a.event_time) == len(b.event_time) >= 1
    assert np.allclose(np.asarray(b.event_time) - 5.0, a.event_time, rtol=0, atol=1e-9)


def _lamps(backend, start, on, off, duration):
    """lce_kinetics' 270 mm film alone under its lamp, switched on at ``on`` and off at ``off`` (s)."""
    sc = load(bundled("lce_kinetics"), {
        "experiment": {"start": f"{start} s", "duration": f"{duration} s", "output_interval": "0.5 s"},
        "solver": {"backend": backend},
        "components": {f"bench_{d}": {"params": {"lamp_on": [f"{on} s"], "lamp_off": [f"{off} s"]}}
                       for d in (270, 320, 420)}})
    return cosim.run(sc)


@pytest.mark.parametrize("backend", BACKENDS)
def test_lamp_schedules_keep_absolute_times(backend):
    """From 100 s with the lamps on at 150 s and off at 250 s (absolute) = from 0 with 50 s / 150 s,
    shifted; from 200 s with the same schedule, the 150 s switch lies before the start and acts on the
    initial state: = from 0 with the lamps on from 0 and off at 50 s."""
    name = "film_270.actuation_strain"
    late = _lamps(backend, 100.0, 150.0, 250.0, 200.0)
    early = _lamps(backend, 0.0, 50.0, 150.0, 200.0)
    assert late.time[0] == 100.0 and late.time[-1] == 300.0
    x, y = np.asarray(early[name]), np.asarray(late[name])
    assert np.max(x) > 1e-3                                    # the lamp really heats the film
    assert np.max(np.abs(y - x)) <= 1e-6 * np.max(np.abs(x))
    lamp = [t for t, n in zip(late.event_time, late.event_name) if "lamp" in n]
    assert lamp == [150.0] * 3 + [250.0] * 3, (lamp, late.event_name)   # one per bench, exactly at its time
    on_before = _lamps(backend, 200.0, 150.0, 250.0, 100.0)
    on_from_0 = _lamps(backend, 0.0, 0.0, 50.0, 100.0)
    x, y = np.asarray(on_from_0[name]), np.asarray(on_before[name])
    assert np.max(x) > 1e-3 and np.max(np.abs(y - x)) <= 1e-6 * np.max(np.abs(x))


@pytest.mark.parametrize("value,expected", [
    ('"soon"', "experiment.start"), ('"5 kg"', "experiment.start"), ("nan", "experiment.start"),
    ("inf", "experiment.start"), ('"1e13 s"', "experiment.start"), ("true", "experiment.start")])
def test_bad_start_times_are_refused_naming_the_key(value, expected):
    text = f'[meta]\nname = "x"\n[experiment]\nstart = {value}\nduration = "1 s"\n' \
           '[components.a]\ntype = "atmosphere"\n'
    with pytest.raises(SceneError) as err:
        loads(text)
    assert expected in str(err.value)


def test_a_start_that_swallows_the_output_interval_is_refused():
    with pytest.raises(SceneError, match="experiment.start.*loses its digits"):
        loads('[meta]\nname = "x"\n[experiment]\nstart = "1e9 s"\nduration = "1 s"\noutput_interval = "0.1 s"\n'
              '[components.a]\ntype = "atmosphere"\n')
    sc = loads('[meta]\nname = "x"\n[experiment]\nstart = "-2 s"\nduration = "1 s"\n'
               '[components.a]\ntype = "atmosphere"\n')
    assert (sc.experiment.start, sc.experiment.end, sc.experiment.given) == (-2.0, -1.0, ("start", "duration"))


# ---- FMUs ---------------------------------------------------------------------------------------

fmpy = pytest.importorskip("fmpy", reason="FMU support is the optional extra .[fmu] (fmpy is not installed)")
if native_backend.compiler() is None:
    pytest.skip("no C compiler: FMUs cannot be built", allow_module_level=True)

from cosim.fmi.exporter import export_fmus  # noqa: E402
from fmus import default_experiment  # noqa: E402  (tests/fmus/default_experiment.py)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("start")
    return export_fmus(_osc("native"), {3: d / "osc3.fmu", 2: d / "osc2.fmu"})


def _wrap(path, interface, backend="native", experiment=""):
    step = ', communication_step = "0.01 s"' if interface == "CoSimulation" else ""
    return loads(f'[meta]\nname = "wrap"\n[solver]\nbackend = "{backend}"\n[experiment]\n{experiment}'
                 f'[components.x]\ntype = "fmu"\nparams = {{ path = "{path}", interface = "{interface}"{step}, '
                 f'outputs = ["cosim.last_event_time", "actuator.gauge_pressure"] }}\n')


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("interface", ["ModelExchange", "CoSimulation"])
def test_an_imported_fmu_is_set_up_with_the_start_time(exported, version, interface):
    """fmi3EnterInitializationMode / fmi2SetupExperiment get the run's start time: the exported FMU's
    cosim.last_event_time holds it until the first event (at ~3.9 s after the start), and the run
    from 5 s is the native run from 5 s."""
    res = cosim.run(_wrap(exported[version], interface, experiment='start = "5 s"\nduration = "2 s"\n'))
    assert res.time[0] == 5.0 and res.time[-1] == 7.0
    assert np.all(np.asarray(res["x.cosim.last_event_time"]) == 5.0)
    ref = cosim.run(_osc("native", start="5 s", duration="2 s", output_interval="0.01 s"))
    x, y = np.asarray(ref["actuator.gauge_pressure"]), np.asarray(res["x.actuator.gauge_pressure"])
    assert np.max(np.abs(y - x)) <= 1e-3 * np.max(np.abs(x))   # ME: the importer's IDA on the FMU's Newton


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("interface", ["ModelExchange", "CoSimulation"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_wrapper_scene_runs_the_fmus_default_experiment(tmp_path, version, interface, backend):
    """No start and no duration in the scene: from startTime 1 s to stopTime 3 s, an output every
    stepSize 0.05 s; x = exp(-2 (t - 1)) (ME: the importer's IDA at rtol 1e-6, bound 1e-5; CS: the
    FMU's own steps)."""
    path = default_experiment.build(version, tmp_path)
    step = ', communication_step = "0.01 s"' if interface == "CoSimulation" else ""
    sc = loads(f'[meta]\nname = "wrap"\n[solver]\nbackend = "{backend}"\n[components.d]\ntype = "fmu"\n'
               f'params = {{ path = "{path}", interface = "{interface}"{step} }}\n')
    res = cosim.run(sc)
    t = np.asarray(res.time)
    assert len(t) == 41 and t[0] == 1.0 and t[-1] == 3.0
    assert np.allclose(np.diff(t), 0.05, rtol=0, atol=1e-12)
    assert np.max(np.abs(np.asarray(res["d.x"]) - np.exp(-2.0 * (t - 1.0)))) <= 1e-5


def test_the_scene_s_own_times_win_over_the_default_experiment(tmp_path):
    """A scene that sets start or duration runs its own experiment (the rest of its defaults too)."""
    path = default_experiment.build(3, tmp_path)
    base = f'[components.d]\ntype = "fmu"\nparams = {{ path = "{path}", interface = "ModelExchange" }}\n'
    res = cosim.run(loads('[meta]\nname = "w"\n[experiment]\nduration = "0.5 s"\n' + base))
    assert res.time[0] == 0.0 and res.time[-1] == 0.5 and np.isclose(res.time[1], 0.01)
    t = np.asarray(res.time)
    assert np.max(np.abs(np.asarray(res["d.x"]) - np.exp(-2.0 * t))) <= 1e-5
    res = cosim.run(loads('[meta]\nname = "w"\n[experiment]\nstart = "2 s"\n' + base))
    assert res.time[0] == 2.0 and res.time[-1] == 12.0    # the default duration, 10 s

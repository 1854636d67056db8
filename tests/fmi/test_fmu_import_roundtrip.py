"""Round trip: the built-in valve exported as an FMU (cosim.fmi.exporter) and imported back in its
place (experiments/fmu_valve.py) reproduces the native oscillation -- pressure trace, event times
and period within 10 x rtol -- as Model Exchange on both backends (FMI 3.0 and 2.0), and as
Co-Simulation with an error that falls with the communication step (0.1 ms: period within 1e-3)."""

import re

import pytest

pytest.importorskip("fmpy", reason="FMU support is the optional extra .[fmu] (fmpy is not installed)")

import fmu_valve  # noqa: E402  (experiments/fmu_valve.py, importable through tests/conftest.py)

from cosim.solver.simulate import run  # noqa: E402

RTOL, DURATION = 1e-6, 13.0


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("valve")
    return {v: fmu_valve.export_valve(d, v) for v in (3, 2)}


@pytest.fixture(scope="module")
def reference():
    return run(fmu_valve.native_scene(DURATION, RTOL))


@pytest.mark.slow
@pytest.mark.parametrize("version, backend", [(3, "native"), (3, "reference"), (2, "native")])
def test_model_exchange_round_trip_reproduces_the_native_valve(exported, reference, version, backend):
    r = run(fmu_valve.with_fmu_valve(exported[version], duration=DURATION, rtol=RTOL), backend=backend)
    assert len(r.event_time) == len(reference.event_time) >= 8
    m = fmu_valve.compare(r, reference, RTOL)
    assert m["event_error"] < 10 * RTOL
    assert m["period_error"] < 10 * RTOL
    assert m["pressure_error"] < 10 * RTOL


@pytest.mark.slow
def test_co_simulation_round_trip_converges_with_the_communication_step(exported, reference):
    errors = []
    for h in (1e-3, 1e-4):
        r = run(fmu_valve.with_fmu_valve(exported[3], "CoSimulation", h, duration=DURATION, rtol=RTOL))
        assert not [n for n in r.event_name if n == "communication_point"]   # not logged
        errors.append(fmu_valve.compare(r, reference, RTOL)["period_error"])
    assert errors[1] < 1e-3 and errors[0] < 1e-2
    assert errors[1] < errors[0] / 4     # roughly first order in the step


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory):
    return fmu_valve.export_oscillator(tmp_path_factory.mktemp("oscillator"), 3)


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_the_whole_oscillator_as_one_fmu_reproduces_the_native_scene(oscillator, reference, backend):
    r = run(fmu_valve.oscillator_fmu_scene(oscillator, duration=DURATION, rtol=RTOL), backend=backend)
    assert len(r.event_time) == len(reference.event_time) and set(r.event_component) == {"osc"}
    m = fmu_valve.compare(r, reference, RTOL)
    assert max(m["event_error"], m["period_error"], m["pressure_error"]) < 10 * RTOL


def test_the_whole_oscillator_as_a_co_simulation_fmu_keeps_its_period(oscillator, reference):
    # no inputs: the communication step only samples the outputs (1 ms here), the period is the FMU's own
    r = run(fmu_valve.oscillator_fmu_scene(oscillator, "CoSimulation", 1e-3, duration=DURATION, rtol=RTOL))
    m = fmu_valve.compare(r, reference, RTOL)
    assert m["period_error"] < 10 * RTOL
    assert m["pressure_error"] < 1e-4


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_an_output_that_is_not_a_number_is_named(tmp_path, backend):
    # an FMU output that is NaN (tests/fmus/nanout.c: sqrt of a negative number), brought into the
    # DAE with every other output (the default), stops the run with its name, not IDA's line search
    from cosim.core.errors import SolverError
    from cosim.io.scene import loads
    from fmus import build as fmu_build
    path = fmu_build.build("nanout", 3, tmp_path)
    sc = loads(f'[experiment]\nduration = "1 s"\n[components.v]\ntype = "fmu"\n'
               f'params = {{ path = "{path}" }}\n')
    with pytest.raises(SolverError) as info:
        run(sc, backend=backend)
    assert info.value.component == "v" and re.search(r"'y' is -?nan", str(info.value))   # C prints sqrt's -nan


@pytest.mark.parametrize("version", [3, 2])
def test_the_exported_valve_imports_with_every_output(exported, version):
    # the exported valve's outputs are all defined numbers (cosim.last_event_time holds the start
    # time until the first event, never NaN), so it imports with every output in the DAE (the default)
    from cosim.io.scene import loads
    sc = loads(f'[experiment]\nduration = "1 s"\n[components.v]\ntype = "fmu"\n'
               f'params = {{ path = "{exported[version]}" }}\n')
    r = run(sc)
    assert r.attrs["status"] == "ok"
    last = r["v.cosim.last_event_time"]
    assert len(last) > 2 and all(x == 0.0 for x in last)     # unwired pressures: no event in 1 s
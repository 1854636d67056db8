"""FMU export (issue 10, part 4): every exported FMU validates, simulates in fmpy as Model Exchange
(CVode) and Co-Simulation and in a small C host, and agrees with the native simulation of the same
scene: bitwise for Co-Simulation (the FMU runs the simulator's own IDA driver), within 10 x rtol for
Model Exchange (a different integrator on the same equations)."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="fmpy (the 'fmu' extra) is not installed: FMU export cannot be checked")
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import cosim  # noqa: E402
from cosim.solver.native import backend as native_backend  # noqa: E402
from cosim.core.errors import SceneError  # noqa: E402
from cosim.fmi.exporter import export_fmu  # noqa: E402
from cosim.io.scene import bundled, load, loads  # noqa: E402
from cosim.solver.simulate import build  # noqa: E402

import scenes  # noqa: E402  (tests/scenes.py)
from fmu_host.run import compile_host, run_host  # noqa: E402  (tests/fmu_host/run.py)

if native_backend.compiler() is None:
    pytest.skip("no C compiler: FMUs cannot be built", allow_module_level=True)

RAMP = 2.0   # valve test: 0 -> 30 kPa -> 0 gauge over 2 RAMP


def _oscillator(fidelity):
    over = {"components": {"valve": {"params": {"fidelity": fidelity}}}}
    return load(bundled("oscillator"), over)


def _valve_scene(fidelity="switch"):
    return loads(scenes.valve_on_ramp(ramp_time=RAMP, fidelity=fidelity, rtol=1e-8))


def _valve_step_scene(gauge=30e3):
    """The membrane valve sensing a pressure held at ``gauge`` from t = 0 (it snaps open once)."""
    return loads(scenes._head("valve_step", 0.05, 1e-3, 1e-8, "native")
                 + scenes._component("source", "prescribed_pressure", times=[0.0, 1.0], gauge_pressures=[gauge, gauge])
                 + scenes._component("valve", "bistable_valve", snap_pressure=25e3, reset_pressure=12e3,
                                     fidelity="membrane")
                 + scenes._component("atmosphere", "atmosphere")
                 + scenes._connections([("source.pressure", "valve.p_in"), ("atmosphere.pressure", "valve.p_out"),
                                        ("valve.mass_flow", "source.mass_flow_out"),
                                        ("valve.mass_flow", "atmosphere.mass_flow_in")]))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Every FMU of the tests, built once: (scene, path) by key."""
    d = tmp_path_factory.mktemp("fmus")
    out = {}
    for key, scene, comps, version in [
            ("osc-switch-3", _oscillator("switch"), None, 3), ("osc-switch-2", _oscillator("switch"), None, 2),
            ("osc-membrane-3", _oscillator("membrane"), None, 3), ("osc-membrane-2", _oscillator("membrane"), None, 2),
            ("valve-3", _valve_scene(), ["valve"], 3), ("valve-2", _valve_scene(), ["valve"], 2),
            ("valve-membrane-3", _valve_scene("membrane"), ["valve"], 3),
            ("lce-film-3", load(bundled("lce_kinetics")), ["film_270"], 3),
            ("lce-bench-3", load(bundled("lce_kinetics")), None, 3), ("lce-bench-2", load(bundled("lce_kinetics")), None, 2),
            ("ramp-3", _valve_scene("membrane"), None, 3)]:
        out[key] = (scene, export_fmu(scene, d / f"{key}.fmu", components=comps, fmi_version=version))
    return out


@pytest.fixture(scope="module")
def native(built):
    return {key: cosim.run(scene) for key, (scene, _) in built.items() if key.endswith("-3")}


def _events(result):
    """The distinct event times from cosim.last_event_time, which holds the start time until the first
    event (never NaN): rows with cosim.event_count = 0 precede every event."""
    le, n = result["cosim.last_event_time"], result["cosim.event_count"]
    assert np.all(np.isfinite(le))
    return np.unique(le[n > 0])


def _host_events(rows, last):
    """The same from the C host's column of cosim.last_event_time (the host reads Float64 only, not the
    Int64 count): the scenes it runs have no event at the start time 0, so a positive value is one."""
    assert np.all(np.isfinite(rows[:, last]))
    return np.unique(rows[rows[:, last] > 0, last])


def _sim(path, kind, scene, **kw):
    e = scene.experiment
    kw.setdefault("output", ["actuator.pressure", "cosim.event_count", "cosim.last_event_time"])
    kw.setdefault("stop_time", e.duration)
    return simulate_fmu(str(path), fmi_type=kind, output_interval=e.output_interval, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("key", ["osc-switch-3", "osc-switch-2", "osc-membrane-3", "osc-membrane-2", "valve-3", "valve-2",
                                 "valve-membrane-3", "lce-film-3", "lce-bench-3", "lce-bench-2", "ramp-3"])
def test_fmpy_validate_finds_no_problem(built, key):
    _, path = built[key]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.modelExchange is not None and md.coSimulation is not None
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    plat = "x86_64-linux" if key.endswith("-3") else "linux64"
    ident = md.modelExchange.modelIdentifier
    assert f"binaries/{plat}/{ident}.so" in names
    assert any(n.startswith(f"binaries/{plat}/libsundials_ida") for n in names)
    assert f"binaries/{plat}/SUNDIALS-LICENSE.txt" in names
    for src in ("model.c", "fmu_data.c", "fmu_model.c", "fmu_cs.c", "ida_driver.c", "cosim_model.h"):
        assert f"sources/{src}" in names
    units = {u.name for u in md.unitDefinitions}
    assert ({"Pa", "kg/s"} if not key.startswith("lce") else {"K", "W/m^2"}) <= units


@pytest.mark.parametrize("key,comps", [("osc-membrane-3", None), ("osc-switch-2", None), ("valve-2", ["valve"]),
                                       ("lce-film-3", ["film_270"])])
def test_nominals_are_the_components_scales_on_every_float(built, key, comps):
    """Every Float the simulator scales carries that scale as its nominal (> 0, as FMI requires): the
    compiler's layout for states, their derivatives (z' is scaled as z) and algebraics, the declared
    magnitude of outputs and inputs, a nonzero parameter's own magnitude; time, indicators, calculated
    parameters and the discrete event outputs carry none (the Boolean and integer ones cannot)."""
    from cosim.fmi.exporter.subsystem import select
    scene, path = built[key]
    sub = select(scene, comps)
    system = sub.system
    expected = {v.name: float(system.nominal[i]) for i, v in enumerate(system.variables)}
    expected.update({f"der({v.name})": float(system.nominal[i]) for i, v in enumerate(system.variables)
                     if v.kind == "state"})
    expected.update({v.name: float(v.nominal) for v in system.outputs if not v.integer})
    expected.update({p.target: float(p.outputs[0].nominal) for p in sub.ports})
    md = read_model_description(str(path))
    seen = params = 0
    for v in md.modelVariables:
        nominal = None if getattr(v, "nominal", None) is None else float(v.nominal)
        if v.name in expected:
            assert nominal == expected[v.name] and nominal > 0, v.name
            seen += 1
        elif v.causality == "parameter":
            start = float(v.start)
            assert nominal == (abs(start) if start != 0.0 and np.isfinite(start) else None), v.name
            params += nominal is not None
        else:
            assert nominal is None, v.name
    n_states = sum(v.kind == "state" for v in system.variables)
    assert seen >= len(system.variables) + n_states and params > 0
    assert any(v.causality == "output" and v.nominal is not None and float(v.nominal) != 1.0
               for v in md.modelVariables)   # e.g. a mass flow's 1e-5 or a temperature's 300


@pytest.mark.parametrize("key", ["osc-switch-3", "osc-switch-2"])
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_last_event_time_is_the_start_time_before_the_first_event(built, key, kind):
    """cosim.last_event_time is never NaN: it holds the start time until the first event, then the
    event's time (cosim.event_count counts them)."""
    scene, path = built[key]
    r = _sim(path, kind, scene, start_time=0.25, stop_time=6.0)
    le, n = r["cosim.last_event_time"], r["cosim.event_count"]
    assert np.all(np.isfinite(le))
    assert n[0] == 0 and le[0] == 0.25
    first = np.argmax(n > 0)
    assert first > 0 and np.all(le[:first] == 0.25) and np.all(le[first:] > 0.25)


@pytest.mark.parametrize("key", ["osc-switch-3", "osc-switch-2"])
def test_calculated_parameters_have_readable_names(built, key):
    """The actuator's residual-row scales, computed from its parameters, are named for what they are
    (no compiler slot labels such as actuator:row0:nominal) and their values are the system's."""
    scene, path = built[key]
    md = read_model_description(str(path))
    calc = {v.name: v for v in md.modelVariables if v.causality == "calculatedParameter"}
    assert calc and not any(":" in n for n in calc)
    system = build(scene)
    expect = {f"actuator.row_nominal[{k}]": system.params[system.param_labels.index(f"actuator:row{k}:nominal")]
              for k in (0, 1)}
    assert set(expect) <= set(calc)
    if key.endswith("-2"):
        return   # the values through FMI 3 below
    md_, f, d = _instance(path, "CS")
    try:
        f.enterInitializationMode()
        f.exitInitializationMode()
        for name, value in expect.items():
            assert f.getFloat64([calc[name].valueReference])[0] == value
    finally:
        f.terminate()
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)


def test_the_fmu_model_is_the_simulators_generated_c(built):
    scene, path = built["osc-switch-3"]
    with zipfile.ZipFile(path) as z:
        model_c = z.read("sources/model.c").decode()
        driver = z.read("sources/ida_driver.c").decode()
    from cosim.solver.simulate import build
    assert model_c == build(scene).c_source
    assert driver == native_backend.DRIVER_PATH.read_text()


def test_binary_finds_its_sundials_through_origin(built, tmp_path):
    if shutil.which("readelf") is None or shutil.which("ldd") is None:
        pytest.skip("readelf/ldd (binutils, libc-bin) are not installed: the binary's links cannot be listed")
    _, path = built["osc-switch-3"]
    with zipfile.ZipFile(path) as z:
        z.extractall(tmp_path)
    so = next((tmp_path / "binaries" / "x86_64-linux").glob("osc*.so"), None) or \
        next(p for p in (tmp_path / "binaries" / "x86_64-linux").glob("*.so") if "sundials" not in p.name)
    dyn = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True).stdout
    assert "$ORIGIN" in dyn and "libsundials_ida" in dyn
    ldd = subprocess.run(["ldd", str(so)], capture_output=True, text=True).stdout
    assert "not found" not in ldd
    for line in ldd.splitlines():
        if "libsundials" in line:
            assert str(so.parent) in line   # the bundled copy, not the wheel's


@pytest.mark.parametrize("fidelity", ["switch", "membrane"])
@pytest.mark.parametrize("version", [3, 2])
def test_cosimulation_is_the_native_run(built, native, fidelity, version):
    """Co-Simulation runs the simulator's IDA driver from the same start: identical to the bit."""
    scene, path = built[f"osc-{fidelity}-{version}"]
    ref = native[f"osc-{fidelity}-3"]
    r = _sim(path, "CoSimulation", scene)
    assert np.array_equal(r["time"], ref.time)
    assert np.array_equal(r["actuator.pressure"], ref["actuator.pressure"])
    assert np.array_equal(_events(r), ref.event_time)
    assert r["cosim.event_count"][-1] == len(ref.event_time)


def test_parameters_set_before_initialisation_are_the_bound_native_run(built):
    """Parameters set on the FMU (start values, before initialisation) reach the terms the model folds
    from them (System.hoisted, recomputed by the FMU's set-up in C): its Co-Simulation equals the native
    run of the scene with those values, to the bit (the folded values are the same in Python and C)."""
    scene, path = built["osc-switch-3"]
    values = {"valve.snap_pressure": 20e3, "valve.reset_pressure": 11e3, "actuator.half_pressure": 13e3,
              "valve.open_conductance": 2.5e-10}
    ref = cosim.run(load(bundled("oscillator"), {"components": {
        "valve": {"params": {"fidelity": "switch", "snap_pressure": 20e3, "reset_pressure": 11e3,
                             "open_conductance": 2.5e-10}},
        "actuator": {"params": {"half_pressure": 13e3}}}}))
    r = _sim(path, "CoSimulation", scene, start_values=values)
    assert np.array_equal(r["time"], ref.time)
    assert np.array_equal(r["actuator.pressure"], ref["actuator.pressure"])
    assert not np.array_equal(ref["actuator.pressure"], cosim.run(scene)["actuator.pressure"])


def _periods(times):
    return np.diff(times[::2])


@pytest.mark.parametrize("fidelity,fmpy_rtol", [("switch", 1e-8), ("membrane", 1e-6)])
def test_model_exchange_in_cvode_matches_native(built, native, fidelity, fmpy_rtol):
    """fmpy's CVode on the FMU's explicit derivatives (Newton on the generated Jacobian) against the
    native IDA run: event times, periods and the pressure trace within 10 x rtol."""
    scene, path = built[f"osc-{fidelity}-3"]
    ref = native[f"osc-{fidelity}-3"]
    rtol = scene.solver.rtol
    r = _sim(path, "ModelExchange", scene, relative_tolerance=fmpy_rtol)
    ev = _events(r)
    assert len(ev) == len(ref.event_time) and r["cosim.event_count"][-1] == len(ref.event_time)
    assert np.all(np.abs(ev - ref.event_time) <= 10 * rtol * ref.event_time)
    assert np.all(np.abs(_periods(ev) - _periods(ref.event_time)) <= 10 * rtol * _periods(ref.event_time))
    # pressure at output times away from the events (a kink there makes interpolation meaningless)
    t, p = r["time"], r["actuator.pressure"]
    keep = np.ones(len(t), bool)
    keep[:-1] &= np.diff(t) > 0
    keep[1:] &= np.diff(t) > 0
    far = np.min(np.abs(ref.time[:, None] - ref.event_time[None, :]), axis=1) > 0.02
    pf = np.interp(ref.time, t[keep], p[keep])
    pn = ref["actuator.pressure"]
    err = np.abs(pf - pn)[far] / (rtol * np.abs(pn[far]) + rtol * 1e5)
    assert err.max() < 10


@pytest.mark.slow
def test_fmi2_and_fmi3_give_the_same_trajectories(built):
    for fidelity, fmpy_rtol in (("switch", 1e-8), ("membrane", 1e-6)):
        s3, p3 = built[f"osc-{fidelity}-3"]
        s2, p2 = built[f"osc-{fidelity}-2"]
        for kind in ("ModelExchange", "CoSimulation"):
            a = _sim(p3, kind, s3, relative_tolerance=fmpy_rtol)
            b = _sim(p2, kind, s2, relative_tolerance=fmpy_rtol)
            assert np.array_equal(a["time"], b["time"])
            assert np.array_equal(a["actuator.pressure"], b["actuator.pressure"])


def _ramp_input(names):
    t = np.linspace(0.0, 2 * RAMP, 401)
    p_in = 101325.0 + np.interp(t, [0.0, RAMP, 2 * RAMP], [0.0, 30e3, 0.0])
    cols = {"valve.p_in": p_in, "valve.p_out": np.full_like(t, 101325.0)}
    return np.array(list(zip(t, *(cols[n] for n in names))), dtype=[("time", float)] + [(n, float) for n in names])


@pytest.mark.parametrize("version", [3, 2])
def test_valve_alone_with_pressures_as_inputs(built, native, version):
    """The valve as an FMU: its connections to the rest of the scene become inputs (p_in, p_out)
    and outputs (mass flow). Fed the same pressure ramp, it snaps at P_c = 25 kPa and P_r = 12 kPa
    (closed form) and vents the native run's mass flow."""
    scene, path = built[f"valve-{version}"]
    ref = native["valve-3"]
    md = read_model_description(str(path))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    assert sorted(inputs) == ["valve.p_in", "valve.p_out"]
    exact = np.array([25.0 / 30.0 * RAMP, RAMP + 18.0 / 30.0 * RAMP])
    r = _sim(path, "ModelExchange", scene, input=_ramp_input(inputs), relative_tolerance=1e-8,
             output=["valve.mass_flow", "cosim.event_count", "cosim.last_event_time"])
    assert np.allclose(_events(r), exact, rtol=1e-12, atol=0)
    mf = np.interp(ref.time, r["time"], r["valve.mass_flow"])
    assert np.allclose(mf, ref["valve.mass_flow"], rtol=1e-9, atol=1e-12 * np.abs(ref["valve.mass_flow"]).max())
    # Co-Simulation holds the inputs over each step (set at its start): the snap is found at the end
    # of the step after the input crosses, never before the crossing
    h = scene.experiment.output_interval
    c = _sim(path, "CoSimulation", scene, input=_ramp_input(inputs),
             output=["valve.mass_flow", "cosim.event_count", "cosim.last_event_time"])
    ev = _events(c)
    assert len(ev) == 2 and np.all(ev >= exact - 1e-12) and np.all(ev <= exact + 2 * h + 1e-9)


def test_membrane_valve_alone(built, native, tmp_path, host):
    """The membrane valve as an FMU. fmpy's CVode evaluates derivatives without re-applying
    time-varying inputs (only its event-indicator callback does), so it is fed a held pressure; the C
    host, which sets the input before every evaluation, runs the 0 -> 30 -> 0 kPa ramp."""
    scene, path = built["valve-membrane-3"]
    step = _valve_step_scene()
    with pytest.warns(RuntimeWarning, match="stuck open"):
        ref = cosim.run(step)
    assert len(ref.event_time) == 1
    held = np.array([(0.0, 101325.0 + 30e3, 101325.0), (1.0, 101325.0 + 30e3, 101325.0)],
                    dtype=[("time", float), ("valve.p_in", float), ("valve.p_out", float)])
    r = _sim(path, "ModelExchange", step, input=held, relative_tolerance=1e-8,
             output=["valve.position", "cosim.event_count", "cosim.last_event_time"])
    rtol = step.solver.rtol
    assert np.all(np.abs(_events(r) - ref.event_time) <= 10 * rtol * ref.event_time)
    pos = np.interp(ref.time, r["time"], r["valve.position"])
    assert np.max(np.abs(pos - ref["valve.position"])) <= 10 * rtol * 1e2   # position nominal 1; fast snap
    # the ramp in the C host (CVode at rtol 1e-8, output every 0.2 ms) against the native run
    ramp = native["valve-membrane-3"]
    table = [(0.0, 101325.0), (RAMP, 101325.0 + 30e3), (2 * RAMP, 101325.0)]
    me = _run_host(host, path, tmp_path / "ramp", "me", 2 * RAMP, 2e-4,
                   ["valve.position", "cosim.last_event_time"], ("valve.p_in", table))
    ev = _host_events(me, 2)
    snaps = ramp.event_time[np.array([n.startswith("snap") for n in ramp.event_name])]
    assert len(ev) == 2 and np.all(np.abs(ev - snaps) <= 1e-6 * snaps)
    # Co-Simulation in fmpy on the ramp: the inputs are held over each step, so the snaps lag by
    # at most two communication steps
    h = scene.experiment.output_interval
    c = _sim(path, "CoSimulation", scene, input=_ramp_input(["valve.p_in", "valve.p_out"]),
             output=["valve.position", "cosim.event_count", "cosim.last_event_time"])
    ev = _events(c)
    assert len(ev) == 2 and np.all(ev >= snaps - 1e-9) and np.all(ev <= snaps + 2 * h)


def _continuous_time(f):
    """Initialise an FMI 3 Model Exchange instance and bring it into Continuous-Time Mode."""
    f.enterInitializationMode(startTime=0.0)
    f.exitInitializationMode()
    f.updateDiscreteStates()
    f.enterContinuousTimeMode()


def _instance(path, kind, name="t"):
    from fmpy import extract
    from fmpy.fmi3 import FMU3Model, FMU3Slave
    md = read_model_description(str(path))
    d = extract(str(path))
    ident = (md.modelExchange if kind == "ME" else md.coSimulation).modelIdentifier
    f = (FMU3Model if kind == "ME" else FMU3Slave)(guid=md.guid, unzipDirectory=d, modelIdentifier=ident,
                                                   instanceName=name)
    f.instantiate()
    return md, f, d


def test_directional_derivatives_are_exact(built):
    """d der(x)/dx, d outputs/dx and d outputs/du from the generated Jacobian equal central differences."""
    _, path = built["osc-membrane-3"]
    md, f, d = _instance(path, "ME")
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        _continuous_time(f)
        nx = len(md.derivatives)
        states = [u.variable.derivative.valueReference for u in md.derivatives]
        ders = [u.variable.valueReference for u in md.derivatives]
        x0 = np.array(f.getFloat64(states))
        x0[states.index(vr["valve.position"])] = -0.9
        x0[states.index(vr["actuator.mass"])] *= 1.15
        unknowns = ders + [vr["valve.mass_flow"], vr["actuator.pressure"]]

        def values(x):
            f.setContinuousStates((ctypes.c_double * nx)(*x), nx)
            return np.array(f.getFloat64(unknowns))

        f.setTime(1.0)
        for j, s in enumerate(states):
            v0 = values(x0)
            got = np.array(f.getDirectionalDerivative(unknowns, [s], [1.0]))
            h = 1e-4 * max(abs(x0[j]), float(md.modelVariables[s].nominal or 1.0))
            xp, xm = x0.copy(), x0.copy()
            xp[j] += h
            xm[j] -= h
            fd = (values(xp) - values(xm)) / (2 * h)
            scale = np.abs(fd) + np.abs(got) + 1e-30
            noise = 1e-10 * (np.abs(v0) + np.abs(v0).max() * 1e-3) / h   # round-off of the differences
            assert np.all(np.abs(got - fd) <= 1e-5 * scale + noise), (md.modelVariables[s].name, got, fd)
    finally:
        f.terminate()
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    # inputs: the valve's mass flow against its upstream pressure
    _, path = built["valve-3"]
    md, f, d = _instance(path, "ME")
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        f.enterInitializationMode(startTime=0.0)
        f.setFloat64([vr["valve.p_in"]], [101325.0 + 15e3])
        f.exitInitializationMode()
        f.updateDiscreteStates()
        f.enterContinuousTimeMode()
        f.enterEventMode()      # open the valve: p_in beyond P_c
        f.setFloat64([vr["valve.p_in"]], [101325.0 + 26e3])
        f.updateDiscreteStates()
        f.enterContinuousTimeMode()
        assert f.getBoolean([vr["valve.is_open"]]) == [True]
        for p in (101325.0 + 20e3, 101325.0 + 5e3):
            f.setFloat64([vr["valve.p_in"]], [p])
            got = f.getDirectionalDerivative([vr["valve.mass_flow"]], [vr["valve.p_in"]], [1.0])[0]
            h = 1.0
            f.setFloat64([vr["valve.p_in"]], [p + h])
            up = f.getFloat64([vr["valve.mass_flow"]])[0]
            f.setFloat64([vr["valve.p_in"]], [p - h])
            down = f.getFloat64([vr["valve.mass_flow"]])[0]
            assert got > 0 and abs(got - (up - down) / (2 * h)) <= 1e-6 * abs(got)
    finally:
        f.terminate()
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)


def test_fmu_state_get_set_and_serialise(built):
    """Co-Simulation: a state saved at t1, serialised and restored, continues bit for bit as the run
    that went on from t1 (a taken state is a restart point of IDA on both paths); foreign bytes are
    refused."""
    scene, path = built["osc-switch-3"]
    md, f, d = _instance(path, "CS")
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        def want():
            return f.getFloat64([vr["actuator.pressure"]]) + f.getInt64([vr["cosim.event_count"]])

        f.enterInitializationMode(startTime=0.0, stopTime=10.0)
        f.exitInitializationMode()
        h, t = 0.005, 0.0
        for k in range(600):
            f.doStep(t, h)
            t = (k + 1) * h
        state = f.getFMUState()
        blob = f.serializeFMUState(state)
        f.freeFMUState(state)
        first = []
        for k in range(600, 1400):
            f.doStep(t, h)
            t = (k + 1) * h
            first.append(want())
        restored = f.deserializeFMUState(blob)
        f.setFMUState(restored)
        f.freeFMUState(restored)
        t = 600 * h
        assert f.getFloat64([vr["time"]])[0] == t
        again = []
        for k in range(600, 1400):
            f.doStep(t, h)
            t = (k + 1) * h
            again.append(want())
        first, again = np.array(first), np.array(again)
        assert first[-1, 1] > first[0, 1]                         # 2 more valve cycles, with events
        assert np.array_equal(first, again)                       # bit for bit
        bad = bytearray(blob)
        bad[12] ^= 0xFF                                           # byte-order marker
        with pytest.raises(Exception):
            f.deserializeFMUState(bytes(bad))
        with pytest.raises(Exception):
            f.deserializeFMUState(blob[:-8])
    finally:
        f.terminate()
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)


def test_model_exchange_state_restores_exactly(built):
    _, path = built["osc-membrane-3"]
    md, f, d = _instance(path, "ME")
    try:
        _continuous_time(f)
        nx = len(md.derivatives)
        buf = (ctypes.c_double * nx)()
        f.getContinuousStates(buf, nx)
        x = np.array(buf[:])
        f.setTime(0.7)
        f.setContinuousStates((ctypes.c_double * nx)(*(x * 1.01)), nx)
        f.getContinuousStateDerivatives(buf, nx)
        before = np.array(buf[:])
        blob = f.serializeFMUState(f.getFMUState())
        f.setTime(2.0)
        f.setContinuousStates((ctypes.c_double * nx)(*x), nx)
        s = f.deserializeFMUState(blob)
        f.setFMUState(s)
        f.getContinuousStateDerivatives(buf, nx)
        assert np.array_equal(np.array(buf[:]), before)
    finally:
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)


def test_strict_mode_refuses_wrong_calls(built):
    from fmpy.fmi1 import FMICallException
    _, path = built["osc-switch-3"]
    md, f, d = _instance(path, "CS")
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        with pytest.raises(FMICallException):
            f.doStep(0.0, 0.01)                                   # before initialisation
        f.enterInitializationMode(startTime=0.0, stopTime=1.0)
        with pytest.raises(FMICallException):
            f.setFloat64([vr["actuator.mass"] + 10_000], [1.0])   # unknown value reference
        f.exitInitializationMode()
        with pytest.raises(FMICallException):
            f.setFloat64([vr["valve.snap_pressure"]], [20e3])     # a fixed parameter after initialisation
        with pytest.raises(FMICallException):
            f.setFloat64([vr["valve.mass_flow"]], [0.0])          # a calculated output
        with pytest.raises(FMICallException):
            f.doStep(0.5, 0.01)                                   # not the FMU's current time
        with pytest.raises(FMICallException):
            f.doStep(0.0, 2.0)                                    # past the stop time
    finally:
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    # a wrong instantiation token is refused
    from fmpy import extract
    from fmpy.fmi3 import FMU3Model
    d = extract(str(path))
    try:
        g = FMU3Model(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier)
        with pytest.raises(Exception):
            g.instantiate()
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host"))


def _run_host(host, path, tmp, mode, stop, step, names, inp=None, rtol=1e-8):
    return run_host(host, path, mode, stop, step, names, rtol=rtol, inp=inp, folder=tmp, timeout=120)


def test_c_host_without_python_matches_fmpy(built, host, tmp_path):
    """The C host (dlopen, no Python) runs the FMU's binary: Co-Simulation equals fmpy's to the bit;
    its CVode Model Exchange loop gives the same event times within 10 x rtol."""
    scene, path = built["osc-switch-3"]
    names = ["actuator.pressure", "cosim.last_event_time"]
    cs = _run_host(host, path, tmp_path / "cs", "cs", 30.0, 0.005, names)
    ref = _sim(path, "CoSimulation", scene)
    assert np.array_equal(cs[:, 0], ref["time"])
    assert np.array_equal(cs[:, 1], ref["actuator.pressure"])
    me = _run_host(host, path, tmp_path / "me", "me", 30.0, 0.005, names)
    ev = _host_events(me, 2)
    ref_ev = _events(ref)
    assert ref_ev.min() > 0.0
    rtol = scene.solver.rtol
    assert len(ev) == len(ref_ev) and np.all(np.abs(ev - ref_ev) <= 10 * rtol * ref_ev)
    # the valve alone, its upstream pressure fed by the host
    scene, path = built["valve-3"]
    table = [(0.0, 101325.0), (RAMP, 101325.0 + 30e3), (2 * RAMP, 101325.0)]
    me = _run_host(host, path, tmp_path / "valve", "me", 2 * RAMP, 0.01,
                   ["valve.mass_flow", "cosim.last_event_time"], ("valve.p_in", table))
    ev = _host_events(me, 2)
    assert np.allclose(ev, [25.0 / 30.0 * RAMP, RAMP + 18.0 / 30.0 * RAMP], rtol=0, atol=1e-11)


def test_bad_requests_are_refused_before_building(tmp_path):
    scene = _oscillator("switch")
    with pytest.raises(SceneError, match="no component named 'pipe'"):
        export_fmu(scene, tmp_path / "x.fmu", components=["pipe"])
    with pytest.raises(SceneError, match="expected 2 or 3"):
        export_fmu(scene, tmp_path / "x.fmu", fmi_version=1)
    with pytest.raises(SceneError, match="ending in .fmu"):
        export_fmu(scene, tmp_path / "x.zip")
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_command_line_export(tmp_path):
    out = tmp_path / "valve.fmu"
    run = subprocess.run([sys.executable, "-m", "cosim", "export-fmu", "oscillator", "--component", "valve", "--fmi-version", "2",
                          "--set", 'components.valve.params.fidelity="membrane"', "-o", str(out)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr
    assert validate_fmu(str(out)) == []
    md = read_model_description(str(out))
    assert md.fmiVersion == "2.0" and {"valve.position", "valve.p_in"} <= {v.name for v in md.modelVariables}
    bad = subprocess.run([sys.executable, "-m", "cosim", "export-fmu", "oscillator", "--component", "pipe", "-o",
                          str(tmp_path / "x.fmu")], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert bad.returncode == 2 and "no component named 'pipe'" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "x.fmu").exists()


@pytest.mark.slow
def test_sources_alone_rebuild_the_binary(built, host, tmp_path):
    """sources/ holds everything needed: compiled as sources/README.txt says (against this machine's
    SUNDIALS 7), the rebuilt binary runs in the C host exactly as the shipped one."""
    from cosim.fmi.exporter.build import fmi_headers
    scene, path = built["osc-membrane-3"]
    with zipfile.ZipFile(path) as z:
        z.extractall(tmp_path / "fmu")
    src = tmp_path / "fmu" / "sources"
    readme = (src / "README.txt").read_text()
    units = readme.split("Translation units:")[1].splitlines()[0].split()
    assert "ida_driver.c" in units and "events.c" in units and "model.c" in units
    libs = native_backend.find_sundials()
    rebuilt = tmp_path / "rebuilt" / "binaries" / "x86_64-linux"
    rebuilt.mkdir(parents=True)
    ident = read_model_description(str(path)).coSimulation.modelIdentifier
    cmd = [native_backend.compiler(), "-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off", "-fvisibility=hidden",
           f"-I{src}", f"-I{fmi_headers()}", "-o", str(rebuilt / f"{ident}.so"), *(str(src / u) for u in units),
           *(libs[k] for k in ("ida", "sunlinsoldense", "sunlinsolband", "sunmatrixdense", "sunmatrixband",
                               "sunmatrixsparse", "nvecserial", "core")), f"-Wl,-rpath,{libs['libdir']}", "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    shutil.copy(tmp_path / "fmu" / "modelDescription.xml", tmp_path / "rebuilt" / "modelDescription.xml")
    runs = []
    for root in (tmp_path / "fmu", tmp_path / "rebuilt"):
        so = root / "binaries" / "x86_64-linux" / f"{ident}.so"
        runs.append(run_host(host, path, "cs", 3.0, 0.005, ["actuator.pressure"], binary=so, folder=tmp_path / "x"))
    assert np.array_equal(runs[0], runs[1]) and len(runs[0]) == 601


def _declared(path):
    """{unknown vr: set of known vrs} from the FMI 3 model structure (derivatives and outputs)."""
    import xml.etree.ElementTree as ET
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    out = {}
    for el in root.find("ModelStructure"):
        if el.tag in ("Output", "ContinuousStateDerivative") and "dependencies" in el.attrib:
            out[int(el.attrib["valueReference"])] = {int(x) for x in el.attrib["dependencies"].split()}
    return out


@pytest.mark.parametrize("key", ["osc-membrane-3", "valve-3"])
def test_declared_dependencies_cover_every_nonzero_derivative(built, key):
    _, path = built[key]
    declared = _declared(path)
    assert declared
    md, f, d = _instance(path, "ME")
    try:
        _continuous_time(f)
        knowns = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        knowns += [u.variable.derivative.valueReference for u in md.derivatives]
        unknowns = sorted(declared)
        for k in knowns:
            sens = f.getDirectionalDerivative(unknowns, [k], [1.0])
            for u, s in zip(unknowns, sens):
                if s != 0.0:
                    assert k in declared[u], (u, k, s)
        # and the structure is not trivially "everything": the pump's flow reads no state
        vr = {v.name: v.valueReference for v in md.modelVariables}
        if "pump.mass_flow" in vr:
            assert declared[vr["pump.mass_flow"]] == set()
    finally:
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)


@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_responsive_material_film_alone(built, kind):
    """A responsive-material module (the CNT-LCE film of Fig. S18) as an FMU: the lamp's irradiance and
    the ambient temperature become inputs; fed the lamp's 240 s on/off step, the film's temperature
    follows the native run of the whole bench within 10 x rtol."""
    scene, path = built["lce-film-3"]
    ref = cosim.run(scene)
    on, ambient = ref["bench_270.irradiance_0"][0], ref["bench_270.temperature_0"][0]
    assert on > 1e3 and ref["bench_270.irradiance_0"][-1] == 0.0
    names = ["film_270.irradiance", "film_270.ambient_temperature"]
    inputs = {v.name for v in read_model_description(str(path)).modelVariables if v.causality == "input"}
    assert inputs == set(names)
    table = np.array([(0.0, on, ambient), (240.0, on, ambient), (240.0, 0.0, ambient), (600.0, 0.0, ambient)],
                     dtype=[("time", float)] + [(n, float) for n in names])
    r = _sim(path, kind, scene, input=table, relative_tolerance=1e-8,
             output=["film_270.temperature", "film_270.actuation_strain"])
    t = ref.time
    far = np.abs(t - 240.0) > 1.0
    temp = np.interp(t, r["time"], r["film_270.temperature"])
    native_temp = ref["film_270.temperature"]
    rtol = scene.solver.rtol
    assert np.all(np.abs(temp - native_temp)[far] <= 10 * rtol * native_temp[far])
    assert native_temp.max() - native_temp[0] > 50.0          # the film heated up: a real test
    strain = np.interp(t, r["time"], r["film_270.actuation_strain"])
    assert np.max(np.abs(strain - ref["film_270.actuation_strain"])[far]) <= 1e-4 * ref["film_270.actuation_strain"].max()


@pytest.mark.parametrize("key,var,fmpy_rtol", [("lce-bench-3", "film_270.temperature", 1e-8),
                                               ("lce-bench-2", "film_420.temperature", 1e-8),
                                               ("ramp-3", "valve.position", 1e-6)])
def test_whole_scenes_with_time_events(built, key, var, fmpy_rtol):
    """Scheduled events travel with the FMU: the lamps switched off at 240 s (three benches of Fig. S18)
    and a pressure table's breakpoints. Co-Simulation is the native run to the bit (the driver stops at
    each); Model Exchange reports them as nextEventTime (the one at the stop time is not applied, as
    in the simulator) and stays within 10 x rtol."""
    scene, path = built[key]
    ref = cosim.run(scene)
    timed = [e for e in ref.event_name if e.startswith(("lamp", "breakpoint"))]
    assert timed
    out = [var, "cosim.event_count", "cosim.last_event_time"]
    c = _sim(path, "CoSimulation", scene, output=out)
    assert np.array_equal(c["time"], ref.time) and np.array_equal(c[var], ref[var])
    assert c["cosim.event_count"][-1] == len(ref.event_time)
    m = _sim(path, "ModelExchange", scene, output=out, relative_tolerance=fmpy_rtol)
    assert m["cosim.event_count"][-1] == len(ref.event_time)
    ev, ref_ev = _events(m), np.unique(ref.event_time)
    rtol = max(scene.solver.rtol, fmpy_rtol)   # the looser of the two integrators' tolerances
    assert len(ev) == len(ref_ev) and np.all(np.abs(ev - ref_ev) <= 10 * rtol * ref_ev)
    if var.endswith("temperature"):
        x = np.interp(ref.time, m["time"], m[var])
        assert np.all(np.abs(x - ref[var]) <= 10 * rtol * ref[var])


def test_two_instances_do_not_share_state(built):
    """Instances keep all their data to themselves: two Co-Simulation instances stepped alternately,
    one of them with another snap pressure, give each the results of a run alone."""
    scene, path = built["osc-switch-3"]
    runs = []
    md, a, d1 = _instance(path, "CS", "a")
    _, b, d2 = _instance(path, "CS", "b")
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        for f, snap in ((a, 22e3), (b, 18e3)):
            f.enterInitializationMode(startTime=0.0, stopTime=6.0)
            f.setFloat64([vr["valve.snap_pressure"]], [snap])
            f.exitInitializationMode()
        t, h, rows = 0.0, 0.005, ([], [])
        for k in range(1200):
            step = (k + 1) * h - t          # communication points k * h, as fmpy's
            for f, out in zip((a, b), rows):
                f.doStep(t, step)
                out.append(f.getFloat64([vr["actuator.pressure"]]) + f.getInt64([vr["cosim.event_count"]]))
            t = (k + 1) * h
        runs = [np.array(r) for r in rows]
    finally:
        for f in (a, b):
            f.terminate()
            f.freeInstance()
        shutil.rmtree(d1, ignore_errors=True)
        shutil.rmtree(d2, ignore_errors=True)
    alone = _sim(path, "CoSimulation", scene, stop_time=6.0)
    assert np.array_equal(runs[0][:, 0], alone["actuator.pressure"][1:])
    assert runs[1][-1, 1] > runs[0][-1, 1]          # the lower snap pressure cycles faster
    assert runs[1][:, 0].max() < runs[0][:, 0].max()


@pytest.mark.slow
def test_the_whole_crawler_passes_its_first_breakaway_as_model_exchange(tmp_path):
    """The crawler (pump, valve, HGO actuator, table body, planar gait on body-wide feet) as one ME FMU in
    fmpy's CVode: at each derivative call the FMU solves the algebraic balance (extension rate, pose
    rates) by Newton. At the front feet's first breakaway (t = 0.093 s) a full Newton step overshoots
    onto the friction law's flat tail; an undamped Newton stopped the run there. With the halved steps
    it runs on: until the first valve opening (2.6 s) the crawl equals the native run's to 2e-8 m
    (CVode at rtol 1e-8 against IDA at 1e-9). fmpy's ME loop then locates the valve's events and steps to
    its output grid in its own way, which shifts the slide after each opening by under a micrometre
    (measured 0.7 um of the 9 cm at 0.05 s outputs, 4 um at 0.1 s): 1e-4 of the distance overall. The CS FMU
    is the native run itself (bitwise)."""
    scene = load(bundled("crawler"), {"experiment": {"duration": "5 s", "output_interval": "0.05 s"}})
    path = export_fmu(scene, tmp_path / "crawler.fmu")
    # the native reference on a 1 ms grid: fmpy adds rows at the events' own times, between the 0.05 s ones
    tight = cosim.run(load(bundled("crawler"), {"experiment": {"duration": "5 s", "output_interval": "1 ms"},
                                                "solver": {"rtol": 1e-9}}))
    me = simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=5.0, output_interval=0.05, relative_tolerance=1e-8,
                      output=["gait.centre_x"])
    x_native = np.interp(me["time"], tight.time, tight["gait.centre_x"])
    before = me["time"] < 2.5
    assert np.abs(me["gait.centre_x"][before] - x_native[before]).max() < 2e-8
    crawled = tight["gait.centre_x"][-1]
    assert crawled > 0.05
    assert np.abs(me["gait.centre_x"] - x_native).max() < 1e-4 * crawled
    cs = simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=5.0, output_interval=0.05, output=["gait.centre_x"])
    np.testing.assert_array_equal(cs["gait.centre_x"][-1], cosim.run(scene)["gait.centre_x"][-1])

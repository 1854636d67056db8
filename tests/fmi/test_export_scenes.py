"""Every bundled scene exported as one FMU runs in an importer the project did not build into cosim:
the C host tests/fmu_host/host.c (no Python; FMI 2.0 and 3.0; Model Exchange on SUNDIALS CVode,
Co-Simulation by doStep) and FMPy's Model Exchange (CVode, its default settings), each on a short
horizon per scene (experiments/fmu_exchange.py CASES), against the native run of the same scene on
the same output grid.

- Co-Simulation runs the simulator's own IDA driver inside the FMU, with the native run's settings
  and output grid: equal to the bit.
- Model Exchange integrates the same equations with another integrator (CVode's BDF on the FMU's
  derivatives): the error, max over the compared outputs of max_t |y - y_native| / max(max_t |y_native|,
  nominal),
  falls with the importer's tolerance. Measured at host rtol 1e-8 (2026-12-24): at most 3.6e-5
  (crawler: the valve opens within ~1e-7 s of the native time and the pressure drops fast there);
  bound 1e-3. FMPy at its defaults (the DefaultExperiment's tolerance, the scene's rtol 2e-7 .. 1e-6):
  at most 4.3e-5 (the outputs of the first valve cycles); bound 1e-3.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fmpy", reason="fmpy (the 'fmu' extra) is not installed: FMU export cannot be checked")

from cosim.solver.native import backend as native_backend  # noqa: E402
from cosim.solver.simulate import run  # noqa: E402

import fmu_exchange as fx  # noqa: E402  (experiments/fmu_exchange.py)
from fmu_host.run import compile_host, run_host  # noqa: E402  (tests/fmu_host/run.py)

if native_backend.compiler() is None:
    pytest.skip("no C compiler: FMUs cannot be built", allow_module_level=True)

ME_BOUND = 1e-3
HOST_ME_RTOL = 1e-8


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host"))


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """{scene: (native result, {version: FMU path})}, each scene assembled once for both versions."""
    folder = tmp_path_factory.mktemp("scenes")
    return {name: (run(fx.native_scene(name)), fx.export(name, folder)) for name in fx.CASES}


def _host(host, name, path, mode, rtol):
    stop, dt, outs = fx.CASES[name]
    rows = run_host(host, path, mode, stop, dt, outs, rtol=rtol)
    keep = fx._grid_rows(rows[:, 0], dt)
    return rows[keep, 0], {o: rows[keep, 1 + k] for k, o in enumerate(outs)}


@pytest.mark.parametrize("version", fx.VERSIONS)
@pytest.mark.parametrize("name", list(fx.CASES))
def test_c_host_cosimulation_is_the_native_run(exported, host, name, version):
    native, paths = exported[name]
    t, values = _host(host, name, paths[version], "cs", 1e-6)   # (CS: the FMU's own IDA at the scene's rtol)
    assert fx.error(native, t, values, fx.nominals(paths[3])) == 0.0
    for o, y in values.items():
        assert np.array_equal(y, np.asarray(native[o]))


@pytest.mark.parametrize("version", fx.VERSIONS)
@pytest.mark.parametrize("name", list(fx.CASES))
def test_c_host_model_exchange_follows_the_native_run(exported, host, name, version):
    native, paths = exported[name]
    t, values = _host(host, name, paths[version], "me", HOST_ME_RTOL)
    err = fx.error(native, t, values, fx.nominals(paths[3]))
    assert 0.0 < err <= ME_BOUND   # another integrator: never the same bits, always close


@pytest.mark.parametrize("name", list(fx.CASES))
def test_fmpy_model_exchange_at_its_defaults_follows_the_native_run(exported, name):
    native, paths = exported[name]
    t, values = fx.run_importer("fmpy", name, paths[3], "ModelExchange")
    assert fx.error(native, t, values, fx.nominals(paths[3])) <= ME_BOUND


@pytest.mark.parametrize("rtol", [1e-6, 1e-7, 1e-8])
@pytest.mark.parametrize("name", ["phototaxis", "phototaxis_stroke"])
def test_the_robot_integrates_in_fmpy_at_every_tolerance(exported, name, rtol):
    """The issue's failures: phototaxis stopped at t = 0.139 s at rtol 1e-8 ("Newton did not converge"),
    phototaxis_stroke at 1.5 s ("singular Newton matrix"): the runtime's Newton is now globalised."""
    from fmpy import simulate_fmu   # deferred: the optional fmu extra (skipped above without it)
    native, paths = exported[name]
    stop, dt, outs = fx.CASES[name]
    r = simulate_fmu(str(paths[2 if rtol == 1e-7 else 3]), fmi_type="ModelExchange", stop_time=stop,
                     output_interval=dt, output=outs, relative_tolerance=rtol)
    keep = fx._grid_rows(np.asarray(r["time"]), dt)
    values = {o: np.asarray(r[o])[keep] for o in outs}
    assert fx.error(native, np.asarray(r["time"])[keep], values, fx.nominals(paths[3])) <= ME_BOUND

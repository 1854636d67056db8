"""End to end: a scene to a Dataset, the native fallback, and the experiment script."""

from __future__ import annotations

import runpy
import sys

import numpy as np
import pytest

import cosim
from cosim.solver.native import build as native_build
from cosim.io import results
from cosim.io.scene import bundled, load


def short_default(**extra):
    return load(bundled("oscillator"), {"experiment": {"duration": 6.0}, **extra})


def test_dataset_has_units_long_names_modes_events_and_stats(tmp_path):
    res = cosim.run(short_default())
    ds = results.to_dataset(res)
    assert ds["actuator.pressure"].attrs["units"] == "Pa"
    assert ds["actuator.pressure"].attrs["long_name"] == "absolute pressure in the chamber"
    assert ds["valve.mode"].dtype == np.int32 and set(np.unique(ds["valve.mode"].values)) == {0, 1}
    assert ds["valve.mode"].attrs["flag_meanings"] == "closed open"
    assert list(ds["event_component"].values[:2]) == ["valve", "valve"]
    assert ds.attrs["stats_steps"] > 0 and ds.attrs["stats_res_evals"] > 0 and ds.attrs["stats_wall_time"] > 0
    assert ds.attrs["stats_jac_evals"] > 0 and ds.attrs["stats_n_events"] == len(ds["event_time"])
    assert ds.attrs["solver_rtol"] == 1e-6 and ds.attrs["cosim_version"] == cosim.__version__
    assert "[components.valve]" in ds.attrs["scene"]
    path = results.write_netcdf(ds, tmp_path / "run.nc")
    back = results.read_dataset(path)
    np.testing.assert_array_equal(back["actuator.gauge_pressure"].values, res["actuator.gauge_pressure"])
    assert back.attrs["scene"] == ds.attrs["scene"]


def test_native_falls_back_to_the_reference_and_says_so(monkeypatch):
    def unavailable(source):
        raise native_build.NativeUnavailable("no C compiler found (test)")
    monkeypatch.setattr(native_build, "build", unavailable)
    res = cosim.run(short_default())
    assert res.attrs["backend"] == "reference" and res.attrs["backend_requested"] == "native"
    assert "no C compiler found (test)" in res.attrs["backend_fallback"]
    assert res.attrs["stats"]["backend"] == "reference" and "no C compiler" in res.attrs["stats"]["fallback"]
    assert res.attrs["stats"]["steps"] > 0


def test_parameter_change_reuses_the_compiled_model():
    a = cosim.run(short_default())
    b = cosim.run(short_default(components={"pump": {"params": {"flow_rate": "2 mL/s"}}}))
    assert a.attrs["structure_hash"] == b.attrs["structure_hash"]
    assert b.attrs["stats"]["cache_hit"]
    # more flow fills faster: the first opening comes earlier
    first = [r.event_time[0] for r in (a, b)]
    assert first[1] < first[0]


def test_pressure_oscillation_experiment_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["pressure_oscillation.py", "--out", str(tmp_path), "--duration", "12"])
    runpy.run_path("experiments/pressure_oscillation.py", run_name="__main__")
    out = capsys.readouterr().out
    assert "period" in out and "trough" in out and "rise (filling)" in out
    assert (tmp_path / "pressure_oscillation.png").stat().st_size > 10_000
    for fid in ("switch", "membrane"):
        assert (tmp_path / f"pressure_oscillation_{fid}.nc").exists()


def test_fig7_oscillator_is_a_sawtooth_between_reset_and_snap():
    from cosim.analysis.oscillation import cycle_metrics
    res = cosim.run(load(bundled("oscillator"), {"experiment": {"output_interval": "1 ms"}}))
    m = cycle_metrics(res, "valve", "actuator.gauge_pressure")
    # [SM] "Operational principle": the pressure oscillates with a 12 kPa minimum; P_c = 22 kPa (docs/facts.md Gaps 4)
    assert m.trough == pytest.approx(12e3, abs=20) and m.peak == pytest.approx(22e3, abs=20)
    assert m.rise_time > 5 * m.fall_time            # slow rise (supply-limited), fast fall (vent-limited)
    assert 2.0 < m.period < 6.0                       # docs/facts.md Gaps 5 estimate: 2-6 s
    assert m.period_spread < 1e-3 * m.period          # a limit cycle: every period the same
    # the robot elongates < 10 % at the 12 kPa trough ([SM] "Operational principle")
    eps = res["actuator.extension"][res.time > 10]
    assert eps.min() < 0.10


def test_a_parameter_change_recompiles_nothing_and_is_physical():
    # choked filling: dp/dt = R T C rho0 p_s / V is proportional to the chamber gas temperature T;
    # changing T re-assembles (ms) but reuses the compiled model (parameters are runtime values)
    import scenes
    from cosim.io.scene import loads
    text = scenes.filling(supply_gauge=500e3, conductance=1e-9, volume=1e-4, duration=0.1, interval=0.01)
    base = cosim.run(loads(text))
    hot = cosim.run(loads(text, {"components": {"tank": {"params": {"temperature": 2 * 293.15}}}}))
    rise = [r["tank.pressure"][-1] - r["tank.pressure"][0] for r in (base, hot)]
    assert rise[1] == pytest.approx(2 * rise[0], rel=1e-6)
    assert hot.attrs["structure_hash"] == base.attrs["structure_hash"] and hot.attrs["stats"]["cache_hit"]

"""Design sweeps on Dask (cosim.sweep): a real distributed.LocalCluster with two worker processes,
a scheduler and workers started as separate processes, a killed worker, an interrupted sweep."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import cosim
from cosim.analysis import metrics
from cosim.io import scene as scene_io
from cosim import sweep
from cosim.analysis.oscillation import cycle_metrics

TIMEOUT = 60
BENCH = "scene.toml"     # written beside each sweep file: the sweeps name it relative to themselves
# docs/performance.md §1's oscillator without the feet (the bundled oscillator_benchmark as of this test):
# regulated supply behind an ISO 6358 restriction, 10 mL actuator, bistable valve
SCENE = """
[meta]
name = "sweep_test_oscillator"
[solver]
rtol = 1e-6
[experiment]
duration = "20 s"
output_interval = "50 ms"
[components.supply]
type = "pressure_source"
params = { gauge_pressure = "40 kPa" }
[components.inlet]
type = "orifice"
params = { conductance = "4.5e-11 m^3/(s*Pa)", critical_ratio = 0.4 }
[components.actuator]
type = "actuator_chamber"
params = { rest_volume = "10 mL", max_extension = 0.34, half_pressure = "15 kPa", pressure_width = "7 kPa" }
[components.valve]
type = "bistable_valve"
params = { snap_pressure = "25 kPa", reset_pressure = "12 kPa", open_conductance = "2e-10 m^3/(s*Pa)", critical_ratio = 0.4 }
[components.atmosphere]
type = "atmosphere"
[[connections]]
from = "supply.pressure"
to = "inlet.p_a"
[[connections]]
from = "actuator.pressure"
to = "inlet.p_b"
[[connections]]
from = "inlet.mass_flow"
to = "actuator.mass_flow_in"
[[connections]]
from = "inlet.mass_flow"
to = "supply.mass_flow_out"
[[connections]]
from = "actuator.pressure"
to = "valve.p_in"
[[connections]]
from = "atmosphere.pressure"
to = "valve.p_out"
[[connections]]
from = "valve.mass_flow"
to = "actuator.mass_flow_out"
[[connections]]
from = "valve.mass_flow"
to = "atmosphere.mass_flow_in"
"""


@pytest.fixture(scope="module")
def cluster():
    """Two worker processes (one thread each), closed whatever happens."""
    from distributed import Client, LocalCluster
    import logging
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as lc, Client(lc, timeout="30s") as client:
        client.wait_for_workers(2, timeout=TIMEOUT)
        yield lc, client
        client.cancel(list(client.futures))


def _write(folder: Path, text: str, name="sweep.toml") -> Path:
    (folder / BENCH).write_text(SCENE)
    path = folder / name
    path.write_text(text)
    return path


def _grid(tmp_path, *, duration="6 s", extra="") -> Path:
    return _write(tmp_path, f"""
[sweep]
scene = "{BENCH}"
metrics = ["period", "rise_time", "fall_time", "peak", "trough", "final:actuator.pressure"]
[set]
experiment.duration = "{duration}"
[[grid]]
key = "components.valve.params.snap_pressure"
values = ["19 kPa", "23 kPa"]
[[grid]]
name = "fidelity"
key = "components.valve.params.fidelity"
values = ["switch", "membrane"]
[[grid]]
name = "supply"
zip = [{{ key = "components.supply.params.gauge_pressure", values = ["36 kPa", "44 kPa"] }},
       {{ key = "components.inlet.params.conductance", values = ["4e-11 m^3/(s*Pa)", "5e-11 m^3/(s*Pa)"] }}]
{extra}
""")


def _one_by_one(folder: Path, overrides: dict):
    """A case run on its own: the scene loaded with unit strings, assembled and solved afresh."""
    sc = scene_io.load(folder / BENCH, overrides)
    result = cosim.run(sc)
    return result, cycle_metrics(result, "valve")


@pytest.mark.slow
def test_sweep_gives_the_numbers_of_the_cases_run_one_by_one(cluster, tmp_path):
    lc, _ = cluster
    sw = sweep.load(_grid(tmp_path))
    assert sw.shape == (2, 2, 2) and len(sw.cases) == 8
    assert len({c.group for c in sw.cases}) == 2         # switch and membrane: two structures
    done = sweep.run_sweep(sw, tmp_path / "out.nc", scheduler=lc.scheduler_address)
    assert done.computed == 8 and done.reused == 0 and done.count("ok") == 8
    ds = xr.open_dataset(tmp_path / "out.nc")
    assert ds["period"].dims == ("snap_pressure", "fidelity", "supply")
    assert ds["snap_pressure"].attrs["units"] == "Pa" and ds["period"].attrs["units"] == "s"
    assert ds["final.actuator.pressure"].attrs["units"] == "Pa"
    assert list(ds["gauge_pressure"].values) == [36e3, 44e3] and ds["gauge_pressure"].dims == ("supply",)
    assert ds.attrs["cosim_version"] == cosim.__version__ and "[[grid]]" in ds.attrs["sweep_file"]
    assert "sweep_test_oscillator" in ds.attrs["base_scene"]
    for i, snap in enumerate(["19 kPa", "23 kPa"]):
        for j, fid in enumerate(["switch", "membrane"]):
            for k, (supply, cond) in enumerate([("36 kPa", "4e-11 m^3/(s*Pa)"), ("44 kPa", "5e-11 m^3/(s*Pa)")]):
                result, m = _one_by_one(tmp_path, {"experiment": {"duration": "6 s"}, "components": {
                    "valve": {"params": {"snap_pressure": snap, "fidelity": fid}},
                    "supply": {"params": {"gauge_pressure": supply}}, "inlet": {"params": {"conductance": cond}}}})
                at = dict(snap_pressure=i, fidelity=j, supply=k)
                # usually bitwise equal (same model, same steps); once, in a full-suite run, a case differed
                # by 3e-7 in its period (unexplained, not reproduced): judged at 10 x the scene's rtol
                for name in ("period", "rise_time", "fall_time", "peak", "trough"):
                    assert float(ds[name].isel(at)) == pytest.approx(getattr(m, name), rel=1e-5, abs=0), name
                assert float(ds["final.actuator.pressure"].isel(at)) == pytest.approx(
                    result["actuator.pressure"][-1], rel=1e-5)
                assert int(ds["steps"].isel(at)) == pytest.approx(result.attrs["stats"]["steps"], rel=0.05)
    # a higher snap pressure means a longer filling, at every supply and fidelity
    assert (ds["rise_time"].isel(snap_pressure=1) > ds["rise_time"].isel(snap_pressure=0)).all()
    ds.close()


@pytest.mark.slow
def test_monte_carlo_labels_are_the_values_each_case_ran_with_and_series_open_as_one(cluster, tmp_path):
    lc, _ = cluster
    path = _write(tmp_path, f"""
[sweep]
scene = "{BENCH}"
metrics = ["period"]
series = ["actuator.pressure", "valve.*"]
[set]
experiment.duration = "4 s"
experiment.output_interval = "0.1 s"
[[grid]]
key = "components.supply.params.gauge_pressure"
values = ["38 kPa", "42 kPa"]
[monte_carlo]
samples = 3
seed = 7
[[monte_carlo.draw]]
key = "components.valve.params.snap_pressure"
distribution = "normal"
mean = "25 kPa"
std = "1 kPa"
[[monte_carlo.draw]]
name = "g_open"
key = "components.valve.params.open_conductance"
distribution = "lognormal"
median = "2e-10 m^3/(s*Pa)"
sigma = 0.1
""")
    sw = sweep.load(path)
    again = sweep.load(path)
    assert [c.hash for c in sw.cases] == [c.hash for c in again.cases]     # the seed fixes the draws
    done = sweep.run_sweep(sw, tmp_path / "mc.nc", scheduler=lc.scheduler_address)
    assert done.count("ok") == 6
    ds = xr.open_dataset(tmp_path / "mc.nc")
    assert ds["period"].dims == ("gauge_pressure", "sample")
    assert ds["snap_pressure"].dims == ("sample",) and ds["snap_pressure"].attrs["distribution"] == "normal"
    snaps = ds["snap_pressure"].values
    assert len(set(snaps)) == 3 and np.all(np.abs(snaps - 25e3) < 5e3)
    assert np.all(ds["g_open"].values > 0)
    series = sweep.open_series(tmp_path / "mc.nc")
    assert series["actuator.pressure"].dims == ("case", "time") and series.sizes["case"] == 6
    for c in range(6):
        one = series.isel(case=c)
        h = str(one["case_hash"].values)
        at = {k: v for k, v in zip(("gauge_pressure", "sample"), np.argwhere(ds["case_hash"].values == h)[0])}
        ran = json.loads(xr.open_dataset(tmp_path / "mc.series" / f"{h}.nc").attrs["parameters"])
        assert ran["valve"]["snap_pressure"] == float(ds["snap_pressure"].isel(sample=at["sample"]))
        assert ran["valve"]["open_conductance"] == float(ds["g_open"].isel(sample=at["sample"]))
        assert ran["supply"]["gauge_pressure"] == float(ds["gauge_pressure"].isel(gauge_pressure=at["gauge_pressure"]))
        assert float(one["snap_pressure"]) == ran["valve"]["snap_pressure"]
    series.close()
    ds.close()


@pytest.mark.slow
def test_an_invalid_or_failing_case_is_recorded_and_the_others_complete(cluster, tmp_path):
    lc, _ = cluster
    path = _write(tmp_path, f"""
[sweep]
scene = "{BENCH}"
metrics = ["period"]
[set]
experiment.duration = "4 s"
[[grid]]
key = "components.valve.params.snap_pressure"
values = ["11 kPa", "25 kPa"]
[[grid]]
key = "solver.max_num_steps"
values = [2, 100000]
""")
    done = sweep.run_sweep(sweep.load(path), tmp_path / "bad.nc", scheduler=lc.scheduler_address)
    ds = xr.open_dataset(tmp_path / "bad.nc")
    status = ds["status"].values
    meanings = ds["status"].attrs["flag_meanings"].split()
    refused, failed, ok = (meanings.index(s) for s in ("refused", "failed", "ok"))
    assert list(status[0]) == [refused, refused]
    assert "components.valve.params.reset_pressure" in str(ds["error"].values[0, 0])
    assert status[1, 0] == failed and "solver stopped" in str(ds["error"].values[1, 0])
    assert status[1, 1] == ok and math.isfinite(float(ds["period"].values[1, 1]))
    assert np.isnan(ds["period"].values[0]).all()
    assert (done.count("refused"), done.count("failed"), done.count("ok")) == (2, 1, 1)
    ds.close()


@pytest.mark.slow
def test_killing_a_worker_mid_sweep_loses_no_completed_case(cluster, tmp_path):
    lc, client = cluster
    path = _write(tmp_path, f"""
[sweep]
scene = "{BENCH}"
metrics = ["period", "trough"]
[set]
experiment.duration = "200 s"
experiment.output_interval = "0.1 s"
[[grid]]
key = "components.valve.params.snap_pressure"
start = "20 kPa"
stop = "28 kPa"
num = 40
""")
    sw = sweep.load(path)
    out = tmp_path / "kill.nc"
    store = sweep.store_dir(out)
    pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    before: dict[str, int] = {}

    def kill_when_some_are_done():
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline and len(list(store.glob("*.json"))) < 5:
            time.sleep(0.005)
        before.update({p.name: p.stat().st_mtime_ns for p in store.glob("*.json")})
        os.kill(victim, signal.SIGKILL)

    killer = threading.Thread(target=kill_when_some_are_done, daemon=True)
    killer.start()
    done = sweep.run_sweep(sw, out, scheduler=lc.scheduler_address, batch=1)
    killer.join(TIMEOUT)
    assert before and len(before) < len(sw.cases), "the worker was not killed mid-sweep"
    assert done.count("ok") == len(sw.cases) == 40, [r["error"] for r in done.records.values() if r["error"]]
    assert victim not in client.run(os.getpid).values()
    for name, mtime in before.items():          # nothing finished before the kill was computed again
        assert store.joinpath(name).stat().st_mtime_ns == mtime
    ds = xr.open_dataset(out)
    assert np.all(np.diff(ds["period"].values) > 0)     # complete and ordered: period grows with snap pressure
    ds.close()
    client.wait_for_workers(2, timeout=TIMEOUT)          # the nanny restarted the killed worker


@pytest.mark.slow
def test_an_interrupted_sweep_resumes_without_recomputing_finished_cases(cluster, tmp_path):
    lc, _ = cluster
    path = _write(tmp_path, f"""
[sweep]
name = "resume"
scene = "{BENCH}"
metrics = ["period"]
[set]
experiment.duration = "200 s"
experiment.output_interval = "0.1 s"
[[grid]]
key = "components.valve.params.snap_pressure"
start = "20 kPa"
stop = "28 kPa"
num = 12
[[grid]]
key = "components.supply.params.gauge_pressure"
values = ["36 kPa", "40 kPa", "44 kPa", "48 kPa", "52 kPa"]
""")
    out = tmp_path / "resume.nc"
    store = sweep.store_dir(out)
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "sweep", str(path), "-o", str(out), "--batch", "1",
                             "--scheduler", lc.scheduler_address], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline and len(list(store.glob("*.json"))) < 4 and proc.poll() is None:
            time.sleep(0.005)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr and not out.exists()
    kept = {p.name: p.stat().st_mtime_ns for p in store.glob("*.json")}
    assert 4 <= len(kept) < 60
    assert not list(store.glob(".*.cosim-tmp"))
    stale = store / f".{'0' * 24}.json.999999999.cosim-tmp"      # left by a process killed mid-write
    stale.write_text("{")
    sw = sweep.load(path)
    done = sweep.run_sweep(sw, out, scheduler=lc.scheduler_address)
    assert (done.reused, done.computed) == (len(kept), 60 - len(kept))
    assert done.count("ok") == 60
    assert {p.name: p.stat().st_mtime_ns for p in store.glob("*.json") if p.name in kept} == kept
    assert not stale.exists()
    again = sweep.run_sweep(sw, out, scheduler=lc.scheduler_address)       # nothing left to do
    assert (again.reused, again.computed) == (60, 0)
    ds = xr.open_dataset(out)
    assert ds.attrs["cases_reused"] == 60 and int((ds["status"] == 0).sum()) == 60
    ds.close()


@pytest.mark.slow
def test_a_scheduler_and_workers_started_as_separate_processes(tmp_path):
    path = _grid(tmp_path, duration="4 s")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen([*dask, "--scheduler-file", str(sched_file), "--port", "0", "--no-dashboard",
                                       "--host", "127.0.0.1"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + TIMEOUT
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers",
                                       "2", "--nthreads", "1", "--no-dashboard"], cwd=tmp_path, env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "remote.nc"
        cli = subprocess.run([sys.executable, "-m", "cosim", "sweep", str(path), "-o", str(out), "--scheduler",
                              address], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=TIMEOUT)
        assert cli.returncode == 0, cli.stderr
        assert f"scheduler {address}" in cli.stdout and "8 ok" in cli.stdout
        ds = xr.open_dataset(out)
        pids = {json.loads(p.read_text())["pid"] for p in sweep.store_dir(out).glob("*.json")}
        assert os.getpid() not in pids and ds.attrs["cluster"].startswith(f"scheduler {address}")
        # the same cases run in this process, one batch, no Dask
        sw = sweep.load(path)
        local = sweep.run_cases(sweep._payloads(sw, sw.cases, len(sw.cases), None)[0])
        by_hash = {r["hash"]: r for r in local}
        for case in sw.cases:
            assert float(ds["period"].values[case.index]) == by_hash[case.hash]["metrics"]["period"]
        ds.close()
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.mark.parametrize("body, key, words", [
    ('[[grid]]\nkey = "components.valve.params.snap_presure"\nvalues = [1]', "grid[0].key", "did you mean 'snap_pressure'"),
    ('[[grid]]\nkey = "components.pipe.params.x"\nvalues = [1]', "grid[0].key", "no component 'pipe'"),
    ('[[grid]]\nkey = "meta.name"\nvalues = ["a"]', "grid[0].key", "not a scene value that can be swept"),
    ('[[grid]]\nkey = "components.valve.params.snap_pressure"\nvalues = ["20 kPa", "3 mL"]',
     "grid[0].values[1]", "expected a quantity in Pa"),
    ('[[grid]]\nkey = "components.valve.params.fidelity"\nvalues = ["switch", "reed"]',
     "grid[0].values[1]", "expected one of"),
    ('[[grid]]\nkey = "components.valve.params.snap_pressure"\nstart = "20 kPa"\nstop = "2 s"\nnum = 3',
     "grid[0].stop", "expected a quantity in Pa"),
    ('[[grid]]\nname = "z"\nzip = [{key = "components.valve.params.snap_pressure", values = [2e4, 3e4]},'
     ' {key = "components.valve.params.reset_pressure", values = [1e4]}]', "grid[0].zip", "same number of values"),
    ('[monte_carlo]\nsamples = 4\n[[monte_carlo.draw]]\nkey = "components.valve.params.snap_pressure"\n'
     'distribution = "gaussian"\nmean = "22 kPa"\nstd = "1 kPa"', "monte_carlo.draw[0].distribution", "expected one of"),
    ('[monte_carlo]\nsamples = 4\n[[monte_carlo.draw]]\nkey = "components.valve.params.snap_pressure"\n'
     'distribution = "normal"\nmean = "22 kPa"\nstd = "-1 kPa"', "monte_carlo.draw[0]", "std > 0"),
    ('[monte_carlo]\nsamples = 4\n[[monte_carlo.draw]]\nkey = "components.valve.params.snap_pressure"\n'
     'distribution = "uniform"\nlow = "22 kPa"\nhigh = "1 s"', "monte_carlo.draw[0].high", "expected a quantity in Pa"),
    ('[monte_carlo]\nsamples = 0\n[[monte_carlo.draw]]\nkey = "components.valve.params.snap_pressure"\n'
     'distribution = "normal"\nmean = "22 kPa"\nstd = "1 kPa"', "monte_carlo.samples", "positive integer"),
    ('[monte_carlo]\nsamples = 2\n[[monte_carlo.draw]]\nkey = "components.valve.params.fidelity"\n'
     'distribution = "normal"\nmean = 1\nstd = 1', "monte_carlo.draw[0].key", "needs a numeric value"),
    ('[gird]\nx = 1', "gird", "did you mean 'grid'"),
    ('[[grid]]\nname = "a/b"\nkey = "components.valve.params.snap_pressure"\nvalues = [2e4]', "grid", "not a usable name"),
    ('[[grid]]\nname = "status"\nkey = "components.valve.params.snap_pressure"\nvalues = [2e4]', "grid", "reserved"),
    ('[[grid]]\nkey = "components.valve.params.snap_pressure"\nvalues = [2e4]\n[[grid]]\nname = "again"\n'
     'key = "components.valve.params.snap_pressure"\nvalues = [3e4]', "grid", "swept twice"),
    ('[set]\ncomponents.valve.params.snap_pressure = "2 m"', "base scene", "expected a quantity in Pa"),
])
def test_sweep_file_problems_are_refused_before_anything_runs(tmp_path, body, key, words):
    path = _write(tmp_path, f'[sweep]\nscene = "{BENCH}"\nmetrics = ["period"]\n{body}\n')
    with pytest.raises(sweep.SweepError) as err:
        sweep.load(path)
    assert any(k.startswith(key) and words in msg for k, msg in err.value.problems), err.value.problems


@pytest.mark.slow
def test_the_cli_refuses_a_bad_sweep_file_with_every_problem_and_runs_nothing(tmp_path):
    path = _write(tmp_path, f'''[sweep]\nscene = "{BENCH}"\nmetrics = ["period", "perod"]\n[set]\n
components.valve.params.reset_pressure = "1 s"\n[[grid]]\nkey = "components.valve.params.snap_pressure"\n
values = ["20 kPa", "3 mL"]\n''')
    cli = subprocess.run([sys.executable, "-m", "cosim", "sweep", str(path), "-o", str(tmp_path / "x.nc")],
                         cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT)
    assert cli.returncode == 2 and "Traceback" not in cli.stderr, cli.stderr
    assert "components.valve.params.reset_pressure" in cli.stderr        # the base scene's problem ...
    assert not (tmp_path / "x.nc").exists() and not (tmp_path / "x.cases").exists()
    path.write_text(f'[sweep]\nscene = "{BENCH}"\nmetrics = ["period", "perod"]\n[[grid]]\n'
                    f'key = "components.valve.params.snap_pressure"\nvalues = ["20 kPa", "3 mL"]\n')
    cli = subprocess.run([sys.executable, "-m", "cosim", "sweep", str(path), "-o", str(tmp_path / "x.nc")],
                         cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT)
    assert cli.returncode == 2 and "Traceback" not in cli.stderr, cli.stderr
    assert "2 problems" in cli.stderr and "sweep.metrics[1]" in cli.stderr and "grid[0].values[1]" in cli.stderr
    assert not (tmp_path / "x.nc").exists() and not (tmp_path / "x.cases").exists()


@pytest.mark.parametrize("spec, words", [
    ("periodd", "not a metric"), ("final", "needs a variable"), ("period:atmosphere", "not a bistable valve"),
    ("final:actuator.presure", "names no variable"), ("trough:valve:x", "not a bistable valve"),
])
def test_unknown_metrics_are_refused(tmp_path, spec, words):
    path = _write(tmp_path, f'[sweep]\nscene = "{BENCH}"\nmetrics = ["{spec}"]\n')
    with pytest.raises(sweep.SweepError, match=words):
        sweep.load(path)


def test_the_metric_registry_takes_new_metrics(tmp_path, monkeypatch):
    """A metric registered by other code (as the body will register speed) is computed per case."""
    @metrics.register("swing", unit="Pa", doc="peak - trough", arg="valve",
                      needs=lambda scene, valve: [f"{valve}.sensed_pressure"])
    def swing(ctx):
        p = ctx.result[f"{ctx.arg}.sensed_pressure"]
        return p.max() - p.min()
    try:
        path = _write(tmp_path, f"""
[sweep]
scene = "{BENCH}"
metrics = ["swing", "peak", "mean:actuator.pressure"]
[set]
experiment.duration = "5 s"
[[grid]]
key = "components.valve.params.snap_pressure"
values = ["22 kPa", "26 kPa"]
""")
        sw = sweep.load(path)
        recs = sweep.run_cases(sweep._payloads(sw, sw.cases, 10, None)[0])
        for case, rec in zip(sw.cases, recs):
            snap = case.coords["snap_pressure"]
            assert rec["status"] == "ok" and rec["units"]["swing"] == "Pa"
            assert rec["metrics"]["swing"] == pytest.approx(snap, rel=0.05)   # from ~0 gauge to the snap pressure
            assert rec["units"]["mean.actuator.pressure"] == "Pa"
            assert 101e3 < rec["metrics"]["mean.actuator.pressure"] < 101.325e3 + snap
    finally:
        metrics.METRICS.pop("swing", None)


def test_a_case_with_too_few_cycles_gets_nan_metrics_with_the_reason(tmp_path):
    path = _write(tmp_path, f"""
[sweep]
scene = "{BENCH}"
metrics = ["period", "maximum:actuator.pressure"]
[set]
experiment.duration = "1 s"
[[grid]]
key = "components.valve.params.snap_pressure"
values = ["25 kPa"]
""")
    sw = sweep.load(path)
    rec = sweep.run_cases(sweep._payloads(sw, sw.cases, 1, None)[0])[0]
    assert rec["status"] == "ok" and math.isnan(rec["metrics"]["period"])
    assert "fewer than two openings" in rec["notes"]["period"]
    assert rec["metrics"]["maximum.actuator.pressure"] > 101e3


@pytest.mark.parametrize("path", sorted(sweep.BUNDLED.glob("*.toml")), ids=lambda p: p.stem)
def test_the_bundled_sweeps_load(path):
    sw = sweep.load(path)
    assert len(sw.cases) == math.prod(sw.shape) > 1
    assert len({c.hash for c in sw.cases}) == len(sw.cases)
    assert sweep.sweep_path(path.stem) == path


def test_a_structural_parameter_is_swept_by_reassembly_not_by_bind():
    """A structural number (here the body's constraint size, and the gait's contact geometry, a list)
    shapes the equations: each value is its own model group, and only ordinary numbers are rebound
    (System.bind refuses structural ones, so binding them would fail every case but the first)."""
    sw = sweep.loads('''
[sweep]
name = "structural"
scene = "crawler"
metrics = ["period"]
[[grid]]
name = "nd"
key = "components.body.params.constraint_count"
values = [2, 3]
[[grid]]
name = "mu"
key = "components.gait.params.backward_friction"
values = [0.8, 0.9]
''')
    cases = sw.cases
    assert len(cases) == 4
    assert all(c.bind == ("gait.backward_friction",) for c in cases)
    groups = {}
    for c in cases:
        groups.setdefault(c.coords["nd"], set()).add(c.group)
    assert all(len(g) == 1 for g in groups.values()) and groups[2] != groups[3]


def test_a_sweep_file_that_is_not_utf8_text_is_refused(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('[sweep]\nname = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(sweep.SweepError, match="not UTF-8 text"):
        sweep.load(path)


@pytest.mark.slow
def test_the_speed_metric_is_the_crawl_per_cycle_over_the_period(tmp_path):
    """speed (cosim.analysis.metrics) over whole cycles, against the feet's crawl between two later openings
    divided by the time between them, read from the case's own time series (periodic gait)."""
    path = _write(tmp_path, f"""
[sweep]
scene = "{BENCH}"
metrics = ["speed", "period"]
series = ["feet.centre_position"]
[set]
experiment.duration = "12 s"
experiment.output_interval = "1 ms"
components.feet = {{ type = "lumped_feet" }}
[[connect]]
from = "actuator.extension"
to = "feet.extension"
[[grid]]
key = "components.valve.params.snap_pressure"
values = ["20 kPa", "24 kPa"]
""")
    sw = sweep.load(path)
    series = tmp_path / "series"
    series.mkdir()
    payload = sweep._payloads(sw, sw.cases, 10, series)[0]
    for rec in sweep.run_cases(payload):
        assert rec["status"] == "ok", rec["error"]
        with xr.open_dataset(series / rec["series"]) as ds:
            opens = ds["event_time"].values[(ds["event_component"].values.astype(str) == "valve")
                                            & (ds["event_name"].values.astype(str) == "snap_open")]
            x = np.interp(opens[-3:-1], ds["time"].values, ds["feet.centre_position"].values)
        one_cycle = (x[1] - x[0]) / (opens[-2] - opens[-3])
        assert rec["units"]["speed"] == "m/s" and rec["metrics"]["speed"] > 0
        assert rec["metrics"]["speed"] == pytest.approx(one_cycle, rel=1e-4)   # periodic to ~1e-6
        assert rec["metrics"]["period"] == pytest.approx(opens[-2] - opens[-3], rel=1e-2)

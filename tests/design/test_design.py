"""Design toward a target (cosim.design): the optimisers find an optimum known from a dense sweep, a
design run again recomputes nothing, bad design files are refused naming the key, the best design's
scene file reruns to the same objective bit for bit, and the front of two objectives is non-dominated."""

from __future__ import annotations

import json
import logging
import math
import subprocess
import sys

import numpy as np
import pytest

import cosim
import cosim.design as design
from cosim import sweep

pytestmark = pytest.mark.slow

#: the oscillator over 15 s (4 cycles at the defaults): its period against the snap pressure
OSC = """
[design]
scene = "oscillator"
method = "{method}"
budget = {budget}
batch = {batch}
seed = 3

[set]
experiment.duration = "15 s"
experiment.output_interval = "5 ms"

[[parameter]]
key = "components.valve.params.snap_pressure"
low = "16 kPa"
high = "28 kPa"
start = "24 kPa"

[[objective]]
metric = "period"
goal = "target"
target = "2.5 s"
"""


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as lc, Client(lc, timeout="30s") as client:
        client.wait_for_workers(2, timeout=60)
        yield lc.scheduler_address


def _root_by_dense_sweep(scheduler, tmp_path) -> float:
    """The snap pressure of a 2.5 s period: brentq on a cubic interpolant of a 25-point sweep."""
    from scipy.interpolate import CubicSpline
    from scipy.optimize import brentq
    text = OSC.split("[[parameter]]")[0].replace("[design]", "[sweep]\nmetrics = [\"period\"]").format(
        method="grid", budget=1, batch=1)
    text = "\n".join(line for line in text.splitlines() if not line.startswith(("method", "budget", "batch", "seed")))
    text += '\n[[grid]]\nkey = "components.valve.params.snap_pressure"\nstart = "19 kPa"\nstop = "25 kPa"\nnum = 25\n'
    done = sweep.run_sweep(sweep.loads(text), tmp_path / "dense.nc", scheduler=scheduler)
    ds = done.dataset
    p, period = np.asarray(ds["snap_pressure"]), np.asarray(ds["period"])
    assert np.all(np.diff(period) > 0)      # monotone: one root
    spline = CubicSpline(p, period)
    return brentq(lambda x: spline(x) - 2.5, p[0], p[-1], xtol=1e-6)


def test_nelder_mead_and_cmaes_find_the_period_target_of_a_dense_sweep(cluster, tmp_path):
    root = _root_by_dense_sweep(cluster, tmp_path)
    local = design.design(design.loads(OSC.format(method="nelder-mead", budget=30, batch=2)), tmp_path / "nm.nc",
                          scheduler=cluster)
    # the spline of 25 points of a smooth, nearly linear period is good to ~1 Pa; the search stops on xatol
    assert local.best.x[0] == pytest.approx(root, abs=15.0)
    assert abs(local.best.metrics["period"] - 2.5) < 2e-3
    glob = design.design(design.loads(OSC.format(method="cmaes", budget=30, batch=6)), tmp_path / "cma.nc",
                         scheduler=cluster)
    assert glob.best.x[0] == pytest.approx(root, rel=0.01)
    grid = design.design(design.loads(OSC.format(method="grid", budget=30, batch=10)), tmp_path / "grid.nc",
                         scheduler=cluster)
    # the grid's best lies within half its spacing (12 kPa / 29) of the root
    assert abs(grid.best.x[0] - root) <= 0.5 * 12e3 / 29 + 1e-6


def test_a_design_run_again_recomputes_nothing_and_the_best_scene_reproduces_it(cluster, tmp_path):
    spec = OSC.format(method="cmaes", budget=12, batch=4)
    first = design.design(design.loads(spec), tmp_path / "d.nc", scheduler=cluster)
    assert first.run.computed == 12 and first.run.reused == 0
    again = design.design(design.loads(spec), tmp_path / "d.nc", scheduler=cluster)
    assert again.run.computed == 0 and again.run.reused == 12
    assert [e.x for e in again.run.evaluations] == [e.x for e in first.run.evaluations]
    # a bigger budget continues: the first 12 evaluations (the same seeded proposals) come from the store
    more = design.design(design.loads(spec), tmp_path / "d.nc", scheduler=cluster, budget=16)
    assert more.run.reused == 12 and more.run.computed == 4
    # the written scene is the best evaluation's: a plain run gives its objective bit for bit
    from cosim.analysis import metrics as registry
    from cosim.io import scene as scene_io
    from cosim.solver.simulate import run
    sc = scene_io.load(first.scene_file)            # every variable recorded, as `cosim run` does
    values, _, _ = registry.evaluate([registry.parse("period", sc)], run(sc), sc)
    assert values["period"] == first.best.metrics["period"]
    ds = first.dataset
    assert int(ds.attrs["best_evaluation"]) == first.best.index
    assert np.all(np.diff(ds["best_so_far"]) <= 0)
    assert json.loads(ds.attrs["best_metrics"])["period"] == first.best.metrics["period"]


BAD = [
    ("key = \"components.valve.params.snap_pressure\"", "key = \"components.valve.params.snap_presure\"",
     "parameter[0].key", "snap_pressure"),
    ("low = \"16 kPa\"", "low = \"30 kPa\"", "parameter[0]", "inverted"),
    ("low = \"16 kPa\"", "low = \"16 kg\"", "parameter[0].low", "kg"),
    ("metric = \"period\"", "metric = \"perod\"", "objective[0].metric", "not a metric"),
    ("metric = \"period\"", "metric = \"final:valve.nothing\"", "objective[0].metric", "names no variable"),
    ("budget = 5", "budget = 0", "design.budget", "0"),
    ("method = \"cmaes\"", "method = \"simplex\"", "design.method", "simplex"),
    ("target = \"2.5 s\"", "target = \"2.5 kg\"", "objective[0].target", "kg"),
]


@pytest.mark.parametrize("old, new, key, word", BAD)
def test_bad_design_files_are_refused_naming_the_key(old, new, key, word):
    text = OSC.format(method="cmaes", budget=5, batch=2)
    assert old in text
    with pytest.raises(design.DesignError) as exc:
        design.loads(text.replace(old, new))
    keys = [k for k, _ in exc.value.problems]
    assert any(k == key or k.startswith(key) for k in keys), exc.value.problems
    assert word in str(exc.value)


def test_the_command_refuses_a_bad_file_before_anything_runs(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(OSC.format(method="cmaes", budget=0, batch=2))
    cli = subprocess.run([sys.executable, "-m", "cosim", "design", str(path), "-o", str(tmp_path / "o.nc")],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 2 and "design.budget" in cli.stderr
    assert not (tmp_path / "o.evaluations.cases").exists()


def test_an_nsga2_front_is_non_dominated_and_respects_the_cap(cluster, tmp_path):
    text = OSC.format(method="nsga2", budget=16, batch=8).split("[[objective]]")[0] + """
[[parameter]]
key = "components.pump.params.flow_rate"
low = "1 mL/s"
high = "3 mL/s"

[[objective]]
metric = "period"
goal = "min"

[[objective]]
metric = "air_used"
goal = "min"

[[constraint]]
metric = "air_used"
max = "0.04 g"
"""
    done = design.design(design.loads(text), tmp_path / "front.nc", scheduler=cluster)
    ds = done.dataset
    period, air = np.asarray(ds["period"]), np.asarray(ds["air_used"])
    on, ok = np.asarray(ds["pareto"]), np.asarray(ds["feasible"])
    assert on.any() and np.all(air[on] <= 0.04e-3)
    assert np.array_equal(ok, air <= 0.04e-3)
    for i in np.flatnonzero(on):   # nothing feasible dominates a point of the front
        assert not np.any(ok & (period <= period[i]) & (air <= air[i]) & ((period < period[i]) | (air < air[i])))
    # air used is the pump's constant flow over the run (closed form, no stall pressure): rho_n Q x 15 s,
    # rho_n = 1.185 kg/m^3 (ISO 8778, components/sources.py); to the integrator's tolerance
    flow = np.asarray(ds["flow_rate"])
    assert air == pytest.approx(1.185 * flow * 15.0, rel=1e-6)


def test_the_crawler_study_checks_its_design_by_a_plain_run(tmp_path):
    """experiments/design_crawler.py at a small budget: the front, the rerun of the fastest design under
    the cap identical, and the grid of the same budget (2 x 2 x 2 of 8) counted."""
    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    cli = subprocess.run([sys.executable, str(root / "experiments" / "design_crawler.py"), "--out", str(tmp_path),
                          "--budget", "8", "--workers", "2"], capture_output=True, text=True, timeout=900)
    assert cli.returncode == 0, cli.stdout + cli.stderr
    assert "(identical)" in cli.stdout and "check: passed" in cli.stdout
    assert "grid of 8" in cli.stdout and "parallel efficiency" in cli.stdout
    ds = __import__("xarray").open_dataset(tmp_path / "design_crawler.nc")
    with ds:
        assert ds.sizes["evaluation"] == 8 and float(ds["air_used"].where(ds["pareto"]).max()) <= 0.05e-3

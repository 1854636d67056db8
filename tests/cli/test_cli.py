"""The ``cosim`` command end to end (few, short runs): bad scenes exit 2 with one line per
problem and no traceback; a good run writes the netCDF file and the plot and prints statistics."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from cosim.io import scene

DEFAULT = scene.bundled("oscillator").read_text()
SHORT = 'experiment.duration="3 s"'


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cosim-cache")
    return {**os.environ, "COSIM_CACHE_DIR": str(cache)}


def cosim(env, cwd, *args, timeout=120):
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def assert_clean_failure(proc):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    assert proc.stderr.startswith("error: ")


def test_help(env, tmp_path):
    proc = cosim(env, tmp_path, "--help")
    assert proc.returncode == 0
    assert "run" in proc.stdout and "plot" in proc.stdout


@pytest.mark.slow
def test_scenes_lists_the_bundled_scenes(env, tmp_path):
    proc = cosim(env, tmp_path, "scenes")
    assert proc.returncode == 0
    assert "default" in proc.stdout.split()
    assert "oscillator_benchmark" in proc.stdout.split()


@pytest.mark.slow
def test_bad_scene_file_reports_each_problem(env, tmp_path):
    text = (DEFAULT.replace('duration = "30 s"', "duration = 0")
            .replace('rest_volume = "10 mL"', 'rest_volume = "-10 mL"')
            .replace('reset_pressure = "12 kPa"', 'reset_pressure = "12 kPa", snap_presure = "25 kPa"')
            .replace('backend = "native"', 'backend = "fast"'))
    (tmp_path / "bad.toml").write_text(text)
    proc = cosim(env, tmp_path, "run", "bad.toml", "-o", "out.nc")
    assert_clean_failure(proc)
    lines = proc.stderr.splitlines()
    assert "4 problems" in lines[0]
    expected = {
        "experiment.duration": ["0", "must be positive"],
        "components.actuator.params.rest_volume": ["'-10 mL'", "must be positive"],
        "components.valve.params.snap_presure": ["unknown key", "did you mean 'snap_pressure'"],
        "solver.backend": ["'fast'", "native"],
    }
    for key, fragments in expected.items():
        matching = [line for line in lines if line.strip().startswith(f"{key}: ")]
        assert len(matching) == 1, (key, proc.stderr)
        for fragment in fragments:
            assert fragment in matching[0]
    assert len(lines) == 1 + len(expected)   # a header, then one line per problem
    assert not (tmp_path / "out.nc").exists()


@pytest.mark.slow
def test_bad_wiring_and_bad_set_exit_cleanly(env, tmp_path):
    wiring = DEFAULT.replace('[[connections]]\nfrom = "atmosphere.pressure"\nto = "valve.p_out"\n', "")
    (tmp_path / "wiring.toml").write_text(wiring)
    proc = cosim(env, tmp_path, "run", "wiring.toml")
    assert_clean_failure(proc)
    assert "valve.p_out" in proc.stderr and "not connected" in proc.stderr

    proc = cosim(env, tmp_path, "run", "oscillator", "--set", 'components.valve.params.snap_pressure="25 m"')
    assert_clean_failure(proc)
    assert "components.valve.params.snap_pressure: '25 m'" in proc.stderr

    proc = cosim(env, tmp_path, "run", "oscillator", "--set", "solver.rtol=1", "--set", "solver.rtol.x=2")
    assert_clean_failure(proc)

    proc = cosim(env, tmp_path, "run", "no_such_scene")
    assert_clean_failure(proc)
    assert "no_such_scene" in proc.stderr


@pytest.mark.slow
def test_run_with_stats_then_plot(env, tmp_path):
    proc = cosim(env, tmp_path, "run", scene.bundled("oscillator"), "-o", "out.nc", "--stats", "--set", SHORT)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert (tmp_path / "out.nc").is_file() and (tmp_path / "out.png").is_file()
    assert "solver statistics" in proc.stdout
    steps = [line.split() for line in proc.stdout.splitlines() if line.strip().startswith("steps")]
    assert steps and int(steps[0][1]) > 0

    proc = cosim(env, tmp_path, "plot", "out.nc", "-o", "x.png")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "x.png").is_file() and (tmp_path / "x.png").stat().st_size > 0
    assert "x.png" in proc.stdout


@pytest.mark.slow
def test_plot_of_a_bad_file_exits_cleanly(env, tmp_path):
    (tmp_path / "junk.nc").write_text("not a netCDF file\n")
    proc = cosim(env, tmp_path, "plot", "junk.nc")
    assert_clean_failure(proc)
    assert "junk.nc" in proc.stderr
    proc = cosim(env, tmp_path, "plot", "missing.nc")
    assert_clean_failure(proc)
    assert "missing.nc" in proc.stderr


@pytest.mark.slow
def test_stats_are_printed_for_a_stopped_run(env, tmp_path):
    proc = cosim(env, tmp_path, "run", "oscillator", "-o", "stop.nc", "--stats", "--no-plot",
                 "--set", SHORT, "--set", "solver.max_num_steps=2")
    assert proc.returncode == 3, proc.stderr            # a failed solve: not bad input (2), not an interrupt (130)
    assert "Traceback" not in proc.stderr
    assert "error: solver stopped" in proc.stderr
    assert "solver statistics" in proc.stdout and "steps" in proc.stdout
    assert (tmp_path / "stop.partial.nc").is_file()


@pytest.mark.slow
def test_run_prints_the_components_findings(env, tmp_path):
    # a streamed run is read back for its plot: the components' diagnoses (here the actuator past its
    # buckling pressure) reach the terminal as warnings, as they do from the Python API
    from ramp_scenes import ramp_scene
    text = ramp_scene("ramp", rtol=1e-6, interval="0.1 s", peak=29e3, duration=6.0)
    (tmp_path / "ramp.toml").write_text(text)
    proc = cosim(env, tmp_path, "run", "ramp.toml", "--no-plot")
    assert proc.returncode == 0, proc.stderr
    assert "warning: component 'actuator'" in proc.stderr and "buckling pressure 25 kPa" in proc.stderr


@pytest.mark.slow
def test_plot_formats_selection_and_refusals(env, tmp_path):
    proc = cosim(env, tmp_path, "run", "default", "-o", "never.nc", "--png", "x.jpg", "--set", SHORT)
    assert proc.returncode == 2 and "'.jpg'" in proc.stderr and ".png, .svg, .pdf" in proc.stderr
    assert not (tmp_path / "never.nc").exists()                 # refused before anything was solved
    proc = cosim(env, tmp_path, "run", "default", "-o", "out.nc", "--png", "x.svg", "--set", SHORT)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "x.svg").read_bytes().startswith(b"<?xml")
    proc = cosim(env, tmp_path, "plot", "out.nc", "-o", "y.pdf", "--vars", "valve.*", "--window", "0", "2")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "y.pdf").read_bytes().startswith(b"%PDF")
    for args, says in [(("-o", "y.jpg"), "'.jpg' is not a format"), (("-o", "y"), "no suffix"),
                       (("--vars", "nothing.*"), "no variable matches 'nothing.*'"),
                       (("--window", "50", "60"), "holds no sample")]:
        proc = cosim(env, tmp_path, "plot", "out.nc", *args)
        assert_clean_failure(proc)
        assert says in proc.stderr, proc.stderr
    assert not (tmp_path / "y.jpg").exists() and not (tmp_path / "y").exists()


@pytest.mark.slow
def test_plot_of_a_sweep_result(env, tmp_path):
    grid = xr.Dataset({"speed": (("pressure",), np.array([1.0, 2.0, np.nan]), {"units": "m/s"})},
                      coords={"pressure": (("pressure",), np.array([1e3, 2e3, 3e3]), {"units": "Pa"})},
                      attrs={"sweep_name": "grid", "metrics": "speed"})
    grid.to_netcdf(tmp_path / "sweep.nc")
    proc = cosim(env, tmp_path, "plot", "sweep.nc", "-o", "sweep.png")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "sweep.png").read_bytes().startswith(b"\x89PNG")
    cube = grid.expand_dims(a=[1.0, 2.0], b=[1.0, 2.0])
    cube.to_netcdf(tmp_path / "cube.nc")
    proc = cosim(env, tmp_path, "plot", "cube.nc")
    assert_clean_failure(proc)
    assert "3 dimensions" in proc.stderr and not (tmp_path / "cube.png").exists()
